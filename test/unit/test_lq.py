"""LQ core against the book (Example 13.4, (13.65)-(13.67)) and python-control as an oracle."""

import math

import control
import numpy as np
import pytest

from marine_gnc.control.lq import (
    are_residual, ctrb, dp_lq_model, is_stabilizable, lqr, lqtracker, obsv, rank)

# Example 13.4 / (13.160), written out here independently of config/ and models/.
M_BIS = np.array([[1.1274, 0.0, 0.0], [0.0, 1.8902, -0.0744], [0.0, -0.0744, 0.1278]])
D_BIS = np.array([[0.0358, 0.0, 0.0], [0.0, 0.1183, -0.0124], [0.0, -0.0041, 0.0308]])
L_PP, MASS, G = 76.2, 6.0e6, 9.81


def book_MD():
    T = np.diag([1.0, 1.0, L_PP])
    M = MASS * T @ M_BIS @ T
    D = MASS * math.sqrt(G / L_PP) * T @ D_BIS @ T
    return M, D


def bryson(e=(1.0, 1.0, math.radians(1)), v=(0.5, 0.5, math.radians(0.5)),
           f=(2e5, 2e5, 1e7), ti=(50.0, 50.0, 50.0)):
    e, v, f, ti = map(np.asarray, (e, v, f, ti))
    Qa = np.diag(np.concatenate((1 / (e * ti) ** 2, 1 / e ** 2, 1 / v ** 2, 1 / f ** 2)))
    return Qa, np.diag(1 / f ** 2)


def hamiltonian_care(A, B, Q, R):
    """Stabilizing ARE solution from the eigenvectors of the Hamiltonian (a second method)."""
    n = A.shape[0]
    Hm = np.block([[A, -B @ np.linalg.solve(R, B.T)], [-Q, -A.T]])
    w, V = np.linalg.eig(Hm)
    Vs = V[:, w.real < 0]
    assert Vs.shape[1] == n
    return np.real(Vs[n:] @ np.linalg.inv(Vs[:n]))


def test_book_scaling_M33():
    M, D = book_MD()
    assert M[2, 2] == pytest.approx(0.1278 * MASS * L_PP ** 2)
    assert M[2, 2] == pytest.approx(4.45e9, rel=2e-3)
    assert M[0, 0] == pytest.approx(1.1274 * MASS)


def test_example_13_4_ranks():
    M, D = book_MD()
    mdl = dp_lq_model(M, D, 100.0)        # A_thr = -I/100 as in Example 13.4
    assert np.allclose(mdl.A[6:, 6:], -np.eye(3) / 100)
    assert np.allclose(mdl.B[6:], np.eye(3) / 100)
    assert mdl.A.shape == (9, 9) and mdl.Aa.shape == (12, 12) and mdl.F.shape == (9, 9)
    assert rank(ctrb(mdl.A, mdl.B)) == 9
    assert rank(ctrb(mdl.Aa, mdl.Ba)) == 12
    assert rank(obsv(mdl.F, mdl.H)) == 9
    # the same ranks from python-control's matrices
    assert np.linalg.matrix_rank(control.ctrb(mdl.A, mdl.B)) == 9
    assert np.linalg.matrix_rank(control.ctrb(mdl.Aa, mdl.Ba)) == 12
    assert np.linalg.matrix_rank(control.obsv(mdl.F, mdl.H)) == 9
    assert np.allclose(ctrb(mdl.Aa, mdl.Ba), control.ctrb(mdl.Aa, mdl.Ba), rtol=1e-12,
                       atol=0)


