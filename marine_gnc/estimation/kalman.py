"""Discrete Kalman filter for dynamic positioning with wave filtering (Fossen (2011) §11.3.6).

The 15-state DP observer model, linear once the heading is frozen over a step (as industrial
DP filters do, linearizing about the measured heading):

    xi_dot    = A_w xi + E_w w_w            WF motion, A_w = [[0, I], [-Omega^2, -2 Lambda Omega]]
    eta_dot   = R(psi) nu                   LF position and heading in NED
    b_dot     = -T_b^-1 b + w_b             bias (slowly varying forces) in NED
    M nu_dot  = -D nu + R(psi)^T b + tau + M w_nu
    y         = eta + eta_w + v,            eta_w = [0 I] xi

This is the DP model (13.447)-(13.450) (eta_dot = R(psi) nu, M nu_dot + D nu = tau + R^T b,
y = eta + eta_w) with a Markov bias and the linear WF model of Fossen (2011) §11.3.6 added;
without the six WF states it is the observer model (13.157)-(13.159). state/bias is this b.

State order: x = [xi (6), eta (3), b (3), nu (3)].

Discretization. With psi frozen, the model in *vessel-parallel* coordinates
(eta_p = R^T eta, b_p = R^T b, (13.153)) does not depend on psi at all: A = S A_0 S^T with
S = blockdiag(I_6, R, R, I_3) orthogonal, R = R(psi) of (13.540). So the exact
zero-order-hold transition and input matrix are computed once per step length
(``scipy.linalg.expm``, cached) and only rotated per step: Phi = S Phi_0 S^T,
Gamma = S Gamma_0. The process noise of the NED model is Qc = diag(..., q_N, q_E, q_psi, ...)
on the bias, and

    Q_d = int_0^dt e^{As} Qc e^{A^T s} ds = S [int_0^dt e^{A_0 s} (S^T Qc S) e^{A_0^T s} ds] S^T.

- Isotropic bias noise (q_N = q_E, the default): S^T Qc S = Qc, so Q_d = S Q_d0 S^T with one
  cached Van Loan Q_d0. The rotation itself is one product per step: S X S^T is a fixed
  combination of 1, cos psi, sin psi and their squares and product
  (:func:`marine_gnc.estimation.common.rotation_basis`), so Phi, Q_d and Gamma come from the
  six cached basis matrices of Phi_0, Q_d0 and Gamma_0 weighted by those five numbers. This
  is far cheaper than the two matrix exponentials (Van Loan 30x30, augmented 18x18) the
  direct way needs every step, and than the products with S (bench/bench_kalman.py).
- q_N != q_E: the bias block of S^T Qc S is R^T diag(q_N, q_E) R = m I + d (cos 2psi J -
  sin 2psi K) (:func:`marine_gnc.estimation.common.rot2_split`), and Q_d is linear in Qc, so
  Q_d0(psi) = Q_d0(Qc with m on both axes) + d cos 2psi Q_J - d sin 2psi Q_K with the Van
  Loan integrals Q_J, Q_K of the constant matrices J, K on the bias block: three cached
  integrals per step length, still exact for every heading. This path discretizes in scaled
  coordinates (:mod:`marine_gnc.estimation.common`) so that the small blocks of Phi and Q_d
  keep their relative accuracy (1e-9 against a brute-force discretization of the NED model,
  test/unit/test_discretization.py).

Nothing else is rotated: the WF states are in NED with their own (any diagonal) noise, the
velocity noise is in BODY and the bias time constant is the same in all DOF.

The filter's state and covariance live in a filterpy :class:`filterpy.kalman.KalmanFilter`
(``kf.x``, ``kf.P``). Its steps are written out here where that is measurably cheaper, each
with the figure where it is done: the prediction (filterpy's products without its prior
copies) and the Joseph-form measurement updates (:func:`joseph_update`,
:func:`joseph_update_scalar`: H is a sum of unit rows, so (I - K H) P (I - K H)^T + K R K^T
is a few rank-m corrections instead of filterpy's general inverse, n x n products and deep
copies; the same in exact arithmetic, test/unit/test_kalman.py compares them). This module
adds what filterpy does not have: separate position and heading updates at their own rates,
a wrapped heading innovation, the GNSS lever arm, chi-square innovation gating and
dead-reckoning book-keeping.

Pure numpy/scipy/filterpy, no ROS.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, fields
import math
from typing import Sequence

from filterpy.kalman import KalmanFilter
import numpy as np
from scipy.linalg import expm
from scipy.stats import chi2

from marine_gnc.estimation.common import (cached, MeasurementCounters, PositionWatch,
                                          rot2_split, rotation_basis, rotation_weights,
                                          scaled_expm, scaled_van_loan)
from marine_gnc.core.kinematics import ssa
from marine_gnc.core.validation import finite_array, finite_scalar, vec3

#: Index slices of the state vector.
XI1 = slice(0, 3)
XI2 = slice(3, 6)     # eta_w
ETA = slice(6, 9)
BIAS = slice(9, 12)
NU = slice(12, 15)
NX = 15

#: flat indices in P of P_eta and P_nu, row by row (:meth:`DPKalmanFilter.published`)
_PUBLISHED_COV = np.array([i * NX + j for blk in (ETA, NU)
                           for i in range(NX)[blk] for j in range(NX)[blk]])
#: the measurement matrices H = E_a + E_b as the row pairs (a, b) (:func:`joseph_update`)
POSITION_ROWS = (slice(6, 8), slice(3, 5))     # y_N = N + N_w, y_E = E + E_w
HEADING_ROWS = (8, 5)                          # y_psi = psi + psi_w
#: the index pairs S = blockdiag(I_6, R(psi), R(psi), I_3) rotates (eta and bias North/East)
_ROTATED = ((6, 7), (9, 10))
#: the :class:`Counters` fields of a measurement kind: last NIS, accepted, rejected
_COUNTER_NAMES = {kind: (f'last_{kind}_nis', f'{kind}_accepted', f'{kind}_rejected')
                  for kind in ('position', 'heading')}


@dataclass
class KalmanParams:
    """Tuning of :class:`DPKalmanFilter`. Vectors are ordered (North/surge, East/sway, yaw).

    Attributes
    ----------
    wave_period : float
        Peak period Tp of the WF motion (s); omega_0 = 2 pi / Tp in all three DOF.
    wave_damping : float
        Relative damping lambda of the WF model (about 0.1, Fossen §8.2.4).
    wave_std : 3-vector
        Expected standard deviation of the WF motion (m, m, rad). Sets the intensity of w_w
        from the stationary variance of s / (s^2 + 2 lambda omega_0 s + omega_0^2):
        sigma^2 = q / (4 lambda omega_0).
    accel_noise : 3-vector
        Velocity process noise w_nu as an acceleration density (m/s^2/sqrt(s), rad/s^2/sqrt(s)):
        what the linear model misses (nonlinear damping, Coriolis, thrust error).
    bias_noise : 3-vector
        Bias random-walk density, expressed as acceleration like ``accel_noise``; the force
        density is this times the mean of M11 and M22 (North and East, so that equal values
        give a noise that is the same in every horizontal direction) and times M33 in yaw.
        The yaw value is the largest relative to the vessel's inertia because the tau the
        filter gets misses the thruster lag most in yaw (tuned on the dp_demo closed loop:
        heading RMS 0.27 deg with 5e-6, 0.13 deg with 2e-5, WF power ratio in heading
        0.0035). North and East may differ (the discretization is exact for any values, see
        the module notes; equal values take the cheaper cached path).
    bias_time_constant : float
        T_b (s) of the first-order Markov bias, the same in all DOF; ``math.inf`` makes the
        bias a random walk.
    position_std, heading_std : float
        Measurement noise of the GNSS position (m, each axis) and of the heading (rad).
    gate_probability : float
        Chi-square gate: an innovation whose NIS exceeds chi2.ppf(p, dim) is rejected.
    max_consecutive_rejections : int
        After this many rejections in a row of one measurement kind the filter accepts that
        the measurement, not the estimate, is right and re-initializes that part of the state
        (counted in ``resets``). 0 disables the reset.
    dead_reckoning_after : float
        Position age (s) after which :attr:`DPKalmanFilter.dead_reckoning` is true.
    init_velocity_std : float
        Initial standard deviation of u, v (m/s); r uses it divided by 50 m.
    init_bias_std : 3-vector
        Initial standard deviation of the bias, in acceleration units like ``bias_noise``.
    """

    wave_period: float = 9.0
    wave_damping: float = 0.1
    wave_std: Sequence[float] = (1.0, 1.0, math.radians(1.0))
    accel_noise: Sequence[float] = (2e-4, 2e-4, 2e-6)
    bias_noise: Sequence[float] = (5e-4, 5e-4, 2e-5)
    bias_time_constant: float = 1000.0
    position_std: float = 0.3
    heading_std: float = math.radians(0.1)
    gate_probability: float = 0.9999
    max_consecutive_rejections: int = 10
    dead_reckoning_after: float = 2.0
    init_velocity_std: float = 0.5
    init_bias_std: Sequence[float] = (0.05, 0.05, 5e-5)

    def validated(self) -> 'KalmanParams':
        """A copy with vectors as numpy arrays; raises ValueError naming the bad field."""
        def pos(name):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 \
                    or (math.isinf(v) and name != 'bias_time_constant') or math.isnan(v):
                raise ValueError(f'{name} must be a positive number, got {v!r}')
            return float(v)

        out = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in ('wave_period', 'wave_damping', 'bias_time_constant', 'position_std',
                     'heading_std', 'dead_reckoning_after', 'init_velocity_std'):
            out[name] = pos(name)
        for name in ('wave_std', 'accel_noise', 'bias_noise', 'init_bias_std'):
            a = vec3(name, getattr(self, name))
            if np.any(a <= 0):
                raise ValueError(f'{name} must be > 0, got {a.tolist()}')
            out[name] = a
        p = self.gate_probability
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 < p < 1.0:
            raise ValueError(f'gate_probability must be in (0, 1), got {p!r}')
        n = self.max_consecutive_rejections
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f'max_consecutive_rejections must be an int >= 0, got {n!r}')
        return KalmanParams(**out)


@dataclass
class Counters(MeasurementCounters):
    """Measurement book-keeping of :class:`DPKalmanFilter`."""

    last_position_nis: float = float('nan')
    last_heading_nis: float = float('nan')


def wave_model(omega0: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """A_w of the linear WF model xi_dot = A_w xi + E_w w (Fossen (2011) §8.2.4, §11.3.6).

    Parameters
    ----------
    omega0, lam : numpy.ndarray
        Peak frequencies (rad/s) and relative damping per DOF (3-vectors).
    """
    Om = np.diag(omega0)
    return np.block([[np.zeros((3, 3)), np.eye(3)],
                     [-Om @ Om, -2.0 * np.diag(lam) @ Om]])


def van_loan(A: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization Phi = e^{A dt}, Q_d = int_0^dt e^{As} Qc e^{A^T s} ds.

    Van Loan (1978): one matrix exponential of [[-A, Qc], [0, A^T]] dt.
    """
    n = A.shape[0]
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n] = -A
    C[:n, n:] = Qc
    C[n:, n:] = A.T
    E = expm(C * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def zoh_input(A: np.ndarray, B: np.ndarray, dt: float) -> np.ndarray:
    """Gamma = int_0^dt e^{As} ds B (zero-order hold), from the augmented exponential."""
    n, m = B.shape
    C = np.zeros((n + m, n + m))
    C[:n, :n] = A
    C[:n, n:] = B
    return expm(C * dt)[:n, n:]


def innovation_nis(y: np.ndarray, S: np.ndarray) -> float:
    """The normalized innovation squared y^T S^-1 y for a 2-vector y and 2x2 S.

    Written out on Python floats: np.linalg.solve costs more than the rest of the gate at
    this size (the 1-row NIS is y^2 / s).
    """
    (s00, s01), (s10, s11) = S.tolist()
    y0, y1 = y.tolist()
    return (s11 * y0 * y0 - (s01 + s10) * y0 * y1 + s00 * y1 * y1) / (s00 * s11 - s01 * s10)


def joseph_update(x: np.ndarray, P: np.ndarray, y: np.ndarray, c: np.ndarray, S: np.ndarray,
                  rows: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray]:
    """Kalman measurement update in Joseph form for two rows H = E_a + E_b.

    x+ = x + K y and P+ = (I - K H) P (I - K H)^T + K R K^T with K = P H^T S^-1, written
    out as rank-2 corrections (O(n^2 m) for m rows):

        P+ = P - K (H P) - (P H^T) K^T + K S K^T,      S = H P H^T + R,

    equal in exact arithmetic for any gain and any P, without the n x n products of I - K H.
    For this H (E_a the rows of the identity at a), H P = P[a] + P[b] and
    P H^T = P[:, a] + P[:, b].

    Written here instead of filterpy's ``KalmanFilter.update(z, R, H)``, which forms the
    same Joseph form with a general inverse of S, the two n x n products with I - K H and
    deep copies: 5.1 us against 12.7 us for the 2-row update of 15 states (timeit, best of
    7 interleaved rounds, gate excluded); test/unit/test_kalman.py checks that the two agree
    to round-off.

    Parameters
    ----------
    x, P : numpy.ndarray
        State (n) and covariance (n x n).
    y : numpy.ndarray
        Innovation z - H x (2).
    c, S : numpy.ndarray
        P H^T (n x 2) and H P H^T + R (2 x 2), as the gate computed them.
    rows : (slice, slice)
        a and b.

    Returns
    -------
    (x+, P+) : numpy.ndarray
        New arrays; x and P are not changed.
    """
    a, b = rows
    (s00, s01), (s10, s11) = S.tolist()
    det = s00 * s11 - s01 * s10
    # ndarray.dot: np.dot's product without its dispatch layer (the same bits, 0.2 us less)
    K = c.dot(np.array(((s11 / det, -s01 / det), (-s10 / det, s00 / det))))     # c S^-1
    r = P[a] + P[b]                                                  # H P
    P_new = P + K.dot(S.dot(K.T) - r) - c.dot(K.T)
    return x + K.dot(y), P_new


def joseph_update_scalar(x: np.ndarray, P: np.ndarray, y: float, c: np.ndarray, s: float,
                         rows: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`joseph_update` for one row H = e_i^T + e_j^T, on vectors and a scalar S.

    P+ = P + k (s k - r)^T - c k^T with k = c / s and r = H P = P[i] + P[j], the two outer
    products as one n x 2 by 2 x n product (3.0 us against 3.7 us for two broadcast outer
    products, timeit). Instead of filterpy's ``KalmanFilter.update`` (see
    :func:`joseph_update`): 4.1 us against 11.8 us for 15 states (timeit, best of 7
    interleaved rounds, gate excluded).

    The arguments and result are :func:`joseph_update`'s, for one row: the innovation ``y``
    (wrapped where the measurement is an angle) and ``s`` = H P H^T + R floats, ``c`` =
    P H^T a vector, ``rows`` the indices (i, j).
    """
    i, j = rows
    k = c / s
    r = P[i] + P[j]                                                  # H P
    return x + k * y, P + np.array((k, -c)).T.dot(np.array((s * k - r, k)))     # (.dot: above)


class DPKalmanFilter(PositionWatch):
    """15-state DP Kalman filter with wave filtering, bias and gating (Fossen (2011) §11.3.6).

    Parameters
    ----------
    M, D : array_like
        3x3 mass (M = M_RB + M_A) and linear damping matrices of the vessel.
    params : KalmanParams, optional
        Tuning; defaults suit the supply vessel of Example 13.4 in a 9 s sea.
    antenna : array_like, optional
        GNSS antenna lever arm r_ant in base_link_frd (x, y used; z ignored in 3 DOF).

    Notes
    -----
    Call :meth:`predict` at the filter rate with the commanded tau, then
    :meth:`update_heading` / :meth:`update_position` when those measurements arrive. The
    filter initializes itself from the first position measurement (which carries a heading).
    """

    def __init__(self, M, D, params: KalmanParams | None = None, antenna=(0.0, 0.0, 0.0)):
        self._take_model(M, D, antenna)
        self.params = (params or KalmanParams()).validated()
        self._build_model()
        self._cache: OrderedDict = OrderedDict()
        self._last_step: tuple = (None, None)      # (step key, basis) of :meth:`_discrete`
        self._S = np.eye(NX)
        self.kf = KalmanFilter(dim_x=NX, dim_z=3, dim_u=3)
        self.kf.x = np.zeros(NX)
        self.kf.P = self.P0.copy()
        self.initialized = False
        self.counters = Counters()
        self.position_age = math.inf
        self.time = 0.0
        self._gate = {1: chi2.ppf(self.params.gate_probability, 1),
                      2: chi2.ppf(self.params.gate_probability, 2)}
        self._R_pos = np.eye(2) * self.params.position_std ** 2
        self._R_hdg = self.params.heading_std ** 2

    # ------------------------------------------------------------------ model
    def _build_model(self) -> None:
        """Vessel-parallel A_0, B, continuous process noise Qc and initial covariance P0."""
        p = self.params
        w0 = 2.0 * math.pi / p.wave_period
        omega0 = np.full(3, w0)
        lam = np.full(3, p.wave_damping)
        Minv = np.linalg.inv(self.M)
        A = np.zeros((NX, NX))
        A[0:6, 0:6] = wave_model(omega0, lam)
        A[ETA, NU] = np.eye(3)                          # eta_p_dot = nu
        if math.isfinite(p.bias_time_constant):
            A[BIAS, BIAS] = -np.eye(3) / p.bias_time_constant
        A[NU, BIAS] = Minv                              # R^T b = b_p
        A[NU, NU] = -Minv @ self.D
        B = np.zeros((NX, 3))
        B[NU, :] = Minv
        q_w = p.wave_std ** 2 * 4.0 * lam * omega0      # sigma^2 = q / (4 lambda omega0)
        m_h = 0.5 * (self.M[0, 0] + self.M[1, 1])
        force_scale = np.array([m_h, m_h, self.M[2, 2]])
        q_b = (p.bias_noise * force_scale) ** 2
        Qc = np.zeros((NX, NX))
        Qc[XI2, XI2] = np.diag(q_w)
        Qc[BIAS, BIAS] = np.diag(q_b)
        Qc[NU, NU] = np.diag(p.accel_noise ** 2)
        self._A0, self._B, self._Qc = A, B, Qc
        # the rotation trick needs S^T Qc S = Qc, i.e. the same bias noise North and East
        self._isotropic = bool(q_b[0] == q_b[1])
        self._q_bh = (float(q_b[0]), float(q_b[1]))
        self._tx = np.ones(NX)
        self._tx[BIAS] = force_scale            # bias as an acceleration in the scaled model
        self._tu = force_scale.copy()           # tau likewise
        # Initial covariance: stationary WF covariance (the Lyapunov solution of the 2x2 model
        # per DOF), measurement-level uncertainty on eta, configured velocity and bias.
        P0 = np.zeros((NX, NX))
        for i in range(3):
            P0[i, i] = p.wave_std[i] ** 2 / w0 ** 2     # xi1 = integral of eta_w
            P0[3 + i, 3 + i] = p.wave_std[i] ** 2
        P0[6, 6] = P0[7, 7] = p.position_std ** 2 + p.wave_std[0] ** 2
        P0[8, 8] = p.heading_std ** 2 + p.wave_std[2] ** 2
        P0[BIAS, BIAS] = np.diag((p.init_bias_std * force_scale) ** 2)
        P0[NU, NU] = np.diag([p.init_velocity_std ** 2] * 2 + [(p.init_velocity_std / 50) ** 2])
        self.P0 = P0

    def _discrete(self, dt: float) -> np.ndarray:
        """The heading basis of Phi, Q_d and Gamma for step dt (LRU-cached): 6 x 495, row k
        the matrices X_k of :func:`rotation_basis` of Phi_0, Q_d0 and Gamma_0 of the
        vessel-parallel model, flattened side by side (225 + 225 + 45 columns).

        The last step length's basis is kept beside the cache: the loops step by the same
        dt nearly every time, and the cache look-up cost more than the rotation's product.
        """
        key = round(dt * 1e9)
        if key == self._last_step[0]:
            return self._last_step[1]

        def make():
            Phi, Qd = van_loan(self._A0, self._Qc, dt)
            parts = (rotation_basis(Phi, _ROTATED), rotation_basis(Qd, _ROTATED),
                     rotation_basis(zoh_input(self._A0, self._B, dt), _ROTATED, False))
            return np.concatenate([b.reshape(6, -1) for b in parts], axis=1)
        self._last_step = (key, cached(self._cache, key, make))
        return self._last_step[1]

    def _discrete_general(self, dt: float) -> tuple[np.ndarray, ...]:
        """Phi_0, Gamma_0 and the Van Loan integrals Q_m, Q_J, Q_K for q_N != q_E (cached).

        Q_m is Q_d0 for the bias noise m = (q_N + q_E) / 2 on both horizontal axes; Q_J and
        Q_K are the integrals of the unit intensities J = diag(1, -1) and K = [[0, 1], [1, 0]]
        on the North/East bias (see :meth:`discretize`). All from the scaled model.
        """
        def make():
            A, tx = self._A0, self._tx
            Phi, Gam = scaled_expm(A, self._B, dt, tx, self._tu)
            Qm = self._Qc.copy()
            Qm[9, 9] = Qm[10, 10] = 0.5 * (self._q_bh[0] + self._q_bh[1])
            QJ = np.zeros((NX, NX))
            QJ[9, 9], QJ[10, 10] = 1.0, -1.0
            QK = np.zeros((NX, NX))
            QK[9, 10] = QK[10, 9] = 1.0
            return (Phi, Gam) + tuple(scaled_van_loan(A, (Qm, QJ, QK), dt, tx))
        return cached(self._cache, ('general', round(dt * 1e9)), make)

    def discretize(self, dt: float, psi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phi, Gamma, Q_d of the 15-state model with R(psi) frozen over dt.

        Phi = S Phi_0 S^T, Gamma = S Gamma_0 with S = blockdiag(I_6, R(psi), R(psi), I_3),
        exact because A = S A_0 S^T. Q_d = S Q_d0 S^T, where Q_d0 is the vessel-parallel
        integral of S^T Qc S: Qc itself for the same bias noise North and East; otherwise
        Q_m + d cos 2psi Q_J - d sin 2psi Q_K, d = (q_N - q_E) / 2 (exact by linearity of
        Q_d in Qc, see the module notes).
        """
        if self._isotropic:
            # one product with the cached basis instead of the five products S Phi_0 S^T,
            # S Q_d0 S^T, S Gamma_0 and the symmetrization of Q_d: 1.9 us against 7.5 us a
            # call (timeit, best of 7, discretize(0.1, 0.3) of the default filter)
            # the column blocks of _discrete (Phi, Q_d, Gamma) as 33 rows of 15: one reshape
            # and row slices (contiguous views) instead of three reshapes
            out = rotation_weights(psi).dot(self._discrete(dt)).reshape(33, NX)
            return out[:NX], out[2 * NX:].reshape(NX, 3), out[NX:2 * NX]
        Phi0, Gam0, Qm, QJ, QK = self._discrete_general(dt)
        _, wJ, wK = rot2_split(self._q_bh[0], self._q_bh[1], psi)
        Qd0 = Qm + wJ * QJ + wK * QK
        c, s = math.cos(psi), math.sin(psi)
        S = self._S
        S[6, 6] = S[7, 7] = S[9, 9] = S[10, 10] = c
        S[6, 7] = S[9, 10] = -s
        S[7, 6] = S[10, 9] = s
        Phi = S @ Phi0 @ S.T
        Qd = S @ Qd0 @ S.T
        return Phi, S @ Gam0, 0.5 * (Qd + Qd.T)

    # ------------------------------------------------------------------ steps
    def initialize(self, eta) -> None:
        """Start the filter at eta = [N, E, psi] (LF), zero WF, velocity and bias, P = P0."""
        eta = finite_array('eta', eta, (3,))
        x = np.zeros(NX)
        x[ETA] = eta
        x[8] = ssa(eta[2])
        self.kf.x = x
        self.kf.P = self.P0.copy()
        self.initialized = True
        self.position_age = 0.0

    def predict(self, tau, dt: float, psi_meas: float | None = None) -> None:
        """Time update over dt with tau held (zero-order hold), R(psi) frozen at psi_meas.

        Parameters
        ----------
        tau : array_like
            Generalized control force [X, Y, N] in BODY (N, N, Nm).
        dt : float
            Step (s), >= 0; 0 does nothing.
        psi_meas : float, optional
            Heading to linearize about (rad), normally the latest measured heading; default
            the estimated total heading psi + psi_w.

        Raises
        ------
        ValueError
            On non-finite or wrong-size input; the state is then unchanged.
        """
        step = self._step_inputs(tau, dt, psi_meas)
        if step is None:
            return
        tau, dt, psi_meas = step
        psi = psi_meas if psi_meas is not None else self.kf.x[8] + self.kf.x[5]
        Phi, Gam, Qd = self.discretize(dt, psi)
        # filterpy's KalmanFilter.predict(u, B, F, Q) written out: the same products, without
        # its prior copies, alpha^2 scaling and @ dispatch: 3.7 us against 5.1 us a call
        # (timeit, best of 7 interleaved rounds, 15 states, 3 inputs); the ndarray.dot
        # method is np.dot's own product without its __array_function__ dispatch (the
        # same bits, 0.2 us a product less)
        kf = self.kf
        kf.x = Phi.dot(kf.x) + Gam.dot(tau)
        kf.P = Phi.dot(kf.P).dot(Phi.T) + Qd
        self._wrap_heading()
        self.position_age += dt

    def _passes(self, kind: str, nis: float, dim: int) -> bool:
        """Record the NIS of a ``kind`` measurement and count whether it passes the
        chi-square gate of ``dim`` degrees of freedom."""
        counts = self.counters
        last, accepted, rejected = _COUNTER_NAMES[kind]     # not formatted every call
        setattr(counts, last, nis)
        if nis <= self._gate[dim]:
            counts._consecutive[kind] = 0
            setattr(counts, accepted, getattr(counts, accepted) + 1)
            return True
        setattr(counts, rejected, getattr(counts, rejected) + 1)
        counts._consecutive[kind] += 1
        return False

    def _rejected(self, kind: str, z: np.ndarray) -> bool:
        """After a rejection: True when it was one too many in a row and the state was reset
        to the measurement z, else False."""
        n = self.params.max_consecutive_rejections
        if n and self.counters._consecutive[kind] >= n:
            self._reset(kind, z)
            return True
        return False

    def _wrap_heading(self) -> None:
        """Keep psi in [-pi, pi) (ssa only when needed: it is the costly part for a scalar)."""
        x = self.kf.x
        if not -math.pi <= x.item(8) < math.pi:      # a Python float compares faster
            x[8] = ssa(x[8])

    def _reset(self, kind: str, z: np.ndarray) -> None:
        """Re-initialize position (or heading) to the measurement after repeated rejections."""
        c = self.counters
        c.resets += 1
        c._consecutive[kind] = 0
        x, P = self.kf.x, self.kf.P
        idx = [0, 1, 3, 4, 6, 7] if kind == 'position' else [2, 5, 8]
        x[idx] = 0.0
        if kind == 'position':
            x[6:8] = z
        else:
            x[8] = ssa(z[0])
        P[idx, :] = 0.0
        P[:, idx] = 0.0
        P[idx, idx] = self.P0[idx, idx]

    def update_position(self, p_ant_ned, psi_meas: float) -> bool:
        """Measurement update with a GNSS antenna position (N, E[, D]) in map_ned.

        The antenna measures p + R(psi) r_ant (+ WF motion); the lever arm is removed with
        the measured heading before the update. The first call initializes the filter.

        Returns
        -------
        bool
            True when accepted (or used to initialize / reset), False when gated out.

        Raises
        ------
        ValueError
            On non-finite or wrong-size input; the state is then unchanged.
        """
        z, psi_meas, first = self._position_fix(p_ant_ned, psi_meas)
        if first:
            return True
        kf = self.kf
        a, b = POSITION_ROWS
        y = z - (kf.x[a] + kf.x[b])                 # z - H x
        c = kf.P[:, a] + kf.P[:, b]                 # P H^T
        S = c[a] + c[b] + self._R_pos               # H P H^T + R
        if not self._passes('position', innovation_nis(y, S), 2):
            if not self._rejected('position', z):
                return False
        else:
            kf.x, kf.P = joseph_update(kf.x, kf.P, y, c, S, POSITION_ROWS)
            self._wrap_heading()
        self.position_age = 0.0
        return True

    def update_heading(self, psi: float) -> bool:
        """Measurement update with a heading (rad, from North, clockwise); innovation wrapped.

        Returns False (and counts nothing) before the filter is initialized, False when gated
        out, True when accepted.
        """
        psi = finite_scalar('psi', psi)
        if not self.initialized:
            return False
        kf = self.kf
        x, P = kf.x, kf.P
        i, j = HEADING_ROWS
        y = ssa(psi - (x.item(i) + x.item(j)))      # z - H x, wrapped
        c = P[:, i] + P[:, j]                       # P H^T
        s = c.item(i) + c.item(j) + self._R_hdg     # H P H^T + R
        if not self._passes('heading', y * y / s, 1):
            return self._rejected('heading', np.array([psi]))
        kf.x, kf.P = joseph_update_scalar(x, P, y, c, s, HEADING_ROWS)
        self._wrap_heading()
        return True

    # -------------------------------------------------------------- estimates
    @property
    def x(self) -> np.ndarray:
        """Copy of the full state [xi, eta, b, nu]."""
        return self.kf.x.copy()

    @property
    def eta(self) -> np.ndarray:
        """LF position and heading [N, E, psi] in map_ned (psi wrapped to [-pi, pi))."""
        e = self.kf.x[ETA].copy()
        e[2] = ssa(e[2])
        return e

    @property
    def nu(self) -> np.ndarray:
        """Body velocity [u, v, r]."""
        return self.kf.x[NU].copy()

    @property
    def bias(self) -> np.ndarray:
        """Bias b in map_ned [N, N, Nm]."""
        return self.kf.x[BIAS].copy()

    @property
    def eta_w(self) -> np.ndarray:
        """WF motion [N_w, E_w, psi_w]."""
        return self.kf.x[XI2].copy()

    @property
    def P(self) -> np.ndarray:
        """Copy of the 15x15 error covariance."""
        return self.kf.P.copy()

    @property
    def P_eta(self) -> np.ndarray:
        """3x3 covariance of eta (for the Odometry pose: x, y, yaw)."""
        return self.kf.P[ETA, ETA].copy()

    @property
    def P_nu(self) -> np.ndarray:
        """3x3 covariance of nu (for the Odometry twist: u, v, r)."""
        return self.kf.P[NU, NU].copy()

    @property
    def P_bias(self) -> np.ndarray:
        """3x3 covariance of the bias."""
        return self.kf.P[BIAS, BIAS].copy()

    @property
    def P_eta_w(self) -> np.ndarray:
        """3x3 covariance of eta_w."""
        return self.kf.P[XI2, XI2].copy()

    def published(self) -> np.ndarray:
        """What an estimate publishes, as one vector of 30: eta_w, eta (psi wrapped as in
        :attr:`eta`), bias, nu, then P_eta and P_nu row by row.

        Two copies (x[3:15] and one ``take`` of P) for the six of the properties: the
        observer loop publishes it every IMU tick and checks it once for finite values.
        """
        out = np.concatenate((self.kf.x[XI2.start:], self.kf.P.take(_PUBLISHED_COV)))
        out[5] = ssa(out.item(5))      # a Python float: ssa's float path, the same bits
        return out

    def state_dict(self) -> dict:
        """Diagnostics: counters, position age, dead-reckoning flag, last NIS values."""
        c = self.counters
        return dict(self._watch_state(), last_position_nis=c.last_position_nis,
                    last_heading_nis=c.last_heading_nis)
