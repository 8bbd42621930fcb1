"""Nomoto models of a rudder-steered ship identified from its linearized sway-yaw dynamics.

The linear sway-yaw model x = [v, r], x_dot = A x + b delta (the first two states of
(13.97)-(13.99), Fossen 2021 Section 7.2; here from the 4-DOF model with roll residualized,
see :func:`sway_yaw_residualized`) has the yaw-rate transfer function

    r/delta(s) = K (1 + T3 s) / ((1 + T1 s)(1 + T2 s))          (Nomoto's second order)

with, for A = [[a11, a12], [a21, a22]], b = [b1, b2]:

    det A = a11 a22 - a12 a21,  K = (a21 b1 - a11 b2) / det A,
    T1 T2 = 1 / det A,  T1 + T2 = -(a11 + a22) / det A,  T3 = b2 / (a21 b1 - a11 b2).

The first-order model r/delta = K / (1 + T s) takes the equivalent time constant
T = T1 + T2 - T3 (Section 7.2), which matches the low-frequency part (and the slope of the
step response at large t). Nondimensional values (13.90)-(13.91): K' = K L / U, T' = T U / L.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from marine_gnc.models.linearize import rrd_form


@dataclass(frozen=True)
class NomotoParameters:
    """Nomoto gains and time constants at speed ``U`` (SI: K in 1/s, T in s)."""

    U: float
    L: float
    K: float
    T: float
    T1: float
    T2: float
    T3: float
    A: np.ndarray          # sway-yaw A (2x2), x = [v, r]
    b: np.ndarray          # sway-yaw b (2,)

    @property
    def K_prime(self) -> float:
        """K' = K L / U (13.91)."""
        return self.K * self.L / self.U

    @property
    def T_prime(self) -> float:
        """T' = T U / L (13.91)."""
        return self.T * self.U / self.L


def second_order(A: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float]:
    """K, T1, T2, T3 of r/delta for the sway-yaw model (A 2x2, b (2,)); T1 >= T2.

    Raises ValueError for an unstable or oscillatory model (real time constants needed).
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float).ravel()
    if A.shape != (2, 2) or b.shape != (2,):
        raise ValueError('A must be 2x2 and b of length 2')
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise ValueError('A and b must be finite')
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    tr = A[0, 0] + A[1, 1]
    if not (det > 0.0 and tr < 0.0):
        raise ValueError(f'sway-yaw model not stable (det A = {det:.3g}, tr A = {tr:.3g})')
    num0 = A[1, 0] * b[0] - A[0, 0] * b[1]
    K = num0 / det
    s1s2 = 1.0 / det                 # T1 T2
    ssum = -tr / det                 # T1 + T2
    disc = ssum ** 2 - 4.0 * s1s2
    if disc < 0.0:
        raise ValueError('sway-yaw poles are complex: no real Nomoto time constants')
    T1 = 0.5 * (ssum + math.sqrt(disc))
    T2 = s1s2 / T1
    T3 = b[1] / num0
    return float(K), float(T1), float(T2), float(T3)


def sway_yaw_residualized(A4: np.ndarray, B4: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sway-yaw model [v, r] of the 4-DOF model x = [v, p, r, phi] with roll residualized.

    Roll is fast next to yaw (0.22 rad/s against 0.01 rad/s for this ship), so it is
    eliminated by singular perturbation (p_dot = phi_dot = 0: quasi-static heel); this keeps
    the DC gain of r/delta exactly. With roll simply frozen (p = phi = 0) the container ship's
    sway-yaw model is straight-line unstable (det A < 0) while the 4-DOF model is stable:
    the heel in a turn stabilizes it.
    """
    A4 = np.asarray(A4, dtype=float)
    B4 = np.asarray(B4, dtype=float).reshape(4)
    slow, fast = [0, 2], [1, 3]
    A12 = A4[np.ix_(slow, fast)]
    A22 = A4[np.ix_(fast, fast)]
    A = A4[np.ix_(slow, slow)] - A12 @ np.linalg.solve(A22, A4[np.ix_(fast, slow)])
    b = B4[slow] - A12 @ np.linalg.solve(A22, B4[fast])
    return A, b


def identify(craft, U0: float, eps: float = 1e-6) -> NomotoParameters:
    """Nomoto K, T (first order) and K, T1, T2, T3 (second order) of ``craft`` at U0.

    From the numerical linearization in the form (13.134) at the straight-ahead trim
    (:func:`marine_gnc.models.linearize.rrd_form`), reduced to sway-yaw with
    :func:`sway_yaw_residualized`; the approximation (13.109) of the 4-DOF yaw dynamics.
    """
    A5, B5 = rrd_form(craft, U0, eps=eps)
    A, b = sway_yaw_residualized(A5[:4, :4], B5[:4, 0])
    K, T1, T2, T3 = second_order(A, b)
    return NomotoParameters(U=float(U0), L=float(craft.L), K=K, T=T1 + T2 - T3, T1=T1, T2=T2,
                            T3=T3, A=A, b=b)
