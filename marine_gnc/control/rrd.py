"""Rudder-roll damping (RRD) and fin stabilization (Fossen Section 13.1.5).

Pure numpy/scipy, no ROS. The 4-DOF maneuvering model (13.106) has the state

    x = [v, p, r, phi, psi]          (sway velocity, roll rate, yaw rate, roll, yaw)

and the output y = C x = [p, r, phi, psi] (13.110)-(13.111). The LQ tracker (13.113)-(13.116)
is :func:`marine_gnc.control.lq.lqtracker`; this module adds

- :func:`lq_rrd`: the one-rudder LQ design of Example 13.3 with its gains (13.125)-(13.126),
- :func:`pole_placement_rrd`: the decoupled pole-placement alternative (13.130)-(13.133),
- :func:`fin_rudder_lq`: the combined fin + rudder LQ design on actuator angles (13.138) with
  R_u = K^T R_f K (13.142); with the rudder columns removed it is the fin-only design,
- :func:`force_lq`: the energy-optimal design on generalized forces (13.141)-(13.146) with
  allocation u = K^-1 T_w^+ tau (13.140),
- :func:`closed_loop_matrix`: the linear closed loop with the frequency-separation filters
  (13.122)-(13.127) and integral action in yaw, used to refuse designs that are unstable,
- :class:`RollDampingController`: the discrete-time controller the node and the simulations
  run (filters, integral with anti-windup, roll feedback switch, actuator limits),
- :func:`fin_only_design`, :class:`FinPair`: fin stabilizer with a course-only rudder,
- :func:`container_design_model`: (A, B, E) of the container ship, (13.134) as printed
  ('book') or the Jacobian of the nonlinear model ('linearized'); they differ (see there),
- :data:`REGISTRY`: the RRD laws the ``rrd_controller`` offers (LQ RRD, pole placement,
  fin-only, fin + rudder), each a class with ``PARAMS`` and ``from_params(ship, values)``;
  :func:`design_specs` the parameters of the design model, the frequency-separation filters
  (13.122)-(13.127), the yaw integral and the actuator limits the laws share.

The closed-loop simulations with servo limits (``simulate_linear``, ``simulate_craft``) are in
:mod:`marine_gnc.sim.rrd`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

import numpy as np
from scipy.signal import place_poles

from marine_gnc.allocation.pinv import generalized_inverse
from marine_gnc.control.lq import lqr, lqtracker
from marine_gnc.core.kinematics import ssa
from marine_gnc.core.params import n_values, ParamSpec, Registry
from marine_gnc.core.validation import shaped_array
from marine_gnc.models import container as cs
from marine_gnc.models.linearize import rrd_form, trim

#: State names of the RRD model (13.106), in order.
STATES = ('v', 'p', 'r', 'phi', 'psi')
#: Indices of the course-keeping states (v, r, psi) and the roll states (p, phi), (13.126).
COURSE = (0, 2, 4)
ROLL = (1, 3)
#: C of (13.111): y = [p, r, phi, psi].
C_RRD = np.hstack((np.zeros((4, 1)), np.eye(4)))
#: Roll and yaw output vectors c_roll, c_yaw of (13.107).
C_ROLL = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
C_YAW = np.array([0.0, 0.0, 0.0, 0.0, 1.0])


def _weight(name: str, W, n: int, definite: bool) -> np.ndarray:
    """A weight matrix from a scalar, a diagonal (n,) or an (n, n) matrix, checked."""
    W = np.asarray(W, dtype=float)
    if W.ndim == 0:
        W = W * np.eye(n)
    elif W.ndim == 1:
        W = np.diag(W)
    W = shaped_array(name, W, (n, n))
    if np.abs(W - W.T).max() > 1e-10 * max(1.0, np.abs(W).max()):
        raise ValueError(f'{name} must be symmetric')
    lam = np.linalg.eigvalsh(0.5 * (W + W.T)).min()
    if definite and not lam > 0.0:
        raise ValueError(f'{name} must be positive definite (smallest eigenvalue {lam:.3g})')
    if not definite and lam < -1e-12 * max(1.0, np.abs(W).max()):
        raise ValueError(f'{name} must be positive semi-definite (smallest eigenvalue '
                         f'{lam:.3g})')
    return 0.5 * (W + W.T)


def damp(eigenvalues) -> list[tuple[complex, float, float]]:
    """(eigenvalue, damping ratio, natural frequency) per eigenvalue, as Matlab's ``damp``."""
    out = []
    for lam in np.asarray(eigenvalues, dtype=complex):
        wn = abs(lam)
        zeta = -lam.real / wn if wn > 0 else math.nan
        out.append((complex(lam), float(zeta), float(wn)))
    return out


