"""Rudder-roll damping and fin stabilization (Section 13.1.5) against the book, on the linear
model (13.134) and on the nonlinear Son & Nomoto container ship; seakeeping metrics.

The acceptance figures are printed (``pytest -s``) as well as asserted.
"""

import math

import control
import numpy as np
import pytest
from scipy.integrate import quad

from marine_gnc.control import rrd
from marine_gnc.control.lq import lqtracker
from marine_gnc.environment.wave_loads import (
    WaveRollMoment, encounter_frequency, jonswap, modified_pm, roll_restoring)
from marine_gnc.models.container import linear_d13_model
from marine_gnc.models.craft import load_craft
from marine_gnc.models.linearize import rrd_form
from marine_gnc.sim import rrd as rsim
from marine_gnc.metrics import seakeeping as sk

U0 = 7.3
Q_EX = np.diag([10000.0, 1000.0, 10.0, 1.0])
R_EX = 5.0
# Example 13.3 as printed (with the two corrections: R = 5, first eigenvalue -0.016)
G1_BOOK = np.array([0.1631, -16.1193, -6.7655, -1.1644, -0.4472])
G2_BOOK = np.array([0.0, 0.0, 0.0, 0.4472])
E_BOOK = np.array([-0.0161, -0.0260, -0.1310, -0.1001 + 0.1650j, -0.1001 - 0.1650j])
# (13.134) as printed (4 decimals)
A_PRINTED = np.array([[-0.0406, -1.9614, 0.2137, 0.1336, 0],
                      [0.0011, -0.1326, -0.1246, -0.0331, 0],
                      [-0.0010, 0.0147, -0.1163, -0.0006, 0],
                      [0, 1, 0, 0, 0], [0, 0, 1, 0, 0]], dtype=float)
B_PRINTED = np.array([[-0.0600], [0.0035], [0.0026], [0], [0]])
C = np.hstack((np.zeros((4, 1)), np.eye(4)))

# Course keeping in waves: JONSWAP Hs 2 m, Tp 8 s, long-crested, travelling to 30 deg off the
# bow (a quartering following sea, encounter frequencies near the roll resonance).
HS, TP, BETA, SEED = 2.0, 8.0, math.radians(30.0), 3
T_END, DT, T_SKIP = 1000.0, 0.2, 200.0
DELTA_MAX = math.radians(20.0)
KI = 0.002


@pytest.fixture(scope='module')
def ship():
    return load_craft('container_ship')


@pytest.fixture(scope='module')
def waves(ship):
    P = ship.p
    return WaveRollMoment(HS, TP, BETA, roll_restoring(P['rho'], P['nabla'], P['GM']),
                          spectrum='jonswap', seed=SEED, beam=P['B'])


def _sort(E):
    return np.array(sorted(np.asarray(E, complex), key=lambda z: (round(z.real, 6), z.imag)))


