"""DP Kalman filter (Fossen (2011) §11.3.6): discretization, wave filtering, gating, dropouts.

The data are made here, independently of the filter: the project's plant (load_vessel().step)
under a PD on the true state with a smooth reference and a constant current, and WF motion
from a second-order linear wave-response model s / (s^2 + 2 lambda w0 s + w0^2) driven by
white noise (scipy.signal), superposed on GNSS (2 Hz, 0.3 m, at the antenna lever arm) and
heading (10 Hz, 0.1 deg) measurements. The filter runs at 10 Hz.
"""

import math

import control
from filterpy.kalman import KalmanFilter
import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm, solve_continuous_lyapunov
from scipy.signal import cont2discrete, lfilter, welch

from marine_gnc.estimation.kalman import DPKalmanFilter, KalmanParams, wave_model
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.models.vessel import load_vessel

DT = 0.1
T_END = 800.0
T_CONV = 200.0
TP = 9.0
W0 = 2 * math.pi / TP
WF_STD = (0.5, 0.5, math.radians(0.6))
GNSS_EVERY = 5          # 2 Hz at a 10 Hz filter
DROPOUT = (400.0, 430.0)
JUMP_K = 3000           # a GNSS sample at t = 300 s


def _wave_motion(n: int, rng: np.random.Generator) -> np.ndarray:
    """WF motion (n x 3) of s / (s^2 + 2 lambda w0 s + w0^2) driven by white noise."""
    num, den = [1.0, 0.0], [1.0, 2 * 0.1 * W0, W0 ** 2]
    b, a, _ = cont2discrete((num, den), DT, method='zoh')
    out = np.zeros((n, 3))
    for j in range(3):
        w = rng.standard_normal(n + 3000) / math.sqrt(DT)
        s = lfilter(b.ravel(), a, w)[3000:]
        out[:, j] = s * WF_STD[j] / s.std()
    return out


@pytest.fixture(scope='module')
def data():
    """Truth, tau and measurements of an 800 s station-keeping run with a setpoint change."""
    rng = np.random.default_rng(1)
    v = load_vessel('supply_vessel')
    n = int(round(T_END / DT))
    wf = _wave_motion(n, rng)
    v_c = 0.5 * np.array([-math.cos(math.radians(45)), -math.sin(math.radians(45))])
    Md = np.diag(np.diag(v.M))
    wn = 0.06
    Kp, Kd = Md * wn ** 2, Md * 2 * 0.9 * wn
    x = np.zeros(6)
    X, TAU = np.zeros((n, 6)), np.zeros((n, 3))
    ref, ref_d, wr = np.zeros(3), np.zeros(3), 0.05       # critically damped reference
    for k in range(n):
        goal = np.array([10.0, 10.0, math.radians(30)]) if k * DT >= 100 else np.zeros(3)
        ref_dd = wr ** 2 * (goal - ref) - 2 * wr * ref_d
        ref, ref_d = ref + DT * ref_d, ref_d + DT * ref_dd
        e = x[:3] - ref
        e[2] = ssa(e[2])
        tau = -Rz(x[2]).T @ (Kp @ e) - Kd @ x[3:]
        X[k], TAU[k] = x, tau
        x = v.step(x, tau, v_c, DT)
    r = v.gnss_antenna[:2]
    psi_t = X[:, 2] + wf[:, 2]
    lever = np.stack([np.cos(psi_t) * r[0] - np.sin(psi_t) * r[1],
                      np.sin(psi_t) * r[0] + np.cos(psi_t) * r[1]], axis=1)
    gnss = X[:, :2] + wf[:, :2] + lever + 0.3 * rng.standard_normal((n, 2))
    hdg = ssa(psi_t + math.radians(0.1) * rng.standard_normal(n))
    b_true = [Rz(X[k, 2]) @ (v.M @ v.derivatives(X[k], TAU[k], v_c)[3:] + v.D @ X[k, 3:]
                             - TAU[k]) for k in range(0, n, 10)]
    return dict(v=v, X=X, tau=TAU, wf=wf, gnss=gnss, hdg=hdg, n=n, b_true=np.repeat(b_true, 10, 0))


