"""``adaptive_fl``: MIMO adaptive feedback linearization (Fossen §13.2.5, (13.213)-(13.226)).

The regressor reproduces the vessel model exactly (Phi theta = M a + C(nu) nu + D(nu) nu);
with the adaptation off and exact parameters the law is the designed linear error dynamics;
designs against the section's conditions and boxes that would let the estimates lose
positive definiteness are refused. On the 50 m square of the backstepping tests
(``test_passive_dp.square_run``: supply vessel plant with current, wind, a 2 s thruster lag
and the thrust capability), starting from estimates off by 50 % (the law's model scaled by
0.5 or 1.5), the excited estimates converge and the tracking error ends within 0.5 m; under
a 300 kN beam gust no estimate leaves its box (also with adaptation gains raised tenfold, so
that the projection is active). The estimates are reported on /diagnostics.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from marine_gnc.control.dp.adaptive_fl import (DISTURBANCE_NAMES, THETA_NAMES, AdaptiveFLLaw,
                                               adaptive_fl_gains, model_parameters,
                                               regressor)
from marine_gnc.control.dp.registry import REGISTRY, make_law
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.loops.dp import law_spec, parameter_specs
from marine_gnc.models.vessel import load_vessel
from support.dp_loop import settled_pid
from support.ideal_plant import CAP, DT, Loop, calm

V = load_vessel()
NO_CURRENT = np.zeros(2)
TARGET = np.array([10.0, -6.0, math.radians(30.0)])


def scaled(vessel, k: float):
    """The vessel with every mass and damping term scaled by k (the law's wrong model)."""
    return dataclasses.replace(vessel, M_RB=k * vessel.M_RB, M_A=k * vessel.M_A,
                               D_lin=k * vessel.D_lin, crossflow_cd=k * vessel.crossflow_cd,
                               surge_cd=k * vessel.surge_cd)


def truth_for(k: float) -> np.ndarray:
    """The true theta of the plant V for a law built on ``scaled(V, k)``: k_nl = 1 / k."""
    th = model_parameters(V.M, V.D)
    th[9] = 1.0 / k
    return th


def test_registered_and_declared():
    assert REGISTRY['adaptive_fl'] is AdaptiveFLLaw
    assert REGISTRY.keys_of('adaptive_fl') == ('adaptive_fl.wn', 'adaptive_fl.zeta',
                                               'adaptive_fl.c0', 'adaptive_fl.gamma',
                                               'adaptive_fl.bounds')
    assert set(REGISTRY.keys_of('adaptive_fl')) <= {s.name for s in parameter_specs(V)}
    assert 'adaptive_fl (adaptive feedback linearization, 13.213-13.224)' in \
        law_spec().description
    gamma = next(s for s in AdaptiveFLLaw.PARAMS if s.name == 'adaptive_fl.gamma')
    assert gamma.check([1.0, 1.0, 1.0]) is not None and gamma.check([1.0, -1.0, 0, 0])


def test_regressor_is_the_model():
    """(13.215): Phi(a, nu) theta - R^T w = M a + C(nu) nu + D(nu) nu - R^T w, exactly."""
    rng = np.random.default_rng(3)
    th = model_parameters(V.M, V.D)
    for _ in range(20):
        a = rng.normal(size=3) * [0.05, 0.05, 1e-3]
        nu = rng.normal(size=3) * [2.0, 1.0, 0.02]
        d_nl = V.damping(nu) - V.D @ nu
        want = V.M @ a + V.C(nu) @ nu + V.damping(nu)
        got = regressor(a, nu, d_nl) @ th
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9 * np.abs(want).max())
    law = make_law('adaptive_fl', V, gamma=[0.0] * 4)
    law.z = np.array([1e5, -2e5, 3e6])
    psi = 0.7
    np.testing.assert_allclose(law.integral_tau(psi), -Rz(psi).T @ law.z)


def run(law, T=150.0, dt=0.1, target=TARGET):
    x = np.zeros(6)
    err = [x[:3] - target]
    for _ in range(int(round(T / dt))):
        tau = law.update(x[:3], x[3:], target, np.zeros(3), np.zeros(3), dt)
        x = V.step(x, tau, NO_CURRENT, dt)
        e = x[:3] - target
        e[2] = ssa(e[2])
        err.append(e)
    return np.arange(len(err)) * dt, np.array(err)


