"""Issue 6: passive observer, separation principle, backstepping DP and WOPC (in-process).

Closed loops in pure numpy: the supply vessel plant of :mod:`marine_gnc.sim.vessel` (nonlinear
damping, wind, wave drift, WF motion, GNSS/gyro noise) with an ideal allocation behind a
first-order thruster lag (2 s, the supply vessel's time constants) and the per-DOF thrust
capability. Step 0.2 s (RK4; 45 steps per wave period), so the long runs of the acceptance take
seconds. Numbers are printed (pytest -s) for the closing note.
"""

import math

import numpy as np
import pytest

from marine_gnc.metrics import dp as metrics
from marine_gnc.allocation.thrust_allocation import ThrustAllocator
from marine_gnc.control.dp.nonlinear import (BacksteppingAccelLaw, BacksteppingLaw,
                                             PDBiasLaw, WOPCLaw, backstepping_gains)
from marine_gnc.control.dp.pid import PIDLaw
from marine_gnc.control.dp.registry import make_law
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.estimation.kalman import DPKalmanFilter
from marine_gnc.estimation.passive import PassiveObserver, PassiveParams, passive_gains
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.sim.vessel import EnvironmentSettings
from support.ideal_plant import CAP, DT, Loop, V, calm

W0 = 2.0 * math.pi / 9.0


# ------------------------------------------------------------------ §13.3.9 experiment
SP = np.array([208.0, 334.0, math.radians(-150.0)])
WIND_FROM = SP[2] - math.radians(30.0)          # about 30 deg off the port bow
STEPS = (0.0, 350.0, 800.0, 1700.0)
T_END = 2000.0


def experiment_env(t: float) -> EnvironmentSettings:
    """No disturbance to 350 s, wind step at 350 s, waves from 800 s, both off at 1700 s."""
    if t < 350.0 or t >= 1700.0:
        return calm()
    kw = dict(wind_speed=15.0, wind_direction_from=WIND_FROM)
    if t >= 800.0:
        kw.update(wave_hs=2.5, wave_direction_from=WIND_FROM)
    return calm(**kw)


def run_experiment():
    """pd_bias + passive observer through the §13.3.9 timeline; returns recorded arrays."""
    loop = Loop(calm(), x0=[200.0, 325.0, math.radians(-140.0), 0.0, 0.0, 0.0])
    obs = PassiveObserver(V.M, V.D, PassiveParams(), antenna=V.gnss_antenna)
    law = make_law('pd_bias', V, tau_max=CAP)
    ref = ReferenceModel3(wn=0.05)
    ref.reset(loop.p.eta.copy())
    ref.set_setpoint(SP)
    rec = {k: [] for k in ('t', 'eta', 'est', 'b', 'btrue', 'tau', 'gnss', 'psi')}
    phase = None
    for k in range(int(T_END / DT)):
        t = k * DT
        ph = sum(t >= s for s in STEPS)
        if ph != phase:
            phase = ph
            loop.p.configure(experiment_env(t))
        m = loop.p.measure()
        if m.gnss is not None:
            obs.update_position(m.gnss, m.heading)
        obs.update_heading(m.heading)
        eta_d, ed, edd = ref.update(dt=DT)
        rec['est'].append(obs.eta)
        rec['b'].append(obs.bias)
        tau = law.update(obs.eta, obs.nu, eta_d, ed, edd, DT, bias=obs.bias)
        obs.predict(tau, DT, m.heading)
        rec['t'].append(t)
        rec['eta'].append(loop.p.eta.copy())
        rec['btrue'].append(loop.p.bias_ned.copy())
        rec['tau'].append(tau)
        rec['gnss'].append(np.full(2, np.nan) if m.gnss is None else m.gnss[:2])
        rec['psi'].append(m.heading)
        loop.step(tau)
    return {k: np.array(v) for k, v in rec.items()}