def roll_mode(eigenvalues) -> tuple[float, float]:
    """(omega_roll, zeta_roll) of the complex pair with the highest frequency (the roll mode)."""
    pairs = [(abs(lam), -lam.real / abs(lam)) for lam in np.asarray(eigenvalues, complex)
             if lam.imag > 1e-9]
    if not pairs:
        raise ValueError('no complex pair: the roll mode is overdamped or absent')
    wn, zeta = max(pairs)
    return float(wn), float(zeta)


@dataclass(frozen=True)
class RRDGains:
    """Gains of (13.126): delta = -Kv v - Kp (psi - psi_d) - Kd r - Kr1 p - Kr2 phi."""

    Kv: float
    Kp: float
    Kd: float
    Kr1: float
    Kr2: float

    @property
    def G1(self) -> np.ndarray:
        """Row (1, 5) of (13.125): [g11..g15] = -[Kv, Kr1, Kd, Kr2, Kp]."""
        return -np.array([[self.Kv, self.Kr1, self.Kd, self.Kr2, self.Kp]])

    @property
    def G2(self) -> np.ndarray:
        """Row (1, 4) of (13.125): [0, 0, 0, g24] with g24 = Kp."""
        return np.array([[0.0, 0.0, 0.0, self.Kp]])

    @classmethod
    def from_G(cls, G1, G2=None) -> 'RRDGains':
        """Gains of (13.126) from G1 (1, 5) (and G2 (1, 4), checked against g15 = -g24)."""
        g = shaped_array('G1', G1, (1, 5))[0]
        if G2 is not None:
            g24 = shaped_array('G2', G2, (1, 4))[0, 3]
            if not math.isclose(g24, -g[4], rel_tol=1e-6, abs_tol=1e-12):
                raise ValueError(f'g24 = {g24:.6g} differs from -g15 = {-g[4]:.6g}')
        return cls(Kv=float(-g[0]), Kp=float(-g[4]), Kd=float(-g[2]), Kr1=float(-g[1]),
                   Kr2=float(-g[3]))


@dataclass(frozen=True)
class RRDDesign:
    """An LQ RRD design: G1 (m, 5), G2 (m, 4), closed-loop eigenvalues of A + B G1."""

    G1: np.ndarray
    G2: np.ndarray
    E: np.ndarray
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)

    @property
    def gains(self) -> RRDGains:
        """(13.126) gains of the first (rudder) input."""
        return RRDGains.from_G(self.G1[:1], None)


def _check_model(A, B) -> tuple[np.ndarray, np.ndarray]:
    A = shaped_array('A', A, (5, 5))
    B = shaped_array('B', B, (5, None))
    return A, B


def lq_rrd(A, B, Q=(10000.0, 1000.0, 10.0, 1.0), R=5.0, C=C_RRD) -> RRDDesign:
    """LQ RRD design (13.112)-(13.116) with ``lqtracker``: u = G1 x + G2 y_d.

    Parameters
    ----------
    A : (5, 5) array_like
        Model (13.106) for x = [v, p, r, phi, psi].
    B : (5, m) array_like
        Input matrix (one column per rudder; fins are added with :func:`fin_rudder_lq`).
    Q : (4,) or (4, 4)
        Weight on y - y_d = [p, r, phi, psi - psi_d] (Example 13.3: diag(1e4, 1e3, 10, 1)).
    R : scalar, (m,) or (m, m)
        Input weight, positive definite (Example 13.3: 5; the book misprints 0.5).

    Raises
    ------
    ValueError
        R not positive definite, Q indefinite, bad shapes, or no stabilizing solution.
    """
    A, B = _check_model(A, B)
    m = B.shape[1]
    C = shaped_array('C', C, (None, 5))
    Qm = _weight('Q', Q, C.shape[0], definite=False)
    Rm = _weight('R', R, m, definite=True)
    G1, G2, _ = lqtracker(A, B, C, Qm, Rm)
    E = np.linalg.eigvals(A + B @ G1)
    if not np.all(E.real < 0.0):
        raise ValueError(f'closed loop A + B G1 is not stable: eigenvalues {E}')
    return RRDDesign(G1=G1, G2=G2, E=E, A=A, B=B)


