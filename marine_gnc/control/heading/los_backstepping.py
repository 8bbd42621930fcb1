"""``los_backstepping``: Theorem 13.2 on thrust and rudder as a heading law of the autopilot
(the :class:`marine_gnc.control.path_following.LosBackstepping` controller).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from marine_gnc.control.heading.base import DELTA_MAX, HEADING_LAWS
from marine_gnc.control.path_following import M_CS2, N_CS2, LosBackstepping
from marine_gnc.core.params import ParamSpec


@HEADING_LAWS.register
class HeadingLosBacksteppingLaw(LosBackstepping):
    """``los_backstepping``: Theorem 13.2 (13.538)-(13.566) as the autopilot's heading law on
    a thrust-and-rudder craft (:class:`marine_gnc.control.path_following.LosBackstepping`);
    it commands the thrust too (``drives_thrust``) with u_d = the speed setpoint.

    Built from the craft's Y_delta, N_delta, t and servo limits, the rudder limited to
    ``delta_max``; defaults of the CS2 experiment (Section 13.3.12).
    """

    name = 'los_backstepping'
    drives_thrust = True
    GAINS = tuple(
        ParamSpec(f'los_backstepping.{k}', v, f'los_backstepping {doc}, > 0', lo=1e-9, hi=1e6)
        for k, v, doc in (('c', 0.75, 'c of alpha_3 = -c z1 + r_d (13.561)'),
                          ('k1', 25.0, 'k1 surge gain (13.555)'),
                          ('k2', 10.0, 'k2 sway gain of gamma (13.560)'),
                          ('k3', 2.5, 'k3 yaw gain (13.556)'))
    ) + tuple(
        ParamSpec(f'los_backstepping.{k}', [float(x) for x in v.ravel()],
                  f'los_backstepping controller model {k} (9 values, row-major)',
                  validator=lambda x: None if len(x) == 9 else 'needs 9 values')
        for k, v in (('M', M_CS2), ('N', N_CS2)))
    PARAMS = (DELTA_MAX,) + GAINS

    @classmethod
    def gain_kwargs(cls, values: dict) -> dict:
        """Keyword arguments (c, k1, k2, k3, M, N) from ``los_backstepping.*``."""
        kw = {}
        for s in cls.GAINS:
            kw[s.name.split('.', 1)[1]] = values[s.name]
        kw['M'] = np.reshape(kw['M'], (3, 3))
        kw['N'] = np.reshape(kw['N'], (3, 3))
        return kw

    @classmethod
    def from_params(cls, context: Any,
                    values: dict) -> 'HeadingLosBacksteppingLaw':
        """The law on ``context.craft`` (ValueError for a craft without thrust and rudder)."""
        kw = cls.gain_kwargs(values)
        return cls.for_craft(context.craft, rudder_limit=values['delta_max'], **kw)

    def continue_from(self, previous: Any) -> None:
        """Take over from ``previous``: alpha_2 restarts at the next measured sway speed."""
        self.bumpless(previous.delta)
