"""Exact discretization of both DP observers for any diagonal noise and gain (issue 17).

The Kalman filter's bias noise and the passive observer's K_4 may differ between North and
East; then the vessel-parallel model used by the cached paths is no longer independent of the
heading. Each observer's discretization is compared here with a brute-force one of the model
written out directly in NED with R(psi) (no vessel-parallel coordinates, no rotation trick):

- Kalman filter: Phi = expm(A dt); Gamma and Q_d = int_0^dt e^{As} Qc e^{A^T s} ds by
  20-node Gauss-Legendre quadrature of expm(A s) (the integrand is entire; 30 nodes agree to
  1e-14), for 100 random anisotropic parameter sets, headings and steps.
- Passive observer: the one-step increment x(dt) - x(0) of ``predict`` for random states,
  inputs and injection masks against scipy's ``solve_ivp`` (DOP853, rtol 1e-13) of the NED
  observer ODE (Fossen (2011) (11.128)-(11.132) with the WF model of §11.3.6).

The cached path rotates its discretization to the heading with the basis of
``rotation_basis``; that basis is checked against S X S^T for random matrices.

Relative errors are per block of the state (one physical unit per block; a block whose
reference is exactly zero is compared with the largest entry after scaling the bias to an
acceleration). With the default (isotropic) parameters both observers must give bitwise what
they gave before this change: a fixed 200-step input sequence and its final state, within
round-off (``REL``; a stored float result is not compared bitwise across CPUs, issue 23).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from marine_gnc.estimation.common import rotation_basis, rotation_weights
from marine_gnc.estimation.kalman import DPKalmanFilter, KalmanParams, wave_model
from marine_gnc.estimation.passive import PassiveObserver, PassiveParams, passive_gains
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')
M_H = 0.5 * (V.M[0, 0] + V.M[1, 1])
FORCE = np.array([M_H, M_H, V.M[2, 2]])
#: state blocks of one unit each: xi1, xi2, eta, b, nu split into North/East and yaw
BLOCKS = [slice(i, i + 2) if k == 0 else slice(i + 2, i + 3)
          for i in range(0, 15, 3) for k in (0, 1)]
#: state scales for the zero-block check (bias as an acceleration)
TX = np.ones(15)
TX[9:12] = FORCE
TOL = 1e-9
N_CASES = 100


def _block_rel(X, Xref, cols=True):
    """Largest relative error over the state blocks (rows, and columns if ``cols``)."""
    col_blocks = BLOCKS if cols else [slice(None)]
    tc = TX if cols else np.ones(X.shape[1])
    scale = np.abs(Xref * tc[None, :] / TX[:, None]).max()
    worst = 0.0
    for bi in BLOCKS:
        for bj in col_blocks:
            d = np.abs(X[bi, bj] - Xref[bi, bj]).max()
            ref = np.abs(Xref[bi, bj]).max()
            if ref > 0.0:
                worst = max(worst, d / ref)
            else:
                d_s = np.abs((X[bi, bj] - Xref[bi, bj]) * tc[bj][None, :] / TX[bi][:, None])
                worst = max(worst, d_s.max() / scale)
    return worst


def _cov_rel(Q, Qref):
    """max |Q - Qref|_ij / sqrt(Qref_ii Qref_jj): relative to the standard deviations."""
    s = np.sqrt(np.diag(Qref))
    return (np.abs(Q - Qref) / np.outer(s, s)).max()


# ----------------------------------------------------------------------------- Kalman


def _kalman_ned(p: KalmanParams, psi: float):
    """A, B, Qc of the 15-state DP model written directly in NED (kalman.py docstring)."""
    R = Rz(psi)
    Minv = np.linalg.inv(V.M)
    w0 = 2 * math.pi / p.wave_period
    A = np.zeros((15, 15))
    A[:6, :6] = wave_model(np.full(3, w0), np.full(3, p.wave_damping))
    A[6:9, 12:15] = R                                  # eta_dot = R nu
    A[9:12, 9:12] = -np.eye(3) / p.bias_time_constant
    A[12:15, 9:12] = Minv @ R.T                        # M nu_dot = ... + R^T b
    A[12:15, 12:15] = -Minv @ V.D
    B = np.zeros((15, 3))
    B[12:15] = Minv
    Qc = np.zeros((15, 15))
    Qc[3:6, 3:6] = np.diag(np.asarray(p.wave_std) ** 2 * 4 * p.wave_damping * w0)
    Qc[9:12, 9:12] = np.diag((np.asarray(p.bias_noise) * FORCE) ** 2)
    Qc[12:15, 12:15] = np.diag(np.asarray(p.accel_noise) ** 2)
    return A, B, Qc


def _quadrature(A, B, Qc, dt, n=20):
    """Gamma = int e^{As} ds B and Q_d = int e^{As} Qc e^{A^T s} ds over [0, dt]."""
    x, w = np.polynomial.legendre.leggauss(n)
    Q, G = np.zeros_like(A), np.zeros_like(B)
    for s, ws in zip(0.5 * dt * (x + 1), 0.5 * dt * w):
        E = expm(A * s)
        Q += ws * E @ Qc @ E.T
        G += ws * E @ B
    return G, 0.5 * (Q + Q.T)


def _random_kalman(rng):
    bn = 10 ** rng.uniform(-5.0, -2.0, 3)
    while abs(bn[0] / bn[1] - 1) < 0.05:                # clearly anisotropic
        bn[1] = 10 ** rng.uniform(-5.0, -2.0)
    p = KalmanParams(bias_noise=bn, accel_noise=10 ** rng.uniform(-6.0, -3.0, 3),
                     wave_std=10 ** rng.uniform(-2.5, 0.3, 3),
                     bias_time_constant=float(10 ** rng.uniform(1.5, 4.0)),
                     wave_period=float(rng.uniform(5.0, 15.0)),
                     wave_damping=float(rng.uniform(0.05, 0.3)))
    return p, float(rng.uniform(-math.pi, math.pi)), float(rng.choice([0.05, 0.1, 0.2, 0.5, 1.0]))


def test_kalman_anisotropic_bias_noise_matches_brute_force():
    """Phi, Gamma, Q_d equal the direct NED discretization to 1e-9 for 100 random sets."""
    rng = np.random.default_rng(17)
    err = {'Phi': 0.0, 'Gamma': 0.0, 'Qd': 0.0, 'Qd_std': 0.0}
    for _ in range(N_CASES):
        p, psi, dt = _random_kalman(rng)
        f = DPKalmanFilter(V.M, V.D, p)
        Phi, Gam, Qd = f.discretize(dt, psi)
        A, B, Qc = _kalman_ned(f.params, psi)
        Gr, Qr = _quadrature(A, B, Qc, dt)
        err['Phi'] = max(err['Phi'], _block_rel(Phi, expm(A * dt)))
        err['Gamma'] = max(err['Gamma'], _block_rel(Gam, Gr, cols=False))
        err['Qd'] = max(err['Qd'], _block_rel(Qd, Qr))
        err['Qd_std'] = max(err['Qd_std'], _cov_rel(Qd, Qr))
    print('Kalman, anisotropic bias noise, max relative error:', err)
    assert max(err.values()) < TOL, err


def test_kalman_issue_case_north_bias_entry():
    """The issue's case: N/E bias noise 10:1 at psi = 1 rad, the North bias entry of Q_d."""
    p = KalmanParams(bias_noise=(5e-4, 5e-5, 2e-5))
    f = DPKalmanFilter(V.M, V.D, p)
    _, _, Qd = f.discretize(0.1, 1.0)
    A, B, Qc = _kalman_ned(f.params, 1.0)
    _, Qr = _quadrature(A, B, Qc, 0.1)
    assert Qd[9, 9] == pytest.approx(Qr[9, 9], rel=1e-12)
    assert Qd[10, 10] == pytest.approx(Qr[10, 10], rel=1e-12)


