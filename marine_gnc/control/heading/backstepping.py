"""``backstepping``: the backstepping autopilot (13.530)-(13.535) with nonlinear damping;
integral action by integrator augmentation (13.333)-(13.350) or constant parameter
adaptation (13.317)-(13.319).
"""

from __future__ import annotations

import math

from marine_gnc.control.heading.base import HEADING_LAWS, HeadingLaw
from marine_gnc.core.validation import number
from marine_gnc.core.params import ParamSpec


@HEADING_LAWS.register
class HeadingBacksteppingLaw(HeadingLaw):
    """Backstepping autopilot (13.530)-(13.535) on m r_dot + d(r) r = delta.

    ``integral='none'``: (13.532)-(13.533) with nonlinear damping n_i(z_i) = kappa_i |z_i|^p_i
    (``kappa1``, ``kappa2``, exponents ``p1``, ``p2`` >= 1).
    ``integral='augmentation'``: integrator augmentation (13.333)-(13.348), z1 = int e,
    z2 = e + k1 z1, z3 = r - alpha2, alpha2 = r_d - k1 e - k2 z2 - c1 z1,
    delta = m alpha2_dot + d(r) alpha2 - z2 - k3 z3.
    ``integral='adaptation'``: constant parameter adaptation (13.317)-(13.319) of a constant
    rudder-equivalent disturbance w: delta = m alpha1_dot + d(r) r - w_hat - z1 - k2 z2,
    w_hat_dot = p z2 (feedback-linearizing form (13.325)).

    Units: all gains are rates (1/s). The book's k2 (13.532) and k3 (13.348) multiply z in
    rudder units; here they are m k2 and m k3, so that the error dynamics read
    z2_dot = -k2 z2 - z1 / m. ``c1`` is the weight of z1 in the CLF of (13.342): the book has
    1 (1/s^2), which for a ship (k ~ 0.05 1/s) would make the (z1, z2) loop oscillate near
    1 rad/s; c1 = 0 (default) gives the cascade with poles -k1, -k2, -k3.
    """

    name = 'backstepping'
    GAINS = tuple(
        ParamSpec(f'backstepping.{k}', v, f'backstepping {doc}', unit,
                  lo=1.0 if k in ('p1', 'p2') else 0.0, hi=1e6)
        for k, v, doc, unit in (('k1', 0.05, 'k1 (1/s)', '1/s'),
                                ('k2', 0.05, 'k2 (1/s, times m)', '1/s'),
                                ('k3', 0.05, 'k3 (1/s, times m; augmentation)', '1/s'),
                                ('kappa1', 0.0, 'nonlinear damping kappa1 >= 0', ''),
                                ('kappa2', 0.0, 'nonlinear damping kappa2 >= 0', ''),
                                ('p1', 1.0, 'exponent n1 >= 1', ''),
                                ('p2', 1.0, 'exponent n2 >= 1', ''),
                                ('adaptation_gain', 1.0, 'adaptation gain p > 0 (13.319)', ''))
    ) + (ParamSpec('backstepping.integral', 'augmentation', 'integral action',
                   choices=('none', 'augmentation', 'adaptation')),)
    PARAMS = HeadingLaw.PARAMS + GAINS
    BANDWIDTH = ('backstepping.k1', 'backstepping.k2', 'backstepping.k3')

    def __init__(self, model, delta_max, delta_rate_max=math.inf, k1: float = 0.05,
                 k2: float = 0.05, k3: float = 0.05, kappa1: float = 0.0, kappa2: float = 0.0,
                 p1: float = 1.0, p2: float = 1.0, integral: str = 'augmentation',
                 adaptation_gain: float = 1.0, c1: float = 0.0, **kw):
        super().__init__(model, delta_max, delta_rate_max, **kw)
        self.k1 = number('k1', k1, 0.0, lo_open=True)
        self.k2 = number('k2', k2, 0.0, lo_open=True)
        self.k3 = number('k3', k3, 0.0, lo_open=True)
        self.kappa1 = number('kappa1', kappa1, 0.0)
        self.kappa2 = number('kappa2', kappa2, 0.0)
        self.p1 = number('p1', p1, 1.0)
        self.p2 = number('p2', p2, 1.0)
        self.p = number('adaptation_gain', adaptation_gain, 0.0, lo_open=True)
        if integral not in ('none', 'augmentation', 'adaptation'):
            raise ValueError('backstepping: integral must be none, augmentation or adaptation, '
                             f'got {integral!r}')
        self.mode = integral
        self.integral = integral != 'none'
        self.c1 = number('c1', c1, 0.0)

    def _z_pd(self, e, r, r_d, r_d_dot):
        k = self.k1 + self.kappa1 * abs(e) ** self.p1
        alpha1 = r_d - k * e
        # d/dt [k(e) e] = (k1 + (p1 + 1) kappa1 |e|^p1) e_dot
        dk = self.k1 + (self.p1 + 1.0) * self.kappa1 * abs(e) ** self.p1
        alpha1_dot = r_d_dot - dk * (r - r_d)
        return alpha1, alpha1_dot, r - alpha1

    def _raw(self, e, r, r_d, r_d_dot, v):
        m = self.model
        M = m.m
        if self.mode == 'augmentation':
            z1 = self.xi
            z2 = e + self.k1 * z1
            alpha2 = r_d - self.k1 * e - self.k2 * z2 - self.c1 * z1
            z3 = r - alpha2
            e_dot = r - r_d
            alpha2_dot = (r_d_dot - self.k1 * e_dot - self.k2 * (e_dot + self.k1 * e)
                          - self.c1 * e)
            # d(r) alpha2 of (13.348) with d(r) = H_N(r) / (K r)
            d_r = (m.n1 + m.n3 * r * r) / abs(m.K)
            return M * alpha2_dot + d_r * alpha2 - z2 - M * self.k3 * z3
        alpha1, alpha1_dot, z2 = self._z_pd(e, r, r_d, r_d_dot)
        n2 = self.kappa2 * abs(z2) ** self.p2
        w_hat = self.xi if self.mode == 'adaptation' else 0.0
        return M * alpha1_dot + m.damping(r) - w_hat - e - M * (self.k2 + n2) * z2

    def _integrand(self, e, r, r_d, v):
        if self.mode == 'augmentation':
            return e
        _, _, z2 = self._z_pd(e, r, r_d, 0.0)
        return self.p * z2

    def describe(self):
        return {'k1': self.k1, 'k2': self.k2, 'k3': self.k3, 'kappa1': self.kappa1,
                'kappa2': self.kappa2, 'integral': self.mode}
