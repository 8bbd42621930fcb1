"""``lq``: the optimal heading autopilot of Section 13.1.4: Kp, Kd from a steering
criterion (13.93)-(13.96) or the LQ tracker on x = [v, r, psi] (13.97)-(13.105) via
:func:`marine_gnc.control.lq.lqtracker`.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.heading.base import HEADING_LAWS, HeadingLaw
from marine_gnc.core.validation import number
from marine_gnc.control.lq import lqtracker
from marine_gnc.core.params import ParamSpec


#: Steering criteria (lambda1 [s^2], lambda2) of Section 13.1.4. Koyama: lambda2 8-10
#: (13.81), lambda1 = 0; Norrbin: the calm-sea end of (13.88); Van Amerongen and Van Nauta
#: Lemke (13.89) for Norrbin's (1972) tanker and cargo ship.
CRITERIA = {
    'koyama': (0.0, 8.0),
    'norrbin': (0.0, 0.1),
    'van_amerongen_tanker': (15000.0, 8.0),
    'van_amerongen_cargo': (1600.0, 6.0),
}


def steering_gains(K: float, T: float, U: float, L: float, lambda1: float,
                   lambda2: float) -> tuple[float, float]:
    """Kp, Kd of the optimal steering autopilot (13.93)-(13.94) ((13.95)-(13.96) for
    lambda1 = 0) on Nomoto's first-order model (13.90)-(13.91).

    Parameters
    ----------
    K, T : Nomoto gain (1/s, > 0) and time constant (s, > 0) at speed U.
    U, L : speed (m/s) and length (m); K' = K L / U, T' = T U / L.
    lambda1 : weight of r^2 (s^2), >= 0.
    lambda2 : weight of delta^2, > 0.

    Raises
    ------
    ValueError
        Non-positive lambda2, negative lambda1, non-positive K, T, U, L.
    """
    lambda2 = number('lambda2', lambda2, 0.0, lo_open=True)
    lambda1 = number('lambda1', lambda1, 0.0)
    for name, x in (('K', K), ('T', T), ('U', U), ('L', L)):
        number(name, x, 0.0, lo_open=True)
    Kp_ = K * L / U
    Tp_ = T * U / L
    Kp = math.sqrt(1.0 / lambda2)
    arg = 1.0 + 2.0 * Kp * Kp_ * Tp_ + Kp_ ** 2 * (U / L) ** 2 * (lambda1 / lambda2)
    Kd = (L / U) * (math.sqrt(arg) - 1.0) / Kp_
    return Kp, Kd


@HEADING_LAWS.register
class HeadingLQLaw(HeadingLaw):
    """Optimal heading autopilot of Section 13.1.4.

    ``design='nomoto'``: delta = ff - Kp e - Kd (r - r_d) with Kp, Kd of
    :func:`steering_gains` for ``criterion`` (a key of :data:`CRITERIA`, or ``custom`` with
    ``lambda1``, ``lambda2``); the reference feedforward (T r_d_dot + r_d) / K turns (13.92)
    into a tracker (``feedforward=False`` gives (13.92) with r - r_d).

    ``design='state_space'``: the LQ tracker (13.102)-(13.105) on x = [v, r, psi] with
    Q = diag(q_r, q_psi), R = r_delta, u = G1 x + G2 y_d, y_d = [r_d, psi_d]. The heading
    enters as ssa(psi - psi_d) (G1[psi] = -G2[psi] for the integrating yaw mode).
    """

    name = 'lq'
    GAINS = (
        ParamSpec('lq.design', 'nomoto', 'nomoto: Kp, Kd of (13.93)-(13.96); state_space: LQ '
                  'tracker (13.97)-(13.105)', choices=('nomoto', 'state_space')),
        ParamSpec('lq.criterion', 'koyama', 'steering criterion',
                  choices=tuple(CRITERIA) + ('custom',)),
        ParamSpec('lq.lambda1', -1.0, 'weight of r^2 (s^2); negative: from the criterion',
                  's^2', lo=-1.0, hi=1e9),
        ParamSpec('lq.lambda2', -1.0, 'weight of delta^2; negative: from the criterion (0 '
                  'refused)', lo=-1.0, hi=1e9),
        ParamSpec('lq.q_r', 1000.0, 'state-space LQ: weight of (r - r_d)^2', lo=0.0, hi=1e12),
        ParamSpec('lq.q_psi', 1.0, 'state-space LQ: weight of (psi - psi_d)^2', lo=0.0,
                  hi=1e12),
        ParamSpec('lq.r_delta', 1.0, 'state-space LQ: weight of delta^2', lo=0.0, hi=1e12),
    )
    PARAMS = HeadingLaw.PARAMS + GAINS

    @classmethod
    def gain_kwargs(cls, values: dict) -> dict:
        """As :meth:`HeadingLaw.gain_kwargs`; a negative lambda takes the criterion's."""
        kw = super().gain_kwargs(values)
        for k in ('lambda1', 'lambda2'):
            if kw[k] < 0 and kw['criterion'] != 'custom':
                kw[k] = None        # from the criterion
        return kw

    def __init__(self, model, delta_max, delta_rate_max=math.inf, design: str = 'nomoto',
                 criterion: str = 'koyama', lambda1: float | None = None,
                 lambda2: float | None = None, q_r: float = 1000.0, q_psi: float = 1.0,
                 r_delta: float = 1.0, feedforward: bool = True, **kw):
        super().__init__(model, delta_max, delta_rate_max, **kw)
        self.design = design
        self.feedforward = bool(feedforward)
        if design == 'nomoto':
            if criterion != 'custom' and criterion not in CRITERIA:
                raise ValueError(f'lq: unknown criterion {criterion!r}; one of '
                                 f'{sorted(CRITERIA) + ["custom"]}')
            l1, l2 = CRITERIA.get(criterion, (None, None))
            l1 = l1 if lambda1 is None else lambda1
            l2 = l2 if lambda2 is None else lambda2
            if l1 is None or l2 is None:
                raise ValueError('lq: criterion "custom" needs lambda1 and lambda2')
            self.lambda1, self.lambda2 = l1, l2
            self.Kp, self.Kd = steering_gains(abs(model.K), model.T, model.U, model.L, l1, l2)
        elif design == 'state_space':
            q_r = number('q_r', q_r, 0.0)
            q_psi = number('q_psi', q_psi, 0.0, lo_open=True)
            r_delta = number('r_delta', r_delta, 0.0, lo_open=True)
            A, B, C = model.state_space
            self.Q = np.diag([q_r, q_psi])
            self.R = np.array([[r_delta]])
            try:
                G1, G2, _ = lqtracker(A, B, C, self.Q, self.R)
            except ValueError as exc:
                raise ValueError(f'lq state-space design failed: {exc}') from exc
            self.G1, self.G2 = G1.ravel(), G2.ravel()
        else:
            raise ValueError(f'lq: design must be "nomoto" or "state_space", got {design!r}')

    def _raw(self, e, r, r_d, r_d_dot, v):
        m = self.model
        if self.design == 'nomoto':
            ff = (m.m * r_d_dot + m.damping(r_d)) if self.feedforward else 0.0
            return ff - self.Kp * e - self.Kd * (r - r_d)
        # state space: the sign of b is part of the model, undo the base class flip
        G1, G2 = self.G1, self.G2
        u = G1[0] * v + G1[1] * r + G2[0] * r_d + G1[2] * e
        return m.sign * u

    def describe(self):
        if self.design == 'nomoto':
            return {'lambda1': self.lambda1, 'lambda2': self.lambda2, 'Kp': self.Kp,
                    'Kd': self.Kd}
        return {'G1': self.G1.tolist(), 'G2': self.G2.tolist()}