def test_kalman_general_path_agrees_with_cached_path_when_isotropic():
    """The general (q_N != q_E) discretization, forced with equal noise, is the cached one."""
    f = DPKalmanFilter(V.M, V.D)
    g = DPKalmanFilter(V.M, V.D)
    g._isotropic = False
    for dt, psi in ((0.1, 0.3), (0.05, -2.0), (0.2, 3.0)):
        a, b = f.discretize(dt, psi), g.discretize(dt, psi)
        for x, y in zip(a, b):
            assert _block_rel(x, y, cols=x.shape[1] == 15) < 1e-12


def test_rotation_basis_gives_the_rotated_matrix():
    """sum_k w_k(psi) X_k = S X S^T (and S X) for random X and headings, to round-off."""
    rng = np.random.default_rng(3)
    pairs = ((6, 7), (9, 10))
    worst = 0.0
    for _ in range(50):
        psi = float(rng.uniform(-4.0, 4.0))
        c, s = math.cos(psi), math.sin(psi)
        S = np.eye(15)
        for i, j in pairs:
            S[i, i] = S[j, j] = c
            S[i, j], S[j, i] = -s, s
        X, G = rng.standard_normal((15, 15)), rng.standard_normal((15, 3))
        w = rotation_weights(psi)
        for got, ref in ((np.tensordot(w, rotation_basis(X, pairs), 1), S @ X @ S.T),
                         (np.tensordot(w, rotation_basis(G, pairs, False), 1), S @ G)):
            worst = max(worst, np.abs(got - ref).max() / np.abs(ref).max())
    assert worst < 1e-15


