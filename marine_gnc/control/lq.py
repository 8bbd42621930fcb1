"""Linear quadratic (LQ) optimal control in Fossen's notation (Handbook Section 13.1).

Pure numpy/scipy, no ROS. The Riccati equation is solved with
:func:`scipy.linalg.solve_continuous_are` (a Schur-vector method with balancing); this module
adds the input checks, the controllability diagnosis and the book's tracker and DP models.

The finite-horizon LQ trajectory tracker of Section 13.1.3 integrates the differential Riccati
equation and the feedforward (adjoint) equations backwards in time with
:func:`scipy.integrate.solve_ivp` (:func:`lq_finite_horizon`).

Public functions
----------------
lqr, lqtracker, ctrb, obsv, rank, is_stabilizable, are_residual, dp_lq_model (DPModel),
lq_finite_horizon (LQFiniteHorizon, LQSimulation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np
import scipy.integrate
import scipy.linalg

from marine_gnc.core.validation import (
    finite_matrix, finite_number, positive_semidefinite, symmetric_part)


def rank(X, tol: float | None = None) -> int:
    """Numerical rank (SVD; default tolerance max(shape) * eps * sigma_max, as Matlab)."""
    X = np.atleast_2d(np.asarray(X))
    if not np.iscomplexobj(X):
        X = X.astype(float)
    return int(np.linalg.matrix_rank(X, tol=tol))


def _powers(X0: np.ndarray, n: int, step) -> list[np.ndarray]:
    """[X0, step(X0), step(step(X0)), ...], n blocks: the Krylov blocks of :func:`ctrb` and
    :func:`obsv`."""
    blocks = [X0]
    for _ in range(n - 1):
        blocks.append(step(blocks[-1]))
    return blocks


def ctrb(A, B) -> np.ndarray:
    """Controllability matrix [B, AB, ..., A^(n-1) B] (Definition 13.1)."""
    A = finite_matrix('A', A)
    n = A.shape[0]
    B = finite_matrix('B', B, (n, None))
    return np.hstack(_powers(B, n, lambda X: A @ X))


def obsv(A, C) -> np.ndarray:
    """Observability matrix [C; CA; ...; C A^(n-1)]."""
    A = finite_matrix('A', A)
    n = A.shape[0]
    C = finite_matrix('C', C, (None, n))
    return np.vstack(_powers(C, n, lambda X: X @ A))


def is_stabilizable(A, B) -> tuple[bool, list[complex]]:
    """PBH test: (A, B) is stabilizable iff rank [A - lambda I, B] = n for Re(lambda) >= 0.

    Returns
    -------
    (bool, list)
        Whether (A, B) is stabilizable, and the unstable or marginal eigenvalues that are not
        controllable.
    """
    A = finite_matrix('A', A)
    n = A.shape[0]
    B = finite_matrix('B', B, (n, None))
    bad = []
    for lam in np.linalg.eigvals(A):
        if lam.real >= -1e-12 * max(1.0, abs(lam)):
            if rank(np.hstack((A - lam * np.eye(n), B.astype(complex)))) < n:
                bad.append(complex(lam))
    return not bad, bad


def _system(A, B) -> tuple[np.ndarray, np.ndarray]:
    """A (n x n) and B (n x m) of x_dot = A x + B u, checked."""
    A = finite_matrix('A', A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f'A must be square, got {A.shape}')
    return A, finite_matrix('B', B, (n, None))


def _input_weight(R, m: int) -> np.ndarray:
    """R (m x m), symmetric positive definite."""
    R = symmetric_part('R', finite_matrix('R', R, (m, m)))
    if np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError('R must be positive definite')
    return R


def _check_lq(A, B, Q, R) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    A, B = _system(A, B)
    n, m = B.shape
    Q = symmetric_part('Q', finite_matrix('Q', Q, (n, n)))
    R = _input_weight(R, m)
    return A, B, positive_semidefinite('Q', Q), R


def lqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous infinite-horizon LQ regulator, u = -K x, as Matlab's ``lqr``.

    Minimizes J = 1/2 int (x^T Q x + u^T R u) dt subject to x_dot = A x + B u; P solves the
    ARE (13.58)/(13.166) and K = R^-1 B^T P, i.e. G = -K of (13.65) and (13.165).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    Q : (n, n) array_like, symmetric positive semi-definite
    R : (m, m) array_like, symmetric positive definite

    Returns
    -------
    K : (m, n) numpy.ndarray
        Optimal gain.
    P : (n, n) numpy.ndarray
        Stabilizing solution of the ARE.
    E : (n,) numpy.ndarray
        Closed-loop eigenvalues of A - B K.

    Raises
    ------
    ValueError
        On bad shapes, NaN/Inf, an asymmetric or indefinite weight, a non-stabilizable (A, B)
        (the message gives the rank of the controllability matrix and the uncontrollable
        modes), or when no stabilizing ARE solution exists.
    """
    A, B, Q, R = _check_lq(A, B, Q, R)
    n = A.shape[0]
    ok, bad = is_stabilizable(A, B)
    if not ok:
        raise ValueError(
            f'(A, B) is not stabilizable: rank ctrb(A, B) = {rank(ctrb(A, B))} < n = {n}; '
            f'uncontrollable modes with Re >= 0: {bad}')
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f'no stabilizing ARE solution (is (Q, A) detectable?): {exc}') from exc
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(R, B.T @ P)
    E = np.linalg.eigvals(A - B @ K)
    if not np.all(E.real < 0):
        raise ValueError('ARE solution is not stabilizing (is (Q, A) detectable?)')
    return K, P, E