def run_unfiltered(duration=700.0):
    """The same PD law fed with the measurements (no wave filter): total position from the
    GNSS (lever arm removed), gyro heading, the total (LF + WF) velocity and the true bias,
    in the wind and waves of 800-1700 s."""
    env = experiment_env(1000.0)
    loop = Loop(env, x0=[SP[0], SP[1], SP[2], 0.0, 0.0, 0.0])
    law = make_law('pd_bias', V, tau_max=CAP)
    y = SP.copy()
    taus = []
    for _ in range(int(duration / DT)):
        m = loop.p.measure()
        if m.gnss is not None:
            y[:2] = m.gnss[:2] - (Rz(m.heading) @ np.r_[V.gnss_antenna[:2], 0.0])[:2]
        y[2] = m.heading
        nu_w = Rz(loop.p.eta[2]).T @ loop.p.waves.eta_w_dot
        tau = law.update(y, loop.p.nu + nu_w, SP, np.zeros(3), np.zeros(3), DT,
                         bias=loop.p.bias_ned)
        taus.append(tau)
        loop.step(tau)
    return np.array(taus)


@pytest.fixture(scope='module')
def experiment():
    return run_experiment()


def test_passive_gains_follow_the_book_formulas():
    """K1, K2 from omega_0, zeta_n, lambda, omega_c (11.138)-(11.141); 1/T << K3/K4 < w0."""
    p = PassiveParams(wave_period=9.0, wave_damping=0.1, notch_damping=1.0, cutoff_ratio=1.2)
    g = passive_gains(p, V.M)
    wc = 1.2 * W0
    assert np.allclose(np.diag(g['K1'][:3]), -2 * 0.9 * wc / W0)
    assert np.allclose(np.diag(g['K1'][3:]), 2 * W0 * 0.9)
    assert np.allclose(np.diag(g['K2']), wc)
    ratio = np.diag(g['K3']) / np.diag(g['K4'])
    assert np.all(1.0 / 1000.0 < ratio) and np.all(ratio < W0)
    # the error dynamics (all measurements injected) are exponentially stable
    obs = PassiveObserver(V.M, V.D, p)
    assert np.linalg.eigvals(obs.error_dynamics).real.max() < -1e-3
    for bad, why in ((dict(notch_damping=0.05), 'zeta_n > lambda'),
                     (dict(cutoff_ratio=0.9), 'omega_c > omega_0'),
                     (dict(k3_ratio=1.0), 'K3/K4 < omega_0')):
        with pytest.raises(ValueError, match=why.split()[0]):
            PassiveObserver(V.M, V.D, PassiveParams(**bad))


def test_passive_step_matches_the_continuous_observer():
    """One predict step equals the book's continuous observer (11.128)-(11.132) in NED,
    integrated by scipy's solve_ivp with y, tau and R(y_psi) held (independent oracle)."""
    from scipy.integrate import solve_ivp
    from marine_gnc.estimation.kalman import wave_model
    p = PassiveParams()
    g = passive_gains(p, V.M)
    obs = PassiveObserver(V.M, V.D, p)
    rng = np.random.default_rng(7)
    obs.initialize([5.0, -3.0, 0.4])
    scale = np.r_[[0.3] * 6, [1.0, 1.0, 0.02], [2e4, 2e4, 1e6], [0.1, 0.1, 0.002]]
    obs.x_ = obs.x_ + rng.normal(0.0, 1.0, 15) * scale
    obs._y = np.array([5.5, -2.0, 0.42])
    tau = np.array([1e5, -5e4, 2e6])
    x0, y, psi = obs.x, obs._y.copy(), 0.42
    R = Rz(psi)
    Aw = wave_model(np.full(3, g['omega_0']), np.full(3, p.wave_damping))
    Minv = np.linalg.inv(V.M)

    def f(_, x):
        xi, eta, b, nu = x[:6], x[6:9], x[9:12], x[12:]
        yt = y - eta - xi[3:]
        return np.concatenate((Aw @ xi + g['K1'] @ yt, R @ nu + g['K2'] @ yt,
                               -b / p.bias_time_constant + g['K3'] @ yt,
                               Minv @ (-V.D @ nu + R.T @ b + tau + R.T @ g['K4'] @ yt)))
    ref = solve_ivp(f, (0.0, 0.5), x0, rtol=1e-10, atol=1e-10).y[:, -1]
    obs.predict(tau, 0.5, psi)
    assert np.allclose(obs.x, ref, rtol=1e-6, atol=1e-6)


