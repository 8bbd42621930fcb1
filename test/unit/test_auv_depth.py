"""NPS AUV II plant and the pitch-and-depth sliding-mode autopilot (issue 3, acceptance 5).

In-process closed loops in pure numpy: fixed-step RK4 (``craft.rk4``) and the plane servo
(``ActuatorServo``) with its magnitude and rate limits. Design checks use python-control and
scipy as independent oracles.
"""

import math

import control
import numpy as np
import pytest
import scipy.linalg

from marine_gnc.core.config import ConfigError, resolve
from marine_gnc.control.depth import DepthPID, DepthSlidingMode
from marine_gnc.models.auv import NpsAuv
from marine_gnc.models.craft import ActuatorServo, load_craft, rk4

DT = 0.1          # 10 Hz autopilot and plant step
DEG = math.pi / 180.0


@pytest.fixture(scope='module')
def auv():
    return load_craft('auv')


def closed_loop(auv, ctrl, z0, z_d, T=150.0, dt=DT, tau_ext=np.zeros(6)):
    """Depth change z0 -> z_d at the nominal shaft speed; logs t, z, theta, cmd, plane."""
    n0 = auv.nominal_shaft_speed
    x = auv.initial_state(np.array([0.0, 0.0, z0, 0.0, 0.0, 0.0]),
                          np.array([auv.steady_speed(n0), 0.0, 0.0, 0.0, 0.0, 0.0]))
    servo = ActuatorServo(auv.actuators)
    servo.u = np.array([0.0, 0.0, n0])
    i_sp = auv.actuator_index('stern_plane')
    steps = int(round(T / dt))
    log = np.empty((steps, 5))
    for k in range(steps):
        eta, nu = auv.eta(x), auv.nu(x)
        cmd = ctrl.update(z=eta[2], theta=eta[4], q=nu[4], w=nu[2], u=nu[0], z_d=z_d, dt=dt)
        u_act = servo.step(np.array([cmd, 0.0, n0]), dt).copy()
        log[k] = (k * dt, eta[2], eta[4], cmd, u_act[i_sp])
        x = rk4(auv, x, u_act, np.zeros(3), tau_ext, dt)
    return log


def step_metrics(log, z0, z_d, dt=DT):
    t, z, theta, cmd, plane = log.T
    sign = math.copysign(1.0, z_d - z0)
    overshoot = max(0.0, float(np.max(sign * (z - z_d)))) / abs(z_d - z0)
    final_error = float(np.max(np.abs(z[t >= t[-1] - 10.0] - z_d)))
    plane_rate = np.abs(np.diff(plane, prepend=0.0)) / dt   # the planes start at zero
    return dict(overshoot=overshoot, final_error=final_error,
                max_plane=float(np.max(np.abs(plane))), max_cmd=float(np.max(np.abs(cmd))),
                max_rate=float(np.max(plane_rate)),
                max_lag=float(np.max(np.abs(cmd - plane)[t >= 2.0])),
                max_pitch=float(np.max(np.abs(theta))))


def assert_acceptance(auv, m):
    spec = auv.actuators[auv.actuator_index('stern_plane')]
    assert m['overshoot'] < 0.10, m
    assert m['final_error'] < 0.1, m
    assert m['max_plane'] <= spec.max + 1e-12, m
    assert m['max_cmd'] <= spec.max + 1e-12, m
    assert m['max_rate'] <= spec.rate_max * (1 + 1e-9), m
    # the command itself is slow enough for the servo: the plane follows it after start-up
    assert m['max_lag'] < 0.5 * DEG, m


# ------------------------------------------------------------------ model sanity
def test_auv_yaml_loads_and_errors_name_file_and_key(auv, tmp_path):
    assert isinstance(auv, NpsAuv)
    assert [a.name for a in auv.actuators] == ['stern_plane', 'rudder', 'propeller']
    assert auv.actuators[0].max == pytest.approx(20 * DEG)
    text = resolve('vessels', 'auv').read_text()
    bad = tmp_path / 'bad_auv.yaml'
    bad.write_text(text.replace('  Zds: -7.3e-2\n', ''))
    with pytest.raises(ConfigError, match='bad_auv.yaml.*hydrodynamics.Zds.*missing'):
        load_craft(str(bad))
    bad.write_text(text.replace('  - name: rudder', '  - name: fin'))
    with pytest.raises(ConfigError, match='actuators'):
        load_craft(str(bad))