def test_exact_parameters_without_adaptation_give_the_designed_response():
    """gamma 0: (13.219) with theta~ = 0, e'' + Kd e' + Kp e = 0, within 2 % of the step."""
    wn, zeta = np.array([0.08, 0.1, 0.12]), np.array([1.0, 0.8, 0.7])
    law = make_law('adaptive_fl', V, wn=wn, zeta=zeta, gamma=[0.0] * 4)
    t, err = run(law)
    want = np.zeros_like(err)
    for i in range(3):
        A = np.array([[0.0, 1.0], [-law.Kp[i, i], -law.Kd[i, i]]])
        want[:, i] = [(expm(A * tk) @ [-TARGET[i], 0.0])[0] for tk in t]
    dev = np.abs(err - want).max(axis=0) / np.abs(TARGET)
    print(f'\nadaptive_fl, gamma 0: deviation from the designed response '
          f'{np.round(dev * 100, 3)} %')
    assert np.all(dev < 0.02)
    np.testing.assert_array_equal(law.theta, law.nominal)


@pytest.mark.parametrize('kw,match', [
    ({'c0': 0.2}, r'condition \(iii\)'),
    ({'c0': 0.0}, 'positive'),
    ({'bounds': [1.2, 2.0]}, 'lo <= 1 <= hi'),
    ({'bounds': [0.5, 0.9]}, 'lo <= 1 <= hi'),
    ({'bounds': [0.05, 20.0]}, 'mass estimate lose positive definiteness'),
    ({'gamma': [1.0, -1.0, 1.0, 1.0]}, 'non-negative'),
    ({'gamma': [1.0, 1.0]}, '4 finite'),
    ({'wn': [0.1, 0.0, 0.1]}, 'positive'),
])
def test_bad_designs_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        make_law('adaptive_fl', V, **kw)
    law = make_law('adaptive_fl', V)
    with pytest.raises(ValueError, match=match):
        law.set_gains(**kw)
    assert law.c0 == 0.04 and law.bounds == (0.4, 2.5)


def test_conditions_of_the_section_hold_for_the_defaults():
    """(i) (c0 Kd + c1 Kp) c1 > c0^2, (ii) 2 c0 Kp > beta, (iii) 2 (c1 Kd - c0) > beta
    for a small beta, and P of (13.228) positive definite, Q of (13.229) too."""
    Kp, Kd, c0 = adaptive_fl_gains()
    M = np.eye(3)                          # M* > 0 only scales P and Q: take I
    P = np.block([[c0 * M @ Kd + M @ Kp, c0 * M], [c0 * M, M]])
    Q = np.block([[2 * c0 * M @ Kp, np.zeros((3, 3))],
                  [np.zeros((3, 3)), 2 * (M @ Kd - c0 * M)]])
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Kp, -Kd]])
    np.testing.assert_allclose(P @ A + A.T @ P, -Q, atol=1e-15)       # (13.227)
    assert np.linalg.eigvalsh(P).min() > 0 and np.linalg.eigvalsh(Q).min() > 0


# ----------------------------------------------------------------------------- the square

CORNERS = [(50.0, 0.0), (50.0, 50.0), (0.0, 50.0), (0.0, 0.0)]
T_LAP = 720.0          # one corner every 180 s, as square_run
LAPS = 3
T_GUST, GUST_LEN, F_GUST = LAPS * T_LAP + 100.0, 40.0, 3.0e5