# ----------------------------------------------------------------------------- passive


def _passive_rhs(obs: PassiveObserver, psi: float, tau, y, inject):
    """The NED observer ODE x_dot = f(x) for heading psi, tau and y held (11.128)-(11.132)."""
    g = obs.gains
    p = obs.params
    R = Rz(psi)
    Minv = np.linalg.inv(V.M)
    Aw = wave_model(np.full(3, g['omega_0']), np.full(3, p.wave_damping))
    mask = np.array([inject[0], inject[0], inject[1]], dtype=float)
    tb = p.bias_time_constant

    def f(_t, x):
        xi, eta, b, nu = x[:6], x[6:9], x[9:12], x[12:15]
        yt = mask * (y - eta - xi[3:6])
        return np.concatenate((
            Aw @ xi + g['K1'] @ yt,
            R @ nu + g['K2'] @ yt,
            (-b / tb if math.isfinite(tb) else 0.0 * b) + g['K3'] @ yt,
            Minv @ (-V.D @ nu + R.T @ b + tau + R.T @ g['K4'] @ yt)))
    return f


def _random_passive(rng):
    k4 = 10 ** rng.uniform(-2.5, -0.5, 3)
    while abs(k4[0] / k4[1] - 1) < 0.05:
        k4[1] = 10 ** rng.uniform(-2.5, -0.5)
    tp = float(rng.uniform(6.0, 14.0))
    tb = float(10 ** rng.uniform(2.0, 4.0))
    p = PassiveParams(wave_period=tp, k4=k4, bias_time_constant=tb,
                      k3_ratio=float(rng.uniform(2.0 / tb, 0.5 * 2 * math.pi / tp)),
                      notch_damping=float(rng.uniform(0.5, 1.5)),
                      cutoff_ratio=float(rng.uniform(1.05, 1.5)))
    psi = float(rng.uniform(-math.pi, math.pi))
    x = np.concatenate((rng.normal(0, 1.0, 3), rng.normal(0, 0.5, 2), rng.normal(0, 0.01, 1),
                        rng.normal(0, 10.0, 2), [psi], rng.normal(0, 1.0, 3) * FORCE * 0.02,
                        rng.normal(0, 0.3, 2), rng.normal(0, 0.003, 1)))
    tau = rng.normal(0, 1.0, 3) * FORCE * 0.03
    y = np.concatenate((x[6:8] + x[3:5] + rng.normal(0, 2.0, 2), [psi + x[5] + 0.02]))
    inject = (bool(rng.random() < 0.8), bool(rng.random() < 0.8))
    return p, x, tau, y, inject, float(rng.choice([0.05, 0.1, 0.2, 0.5]))


def _passive_step(obs: PassiveObserver, x, tau, y, inject, dt):
    """One ``predict`` from state x with y held, the injection mask set by the ages."""
    obs.initialize(x[6:9])
    obs.x_ = x.copy()
    obs._y = y.copy()
    obs.position_age = 0.0 if inject[0] else 10 * obs.params.position_hold
    obs.heading_age = 0.0 if inject[1] else 10 * obs.params.heading_hold
    obs.predict(tau, dt, psi_meas=x[8])
    return obs.x_ - x


def test_passive_anisotropic_k4_matches_brute_force():
    """One-step increments equal a tight solve_ivp of the NED ODE to 1e-9 (100 random sets)."""
    rng = np.random.default_rng(1717)
    worst = 0.0
    for _ in range(N_CASES):
        p, x, tau, y, inject, dt = _random_passive(rng)
        obs = PassiveObserver(V.M, V.D, p)
        dx = _passive_step(obs, x, tau, y, inject, dt)
        yw = y.copy()       # what predict injects: the heading measured near the estimate
        yw[2] = x[5] + x[8] + ssa(y[2] - x[5] - x[8])
        rhs = _passive_rhs(obs, x[8], tau, yw, inject)
        atol = 1e-16 * np.maximum(np.abs(x), TX)
        sol = solve_ivp(rhs, (0.0, dt), x, method='DOP853', rtol=1e-13, atol=atol)
        dref = sol.y[:, -1] - x
        for b in BLOCKS:
            worst = max(worst, np.abs(dx[b] - dref[b]).max() / np.abs(dref[b]).max())
    print(f'passive, anisotropic k4, max relative error of the one-step increments: {worst:.3g}')
    assert worst < TOL