# --------------------------------------------------------------------------- acceptance 1
def test_example_13_3_gains_from_the_project_linear_model(ship):
    A, B = linear_d13_model(ship, U0)              # (13.134) at full precision
    assert np.abs(A - A_PRINTED).max() <= 0.5e-4 + 1e-12   # (13.134) is it rounded
    assert np.abs(B - B_PRINTED).max() <= 0.5e-4 + 1e-12
    G1, G2, _ = lqtracker(A, B, C, Q_EX, R_EX)
    np.testing.assert_array_equal(np.round(G1[0], 4), G1_BOOK)
    np.testing.assert_array_equal(np.round(G2[0], 4) + 0.0, G2_BOOK)
    assert G2[0, 3] == pytest.approx(math.sqrt(Q_EX[3, 3] / R_EX), rel=1e-9)
    assert G1[0, 4] == pytest.approx(-G2[0, 3], rel=1e-9)     # g15 = -g24
    E = np.linalg.eigvals(A + B @ G1)
    np.testing.assert_allclose(_sort(E), _sort(E_BOOK), atol=6e-5)
    # Table 13.1's damping and frequency columns
    w_roll, z_roll = rrd.roll_mode(E)
    assert (round(w_roll, 3), round(z_roll, 2)) == (0.193, 0.52)
    w_open, z_open = rrd.roll_mode(np.linalg.eigvals(A))
    assert (round(w_open, 3), round(z_open, 2)) == (0.197, 0.36)
    # python-control as an independent oracle of the regulator part
    K, _, _ = control.lqr(A, B, C.T @ Q_EX @ C, R_EX)
    np.testing.assert_allclose(-np.asarray(K), G1, rtol=1e-7, atol=1e-10)
    # the module's design gives the same, and the (13.126) gains
    d = rrd.lq_rrd(A, B, np.diag(Q_EX), R_EX)
    np.testing.assert_allclose(d.G1, G1, rtol=1e-12)
    g = d.gains
    assert (g.Kv, g.Kp, g.Kd, g.Kr1, g.Kr2) == pytest.approx(
        (-0.1631, 0.4472, 6.7655, 16.1193, 1.1644), abs=6e-5)
    print(f'\nG1 = {np.round(G1[0], 4)}, G2 = {np.round(G2[0], 4) + 0.0}, '
          f'E = {np.round(_sort(E), 4)}')


def test_printed_13_134_reproduces_g1_only_roughly():
    G1, _, _ = lqtracker(A_PRINTED, B_PRINTED, C, Q_EX, R_EX)
    rel = np.abs(G1[0] - G1_BOOK) / np.abs(G1_BOOK)
    assert rel[:4].max() > 0.02              # the rounded A misses the digits
    assert rel.max() < 0.05                  # but stays within a few per cent


def test_book_misprint_R_half_does_not_give_the_printed_g24(ship):
    A, B = linear_d13_model(ship, U0)
    _, G2, _ = lqtracker(A, B, C, Q_EX, 0.5)
    assert G2[0, 3] == pytest.approx(math.sqrt(10.0 / 5.0 * 1.0), rel=1e-9)  # 1.4142
    assert abs(G2[0, 3] - 0.4472) > 0.9


def test_jacobian_linearization_differs_from_13_134(ship):
    """The nonlinear model's own linearization is *not* (13.134): roll is far less damped.

    (13.134) is MSS exRRD2.m's linear model with the first rows of M' and N' in the column
    order [v, r, p] for the state [v, p, r]; ordered consistently it agrees with the Jacobian.
    """
    Aj, Bj = rrd_form(ship, U0)
    Ac, Bc = linear_d13_model(ship, U0, book=False)
    Ab, _ = linear_d13_model(ship, U0, book=True)
    wj, zj = rrd.roll_mode(np.linalg.eigvals(Aj))
    wc, zc = rrd.roll_mode(np.linalg.eigvals(Ac))
    wb, zb = rrd.roll_mode(np.linalg.eigvals(Ab))
    assert zj < 0.06 and zc < 0.06 and zb == pytest.approx(0.36, abs=0.005)
    assert wj == pytest.approx(wc, rel=0.05)
    assert abs(Aj[0, 2] - Ac[0, 2]) < 0.05 * abs(Ac[0, 2])     # v_dot from r: -2.9
    assert abs(Ab[0, 1] - Ac[0, 2]) < 0.4 * abs(Ac[0, 2])      # (13.134) puts it on p
    dj = rrd.lq_rrd(Aj, Bj)
    print(f'\nJacobian A = {np.round(Aj, 5).tolist()}, B = {np.round(Bj[:, 0], 5).tolist()}'
          f'\nopen-loop roll wn {wj:.3f} zeta {zj:.3f}; LQ G1 = {np.round(dj.G1[0], 4)}')


