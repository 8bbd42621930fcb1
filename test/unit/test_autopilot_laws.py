"""Heading autopilot laws in closed loop with the Son & Nomoto container ship (issue 3).

In-process, pure numpy: the nonlinear 4-DOF container ship (marine_gnc.models.container),
its rudder servo (20 deg, 20 deg/s) and each law of marine_gnc.control.heading, RK4 at
0.25 s. Acceptance 1 (30 deg course change), 2 (constant yaw moment), 3 (K, T off by +-20 %),
4 (LQ gains against the closed form and an independent ARE solution).
"""

import math

import control
import numpy as np
import pytest

from marine_gnc.control.heading import (
    CRITERIA, HeadingLQLaw, HeadingModel, SpeedFeedbackLinearization, SpeedPI, heading_model,
    make_heading_law, steering_gains)
from marine_gnc.control.lq import lqtracker
from marine_gnc.control.pole_placement import acker
from marine_gnc.control.reference import AutopilotReference
from marine_gnc.metrics.autopilot import koyama, overshoot, settling_time, step_metrics
from marine_gnc.models.craft import load_craft
from marine_gnc.sim.autopilot import closed_loop

D = math.radians
U0 = 7.3
STEP = D(30.0)
BAND = D(0.2)
DT = 0.5            # control and integration step (s); the ship's yaw time constant is 92 s

#: every law (and the main variants) with the design parameters of the node's defaults
CASES = [
    ('pid', {}),
    ('lq', {'criterion': 'koyama'}),
    ('lq', {'criterion': 'norrbin'}),
    ('lq', {'criterion': 'van_amerongen_tanker'}),
    ('lq', {'criterion': 'van_amerongen_cargo'}),
    ('lq', {'design': 'state_space'}),
    ('feedback_linearization', {}),
    ('backstepping', {'integral': 'augmentation'}),
    ('backstepping', {'integral': 'adaptation'}),
    ('backstepping', {'integral': 'none', 'kappa1': 2.0, 'kappa2': 2.0}),
    ('sliding_mode', {'boundary': 'tanh'}),
    ('sliding_mode', {'boundary': 'sat'}),
    ('sliding_mode_eigen', {}),
]
INTEGRAL = [cs for cs in CASES if cs[0] in ('pid', 'feedback_linearization', 'sliding_mode')
            or cs[1].get('integral') in ('augmentation', 'adaptation')]


def _id(case):
    name, kw = case
    return name + ''.join(f'-{v}' for v in kw.values() if isinstance(v, str))


@pytest.fixture(scope='module')
def ship():
    return load_craft('container_ship')


@pytest.fixture(scope='module')
def model(ship):
    return heading_model(ship, U0)


def _law(name, model, **kw):
    return make_heading_law(name, model, D(20.0), D(20.0), **kw)


def _check_limits(run, ship):
    rud = ship.actuators[0]
    assert np.abs(run.delta_c).max() <= rud.max + 1e-12
    assert np.abs(run.delta).max() <= rud.max + 1e-12
    dt = np.diff(run.t)
    assert np.abs(np.diff(run.delta)).max() <= rud.rate_max * dt.max() + 1e-9
    assert np.abs(np.diff(run.delta_c)).max() <= rud.rate_max * dt.max() + 1e-9


def test_identified_model_is_the_plant_helpers(model):
    # K, T from the linearized sway-yaw model; n3 > 0 from a 5 deg steady turn
    assert model.K == pytest.approx(0.12700609, rel=1e-6)
    assert model.T == pytest.approx(91.871263, rel=1e-6)
    assert 1e4 < model.n3 < 4e4


@pytest.mark.parametrize('case', CASES, ids=_id)
def test_course_change_30_deg_calm_water(case, ship, model):
    """Acceptance 1: overshoot < 5 %, then |psi - psi_d| < 0.2 deg, servo limits kept."""
    name, kw = case
    run = closed_loop(ship, _law(name, model, **kw), STEP, 400.0, U0=U0, dt=DT,
                      reference=AutopilotReference())
    m = step_metrics(run.t, run.psi, run.delta, 0.0, STEP, band=BAND, psi_d=run.psi_d)
    assert m.overshoot_pct < 5.0
    assert m.settling_time < 380.0          # the reference alone needs about 280 s
    assert abs(run.psi[-1] - STEP) < BAND
    _check_limits(run, ship)