def test_dp_model_blocks():
    M, D = book_MD()
    T = np.array([2.0, 3.0, 4.0])
    mdl = dp_lq_model(M, D, T)
    Minv = np.linalg.inv(M)
    assert np.allclose(mdl.A[:3, 3:6], np.eye(3))
    assert np.allclose(mdl.A[3:6, 3:6], -Minv @ D)
    assert np.allclose(mdl.A[3:6, 6:], Minv)
    assert np.allclose(np.diag(mdl.A[6:, 6:]), -1 / T)
    assert np.allclose(mdl.Aa[:3, 3:6], np.eye(3)) and np.all(mdl.Aa[:3, :3] == 0)
    assert np.allclose(mdl.F[6:, 3:6], Minv) and np.allclose(mdl.F[6:, 6:], -Minv @ D)
    with pytest.raises(ValueError):
        dp_lq_model(M, D, [2.0, 0.0, 2.0])


def test_lqr_dp_design_matches_python_control_and_are_residual():
    M, D = book_MD()
    mdl = dp_lq_model(M, D, 2.0)
    Qa, R = bryson()
    K, P, E = lqr(mdl.Aa, mdl.Ba, Qa, R)
    Kc, Pc, Ec = control.lqr(mdl.Aa, mdl.Ba, Qa, R)
    assert np.allclose(K, Kc, rtol=1e-8, atol=1e-8 * np.abs(Kc).max())
    assert np.allclose(P, Pc, rtol=1e-8, atol=1e-8 * np.abs(Pc).max())
    assert np.allclose(np.sort_complex(E), np.sort_complex(Ec), rtol=1e-8, atol=1e-10)
    res = are_residual(mdl.Aa, mdl.Ba, Qa, R, P)
    print(f'ARE relative residual (supply vessel, augmented DP design): {res:.2e}')
    assert res < 1e-8
    assert np.all(E.real < 0)
    # Example 13.4 model itself (A_thr = -I/100, no integral states)
    Q9 = Qa[3:, 3:]
    K9, P9, E9 = lqr(mdl.A, mdl.B, Q9, R)
    assert are_residual(mdl.A, mdl.B, Q9, R, P9) < 1e-8
    assert np.allclose(K9, control.lqr(mdl.A, mdl.B, Q9, R)[0], rtol=1e-8,
                       atol=1e-8 * np.abs(K9).max())


def test_lqr_random_system_three_ways():
    rng = np.random.default_rng(7)
    n, m = 6, 2
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    Cq = rng.normal(size=(n, n))
    Q = Cq @ Cq.T + 0.1 * np.eye(n)
    Rr = rng.normal(size=(m, m))
    R = Rr @ Rr.T + np.eye(m)
    K, P, E = lqr(A, B, Q, R)
    Kc, Pc, Ec = control.lqr(A, B, Q, R)
    Ph = hamiltonian_care(A, B, Q, R)
    assert np.allclose(P, Pc, rtol=1e-9, atol=1e-10)
    assert np.allclose(P, Ph, rtol=1e-7, atol=1e-8)
    assert np.allclose(K, Kc, rtol=1e-9, atol=1e-10)
    assert np.allclose(np.sort_complex(E), np.sort_complex(np.linalg.eigvals(A - B @ K)))
    assert np.allclose(np.sort_complex(E), np.sort_complex(Ec), rtol=1e-8, atol=1e-10)
    assert are_residual(A, B, Q, R, P) < 1e-12
    # a wrong P has a visible residual
    assert are_residual(A, B, Q, R, 1.01 * P) > 1e-4


def test_lqr_scalar_closed_form():
    a, b, q, r = 0.5, 2.0, 3.0, 0.7
    K, P, E = lqr([[a]], [[b]], [[q]], [[r]])
    p = r * (a + math.sqrt(a * a + b * b * q / r)) / b ** 2
    assert P[0, 0] == pytest.approx(p, rel=1e-12)
    assert K[0, 0] == pytest.approx(b * p / r, rel=1e-12)
    assert E[0].real == pytest.approx(-math.sqrt(a * a + b * b * q / r), rel=1e-12)