# --------------------------------------------------------------------------- designs
def test_designs_with_bad_R_or_unstable_loops_are_refused(ship):
    A, B = linear_d13_model(ship, U0)
    for R in (0.0, -5.0):
        with pytest.raises(ValueError, match='positive definite'):
            rrd.lq_rrd(A, B, np.diag(Q_EX), R)
    with pytest.raises(ValueError, match='positive definite'):
        rrd.fin_rudder_lq(A, np.hstack((B, B)), np.diag(Q_EX), [5.0, 0.0])
    with pytest.raises(ValueError, match='positive semi-definite'):
        rrd.lq_rrd(A, B, [1.0, -1.0, 1.0, 1.0], 5.0)
    with pytest.raises(ValueError, match='shape'):
        rrd.lq_rrd(A[:4], B, np.diag(Q_EX), R_EX)
    # the Jacobian's design is stable alone but not behind the book's T_l = 10 s low pass
    Aj, Bj = rrd_form(ship, U0)
    dj = rrd.lq_rrd(Aj, Bj)
    rrd.check_stable(Aj, Bj, dj.G1, 0.0, 20.0, KI)
    with pytest.raises(ValueError, match='unstable'):
        rrd.check_stable(Aj, Bj, dj.G1, 10.0, 20.0, KI)
    # a gain with the wrong sign
    with pytest.raises(ValueError, match='unstable'):
        rrd.check_stable(A, B, -dj.G1)


def test_pole_placement_places_the_roll_and_yaw_poles(ship):
    A, B = linear_d13_model(ship, U0)
    wn, zeta, yaw = 0.25, 0.6, [-0.02, -0.05, -0.15]
    g = rrd.pole_placement_rrd(A, B, wn, zeta, yaw)
    # (13.133) written out
    assert g.Kr1 == pytest.approx((A[1, 1] + 2 * zeta * wn) / B[1, 0])
    assert g.Kr2 == pytest.approx((A[1, 3] + wn ** 2) / B[1, 0])
    # (13.130): roll subsystem poles
    Aphi = np.array([[A[1, 1] - B[1, 0] * g.Kr1, A[1, 3] - B[1, 0] * g.Kr2], [1.0, 0.0]])
    w, z = rrd.roll_mode(np.linalg.eigvals(Aphi))
    assert (w, z) == pytest.approx((wn, zeta), rel=1e-9)
    # (13.131): yaw subsystem poles, checked with python-control's place as the oracle
    Apsi = np.array([[A[0, 0] - B[0, 0] * g.Kv, A[0, 2] - B[0, 0] * g.Kd, -B[0, 0] * g.Kp],
                     [A[2, 0] - B[2, 0] * g.Kv, A[2, 2] - B[2, 0] * g.Kd, -B[2, 0] * g.Kp],
                     [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Apsi).real), np.sort(yaw), rtol=1e-8)
    Ab = np.array([[A[0, 0], A[0, 2], 0.0], [A[2, 0], A[2, 2], 0.0], [0.0, 1.0, 0.0]])
    K = control.place(Ab, np.array([[B[0, 0]], [B[2, 0]], [0.0]]), yaw)
    np.testing.assert_allclose(np.ravel(K), [g.Kv, g.Kd, g.Kp], rtol=1e-6)
    with pytest.raises(ValueError):
        rrd.pole_placement_rrd(A, B, wn, zeta, [-0.1, 0.1, -0.2])


def test_force_design_with_allocation_equals_the_actuator_design():
    """(13.141)-(13.146) on tau with u = K^-1 T_w^+ tau (13.140) equals the LQ on u (13.138)."""
    A = A_PRINTED
    M = np.array([[2.0e7, -1.0e7, 3.0e8], [-1.0e7, 2.0e9, 0.0], [3.0e8, 0.0, 5.0e10]])
    T = np.array([[1.0, 0.0, 1.0], [-4.0, 11.0, 8.0], [-87.0, 0.0, 70.0]])  # rudder, fin, bow
    K = np.array([2.0e6, 2.5e6, 1.0e5])
    Rf = np.array([1e-10, 3e-11, 5e-10])
    fd = rrd.force_lq(A, M, T, K, np.diag(Q_EX), Rf)
    B_tau = np.vstack((np.linalg.inv(M), np.zeros((2, 3))))
    B_u = B_tau @ T @ np.diag(K)
    ud = rrd.fin_rudder_lq(A, B_u, np.diag(Q_EX), Rf, K=K)
    np.testing.assert_allclose(fd.G1_u, ud.G1, rtol=1e-6, atol=1e-9 * np.abs(ud.G1).max())
    np.testing.assert_allclose(_sort(fd.E), _sort(ud.E), rtol=1e-6)
    # the allocation reproduces tau and is the minimum-energy one
    tau = np.array([1e5, 2e6, -3e6])
    u = fd.allocate(tau)
    np.testing.assert_allclose(T @ (K * u), tau, rtol=1e-9)
    f_min = K * u
    f_other = f_min + 1e4 * np.linalg.svd(T)[2][-1]    # + a null-space force
    assert f_min @ (Rf * f_min) < f_other @ (Rf * f_other)
    with pytest.raises(ValueError, match='full row rank'):
        rrd.force_lq(A, M, T[:, :2], K[:2], np.diag(Q_EX), Rf[:2])