def pole_placement_rrd(A, B, omega_roll: float, zeta_roll: float,
                       yaw_poles: Sequence[float]) -> RRDGains:
    """Pole placement of the decoupled roll and yaw subsystems (13.130)-(13.133).

    Roll (13.132)-(13.133): K_r1 = (a22 + 2 zeta w) / b21, K_r2 = (a24 + w^2) / b21 (the book's
    1-based indices: a22 = A[p, p], a24 = A[p, phi], b21 = B[p]). Yaw (13.131): the poles of
    the (v, r, psi - psi_d) subsystem are placed with scipy.signal.place_poles (as Matlab's
    ``place``), giving (K_v, K_d, K_p).

    Raises
    ------
    ValueError
        Non-positive omega_roll or zeta_roll, b21 = 0, yaw poles not 3 in the open left
        half-plane, or a yaw subsystem that is not controllable.
    """
    A, B = _check_model(A, B)
    b = B[:, 0]
    if not (omega_roll > 0 and zeta_roll > 0 and math.isfinite(omega_roll + zeta_roll)):
        raise ValueError('omega_roll and zeta_roll must be positive and finite')
    if abs(b[1]) < 1e-12:
        raise ValueError('b21 = 0: the rudder does not act on roll, no roll damping possible')
    Kr1 = (A[1, 1] + 2.0 * zeta_roll * omega_roll) / b[1]
    Kr2 = (A[1, 3] + omega_roll ** 2) / b[1]
    poles = np.asarray(yaw_poles, dtype=complex)
    if poles.shape != (3,) or not np.all(np.isfinite(poles)) or np.any(poles.real >= 0):
        raise ValueError('yaw_poles must be 3 finite poles in the open left half-plane')
    idx = [0, 2]
    A_psi = np.zeros((3, 3))
    A_psi[:2, :2] = A[np.ix_(idx, idx)]
    A_psi[2, 1] = 1.0
    B_psi = np.array([[b[0]], [b[2]], [0.0]])
    try:
        K = place_poles(A_psi, B_psi, poles).gain_matrix[0]
    except ValueError as exc:
        raise ValueError(f'yaw pole placement failed: {exc}') from exc
    return RRDGains(Kv=float(K[0]), Kp=float(K[2]), Kd=float(K[1]), Kr1=float(Kr1),
                    Kr2=float(Kr2))


def fin_rudder_lq(A, B_u, Q, R_f, K=None, C=C_RRD) -> RRDDesign:
    """LQ design on actuator angles u = [rudders, fins] (13.138), R_u = K^T R_f K (13.142).

    ``B_u`` (5, r) holds one column per actuator (rudder angle, fin angle). ``R_f`` weights the
    forces f = K u (K: diagonal force coefficients; None = identity, then R_f weights the
    angles). A fin-only design is this function with the rudder columns left out of B_u (and
    a C without the psi row, since fins cannot steer).
    """
    A = shaped_array('A', A, (5, 5))
    B_u = shaped_array('B_u', B_u, (5, None))
    r = B_u.shape[1]
    Rf = _weight('R_f', R_f, r, definite=True)
    Km = np.eye(r) if K is None else _weight('K', np.atleast_1d(K), r, definite=False)
    if K is not None and np.any(np.abs(np.diag(Km)) < 1e-300):
        raise ValueError('K must be invertible (nonzero force coefficients)')
    return lq_rrd(A, B_u, Q, Km.T @ Rf @ Km, C)


@dataclass(frozen=True)
class ForceDesign:
    """Energy-optimal design on tau (13.143)-(13.146) and its allocation (13.140)."""

    G1: np.ndarray         #: (n, 5) tau gain (13.144)
    G2: np.ndarray         #: (n, 4) tau reference gain (13.145)
    E: np.ndarray          #: closed-loop eigenvalues
    R_tau: np.ndarray      #: (13.142)
    T_pinv: np.ndarray     #: T_w^+ with W = R_f (minimum f^T R_f f for a given tau)
    K: np.ndarray          #: (r, r) force coefficients

    def allocate(self, tau) -> np.ndarray:
        """u = K^-1 T_w^+ tau (13.140)."""
        return np.linalg.solve(self.K, self.T_pinv @ np.asarray(tau, dtype=float))

    @property
    def G1_u(self) -> np.ndarray:
        """Actuator-angle gain K^-1 T_w^+ G1 (equals the :func:`fin_rudder_lq` gain)."""
        return np.linalg.solve(self.K, self.T_pinv @ self.G1)

    @property
    def G2_u(self) -> np.ndarray:
        """Actuator-angle reference gain K^-1 T_w^+ G2."""
        return np.linalg.solve(self.K, self.T_pinv @ self.G2)


def force_lq(A, M, T, K, Q, R_f, C=C_RRD) -> ForceDesign:
    """Energy-optimal fin + rudder design with tau = [Y, K, N] as input (13.141)-(13.146).

    The model is x_dot = A x + B_tau tau with B_tau = [M^-1; 0] (13.136)-(13.138) and the
    weight R_tau = (T_w^+)^T R_f T_w^+ (13.142), T_w^+ weighted by W = R_f so that the
    allocation (13.140) is the minimum of f^T R_f f for the commanded tau.

    Parameters
    ----------
    A : (5, 5) model; M : (3, 3) inertia of [v, p, r]; T : (3, r) actuator configuration;
    K : (r,) or (r, r) force coefficients; Q : output weight; R_f : (r,) or (r, r) force weight.
    """
    A = shaped_array('A', A, (5, 5))
    M = shaped_array('M', M, (3, 3))
    T = shaped_array('T', T, (3, None))
    r = T.shape[1]
    Rf = _weight('R_f', R_f, r, definite=True)
    Km = np.diag(np.broadcast_to(np.asarray(K, dtype=float), (r,))) \
        if np.asarray(K).ndim < 2 else shaped_array('K', K, (r, r))
    if np.linalg.matrix_rank(Km) < r:
        raise ValueError('K must be invertible (nonzero force coefficients)')
    rank = np.linalg.matrix_rank(T)
    if rank < 3:
        raise ValueError(f'T must have full row rank 3 (the craft must be fully actuated, '
                         f'r >= n), rank is {rank}')
    Tp = generalized_inverse(T, Rf)
    R_tau = Tp.T @ Rf @ Tp
    B_tau = np.vstack((np.linalg.inv(M), np.zeros((2, 3))))
    d = lq_rrd(A, B_tau, Q, 0.5 * (R_tau + R_tau.T), C)
    return ForceDesign(G1=d.G1, G2=d.G2, E=d.E, R_tau=R_tau, T_pinv=Tp, K=Km)


