"""``wohc``: weather-optimal heading control (Fossen §13.3.10 experiment 1, Definition 13.3).

The weather-optimal heading psi_opt is where the mean environmental force acts along the bow
(body sway force w_2(psi_opt) = 0 with the surge force negative). Checked here: the law is
registered and declared; with no force it is the ``pid`` law step for step; on the ideal plant
(no observer, weather from one direction, psi_opt = beta by symmetry) the bow turns into the
weather and follows a 30 deg change; in the dp_demo environment in one process
(:class:`marine_gnc.runs.dp_stack.DPStack`: simulator, Kalman observer, dp_controller,
allocation) the heading settles within 3 deg of psi_opt of the slowly varying mean force
(wind at its slowly varying mean speed and direction without gusts, current, wave drift) and
follows a 30 deg change of the weather; switching to and from ``wohc`` in the live
``DPControlLoop`` jumps tau no more than the switches between the other laws.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from marine_gnc.allocation.thrust_allocation import dof_capability
from marine_gnc.control.dp.registry import REGISTRY, make_law
from marine_gnc.control.dp.wohc import WOHCLaw, weather_heading
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.environment import wave_drift_force, wind_force
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.loops.dp import law_spec, parameter_specs
from marine_gnc.models.vessel import load_vessel
from marine_gnc.runs.dp_stack import scenario_stack
from marine_gnc.runs.scenario import load_scenario
from marine_gnc.sim.vessel import EnvironmentSettings, Plant
from support.dp_loop import settled_pid, values

V = load_vessel('supply_vessel')
CAP = dof_capability(V.layout)
DT = 0.2


# ----------------------------------------------------------------------------- helpers


def mean_force_ned(p: Plant, psi: float) -> np.ndarray:
    """The slowly varying mean environmental force [N, E] (NED) on the vessel at rest at
    heading psi: wind at its slowly varying mean speed and direction (no gusts), wave drift
    and the current's force -(C(nu_r) nu_r + D(nu_r) nu_r), nu_r = -nu_c (what the plant
    applies)."""
    w, c = p.wind, p.current
    speed = max(w.speed + w._dmean.x, 0.0)
    to = w.direction_from + w._ddir.x + math.pi
    F = wind_force(V.wind, V.L, speed * np.array([math.cos(to), math.sin(to)]), psi,
                   np.zeros(3))
    F = F + wave_drift_force(p.env.wave_hs, p.env.wave_direction_from, psi,
                             p.env.wave_drift_coefficient)
    vc = max(c.speed + c._dv.x, 0.0)
    to = c.direction_from + c._dbeta.x + math.pi
    v_c = Rz(psi).T @ np.array([vc * math.cos(to), vc * math.sin(to), 0.0])
    nu_r = -v_c
    F = F - (V.C(nu_r) @ nu_r + V.damping(nu_r))
    return (Rz(psi) @ F)[:2]


def psi_opt(p: Plant, psi: float) -> float:
    """The weather-optimal heading nearest psi (Definition 13.3): body sway force of
    :func:`mean_force_ned` zero, surge force negative."""
    def body(x):
        f = mean_force_ned(p, x)
        return Rz(x)[:2, :2].T @ f
    grid = psi + np.radians(np.arange(-180.0, 181.0, 5.0))
    y = [body(x)[1] for x in grid]
    best = None
    for k in range(len(grid) - 1):
        if y[k] * y[k + 1] <= 0.0:
            r = brentq(lambda x: body(x)[1], grid[k], grid[k + 1], xtol=1e-10)
            if body(r)[0] < 0 and (best is None or abs(ssa(r - psi)) < abs(ssa(best - psi))):
                best = r
    return best


def weather(beta: float) -> EnvironmentSettings:
    """Wind 12 m/s, current 0.3 m/s and waves (drift, Hs 2 m) all from beta, no random
    variation: psi_opt = beta by symmetry."""
    return EnvironmentSettings(
        current_speed=0.3, current_direction_from=beta, current_speed_std=0.0,
        current_direction_std=0.0, wind_speed=12.0, wind_direction_from=beta,
        wind_mean_std=0.0, wind_direction_std=0.0, wind_gust_std=0.0, wave_hs=2.0,
        wave_direction_from=beta)


def ideal_run(law, env_of_t, duration, x0, sp=np.zeros(3), lag=2.0, ref=None):
    """The law on the plant with its true state (no observer, no bias), a first-order thrust
    lag and the capability limit; heading, position error and tau per step. ``ref``: a
    reference model from x0 to sp (else sp itself is eta_d)."""
    p = Plant(V, env_of_t(0.0), dt=DT, x0=x0)
    if ref is not None:
        ref.reset(np.asarray(x0[:3], dtype=float))
        ref.set_setpoint(sp)
    p.tau_ideal = np.zeros(3)
    act, a = np.zeros(3), 1.0 - math.exp(-DT / lag)
    env = p.env
    rec = []
    for k in range(int(round(duration / DT))):
        t = k * DT
        if env_of_t(t) is not env:
            env = env_of_t(t)
            p.configure(env)
        d = (sp, np.zeros(3), np.zeros(3)) if ref is None else ref.update(dt=DT)
        tau = law.update(p.eta, p.nu, *d, DT)
        rec.append((t, p.eta[2], math.hypot(*(p.eta[:2] - sp[:2])), *tau))
        act = act + (np.clip(tau, -CAP, CAP) - act) * a
        p.tau_ideal = act
        p.step()
    return np.array(rec)


# ----------------------------------------------------------------------------- the law


def test_registered_and_declared():
    assert REGISTRY['wohc'] is WOHCLaw
    keys = REGISTRY.keys_of('wohc')
    assert keys == ('wohc.wn', 'wohc.zeta', 'wohc.ki_ratio', 'wohc.time_constant',
                    'wohc.rate_max', 'wohc.reference_wn', 'wohc.force_time_constant',
                    'wohc.hold_radius', 'wohc.min_force')
    assert set(keys) <= {s.name for s in parameter_specs(V)}
    spec = law_spec()
    assert 'wohc' in spec.choices
    assert 'wohc (weather-optimal heading, 13.3.10)' in spec.description
    tc = next(s for s in WOHCLaw.PARAMS if s.name == 'wohc.time_constant')
    assert tc.check(0.5) is not None and tc.check(200.0) is None
    # the defaults build the law (from_params), with the pid law's default gains
    law = REGISTRY['wohc'].from_params(V, values(law='wohc'))
    pid = REGISTRY['pid'].from_params(V, values(law='pid'))
    np.testing.assert_array_equal(law.Kp, pid.Kp)
    np.testing.assert_array_equal(law.Ki, pid.Ki)
    assert law.params()['time_constant'] == 200.0


def test_weather_heading_puts_the_bow_into_the_force():
    for beta in np.radians([0.0, 30.0, 135.0, -100.0, 180.0]):
        # weather from beta pushes towards beta + pi
        w = 5e4 * np.array([math.cos(beta + math.pi), math.sin(beta + math.pi)])
        psi = weather_heading(w)
        assert abs(ssa(psi - beta)) < 1e-12
        np.testing.assert_allclose(Rz(psi)[:2, :2].T @ w, [-5e4, 0.0], atol=1e-9)
    # the force estimate is b_hat + K_i int e (NED)
    law = make_law('wohc', V)
    law.z = np.array([1.0, -2.0, 0.01])
    b = np.array([-3e4, 1e4, 2e6])
    np.testing.assert_allclose(law.force_estimate(b), (law.Ki @ law.z + b)[:2])
    np.testing.assert_allclose(law.force_estimate(None), (law.Ki @ law.z)[:2])


def test_in_calm_water_it_is_the_pid_law_step_for_step():
    """No force (below min_force): the heading reference stays at the setpoint's heading and
    the command is pid's, to rounding, through a setpoint move of the reference model."""
    sp = np.array([10.0, -5.0, 0.0])
    calm = EnvironmentSettings(current_speed=0.0, wind_speed=0.0, wave_hs=0.0,
                               current_speed_std=0.0, current_direction_std=0.0,
                               wind_mean_std=0.0, wind_direction_std=0.0, wind_gust_std=0.0)
    a = ideal_run(make_law('wohc', V, tau_max=CAP), lambda t: calm, 400.0, np.zeros(6), sp,
                  ref=ReferenceModel3())
    b = ideal_run(make_law('pid', V, tau_max=CAP), lambda t: calm, 400.0, np.zeros(6), sp,
                  ref=ReferenceModel3())
    np.testing.assert_allclose(a[:, 3:], b[:, 3:], rtol=1e-9, atol=1e-6)
    assert abs(math.degrees(ssa(a[-1, 1] - sp[2]))) < 0.5