def test_controller_equals_the_gains_without_filters_and_switches_roll_bumplessly(ship):
    A, B = linear_d13_model(ship, U0)
    d = rrd.lq_rrd(A, B)
    ctl = rrd.RollDampingController(d.G1, d.G2, 1.0)
    x = np.array([0.1, 0.002, -0.001, 0.01, 0.05])
    psi_d = 0.02
    u = ctl.update(x, psi_d, 0.1)
    y_d = np.array([0, 0, 0, psi_d])
    assert u[0] == pytest.approx((d.G1 @ x + d.G2 @ y_d)[0], rel=1e-12)
    # filters: a constant roll gives no steady roll command through the high pass
    ctl = rrd.RollDampingController(d.G1, d.G2, 1.0, T_l=10.0, T_h=20.0, roll_enabled=False)
    x = np.array([0.0, 0.0, 0.0, 0.02, 0.0])
    u0 = ctl.update(x, 0.0, 0.1)
    ctl.set_roll_enabled(True)
    u1 = ctl.update(x, 0.0, 0.1)
    assert u1[0] == pytest.approx(u0[0], abs=1e-12)       # no kick at switch-on
    for _ in range(3000):
        u = ctl.update(x, 0.0, 0.1)
    assert abs(u[0]) < 1e-6
    # soft start: the roll part fades in over ramp_time; switching off is immediate
    ctl = rrd.RollDampingController(d.G1, d.G2, 1.0, ramp_time=10.0, roll_enabled=False)
    x = np.array([0.0, 0.001, 0.0, 0.0, 0.0])
    assert ctl.update(x, 0.0, 0.1)[0] == 0.0
    ctl.set_roll_enabled(True)
    u_half = [ctl.update(x, 0.0, 0.1)[0] for _ in range(50)][-1]
    assert u_half == pytest.approx(0.5 * (d.G1 @ x)[0], rel=1e-9)
    u_full = [ctl.update(x, 0.0, 0.1)[0] for _ in range(60)][-1]
    assert u_full == pytest.approx((d.G1 @ x)[0], rel=1e-9)
    ctl.set_roll_enabled(False)
    assert ctl.update(x, 0.0, 0.1)[0] == 0.0
    with pytest.raises(ValueError):
        ctl.update(np.array([0, math.nan, 0, 0, 0]), 0.0, 0.1)


def test_closed_loop_matrix_matches_the_discrete_controller(ship):
    """The linear closed loop used to refuse unstable designs is the controller that runs:
    filters (13.122)-(13.127) and the yaw integrator, small motions (no saturation)."""
    from scipy.linalg import expm
    A, B, E = rrd.container_design_model(ship, U0, 'book')
    d = rrd.lq_rrd(A, B)
    T_l, T_h = 10.0, 20.0
    ctl = rrd.RollDampingController(d.G1, d.G2, 1.0, T_l, T_h, KI)
    x0 = np.array([0.01, 0.002, 0.0005, 0.01, 0.005])
    dt, T = 0.05, 200.0
    rec = rsim.simulate_linear(A, B, E, ctl, np.zeros(int(T / dt) + 1), T, dt, x0=x0,
                               u_rate=1e9)
    Acl = rrd.closed_loop_matrix(A, B, d.G1, T_l, T_h, KI)
    # filter states start in steady state, as the controller's: low = course command,
    # high-pass state = roll command, integrator zero
    z0 = np.zeros(Acl.shape[0])
    z0[:5] = x0
    Gc, Gr = rrd._split(d.G1)
    z0[6] = (Gc @ x0)[0]
    z0[7] = (Gr @ x0)[0]
    for t in (50.0, 120.0, 200.0):
        k = int(round(t / dt))
        x_cont = (expm(Acl * t) @ z0)[:5]
        np.testing.assert_allclose(rec.x[k], x_cont, atol=2e-4)   # wrong filters: 1e-2