def _run(d, dropout=None, modify=None, skip=None):
    """Filter run over the data; returns the filter and per-step histories."""
    v = d['v']
    f = DPKalmanFilter(v.M, v.D, KalmanParams(wave_period=TP), antenna=v.gnss_antenna)
    n = d['n']
    eta, ppos, dr, age = np.zeros((n, 3)), np.zeros(n), np.zeros(n, bool), np.zeros(n)
    bias = np.zeros((n, 3))
    acc = np.ones(n, bool)
    for k in range(n):
        if k:
            f.predict(d['tau'][k - 1], DT, d['hdg'][k - 1])
        f.update_heading(d['hdg'][k])
        t = k * DT
        if k % GNSS_EVERY == 0 and k != skip and not (dropout and dropout[0] <= t < dropout[1]):
            p = d['gnss'][k] if modify is None or k != modify[0] else d['gnss'][k] + modify[1]
            acc[k] = f.update_position(p, d['hdg'][k])
        eta[k], ppos[k] = f.eta, np.trace(f.P_eta[:2, :2])
        dr[k], age[k], bias[k] = f.dead_reckoning, f.position_age, f.bias
    return dict(f=f, eta=eta, ppos=ppos, dr=dr, age=age, acc=acc, bias=bias)


@pytest.fixture(scope='module')
def nominal(data):
    return _run(data)


def _band_power(x: np.ndarray, fs: float) -> float:
    """Power of x in the band w0 +-30 % (Welch PSD, linear detrend per segment)."""
    f, p = welch(x, fs=fs, nperseg=int(128 * fs), detrend='linear')
    band = (f >= 0.7 * W0 / (2 * math.pi)) & (f <= 1.3 * W0 / (2 * math.pi))
    return float(p[band].sum())


# --------------------------------------------------------------------------- model
def test_discretization_matches_independent_oracles():
    """Phi, Gamma against python-control's c2d and Q_d against quadrature, psi = 40 deg."""
    v = load_vessel()
    p = KalmanParams()
    f = DPKalmanFilter(v.M, v.D, p)
    psi, dt = math.radians(40.0), 0.1
    # the 15-state model written out directly in NED with R(psi) (not vessel-parallel)
    R = Rz(psi)
    Minv = np.linalg.inv(v.M)
    A = np.zeros((15, 15))
    A[:6, :6] = wave_model(np.full(3, W0), np.full(3, 0.1))
    A[6:9, 12:15] = R
    A[9:12, 9:12] = -np.eye(3) / p.bias_time_constant
    A[12:15, 9:12] = Minv @ R.T
    A[12:15, 12:15] = -Minv @ v.D
    B = np.zeros((15, 3))
    B[12:15] = Minv
    sysd = control.c2d(control.ss(A, B, np.eye(15), np.zeros((15, 3))), dt, method='zoh')
    Phi, Gam, Qd = f.discretize(dt, psi)
    np.testing.assert_allclose(Phi, sysd.A, atol=1e-10)
    np.testing.assert_allclose(Gam, sysd.B, rtol=1e-8, atol=1e-18)
    Qc = f._Qc
    Qref, _ = quad_vec(lambda s: expm(A * s) @ Qc @ expm(A * s).T, 0.0, dt, epsabs=0,
                       epsrel=1e-10)
    np.testing.assert_allclose(Qd, Qref, rtol=1e-6, atol=1e-12 * np.abs(Qref).max())


def test_wave_noise_gives_configured_wf_std():
    """The stationary std of eta_w of the filter's WF model equals wave_std (Lyapunov)."""
    v = load_vessel()
    p = KalmanParams(wave_std=(0.7, 0.4, 0.01))
    f = DPKalmanFilter(v.M, v.D, p)
    Aw = f._A0[:6, :6]
    Pw = solve_continuous_lyapunov(Aw, -f._Qc[:6, :6])
    np.testing.assert_allclose(np.sqrt(np.diag(Pw)[3:]), [0.7, 0.4, 0.01], rtol=1e-9)