def square_run(k: float, gamma=None, laps=LAPS):
    """The backstepping square (reference model wn 0.1, 0.5 m/s, 0.01 m/s^2, the same plant,
    environment and law bandwidth wn 0.12) for ``laps`` laps, then hold at the origin and a
    300 kN (1 - cos) beam gust of 40 s. The law's model is the plant's scaled by k."""
    env = calm(current_speed=0.2, current_direction_from=math.radians(45.0),
               wind_speed=8.0, wind_direction_from=math.radians(60.0))
    loop = Loop(env, x0=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    kw = {} if gamma is None else {'gamma': gamma}
    law = AdaptiveFLLaw.from_vessel(scaled(V, k), tau_max=CAP, wn=0.12, **kw)
    ref = ReferenceModel3(wn=0.1, v_max=[0.5, 0.5, math.radians(2.0)],
                          a_max=[0.01, 0.01, math.radians(0.2)])
    ref.reset(np.zeros(3))
    rec = {'t': [], 'err': [], 'theta': [], 'w': [], 'at_bound': set(), 'min_eig': np.inf}
    t_end = T_GUST + GUST_LEN + 100.0
    for n in range(int(round(t_end / DT))):
        t = n * DT
        lap, tl = divmod(t, T_LAP)
        if lap < laps:
            for i, c in enumerate(CORNERS):
                if abs(tl - 180.0 * i) < DT / 2:
                    ref.set_setpoint([c[0], c[1], 0.0])
        eta_d, ed, edd = ref.update(dt=DT)
        rec['theta'].append(law.theta.copy())        # the estimates at t
        rec['w'].append(law.z.copy())
        tau = law.update(loop.p.eta, loop.p.nu, eta_d, ed, edd, DT)
        extra = None
        if T_GUST <= t < T_GUST + GUST_LEN:
            phase = 2.0 * math.pi * (t - T_GUST) / GUST_LEN
            extra = np.array([0.0, 0.5 * F_GUST * (1.0 - math.cos(phase)), 0.0])
        rec['t'].append(t)
        rec['err'].append(math.hypot(*(loop.p.eta[:2] - eta_d[:2])))
        rec['at_bound'].update(law.at_bound())
        M_hat = np.array([[law.theta[0], 0, 0], [0, law.theta[1], law.theta[2]],
                          [0, law.theta[2], law.theta[3]]])
        rec['min_eig'] = min(rec['min_eig'], np.linalg.eigvalsh(M_hat).min())
        loop.step(tau, extra)
    out = {k_: np.array(v) for k_, v in rec.items() if k_ not in ('at_bound', 'min_eig')}
    out.update(law=law, at_bound=rec['at_bound'], min_eig=rec['min_eig'])
    return out


@pytest.fixture(scope='module', params=[0.5, 1.5], ids=['estimates-50%', 'estimates+50%'])
def square(request):
    return request.param, square_run(request.param)


def _ratios(r, k, t):
    i = int(round(t / DT))
    return r['theta'][i] / truth_for(k)


def test_estimates_converge_on_the_square(square):
    """Acceptance 3: the trajectory of theta^ / theta (printed). The square moves the vessel
    in surge and sway at constant heading: M11, M22, D11, D22 are excited and converge to
    the plant's (within 20 % after three laps, from 50 % off); the yaw parameters (M33, D32,
    D33) see no yaw motion and stay where they started (bounded, as 13.2.5 says)."""
    k, r = square
    print(f'\nadaptive_fl on the square, law model x{k} (theta^ / theta of the plant):')
    print('     t ' + ' '.join(f'{n:>6}' for n in THETA_NAMES) + '   w^ (kN, kN, kN m)')
    for t in (0.0, 180.0, 360.0, 719.8, 1439.8, 2159.8):
        q = _ratios(r, k, t)
        w = r['w'][int(round(t / DT))] / 1e3
        print(f'{t:6.0f} ' + ' '.join(f'{v:6.3f}' for v in q) + f'   {np.round(w, 1)}')
    start = _ratios(r, k, 0.0)
    end = _ratios(r, k, LAPS * T_LAP - DT)
    np.testing.assert_allclose(start, k)
    for i, name in enumerate(THETA_NAMES):
        if name in ('M11', 'M22', 'D11', 'D22'):
            assert abs(end[i] - 1.0) < 0.2, (name, end[i])
            assert abs(end[i] - 1.0) < 0.5 * abs(start[i] - 1.0), (name, start[i], end[i])
        elif name in ('M33', 'D32', 'D33'):
            assert abs(end[i] - k) < 0.02, (name, end[i])


def test_tracking_error_on_the_square_ends_within_half_a_metre(square):
    k, r = square
    t, err = r['t'], r['err']
    laps = [err[(t >= i * T_LAP) & (t < (i + 1) * T_LAP)] for i in range(LAPS)]
    print(f'\nadaptive_fl square, law model x{k}: max |eta - eta_d| per lap '
          f'{[round(float(e.max()), 3) for e in laps]} m, at the end {laps[-1][-1]:.3f} m')
    assert laps[-1].max() < 0.5 and laps[-1][-1] < 0.5
    assert laps[-1].max() < laps[0].max() or laps[0].max() < 0.5


def _check_bounds(r):
    law = r['law']
    th, w = r['theta'], r['w']
    assert np.all(th >= law.theta_lower) and np.all(th <= law.theta_upper)
    assert np.all(np.abs(w) <= law.w_max)
    assert r['min_eig'] > 0


def test_estimates_stay_in_their_bounds_under_a_300_kN_gust(square):
    """Acceptance 3: the box holds through the gust; the loop recovers."""
    k, r = square
    _check_bounds(r)
    t = r['t']
    g = (t >= T_GUST) & (t < T_GUST + GUST_LEN + 60.0)
    moved = np.abs(r['theta'][g] - r['theta'][g][0]).max(axis=0) / np.abs(truth_for(k))
    law = r['law']
    margin = np.minimum(r['theta'] - law.theta_lower, law.theta_upper - r['theta']).min(axis=0)
    print(f'\ngust (law model x{k}): peak error {r["err"][g].max():.3f} m; estimates moved by '
          f'up to {np.round(moved, 3)} of theta; closest to the box '
          f'{np.round(margin / np.abs(law.nominal), 3)} x nominal; w_east^ peak '
          f'{np.abs(r["w"][g, 1]).max() / 1e3:.1f} kN; at a bound: {sorted(r["at_bound"])}')
    assert r['err'][-1] < 0.2


def test_projection_holds_with_tenfold_adaptation_gains():
    """The same run with gamma x 10: estimates reach their bounds (the projection acts) and
    never leave them; M^ stays positive definite."""
    r = square_run(0.5, gamma=[100.0, 400.0, 400.0, 2.0], laps=1)
    _check_bounds(r)
    print(f'\ngamma x10: at a bound during the run: {sorted(r["at_bound"])}, min eigenvalue '
          f'of M^ {r["min_eig"]:.3g}, final error {r["err"][-1]:.3f} m')
    assert r['at_bound']


# ----------------------------------------------------------------------------- loop, node


def test_estimates_on_diagnostics_and_bumpless_switches():
    lp = settled_pid()
    f = lp.law.integral_tau(0.3)
    v = dict(lp.values, law='adaptive_fl')
    bad = dict(v, **{'adaptive_fl.c0': 0.5})
    r = lp.validate(bad, {'law', 'adaptive_fl.c0'})
    assert r.startswith('adaptive_fl design refused: c0 0.5 violates condition (iii)')
    assert lp.validate(v, {'law'}) is None
    lp.apply(v, {'law'})
    np.testing.assert_allclose(lp.law.integral_tau(0.3), f, rtol=1e-9,
                               atol=1e-9 * np.abs(f).max())
    for k in range(20):
        lp.on_state(np.array([1.0, -2.0, 0.3]), np.array([0.05, 0.0, 0.0]), 200.0 + 0.5 * k,
                    200.0 + 0.5 * k)
    st = lp.status(210.0)
    assert st.message.startswith('running (adaptive_fl)')   # + the deviation alarm
    for n in THETA_NAMES + DISTURBANCE_NAMES + ('at_bound',):
        assert f'adaptive_fl.{n}' in st.values
    est = lp.law.estimates()
    assert st.values['adaptive_fl.M11'].startswith(f'{est["M11"]:.5g} (')
    assert st.values['adaptive_fl.M11'].endswith(' x nominal)')
    assert est['M11'] != V.M[0, 0]                      # it adapted
    # a re-design keeps the estimates (clipped into the new box)
    theta = lp.law.theta.copy()
    v2 = dict(lp.values, **{'adaptive_fl.wn': [0.1, 0.1, 0.1]})
    assert lp.validate(v2, {'adaptive_fl.wn'}) is None
    lp.apply(v2, {'adaptive_fl.wn'})
    np.testing.assert_array_equal(lp.law.theta, theta)
    # reset: back to the nominal model
    lp.reset()
    np.testing.assert_array_equal(lp.law.theta, lp.law.nominal)


def test_node_reports_the_estimates_on_diagnostics(domain_id):
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.dp_controller import DPController

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = DPController(context=ctx, parameter_overrides=[Parameter('law', value='adaptive_fl')])
    helper = Node('afl_helper', context=ctx)
    pub = helper.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
    diags = []
    helper.create_subscription(DiagnosticArray, c.DIAGNOSTICS, lambda m: diags.extend(
        s for s in m.status if s.name.endswith('dp_controller')), 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(helper)
    try:
        t_end = time.monotonic() + 5.0
        while pub.get_subscription_count() == 0 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
        t = 10.0
        for _ in range(20):
            t += 0.1
            pub.publish(c.make_odom(np.array([1.0, 0.5, 0.0]), np.zeros(3), c.sec_to_stamp(t)))
            ex.spin_once(timeout_sec=0.01)
        t_end = time.monotonic() + 5.0
        while not any('running' in d.message for d in diags) and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        d = [x for x in diags if 'running' in x.message][-1]
        kv = {k.key: k.value for k in d.values}
        assert kv['law'] == 'adaptive_fl'
        for n in THETA_NAMES + DISTURBANCE_NAMES + ('at_bound',):
            assert f'adaptive_fl.{n}' in kv, n
        print(f'\n/diagnostics: {", ".join(f"{k}={v}" for k, v in kv.items() if "." in k)}')
    finally:
        ex.shutdown()
        node.destroy_node()
        helper.destroy_node()
        rclpy.shutdown(context=ctx)