@pytest.mark.parametrize('case', INTEGRAL, ids=_id)
def test_integral_laws_remove_a_constant_yaw_moment(case, ship, model):
    """Acceptance 2: a 1.5e7 N m yaw moment (about 2.5 deg of rudder): |e| < 0.2 deg."""
    name, kw = case
    run = closed_loop(ship, _law(name, model, **kw), STEP, 700.0, U0=U0, dt=DT,
                      reference=AutopilotReference(), tau_ext=[0, 0, 0, 0, 0, 1.5e7])
    tail = run.t > 500.0
    assert np.abs(run.psi[tail] - STEP).max() < BAND
    assert abs(np.degrees(run.delta[-1])) > 1.5        # the rudder holds the moment
    assert overshoot(run.t, run.psi, 0.0, STEP) < 5.0
    _check_limits(run, ship)


def test_laws_without_integral_action_keep_an_offset(ship, model):
    """The PD-type LQ autopilot has a steady error under the same moment (why 2 needs I)."""
    run = closed_loop(ship, _law('lq', model), STEP, 600.0, U0=U0, dt=DT,
                      reference=AutopilotReference(), tau_ext=[0, 0, 0, 0, 0, 1.5e7])
    assert abs(run.psi[-1] - STEP) > D(1.0)


@pytest.mark.parametrize('kf,tf', [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)])
def test_sliding_mode_is_robust_to_20_percent_K_T_error(kf, tf, ship, model):
    """Acceptance 3: K_hat = kf K, T_hat = tf T: settles to |e| < 0.5 deg, no overshoot."""
    law = _law('sliding_mode', model.scaled(kf, tf))
    run = closed_loop(ship, law, STEP, 500.0, U0=U0, dt=DT, reference=AutopilotReference(),
                      tau_ext=[0, 0, 0, 0, 0, 1.5e7])
    tail = run.t > 400.0
    assert np.abs(run.psi[tail] - STEP).max() < D(0.5)
    assert overshoot(run.t, run.psi, 0.0, STEP) < 5.0
    # a fast turn (rudder saturating at 20 deg) under the same moment
    fast = AutopilotReference(wn=0.1, r_max=D(1.0), a_max=D(0.2))
    run = closed_loop(ship, _law('sliding_mode', model.scaled(kf, tf)), STEP, 400.0, U0=U0,
                      dt=DT, reference=fast, tau_ext=[0, 0, 0, 0, 0, 1.5e7])
    assert np.abs(run.psi[run.t > 300.0] - STEP).max() < D(0.5)
    assert overshoot(run.t, run.psi, 0.0, STEP) < 5.0


def test_bumpless_switch_keeps_the_rudder_continuous(ship, model):
    """A law switch mid-turn: the rudder command moves < 1 deg per step around the switch."""
    for a, b in (('pid', 'lq'), ('lq', 'sliding_mode'), ('sliding_mode', 'sliding_mode_eigen'),
                 ('backstepping', 'feedback_linearization')):
        run = closed_loop(ship, _law(a, model), STEP, 200.0, U0=U0, dt=DT,
                          reference=AutopilotReference(), switch=(100.0, _law(b, model)))
        k = int(np.searchsorted(run.t, 100.0))
        jumps = np.abs(np.diff(run.delta_c[k - 4:k + 40]))
        assert np.degrees(jumps.max()) < 1.0, (a, b)


# ----------------------------------------------------------------------------- acceptance 4
def _nomoto_lq_oracle(K, T, l1, l2):
    """Kp, Kd from python-control's lqr on x = [psi, r], T r_dot + r = K delta."""
    A = np.array([[0.0, 1.0], [0.0, -1.0 / T]])
    B = np.array([[0.0], [K / T]])
    Kc, _, _ = control.lqr(A, B, np.diag([1.0, l1]), np.array([[l2]]))
    return float(Kc[0, 0]), float(Kc[0, 1])