def test_passive_observer_refuses_nan_and_gates_outliers():
    obs = PassiveObserver(V.M, V.D)
    assert obs.update_position([10.0, 20.0], 0.3)
    x0 = obs.x
    for bad in ([math.nan, 0.0], [1.0], 'ab'):
        with pytest.raises(ValueError):
            obs.update_position(bad, 0.3)
    with pytest.raises(ValueError):
        obs.predict([0.0, math.inf, 0.0], 0.1)
    with pytest.raises(ValueError):
        obs.update_heading(math.nan)
    assert np.array_equal(obs.x, x0)
    assert obs.update_position([10.1, 20.0], 0.3)
    assert not obs.update_position([80.0, 20.0], 0.3)          # 70 m jump: outlier
    assert obs.counters.position_rejected == 1
    for _ in range(12):                                          # believed after 10 in a row
        obs.update_position([80.0, 20.0], 0.3)
    assert obs.counters.resets == 1 and abs(obs.eta[0] - 80.0) < 1.0


@pytest.mark.slow
def test_separation_principle_experiment(experiment):
    """Acceptance 1: error < 1 m / 2 deg within 150 s of each step; bias within 10 %."""
    a = experiment
    t = a['t']
    pe = np.hypot(*(a['eta'][:, :2] - SP[:2]).T)
    he = np.degrees(np.abs(ssa(a['eta'][:, 2] - SP[2])))
    ends = list(STEPS[1:]) + [T_END]
    print('\n[acc1] step  peak_err_m  max_err_after_150s_m  max_heading_after_150s_deg')
    for t1, t2 in zip(STEPS, ends):
        after = (t >= t1 + 150.0) & (t < t2)
        peak = pe[(t >= t1) & (t < t2)].max()
        print(f'[acc1] {t1:6.0f}  {peak:6.2f}  {pe[after].max():6.3f}  {he[after].max():6.3f}')
        assert pe[after].max() < 1.0, (t1, pe[after].max())
        assert he[after].max() < 2.0, (t1, he[after].max())
    # bias: true mean environmental force over the wind-only phase, estimate from 500 s on
    win = (t >= 500.0) & (t < 800.0)
    b_true = a['btrue'][win].mean(axis=0)
    err = a['b'][win] - b_true
    mag = math.hypot(b_true[0], b_true[1])
    k = int(30.0 / DT)
    kernel = np.ones(k) / k
    smooth = np.column_stack([np.convolve(a['b'][:, i], kernel, mode='same') for i in range(3)])
    err30 = np.hypot(*(smooth[win, :2] - b_true[:2]).T).max() / mag
    inst = np.hypot(*err[:, :2].T).max() / mag
    mean_err = math.hypot(*err[:, :2].mean(axis=0)) / mag
    yaw = abs(err[:, 2].mean()) / abs(b_true[2])
    print(f'[acc1] true mean force |b| {mag / 1e3:.1f} kN, yaw {b_true[2] / 1e3:.0f} kN m; '
          f'estimate 500-800 s: mean error {100 * mean_err:.1f} %, 30-s mean within '
          f'{100 * err30:.1f} %, instantaneous max {100 * inst:.1f} %, yaw mean {100 * yaw:.1f} %')
    assert mean_err < 0.10 and err30 < 0.10 and yaw < 0.10


