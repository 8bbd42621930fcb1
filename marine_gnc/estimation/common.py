"""Shared discretization pieces of the DP observers (Kalman filter and passive observer).

Both observers freeze the heading over a step, so that their model is linear with constant
coefficients, and discretize it exactly (zero-order hold for the inputs, Van Loan (1978) for
the process noise). Their states mix units far apart (bias in N and N m, about 1e5-1e7,
against velocities of 0.1 m/s), and the matrix exponential of such a model, or of its Van Loan
matrix with a large noise intensity, loses the small blocks (``scipy.linalg.expm`` scales by
the norm of the whole matrix and pivots across the blocks). The functions here first apply a
diagonal similarity x = T x_s (the bias expressed as an acceleration), which changes nothing
in exact arithmetic:

    e^{A dt} = T e^{T^-1 A T dt} T^-1,
    int_0^dt e^{As} Qc e^{A^T s} ds = T [int_0^dt e^{A_s s} Qc_s e^{A_s^T s} ds] T,
    Qc_s = T^-1 Qc T^-1,

and normalize Qc_s to a unit largest entry (Q_d is linear in Qc).

The heading enters the observer models only through the rotation R(psi) of the North/East
pairs; :func:`rot2_split` gives the decomposition of a rotated diagonal pair that both
observers use where the horizontal noise or gain is not isotropic, and
:func:`rotation_basis` that of a whole rotated matrix S X S^T into fixed matrices weighted
by 1, cos psi, sin psi and their products (:func:`rotation_weights`), so that a cached
discretization is rotated to the heading with one product.

Pure numpy/scipy, no ROS.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
import math
from typing import Callable, Hashable, Sequence, TypeVar

import numpy as np
from scipy.linalg import expm

from marine_gnc.core.kinematics import remove_lever_arm
from marine_gnc.core.validation import finite_array, finite_scalar

_T = TypeVar('_T')


def cached(cache: OrderedDict, key: Hashable, make: Callable[[], _T], size: int = 32) -> _T:
    """``cache[key]``, made by ``make()`` on a miss; beyond ``size`` entries the least
    recently used one goes (the observers' discretizations per step length, mask, heading)."""
    hit = cache.get(key)
    if hit is not None:
        cache.move_to_end(key)
        return hit
    hit = cache[key] = make()
    if len(cache) > size:
        cache.popitem(last=False)
    return hit


def scaled_expm(A: np.ndarray, B: np.ndarray, dt: float, tx: np.ndarray,
                tu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Phi = e^{A dt} and Gamma = int_0^dt e^{As} ds B (zero-order hold), in scaled form.

    One exponential of the augmented matrix [[A_s, B_s], [0, 0]] dt with A_s = T^-1 A T and
    B_s = T^-1 B U (T = diag(tx), U = diag(tu) the input scales), unscaled afterwards.

    Parameters
    ----------
    A : numpy.ndarray
        n x n system matrix.
    B : numpy.ndarray
        n x m input matrix.
    dt : float
        Step (s).
    tx, tu : numpy.ndarray
        Positive state (n) and input (m) scales: x = diag(tx) x_s, u = diag(tu) u_s.

    Returns
    -------
    (Phi, Gamma) : numpy.ndarray
    """
    n, m = B.shape
    Z = np.zeros((n + m, n + m))
    Z[:n, :n] = A * (tx[None, :] / tx[:, None])
    Z[:n, n:] = B * (tu[None, :] / tx[:, None])
    E = expm(Z * dt)
    Phi = E[:n, :n] * (tx[:, None] / tx[None, :])
    Gam = E[:n, n:] * (tx[:, None] / tu[None, :])
    return Phi, Gam


def scaled_van_loan(A: np.ndarray, Qcs: tuple[np.ndarray, ...], dt: float,
                    tx: np.ndarray) -> list[np.ndarray]:
    """Q_d = int_0^dt e^{As} Qc e^{A^T s} ds for each Qc of ``Qcs`` (Van Loan, scaled).

    Van Loan (1978): the exponential of [[-A_s, Qc_s / q], [0, A_s^T]] dt gives, with
    Phi_s = E_22^T, Q_d = q T Phi_s E_12 T. Q_d is linear in Qc, so Qc may be indefinite
    (a difference of two intensities) and the scale q (the largest entry of Qc_s) is undone
    afterwards.

    Parameters
    ----------
    A : numpy.ndarray
        n x n system matrix.
    Qcs : tuple of numpy.ndarray
        Symmetric n x n continuous noise intensities.
    dt : float
        Step (s).
    tx : numpy.ndarray
        Positive state scales (x = diag(tx) x_s).

    Returns
    -------
    list of numpy.ndarray
        Q_d per Qc, symmetric.
    """
    n = A.shape[0]
    As = A * (tx[None, :] / tx[:, None])
    out = []
    for Qc in Qcs:
        Qs = Qc / np.outer(tx, tx)
        q = np.abs(Qs).max()
        if q == 0.0:
            out.append(np.zeros((n, n)))
            continue
        C = np.zeros((2 * n, 2 * n))
        C[:n, :n] = -As
        C[:n, n:] = Qs / q
        C[n:, n:] = As.T
        E = expm(C * dt)
        Qd = (E[n:, n:].T @ E[:n, n:]) * (q * np.outer(tx, tx))
        out.append(0.5 * (Qd + Qd.T))
    return out


def rot2_split(a: float, b: float, psi: float) -> tuple[float, float, float]:
    """R(psi)^T diag(a, b) R(psi) = m I + d (cos 2psi J - sin 2psi K), for the 2x2 R(psi).

    With J = diag(1, -1), K = [[0, 1], [1, 0]], m = (a + b) / 2 and d = (a - b) / 2:

        R^T diag(a, b) R = [[m + d cos 2psi, -d sin 2psi], [-d sin 2psi, m - d cos 2psi]]

    (R = [[c, -s], [s, c]], the North/East part of R(psi) in (13.540)).

    Returns
    -------
    (m, d cos 2psi, -d sin 2psi) : float
        The weights of I, J and K.
    """
    d = 0.5 * (a - b)
    return 0.5 * (a + b), d * math.cos(2.0 * psi), -d * math.sin(2.0 * psi)


def rotation_weights(psi: float) -> np.ndarray:
    """The weights w(psi) = (1, c, s, c^2, s^2, c s), c = cos psi, s = sin psi, of the
    matrices of :func:`rotation_basis`."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array((1.0, c, s, c * c, s * s, c * s))


def rotation_basis(X: np.ndarray, pairs: Sequence[tuple[int, int]],
                   both_sides: bool = True) -> np.ndarray:
    """The six matrices X_k of S X S^T = sum_k w_k(psi) X_k (or of S X: ``both_sides`` False).

    S = S(psi) is the identity with the 2x2 rotation R(psi) = [[c, -s], [s, c]] on each
    index pair (i, j) of ``pairs`` (S[i, i] = S[j, j] = c, S[i, j] = -s, S[j, i] = s), and
    w = :func:`rotation_weights`. With S = S_0 + c S_c + s S_s (S_0 the identity off the
    pairs, S_c on them, S_s the +-1 of the sines):

        S X S^T = S_0 X S_0^T + c (S_c X S_0^T + S_0 X S_c^T) + s (S_s X S_0^T + S_0 X S_s^T)
                  + c^2 S_c X S_c^T + s^2 S_s X S_s^T + c s (S_c X S_s^T + S_s X S_c^T),

    an identity, and each X_k is X with entries picked and signed (each row of S_0, S_c,
    S_s has at most one +-1; the c s term adds two such entries). Rotating a fixed matrix
    to a heading is then one vector-matrix product of w with the stacked X_k instead of two
    matrix products per matrix: the Kalman filter rotates its cached vessel-parallel
    discretization to the measured heading every step.

    Parameters
    ----------
    X : numpy.ndarray
        n x m matrix (n x n when ``both_sides``).
    pairs : sequence of (int, int)
        The rotated index pairs (disjoint).
    both_sides : bool
        S X S^T (True) or S X (False: only the c and s weights are used).

    Returns
    -------
    numpy.ndarray
        6 x n x m, the X_k in the order of the weights.
    """
    n = X.shape[0]
    S0, Sc, Ss = np.eye(n), np.zeros((n, n)), np.zeros((n, n))
    for i, j in pairs:
        S0[i, i] = S0[j, j] = 0.0
        Sc[i, i] = Sc[j, j] = 1.0
        Ss[i, j], Ss[j, i] = -1.0, 1.0
    if not both_sides:
        Z = np.zeros_like(X)
        return np.stack((S0 @ X, Sc @ X, Ss @ X, Z, Z, Z))

    def side(L, Rt):
        return L @ X @ Rt.T
    return np.stack((side(S0, S0), side(Sc, S0) + side(S0, Sc), side(Ss, S0) + side(S0, Ss),
                     side(Sc, Sc), side(Ss, Ss), side(Sc, Ss) + side(Ss, Sc)))


def design_model(M, D, antenna) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An observer's design model checked: M, D finite 3x3 (M positive definite), the GNSS
    antenna lever arm a finite 2- or 3-vector; ValueError with the reason."""
    M = np.array(M, dtype=float)
    D = np.array(D, dtype=float)
    for name, a in (('M', M), ('D', D)):
        if a.shape != (3, 3) or not np.all(np.isfinite(a)):
            raise ValueError(f'{name} must be a finite 3x3 matrix, got shape {a.shape}')
    if np.any(np.linalg.eigvalsh(0.5 * (M + M.T)) <= 0):
        raise ValueError('M must be positive definite')
    ant = np.array(antenna, dtype=float).ravel()
    if ant.shape not in ((2,), (3,)) or not np.all(np.isfinite(ant)):
        raise ValueError(f'antenna must be a finite 2- or 3-vector, got {antenna!r}')
    return M, D, ant


@dataclass
class MeasurementCounters:
    """Measurement book-keeping both DP observers keep (each adds its last test values)."""

    position_accepted: int = 0
    position_rejected: int = 0
    heading_accepted: int = 0
    heading_rejected: int = 0
    resets: int = 0
    _consecutive: dict = field(default_factory=lambda: {'position': 0, 'heading': 0})


class PositionWatch:
    """What both DP observers report of their measurement history (mixin): the
    dead-reckoning flag and the counters of :meth:`state_dict`.

    Needs ``initialized``, ``position_age``, ``params.dead_reckoning_after`` and
    ``counters`` (accepted/rejected positions and headings, resets).
    """

    @property
    def dead_reckoning(self) -> bool:
        """True when no position was accepted for ``dead_reckoning_after`` seconds."""
        return self.initialized and self.position_age > self.params.dead_reckoning_after

    def _watch_state(self) -> dict:
        c = self.counters
        return {
            'initialized': self.initialized, 'dead_reckoning': self.dead_reckoning,
            'position_age': self.position_age,
            'position_accepted': c.position_accepted, 'position_rejected': c.position_rejected,
            'heading_accepted': c.heading_accepted, 'heading_rejected': c.heading_rejected,
            'resets': c.resets,
        }

    def _take_model(self, M, D, antenna) -> None:
        """Check the design model (:func:`design_model`) and keep M, D and the antenna's
        horizontal lever arm ``r_ant``."""
        M, D, ant = design_model(M, D, antenna)
        self.M, self.D = M, D
        self.r_ant = ant[:2].copy()

    def _step_inputs(self, tau, dt, psi_meas) -> tuple | None:
        """``predict``'s inputs checked (ValueError, state unchanged); the clock ``time``
        advanced by dt. None when there is nothing to integrate (dt = 0, or not yet
        initialized), else (tau, dt, psi_meas)."""
        tau = finite_array('tau', tau, (3,))
        dt = finite_scalar('dt', dt)
        if dt < 0:
            raise ValueError(f'dt: must be >= 0, got {dt}')
        if psi_meas is not None:
            psi_meas = finite_scalar('psi_meas', psi_meas)
        if dt == 0.0:
            return None
        self.time += dt
        if not self.initialized:
            return None
        return tau, dt, psi_meas

    def _position_fix(self, p_ant_ned, psi_meas) -> tuple[np.ndarray, float, bool]:
        """(z, psi_meas, first): the antenna fix with the lever arm removed and the heading
        as a float; ``first`` when the fix initialized the observer (counted accepted)."""
        z = remove_lever_arm(p_ant_ned, psi_meas, self.r_ant)
        psi_meas = float(psi_meas)
        if not self.initialized:
            self.initialize([z[0], z[1], psi_meas])
            self.counters.position_accepted += 1
            return z, psi_meas, True
        return z, psi_meas, False