@pytest.mark.parametrize('criterion', sorted(CRITERIA))
def test_lq_gains_equal_the_closed_form(criterion, model):
    l1, l2 = CRITERIA[criterion]
    law = HeadingLQLaw(model, D(20.0), criterion=criterion)
    # (13.93)-(13.94) written out here in the book's normalized form
    Kp_ = model.K * model.L / model.U
    Tp_ = model.T * model.U / model.L
    Kp = math.sqrt(1.0 / l2)
    Kd = model.L / model.U * (math.sqrt(1 + 2 * Kp * Kp_ * Tp_ + Kp_ ** 2 * (model.U / model.L)
                                        ** 2 * l1 / l2) - 1) / Kp_
    assert law.Kp == pytest.approx(Kp, rel=1e-9)
    assert law.Kd == pytest.approx(Kd, rel=1e-9)
    # and the closed form is the optimum: an independent Riccati solution agrees
    Kp_o, Kd_o = _nomoto_lq_oracle(model.K, model.T, l1, l2)
    assert law.Kp == pytest.approx(Kp_o, rel=1e-9)
    assert law.Kd == pytest.approx(Kd_o, rel=1e-9)
    if l1 == 0.0:       # (13.95)-(13.96)
        assert law.Kd == pytest.approx(model.L / model.U * (math.sqrt(1 + 2 * Kp * Kp_ * Tp_)
                                                            - 1) / Kp_, rel=1e-12)