# --------------------------------------------------------------------------- acceptance 2
def _course_keeping(sim, G1, G2, u_max, T_l, T_h, Ki):
    out = {}
    for on in (False, True):
        ctl = rrd.RollDampingController(G1, G2, u_max, T_l, T_h, Ki, roll_enabled=on)
        out[on] = sim(ctl).window(T_SKIP)
    s_ap, s_rrd, red = sk.roll_reduction_from_series(out[False].p, out[True].p)
    yaw_ap = float(np.degrees(np.std(out[False].psi_err)))
    yaw_rrd = float(np.degrees(np.std(out[True].psi_err)))
    return {'sigma_AP': s_ap, 'sigma_RRD': s_rrd, 'reduction': red, 'yaw_std_AP_deg': yaw_ap,
            'yaw_std_RRD_deg': yaw_rrd, 'yaw_price_deg': yaw_rrd - yaw_ap,
            'rudder_max_deg': float(np.degrees(np.abs(out[True].u[:, 0]).max())),
            'runs': out}


def _report(name, r):
    print(f'\n{name}: sigma_AP = {r["sigma_AP"]:.4f} rad/s, sigma_RRD = {r["sigma_RRD"]:.4f} '
          f'rad/s, roll reduction {r["reduction"]:.1f} %, heading std {r["yaw_std_AP_deg"]:.2f}'
          f' -> {r["yaw_std_RRD_deg"]:.2f} deg (price {r["yaw_price_deg"]:+.2f} deg), '
          f'max rudder {r["rudder_max_deg"]:.1f} deg')


@pytest.fixture(scope='module')
def linear_loads(waves):
    t = np.arange(int(round(T_END / DT)) + 1) * DT
    return waves.linear(t, U0)


def test_course_keeping_in_waves_linear_13_134(ship, linear_loads):
    A, B, E = rrd.container_design_model(ship, U0, 'book')
    d = rrd.lq_rrd(A, B)
    r = _course_keeping(lambda c: rsim.simulate_linear(A, B, E, c, linear_loads, T_END, DT),
                        d.G1, d.G2, DELTA_MAX, 10.0, 20.0, KI)
    _report('linear (13.134), Example 13.3 gains, T_l 10 s, T_h 20 s', r)
    # (13.134)'s roll is already damped (zeta 0.36 -> 0.52): a reduction well below 35 %
    assert 10.0 < r['reduction'] < 100.0 * (1 - 0.36 / 0.52)
    assert r['rudder_max_deg'] <= 20.0 + 1e-9
    # a ten times heavier roll-rate weight: roll zeta 0.87, 30 % and more, at a yaw price
    d = rrd.lq_rrd(A, B, (1e5, 1e3, 10.0, 1.0), R_EX)
    r = _course_keeping(lambda c: rsim.simulate_linear(A, B, E, c, linear_loads, T_END, DT),
                        d.G1, d.G2, DELTA_MAX, 10.0, 20.0, KI)
    _report('linear (13.134), Q = diag(1e5, 1e3, 10, 1), R = 5, T_l 10 s, T_h 20 s', r)
    assert r['reduction'] >= 30.0
    assert r['rudder_max_deg'] <= 20.0 + 1e-9 and r['yaw_std_RRD_deg'] < 2.0