# ---------------------------------------------------------------------- estimation
def test_lf_estimate_accuracy(data, nominal):
    """LF position RMS < 0.5 m and heading RMS < 0.5 deg against ground truth."""
    k0 = int(T_CONV / DT)
    X, eta = data['X'][k0:], nominal['eta'][k0:]
    e_pos = np.hypot(eta[:, 0] - X[:, 0], eta[:, 1] - X[:, 1])
    e_psi = ssa(eta[:, 2] - X[:, 2])
    rms_pos = math.sqrt(np.mean(e_pos ** 2))
    rms_psi = math.degrees(math.sqrt(np.mean(e_psi ** 2)))
    # the raw (lever-arm corrected) measurement is far worse: the filter removes the WF part
    h = data['hdg'][k0:]
    r = data['v'].gnss_antenna[:2]
    raw = data['gnss'][k0:] - np.stack([np.cos(h) * r[0] - np.sin(h) * r[1],
                                        np.sin(h) * r[0] + np.cos(h) * r[1]], axis=1)
    rms_raw = math.sqrt(np.mean(np.sum((raw - X[:, :2]) ** 2, axis=1)))
    print(f'RMS position {rms_pos:.3f} m (measurement {rms_raw:.3f} m), '
          f'heading {rms_psi:.3f} deg')
    assert rms_pos < 0.3 * rms_raw
    assert rms_pos < 0.5
    assert rms_psi < 0.5
    f = nominal['f']
    assert f.counters.position_rejected <= 2 and f.counters.heading_rejected <= 5
    assert f.counters.resets == 0
    # the bias is what the linear model misses (current, nonlinear damping, Coriolis):
    # b = R(psi) (M nu_dot + D nu - tau) from the plant; its mean over the last 400 s
    k1 = int(400.0 / DT)
    b_est = nominal['bias'][k1:].mean(axis=0)
    b_true = np.mean(data['b_true'][k1:], axis=0)
    print('bias estimate', b_est.round(0), 'true', b_true.round(0))
    assert np.linalg.norm(b_est[:2] - b_true[:2]) < 0.1 * np.linalg.norm(b_true[:2])
    assert abs(b_est[2] - b_true[2]) < 0.2 * abs(b_true[2])


def test_wave_frequency_power_removed(data, nominal):
    """Power of the LF estimate near w0 (+-30 %) < 10 % of the measurement's, N, E and psi."""
    k0 = int(T_CONV / DT)
    idx = np.arange(k0, data['n'], GNSS_EVERY)
    r = data['v'].gnss_antenna[:2]
    h = data['hdg'][idx]
    meas = data['gnss'][idx] - np.stack([np.cos(h) * r[0] - np.sin(h) * r[1],
                                         np.sin(h) * r[0] + np.cos(h) * r[1]], axis=1)
    eta = nominal['eta']
    ratios = [_band_power(eta[idx, j], 2.0) / _band_power(meas[:, j], 2.0) for j in range(2)]
    ratios.append(_band_power(np.unwrap(eta[k0:, 2]), 10.0)
                  / _band_power(np.unwrap(data['hdg'][k0:]), 10.0))
    print('WF band power ratio estimate/measurement (N, E, psi):', np.round(ratios, 5))
    assert max(ratios) < 0.10


def test_gnss_dropout_dead_reckoning_and_reconvergence(data, nominal):
    """30 s without GNSS: error < 3 m, covariance grows, dead reckoning flagged, reconverges."""
    run = _run(data, dropout=DROPOUT)
    k_a, k_b = int(DROPOUT[0] / DT), int(DROPOUT[1] / DT)
    X, eta = data['X'], run['eta']
    err = np.hypot(eta[:, 0] - X[:, 0], eta[:, 1] - X[:, 1])
    print(f'max error in dropout {err[k_a:k_b].max():.3f} m')
    assert err[k_a:k_b].max() < 3.0
    # covariance of the position grows (sampled each second) and is far above nominal
    pp = run['ppos'][k_a:k_b:10]
    assert np.all(np.diff(pp) > 0)
    assert pp[-1] > 5 * nominal['ppos'][k_b - 1]
    assert run['dr'][k_a + 30] and run['dr'][k_b - 1] and not run['dr'][k_a - 1]
    # the last fix before the dropout came at k_a - GNSS_EVERY
    assert run['age'][k_b - 1] == pytest.approx((k_b - 1 - k_a + GNSS_EVERY) * DT, abs=1e-6)
    # back: no rejections caused by the dropout, error back to nominal level in 60 s
    assert run['f'].counters.resets == 0
    assert not run['dr'][k_b + 1]
    k_r = k_b + 600
    rms_after = math.sqrt(np.mean(err[k_r:] ** 2))
    print(f'RMS error from 60 s after the dropout {rms_after:.3f} m')
    assert rms_after < 0.5