@pytest.mark.slow
def test_wave_motion_stays_out_of_the_thrust(experiment):
    """Acceptance 1: thrust power near omega_0 < 10 % of an unfiltered design's."""
    a = experiment
    t = a['t']
    win = (t >= 900.0) & (t < 1700.0)
    raw = run_unfiltered()[int(100.0 / DT):]
    print('\n[acc1] thrust power near w0 (N^2, N^2, (N m)^2): filtered vs unfiltered, ratio')
    for i, dof in enumerate(('X', 'Y', 'N')):
        pf = metrics.band_power(a['tau'][win, i], 1.0 / DT, W0)
        pu = metrics.band_power(raw[:, i], 1.0 / DT, W0)
        print(f'[acc1] {dof}: {pf:.3g} vs {pu:.3g}, ratio {pf / pu:.4f}')
        assert pf / pu < 0.10, (dof, pf / pu)


@pytest.mark.slow
def test_passive_and_kalman_on_identical_recorded_inputs(experiment):
    """Acceptance 2: both observers, replayed on the same GNSS/heading/tau: LF RMS < 0.5 m."""
    a = experiment
    po = PassiveObserver(V.M, V.D, PassiveParams(), antenna=V.gnss_antenna)
    kf = DPKalmanFilter(V.M, V.D, antenna=V.gnss_antenna)
    est = {'passive': [], 'kalman': []}
    for k in range(len(a['t'])):
        for name, o in (('passive', po), ('kalman', kf)):
            if not np.isnan(a['gnss'][k, 0]):
                o.update_position(a['gnss'][k], a['psi'][k])
            o.update_heading(a['psi'][k])
            est[name].append(o.eta)
            o.predict(a['tau'][k], DT, a['psi'][k])
    ok = a['t'] >= 60.0
    rms = {}
    for name, e in est.items():
        e = np.array(e)
        rms[name] = metrics.rms(np.hypot(*(e[ok, :2] - a['eta'][ok, :2]).T))
    # the replayed passive observer is the one that ran in the loop
    assert np.allclose(np.array(est['passive']), a['est'])
    print(f'\n[acc2] LF position RMS: passive {rms["passive"]:.3f} m, '
          f'kalman {rms["kalman"]:.3f} m')
    assert rms['passive'] < 0.5 and rms['kalman'] < 0.5