def test_course_keeping_in_waves_linearized_model_reduces_roll_30_percent(ship, linear_loads):
    A, B, E = rrd.container_design_model(ship, U0, 'linearized')
    d = rrd.lq_rrd(A, B)
    r = _course_keeping(lambda c: rsim.simulate_linear(A, B, E, c, linear_loads, T_END, DT),
                        d.G1, d.G2, DELTA_MAX, 0.0, 20.0, KI)
    _report('linear (project linearization), its LQ design, T_h 20 s', r)
    assert r['reduction'] >= 30.0
    assert r['rudder_max_deg'] <= 20.0 + 1e-9


@pytest.mark.slow
def test_course_keeping_in_waves_nonlinear_model_reduces_roll_30_percent(ship, waves, tmp_path):
    A, B, _ = rrd.container_design_model(ship, U0, 'book')
    d = rrd.lq_rrd(A, B)             # Example 13.3's gains on the nonlinear ship
    r = _course_keeping(lambda c: rsim.simulate_craft(ship, c, waves, T_END, U0, DT),
                        d.G1, d.G2, DELTA_MAX, 10.0, 20.0, KI)
    _report('nonlinear ship, Example 13.3 gains, T_l 10 s, T_h 20 s', r)
    assert r['reduction'] >= 30.0
    assert r['yaw_std_RRD_deg'] < 2.0
    runs = r['runs']
    png = sk.plot_roll_damping(
        tmp_path / 'rrd.png', runs[True].t,
        {k: {'phi': v.phi, 'p': v.p, 'psi_err': v.psi_err, 'delta': v.u[:, 0]}
         for k, v in (('RRD off', runs[False]), ('RRD on', runs[True]))})
    assert png.stat().st_size > 10000


@pytest.fixture(scope='module')
def fin_setup(ship):
    A, B, E = rrd.container_design_model(ship, U0, 'linearized')
    fins = rrd.FinPair()
    b_fin = E * fins.moment_coefficient(U0)
    return A, B, E, fins, b_fin


@pytest.mark.slow
def test_fins_and_rudder_reduce_roll_50_percent(ship, waves, linear_loads, fin_setup):
    A, B, E, fins, b_fin = fin_setup
    Bu = np.hstack((B, b_fin[:, None]))
    d = rrd.fin_rudder_lq(A, Bu, np.diag(Q_EX), [R_EX, R_EX])
    u_max = [DELTA_MAX, fins.alpha_max]
    rrd.check_stable(A, Bu, d.G1, 0.0, 20.0, [KI, 0.0])
    rl = _course_keeping(lambda c: rsim.simulate_linear(A, Bu, E, c, linear_loads, T_END, DT),
                         d.G1, d.G2, u_max, 0.0, 20.0, [KI, 0.0])
    _report('fins + rudder, linear (project linearization)', rl)
    rn = _course_keeping(
        lambda c: rsim.simulate_craft(ship, c, waves, T_END, U0, DT, fins=fins),
        d.G1, d.G2, u_max, 0.0, 20.0, [KI, 0.0])
    _report('fins + rudder, nonlinear ship', rn)
    assert rl['reduction'] >= 50.0 and rn['reduction'] >= 50.0
    fin_deg = np.degrees(np.abs(rn['runs'][True].u[:, 1]).max())
    assert fin_deg <= math.degrees(fins.alpha_max) + 1e-9


@pytest.mark.slow
def test_fin_only_stabilizer_with_course_autopilot(ship, waves, fin_setup):
    A, B, E, fins, b_fin = fin_setup
    d = rrd.fin_only_design(A, B, b_fin)
    assert np.all(d.G1[1, [4]] == 0.0)          # fins do not steer
    r = _course_keeping(
        lambda c: rsim.simulate_craft(ship, c, waves, T_END, U0, DT, fins=fins),
        d.G1, d.G2, [DELTA_MAX, fins.alpha_max], 0.0, 0.0, [KI, 0.0])
    _report('fins only (rudder steers), nonlinear ship', r)
    assert r['reduction'] >= 50.0