@pytest.fixture(scope='module')
def ideal():
    """Weather from 30 deg, the bow starts 40 deg off; at 1200 s the weather turns to 60."""
    beta1, beta2 = math.radians(30.0), math.radians(60.0)
    e1, e2 = weather(beta1), weather(beta2)
    law = make_law('wohc', V, tau_max=CAP)
    rec = ideal_run(law, lambda t: e1 if t < 1200.0 else e2, 2400.0,
                    [0.0, 0.0, beta1 + math.radians(40.0), 0.0, 0.0, 0.0])
    return rec, beta1, beta2, law


def test_ideal_plant_turns_into_the_weather_and_follows_it(ideal):
    """Without observer and bias (the integral is the force estimate): within 1 deg of
    psi_opt = beta in both settled windows, position held within 1 m."""
    rec, b1, b2, law = ideal
    t = rec[:, 0]
    w1, w2 = (t >= 800.0) & (t < 1200.0), t >= 2000.0
    e1 = np.degrees(np.abs(ssa(rec[w1, 1] - b1)))
    e2 = np.degrees(np.abs(ssa(rec[w2, 1] - b2)))
    settle = t[(t > 1200.0) & (np.degrees(np.abs(ssa(rec[:, 1] - b2))) > 3.0)].max() - 1200.0
    print(f'\nwohc, ideal plant: heading error max {e1.max():.3f} deg (800-1200 s), '
          f'{e2.max():.3f} deg (2000-2400 s, weather +30 deg at 1200 s, within 3 deg '
          f'{settle:.0f} s after it); position error max {rec[w1 | w2, 2].max():.3f} m, '
          f'F_e_hat {law.F_e_hat / 1e3:.1f} kN')
    assert e1.max() < 1.0 and e2.max() < 1.0
    assert settle < 600.0
    assert rec[w1 | w2, 2].max() < 1.0
    # the bow into the weather takes only surge thrust: sway force and yaw moment small
    tau = rec[w2, 3:]
    assert np.abs(tau[:, 1]).mean() < 0.05 * np.abs(tau[:, 0]).mean()


