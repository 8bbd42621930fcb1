"""Finite-horizon LQ trajectory tracking (Fossen §13.1.3, (13.24)-(13.67)) against the book.

Example 13.2 (mass-damper-spring (13.48)-(13.55), T = 10 s, Q = 1000, R = 5 as in the MSS
script ``ExLQFinHor.m``): P(0) of the differential Riccati equation (13.38); P(t) against a
second method (the Hamiltonian's matrix exponential); for T -> infinity the gains of
:func:`lqr` (13.58) and, for constant x_d and w, the LTI tracker of :func:`lqtracker`
(13.62)-(13.67); on the example's known time-varying reference and disturbance the
time-varying gains with feedforward track at a lower cost (13.34) than the LTI tracker, and
the cost is stationary (optimal) under perturbations of u; bad problems are refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
from scipy.linalg import expm

from marine_gnc.control.lq import (
    LQFiniteHorizon, dp_lq_model, lq_finite_horizon, lqr, lqtracker)

# Example 13.2, (13.50)-(13.55), m = k = 1, d = 2
A = np.array([[0.0, 1.0], [-1.0, -2.0]])
B = np.array([[0.0], [1.0]])
E = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
AD = np.array([[0.0, 1.0], [-1.0, -1.0]])          # reference generator (13.53)
BD = np.array([[0.0], [1.0]])
Q, R, T = 1000.0, 5.0, 10.0                         # ExLQFinHor.m
X0 = np.array([1.0, 2.0])                           # ExLQFinHor.m
#: P(0) printed with Example 13.2 (the issue's acceptance figure)
P0_BOOK = np.array([[380.555, 65.887], [65.887, 17.548]])


def w_of(t):
    """w = cos t (13.52)."""
    return np.array([math.cos(t)])


def reference(T_end=T):
    """x_d(t) of the generator (13.53) with r = sin t (13.55), x_d(0) = 0, dense output."""
    sol = scipy.integrate.solve_ivp(
        lambda t, x: AD @ x + BD[:, 0] * math.sin(t), (0.0, T_end), np.zeros(2),
        method='DOP853', dense_output=True, rtol=1e-12, atol=1e-14).sol
    return lambda t: sol(t)


def example(**kw) -> LQFiniteHorizon:
    return lq_finite_horizon(A, B, C, Q, R, kw.pop('T', T), E=E, x_d=reference(), w=w_of,
                             **kw)


def riccati_expm(A, B, C, Q, R, Qf, T, t):
    """P(t) from [X; Y](t) = expm(H (t - T)) [I; Q~_f], P = Y X^-1 (a second method)."""
    n = A.shape[0]
    Qt = C.T @ np.atleast_2d(Q) @ C
    S = B @ np.linalg.solve(np.atleast_2d(R), B.T)
    H = np.block([[A, -S], [-Qt, -A.T]])
    XY = expm(H * (t - T)) @ np.vstack((np.eye(n), C.T @ np.atleast_2d(Qf) @ C))
    return np.linalg.solve(XY[:n].T, XY[n:].T).T


def test_example_13_2_P0_and_the_riccati_solution():
    sol = example()
    P0 = sol.P[0]
    print(f'\nExample 13.2: P(0) = {P0.tolist()}, book {P0_BOOK.tolist()}, '
          f'{sol.nfev} rhs evaluations')
    np.testing.assert_allclose(P0, P0_BOOK, rtol=1e-4)
    assert sol.t[0] == 0.0 and sol.t[-1] == T and sol.P.shape == (1001, 2, 2)
    np.testing.assert_allclose(sol.P[-1], 0.0, atol=1e-12)          # (13.41), Q_f = 0
    np.testing.assert_allclose(sol.K, np.linalg.solve([[R]], B.T @ sol.P), rtol=1e-12)
    # P(t) on the grid and between grid points, against the matrix exponential
    for t in (0.0, 5.0, 8.0, 9.5, 9.9, 9.987):
        want = riccati_expm(A, B, C, Q, R, 0.0, T, t)
        np.testing.assert_allclose(sol.P_at(t), want, rtol=1e-8, atol=1e-9 * 380.0)
    # P(t) symmetric positive semi-definite everywhere, growing backwards from P(T) = 0
    assert np.all(np.linalg.eigvalsh(sol.P[:-1]) > 0)
    assert np.all(np.diff(sol.P[:, 0, 0]) <= 1e-9)
    # h(T) = 0 (Q_f = 0) and the feedforward is not trivial
    np.testing.assert_allclose(sol.h[-1], 0.0, atol=1e-12)
    assert np.abs(sol.u_ff).max() > 1.0


def test_terminal_weight():
    """Q_f > 0: P(T) = C^T Q_f C, h_1(T) = -C^T Q_f C x_d(T) (13.41)-(13.42); P(t) as the
    matrix exponential gives it."""
    xd = reference()
    sol = lq_finite_horizon(A, B, C, Q, R, 2.0, Qf=50.0, x_d=xd)
    np.testing.assert_allclose(sol.P[-1], [[50.0, 0.0], [0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(sol.h1[-1], [-50.0 * xd(2.0)[0], 0.0], rtol=1e-12)
    for t in (0.0, 1.0, 1.9):
        np.testing.assert_allclose(sol.P_at(t), riccati_expm(A, B, C, Q, R, 50.0, 2.0, t),
                                   rtol=1e-8)


def test_gains_converge_to_lqr_for_long_horizons():
    """K(0) -> K_inf of the ARE (13.58) as T grows, from any terminal weight."""
    K_inf, P_inf, _ = lqr(A, B, C.T * Q @ C, R)
    errs = {}
    for T_ in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        K0 = lq_finite_horizon(A, B, C, Q, R, T_, num=2).K[0]
        errs[T_] = float(np.abs(K0 - K_inf).max() / np.abs(K_inf).max())
    print('\n|K(0) - K_lqr| / |K_lqr| for T =', {k: f'{v:.2e}' for k, v in errs.items()})
    assert errs[0.5] > 1e-2                                   # a short horizon is different
    assert errs[0.5] > errs[1.0] > errs[2.0]                   # converging ...
    assert all(errs[T_] < 1e-6 for T_ in (5.0, 10.0, 20.0, 50.0))   # ... within 1e-6
    # a terminal weight changes P(T) but not the limit; a slower design converges later
    K0 = lq_finite_horizon(A, B, C, Q, R, 20.0, Qf=1e4, num=2).K[0]
    assert np.abs(K0 - K_inf).max() / np.abs(K_inf).max() < 1e-6
    K1, _, E1 = lqr(A, B, C.T @ C, 1.0)                      # ExLQtrack.m: Q = R = 1
    slow = {T_: float(np.abs(lq_finite_horizon(A, B, C, 1.0, 1.0, T_, num=2).K[0] - K1).max()
                      / np.abs(K1).max()) for T_ in (2.0, 5.0, 20.0)}
    print(f'Q = R = 1 (slowest pole {E1.real.max():.3f} 1/s):',
          {k: f'{v:.2e}' for k, v in slow.items()})
    assert slow[2.0] > 1e-3 and slow[20.0] < 1e-6


def test_gains_converge_to_lqr_on_the_dp_model():
    """The 12-state DP model with integral action (13.171) and Bryson weights (LQLaw's
    defaults): K(0) of a 3000 s horizon equals lqr's gain (slowest pole about 0.01 1/s)."""
    from marine_gnc.models.vessel import load_vessel
    v = load_vessel('supply_vessel')
    mdl = dp_lq_model(v.M, v.D, v.layout.time_constants_dof)
    e, vel, f, ti = (np.array(x) for x in ((1.0, 1.0, math.radians(1.0)),
                                           (0.5, 0.5, math.radians(0.5)),
                                           (1e5, 1e5, 5e6), (50.0, 50.0, 50.0)))
    Qa = np.diag(np.concatenate((1 / (e * ti) ** 2, 1 / e ** 2, 1 / vel ** 2, 1 / f ** 2)))
    Rd = np.diag(1 / f ** 2)
    K_inf, _, E_cl = lqr(mdl.Aa, mdl.Ba, Qa, Rd)
    sol = lq_finite_horizon(mdl.Aa, mdl.Ba, np.eye(12), Qa, Rd, 3000.0, num=2)
    err = float(np.abs(sol.K[0] - K_inf).max() / np.abs(K_inf).max())
    print(f'\nDP model (slowest pole {E_cl.real.max():.4f} 1/s): |K(0) - K_lqr| / |K_lqr| = '
          f'{err:.2e}')
    assert err < 1e-6


