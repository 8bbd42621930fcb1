"""Kinematics, vessel model, thrusters, environment and config errors against the book."""

import math

import numpy as np
import pytest

from marine_gnc.core.config import ConfigError, Section, load_yaml
from marine_gnc.environment import WaveMotion, wind_force
from marine_gnc.environment.markov import GaussMarkov
from marine_gnc.core.kinematics import (J_Theta, Rz, Rzyx, euler_to_quat, llh_to_ned, ned_to_llh,
                                        quat_to_euler, ssa)
from marine_gnc.models.thrusters import ThrusterDynamics
from marine_gnc.models.vessel import load_vessel, m2c, supply_matrices
from marine_gnc.sim.sensors import Gnss
from marine_gnc.sim.vessel import EnvironmentSettings, Plant

RNG = np.random.default_rng(7)


def test_ssa_range_and_identity():
    a = RNG.uniform(-50, 50, 1000)
    w = ssa(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert ssa(math.pi) == -math.pi
    assert isinstance(ssa(0.3), float)


def test_rotations_are_orthonormal_and_consistent():
    for _ in range(50):
        phi, theta, psi = RNG.uniform(-1.5, 1.5, 3)
        R = Rzyx(phi, theta, psi)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert math.isclose(np.linalg.det(R), 1.0, rel_tol=1e-12)
        # zyx: R = Rz(psi) Ry(theta) Rx(phi), (2.18)
        Rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)],
                       [0, math.sin(phi), math.cos(phi)]])
        Ry = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0],
                       [-math.sin(theta), 0, math.cos(theta)]])
        assert np.allclose(R, Rz(psi) @ Ry @ Rx, atol=1e-12)


def test_quaternion_round_trip():
    for _ in range(100):
        e = RNG.uniform([-3, -1.5, -3], [3, 1.5, 3])
        q = euler_to_quat(*e)
        assert math.isclose(np.linalg.norm(q), 1.0, rel_tol=1e-12)
        assert np.allclose(quat_to_euler(*q), e, atol=1e-9)


def test_J_Theta_integrates_euler_rates():
    phi, theta = 0.2, -0.3
    T = J_Theta(phi, theta)
    # Theta_dot = T omega; omega = T^-1 Theta_dot with Fossen (2.42) inverse
    Tinv = np.array([[1, 0, -math.sin(theta)],
                     [0, math.cos(phi), math.cos(theta) * math.sin(phi)],
                     [0, -math.sin(phi), math.cos(theta) * math.cos(phi)]])
    assert np.allclose(T @ Tinv, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError):
        J_Theta(0.0, math.pi / 2)


def test_flat_earth_round_trip_and_scale():
    lat0, lon0 = math.radians(63.44), math.radians(10.40)
    lat, lon, h = ned_to_llh(1000.0, -500.0, 0.0, lat0, lon0)
    assert np.allclose(llh_to_ned(lat, lon, h, lat0, lon0), [1000.0, -500.0, 0.0], atol=1e-6)
    # one arc-minute of latitude is close to one nautical mile (1852 m) at 63 N (1855 m)
    n = llh_to_ned(lat0 + math.radians(1 / 60), lon0, 0.0, lat0, lon0)[0]
    assert 1850.0 < n < 1860.0


def test_supply_vessel_matrices_bis_scaling():
    v = load_vessel('supply_vessel')
    m, L, g = 6.0e6, 76.2, 9.81
    # M33 = 0.1278 m L^2 = 4.45e9 kg m^2 (the corrected form of (13.161))
    assert math.isclose(v.M[2, 2], 0.1278 * m * L ** 2, rel_tol=1e-12)
    assert 4.44e9 < v.M[2, 2] < 4.46e9
    assert math.isclose(v.M[0, 0], 1.1274 * m, rel_tol=1e-12)
    assert math.isclose(v.M[1, 2], -0.0744 * m * L, rel_tol=1e-12)
    assert math.isclose(v.D[1, 1], 0.1183 * m * math.sqrt(g / L), rel_tol=1e-12)
    assert math.isclose(v.D[2, 1], -0.0041 * m * math.sqrt(g / L) * L, rel_tol=1e-12)
    assert math.isclose(v.D[2, 2], 0.0308 * m * math.sqrt(g / L) * L ** 2, rel_tol=1e-12)
    assert np.allclose(v.M_RB + v.M_A, v.M)
    M2, D2 = supply_matrices(np.eye(3), np.eye(3), 1.0, 4.0, 16.0)
    assert np.allclose(M2, np.diag([1, 1, 16])) and np.allclose(D2, 2 * np.diag([1, 1, 16]))