@pytest.mark.parametrize('kw,match', [
    ({'time_constant': 0.0}, 'time_constant must be positive'),
    ({'rate_max': -1.0}, 'rate_max must be positive'),
    ({'reference_wn': float('nan')}, 'reference_wn must be positive and finite'),
    ({'force_time_constant': 'fast'}, 'force_time_constant must be a number'),
    ({'min_force': -1.0}, 'min_force must be a finite force >= 0'),
    ({'hold_radius': 0.0}, 'hold_radius must be positive'),
    ({'wn': [0.08, -0.08, 0.08]}, 'positive'),
    ({'zeta': [1.0, 1.0]}, '3 elements'),
])
def test_bad_designs_are_refused_with_the_reason(kw, match):
    with pytest.raises(ValueError, match=match):
        make_law('wohc', V, **kw)
    law = make_law('wohc', V)
    with pytest.raises(ValueError, match=match):
        law.set_gains(**kw)
    assert law.params()['time_constant'] == 200.0 and law.params()['min_force'] == 1e4


def test_dp_controller_loop_refuses_switches_and_keeps_the_integral():
    lp = settled_pid()
    f = lp.law.integral_tau(0.3)
    r = lp.validate(dict(lp.values, **{'wohc.min_force': -5.0}), {'wohc.min_force'})
    assert r.startswith('wohc design refused: min_force must be a finite force >= 0')
    assert r.endswith('running law "pid" kept')
    twin = copy.deepcopy(lp)
    v = dict(lp.values, law='wohc')
    assert lp.validate(v, {'law'}) is None
    lp.apply(v, {'law'})
    assert lp.law.name == 'wohc' and lp.drain_log()[-1] == (
        'info', 'control law switched from pid to wohc')
    np.testing.assert_allclose(lp.law.integral_tau(0.3), f, rtol=1e-9)
    (_, tau), = lp.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), 200.0, 200.0)
    (_, tau_pid), = twin.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), 200.0, 200.0)
    np.testing.assert_allclose(tau, tau_pid, rtol=1e-9)        # the first step is pid's
    st = lp.status(200.0)
    assert st.message.startswith('running (wohc)')   # + the deviation alarm
    assert st.values['wohc.heading_reference_deg'] == f'{math.degrees(lp.law.psi_ref):.1f}'
    kn = float(st.values['wohc.weather_force_kN'])
    assert kn == pytest.approx(lp.law.F_e_hat / 1e3, abs=0.1)
    # a re-design of wohc keeps its heading reference and force estimate
    lp.law.psi_ref, ref = 0.4, lp.law
    v = dict(lp.values, **{'wohc.time_constant': 300.0})
    assert lp.validate(v, {'wohc.time_constant'}) is None
    lp.apply(v, {'wohc.time_constant'})
    assert lp.law is not ref and lp.law.psi_ref == 0.4
    assert lp.law.params()['time_constant'] == 300.0
    # and back to pid, the integral force again carried
    g = lp.law.integral_tau(0.3)
    lp.apply(dict(lp.values, law='pid'), {'law'})
    np.testing.assert_allclose(lp.law.integral_tau(0.3), g, rtol=1e-9)