def test_passive_general_path_agrees_with_cached_path_when_isotropic():
    """The general (k4 N != E) path, forced with the default gains, is the cached one."""
    rng = np.random.default_rng(3)
    _, x, tau, y, inject, dt = _random_passive(rng)
    a = PassiveObserver(V.M, V.D)
    b = PassiveObserver(V.M, V.D)
    b._isotropic = False
    da = _passive_step(a, x, tau, y, inject, dt)
    db = _passive_step(b, x, tau, y, inject, dt)
    for blk in BLOCKS:
        assert np.abs(da[blk] - db[blk]).max() <= 1e-12 * np.abs(da[blk]).max()


def test_passive_gains_are_the_anisotropic_ones():
    """K_4 keeps the North and East values it is given (no silent averaging)."""
    g = passive_gains(PassiveParams(k4=(0.02, 0.08, 0.05)), V.M)
    assert g['K4'][0, 0] / M_H == pytest.approx(0.02)
    assert g['K4'][1, 1] / M_H == pytest.approx(0.08)


# ----------------------------------------------------------------------------- defaults


def _fixed_run(obs, n=200):
    """A fixed input sequence: heading 0.3 + 0.8 sin(0.005 k), tau, GNSS every 5th step."""
    obs.update_position([1.0, 2.0, 0.0], 0.3)
    for k in range(n):
        t = 0.1 * k
        psi = 0.3 + 0.8 * math.sin(0.05 * t)
        tau = [2e5 * math.sin(0.3 * t), 1e5 * math.cos(0.2 * t), 3e6 * math.sin(0.1 * t)]
        dt = 0.1 if k % 7 else 0.05
        obs.predict(tau, dt, psi_meas=psi)
        obs.update_heading(psi + 0.001 * math.sin(1.3 * t))
        if k % 5 == 0:
            obs.update_position([1.0 + 0.5 * math.sin(0.7 * t), 2.0 + 0.4 * math.cos(0.9 * t),
                                 0.0], psi)
    P = obs.P if isinstance(obs, DPKalmanFilter) else np.zeros(0)
    return P, obs.x


#: recorded from the code before the issue 17 change (commit 814f38f plus the working tree),
#: final state entries 6 (xi/eta North) and 9 (bias North), and the whole final state of the
#: same run recorded on an AMD EPYC (Zen 4, AVX-512) at the change of issue 23, whose entries
#: 6 and 9 differ from the first recording by 4e-16 and 2e-15 relative
REFERENCE = {
    'DPKalmanFilter': ((-3.8520199592493984, -313490.14123201877), [
        0.780157444879352, -1.4199962900825673, 0.04319096703836023, 0.9195894662530544,
        -0.22974521464604197, 0.02031662910875952, -3.8520199592493967, -6.656467814661333,
        0.9507055980262964, -313490.14123201935, 375650.0652494154, 1029857.1816609357,
        0.03397083148317637, 0.029314729807250733, 0.022947717760966435]),
    'PassiveObserver': ((-3.558276744993416, 67876.8883312112), [
        0.023291386011988935, -0.8699495589033135, 0.03730907937593311, 0.7781973881826338,
        0.02557077251405604, 0.01923434696844732, -3.558276744993419, -7.2563843683373115,
        0.939007326664443, 67876.8883312119, -111826.7567309367, 5410540.514984563,
        -0.11532994530289459, -0.21995139620866352, 0.023061487727889622]),
}
#: relative to the largest entry of each state block: 200 steps of round-off on another CPU
#: (measured: 2e-15) against a change of any parameter (1e-3 of a gain moves it by > 1e-5)
REL = 1e-10


@pytest.mark.repro
@pytest.mark.parametrize('cls', [DPKalmanFilter, PassiveObserver])
def test_default_parameters_unchanged(cls):
    """Default (isotropic) parameters: the cached path gives what it gave before issue 17,
    within round-off (a stored result: tolerance, not bits); two runs here: bitwise."""
    _, x = _fixed_run(cls(V.M, V.D, antenna=(10.0, 2.0, -5.0)))
    (ref_n, ref_bn), ref = REFERENCE[cls.__name__]
    ref = np.array(ref)
    for blk in BLOCKS:
        assert np.abs(x[blk] - ref[blk]).max() <= REL * np.abs(ref[blk]).max(), blk
    assert abs(x[6] - ref_n) <= REL * abs(ref_n) and abs(x[9] - ref_bn) <= REL * abs(ref_bn)
    _, x2 = _fixed_run(cls(V.M, V.D, antenna=(10.0, 2.0, -5.0)))
    assert np.array_equal(x, x2)