def are_residual(A, B, Q, R, P) -> float:
    """Relative residual of the ARE (13.166).

    ||P A + A^T P - P B R^-1 B^T P + Q||_F divided by the sum of the Frobenius norms of the
    four terms, so 1e-8 means eight correct digits relative to the size of the terms.
    """
    A, B, Q, R = _check_lq(A, B, Q, R)
    P = finite_matrix('P', P, A.shape)
    terms = (P @ A, A.T @ P, -P @ B @ np.linalg.solve(R, B.T @ P), Q)
    scale = sum(np.linalg.norm(t, 'fro') for t in terms)
    if scale == 0.0:
        return 0.0
    return float(np.linalg.norm(sum(terms), 'fro') / scale)


def lqtracker(A, B, C, Q, R, E=None):
    """Steady-state LQ tracker u = G1 x + G2 y_d + G3 w (13.64)-(13.67).

    P is the ARE solution for the state weight C^T Q C (as MSS ``lqtracker.m``), and

        G1 = -R^-1 B^T P                          (13.65)
        G2 = -R^-1 B^T (A + B G1)^-T C^T Q        (13.66)
        G3 =  R^-1 B^T (A + B G1)^-T P E          (13.67)

    Parameters
    ----------
    A, B : state and input matrices (n x n, n x m).
    C : (p, n) output matrix, y = C x.
    Q : (p, p) tracking-error weight; R : (m, m) input weight.
    E : (n, q) disturbance matrix of x_dot = A x + B u + E w, or None.

    Returns
    -------
    (G1, G2, G3)
        Gains of shape (m, n), (m, p) and (m, q); G3 is None when E is None.
    """
    A = finite_matrix('A', A)
    n = A.shape[0]
    C = finite_matrix('C', C, (None, n))
    p = C.shape[0]
    Q = symmetric_part('Q', finite_matrix('Q', Q, (p, p)))
    _, P, _ = lqr(A, B, C.T @ Q @ C, R)
    B = finite_matrix('B', B, (n, None))
    R = finite_matrix('R', R)
    G1 = -np.linalg.solve(R, B.T @ P)
    # (A + B G1)^-T X is computed as a solve with (A + B G1)^T instead of an explicit inverse.
    AcT = (A + B @ G1).T
    G2 = -np.linalg.solve(R, B.T @ np.linalg.solve(AcT, C.T @ Q))
    G3 = None
    if E is not None:
        E = finite_matrix('E', E, (n, None))
        G3 = np.linalg.solve(R, B.T @ np.linalg.solve(AcT, P @ E))
    return G1, G2, G3