# ----------------------------------------------------------------------------- dp_demo

T_CHANGE, T_END = 1000.0, 2000.0
W1, W2 = (600.0, 995.0), (1600.0, 2000.0)
D30 = math.radians(30.0)


@pytest.fixture(scope='module')
def demo():
    """dp_demo with law wohc in one process; at T_CHANGE wind, current and waves all turn by
    +30 deg (means only: the slow random variations go on). psi - psi_opt every second in the
    evaluation windows; a copy of the stack at 700 s for the switch test."""
    sc = load_scenario('dp_demo')
    env = sc.nodes.get('simulator', {})
    assert 'wind_direction_from' not in env          # the simulator's defaults: 60, 45, 60
    sc.timeline.append(type(sc.timeline[0])(t=T_CHANGE, set={'simulator': {
        'wind_direction_from': math.radians(60.0) + D30,
        'current_direction_from': math.radians(45.0) + D30,
        'wave_direction_from': math.radians(60.0) + D30}}))
    st = scenario_stack(sc, {'dp_controller': {'law': 'wohc'}})
    st.record = False
    rows, snap = [], None
    while st.t < T_END - 1e-9:
        st.period()
        t = st.t
        if snap is None and t >= 700.0 - 1e-9:
            snap = copy.deepcopy(st)
        k = int(round(t / st.plant.period))
        if k % 10 == 0 and any(a <= t < b for a, b in (W1, W2)):
            p = st.plant.plant
            psi = float(p.eta[2])
            rows.append((t, psi, ssa(psi - psi_opt(p, psi)),
                         math.hypot(p.eta[0] - 10.0, p.eta[1] - 10.0)))
    return np.array(rows), snap, st


def _window(rows, w):
    return rows[(rows[:, 0] >= w[0]) & (rows[:, 0] < w[1])]


