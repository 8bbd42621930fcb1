"""``sliding_mode``: SISO sliding mode on the nonlinear Nomoto model (13.568)-(13.584), and
``sliding_mode_eigen``: sliding mode by eigenvalue decomposition (13.585)-(13.612).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from marine_gnc.control.heading.base import HEADING_LAWS, HeadingLaw
from marine_gnc.core.validation import number
from marine_gnc.control.pole_placement import acker
from marine_gnc.core.params import ParamSpec


def _switch(kind: str) -> Callable[[float], float]:
    if kind == 'sat':
        return lambda x: max(-1.0, min(1.0, x))     # (13.584)
    if kind == 'tanh':
        return math.tanh
    if kind == 'sgn':
        return lambda x: float(np.sign(x))          # (13.579)
    raise ValueError(f'boundary layer must be sat, tanh or sgn, got {kind!r}')


@HEADING_LAWS.register
class SlidingModeLaw(HeadingLaw):
    """SISO sliding-mode autopilot on the nonlinear Nomoto model (13.568)-(13.584).

    s = (r - r_d) + 2 lambda e + lambda^2 int e (13.568, the first term is e_dot),
    v_r = r - s, and (13.578)

        delta = (T/K) v_r_dot + (n3 r^2 + n1) v_r / K - tau_wind / K - Kd s - Ks sw(s / phi)

    with sw = sat (13.584) or tanh. ``model`` holds the estimates T_hat, K_hat, n3_hat.
    """

    name = 'sliding_mode'
    integral = True
    GAINS = (
        ParamSpec('sliding_mode.lambda', 0.05, 'sliding surface bandwidth lambda (rad/s)',
                  'rad/s', lo=0.0, hi=10.0),
        ParamSpec('sliding_mode.kd', 20.0, 'Kd (s) of (13.578)', 's', lo=0.0, hi=1e6),
        ParamSpec('sliding_mode.ks', 0.05, 'switching gain Ks (rad)', 'rad', lo=0.0, hi=10.0),
        ParamSpec('sliding_mode.phi', 0.01, 'boundary layer thickness phi (rad/s)', 'rad/s',
                  lo=0.0, hi=10.0),
        ParamSpec('sliding_mode.boundary', 'tanh', 'boundary layer', choices=('sat', 'tanh')),
    )
    PARAMS = HeadingLaw.PARAMS + GAINS
    BANDWIDTH = ('sliding_mode.lambda',)

    def __init__(self, model, delta_max, delta_rate_max=math.inf, lam: float = 0.05,
                 kd: float = 20.0, ks: float = 0.05, phi: float = 0.01,
                 boundary: str = 'tanh', tau_wind: float = 0.0, **kw):
        super().__init__(model, delta_max, delta_rate_max, **kw)
        self.lam = number('lambda', lam, 0.0, lo_open=True)
        self.kd = number('kd', kd, 0.0, lo_open=True)
        self.ks = number('ks', ks, 0.0)
        self.phi = number('phi', phi, 0.0, lo_open=True)
        self.sw = _switch(boundary)
        self.boundary = boundary
        self.tau_wind = number('tau_wind', tau_wind)

    def _raw(self, e, r, r_d, r_d_dot, v):
        m = self.model
        lam = self.lam
        s = (r - r_d) + 2.0 * lam * e + lam * lam * self.xi
        v_r = r - s
        v_r_dot = r_d_dot - 2.0 * lam * (r - r_d) - lam * lam * e
        K = abs(m.K)
        return (m.T / K * v_r_dot + (m.n3 * r * r + m.n1) * v_r / K - self.tau_wind / K
                - self.kd * s - self.ks * self.sw(s / self.phi))

    def _integrand(self, e, r, r_d, v):
        return e

    def sliding_variable(self, e: float, r: float, r_d: float) -> float:
        """s of (13.568) with the current integral state."""
        return (r - r_d) + 2.0 * self.lam * e + self.lam ** 2 * self.xi

    def describe(self):
        return {'lambda': self.lam, 'Kd': self.kd, 'Ks': self.ks, 'phi': self.phi,
                'boundary': self.boundary}


@HEADING_LAWS.register
class SlidingModeEigenLaw(HeadingLaw):
    """Sliding mode by eigenvalue decomposition (13.585)-(13.612) on x = [v, r, psi].

    k = [k1, k2, 0] places the sway-yaw poles ``poles`` (13.596)-(13.597); h is the
    eigenvector of A_c^T for the zero eigenvalue (13.598), scaled so that h^T b > 0, and

        delta = -k1 v - k2 r + [h2 r_d_dot + h3 r_d - eta sw(s / phi)] / (h1 b1 + h2 b2)

    with s = h1 v + h2 (r - r_d) + h3 e (13.607), (13.610).
    """

    name = 'sliding_mode_eigen'
    GAINS = (
        ParamSpec('sliding_mode_eigen.poles', [-0.1, -0.1],
                  'sway-yaw closed-loop poles (rad/s, < 0)', 'rad/s',
                  validator=lambda v: None if len(v) == 2 else 'needs 2 values'),
        ParamSpec('sliding_mode_eigen.eta', 0.002, 'switching gain eta (rad/s)', 'rad/s',
                  lo=0.0, hi=10.0),
        ParamSpec('sliding_mode_eigen.phi', 0.02, 'boundary layer thickness phi (rad)', 'rad',
                  lo=0.0, hi=10.0),
        ParamSpec('sliding_mode_eigen.boundary', 'sat', 'boundary layer',
                  choices=('sat', 'tanh')),
    )
    PARAMS = HeadingLaw.PARAMS + GAINS

    @classmethod
    def gain_kwargs(cls, values: dict) -> dict:
        kw = super().gain_kwargs(values)
        kw['poles'] = tuple(kw['poles'])
        return kw

    def __init__(self, model, delta_max, delta_rate_max=math.inf, poles=(-0.1, -0.1),
                 eta: float = 0.002, phi: float = 0.02, boundary: str = 'sat', **kw):
        super().__init__(model, delta_max, delta_rate_max, **kw)
        A, B, _ = model.state_space
        p = np.asarray(poles, dtype=float).ravel()
        if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p >= 0):
            raise ValueError(f'sliding_mode_eigen: two negative poles needed, got {poles}')
        self.poles = p
        self.eta = number('eta', eta, 0.0, lo_open=True)
        self.phi = number('phi', phi, 0.0, lo_open=True)
        self.sw = _switch(boundary)
        self.boundary = boundary
        k12 = acker(model.A, model.b, p)
        self.k = np.array([k12[0], k12[1], 0.0])
        Ac = A - B @ self.k[None, :]
        w, V = np.linalg.eig(Ac.T)
        i = int(np.argmin(np.abs(w)))
        if abs(w[i]) > 1e-9 * max(1.0, np.abs(w).max()):
            raise ValueError('sliding_mode_eigen: A_c has no zero eigenvalue')
        h = np.real(V[:, i])
        hb = float(h @ B.ravel())
        if abs(hb) < 1e-12 * np.linalg.norm(h) * np.linalg.norm(B):
            raise ValueError('sliding_mode_eigen: h^T b = 0, the surface is not reachable')
        # scale: h3 = 1 (s in heading units), then flip so that h^T b > 0
        if abs(h[2]) < 1e-12:
            raise ValueError('sliding_mode_eigen: h3 = 0, heading not on the surface')
        h = h / h[2]
        self.h = h
        self.hb = float(h @ B.ravel())
        self.Ac = Ac

    def _raw(self, e, r, r_d, r_d_dot, v):
        h, k = self.h, self.k
        s = h[0] * v + h[1] * (r - r_d) + h[2] * e
        u = -k[0] * v - k[1] * r + (h[1] * r_d_dot + h[2] * r_d
                                    - self.eta * self.sw(s / self.phi)) / self.hb
        return self.model.sign * u    # the sign of b is in the model; undo the base flip

    def describe(self):
        return {'k': self.k.tolist(), 'h': self.h.tolist(), 'eta': self.eta, 'phi': self.phi}
