"""``feedback_linearization``: the feedback-linearizing autopilot (13.204)-(13.209), optional
integral action.
"""

from __future__ import annotations

import math

from marine_gnc.control.heading.base import HEADING_LAWS, HeadingLaw
from marine_gnc.core.validation import number
from marine_gnc.core.params import ParamSpec


@HEADING_LAWS.register
class FeedbackLinearizationLaw(HeadingLaw):
    """Feedback-linearizing autopilot (13.204)-(13.209).

    delta = m [r_d_dot - Kd (r - r_d) - Kp e - Ki int e] + d(r) r, m = T/K, d(r) r = H_N(r)/K
    (+ d2 |r| r). Without integral action Kp = wn^2, Kd = 2 zeta wn, so (13.209) has natural
    frequency wn; with it the error dynamics are placed at (s + wn)^3 (13.196): Kd = 3 wn,
    Kp = 3 wn^2, Ki = wn^3.
    """

    name = 'feedback_linearization'
    GAINS = (
        ParamSpec('feedback_linearization.wn', 0.05, 'error dynamics bandwidth (rad/s)',
                  'rad/s', lo=1e-4, hi=10.0),
        ParamSpec('feedback_linearization.integral', True,
                  'integral action ((s + wn)^3 placement)'),
    )
    PARAMS = HeadingLaw.PARAMS + GAINS
    BANDWIDTH = ('feedback_linearization.wn',)

    def __init__(self, model, delta_max, delta_rate_max=math.inf, wn: float = 0.05,
                 zeta: float = 1.0, integral: bool = True, d2: float = 0.0, **kw):
        super().__init__(model, delta_max, delta_rate_max, **kw)
        wn = number('wn', wn, 0.0, lo_open=True)
        zeta = number('zeta', zeta, 0.0, lo_open=True)
        self.d2 = number('d2', d2, 0.0)
        self.integral = bool(integral)
        if self.integral:
            self.Kp, self.Kd, self.Ki = 3 * wn ** 2, 3 * wn, wn ** 3
        else:
            self.Kp, self.Kd, self.Ki = wn ** 2, 2 * zeta * wn, 0.0

    def _raw(self, e, r, r_d, r_d_dot, v):
        m = self.model
        a = r_d_dot - self.Kd * (r - r_d) - self.Kp * e - self.Ki * self.xi
        return m.m * a + m.damping(r) + self.d2 * abs(r) * r

    def _integrand(self, e, r, r_d, v):
        return e

    def describe(self):
        return {'Kp': self.Kp, 'Kd': self.Kd, 'Ki': self.Ki}