# --------------------------------------------------------------------------- acceptance 3
@pytest.mark.parametrize('plant', ['linear', 'nonlinear'])
def test_ten_degree_course_change_with_rrd_on(ship, waves, plant):
    A, B, E = rrd.container_design_model(ship, U0, 'book')
    d = rrd.lq_rrd(A, B)
    ctl = rrd.RollDampingController(d.G1, d.G2, DELTA_MAX, 10.0, 20.0, KI, roll_enabled=True)
    step = math.radians(10.0)

    def psi_d(t):
        return step if t >= 100.0 else 0.0

    T = 700.0
    if plant == 'linear':
        rec = rsim.simulate_linear(A, B, E, ctl, np.zeros(int(T / DT) + 1), T, DT, psi_d)
    else:
        rec = rsim.simulate_craft(ship, ctl, waves, T, U0, DT, psi_d)
    err = np.degrees(np.abs(rec.psi_err))
    after = rec.t >= 100.0
    inside = np.flatnonzero(after & (err < 1.0))
    assert inside.size, 'never within 1 deg of psi_d'
    t_reach = rec.t[inside[0]] - 100.0
    final = rec.window(500.0)
    mean_err = float(np.degrees(np.mean(final.psi_err)))
    overshoot = float(np.degrees(np.max(rec.x[after, 4]) - step))
    print(f'\n10 deg course change ({plant}, RRD on): within 1 deg after {t_reach:.0f} s, '
          f'overshoot {overshoot:.2f} deg, mean error over 500-700 s {mean_err:.2f} deg, '
          f'max |error| there {np.degrees(np.abs(final.psi_err)).max():.2f} deg')
    assert abs(mean_err) < 1.0
    assert t_reach < 300.0
    if plant == 'linear':      # calm water: stays within 1 deg
        assert np.degrees(np.abs(final.psi_err)).max() < 1.0


# --------------------------------------------------------------------------- acceptance 4
def test_iso_msi_curves_equal_13_147_at_tabulated_points():
    # (t hours, f Hz, a_z): 0.5 sqrt(2/t) below 0.315 Hz, x 6.8837 f^1.67 above
    table = [(2.0, 0.15, 0.5), (2.0, 0.30, 0.5), (0.5, 0.2, 1.0), (8.0, 0.25, 0.25),
             (2.0, 0.5, 0.5 * 6.8837 * 0.5 ** 1.67), (2.0, 0.63, 0.5 * 6.8837 * 0.63 ** 1.67),
             (0.5, 0.4, 6.8837 * 0.4 ** 1.67), (8.0, 0.6, 0.25 * 6.8837 * 0.6 ** 1.67)]
    for t, f, a in table:
        assert sk.iso_msi(t, 2 * math.pi * f) == pytest.approx(a, rel=1e-12)
    # continuity at 0.315 Hz (6.8837 * 0.315^1.67 = 1.000)
    assert 6.8837 * 0.315 ** 1.67 == pytest.approx(1.0, abs=1e-3)
    a, w = sk.iso_msi_curves(2.0)
    assert w[0] > 2 * math.pi * 0.1 and w[-1] == pytest.approx(2 * math.pi * 0.63)
    with pytest.raises(ValueError):
        sk.iso_msi(2.0, 2 * math.pi * 0.05)
    with pytest.raises(ValueError):
        sk.iso_msi(0.0, 1.0)


def _erf_13_150(x):
    """(13.150) by quadrature: 1/sqrt(2 pi) int_0^x exp(-z^2/2) dz."""
    return quad(lambda z: math.exp(-z * z / 2.0), 0.0, x)[0] / math.sqrt(2.0 * math.pi)