# --------------------------------------------------------------------------- closed loop
def _split(G1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Course (v, r, psi) and roll (p, phi) parts of G1 rows (13.128)-(13.129)."""
    course = np.zeros_like(G1)
    roll = np.zeros_like(G1)
    course[:, COURSE] = G1[:, COURSE]
    roll[:, ROLL] = G1[:, ROLL]
    return course, roll


def closed_loop_matrix(A, B, G1, T_l: float = 0.0, T_h: float = 0.0, Ki=0.0,
                       roll: bool = True) -> np.ndarray:
    """Linear closed loop of the plant with the controller of :class:`RollDampingController`.

    State [x (5), z = int(psi - psi_d), low-pass states (m), high-pass states (m)] (filters
    only when T_l > 0 / T_h > 0), for psi_d = 0 (the autonomous part). Each input is
    u_i = h_l(s) (G1c_i x - Ki_i z) + h_h(s) G1r_i x (13.127), with G1c, G1r the course and
    roll parts of G1 (13.128)-(13.129), h_l (13.123) and h_h (13.122).
    """
    A = shaped_array('A', A, (5, 5))
    B = shaped_array('B', B, (5, None))
    m = B.shape[1]
    G1 = shaped_array('G1', G1, (m, 5))
    Ki = np.broadcast_to(np.asarray(Ki, dtype=float), (m,))
    Gc, Gr = _split(G1)
    if not roll:
        Gr = np.zeros_like(Gr)
    nl = m if T_l > 0 else 0
    nh = m if T_h > 0 else 0
    N = 6 + nl + nh
    Acl = np.zeros((N, N))
    Acl[:5, :5] = A
    Acl[5, 4] = 1.0                               # z_dot = psi - psi_d
    # course command c = Gc x - Ki z; roll command q = Gr x
    Cc = np.hstack((Gc, -Ki[:, None]))            # (m, 6) on [x, z]
    Cr = np.hstack((Gr, np.zeros((m, 1))))
    # u = (lowpass(c) or c) + (q - m_h or q)
    U = np.zeros((m, N))
    if nl:
        U[:, 6:6 + nl] = np.eye(m)
        Acl[6:6 + nl, :6] = Cc / T_l
        Acl[6:6 + nl, 6:6 + nl] = -np.eye(m) / T_l
    else:
        U[:, :6] += Cc
    U[:, :6] += Cr
    if nh:
        k = 6 + nl
        U[:, k:k + nh] = -np.eye(m)
        # high pass q - m_h, with m_h the low-pass of q: m_h_dot = (q - m_h) / T_h
        Acl[k:k + nh, :6] = Cr / T_h
        Acl[k:k + nh, k:k + nh] = -np.eye(m) / T_h
    Acl[:5, :] += B @ U
    return Acl


def check_stable(A, B, G1, T_l: float = 0.0, T_h: float = 0.0, Ki=0.0) -> np.ndarray:
    """Eigenvalues of :func:`closed_loop_matrix` with and without roll feedback.

    Raises ValueError when either loop (RRD on or off) is not asymptotically stable. With
    Ki = 0 the integrator state is dropped (it is then a pure integrator of psi).
    """
    out = None
    for roll in (True, False):
        Acl = closed_loop_matrix(A, B, G1, T_l, T_h, Ki, roll)
        if not np.any(np.asarray(Ki) != 0):
            Acl = np.delete(np.delete(Acl, 5, axis=0), 5, axis=1)
        E = np.linalg.eigvals(Acl)
        if not np.all(E.real < 0.0):
            worst = E[np.argmax(E.real)]
            ki = np.atleast_1d(Ki).astype(float).tolist()
            raise ValueError(f'closed loop (roll feedback {"on" if roll else "off"}, T_l = '
                             f'{T_l:g} s, T_h = {T_h:g} s, Ki = {ki}) is unstable: '
                             f'eigenvalue {worst:.4g}')
        if roll:
            out = E
    return out


# --------------------------------------------------------------------------- controller
def _first_order(y: np.ndarray, u: np.ndarray, dt: float, T: float) -> np.ndarray:
    """Exact zero-order-hold step of y_dot = (u - y) / T (T = 0: y = u)."""
    if T <= 0.0:
        return u.copy()
    return y + (1.0 - math.exp(-dt / T)) * (u - y)


class RollDampingController:
    """Discrete-time RRD / fin controller (13.125)-(13.129) with integral action in yaw.

    u_i = h_l(s) [G1c_i x + G2_i4 psi_d - Ki_i int(psi - psi_d)] + h_h(s) G1r_i x

    with x = [v, p, r, phi, psi], the heading error wrapped with ``ssa`` (the course part
    then uses -Kp ssa(psi - psi_d), which equals G1c x + G2 y_d for g15 = -g24). Inputs are
    clipped to ``u_max``; the integrator stops while its actuator saturates or the heading
    error is outside ``integral_band`` (anti-windup, conditional integration).
    ``roll_enabled`` switches the roll part off and on live (Figure 13.5); the high-pass
    filter restarts from the current roll command when it is switched on, so the switch
    does not kick the rudder, and ``ramp_time`` fades the roll part in.

    Parameters
    ----------
    G1 : (m, 5) and G2 : (m, 4) gains (13.113), one row per actuator (rudder first).
    u_max : (m,) magnitude limits (rad).
    T_l, T_h : low-pass (13.123) and high-pass (13.122) time constants (s); 0 = no filter.
    Ki : (m,) integral gains on int(psi - psi_d) (rad per rad s); 0 = none.
    integral_band : the integrator runs only while |psi - psi_d| is below this (rad).
    ramp_time : after switch-on the roll part fades in linearly over this time (s; 0: at
        once). Switching off (or a roll-data fault) takes it out at once.
    """

    def __init__(self, G1, G2, u_max, T_l: float = 0.0, T_h: float = 0.0, Ki=0.0,
                 roll_enabled: bool = True, integral_band: float = math.radians(2.0),
                 ramp_time: float = 0.0):
        G1 = np.atleast_2d(np.asarray(G1, dtype=float))
        m = G1.shape[0]
        self.G1 = shaped_array('G1', G1, (m, 5))
        self.G2 = shaped_array('G2', np.atleast_2d(G2), (m, 4))
        self.Gc, self.Gr = _split(self.G1)
        self.u_max = np.broadcast_to(np.asarray(u_max, dtype=float), (m,)).copy()
        if not np.all(self.u_max > 0):
            raise ValueError('u_max must be positive')
        if not (T_l >= 0.0 and T_h >= 0.0):
            raise ValueError('T_l and T_h must be >= 0')
        self.T_l, self.T_h = float(T_l), float(T_h)
        self.Ki = np.broadcast_to(np.asarray(Ki, dtype=float), (m,)).copy()
        if not np.all(np.isfinite(self.Ki)) or np.any(self.Ki < 0):
            raise ValueError('Ki must be finite and >= 0')
        if not integral_band > 0.0:
            raise ValueError('integral_band must be positive (rad; inf: always integrate)')
        self.integral_band = float(integral_band)
        if not (math.isfinite(ramp_time) and ramp_time >= 0.0):
            raise ValueError('ramp_time must be finite and >= 0')
        self.ramp_time = float(ramp_time)
        self.m = m
        self.roll_enabled = bool(roll_enabled)
        self.reset()

    def reset(self) -> None:
        """Clear integrator and filter states."""
        self.z = 0.0
        self.low = np.zeros(self.m)
        self.high_lp = np.zeros(self.m)
        self.u = np.zeros(self.m)
        self.started = False
        self._restart_high = False
        self.roll_gain = 1.0 if self.roll_enabled else 0.0
        self.saturated = np.zeros(self.m, dtype=bool)

    def set_roll_enabled(self, on: bool) -> None:
        """Switch the roll feedback (13.129) on or off."""
        on = bool(on)
        if on and not self.roll_enabled:
            self._restart_high = True
            self.roll_gain = 0.0 if self.ramp_time > 0.0 else 1.0
        self.roll_enabled = on

    def course_command(self, x: np.ndarray, psi_d: float) -> np.ndarray:
        """Course part (13.128) per actuator, before the low-pass filter."""
        xe = np.array(x, dtype=float)
        xe[4] = ssa(xe[4] - psi_d)
        return self.Gc @ xe - self.Ki * self.z

    def update(self, x, psi_d: float, dt: float) -> np.ndarray:
        """One step: state x = [v, p, r, phi, psi] (rad, rad/s), psi_d (rad), step dt (s)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (5,) or not np.all(np.isfinite(x)) or not math.isfinite(psi_d):
            raise ValueError('x must be 5 finite values and psi_d finite')
        if not dt >= 0.0:
            raise ValueError('dt must be >= 0')
        c = self.course_command(x, psi_d)
        q = self.Gr @ x if self.roll_enabled else np.zeros(self.m)
        if not self.started or self._restart_high:
            # filters start in steady state: no step through the high pass at switch-on
            if not self.started:
                self.low = c.copy()
            self.high_lp = q.copy()
            self.started = True
            self._restart_high = False
        self.low = _first_order(self.low, c, dt, self.T_l)
        if self.T_h > 0.0:
            self.high_lp = _first_order(self.high_lp, q, dt, self.T_h)
            high = q - self.high_lp
        else:
            high = q
        if not self.roll_enabled:
            self.roll_gain = 0.0
        elif self.roll_gain < 1.0:
            # soft start: the roll part fades in over ramp_time after switch-on
            self.roll_gain = min(1.0, self.roll_gain + dt / self.ramp_time)
        u = self.low + self.roll_gain * high
        self.saturated = np.abs(u) > self.u_max
        self.u = np.clip(u, -self.u_max, self.u_max)
        # anti-windup: integrate only while the actuators with integral action are free and
        # the heading error is small (a course change does not wind the integrator up)
        e = ssa(x[4] - psi_d)
        if abs(e) < self.integral_band and not np.any(self.saturated & (self.Ki > 0)):
            self.z += dt * e
        return self.u.copy()


# --------------------------------------------------------------------------- fins
@dataclass(frozen=True)
class FinPair:
    """A pair of roll-stabilizing fins moved antisymmetrically by one angle alpha.

    Roll moment K = 2 (rho/2) U^2 A_f C_L_alpha alpha r_f (lift on each fin, arm r_f from the
    centreline); sway force and yaw moment cancel for the pair. Positive alpha gives a
    positive (starboard-down) moment.
    """

    area: float = 15.0          #: area of one fin (m^2)
    lift_slope: float = 3.0     #: C_L per rad
    arm: float = 11.0           #: roll arm (m)
    alpha_max: float = math.radians(25.0)
    rate_max: float = math.radians(20.0)
    rho: float = 1025.0

    def moment_coefficient(self, U: float) -> float:
        """dK / d alpha (N m/rad) at speed U (m/s)."""
        return self.rho * U * U * self.area * self.lift_slope * self.arm

    def moment(self, alpha: float, U: float) -> float:
        """Roll moment (N m) of the pair at angle alpha (rad) and speed U."""
        return self.moment_coefficient(U) * alpha


# --------------------------------------------------------------------------- design models
#: Design models of the container ship: (13.134) as printed ('book') or the Jacobian of the
#: nonlinear model ('linearized').
DESIGN_MODELS = ('book', 'linearized')


def container_design_model(ship, U0: float, model: str = 'book'
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, E) of the container ship at U0 for x = [v, p, r, phi, psi].

    ``model='book'``: (13.134), the linear model of MSS exRRD2.m
    (:func:`marine_gnc.models.container.linear_d13_model` with ``book=True``), with the roll
    moment entering as K / I_44, I_44 = rho/2 L^5 (I_x + J_x). ``model='linearized'``: the
    Jacobian of the nonlinear model at straight-ahead trim
    (:func:`marine_gnc.models.linearize.rrd_form`), E = d x_dot / d K by central
    differences. E (5,) maps a roll moment K (N m) to x_dot.
    """
    if model not in DESIGN_MODELS:
        raise ValueError(f'model must be one of {DESIGN_MODELS}, got {model!r}')
    if not (math.isfinite(U0) and U0 > 0):
        raise ValueError(f'U0 must be positive, got {U0}')
    if not isinstance(ship, cs.ContainerShip):
        raise ValueError('the RRD design models exist for the container ship only')
    if model == 'book':
        A, B = cs.linear_d13_model(ship, U0, book=True)
        i = ship.p['inertia']
        I44 = 0.5 * ship.rho * ship.L ** 5 * (i['Ix'] + i['Jx'])
        E = np.array([0.0, 1.0 / I44, 0.0, 0.0, 0.0])
        return A, B, E
    A, B = rrd_form(ship, U0)
    x0, u0 = trim(ship, U0)
    idx = [cs.IV, cs.IP, cs.IR, cs.IPHI, cs.IPSI]
    h = 1e4                          # N m: the model is linear in tau_ext
    tau = np.zeros(6)
    tau[3] = h
    v_c = np.zeros(3)
    E = (ship.derivatives(x0, u0, v_c, tau) - ship.derivatives(x0, u0, v_c, -tau))[idx] / (2 * h)
    return A, B, E


def fin_only_design(A, B, b_fin, Q=(10000.0, 1000.0, 10.0, 1.0), R=5.0,
                    Q_fin=(10000.0, 10.0), R_fin=5.0) -> RRDDesign:
    """Fin stabilizer with a course-only rudder autopilot ("fin-only" roll damping).

    Rudder row: the course part (13.128) of :func:`lq_rrd` (its roll gains zeroed). Fin row:
    LQ on the roll subsystem: the model without psi (fins cannot steer), B = b_fin, weight
    Q_fin on [p, phi] and R_fin on the fin angle (the rudder columns removed from B, as the
    book says). Returns G1 (2, 5), G2 (2, 4) and the eigenvalues of the combined loop.
    """
    A, B = _check_model(A, B)
    b_fin = shaped_array('b_fin', b_fin, (5,))
    rud = lq_rrd(A, B[:, :1], Q, R)
    Qf = _weight('Q_fin', Q_fin, 2, definite=False)
    Rf = _weight('R_fin', R_fin, 1, definite=True)
    Cf = np.zeros((2, 4))
    Cf[0, 1] = 1.0
    Cf[1, 3] = 1.0
    K, _, _ = lqr(A[:4, :4], b_fin[:4, None], Cf.T @ Qf @ Cf, Rf)
    G1 = np.zeros((2, 5))
    G1[0, COURSE] = rud.G1[0, COURSE]
    G1[1, :4] = -K[0]
    G2 = np.vstack((rud.G2, np.zeros((1, 4))))
    Bu = np.hstack((B[:, :1], b_fin[:, None]))
    E = np.linalg.eigvals(A + Bu @ G1)
    if not np.all(E.real < 0):
        raise ValueError(f'fin + course autopilot closed loop is unstable: eigenvalues {E}')
    return RRDDesign(G1=G1, G2=G2, E=E, A=A, B=Bu)


# --------------------------------------------------------------------------- law registry
#: The RRD laws of the ``rrd_controller`` by name (:class:`marine_gnc.core.params.Registry`).
REGISTRY = Registry('RRD')

#: Actuator modes: rudder (RRD), fin (fins damp roll, rudder steers), fin_rudder (combined).
MODES = ('rudder', 'fin', 'fin_rudder')


Q_SPEC = ParamSpec('Q', [10000.0, 1000.0, 10.0, 1.0], 'LQ weight on [p, r, phi, psi - psi_d]',
                   validator=n_values((4,), nonneg=True))
R_SPEC = ParamSpec('R', 5.0, 'LQ weight on the rudder angle (Example 13.3: 5; must be > 0)')
FIN_Q_SPEC = ParamSpec('fin.Q', [10000.0, 10.0], 'fin-only mode: LQ weight on [p, phi]',
                       validator=n_values((2,), nonneg=True))
FIN_R_SPEC = ParamSpec('fin.R', 5.0, 'fin weight (fin-only: on the fin angle; fin_rudder: '
                       'R_f of the fin)')


class RRDLaw:
    """Base of the registered RRD laws: the gains of one design and what the controller
    needs to run it.

    Attributes
    ----------
    A : (5, 5) design model (13.106); Bu : (5, m) its input matrix, one column per actuator
    (rudder first); G1 : (m, 5) and G2 : (m, 4) gains (13.113); u_max, Ki : per actuator
    limits (rad) and yaw-integral gains; design : the LQ design (None for pole placement).
    """

    #: registry name (the ``law`` parameter for mode rudder, else the mode)
    name = ''
    #: actuator mode of the law
    mode = 'rudder'
    #: the law's own parameters
    PARAMS: tuple[ParamSpec, ...] = ()

    def __init__(self, A, Bu, G1, G2, u_max: list, Ki: list, design=None):
        self.A, self.Bu, self.G1, self.G2 = A, Bu, G1, G2
        self.u_max, self.Ki, self.design = u_max, Ki, design

    @classmethod
    def from_params(cls, ship, values: dict) -> 'RRDLaw':
        """The law designed on the ship's ``design_model`` at ``U0`` (:func:`design_specs`
        and :attr:`PARAMS` values); ValueError with the reason."""
        v = values
        A, B, E = container_design_model(ship, v['U0'], v['design_model'])
        fins = FinPair(alpha_max=v['fin_max'])
        b_fin = E * fins.moment_coefficient(v['U0'])
        return cls.design(A, B, b_fin, v)

    @classmethod
    def design(cls, A, B, b_fin, v: dict) -> 'RRDLaw':
        """The design on (A, B) with fin column b_fin (subclasses)."""
        raise NotImplementedError


@REGISTRY.register
class LqRRD(RRDLaw):
    """LQ RRD with one rudder (13.106)-(13.121) through ``lqtracker`` (Example 13.3)."""

    name = 'lq'
    PARAMS = (Q_SPEC, R_SPEC)

    @classmethod
    def design(cls, A, B, b_fin, v):
        d = lq_rrd(A, B, v['Q'], v['R'])
        return cls(A, B, d.G1, d.G2, [v['rudder_max']], [v['Ki']], d)


@REGISTRY.register
class PolePlacementRRD(RRDLaw):
    """Pole placement of the decoupled roll and yaw subsystems (13.130)-(13.133)."""

    name = 'pole_placement'
    PARAMS = (
        ParamSpec('pole.omega_roll', 0.193,
                  'pole placement: closed-loop roll frequency (rad/s)', 'rad/s', lo=0.0,
                  hi=10.0),
        ParamSpec('pole.zeta_roll', 0.52, 'pole placement: closed-loop roll damping ratio',
                  lo=0.0, hi=10.0),
        ParamSpec('pole.yaw_poles', [-0.016, -0.026, -0.131],
                  'pole placement: poles of the (v, r, psi) subsystem (rad/s)', 'rad/s',
                  validator=n_values((3,), negative=True)),
    )

    @classmethod
    def design(cls, A, B, b_fin, v):
        g = pole_placement_rrd(A, B, v['pole.omega_roll'], v['pole.zeta_roll'],
                               v['pole.yaw_poles'])
        return cls(A, B, g.G1, g.G2, [v['rudder_max']], [v['Ki']], None)


@REGISTRY.register
class FinOnlyRRD(RRDLaw):
    """Fin stabilizer (LQ on the roll subsystem) with the course part of the rudder LQ
    (:func:`fin_only_design`, (13.136)-(13.138) with the rudder columns removed)."""

    name = 'fin'
    mode = 'fin'
    PARAMS = (Q_SPEC, R_SPEC, FIN_Q_SPEC, FIN_R_SPEC)

    @classmethod
    def design(cls, A, B, b_fin, v):
        d = fin_only_design(A, B, b_fin, v['Q'], v['R'], v['fin.Q'], v['fin.R'])
        return cls(A, d.B, d.G1, d.G2, [v['rudder_max'], v['fin_max']], [v['Ki'], 0.0], d)


@REGISTRY.register
class FinRudderRRD(RRDLaw):
    """Combined fin + rudder LQ on the actuator angles (13.138)-(13.142)."""

    name = 'fin_rudder'
    mode = 'fin_rudder'
    PARAMS = (Q_SPEC, R_SPEC, FIN_R_SPEC)

    @classmethod
    def design(cls, A, B, b_fin, v):
        Bu = np.hstack((B, b_fin[:, None]))
        d = fin_rudder_lq(A, Bu, v['Q'], [v['R'], v['fin.R']])
        return cls(A, Bu, d.G1, d.G2, [v['rudder_max'], v['fin_max']], [v['Ki'], 0.0], d)


#: The laws of mode rudder (the ``law`` parameter).
LAWS = tuple(n for n, cls in REGISTRY.items() if cls.mode == 'rudder')


def law_name(mode: str, law: str) -> str:
    """Registry name of the design: ``law`` in mode rudder, else the mode's own law."""
    return law if mode == 'rudder' else mode