def test_constant_reference_and_disturbance_give_the_lti_tracker():
    """x_d, w constant and T large: h_1(0), h_2(0) are (13.62)-(13.63) and u(0, x) is the LTI
    tracker u = G1 x + G2 y_d + G3 w (13.64)-(13.67) of lqtracker."""
    xd, w = np.array([1.5, 0.0]), np.array([0.7])
    sol = lq_finite_horizon(A, B, C, Q, R, 20.0, E=E, x_d=lambda t: xd, w=lambda t: w)
    G1, G2, G3 = lqtracker(A, B, C, Q, R, E)
    _, P_inf, _ = lqr(A, B, C.T * Q @ C, R)
    AcT = (A + B @ G1).T
    h1 = np.linalg.solve(AcT, C.T * Q @ C @ xd)                      # (13.62)
    h2 = -np.linalg.solve(AcT, P_inf @ E @ w)                        # (13.63)
    np.testing.assert_allclose(sol.h1[0], h1, rtol=1e-8)
    np.testing.assert_allclose(sol.h2[0], h2, rtol=1e-8)
    for x in (np.zeros(2), X0, np.array([-3.0, 0.5])):
        want = G1 @ x + G2 @ (C @ xd) + G3 @ w
        np.testing.assert_allclose(sol.u(0.0, x), want, rtol=1e-8)