def test_ohanlon_mccauley_msi_equals_13_148_with_the_books_erf():
    for a_z, w_e in [(0.5, 0.5), (1.0, 1.0), (2.0, 0.8), (3.0, 1.5), (0.2, 2.0), (1.5, 0.3)]:
        mu = -0.819 + 2.32 * math.log10(w_e) ** 2
        x = (math.log10(a_z / 9.81) - mu) / 0.4
        # both branches of (13.148) with erf(-x) = -erf(x)
        upper = 100.0 * (0.5 + _erf_13_150(x))
        lower = 100.0 * (0.5 - _erf_13_150(-x))
        assert upper == pytest.approx(lower, abs=1e-9)
        assert sk.hm_msi(a_z, w_e) == pytest.approx(upper, abs=1e-7)
    # a tabulated point: a_z = 1 m/s^2 at w_e = 1 rad/s is about 33 % (not 4 % as with erf.m)
    assert float(sk.hm_msi(1.0, 1.0)) == pytest.approx(33.3, abs=0.05)
    assert sk.erf_book(1.0) == pytest.approx(0.341345, abs=1e-6)
    assert sk.erf_book(1.0) != pytest.approx(math.erf(1.0), abs=0.1)


def test_roll_reduction_and_table_13_2_operability():
    assert sk.roll_reduction(0.0105, 0.0068) == pytest.approx(35.238, abs=1e-3)
    assert sk.operability(roll_rms=math.radians(3.5)) == ['Light manual work',
                                                          'Heavy manual work']
    assert sk.operability(roll_rms=math.radians(1.5)) == [c.work for c in sk.TABLE_13_2]
    assert sk.operability(roll_rms=math.radians(7.0)) == []
    # the strictest criterion decides: roll fine but lateral acceleration 0.06 g
    assert sk.operability(roll_rms=math.radians(1.0), lateral_acc_rms=0.06 * 9.81) == [
        'Light manual work', 'Heavy manual work']
    assert sk.operability(vertical_acc_rms=0.12 * 9.81) == ['Light manual work',
                                                            'Heavy manual work']
    with pytest.raises(ValueError):
        sk.operability()


def test_msi_plot_is_written(tmp_path):
    assert sk.plot_msi(tmp_path / 'msi.png').stat().st_size > 10000


# --------------------------------------------------------------------------- wave loads
def test_wave_spectra_have_the_energy_of_hs():
    w = np.linspace(0.05, 6.0, 20000)
    for S in (modified_pm, jonswap):
        m0 = np.trapezoid(S(w, 3.0, 9.0), w)
        assert m0 == pytest.approx(3.0 ** 2 / 16.0, rel=0.05), S.__name__
    # peak at 2 pi / Tp
    assert w[np.argmax(modified_pm(w, 3.0, 9.0))] == pytest.approx(2 * math.pi / 9.0, rel=0.01)
    assert w[np.argmax(jonswap(w, 3.0, 9.0))] == pytest.approx(2 * math.pi / 9.0, rel=0.02)


def test_wave_roll_moment_along_track_equals_the_linear_version_with_encounter_frequency():
    wv = WaveRollMoment(2.0, 8.0, math.radians(40.0), 6.4e7, seed=1, n=50, beam=25.0)
    psi, U = 0.3, 7.0
    t = np.array([0.0, 13.7, 250.0])
    lin = wv.linear(t, U, psi)
    for tk, kl in zip(t, lin):
        eta = np.array([U * tk * math.cos(psi), U * tk * math.sin(psi), 0, 0, 0, psi])
        tau = wv(tk, eta, np.zeros(6))
        assert tau[3] == pytest.approx(kl, rel=1e-9, abs=1e-6)
        assert np.all(tau[[0, 1, 2, 4, 5]] == 0.0)
    w = np.array([0.5, 1.0])
    np.testing.assert_allclose(encounter_frequency(w, 7.0, math.pi),
                               w + w ** 2 * 7.0 / 9.81)    # head sea: higher
    # the same seed gives the same sea
    wv2 = WaveRollMoment(2.0, 8.0, math.radians(40.0), 6.4e7, seed=1, n=50, beam=25.0)
    np.testing.assert_array_equal(wv2.linear(t, U, psi), lin)
    with pytest.raises(ValueError):
        WaveRollMoment(2.0, 8.0, 0.0, 6.4e7, spectrum='bretschneider')