class DPModel(NamedTuple):
    """Linear DP models of Section 13.1.6 (Example 13.4)."""

    A: np.ndarray    #: 9 x 9 controller model (13.156), x = [eta_p, nu, tau]
    B: np.ndarray    #: 9 x 3 input matrix (13.156), input tau_com
    C: np.ndarray    #: 3 x 9 output y = eta_p (13.169)
    Aa: np.ndarray   #: 12 x 12 model augmented with z = int y (13.171)
    Ba: np.ndarray   #: 12 x 3
    F: np.ndarray    #: 9 x 9 observer model (13.159), x_f = [eta_p, b_p, nu]
    G: np.ndarray    #: 9 x 3
    H: np.ndarray    #: 3 x 9


def dp_lq_model(M, D, T_thr) -> DPModel:
    """Controller, augmented and observer models of the DP case study (13.155)-(13.171).

    Parameters
    ----------
    M, D : (3, 3) array_like
        Mass (inertia incl. added mass) and linear damping matrices.
    T_thr : float or (3,) array_like
        Thruster time constants in surge, sway and yaw (s); A_thr = -diag(1/T) (13.154).
    """
    M = finite_matrix('M', M, (3, 3))
    D = finite_matrix('D', D, (3, 3))
    T = np.broadcast_to(np.asarray(T_thr, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(T)) or np.any(T <= 0):
        raise ValueError(f'thruster time constants must be finite and positive, got {T}')
    try:
        Minv = np.linalg.inv(M)
    except np.linalg.LinAlgError as exc:
        raise ValueError('M is singular') from exc
    Z, eye = np.zeros((3, 3)), np.eye(3)
    A_thr = -np.diag(1.0 / T)
    A = np.block([[Z, eye, Z], [Z, -Minv @ D, Minv], [Z, Z, A_thr]])
    B = np.vstack((Z, Z, -A_thr))
    C = np.hstack((eye, Z, Z))
    Aa = np.block([[Z, C], [np.zeros((9, 3)), A]])
    Ba = np.vstack((Z, B))
    F = np.block([[Z, Z, eye], [Z, Z, Z], [Z, Minv, -Minv @ D]])
    G = np.vstack((Z, Z, Minv))
    H = np.hstack((eye, Z, Z))
    return DPModel(A, B, C, Aa, Ba, F, G, H)


# ----------------------------------------------------------------------------- finite horizon
# Section 13.1.3: the LQ trajectory-tracking problem on a finite horizon [t0, T], solved with
# the differential Riccati equation (DRE) and the adjoint (feedforward) equations integrated
# backwards from their terminal conditions.

Signal = Callable[[float], object]


def _signal(name: str, f: Signal | None, dim: int, times) -> Signal | None:
    """A known future signal t -> (dim,) array, checked at a few times of the horizon."""
    if f is None:
        return None
    if not callable(f):
        raise ValueError(f'{name} must be a callable t -> array of {dim} values')

    def g(t: float) -> np.ndarray:
        return np.asarray(f(t), dtype=float).reshape(-1)

    for tk in times:
        v = g(tk)
        if v.shape != (dim,):
            raise ValueError(f'{name}(t) must have {dim} values, got {v.size} at t = {tk:g}')
        if not np.all(np.isfinite(v)):
            raise ValueError(f'{name}(t) is NaN or Inf at t = {tk:g}')
    return g


@dataclass(frozen=True)
class LQSimulation:
    """A closed-loop run of x_dot = A x + B u + E w (13.24) and its cost (13.31).

    Attributes
    ----------
    t : (N,) times; x : (N, n) states; u : (N, m) inputs; e : (N, p) errors
    C (x - x_d) (13.30); J : float, the cost (13.31) over the run (terminal term included);
    J_t : (N,) the running part 1/2 int (e^T Q e + u^T R u) dt up to each t.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    e: np.ndarray
    J: float
    J_t: np.ndarray


@dataclass(frozen=True)
class LQFiniteHorizon:
    """Solution of the finite-horizon LQ trajectory-tracking problem (13.31), (13.37)-(13.43).

    Built by :func:`lq_finite_horizon`. The optimal control is

        u(t, x) = -R^-1 B^T [P(t) x + h_1(t) + h_2(t)] = -K(t) x + u_ff(t)      (13.37)

    with K = R^-1 B^T P the time-varying feedback gain and u_ff = -R^-1 B^T (h_1 + h_2) the
    feedforward of the known future reference x_d(t) (h_1) and disturbance w(t) (h_2).

    Attributes
    ----------
    t : (N,) numpy.ndarray
        Time grid on [t0, T] (increasing).
    P : (N, n, n) numpy.ndarray
        DRE solution (13.38) on the grid.
    K : (N, m, n) numpy.ndarray
        Feedback gain R^-1 B^T P(t) (u = -K x + u_ff, as ``lqr``'s K).
    h1, h2 : (N, n) numpy.ndarray
        Adjoint states (13.39) (reference) and (13.40) (disturbance) on the grid.
    A, B, C, Q, R, Qf, E : numpy.ndarray
        The problem (Q, Qf on the error e = C (x - x_d); E is n x 0 without disturbance).
    x_d, w : callable or None
        The known future reference and disturbance.
    sol : scipy.integrate.OdeSolution
        Dense output of the backward integration, y = [vec(P), h1, h2]; evaluates the
        solution between grid points.
    nfev : int
        Right-hand-side evaluations of the backward integration.
    """

    t: np.ndarray
    P: np.ndarray
    K: np.ndarray
    h1: np.ndarray
    h2: np.ndarray
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    Qf: np.ndarray = field(repr=False)
    E: np.ndarray = field(repr=False)
    x_d: Signal | None = field(repr=False)
    w: Signal | None = field(repr=False)
    sol: object = field(repr=False)
    nfev: int = 0

    @property
    def h(self) -> np.ndarray:
        """h_1 + h_2 on the grid, (N, n)."""
        return self.h1 + self.h2

    @property
    def u_ff(self) -> np.ndarray:
        """Feedforward -R^-1 B^T (h_1 + h_2) on the grid, (N, m)."""
        return -np.linalg.solve(self.R, self.B.T @ self.h.T).T

    def _y(self, t: float) -> np.ndarray:
        t = float(t)
        if not (self.t[0] - 1e-9 * max(1.0, abs(self.t[0])) <= t
                <= self.t[-1] + 1e-9 * max(1.0, abs(self.t[-1]))):
            raise ValueError(f't = {t:g} is outside the horizon [{self.t[0]:g}, '
                             f'{self.t[-1]:g}]')
        return self.sol(t)

    def P_at(self, t: float) -> np.ndarray:
        """P(t) (13.38) at any t of the horizon (dense output)."""
        n = self.A.shape[0]
        P = self._y(t)[:n * n].reshape(n, n)
        return 0.5 * (P + P.T)

    def K_at(self, t: float) -> np.ndarray:
        """K(t) = R^-1 B^T P(t), (m, n)."""
        return np.linalg.solve(self.R, self.B.T @ self.P_at(t))

    def h_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(h_1(t), h_2(t)) of (13.39)-(13.40)."""
        n = self.A.shape[0]
        y = self._y(t)
        return y[n * n:n * n + n], y[n * n + n:]

    def feedforward(self, t: float) -> np.ndarray:
        """u_ff(t) = -R^-1 B^T (h_1(t) + h_2(t)), (m,)."""
        h1, h2 = self.h_at(t)
        return -np.linalg.solve(self.R, self.B.T @ (h1 + h2))

    def u(self, t: float, x) -> np.ndarray:
        """The optimal control (13.37) at time t and state x, (m,)."""
        n = self.A.shape[0]
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (n,):
            raise ValueError(f'x must have {n} values, got {x.size}')
        y = self._y(t)
        P = y[:n * n].reshape(n, n)
        lam = 0.5 * (P + P.T) @ x + y[n * n:n * n + n] + y[n * n + n:]
        return -np.linalg.solve(self.R, self.B.T @ lam)

    def simulate(self, x0, control: Callable[[float, np.ndarray], object] | None = None,
                 t_eval=None, rtol: float = 1e-10, atol: float = 1e-12) -> LQSimulation:
        """Run the plant x_dot = A x + B u + E w(t) (13.24) from x(t0) = x0 over the horizon.

        Parameters
        ----------
        x0 : (n,) array_like
            Initial state.
        control : callable (t, x) -> (m,), optional
            The control law; default the optimal :meth:`u` (13.37). Another law (e.g. the
            LTI tracker u = G1 x + G2 y_d + G3 w of :func:`lqtracker`) gives its cost on the
            same problem for comparison.
        t_eval : (N,) array_like, optional
            Output times (default the solution's grid).
        rtol, atol : float
            Tolerances of :func:`scipy.integrate.solve_ivp` (DOP853).

        Returns
        -------
        LQSimulation
            The run and its cost (13.31), integrated with the state.
        """
        A, B, C, Q, R, E = self.A, self.B, self.C, self.Q, self.R, self.E
        n, m = B.shape
        x0 = finite_matrix('x0', np.asarray(x0, dtype=float).reshape(1, -1), (1, n))[0]
        law = self.u if control is None else control
        t0, T = float(self.t[0]), float(self.t[-1])
        t_eval = self.t if t_eval is None else np.asarray(t_eval, dtype=float)
        xd = self.x_d or (lambda t: np.zeros(n))
        w = self.w or (lambda t: np.zeros(E.shape[1]))

        def u_of(t, x):
            u = np.asarray(law(t, x), dtype=float).reshape(-1)
            if u.shape != (m,):
                raise ValueError(f'control must return {m} values, got {u.size}')
            return u

        def rhs(t, y):
            x = y[:n]
            u = u_of(t, x)
            e = C @ (x - xd(t))
            dx = A @ x + B @ u + E @ w(t)
            return np.concatenate((dx, [0.5 * (e @ Q @ e + u @ R @ u)]))

        res = scipy.integrate.solve_ivp(rhs, (t0, T), np.concatenate((x0, [0.0])),
                                        method='DOP853', t_eval=t_eval, rtol=rtol, atol=atol)
        if not res.success:
            raise ValueError(f'closed-loop integration failed: {res.message}')
        x = res.y[:n].T
        u = np.array([u_of(tk, xk) for tk, xk in zip(res.t, x)])
        e = np.array([C @ (xk - xd(tk)) for tk, xk in zip(res.t, x)])
        J_t = res.y[n]
        eT = e[-1] if np.isclose(res.t[-1], T) else C @ (res.y[:n, -1] - xd(T))
        J = float(J_t[-1] + 0.5 * eT @ self.Qf @ eT)
        return LQSimulation(res.t, x, u, e, J, J_t)


def lq_finite_horizon(A, B, C, Q, R, T: float, *, Qf=None, E=None, x_d: Signal | None = None,
                      w: Signal | None = None, t0: float = 0.0, t_eval=None, num: int = 1001,
                      method: str = 'DOP853', rtol: float = 1e-10,
                      atol: float = 1e-12) -> LQFiniteHorizon:
    """Finite-horizon LQ trajectory tracking, Section 13.1.3, (13.24)-(13.47).

    Minimizes J = 1/2 e(T)^T Q_f e(T) + 1/2 int_t0^T (e^T Q e + u^T R u) dt (13.31), e =
    C (x - x_d) (13.30), subject to x_dot = A x + B u + E w (13.24) with x_d(t) and w(t)
    known on the whole horizon. With Q~ = C^T Q C (13.36) and Q~_f = C^T Q_f C the solution
    (13.37) needs

        P_dot  = -P A - A^T P + P B R^-1 B^T P - Q~                 (13.38)
        h1_dot = -(A - B R^-1 B^T P)^T h1 + Q~ x_d                  (13.39)
        h2_dot = -(A - B R^-1 B^T P)^T h2 - P E w                   (13.40)
        P(T) = Q~_f,  h1(T) = -Q~_f x_d(T),  h2(T) = 0              (13.41)-(13.43)

    integrated backwards from T to t0. Instead of the Euler recursion (13.44) or the change
    of variable tau = T - t (13.45)-(13.47), :func:`scipy.integrate.solve_ivp` integrates
    directly from T down to t0 (it accepts a decreasing span; the same thing), with dense
    output so that P, h1, h2 are known between the grid points. For T -> infinity, P(t0) tends
    to the ARE solution P_inf (13.58) of :func:`lqr` and, for constant x_d and w, h1 and h2 to
    (13.62)-(13.63), i.e. the control to the LTI tracker (13.64)-(13.67) of
    :func:`lqtracker`.

    Parameters
    ----------
    A : (n, n), B : (n, m), C : (p, n) array_like
        Plant and output matrices.
    Q : (p, p) array_like
        Tracking-error weight, symmetric positive semi-definite.
    R : (m, m) array_like
        Input weight, symmetric positive definite.
    T : float
        Final time (s), > t0.
    Qf : (p, p) array_like, optional
        Terminal error weight (PSD), default 0 (the index (13.34)).
    E : (n, q) array_like, optional
        Disturbance matrix; needed with ``w``.
    x_d : callable t -> (n,), optional
        Desired state known for all t in [t0, T] (e.g. from the generator (13.32)); default 0.
    w : callable t -> (q,), optional
        Disturbance known for all t in [t0, T]; default 0.
    t0 : float
        Initial time.
    t_eval : array_like, optional
        Increasing grid in [t0, T] for the returned arrays; default ``num`` points.
    num : int
        Points of the default grid (>= 2).
    method, rtol, atol
        :func:`scipy.integrate.solve_ivp` integrator and tolerances (DOP853, 1e-10, 1e-12:
        about ten significant digits of P; 'Radau' or 'LSODA' for stiff plants).

    Returns
    -------
    LQFiniteHorizon
        t, P, K, h1, h2 on the grid; ``u(t, x)``, ``P_at``, ``K_at``, ``feedforward`` and
        ``simulate`` anywhere on the horizon.

    Raises
    ------
    ValueError
        A non-square A, shapes that do not fit, NaN/Inf, an asymmetric Q, R or Q_f, Q or Q_f
        not positive semi-definite, R not positive definite, T <= t0, ``w`` without E, a
        signal of the wrong size or not finite, or a failed integration.
    """
    A, B, C, Q, R, Qf, t0, T = _tracking_problem(A, B, C, Q, R, Qf, t0, T)
    n = B.shape[0]
    E, xd, wf = _known_signals(E, x_d, w, n, t0, T)
    grid = _output_grid(t0, T, t_eval, num, rtol, atol)
    Qt = C.T @ Q @ C                                    # (13.36)
    S = B @ np.linalg.solve(R, B.T)                     # B R^-1 B^T
    yT = _terminal_conditions(C.T @ Qf @ C, xd, T, n)   # (13.41)-(13.43)
    res, P, h1, h2 = _integrate_backwards(_riccati_rhs(A, S, Qt, E, xd, wf), T, t0, yT, n,
                                          grid, method, rtol, atol)
    K = np.linalg.solve(R, B.T @ P)
    return LQFiniteHorizon(t=res.t[::-1].copy(), P=P, K=K, h1=h1, h2=h2, A=A, B=B, C=C, Q=Q,
                           R=R, Qf=Qf, E=E, x_d=xd, w=wf, sol=res.sol, nfev=int(res.nfev))


def _tracking_problem(A, B, C, Q, R, Qf, t0, T) -> tuple:
    """The checked matrices and horizon of :func:`lq_finite_horizon`.

    Parameters
    ----------
    A, B, C, Q, R, Qf, t0, T
        As :func:`lq_finite_horizon` (``Qf`` None: zero).

    Returns
    -------
    tuple
        ``(A, B, C, Q, R, Qf, t0, T)``: arrays of the plant (13.24), the output (13.30) and
        the weights of the index (13.31); the horizon as floats.

    Raises
    ------
    ValueError
        Shapes that do not fit, NaN/Inf, an asymmetric or indefinite weight, T <= t0.
    """
    A, B = _system(A, B)
    n, m = B.shape
    C = finite_matrix('C', C, (None, n))
    p = C.shape[0]
    Q = positive_semidefinite('Q', symmetric_part('Q', finite_matrix('Q', Q, (p, p))))
    R = _input_weight(R, m)
    if Qf is None:
        Qf = np.zeros((p, p))
    else:
        Qf = positive_semidefinite('Qf', symmetric_part('Qf', finite_matrix('Qf', Qf, (p, p))))
    t0 = finite_number('t0', t0)
    T = finite_number('T', T)
    if T <= t0:
        raise ValueError(f'the final time T = {T:g} must be after t0 = {t0:g}')
    return A, B, C, Q, R, Qf, t0, T


def _known_signals(E, x_d: Signal | None, w: Signal | None, n: int, t0: float,
                   T: float) -> tuple[np.ndarray, Signal | None, Signal | None]:
    """The disturbance matrix and the known signals x_d(t), w(t) of (13.24), (13.30).

    Parameters
    ----------
    E : (n, q) array_like or None
        Disturbance matrix (None: no disturbance, q = 0).
    x_d, w : callable or None
        Desired state and disturbance, checked at t0, the middle of the horizon and T.
    n : int
        States.
    t0, T : float
        The horizon.

    Returns
    -------
    tuple
        ``(E, x_d, w)``: E as an (n, q) array, the signals as callables t -> array (None
        when not given).

    Raises
    ------
    ValueError
        ``w`` without E, a bad E, a signal of the wrong size or not finite.
    """
    if w is not None and E is None:
        raise ValueError('a disturbance w needs its matrix E (x_dot = A x + B u + E w)')
    E = np.zeros((n, 0)) if E is None else finite_matrix('E', E, (n, None))
    q = E.shape[1]
    times = (t0, 0.5 * (t0 + T), T)
    return E, _signal('x_d', x_d, n, times), _signal('w', w, q, times)


def _output_grid(t0: float, T: float, t_eval, num: int, rtol: float,
                 atol: float) -> np.ndarray:
    """The grid of the arrays :func:`lq_finite_horizon` returns, after checking the
    integrator's tolerances.

    Parameters
    ----------
    t0, T : float
        The horizon.
    t_eval : array_like or None
        Increasing grid in [t0, T] (None: ``num`` equally spaced points).
    num : int
        Points of the default grid (>= 2).
    rtol, atol : float
        Tolerances of the integration (> 0).

    Returns
    -------
    numpy.ndarray
        The increasing grid.

    Raises
    ------
    ValueError
        A tolerance that is not positive, a bad ``num`` or ``t_eval``.
    """
    for name, v in (('rtol', rtol), ('atol', atol)):
        if not (finite_number(name, v) > 0):
            raise ValueError(f'{name} must be positive, got {v}')
    if t_eval is None:
        if isinstance(num, bool) or not isinstance(num, (int, np.integer)) or num < 2:
            raise ValueError(f'num must be an integer >= 2, got {num!r}')
        return np.linspace(t0, T, int(num))
    grid = finite_matrix('t_eval', np.asarray(t_eval, dtype=float).reshape(1, -1))[0]
    if grid.size < 1 or np.any(np.diff(grid) <= 0) or grid[0] < t0 or grid[-1] > T:
        raise ValueError(f't_eval must be increasing within [{t0:g}, {T:g}]')
    return grid


def _riccati_rhs(A: np.ndarray, S: np.ndarray, Qt: np.ndarray, E: np.ndarray,
                 xd: Signal | None, wf: Signal | None) -> Callable:
    """The right-hand side of the backward equations (13.38)-(13.40).

    Parameters
    ----------
    A : (n, n) numpy.ndarray
        Plant matrix.
    S : (n, n) numpy.ndarray
        B R^-1 B^T.
    Qt : (n, n) numpy.ndarray
        Q~ = C^T Q C (13.36).
    E : (n, q) numpy.ndarray
        Disturbance matrix.
    xd, wf : callable or None
        The known desired state and disturbance.

    Returns
    -------
    callable
        ``rhs(t, y)`` of y = [vec P, h1, h2] for :func:`scipy.integrate.solve_ivp`.
    """
    n = A.shape[0]
    n2 = n * n

    def rhs(t, y):
        P = y[:n2].reshape(n, n)
        P = 0.5 * (P + P.T)
        PA = P @ A
        dP = -PA - PA.T + P @ S @ P - Qt                # (13.38)
        AcT = (A - S @ P).T
        dh1 = -AcT @ y[n2:n2 + n]                       # (13.39)
        if xd is not None:
            dh1 = dh1 + Qt @ xd(t)
        dh2 = -AcT @ y[n2 + n:]                         # (13.40)
        if wf is not None:
            dh2 = dh2 - P @ (E @ wf(t))
        return np.concatenate((dP.ravel(), dh1, dh2))
    return rhs


def _terminal_conditions(Qft: np.ndarray, xd: Signal | None, T: float,
                         n: int) -> np.ndarray:
    """y(T) = [vec P(T), h1(T), h2(T)] of (13.41)-(13.43).

    Parameters
    ----------
    Qft : (n, n) numpy.ndarray
        Q~_f = C^T Q_f C.
    xd : callable or None
        The desired state (None: zero).
    T : float
        Final time.
    n : int
        States.

    Returns
    -------
    numpy.ndarray
        P(T) = Q~_f (13.41), h1(T) = -Q~_f x_d(T) (13.42), h2(T) = 0 (13.43), stacked.
    """
    h1T = -Qft @ xd(T) if xd is not None else np.zeros(n)     # (13.42)
    return np.concatenate((Qft.ravel(), h1T, np.zeros(n)))    # (13.41), (13.43)


def _integrate_backwards(rhs: Callable, T: float, t0: float, yT: np.ndarray, n: int,
                         grid: np.ndarray, method: str, rtol: float, atol: float) -> tuple:
    """Integrate (13.38)-(13.40) from T down to t0 with dense output.

    Parameters
    ----------
    rhs : callable
        :func:`_riccati_rhs`.
    T, t0 : float
        Start and end of the (decreasing) span.
    yT : numpy.ndarray
        :func:`_terminal_conditions`.
    n : int
        States.
    grid : numpy.ndarray
        Increasing output grid in [t0, T].
    method, rtol, atol
        As :func:`lq_finite_horizon`.

    Returns
    -------
    tuple
        ``(res, P, h1, h2)``: the :func:`scipy.integrate.solve_ivp` result and, on the grid
        in increasing time, P (symmetrized, (N, n, n)), h1 and h2 ((N, n)).

    Raises
    ------
    ValueError
        The integrator refuses its arguments, fails, or returns NaN/Inf.
    """
    n2 = n * n
    try:
        res = scipy.integrate.solve_ivp(rhs, (T, t0), yT, method=method, t_eval=grid[::-1],
                                        dense_output=True, rtol=rtol, atol=atol)
    except (ValueError, TypeError) as exc:
        raise ValueError(f'backward integration refused: {exc}') from exc
    if not res.success:
        raise ValueError(f'backward integration of the Riccati equation failed: {res.message}')
    Y = res.y[:, ::-1].T
    if not np.all(np.isfinite(Y)):
        raise ValueError('the Riccati solution is not finite')
    P = Y[:, :n2].reshape(-1, n, n)
    P = 0.5 * (P + np.transpose(P, (0, 2, 1)))
    return res, P, Y[:, n2:n2 + n], Y[:, n2 + n:]