def test_uncontrollable_refused_with_ranks():
    A = np.diag([1.0, 2.0])          # second mode unstable and not actuated
    B = np.array([[1.0], [0.0]])
    ok, bad = is_stabilizable(A, B)
    assert not ok and bad == [2.0]
    with pytest.raises(ValueError, match=r'rank ctrb\(A, B\) = 1 < n = 2'):
        lqr(A, B, np.eye(2), [[1.0]])
    # DP model with the yaw input removed: the augmented model loses controllability
    M, D = book_MD()
    mdl = dp_lq_model(M, D, 2.0)
    Ba = mdl.Ba[:, :2]
    assert rank(ctrb(mdl.Aa, Ba)) < 12
    Qa, R = bryson()
    with pytest.raises(ValueError, match='not stabilizable'):
        lqr(mdl.Aa, Ba, Qa, R[:2, :2])
    # stable uncontrollable mode: stabilizable, accepted
    K, P, E = lqr(np.diag([1.0, -2.0]), B, np.eye(2), [[1.0]])
    assert np.all(E.real < 0)


@pytest.mark.parametrize('bad', [
    dict(Q=[[1.0, 0.5], [0.0, 1.0]]),        # asymmetric
    dict(Q=[[-1.0, 0.0], [0.0, 1.0]]),       # indefinite
    dict(R=[[0.0]]),                          # R not > 0
    dict(R=[[np.nan]]),
    dict(B=[[1.0, 0.0]]),                     # wrong shape
    dict(A=[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
])
def test_lqr_input_validation(bad):
    args = dict(A=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], Q=np.eye(2), R=[[1.0]])
    args.update(bad)
    with pytest.raises(ValueError):
        lqr(**args)


def test_lqtracker_scalar_closed_form():
    a, b, e, q, r = -0.3, 1.5, 0.8, 4.0, 0.5
    G1, G2, G3 = lqtracker([[a]], [[b]], [[1.0]], [[q]], [[r]], E=[[e]])
    s = math.sqrt(a * a + b * b * q / r)
    p = r * (a + s) / b ** 2
    assert G1[0, 0] == pytest.approx(-(a + s) / b, rel=1e-12)
    assert G2[0, 0] == pytest.approx(b * q / (r * s), rel=1e-12)       # (13.66)
    assert G3[0, 0] == pytest.approx(-b * p * e / (r * s), rel=1e-12)  # (13.67)
    # steady state: y/y_d = (b^2 q / r) / (a^2 + b^2 q / r) -> 1 for large q/r
    x_ss = -b * G2[0, 0] / (a + b * G1[0, 0])
    assert x_ss == pytest.approx((b * b * q / r) / s ** 2, rel=1e-12)
    _, _, G3n = lqtracker([[a]], [[b]], [[1.0]], [[q]], [[r]])
    assert G3n is None


def test_lqtracker_mass_damper_spring_formula():
    # ExLQtrack.m of the MSS toolbox: (13.50)-(13.51), Q = R = 1
    A = np.array([[0.0, 1.0], [-1.0, -2.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    E = np.array([[0.0], [1.0]])
    Q = np.array([[1.0]])
    R = np.array([[1.0]])
    G1, G2, G3 = lqtracker(A, B, C, Q, R, E)
    _, P, _ = control.lqr(A, B, C.T @ Q @ C, R)
    Rinv = np.linalg.inv(R)
    G1r = -Rinv @ B.T @ P
    T = np.linalg.inv((A + B @ G1r).T)
    assert np.allclose(G1, G1r, rtol=1e-10)
    assert np.allclose(G2, -Rinv @ B.T @ T @ C.T @ Q, rtol=1e-10)
    assert np.allclose(G3, Rinv @ B.T @ T @ P @ E, rtol=1e-10)
    assert G1.shape == (1, 2) and G2.shape == (1, 1) and G3.shape == (1, 1)
    # closed form for this system: P solves a 2x2 ARE with p12 = sqrt(2) - 1
    assert P[0, 1] == pytest.approx(math.sqrt(2) - 1, rel=1e-10)