@pytest.mark.slow
def test_dp_demo_heading_settles_within_3_deg_of_the_weather(demo):
    rows, _, st = demo
    a = _window(rows, W1)
    err = np.degrees(a[:, 2])
    print(f'\nwohc in dp_demo, {W1[0]:.0f}-{W1[1]:.0f} s: heading {np.degrees(a[:, 1]).mean():.2f}'
          f' deg, psi - psi_opt mean {err.mean():.2f} deg, p95 |.| '
          f'{np.percentile(np.abs(err), 95):.2f}, max {np.abs(err).max():.2f} deg; position '
          f'error p95 {np.percentile(a[:, 3], 95):.2f} m')
    assert abs(err.mean()) < 1.0
    assert np.percentile(np.abs(err), 95) < 3.0
    assert np.percentile(a[:, 3], 95) < 1.0          # dp_demo's position criterion
    assert st.refused == []


@pytest.mark.slow
def test_dp_demo_follows_a_30_deg_weather_change(demo):
    rows, _, _ = demo
    a, b = _window(rows, W1), _window(rows, W2)
    err = np.degrees(b[:, 2])
    turn = math.degrees(ssa(np.mean(b[:, 1]) - np.mean(a[:, 1])))
    print(f'\nwohc in dp_demo, weather +30 deg at {T_CHANGE:.0f} s: heading turned '
          f'{turn:.2f} deg; {W2[0]:.0f}-{W2[1]:.0f} s: psi - psi_opt mean {err.mean():.2f} deg, '
          f'p95 |.| {np.percentile(np.abs(err), 95):.2f}, max {np.abs(err).max():.2f} deg; '
          f'position error p95 {np.percentile(b[:, 3], 95):.2f} m')
    assert abs(turn - 30.0) < 3.0
    assert abs(err.mean()) < 1.0
    assert np.percentile(np.abs(err), 95) < 3.0
    assert np.percentile(b[:, 3], 95) < 1.0


def _taus(st, n):
    k0 = len(st.trace.tau)
    for _ in range(n):
        st.period()
    return np.array([r[1:] for r in st.trace.tau[k0:]])[:, [0, 1, 5]]


def _jump(st, law):
    """|tau| difference at the first control step after switching to ``law`` against the
    same stack running on unswitched (the jump the switch itself causes), per DOF."""
    a, b = copy.deepcopy(st), copy.deepcopy(st)
    a.record = b.record = True
    b.set_parameters('dp_controller', {'law': law})
    return np.abs(_taus(b, 1)[0] - _taus(a, 1)[0])


@pytest.mark.slow
def test_dp_demo_switch_to_and_from_wohc_is_bumpless(demo):
    """In the running loop (``ros2 param set /dp_controller law ...``): pid -> wohc is pid's
    own command at the first step; wohc -> pid (the setpoint heading untouched: the reference
    restarts at the vessel's heading and turns back to the setpoint within its limits) jumps
    no more than the switches from pid to lqr, fl_ned and backstepping do in the same
    environment (the largest per-DOF jump relative to tau_max)."""
    _, snap, _ = demo
    sc = load_scenario('dp_demo')
    pid = scenario_stack(sc, {'dp_controller': {'law': 'pid'}})
    pid.run(400.0)
    others = {law: _jump(pid, law) for law in ('lqr', 'fl_ned', 'backstepping')}
    bound = np.max(list(others.values()), axis=0)
    to = _jump(pid, 'wohc')
    st = copy.deepcopy(snap)
    st.run(950.0)
    assert abs(ssa(st.dp.law.psi_ref - st.dp.ref.setpoint[2])) > math.radians(10.0)
    back = _jump(st, 'pid')
    cap = np.asarray(st.dp.values['tau_max'])
    print('\nfirst-step tau jump of a law switch in dp_demo [X N, Y N, N N m]:')
    for name, j in [(f'pid -> {k}', v) for k, v in others.items()] + [
            ('pid -> wohc', to), ('wohc -> pid', back)]:
        print(f'  {name:20s} {np.array2string(j, precision=4)}  (max {np.max(j / cap):.2e} '
              f'of tau_max)')
    assert np.all(to <= 1e-5 * cap)                      # the same command as pid
    # the largest per-DOF jump relative to tau_max, against the largest the others make
    assert np.max(back / cap) <= np.max(bound / cap)