def test_mass_matrix_from_derivatives_equals_npsauv_inverse(auv):
    """M = M_RB + M_A built from the derivatives reproduces npsauv.m's hard-coded M^-1."""
    # MSS VESSELS/npsauv.m, "xdot = inv(M)*f(x) expanded" (4 significant digits)
    ref = {(0, 0): 1.662e-4, (0, 2): 1.303e-7, (0, 4): -1.132e-6, (1, 1): 1.052e-4,
           (1, 3): 9.638e-6, (1, 5): 2.368e-6, (2, 2): 4.315e-5, (2, 4): -2.357e-6,
           (3, 3): 2.431e-4, (3, 5): -7.740e-7, (4, 4): 2.049e-5, (5, 5): 4.838e-5}
    for (i, j), v in ref.items():
        assert auv.Minv[i, j] == pytest.approx(v, rel=1e-3), (i, j)
        assert auv.Minv[j, i] == pytest.approx(v, rel=1e-3), (j, i)


def test_steady_speed_at_nominal_shaft_speed(auv):
    """1500 rpm straight and level: u -> 0.012 n = 1.885 m/s (npsauv.m: X_prop = 0 at
    0.012 n / u = 1), depth and pitch stay put."""
    n0 = auv.nominal_shaft_speed
    assert n0 == pytest.approx(1500 * 2 * math.pi / 60)
    x = auv.initial_state(np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]),
                          np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    u = np.array([0.0, 0.0, n0])
    for _ in range(int(300 / 0.25)):
        x = rk4(auv, x, u, np.zeros(3), np.zeros(6), 0.25)
    assert auv.nu(x)[0] == pytest.approx(0.012 * n0, rel=1e-3)
    assert auv.nu(x)[0] == pytest.approx(1.885, abs=1e-3)
    # accelerating pitches the vehicle a little (M_RB couples surge and pitch through m z_G),
    # then it settles level at a nearby depth
    assert abs(auv.eta(x)[2] - 5.0) < 0.5 and abs(auv.eta(x)[4]) < 1e-3
    assert abs(auv.nu(x)[2]) < 1e-3 and abs(auv.nu(x)[4]) < 1e-4