def test_time_varying_tracking_costs_less_than_the_lti_tracker():
    """Example 13.2 on its known reference (13.53)-(13.55) and disturbance (13.52): the
    time-varying gains with the feedforward h_1, h_2 against lqtracker's LTI law on the same
    plant and reference; the cost (13.34) of each."""
    sol = example()
    xd = sol.x_d
    G1, G2, G3 = lqtracker(A, B, C, Q, R, E)

    def lti(t, x):
        return G1 @ x + G2 @ (C @ xd(t)) + G3 @ w_of(t)          # (13.64)

    tv = sol.simulate(X0)
    st = sol.simulate(X0, control=lti)
    ee_tv = float(scipy.integrate.trapezoid(Q * tv.e[:, 0] ** 2, tv.t) / 2)
    ee_st = float(scipy.integrate.trapezoid(Q * st.e[:, 0] ** 2, st.t) / 2)
    print(f'\nExample 13.2 tracking cost J (13.34): time-varying LQ {tv.J:.4f}, LTI '
          f'lqtracker {st.J:.4f} (error part 1/2 int Q e^2: {ee_tv:.4f} vs {ee_st:.4f}); '
          f'max |e| after 2 s {np.abs(tv.e[tv.t > 2]).max():.4f} vs '
          f'{np.abs(st.e[st.t > 2]).max():.4f}')
    assert tv.J < st.J
    assert tv.J < 0.9 * st.J             # not a rounding difference
    # the optimum is stationary: perturbing u by +-eps d(t) raises J by the same amount
    # (the first variation vanishes), quadratically in eps

    def dJ(eps):
        return sol.simulate(X0, control=lambda t, x: sol.u(t, x) + eps * math.sin(3 * t)).J \
            - tv.J
    d1, d2, d3 = dJ(0.2), dJ(-0.2), dJ(0.4)
    print(f'J(u* +- 0.2 sin 3t) - J* = {d1:.3e}, {d2:.3e}; eps 0.4: {d3:.3e}')
    assert d1 > 0 and d2 > 0
    assert abs(d1 - d2) < 1e-6 * d1
    assert d3 == pytest.approx(4 * d1, rel=1e-6)


def test_u_is_the_book_law_and_evaluates_between_grid_points():
    sol = example(num=11)
    x = np.array([0.3, -0.2])
    for t in (0.0, 0.123, 4.56, 10.0):
        h1, h2 = sol.h_at(t)
        want = -(B.T @ (sol.P_at(t) @ x + h1 + h2)) / R                # (13.37)
        np.testing.assert_allclose(sol.u(t, x), want, rtol=1e-12)
        np.testing.assert_allclose(sol.u(t, x), -sol.K_at(t) @ x + sol.feedforward(t),
                                   rtol=1e-12)
    # the dense output agrees with a fine grid
    fine = example(num=1001)
    np.testing.assert_allclose(sol.P_at(4.56), fine.P_at(4.56), rtol=1e-9)
    with pytest.raises(ValueError, match='outside the horizon'):
        sol.u(10.5, x)
    with pytest.raises(ValueError, match='2 values'):
        sol.u(1.0, [1.0, 2.0, 3.0])


def _xd_bad_size(t):
    return np.zeros(3)


def _xd_nan(t):
    return np.array([np.nan, 0.0])


@pytest.mark.parametrize('kw,match', [
    ({'A': np.ones((2, 3))}, 'square'),
    ({'B': np.ones((3, 1))}, 'B must have shape'),
    ({'C': np.ones((1, 3))}, 'C must have shape'),
    ({'Q': -1.0}, 'Q must be positive semi-definite'),
    ({'Q': np.ones((2, 2))}, 'Q must have shape'),
    ({'R': 0.0}, 'R must be positive definite'),
    ({'R': -5.0}, 'R must be positive definite'),
    ({'Qf': -1.0}, 'Qf must be positive semi-definite'),
    ({'T': 0.0}, 'final time'),
    ({'T': -1.0}, 'final time'),
    ({'T': float('nan')}, 'T must be finite'),
    ({'T': float('inf')}, 'T must be finite'),
    ({'A': [[0.0, np.nan], [-1.0, -2.0]]}, 'A contains NaN'),
    ({'Q': [[1.0, 2.0], [0.0, 1.0]], 'C': np.eye(2)}, 'Q must be symmetric'),
    ({'w': w_of, 'E': None}, 'needs its matrix E'),
    ({'E': np.ones((3, 1))}, 'E must have shape'),
    ({'x_d': _xd_bad_size}, r'x_d\(t\) must have 2 values'),
    ({'x_d': _xd_nan}, r'x_d\(t\) is NaN'),
    ({'x_d': [1.0, 0.0]}, 'callable'),
    ({'num': 1}, 'num'),
    ({'t_eval': [0.0, 11.0]}, 't_eval'),
    ({'rtol': 0.0}, 'rtol'),
    ({'method': 'Euler'}, 'refused'),
])
def test_bad_problems_are_refused_with_the_reason(kw, match):
    args = {'A': A, 'B': B, 'C': C, 'Q': Q, 'R': R, 'T': T}
    args.update({k: kw.pop(k) for k in list(kw) if k in args})
    with pytest.raises(ValueError, match=match):
        lq_finite_horizon(args['A'], args['B'], args['C'], args['Q'], args['R'], args['T'],
                          **kw)
