"""Son & Nomoto container ship (issue 3 plant): model, servo, linearization, Nomoto, plant."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from marine_gnc.core.config import ConfigError, load_yaml, resolve
from marine_gnc.sim.craft import ConstantLoad, CraftPlant
from marine_gnc.models import container as cs
from marine_gnc.models.container import ContainerShip, linear_d13_model
from marine_gnc.models.craft import load_craft
from marine_gnc.models.linearize import linearize, rrd_form, trim
from marine_gnc.models.nomoto import identify, second_order
from marine_gnc.sim.vessel import EnvironmentSettings

RPM = 2.0 * math.pi / 60.0
DEG = math.radians(1.0)

# (13.134), as printed in the book
A_BOOK = np.array([[-0.0406, -1.9614, 0.2137, 0.1336, 0.0],
                   [0.0011, -0.1326, -0.1246, -0.0331, 0.0],
                   [-0.0010, 0.0147, -0.1163, -0.0006, 0.0],
                   [0.0, 1.0, 0.0, 0.0, 0.0],
                   [0.0, 0.0, 1.0, 0.0, 0.0]])
B_BOOK = np.array([-0.0600, 0.0035, 0.0026, 0.0, 0.0])


@pytest.fixture(scope='module')
def ship():
    return load_craft('container_ship')


@pytest.fixture(scope='module')
def op(ship):
    return trim(ship, 7.3)


def test_yaml_gives_the_son_nomoto_ship_and_the_example_13_3_servo(ship):
    assert isinstance(ship, ContainerShip)
    assert ship.L == 175.0
    rudder, prop = ship.actuators
    assert (rudder.name, rudder.field) == ('rudder', 'position')
    assert rudder.max == pytest.approx(math.radians(20.0)) == -rudder.min
    assert rudder.rate_max == pytest.approx(math.radians(20.0))
    assert (prop.name, prop.field) == ('propeller', 'velocity')
    assert prop.max == pytest.approx(160.0 * RPM)
    # the displacement of the prime mass m' equals rho * nabla (a check on the data set)
    m = ship.p['inertia']['m'] * 0.5 * ship.rho * ship.L ** 3
    assert m == pytest.approx(ship.rho * ship.p['nabla'], rel=2e-3)


def test_bad_config_and_bad_input_are_refused(ship, tmp_path):
    data = load_yaml(resolve('vessels', 'container_ship'))
    del data['hydrodynamics']['N']['vvr']
    with pytest.raises(ConfigError, match='hydrodynamics.N.vvr'):
        ContainerShip.from_config(tmp_path / 'x.yaml', data)
    x0, u0 = trim(ship, 7.3)
    with pytest.raises(ValueError, match='finite'):
        ship.derivatives(np.full(9, np.nan), u0)
    with pytest.raises(ValueError, match='shape'):
        ship.derivatives(x0[:5], u0)
    with pytest.raises(ValueError):
        ship.trim_shaft_speed(-1.0)


def test_service_speed_at_70_rpm_and_trim_is_an_equilibrium(ship, op):
    # MSS exRRD2/exRRD3 run the ship at U0 = 7.3 m/s with n = 70 rpm
    assert ship.steady_speed(70.0 * RPM) == pytest.approx(7.33, abs=0.01)
    x0, u0 = op
    assert u0[1] / RPM == pytest.approx(69.72, abs=0.01)
    xd = ship.derivatives(x0, u0, np.zeros(3), np.zeros(6))
    assert np.abs(xd[[cs.IU, cs.IV, cs.IR, cs.IP, cs.INS]]).max() < 1e-12
    assert xd[cs.IN] == pytest.approx(7.3)


def test_turning_circle_at_20_deg_rudder(ship, op):
    """Starboard turn with outward heel and speed loss; a plausible tactical diameter."""
    x0, u0 = op
    p = CraftPlant(ship, x0, dt=0.2, u0=u0)
    p.command([20.0 * DEG, u0[1]])
    pos, psi = [], []
    while p.x[cs.IPSI] < math.pi + 0.1:
        p.step()
        pos.append(p.x[[cs.IN, cs.IE]])
        psi.append(p.x[cs.IPSI])
        assert p.t < 1000.0
    pos, psi = np.array(pos), np.array(psi)
    advance = pos[np.argmax(psi >= math.pi / 2), 0]
    tactical = pos[np.argmax(psi >= math.pi), 1]
    assert 3.5 * ship.L < advance < 4.5 * ship.L          # 705 m = 4.0 L
    assert 5.0 * ship.L < tactical < 6.5 * ship.L         # 1017 m = 5.8 L
    assert p.x[cs.IPHI] < -2.0 * DEG                      # heel outward (to port)
    assert p.x[cs.IU] < 0.75 * 7.3                        # speed loss in the turn


def test_zigzag_10_10_overshoots(ship, op):
    x0, u0 = op
    p = CraftPlant(ship, x0, dt=0.2, u0=u0)
    sign, psi = 1.0, []
    for _ in range(int(500 / p.dt)):
        if sign * p.x[cs.IPSI] > 10.0 * DEG:
            sign = -sign
        p.command([sign * 10.0 * DEG, u0[1]])
        p.step()
        psi.append(p.x[cs.IPSI])
    peak = max(abs(min(psi)), max(psi)) / DEG
    assert 12.0 < peak < 16.0                             # overshoot about 3.8 deg


def test_rudder_servo_never_exceeds_its_limits(ship, op):
    x0, u0 = op
    p = CraftPlant(ship, x0, dt=0.05, u0=u0)
    rng = np.random.default_rng(4)
    prev = p.u_actual[0]
    for k in range(4000):
        if k % 40 == 0:
            cmd = rng.uniform(-40.0, 40.0) * DEG       # beyond the 20 deg limit
        p.command([cmd, rng.uniform(-50.0, 250.0) * RPM])
        p.step()
        d = p.u_actual
        assert abs(d[0]) <= 20.0 * DEG + 1e-12
        assert abs(d[0] - prev) <= 20.0 * DEG * p.dt + 1e-12
        assert 0.0 <= d[1] <= 160.0 * RPM + 1e-9
        prev = d[0]


def test_linearization_is_consistent_and_predicts_a_small_rudder_step(ship, op):
    x0, u0 = op
    A1, B1 = linearize(ship, x0, u0, eps=1e-6)
    A2, B2 = linearize(ship, x0, u0, eps=1e-4)
    assert np.abs(A1 - A2).max() < 1e-5 * np.abs(A1).max()
    assert np.abs(B1 - B2).max() < 1e-5 * np.abs(B1).max()
    # kinematic rows are exact
    assert A1[cs.IE, cs.IPSI] == pytest.approx(7.3, rel=1e-9)
    assert A1[cs.IPHI, cs.IP] == pytest.approx(1.0, rel=1e-9)
    # a 0.5 deg rudder step: linear model and nonlinear plant agree within 3 % over 400 s
    A, B = rrd_form(ship, 7.3)
    F = expm(np.block([[A[:4, :4], B[:4]], [np.zeros((1, 5))]]) * 2.0)
    z = np.zeros(5)
    z[4] = 0.5 * DEG
    p = CraftPlant(ship, x0, dt=0.1, u0=[0.5 * DEG, u0[1]])
    p.command([0.5 * DEG, u0[1]])
    err = 0.0
    for _ in range(200):
        z = F @ z
        for _ in range(20):
            p.step()
        err = max(err, abs(p.x[cs.IR] - z[2]))
    r_ss = identify(ship, 7.3).K * 0.5 * DEG
    assert err < 0.03 * r_ss


def test_book_linear_model_is_13_134_and_differs_from_the_nonlinear_linearization(ship):
    A, B = linear_d13_model(ship, 7.3, book=True)
    assert np.array_equal(np.round(A, 4), A_BOOK)
    assert np.array_equal(np.round(B[:, 0], 4), B_BOOK)
    # with the rows of M', N' ordered consistently, the D13 model is close to the project's
    # own linearization of the nonlinear model; (13.134) is not
    Ac, Bc = linear_d13_model(ship, 7.3, book=False)
    An, Bn = rrd_form(ship, 7.3)
    scale = np.abs(An[:3, :4]).max()
    assert np.abs(Ac[:3, :4] - An[:3, :4]).max() < 0.02 * scale
    assert np.abs(A[:3, :4] - An[:3, :4]).max() > 0.5 * scale
    assert np.abs(Bc - Bn).max() < 0.15 * np.abs(Bn).max()
    # roll: lightly damped in the nonlinear model, zeta = 0.36 in (13.134)
    ev = np.linalg.eigvals(An[:4, :4])
    roll = ev[np.argmax(np.abs(ev.imag))]
    assert abs(roll.real) / abs(roll) < 0.1


def test_nomoto_models_reproduce_the_linear_yaw_rate_step(ship):
    nm = identify(ship, 7.3)
    assert nm.T1 > nm.T2 > 0.0 and nm.K > 0.0
    assert nm.T == pytest.approx(nm.T1 + nm.T2 - nm.T3)
    assert nm.K_prime == pytest.approx(nm.K * 175.0 / 7.3)
    # the identified transfer function has the poles and zero of the reduced model
    K, T1, T2, T3 = second_order(nm.A, nm.b)
    assert (K, T1, T2, T3) == (nm.K, nm.T1, nm.T2, nm.T3)
    A, B = rrd_form(ship, 7.3)
    F = expm(np.block([[A[:4, :4], B[:4]], [np.zeros((1, 5))]]) * 1.0)
    z = np.zeros(5)
    z[4] = DEG
    t = np.arange(0.0, 400.0, 1.0)
    r_lin = []
    for _ in t:
        r_lin.append(z[2])
        z = F @ z
    r_lin = np.array(r_lin)
    r_ss = nm.K * DEG
    r1 = r_ss * (1.0 - np.exp(-t / nm.T))
    r2 = r_ss * (1.0 - (nm.T1 - nm.T3) / (nm.T1 - nm.T2) * np.exp(-t / nm.T1)
                 - (nm.T2 - nm.T3) / (nm.T2 - nm.T1) * np.exp(-t / nm.T2))
    assert np.abs(r2 - r_lin).max() < 0.02 * r_ss        # 1.4 %
    assert np.abs(r1 - r_lin).max() < 0.08 * r_ss        # 6.8 %
    assert r_lin[-1] == pytest.approx(r_ss, rel=0.03)
    # frozen roll would make the sway-yaw model unstable: identify() must not do that
    with pytest.raises(ValueError, match='not stable'):
        second_order(A[np.ix_([0, 2], [0, 2])], B[[0, 2], 0])


def test_tau_ext_is_si_and_a_constant_yaw_moment_turns_the_ship(ship, op):
    x0, u0 = op
    X = 1.0e5
    d0 = ship.derivatives(x0, u0, np.zeros(3), np.zeros(6))
    d1 = ship.derivatives(x0, u0, np.zeros(3), np.array([X, 0, 0, 0, 0, 0.0]))
    m11 = ship.m11 * 0.5 * ship.rho * ship.L ** 3             # (m + m_x) in kg
    assert d1[cs.IU] - d0[cs.IU] == pytest.approx(X / m11, rel=1e-9)
    Nm = 2.0e7
    d2 = ship.derivatives(x0, u0, np.zeros(3), np.array([0, 0, 0, 0, 0, Nm]))
    # r_dot = [M^-1]_33 N / (rho/2 L^5): the prime yaw inertia row of the coupled M
    assert d2[cs.IR] == pytest.approx(ship.M3inv[2, 2] * Nm / (0.5 * ship.rho * ship.L ** 5),
                                      rel=1e-9)
    p = CraftPlant(ship, x0, dt=0.2, u0=u0, disturbances=[ConstantLoad([0, 0, 0, 0, 0, Nm])])
    for _ in range(500):
        p.step()
    assert p.x[cs.IR] > 0.0 and p.x[cs.IPSI] > 5.0 * DEG


def test_current_carries_the_ship(ship, op):
    """A 1 m/s current towards East: water speed stays at trim, ground track drifts East."""
    x0, u0 = op
    env = EnvironmentSettings(current_speed=1.0, current_direction_from=-math.pi / 2,
                              current_speed_std=0.0, current_direction_std=0.0)
    x = x0.copy()                   # over ground = trim water velocity + current
    nu_c, _ = ship.current_body(x0, np.array([0.0, 1.0, 0.0]))
    x[cs.IU] += nu_c[0]
    x[cs.IV] += nu_c[1]
    p = CraftPlant(ship, x, dt=0.2, env=env, u0=u0)
    for _ in range(500):
        p.step()
    assert p.x[cs.IE] == pytest.approx(100.0, rel=1e-6)     # 1 m/s x 100 s
    assert p.x[cs.IN] == pytest.approx(730.0, rel=1e-6)
    assert abs(p.x[cs.IR]) < 1e-12


def test_craft_plant_is_bitwise_repeatable_from_its_seed(ship, op):
    x0, u0 = op
    env = EnvironmentSettings(current_speed=0.5, current_speed_std=0.05,
                              current_direction_std=0.1, current_time_constant=50.0)

    def run(seed):
        p = CraftPlant(ship, x0, dt=0.1, seed=seed, env=env, u0=u0)
        p.command([10.0 * DEG, u0[1]])
        ys = []
        for _ in range(600):
            p.step()
            m = p.measure()
            ys.append(np.r_[m.heading, m.roll_pitch, m.rates, m.accel,
                            m.gnss if m.gnss is not None else [0.0, 0.0]])
        return p.x.copy(), np.array(ys)

    xa, ya = run(7)
    xb, yb = run(7)
    xc, yc = run(8)
    assert np.array_equal(xa, xb) and np.array_equal(ya, yb)
    assert not np.array_equal(ya, yc)