def test_coriolis_is_skew_symmetric():
    v = load_vessel()
    for _ in range(50):
        nu = RNG.normal(size=3) * [3, 1, 0.05]
        for C in (v.C(nu), m2c(v.M_RB, nu), m2c(v.M_A, nu)):
            assert np.allclose(C, -C.T, atol=0.0)
        # skew-symmetry means C does no work: nu^T C nu = 0
        assert abs(nu @ v.C(nu) @ nu) < 1e-6 * np.abs(v.C(nu)).max()


@pytest.mark.slow
def test_damping_dissipates_and_vessel_drifts_with_current():
    v = load_vessel()
    for _ in range(50):
        nu = RNG.normal(size=3) * [2, 1, 0.02]
        assert nu @ v.damping(nu) > 0.0
    # with no force the vessel ends up moving with the current (relative velocity -> 0)
    x = np.zeros(6)
    v_c = np.array([0.3, -0.2])
    for _ in range(int(1500 / 0.1)):
        x = v.step(x, np.zeros(3), v_c, 0.1)
    vel_ned = Rz(x[2])[:2, :2] @ x[3:5]
    assert np.allclose(vel_ned, v_c, atol=2e-3)


def test_crossflow_closed_form_equals_the_strip_sum():
    # Fossen (6.118) over the model's strips, summed one by one, against the O(1) form the
    # model uses: equal to round-off relative to the sum of the terms' magnitudes.
    v = load_vessel('supply_vessel')
    rng = np.random.default_rng(3)
    worst = 0.0
    cases = [(0.3, 0.0), (0.0, 0.01), (-1.0, 0.0), (0.0, 0.0)]
    cases += [(rng.normal() * 10 ** rng.uniform(-6, 1), rng.normal() * 10 ** rng.uniform(-8, 0))
              for _ in range(5000)]
    for sway, r in cases:
        w = sway + v._strip_x * r
        f = np.abs(w) * w
        Y, N = v._crossflow(sway, r)
        scale = max(np.abs(f).sum(), 1e-300)
        worst = max(worst, abs(Y - f.sum()) / scale,
                    abs(N - (v._strip_x * f).sum()) / (max(np.abs(v._strip_x * f).sum(),
                                                           1e-300)))
        # the sign too where the sum is not a cancellation to round-off
        if abs(f.sum()) > 1e-9 * scale:
            assert math.copysign(1.0, Y) == math.copysign(1.0, f.sum())
    assert worst < 1e-13


def test_thruster_dynamics_limits_and_lag():
    v = load_vessel()
    lay = v.layout
    td = ThrusterDynamics(lay)
    cmd = np.array([1e9, -1e9, 1e9, 1e9])
    ang = np.array([0.0, 0.0, 2.0, -2.0])
    for _ in range(400):
        td.step(cmd, ang, 0.05)
    for i, t in enumerate(lay.thrusters):
        assert abs(td.thrust[i]) <= t.max_thrust + 1e-6
        assert math.isclose(abs(td.thrust[i]), t.max_thrust, rel_tol=1e-3)
    # rate limit: one step changes the thrust by at most rate_limit * dt
    td2 = ThrusterDynamics(lay)
    td2.step(cmd, ang, 0.05)
    assert np.all(np.abs(td2.thrust) <= np.array([t.rate_limit for t in lay.thrusters]) * 0.05
                  + 1e-9)
    assert abs(td2.angle[2]) <= lay.thrusters[2].max_angle_rate * 0.05 + 1e-12
    # thrust curve T = k n|n|
    t0 = lay.thrusters[0]
    assert math.isclose(t0.thrust_from_speed(t0.shaft_speed(-1.2e5)), -1.2e5, rel_tol=1e-12)
    assert math.isclose(t0.shaft_speed(t0.max_thrust), t0.max_shaft_speed, rel_tol=1e-12)


def test_thruster_configuration_matrix():
    lay = load_vessel().layout
    B = lay.B_ext
    thrust = np.array([1e5, -5e4, 2e5, 3e5])
    angle = np.array([0.0, 0.0, 0.3, -1.0])
    # direct sum of the actuators' forces and moments N = x Fy - y Fx
    tau = np.zeros(3)
    for t, f, a in zip(lay.thrusters, thrust, angle):
        fx, fy = {'tunnel': (0.0, f), 'main': (f, 0.0)}.get(
            t.kind, (f * math.cos(a), f * math.sin(a)))
        tau += [fx, fy, t.x * fy - t.y * fx]
    assert np.allclose(lay.tau(thrust, angle), tau)
    assert np.allclose(B @ lay.ext_from_thrust_angle(thrust, angle), tau)
    th2, an2 = lay.thrust_angle(lay.ext_from_thrust_angle(thrust, angle))
    assert np.allclose(th2, thrust) and np.allclose(an2, angle)


