"""Wave-frequency (WF) motion and mean wave drift (Fossen Section 8.2 and 11.3.6).

The WF motion eta_w = [N_w, E_w, psi_w] is modelled per DOF by the linear second-order
wave-response model

    h(s) = K_w s / (s^2 + 2 lambda w0 s + w0^2)

driven by unit white noise (Fossen Section 8.2, the WF part of the DP model of 11.3.6),
with w0 the peak frequency 2 pi / Tp of the sea state. Its stationary variance is
K_w^2 / (4 lambda w0), so K_w = sigma sqrt(4 lambda w0) for a wanted standard deviation
sigma. sigma per DOF is a response factor (m or rad per metre Hs) times Hs: a stand-in for
the vessel's RAOs integrated over the spectrum.

The model is discretized exactly (zero-order-hold transition, Van Loan for the noise).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.linalg import expm


class WaveMotion:
    """WF motion generator in NED (surge/North, sway/East, yaw).

    Parameters
    ----------
    Hs : float
        Significant wave height (m).
    Tp : float
        Peak period (s).
    damping : float
        Relative damping lambda of the wave-response model (about 0.1 for JONSWAP).
    response : sequence of 3 floats
        Standard deviation of the WF motion per metre Hs: (m/m, m/m, rad/m).
    dt : float
        Step of the generator (s).
    """

    def __init__(self, Hs: float = 2.5, Tp: float = 9.0, damping: float = 0.1,
                 response=(0.2, 0.2, math.radians(0.24)), dt: float = 0.05):
        if Hs < 0 or not Tp > 0 or not damping > 0 or not dt > 0:
            raise ValueError('WaveMotion needs Hs >= 0, Tp > 0, damping > 0, dt > 0')
        self.Hs, self.Tp, self.damping, self.dt = Hs, Tp, damping, dt
        self.response = np.asarray(response, dtype=float)
        self.x = np.zeros((3, 2))      # per DOF: (xi_1, xi_2), eta_w = xi_2
        self._build()

    @property
    def w0(self) -> float:
        """Peak frequency (rad/s)."""
        return 2.0 * math.pi / self.Tp

    @property
    def sigma(self) -> np.ndarray:
        """Stationary standard deviation of eta_w per DOF."""
        return self.response * self.Hs

    def _build(self) -> None:
        w0, lam, dt = self.w0, self.damping, self.dt
        A = np.array([[0.0, 1.0], [-w0 * w0, -2.0 * lam * w0]])
        self.Ad = expm(A * dt)
        # Van Loan: noise enters the second state with unit intensity, scaled per DOF below.
        G = np.array([[0.0], [1.0]])
        n = 2
        Mx = np.zeros((2 * n, 2 * n))
        Mx[:n, :n] = -A
        Mx[:n, n:] = G @ G.T
        Mx[n:, n:] = A.T
        E = expm(Mx * dt)
        Qd = E[n:, n:].T @ E[:n, n:]
        Qd = 0.5 * (Qd + Qd.T)
        self.Ld = np.linalg.cholesky(Qd + 1e-18 * np.eye(2))
        self.Kw = self.sigma * math.sqrt(4.0 * lam * w0)
        self._floats = (self.Ad.ravel().tolist(), self.Ld.ravel().tolist(), self.Kw.tolist())

    def set_sea_state(self, Hs: float, Tp: float) -> None:
        """Change Hs and Tp live; the WF state is kept so the motion stays continuous."""
        if Hs < 0 or not Tp > 0:
            raise ValueError('Hs must be >= 0 and Tp > 0')
        self.Hs, self.Tp = Hs, Tp
        self._build()

    def step(self, rng: np.random.Generator) -> np.ndarray:
        """Advance one step ``dt`` and return eta_w."""
        self.step_floats(rng)
        return self.eta_w

    #: standard normal draws a step takes (two per DOF)
    DRAWS = 6

    def step_floats(self, rng: np.random.Generator) -> None:
        """Advance one step: x_i <- Ad x_i + Kw_i Ld n_i per DOF i, n_i ~ N(0, I_2).

        In Python floats (a dozen numpy calls on 2-vectors cost more than the arithmetic);
        the same draws in the same order as ``rng.standard_normal((3, 2))``.
        """
        self.advance(rng.standard_normal(self.DRAWS).tolist())

    def advance(self, n: Sequence[float]) -> None:
        """:meth:`step_floats` with its :attr:`DRAWS` draws given (n_0 of the first DOF,
        its n_1, then the next DOF's), as ``step_floats`` takes them from the generator."""
        (a00, a01, a10, a11), (l00, l01, l10, l11), kw = self._floats
        x = self.x.tolist()
        for i, k in enumerate(kw):
            n0, n1 = n[2 * i], n[2 * i + 1]
            x0, x1 = x[i]
            x[i] = (a00 * x0 + a01 * x1 + (n0 * l00 + n1 * l01) * k,
                    a10 * x0 + a11 * x1 + (n0 * l10 + n1 * l11) * k)
        self.x = np.array(x)

    def step_reference(self, rng: np.random.Generator) -> None:
        """:meth:`step_floats` in matrix form, the oracle of the float path (issue 23):
        x_i <- Ad x_i + Kw_i Ld n_i per DOF, n = rng.standard_normal((3, 2)) (the same
        draws); the discrete linear wave model of (8.115) sampled exactly (Van Loan)."""
        n = rng.standard_normal((3, 2))
        self.x = np.array([self.Ad @ self.x[i] + self.Kw[i] * (self.Ld @ n[i])
                           for i in range(3)])

    @property
    def eta_w(self) -> np.ndarray:
        """WF motion [N_w, E_w, psi_w] (m, m, rad)."""
        return self.x[:, 1].copy()

    @property
    def eta_w_dot(self) -> np.ndarray:
        """Rate of the WF motion (noise-free part of the derivative)."""
        return np.array(self.eta_w_dot_floats())

    def eta_w_dot_floats(self) -> tuple[float, float, float]:
        """:attr:`eta_w_dot` as three floats: -w0^2 xi_1 - 2 lambda w0 xi_2 per DOF (the
        plant reads the yaw rate every period)."""
        w0, lam = self.w0, self.damping
        a, b = -w0 * w0, 2.0 * lam * w0
        (n1, n2), (e1, e2), (y1, y2) = self.x.tolist()
        return a * n1 - b * n2, a * e1 - b * e2, a * y1 - b * y2


def wave_drift_force(Hs: float, direction_from: float, psi: float,
                     coefficient: float = 2000.0) -> np.ndarray:
    """Mean second-order wave drift force [X, Y, 0] in BODY.

    A deliberately simple mean drift model: |F| = coefficient * Hs^2 (N/m^2) along the wave
    propagation direction; no yaw moment. It is part of the slowly varying bias b of (13.152)
    that the observer must estimate.
    """
    return np.array(wave_drift_force_floats(Hs, direction_from, psi, coefficient))


def wave_drift_force_floats(Hs: float, direction_from: float, psi: float,
                            coefficient: float = 2000.0) -> tuple[float, float, float]:
    """:func:`wave_drift_force` as three floats."""
    beta = direction_from + math.pi            # direction the waves travel to
    F = coefficient * Hs * Hs
    rel = beta - psi
    return F * math.cos(rel), F * math.sin(rel), 0.0