def test_state_space_lq_equals_lqtracker_and_an_independent_riccati(model):
    law = HeadingLQLaw(model, D(20.0), design='state_space', q_r=1000.0, q_psi=1.0, r_delta=1.0)
    A, B, C = model.state_space
    Q, R = np.diag([1000.0, 1.0]), np.array([[1.0]])
    G1, G2, _ = lqtracker(A, B, C, Q, R)
    np.testing.assert_allclose(law.G1, G1.ravel(), rtol=1e-12)
    np.testing.assert_allclose(law.G2, G2.ravel(), rtol=1e-12)
    # (13.103)-(13.105) with python-control's ARE solution
    _, P, _ = control.lqr(A, B, C.T @ Q @ C, R)
    G1o = -np.linalg.solve(R, B.T @ P)
    G2o = -np.linalg.solve(R, B.T @ np.linalg.inv((A + B @ G1o).T) @ C.T @ Q)
    np.testing.assert_allclose(law.G1, G1o.ravel(), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(law.G2, G2o.ravel(), rtol=1e-8, atol=1e-10)
    # heading enters as ssa(psi - psi_d): G1[psi] = -G2[psi] for the integrating yaw mode
    assert law.G1[2] == pytest.approx(-law.G2[1], rel=1e-9)


def test_sliding_mode_eigen_surface_is_the_zero_eigenvector(model):
    law = _law('sliding_mode_eigen', model, poles=(-0.1, -0.2))
    np.testing.assert_allclose(law.h @ law.Ac, 0.0, atol=1e-12)
    assert law.k[2] == 0.0
    eig = np.sort(np.linalg.eigvals(law.Ac).real)
    np.testing.assert_allclose(eig, [-0.2, -0.1, 0.0], atol=1e-9)
    # Ackermann against python-control's place (distinct poles)
    k = acker(model.A, model.b, [-0.1, -0.2])
    np.testing.assert_allclose(k, control.place(model.A, model.b[:, None], [-0.1, -0.2]).ravel(),
                               rtol=1e-8)


# ----------------------------------------------------------------------------- design errors
@pytest.mark.parametrize('name,kw,reason', [
    ('lq', {'criterion': 'custom', 'lambda1': 0.0, 'lambda2': 0.0}, 'lambda2'),
    ('lq', {'criterion': 'custom', 'lambda1': -1.0, 'lambda2': 1.0}, 'lambda1'),
    ('lq', {'criterion': 'bogus'}, 'criterion'),
    ('lq', {'design': 'state_space', 'q_psi': 0.0}, 'q_psi'),
    ('sliding_mode', {'lam': 0.0}, 'lambda'),
    ('sliding_mode', {'phi': 0.0}, 'phi'),
    ('sliding_mode', {'boundary': 'cube'}, 'boundary'),
    ('sliding_mode_eigen', {'poles': (-0.1, 0.1)}, 'negative'),
    ('pid', {'wn': 0.001}, 'too slow'),
    ('backstepping', {'k1': 0.0}, 'k1'),
    ('backstepping', {'integral': 'magic'}, 'integral'),
    ('nonsense', {}, 'unknown'),
])
def test_failing_designs_raise_with_the_reason(name, kw, reason, model):
    with pytest.raises(ValueError, match=reason):
        _law(name, model, **kw)


def test_uncontrollable_sway_yaw_model_is_refused():
    m = HeadingModel(K=0.1, T=50.0, A=np.array([[-0.1, 0.0], [0.0, -0.02]]),
                     b=np.array([0.0, 0.002]))
    with pytest.raises(ValueError, match='not controllable'):
        _law('sliding_mode_eigen', m)
    with pytest.raises(ValueError, match='sway-yaw model'):
        _law('lq', HeadingModel(K=0.1, T=50.0), design='state_space')


def test_negative_K_flips_the_rudder():
    """A craft whose positive rudder turns it to port (K < 0) gets the mirrored command."""
    pos = _law('pid', HeadingModel(K=0.1, T=50.0))
    neg = _law('pid', HeadingModel(K=-0.1, T=50.0))
    a = pos.update(0.0, 0.0, D(10.0), 0.0, 0.0, 0.1)
    b = neg.update(0.0, 0.0, D(10.0), 0.0, 0.0, 0.1)
    assert a > 0 and b == pytest.approx(-a)


def test_anti_windup_freezes_the_integrator_at_the_limit():
    law = _law('pid', HeadingModel(K=0.1, T=50.0))
    for _ in range(1000):
        law.update(0.0, 0.0, D(90.0), 0.0, 0.0, 0.1)      # far away: saturated
    assert law.delta == pytest.approx(D(20.0))
    assert law.xi == 0.0


def test_bad_inputs_raise():
    law = _law('pid', HeadingModel(K=0.1, T=50.0))
    with pytest.raises(ValueError):
        law.update(math.nan, 0.0, 0.0, 0.0, 0.0, 0.1)
    with pytest.raises(ValueError):
        law.update(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        HeadingModel(K=0.0, T=10.0)
    with pytest.raises(ValueError):
        HeadingModel(K=0.1, T=-1.0)


# ----------------------------------------------------------------------------- speed, metrics
def test_speed_controllers_reach_the_setpoint(ship):
    pi = SpeedPI(ship.trim_shaft_speed(U0) / U0, 4.0, 0.05, 0.0, ship.actuators[1].max)
    run = closed_loop(ship, _law('pid', heading_model(ship, U0, n3=2e4)), 0.0, 600.0, U0=U0,
                      dt=DT, speed=pi, u_ref=6.0)
    assert np.abs(run.u[run.t > 450.0] - 6.0).max() < 0.02
    assert np.all(run.n_c <= ship.actuators[1].max)
    # (13.197)-(13.203) on m u_dot + d1 u + d2 |u| u = k |n| n
    m, d1, d2, k = 1e6, 1e4, 5e3, 2e3
    fl = SpeedFeedbackLinearization(m, d1, d2, lam=0.1, k_thrust=k, n_max=20.0)
    u, dt = 5.0, 0.1
    fl.reset(u)
    for _ in range(3000):
        n = fl.update(u, 6.0, dt)
        u += dt * (k * abs(n) * n - d1 * u - d2 * abs(u) * u) / m
    assert u == pytest.approx(6.0, abs=1e-3)


def test_metrics_on_known_signals():
    t = np.linspace(0.0, 100.0, 1001)
    y = 1.0 - np.exp(-t / 10.0) * np.cos(0.3 * t)
    assert overshoot(t, y, 0.0, 1.0) == pytest.approx(
        100 * max(0.0, (-np.exp(-t / 10.0) * np.cos(0.3 * t)).max()), rel=1e-12)
    ts = settling_time(t, y, 1.0, 0.02)
    assert np.all(np.abs(y[t >= ts] - 1.0) <= 0.02) and abs(y[t < ts][-1] - 1.0) > 0.02
    # Koyama (13.81): constant 1 deg error and 2 deg rudder, lambda2 = 8 -> 0.0076 (1 + 32)
    assert koyama(t, np.full_like(t, D(1.0)), np.full_like(t, D(2.0)), 8.0) == \
        pytest.approx(0.0076 * 33.0, rel=1e-12)
    with pytest.raises(ValueError):
        overshoot(t, y, 1.0, 1.0)
    # heading wrap: a step across +-180 deg
    psi = np.where(t < 50, D(170.0), D(-170.0))
    assert overshoot(t, psi, D(170.0), D(-170.0), angle=True) == 0.0


def test_steering_gains_match_the_dimensional_lq():
    # (13.94) in SI units: Kd = (sqrt(1 + 2 Kp K T + K^2 lambda1/lambda2) - 1) / K
    Kp, Kd = steering_gains(0.1, 50.0, 7.0, 175.0, 1600.0, 6.0)
    assert Kd == pytest.approx((math.sqrt(1 + 2 * Kp * 0.1 * 50 + 0.01 * 1600 / 6) - 1) / 0.1,
                               rel=1e-12)
