"""The ``dp_controller`` loop core at its defaults, for the DP law tests (moved from
test_loop_dp.py: test_dp_fl_ned, test_dp_fl_body, test_dp_wohc and test_dp_adaptive_fl start
their bumpless-switch tests from :func:`settled_pid`)."""

from __future__ import annotations

import numpy as np

from marine_gnc.core.params import defaults
from marine_gnc.loops.dp import DPControlLoop, parameter_specs, VESSEL
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')
SPECS = [VESSEL] + parameter_specs(V)


def values(**kw) -> dict:
    """Every dp_controller parameter at its default (dotted names as keyword 'pid__wn')."""
    v = defaults(SPECS)
    v.update({k.replace('__', '.'): x for k, x in kw.items()})
    return v


def loop(**kw) -> DPControlLoop:
    return DPControlLoop(V, values(**kw))


def settled_pid() -> DPControlLoop:
    """A pid loop held at the origin for 100 s with the vessel at [1, -2, 0.3] (an integral
    force built up): the start of the bumpless-switch tests of the other laws."""
    lp = loop(law='pid')
    lp.on_setpoint(np.zeros(3), 0.5)
    for k in range(200):
        lp.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), 1.0 + 0.5 * k, 1.0 + 0.5 * k)
    return lp