# ------------------------------------------------------------------ backstepping
def square_run(law_name, gust=True):
    """Track a 50 m square (reference model, 0.5 m/s), then hold and take a beam gust."""
    env = calm(current_speed=0.2, current_direction_from=math.radians(45.0),
               wind_speed=8.0, wind_direction_from=math.radians(60.0))
    loop = Loop(env, x0=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    law = make_law(law_name, V, tau_max=CAP, adaptive=True, wn=0.12)
    ref = ReferenceModel3(wn=0.1, v_max=[0.5, 0.5, math.radians(2.0)],
                          a_max=[0.01, 0.01, math.radians(0.2)])
    ref.reset(np.zeros(3))
    corners = [(0.0, (50.0, 0.0)), (180.0, (50.0, 50.0)), (360.0, (0.0, 50.0)),
               (540.0, (0.0, 0.0))]
    t_gust, T_gust, F_gust = 800.0, 40.0, 3.0e5
    err, err_gust = [], []
    nu_dot = np.zeros(3)
    for k in range(int(950.0 / DT)):
        t = k * DT
        for tc, c in corners:
            if abs(t - tc) < DT / 2:
                ref.set_setpoint([c[0], c[1], 0.0])
        eta_d, ed, edd = ref.update(dt=DT)
        kw = {'nu_dot': nu_dot} if law_name == 'backstepping_accel' else {}
        tau = law.update(loop.p.eta, loop.p.nu, eta_d, ed, edd, DT, **kw)
        extra = None
        if gust and t_gust <= t < t_gust + T_gust:
            # a (1 - cos) gust pulse on the beam, 300 kN peak, BODY sway
            phase = 2.0 * math.pi * (t - t_gust) / T_gust
            extra = np.array([0.0, 0.5 * F_gust * (1.0 - math.cos(phase)), 0.0])
        e = math.hypot(*(loop.p.eta[:2] - eta_d[:2]))
        (err if t < 760.0 else err_gust).append(e)
        loop.step(tau, extra)
        nu_dot = loop.p.nu_dot.copy()                # accelerometer: last step's nu_dot
    return np.array(err), np.array(err_gust)


@pytest.fixture(scope='module')
def squares():
    return {name: square_run(name) for name in ('backstepping', 'backstepping_accel')}


@pytest.mark.slow
def test_backstepping_tracks_square(squares):
    """Acceptance 3: both laws track the smooth 50 m square within 0.5 m."""
    print()
    for name, (err, _) in squares.items():
        print(f'[acc3] {name}: max |eta - eta_d| on the square {err.max():.3f} m')
        assert err.max() < 0.5, (name, err.max())


def test_acceleration_feedback_reduces_gust_peak(squares):
    """Acceptance 3: under a wind gust backstepping_accel has the smaller peak error."""
    p0 = squares['backstepping'][1].max()
    p1 = squares['backstepping_accel'][1].max()
    print(f'\n[acc3] gust peak error: backstepping {p0:.3f} m, backstepping_accel {p1:.3f} m, '
          f'ratio {p1 / p0:.3f}')
    assert p1 < p0


def test_dp_controller_node_builds_every_new_law(domain_id):
    """The node exposes the new laws; a WOPC radius at rho_min is refused live."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from marine_gnc.nodes.dp_controller import DPController
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = DPController(context=ctx)
        for name in ('pd_bias', 'backstepping', 'backstepping_accel', 'wopc', 'pid'):
            res = node.set_parameters([Parameter('law', value=name)])[0]
            assert res.successful, (name, res.reason)
            assert node.law.name == name
        res = node.set_parameters([Parameter('wopc.radius', value=2.0)])[0]
        assert not res.successful and 'rho_min' in res.reason
        res = node.set_parameters([Parameter('backstepping.wn', value=[1e-4, 0.08, 0.08])])[0]
        assert not res.successful and 'positive' in res.reason
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize('law_name', ['backstepping', 'backstepping_accel'])
def test_backstepping_lyapunov_function_decreases(law_name):
    """On the design model (M nu_dot + C(nu) nu + D nu = tau) the CLF
    V_2 = 1/2 s^T M* s + 1/2 e^T Kp e of (13.402)/(13.436) (H for the accel variant) never
    grows while tracking a moving reference, and goes to zero."""
    law = make_law(law_name, V, damping=None)
    accel = law_name == 'backstepping_accel'
    Hm = law.H if accel else V.M
    x = np.array([3.0, -2.0, 0.3, 0.2, -0.1, 0.01])
    dt, Vs = 0.05, []

    def plant(z, tau):
        nu = z[3:]
        return np.concatenate((Rz(z[2]) @ nu,
                               np.linalg.solve(V.M, tau - V.C(nu) @ nu - V.D @ nu)))
    for k in range(int(120.0 / dt)):
        t = k * dt
        eta_d = np.array([0.1 * t, 2.0 * math.sin(0.01 * t), 0.0])
        ed = np.array([0.1, 0.02 * math.cos(0.01 * t), 0.0])
        edd = np.array([0.0, -2e-4 * math.sin(0.01 * t), 0.0])
        if accel:
            # an ideal accelerometer closes an algebraic loop (tau depends on nu_dot, which
            # depends on tau); it is linear in nu_dot: (M + K_m) nu_dot = tau_0 - C nu - D nu
            nu = x[3:]
            tau0 = law.update(x[:3], nu, eta_d, ed, edd, dt, nu_dot=np.zeros(3))
            nu_dot = np.linalg.solve(law.H, tau0 - V.C(nu) @ nu - V.D @ nu)
            tau = tau0 - law.K_m @ nu_dot
        else:
            tau = law.update(x[:3], x[3:], eta_d, ed, edd, dt)
        e = x[:3] - eta_d
        R = Rz(x[2])
        s = R @ x[3:] - (ed - law.Lambda @ e)
        Vs.append(0.5 * s @ (R @ Hm @ R.T) @ s + 0.5 * e @ law.Kp @ e)
        k1 = plant(x, tau)                       # RK4, tau held
        k2 = plant(x + 0.5 * dt * k1, tau)
        k3 = plant(x + 0.5 * dt * k2, tau)
        k4 = plant(x + dt * k3, tau)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    Vs = np.array(Vs)
    assert np.all(np.diff(Vs) <= 1e-3 * Vs[0])
    assert Vs[-1] < 1e-3 * Vs[0]


def test_backstepping_refuses_bad_designs():
    with pytest.raises(ValueError, match='eta_d_dot'):
        BacksteppingLaw.from_vessel(V).update(np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='positive definite'):
        BacksteppingLaw.from_vessel(V, Kp=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match='positive definite'):
        BacksteppingAccelLaw.from_vessel(V, delta_k=[-1e8, 0.0])
    acc = BacksteppingAccelLaw.from_vessel(V)
    assert np.allclose(acc.H, acc.H.T) and np.allclose(acc.H, V.M + acc.K_m)   # (13.422)
    Kp, Kd, Lam = backstepping_gains(V.M, V.D)
    assert np.all(np.diag(Kp) > 0) and np.all(np.diag(Kd) > 0)
    with pytest.raises(ValueError, match='rho_min'):
        WOPCLaw.from_vessel(V, radius=2.0, rho_min=2.0)
    with pytest.raises(ValueError, match='integral'):
        PDBiasLaw.from_vessel(V).set_gains(Ki=[1.0, 1.0, 1.0])
    # runtime guard: a centre closer than rho_min is put back ahead of the bow at rho_d
    w = WOPCLaw.from_vessel(V, radius=20.0, rho_min=2.0)
    eta = np.array([0.0, 0.0, 0.3])
    w.update(eta, np.zeros(3), np.zeros(3))
    assert math.hypot(*(w.p0 - eta[:2])) == pytest.approx(20.0, abs=0.1)
    w.p0 = eta[:2] + 0.5
    w.update(eta, np.zeros(3), np.zeros(3))
    assert w.guard_resets == 1 and w.last['rho'] == pytest.approx(20.0)


# ------------------------------------------------------------------ WOPC
BETA = math.radians(30.0)


def weather(beta: float) -> EnvironmentSettings:
    """Wind, current and waves (mean drift) all from beta."""
    return calm(wind_speed=12.0, wind_direction_from=beta, current_speed=0.3,
                current_direction_from=beta, wave_hs=2.0, wave_direction_from=beta)


def total_thrust(taus) -> float:
    """Mean sum of thruster forces |f_i| (weighted pseudo-inverse allocation)."""
    alloc = ThrustAllocator(V.layout)
    return float(np.mean([np.abs(alloc.pinv(tau).thrust).sum() for tau in taus]))


def wopc_run(psi0, duration, beta_of_t, law=None):
    loop = Loop(weather(beta_of_t(0.0)), x0=[0.0, 0.0, psi0, 0.0, 0.0, 0.0])
    law = law or make_law('wopc', V, tau_max=CAP)
    rec = {'t': [], 'eta': [], 'tau': [], 'beta': []}
    beta_now = beta_of_t(0.0)
    for k in range(int(duration / DT)):
        t = k * DT
        b = beta_of_t(t)
        if abs(b - beta_now) > math.radians(0.5):
            beta_now = b
            loop.p.configure(weather(b))
        tau = law.update(loop.p.eta, loop.p.nu, np.zeros(3), np.zeros(3), np.zeros(3), DT)
        rec['t'].append(t)
        rec['eta'].append(loop.p.eta.copy())
        rec['tau'].append(tau)
        rec['beta'].append(beta_now)
        loop.step(tau)
    return {k: np.array(v) for k, v in rec.items()}, law


@pytest.fixture(scope='module')
def wopc():
    settle, law = wopc_run(BETA + math.radians(40.0), 1500.0, lambda t: BETA)
    return settle, law


@pytest.mark.slow
def test_wopc_turns_into_the_weather_and_holds_position(wopc):
    """Acceptance 4: heading within 3 deg of beta_e, position within 2 m of (N_d, E_d)."""
    a, law = wopc
    t = a['t']
    late = t >= 1000.0
    he = np.degrees(np.abs(ssa(a['eta'][late, 2] - BETA)))
    pe = np.hypot(a['eta'][:, 0], a['eta'][:, 1])
    print(f'\n[acc4] WOPC from 40 deg off: heading error (1000-1500 s) max {he.max():.2f} deg, '
          f'position error max {pe.max():.2f} m, F_e_hat {law.F_e_hat / 1e3:.1f} kN, '
          f'guard resets {law.guard_resets}')
    assert he.max() < 3.0
    assert pe.max() < 2.0


@pytest.mark.slow
def test_wopc_saves_thrust_against_fixed_heading_dp(wopc):
    """Acceptance 4: mean total thrust <= 60 % of DP holding a heading 60 deg off the weather."""
    a, _ = wopc
    late = a['t'] >= 1000.0
    th_wopc = total_thrust(a['tau'][late][::10])
    loop = Loop(weather(BETA), x0=[0.0, 0.0, BETA + math.radians(60.0), 0.0, 0.0, 0.0])
    pid = PIDLaw.from_vessel(V, tau_max=CAP)
    sp = np.array([0.0, 0.0, BETA + math.radians(60.0)])
    taus = []
    for k in range(int(800.0 / DT)):
        tau = pid.update(loop.p.eta, loop.p.nu, sp, np.zeros(3), np.zeros(3), DT)
        if k * DT >= 300.0 and k % 10 == 0:
            taus.append(tau)
        loop.step(tau)
    th_dp = total_thrust(taus)
    print(f'\n[acc4] mean total thrust: WOPC {th_wopc / 1e3:.1f} kN, fixed heading 60 deg off '
          f'{th_dp / 1e3:.1f} kN, ratio {th_wopc / th_dp:.3f}')
    assert th_wopc <= 0.6 * th_dp


@pytest.mark.slow
def test_wopc_follows_turning_weather():
    """Acceptance 4: weather turning 30 -> 60 deg over 600 s: heading follows, position < 2 m."""
    def beta(t):
        return BETA + math.radians(30.0) * min(max((t - 200.0) / 600.0, 0.0), 1.0)
    a, law = wopc_run(BETA, 1600.0, beta)
    pe = np.hypot(a['eta'][:, 0], a['eta'][:, 1])
    end = a['t'] >= 1300.0
    he = np.degrees(np.abs(ssa(a['eta'][end, 2] - beta(1600.0))))
    lag = np.degrees(np.abs(ssa(a['eta'][:, 2] - a['beta']))).max()
    print(f'\n[acc4] turning weather: position error max {pe.max():.2f} m, final heading '
          f'error {he.max():.2f} deg, largest heading lag {lag:.1f} deg')
    assert pe.max() < 2.0
    assert he.max() < 3.0


def test_scenario_files_fit_the_runner_format(monkeypatch):
    """Both scenario files parse; separation_principle needs passive_observer in KNOWN_NODES
    (patch suggested in the issue 6 report), the WOPC run uses the known nodes only."""
    from marine_gnc.runs import scenario
    sc = scenario.load_scenario('wopc_turning_weather')
    assert sc.nodes['dp_controller']['law'] == 'wopc'
    assert len([e for e in sc.timeline if e.set]) == 6
    if 'passive_observer' not in scenario.KNOWN_NODES:
        monkeypatch.setattr(scenario, 'KNOWN_NODES',
                            scenario.KNOWN_NODES + ('passive_observer',))
    sp = scenario.load_scenario('separation_principle')
    assert sp.nodes['dp_controller']['law'] == 'pd_bias'
    assert [e.t for e in sp.timeline] == [1.0, 350.0, 800.0, 1700.0]
    assert np.allclose(sp.timeline[0].setpoint, SP)