def test_gnss_outlier_is_gated_and_counted(data, nominal):
    """A 50 m jump in one GNSS sample is rejected, counted and changes nothing."""
    jumped = _run(data, modify=(JUMP_K, np.array([50.0, 0.0])))
    skipped = _run(data, skip=JUMP_K)
    f = jumped['f']
    assert not jumped['acc'][JUMP_K]
    assert f.counters.position_rejected == nominal['f'].counters.position_rejected + 1
    # identical to not having had the sample at all
    np.testing.assert_array_equal(jumped['eta'], skipped['eta'])
    assert np.abs(jumped['eta'][JUMP_K] - nominal['eta'][JUMP_K]).max() < 0.1


def test_repeated_rejections_reset_position():
    """A persistent 100 m offset (a real relocation) is accepted after N rejections."""
    v = load_vessel()
    p = KalmanParams(max_consecutive_rejections=4)
    f = DPKalmanFilter(v.M, v.D, p)
    f.update_position([0.0, 0.0], 0.0)
    results = []
    for _ in range(5):
        f.predict(np.zeros(3), 0.5, 0.0)
        results.append(f.update_position([100.0, 0.0], 0.0))
    assert results == [False, False, False, True, True]
    assert f.counters.resets == 1
    assert f.eta[0] == pytest.approx(100.0, abs=1.0)


# ------------------------------------------------------------------------ behaviour
def test_initialization_from_first_fix_and_lever_arm():
    """First fix initializes eta = p_ant - R(psi) r_ant; heading before it is ignored."""
    v = load_vessel()
    f = DPKalmanFilter(v.M, v.D, antenna=[-10.0, 2.0, -20.0])
    assert not f.update_heading(0.3)
    f.predict(np.zeros(3), 0.1, 0.3)          # no-op before initialization
    assert not f.initialized
    psi = math.radians(90.0)
    assert f.update_position([5.0, 7.0, 0.0], psi)
    # R(90 deg) (-10, 2) = (-2, -10): the CO is 2 m north and 10 m east of the antenna
    np.testing.assert_allclose(f.eta, [7.0, 17.0, psi], atol=1e-12)
    assert f.position_age == 0.0 and not f.dead_reckoning


def test_heading_innovation_is_wrapped():
    """A heading measurement across +-pi moves the estimate the short way."""
    v = load_vessel()
    f = DPKalmanFilter(v.M, v.D)
    f.update_position([0.0, 0.0], math.radians(179.0))
    for _ in range(20):
        f.predict(np.zeros(3), 0.1, math.radians(-179.5))
        assert f.update_heading(math.radians(-179.5))
    assert abs(ssa(f.eta[2] - math.radians(-179.5))) < math.radians(0.3)
    assert -math.pi <= f.eta[2] < math.pi


@pytest.mark.parametrize('call', [
    lambda f: f.predict([np.nan, 0, 0], 0.1, 0.0),
    lambda f: f.predict([0, 0, 0], float('inf'), 0.0),
    lambda f: f.predict([0, 0, 0], -0.1, 0.0),
    lambda f: f.predict([0, 0], 0.1, 0.0),
    lambda f: f.predict([0, 0, 0], 0.1, float('nan')),
    lambda f: f.update_position([np.nan, 1.0], 0.0),
    lambda f: f.update_position([1.0, 2.0], float('nan')),
    lambda f: f.update_position([1.0, 2.0, 3.0, 4.0], 0.0),
    lambda f: f.update_position('abc', 0.0),
    lambda f: f.update_heading(float('nan')),
    lambda f: f.update_heading(None),
])
def test_bad_input_raises_and_keeps_state(call):
    v = load_vessel()
    f = DPKalmanFilter(v.M, v.D)
    f.update_position([1.0, 2.0], 0.1)
    f.predict([1e4, 0, 0], 0.1, 0.1)
    x, P, age, c = f.x, f.P, f.position_age, (f.counters.position_accepted,
                                              f.counters.heading_accepted)
    with pytest.raises(ValueError):
        call(f)
    np.testing.assert_array_equal(f.x, x)
    np.testing.assert_array_equal(f.P, P)
    assert f.position_age == age
    assert (f.counters.position_accepted, f.counters.heading_accepted) == c


@pytest.mark.parametrize('kwargs', [
    dict(wave_period=0.0), dict(wave_damping=-0.1), dict(wave_std=(1.0, 1.0)),
    dict(position_std=float('nan')), dict(gate_probability=1.0),
    dict(max_consecutive_rejections=-1), dict(bias_noise=(0.0, 1e-3, 1e-6)),
])
def test_bad_params_raise(kwargs):
    v = load_vessel()
    with pytest.raises(ValueError):
        DPKalmanFilter(v.M, v.D, KalmanParams(**kwargs))