def design_specs(ship) -> list[ParamSpec]:
    """Parameters of an RRD design on ``ship``, in the node's order: law and mode, design
    model and speed, every law's own (:data:`REGISTRY`), then the frequency-separation
    filters (13.122)-(13.127), the yaw integral, the roll-feedback ramp and the actuator
    limits the laws share."""
    try:
        rud = ship.actuators[ship.actuator_index('rudder')]
        rudder_default = float(rud.max)
    except (KeyError, AttributeError):
        rudder_default = math.radians(20.0)
    return [
        ParamSpec('law', 'lq', 'mode rudder: lq (13.112)-(13.116) or pole_placement '
                  '(13.130)-(13.133)', choices=LAWS),
        ParamSpec('mode', 'rudder', 'rudder (RRD), fin (fins damp roll, rudder steers) or '
                  'fin_rudder (energy-optimal combined design (13.138)-(13.142))',
                  choices=MODES),
        ParamSpec('design_model', 'book', 'book: (13.134) (Example 13.3); linearized: '
                  'Jacobian of the nonlinear model', choices=DESIGN_MODELS),
        ParamSpec('U0', float(getattr(ship, 'U0_rrd', 7.3)), 'design speed (m/s)', 'm/s',
                  lo=0.5, hi=30.0),
        *REGISTRY.specs(),
        ParamSpec('T_l', 10.0, 'low-pass time constant of the course command (13.123) (s; '
                  '0 = off)', 's', lo=0.0, hi=1000.0),
        ParamSpec('T_h', 20.0, 'high-pass time constant of the roll command (13.122) (s; '
                  '0 = off)', 's', lo=0.0, hi=1000.0),
        ParamSpec('Ki', 0.002, 'integral gain on int(psi - psi_d) (rad per rad s; 0 = off)',
                  lo=0.0, hi=1.0),
        ParamSpec('ramp_time', 30.0, 'after rrd/enable the roll feedback fades in over this '
                  'time (s; 0 = at once), so the switch does not throw the heading off', 's',
                  lo=0.0, hi=1000.0),
        ParamSpec('rudder_max', rudder_default, 'rudder command limit (rad)', 'rad',
                  lo=0.001, hi=1.6),
        ParamSpec('fin_max', math.radians(25.0), 'fin command limit (rad)', 'rad', lo=0.001,
                  hi=1.6),
    ]