def test_pitch_heave_model_is_the_analytic_linearization_and_stable(auv):
    """pitch_depth_model's w, q rows equal the hand linearization of (13.613) at U0 with the
    full M^-1, the kinematic rows (13.617)-(13.618), and the open loop is stable."""
    U0 = auv.service_speed
    A, b = auv.pitch_depth_model(U0)
    r2, r3, r4 = auv.r2, auv.r3, auv.r4
    h = auv.h
    zG = auv.r_g[2]
    # Z and M linear in w, q, theta, delta_s at straight flight (propeller factor eps = 0)
    F = np.array([[r2 * h['Zw'] * U0, r3 * h['Zq'] * U0 + auv.m * U0, 0.0, r2 * h['Zds'] * U0**2],
                  [r3 * h['Muw'] * U0, r4 * h['Muq'] * U0, -zG * auv.W, r3 * h['Mds'] * U0**2]])
    Mi = auv.Minv[np.ix_([2, 4], [2, 4])]
    expected = Mi @ F
    np.testing.assert_allclose(A[0:2, 0:3], expected[:, 0:3], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(b[0:2], expected[:, 3], rtol=1e-5)
    np.testing.assert_array_equal(A[2], [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(A[3], [1.0, 0.0, -U0, 0.0])
    np.testing.assert_array_equal(A[:, 3], 0.0)
    assert np.all(np.linalg.eigvals(A[:3, :3]).real < -0.01)
    # positive planes: bow-down moment, upward stern force (npsauv.m signs)
    assert b[1] < 0.0


def test_pitch_disturbance_decays_with_planes_at_zero(auv):
    """Metacentric restoring (z_G W) and damping: 10 deg pitch at 1.885 m/s decays."""
    n0 = auv.nominal_shaft_speed
    x = auv.initial_state(np.array([0.0, 0.0, 10.0, 0.0, 10 * DEG, 0.0]),
                          np.array([auv.steady_speed(n0), 0.0, 0.0, 0.0, 0.0, 0.0]))
    u = np.array([0.0, 0.0, n0])
    for _ in range(int(120 / 0.25)):
        x = rk4(auv, x, u, np.zeros(3), np.zeros(6), 0.25)
    assert abs(auv.eta(x)[4]) < 0.2 * DEG
    assert abs(auv.nu(x)[4]) < 0.1 * DEG


def test_rudder_turns_to_port_near_the_linear_nomoto_rate(auv):
    """6-DOF sanity: +5 deg rudder (Ndr < 0) gives a steady port turn; its rate is within
    20 % of K delta from steering_model (K = -0.42 1/s), with a small roll and speed loss."""
    from marine_gnc.models.nomoto import second_order
    U0 = auv.service_speed
    K = second_order(*auv.steering_model(U0))[0]
    assert K == pytest.approx(-0.4207, abs=1e-3)
    x = auv.initial_state(np.zeros(6), np.array([U0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    u = np.array([0.0, 5 * DEG, auv.nominal_shaft_speed])
    for _ in range(int(80 / 0.25)):
        x = rk4(auv, x, u, np.zeros(3), np.zeros(6), 0.25)
    r = auv.nu(x)[5]
    assert r < 0.0 and abs(r - K * 5 * DEG) < 0.2 * abs(K * 5 * DEG), r
    assert abs(auv.eta(x)[3]) < 2 * DEG and 0.9 * U0 < auv.nu(x)[0] < U0


# ------------------------------------------------------------------ design checks
@pytest.mark.parametrize('poles', [(-0.4, -0.5, -0.6), (-0.5, -0.5, -0.5),
                                   (-0.3 + 0.2j, -0.3 - 0.2j, -0.8)])
def test_sliding_surface_is_zero_eigenvector_and_poles_placed(auv, poles):
    """k places A_c at (poles, 0) (python-control acker on the 4-state model), and h spans
    the null space of A_c^T (scipy null_space): (13.594)-(13.598)."""
    U0 = auv.service_speed
    A, b = auv.pitch_depth_model(U0)
    ctrl = DepthSlidingMode(A, b, U0, poles=poles)
    k_ref = np.asarray(control.acker(A, b.reshape(4, 1), list(poles) + [0.0])).ravel()
    np.testing.assert_allclose(ctrl.k, k_ref, rtol=1e-6, atol=1e-9)
    assert ctrl.k[3] == 0.0
    Ac = A - np.outer(b, ctrl.k)
    lam = np.linalg.eigvals(Ac)
    want = np.array(list(poles) + [0.0], dtype=complex)
    for p in want:
        assert np.min(np.abs(lam - p)) < 1e-5, (p, lam)
    N = scipy.linalg.null_space(Ac.T, rcond=1e-9)
    assert N.shape == (4, 1)
    n = N[:, 0] * np.sign(N[3, 0])
    np.testing.assert_allclose(ctrl.h, n, atol=1e-8)
    assert np.linalg.norm(Ac.T @ ctrl.h) < 1e-10
    assert ctrl.hb == pytest.approx(float(ctrl.h @ b))


def test_zero_gain_belongs_to_depth_not_pitch(auv):
    """Why k_4 = 0 (module docstring): with k_3 = 0 and k_4 != 0, as printed after (13.621),
    A_c has no zero eigenvalue, so no sliding-surface vector h with h^T A_c = 0 exists."""
    A, b = auv.pitch_depth_model(auv.service_speed)
    for k in ([1.0, 0.5, 0.0, 0.1], [-1.0, 2.0, 0.0, -0.3]):
        assert abs(np.linalg.det(A - np.outer(b, k))) > 1e-3
    assert np.linalg.det(A - np.outer(b, [1.0, 0.5, 0.7, 0.0])) == pytest.approx(0.0, abs=1e-12)


def test_bad_designs_are_refused_with_a_reason(auv):
    U0 = auv.service_speed
    A, b = auv.pitch_depth_model(U0)
    with pytest.raises(ValueError, match='negative real parts'):
        DepthSlidingMode(A, b, U0, poles=(-0.4, 0.1, -0.6))
    with pytest.raises(ValueError, match='expected 3 poles'):
        DepthSlidingMode(A, b, U0, poles=(-0.4, -0.5))
    with pytest.raises(ValueError, match='conjugate'):
        DepthSlidingMode(A, b, U0, poles=(-0.4 + 0.1j, -0.5, -0.6))
    with pytest.raises(ValueError, match='not controllable'):
        DepthSlidingMode(A, np.zeros(4), U0)
    A_blind = A.copy()
    A_blind[3] = 0.0                                 # depth no longer driven by w, theta
    with pytest.raises(ValueError, match='not controllable'):
        DepthSlidingMode(A_blind, b, U0)
    with pytest.raises(ValueError, match='eta'):
        DepthSlidingMode(A, b, U0, eta=0.0)
    with pytest.raises(ValueError, match='boundary'):
        DepthSlidingMode(A, b, U0, boundary='sign')
    with pytest.raises(ValueError, match='pure integrator'):
        DepthSlidingMode(A + 0.1, b, U0)
    ctrl = DepthSlidingMode(A, b, U0)
    with pytest.raises(ValueError, match='z_d'):
        ctrl.update(0.0, 0.0, 0.0, 0.0, U0, float('nan'), DT)
    with pytest.raises(ValueError, match='dt'):
        ctrl.update(0.0, 0.0, 0.0, 0.0, U0, 10.0, 0.0)


# ------------------------------------------------------------------ acceptance 5
def test_sliding_mode_10m_depth_change_meets_acceptance(auv):
    """Acceptance 5: 0 -> 10 m, overshoot < 10 %, final error < 0.1 m, planes within magnitude
    and rate limits, nonlinear 6-DOF plant (design on its linearization), sat boundary layer."""
    ctrl = DepthSlidingMode.from_craft(auv, auv.service_speed, boundary='sat')
    m = step_metrics(closed_loop(auv, ctrl, 0.0, 10.0), 0.0, 10.0)
    print(f'SMC sat 0->10 m: overshoot {100 * m["overshoot"]:.3f} %, final error '
          f'{m["final_error"]:.2e} m, max plane {m["max_plane"] / DEG:.2f} deg, max rate '
          f'{m["max_rate"] / DEG:.2f} deg/s, max pitch {m["max_pitch"] / DEG:.2f} deg')
    assert_acceptance(auv, m)
    assert m['final_error'] < 0.01           # nominal plant: no offset to speak of


def test_sliding_mode_rising_10m_with_unmodelled_weight_meets_acceptance():
    """Robustness: 20 -> 10 m with the vehicle 0.2 % heavy (107 N not buoyed, f(x, t) != 0 in
    (13.615), f_hat = 0), tanh boundary layer."""
    auv = load_craft('auv')
    auv.B = 0.998 * auv.W
    ctrl = DepthSlidingMode.from_craft(auv, auv.service_speed, boundary='tanh')
    m = step_metrics(closed_loop(auv, ctrl, 20.0, 10.0), 20.0, 10.0)
    print(f'SMC tanh heavy 20->10 m: overshoot {100 * m["overshoot"]:.3f} %, final error '
          f'{m["final_error"]:.3f} m, max plane {m["max_plane"] / DEG:.2f} deg, max rate '
          f'{m["max_rate"] / DEG:.2f} deg/s')
    assert_acceptance(auv, m)
    assert m['final_error'] > 1e-3          # the boundary layer leaves a small offset


def test_depth_pid_comparison_meets_acceptance(auv):
    """The cascaded PID for comparison also meets acceptance 5 (slower to settle)."""
    m = step_metrics(closed_loop(auv, DepthPID(), 0.0, 10.0, T=200.0), 0.0, 10.0)
    print(f'PID: overshoot {100 * m["overshoot"]:.3f} %, final error {m["final_error"]:.3f} m,'
          f' max plane {m["max_plane"] / DEG:.2f} deg')
    assert m['overshoot'] < 0.10 and m['final_error'] < 0.1, m
    assert m['max_plane'] <= 20 * DEG + 1e-12