def test_wave_motion_statistics_and_peak():
    w = WaveMotion(Hs=2.5, Tp=9.0, dt=0.1)
    rng = np.random.default_rng(3)
    x = np.array([w.step(rng) for _ in range(60000)])
    assert np.allclose(x.std(axis=0), w.sigma, rtol=0.08)
    from scipy.signal import welch
    f, p = welch(x[:, 0], fs=10.0, nperseg=4096)
    w_peak = 2 * math.pi * f[np.argmax(p)]
    assert abs(w_peak - 2 * math.pi / 9.0) < 0.1


def test_gauss_markov_stationary_std():
    gm = GaussMarkov(0.5, 10.0)
    rng = np.random.default_rng(5)
    xs = np.array([gm.step(0.5, rng) for _ in range(40000)])
    assert abs(xs.std() - 0.5) < 0.03


def test_wind_force_signs():
    coef = load_vessel().wind
    # head wind (air moving South onto a North-heading bow) pushes astern
    tau = wind_force(coef, 76.2, np.array([-10.0, 0.0]), 0.0, np.zeros(3))
    assert tau[0] < 0 and abs(tau[1]) < 1e-6
    assert math.isclose(-tau[0], 0.5 * coef.rho_air * 100 * coef.c_x * coef.A_F, rel_tol=1e-9)
    # wind from starboard (air moving West) pushes to port (negative y)
    tau = wind_force(coef, 76.2, np.array([0.0, -10.0]), 0.0, np.zeros(3))
    assert tau[1] < 0


def test_gnss_lever_arm_and_dropouts():
    g = Gnss(rate=1.0, noise_std=0.0, antenna=np.array([10.0, 0.0, -5.0]),
             dropout_windows=[(5.0, 8.0)])
    rng = np.random.default_rng(0)
    p = g.measure(np.array([0.0, 0.0, math.pi / 2]), rng)
    assert np.allclose(p, [0.0, 10.0], atol=1e-12)   # antenna 10 m ahead, heading East
    due = [g.available(t) for t in np.arange(0.0, 10.0, 0.1)]
    times = np.arange(0.0, 10.0, 0.1)[due]
    assert np.allclose(times, [0, 1, 2, 3, 4, 8, 9], atol=1e-9)


@pytest.mark.parametrize('rate, period',
                         [(2.0, 0.3), (2.0, 0.15), (2.0, 0.27), (5.0, 0.1), (1.0, 0.35)])
def test_gnss_rate_does_not_depend_on_the_sampling(rate, period):
    # Issue 17: scheduling from the sample time (t + 1/rate) gave 1.67 Hz at 0.3 s.
    g = Gnss(rate=rate)
    ts = np.arange(0.0, 600.0, period)
    n = sum(g.available(float(t)) for t in ts)
    assert n / 600.0 == pytest.approx(rate, abs=1.0 / 600.0), n
    # and never two fixes inside one grid interval
    g = Gnss(rate=rate)
    got = ts[[g.available(float(t)) for t in ts]]
    assert np.all(np.diff(np.floor(got * rate + 1e-9)) >= 1)


def test_plant_is_reproducible_from_seed():
    v = load_vessel()

    def run(seed):
        p = Plant(v, EnvironmentSettings(), 0.05, seed)
        out = []
        for _ in range(200):
            p.step()
            out.append(np.concatenate((p.x, p.measure().eta_w)))
        return np.array(out)
    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_config_errors_name_file_and_key(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('main: {L: -3}\n')
    with pytest.raises(ConfigError) as e:
        Section(load_yaml(bad), bad).sub('main').number('L', positive=True)
    assert 'bad.yaml' in str(e.value) and 'main.L' in str(e.value)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('a: [1, 2\n')
    with pytest.raises(ConfigError, match='broken.yaml'):
        load_yaml(broken)
    vessel = tmp_path / 'v.yaml'
    vessel.write_text(open(load_vessel.__globals__['resolve']('vessels', 'supply_vessel'))
                      .read().replace('max_thrust: 300000.0      # N (osv.m)',
                                      'max_thrust: -1'))
    with pytest.raises(ConfigError) as e:
        load_vessel(str(vessel))
    assert 'thrusters[0].max_thrust' in str(e.value) and 'v.yaml' in str(e.value)
    with pytest.raises(ConfigError, match='known vessels: .*supply_vessel'):
        load_vessel('no_such_ship')
