"""``pid``: PID with reference feedforward on Nomoto's first-order model, pole placement.
"""

from __future__ import annotations

import math

from marine_gnc.control.heading.base import HEADING_LAWS, HeadingLaw
from marine_gnc.core.validation import number
from marine_gnc.core.params import ParamSpec


@HEADING_LAWS.register
class HeadingPIDLaw(HeadingLaw):
    """PID with reference feedforward on Nomoto's first-order model.

    delta = (T r_d_dot + H_N(r_d)) / K - Kp e - Kd (r - r_d) - Ki int e,  e = ssa(psi - psi_d)

    Gains by pole placement on T r_dot + r = K delta: the PD loop has natural frequency wn and
    damping zeta, Kp = T wn^2 / K, Kd = (2 zeta wn T - 1) / K, Ki = ki_ratio wn Kp (Fossen's
    rule of thumb ki_ratio = 0.1).
    """

    name = 'pid'
    GAINS = (
        ParamSpec('pid.wn', 0.05, 'PID closed-loop natural frequency (rad/s)', 'rad/s',
                  lo=1e-4, hi=10.0),
        ParamSpec('pid.zeta', 1.0, 'PID relative damping', lo=0.01, hi=10.0),
        ParamSpec('pid.ki_ratio', 0.1, 'Ki = ki_ratio wn Kp (0: PD)', lo=0.0, hi=10.0),
    )
    PARAMS = HeadingLaw.PARAMS + GAINS
    BANDWIDTH = ('pid.wn',)

    def __init__(self, model, delta_max, delta_rate_max=math.inf, wn: float = 0.05,
                 zeta: float = 1.0, ki_ratio: float = 0.1, feedforward: bool = True, **kw):
        super().__init__(model, delta_max, delta_rate_max, **kw)
        wn = number('wn', wn, 0.0, lo_open=True)
        zeta = number('zeta', zeta, 0.0, lo_open=True)
        ki_ratio = number('ki_ratio', ki_ratio, 0.0)
        K, T = abs(model.K), model.T
        self.Kp = T * wn * wn / K
        self.Kd = (2.0 * zeta * wn * T - 1.0) / K
        if self.Kd < 0.0:
            raise ValueError(f'pid: wn = {wn} rad/s is too slow for T = {T:.1f} s '
                             f'(Kd = {self.Kd:.3g} < 0); use wn >= {1 / (2 * zeta * T):.3g}')
        self.Ki = ki_ratio * wn * self.Kp
        self.integral = self.Ki > 0.0
        self.feedforward = bool(feedforward)

    def _raw(self, e, r, r_d, r_d_dot, v):
        m = self.model
        ff = (m.m * r_d_dot + m.damping(r_d)) if self.feedforward else 0.0
        return ff - self.Kp * e - self.Kd * (r - r_d) - self.Ki * self.xi

    def _integrand(self, e, r, r_d, v):
        return e

    def describe(self):
        return {'Kp': self.Kp, 'Kd': self.Kd, 'Ki': self.Ki}