def test_bad_model_raises():
    v = load_vessel()
    with pytest.raises(ValueError):
        DPKalmanFilter(np.eye(2), v.D)
    with pytest.raises(ValueError):
        DPKalmanFilter(-v.M, v.D)
    with pytest.raises(ValueError):
        DPKalmanFilter(v.M, v.D, antenna=[np.nan, 0.0])


# ------------------------------------------------------------ the written-out update
def _filterpy_update(x, P, y, H, R):
    """filterpy's KalmanFilter.update (Joseph form) with the innovation y handed in as z."""
    kf = KalmanFilter(dim_x=15, dim_z=H.shape[0])
    kf.x, kf.P = x.copy(), P.copy()
    kf.update(H @ x + y, R=R, H=H)
    if not -math.pi <= kf.x[8] < math.pi:
        kf.x[8] = ssa(kf.x[8])
    return kf.x, kf.P


@pytest.mark.parametrize('kind', ['heading', 'position'])
def test_written_out_update_equals_filterpys(kind):
    """update_heading / update_position (the Joseph form written out for H = E_a + E_b)
    give filterpy's Joseph-form update to round-off: random SPD P, accepted innovations,
    headings across +-pi so that the heading innovation is wrapped."""
    rng = np.random.default_rng(11)
    v = load_vessel()
    H = np.zeros((1, 15) if kind == 'heading' else (2, 15))
    if kind == 'heading':
        H[0, 5] = H[0, 8] = 1.0
    else:
        H[0, 3] = H[0, 6] = H[1, 4] = H[1, 7] = 1.0
    worst_x = worst_P = 0.0
    wrapped = 0
    for _ in range(200):
        f = DPKalmanFilter(v.M, v.D)
        f.update_position([0.0, 0.0], 0.0)
        A = rng.standard_normal((15, 15)) * 10 ** rng.uniform(-1.5, 0.5, 15)[:, None]
        P = A @ A.T + 1e-4 * np.eye(15)
        x = rng.standard_normal(15)
        x[8] = rng.choice([-1.0, 1.0]) * (math.pi - rng.uniform(0.0, 0.05))
        f.kf.x, f.kf.P = x.copy(), P.copy()
        R = np.array([[f.params.heading_std ** 2]]) if kind == 'heading' else \
            np.eye(2) * f.params.position_std ** 2
        L = np.linalg.cholesky(H @ P @ H.T + R)
        y = L @ rng.uniform(-1.5, 1.5, H.shape[0])         # NIS below the 0.9999 gate
        if kind == 'heading':
            psi = ssa(float(H[0] @ x + y[0]))
            wrapped += abs(psi - H[0] @ x) > math.pi
            assert f.update_heading(psi)
            y = np.array([ssa(psi - H[0] @ x)])
        else:
            assert f.update_position(H @ x + y, 0.0)
        x_ref, P_ref = _filterpy_update(x, P, y, H, R)
        # relative to the prior standard deviations: each state in its own scale
        sd = np.sqrt(np.diag(P))
        worst_x = max(worst_x, (np.abs(f.kf.x - x_ref) / sd).max())
        worst_P = max(worst_P, (np.abs(f.kf.P - P_ref) / np.outer(sd, sd)).max())
        assert f.counters.resets == 0
    print(f'\n{kind}: largest difference to filterpy in prior standard deviations: '
          f'x {worst_x:.2g}, P {worst_P:.2g} ({wrapped} wrapped innovations)')
    assert worst_x < 1e-12 and worst_P < 1e-12
    assert kind == 'position' or wrapped > 50


def test_tau_check_fast_path_keeps_the_full_checks_outcome():
    """A float64 3-vector with a finite sum passes as it is; one whose sum overflows is
    still finite and accepted; non-finite or wrong-shape ones raise as before."""
    v = load_vessel()
    f = DPKalmanFilter(v.M, v.D)
    f.update_position([0.0, 0.0], 0.0)
    f.predict(np.array([1e308, 1e308, 0.0]), 0.1, 0.0)
    for bad in (np.array([np.inf, -np.inf, 0.0]), np.array([1.0, np.nan, 0.0]),
                np.zeros(4), np.zeros(3, dtype=np.float32) * np.nan):
        x = f.x
        with pytest.raises(ValueError):
            f.predict(bad, 0.1, 0.0)
        np.testing.assert_array_equal(f.x, x)
