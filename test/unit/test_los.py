"""LOS guidance, reference model, CyberShip II and the Theorem 13.2 controller (pure numpy).

Closed loops run in-process: craft (RK4 + actuator servos), LOS guidance, reference model
and control law at a fixed step. Run with ``-s`` to see the figures the issue asks for.
"""

from dataclasses import dataclass
import math

import numpy as np
import pytest

from marine_gnc.core.config import load_yaml, resolve
from marine_gnc.control.path_following import LosBackstepping, M_CS2, N_CS2
from marine_gnc.guidance.los import LosGuidance, clean_route, track_errors
from marine_gnc.control.reference import HeadingReference, SpeedReference
from marine_gnc.models.craft import ActuatorServo, load_craft, rk4

SPATH = load_yaml(resolve('scenarios', 'cs2_spath'))


@dataclass
class Run:
    t: np.ndarray
    x: np.ndarray          # craft states
    e: np.ndarray          # cross-track error
    leg: np.ndarray
    psi: np.ndarray
    psi_d: np.ndarray
    alpha2: np.ndarray
    v: np.ndarray
    u: np.ndarray
    reached: list          # (t, user waypoint index) in the order reached
    rudder: np.ndarray


def run_cs2(vessel: str, route, los: dict, t_end: float, v_c=(0.0, 0.0), x0=None, nu0=None,
            u_d: float = 0.1, dt: float = 0.05, T_ref: float = 1.0,
            approach: bool = True) -> Run:
    """CS2 with LOS -> three first-order filters -> los_backstepping -> thrust, rudder."""
    craft = load_craft(vessel)
    x0 = SPATH['initial']['eta'] if x0 is None else x0
    nu0 = SPATH['initial']['nu'] if nu0 is None else nu0
    x = craft.initial_state(np.array([x0[0], x0[1], 0, 0, 0, x0[2]]),
                            np.array([nu0[0], nu0[1], 0, 0, 0, nu0[2]]))
    servo = ActuatorServo(craft.actuators)
    servo.u[0] = craft.trim_thrust(nu0[0])       # propeller running at the initial speed
    g = LosGuidance(**los)
    g.set_route(route, start=x[:2] if approach else None)
    ref = HeadingReference('cascade', T=T_ref)
    ref.reset(x[2])
    ctl = LosBackstepping.for_craft(craft)
    vc = np.array([v_c[0], v_c[1], 0.0])
    n = int(round(t_end / dt))
    logs = np.zeros((n, 10))
    X = np.zeros((n, 6))
    reached = []
    for k in range(n):
        out = g.update(x[:2], dt)
        if out.switched:
            # the target before the switch was reached (the last one when finished)
            reached.append((k * dt, out.target if out.finished else out.target - 1))
        psi_d, r_d, r_d_dot = ref.update(out.chi_d, dt)
        c = ctl.update(x[3:6], x[2], psi_d, r_d, r_d_dot, u_d, 0.0, dt)
        act = servo.step(np.array([c.thrust, c.rudder]), dt)
        logs[k] = (k * dt, out.cross_track, out.leg, x[2], psi_d, c.alpha2, x[4], x[3],
                   act[1], 0.0)
        X[k] = x
        x = rk4(craft, x, act, vc, np.zeros(6), dt)
    t, e, leg, psi, psi_d, a2, v, u, rud, _ = logs.T
    return Run(t, X, e, leg.astype(int), psi, psi_d, a2, v, u, reached, rud)


def spath_los(**over) -> dict:
    s = SPATH['guidance']
    kw = dict(method=s['method'], radius=s['enclosure_radius'], lookahead=s['lookahead'],
              acceptance_radius=s['acceptance_radius'], switching=s['switching'])
    kw.update(over)
    return kw


# ============================================================================ route checks
def test_route_validation_refuses_or_cleans_with_reasons():
    with pytest.raises(ValueError, match='empty'):
        clean_route([])
    with pytest.raises(ValueError, match='two distinct'):
        clean_route([[1.0, 2.0]])
    with pytest.raises(ValueError, match=r'waypoint\(s\) \[1\]'):
        clean_route([[0.0, 0.0], [np.nan, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match='shape'):
        clean_route([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match='two distinct'):
        clean_route([[1.0, 1.0], [1.0, 1.0]])
    pts, notes = clean_route([[0.0, 0.0], [5.0, 0.0], [5.0, 0.0], [5.0, 5.0]])
    assert pts.tolist() == [[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]]
    assert notes == ['waypoint 2 repeats the previous one: dropped']
    # a single waypoint is a route when the craft position starts it
    pts, _ = clean_route([[10.0, 0.0]], start=[0.0, 0.0])
    assert pts.tolist() == [[0.0, 0.0], [10.0, 0.0]]
    for bad in ({'lookahead': 0.0}, {'acceptance_radius': -1.0}, {'radius': float('nan')},
                {'method': 'magic'}, {'switching': 'never'}, {'sigma': -0.1}):
        with pytest.raises(ValueError):
            LosGuidance(**bad)


def test_route_replacement_is_atomic_and_bad_route_keeps_the_old_one():
    g = LosGuidance(lookahead=10.0, acceptance_radius=5.0)
    g.set_route([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    g.update([95.5, 0.0])               # inside the circle of waypoint 1: leg 1 active
    assert g.leg == 1
    old = g.route
    with pytest.raises(ValueError):
        g.set_route([[0.0, 0.0], [float('inf'), 0.0]])
    assert g.route is old and g.leg == 1
    g.set_route([[0.0, 0.0], [0.0, 50.0]])
    assert g.leg == 0 and g.route is not old and not g.finished
    assert g.update([0.0, 10.0]).chi_d == pytest.approx(math.pi / 2)


# ============================================================================ LOS geometry
def test_los_laws_against_the_geometry():
    alpha = math.radians(30.0)
    p0 = np.array([1.0, 2.0])
    p1 = p0 + 100.0 * np.array([math.cos(alpha), math.sin(alpha)])
    # a point 20 m along and 3 m to starboard
    p = p0 + 20.0 * np.array([math.cos(alpha), math.sin(alpha)]) \
        + 3.0 * np.array([-math.sin(alpha), math.cos(alpha)])
    s, e = track_errors(p, p0, alpha)
    assert (s, e) == (pytest.approx(20.0), pytest.approx(3.0))
    g = LosGuidance(method='lookahead', lookahead=6.0, acceptance_radius=1.0)
    g.set_route([p0, p1])
    out = g.update(p)
    assert out.chi_d == pytest.approx(alpha - math.atan(3.0 / 6.0))
    assert out.cross_track == pytest.approx(3.0) and out.remaining == pytest.approx(80.0)
    # enclosure (13.536): intersect the circle |q - p| = R with the path, take the one ahead
    R = 5.0
    g = LosGuidance(method='enclosure', radius=R, acceptance_radius=1.0)
    g.set_route([p0, p1])
    d = p1 - p0
    d /= np.linalg.norm(d)
    # |p0 + t d - p|^2 = R^2, t the larger root
    b = d @ (p0 - p)
    cc = (p0 - p) @ (p0 - p) - R * R
    t = -b + math.sqrt(b * b - cc)
    q = p0 + t * d
    assert g.update(p).chi_d == pytest.approx(math.atan2(q[1] - p[1], q[0] - p[0]))
    # ILOS: with zero integral state it equals lookahead LOS; the state grows with e
    g = LosGuidance(method='ilos', lookahead=6.0, sigma=0.5, acceptance_radius=1.0)
    g.set_route([p0, p1])
    assert g.update(p, dt=1.0).chi_d == pytest.approx(alpha - math.atan(0.5))
    assert g.e_int == pytest.approx(6.0 * 3.0 / (36.0 + 9.0))


def test_switching_by_circle_and_by_along_track():
    route = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]
    # 30 m abeam of waypoint 1: outside the 10 m circle, but past its normal
    circle = LosGuidance(acceptance_radius=10.0, lookahead=20.0, switching='circle')
    along = LosGuidance(acceptance_radius=10.0, lookahead=20.0, switching='along_track')
    both = LosGuidance(acceptance_radius=10.0, lookahead=20.0, switching='both')
    for g in (circle, along, both):
        g.set_route(route)
    assert circle.update([101.0, -30.0]).leg == 0
    assert along.update([101.0, -30.0]).switched and along.leg == 1
    assert both.update([101.0, -30.0]).leg == 1
    # 5 m before the waypoint on the path: inside the circle, not yet past it
    along.set_route(route)
    circle.set_route(route)
    assert along.update([95.0, 0.0]).leg == 0
    out = circle.update([95.0, 0.0])
    assert out.switched and out.leg == 1 and out.target == 2
    # past the last waypoint: finished, the course of the last leg is kept
    out = circle.update([100.0, 95.0])
    assert out.finished and out.leg == 1
    assert circle.update([103.0, 140.0]).chi_d == pytest.approx(math.pi / 2 - math.atan(-0.15))


# ============================================================================ reference model
@pytest.mark.parametrize('form', ['cascade', 'third_order'])
def test_heading_reference_is_smooth_and_consistent(form):
    ref = HeadingReference(form, T=2.0, wn=0.5, zeta=1.0)
    ref.reset(math.radians(170.0))
    dt = 0.01
    out = [ref.update(math.radians(-170.0), dt) for _ in range(4000)]  # 20 deg turn via pi
    psi_d, r_d, r_d_dot = np.array(out).T
    unwrapped = np.unwrap(psi_d)
    assert unwrapped[-1] - unwrapped[0] == pytest.approx(math.radians(20.0), abs=1e-3)
    assert np.all(np.diff(unwrapped) >= -1e-12)              # no overshoot back, short way
    # r_d and r_d_dot are the derivatives of psi_d (central differences)
    assert np.allclose(np.gradient(unwrapped, dt)[5:-5], r_d[5:-5], atol=1e-4)
    assert np.allclose(np.gradient(r_d, dt)[5:-5], r_d_dot[5:-5], atol=2e-3)
    with pytest.raises(ValueError):
        ref.update(float('nan'), dt)
    sp = SpeedReference(T=5.0)
    sp.reset(0.0)
    u_d, u_d_dot = sp.update(1.0, 5.0)
    assert u_d == pytest.approx(1 - math.exp(-1)) and u_d_dot == pytest.approx(math.exp(-1) / 5)


# ============================================================================ CS2 and Theorem 13.2
def test_cybership2_data_and_sway_yaw_property():
    cs2 = load_craft('cybership2')
    assert cs2.M == pytest.approx(np.array([[25.8, 0, 0], [0, 33.8, 1.0948], [0, 1.0948, 2.76]]))
    # trim thrust: d11(U) U / (1 - t), d11 = -X_u - X_|u|u U - X_uuu U^2
    assert cs2.trim_thrust(0.1) == pytest.approx(
        (0.72253 + 1.32742 * 0.1 + 5.86643 * 0.01) * 0.1 / 0.95)
    x = cs2.initial_state(np.zeros(6), np.array([0.1, 0, 0, 0, 0, 0]))
    assert np.allclose(cs2.derivatives(x, np.array([cs2.trim_thrust(0.1), 0.0]), np.zeros(3),
                                       np.zeros(6)), [0.1, 0, 0, 0, 0, 0], atol=1e-15)
    tau = cs2.tau_actuators(np.array([1.0, 0.1]))
    assert tau[0] == pytest.approx(0.95)
    assert tau[2] / tau[1] == pytest.approx(-0.549)          # rudder force acts at x_R
    assert tau[2] > 0.0                                      # positive rudder: starboard turn
    # straight-line stability of the identified hull at 0.1 m/s (linear sway-yaw damping
    # plus Coriolis): det < 0, i.e. directionally unstable -- what makes the S-path at
    # 0.1 m/s hard for a rudder-only craft (see test_spath_identified_hull_report)
    u = 0.1
    D = cs2.D_matrix(np.zeros(3))
    Dl = np.array([[D[1, 1], D[1, 2] + cs2.M[0, 0] * u],
                   [D[2, 1] + (cs2.M[1, 1] - cs2.M[0, 0]) * u, D[2, 2] + cs2.M[1, 2] * u]])
    assert np.linalg.det(Dl) < 0.0
    nom = load_craft('cybership2_nominal')
    assert np.array_equal(nom.M, M_CS2) and np.array_equal(nom.nominal[1], N_CS2)
    # the law's defaults are the book's (Section 13.3.12), as in the scenario file
    law, book = LosBackstepping(), SPATH['controller']
    assert np.array_equal(law.M, book['M']) and np.array_equal(law.N, book['N'])
    assert (law.c, law.k1, law.k2, law.k3) == (book['c'], book['k1'], book['k2'], book['k3'])
    assert (law.Y_delta, law.N_delta, law.t) == pytest.approx(
        (cs2.Y_delta, cs2.N_delta, cs2.t_ded))


def test_backstepping_lyapunov_function_decreases_on_the_nominal_model():
    """(13.554): with plant = controller model and no saturation, V = z1^2/2 + z2'M z2/2
    obeys dV/dt = -c z1^2 - z2'K z2 whatever the reference does (a heading step here)."""
    craft = load_craft('cybership2_nominal')
    ctl = LosBackstepping.for_craft(craft, thrust_limits=(-1e9, 1e9), rudder_limit=1e9)
    K = np.diag([ctl.k1, ctl.k2, ctl.k3])
    ref = HeadingReference('cascade', T=1.0)
    x = np.array([0.0, 0.0, 0.0, 0.08, 0.01, 0.0])
    ref.reset(0.0)
    dt = 0.01
    V, W, z22 = [], [], []
    for k in range(4000):
        psi_d, r_d, r_d_dot = ref.update(0.6 if k * dt > 1.0 else 0.0, dt)
        c = ctl.update(x[3:6], x[2], psi_d, r_d, r_d_dot, 0.1, 0.0, dt)
        V.append(0.5 * c.z1 ** 2 + 0.5 * c.z2 @ M_CS2 @ c.z2)
        W.append(ctl.c * c.z1 ** 2 + c.z2 @ K @ c.z2)
        z22.append(c.z2[1])
        x = rk4(craft, x, np.array([c.thrust, c.rudder]), np.zeros(3), np.zeros(6), dt)
    V, W = np.array(V), np.array(W)
    dV = np.diff(V) / dt
    assert np.all(dV < 0.0)
    # the controller holds its command over a step: agreement to O(dt)
    assert np.max(np.abs(dV + W[:-1])) < 0.01 * W.max()
    assert V[-1] < 1e-8 * V[0]
    assert abs(z22[-1]) < 1e-6                  # alpha_2 - v -> 0 (13.563)
    with pytest.raises(ValueError, match='unstable'):
        LosBackstepping(N=np.array([[2, 0, 0], [0, -7, 0.1], [0, 0.1, 0.5]]))


def _leg_stats(run: Run, settle: float = 30.0) -> list:
    """Per leg: (leg, duration, RMS over the leg, RMS after ``settle`` s on the leg or None)."""
    out = []
    for leg in np.unique(run.leg):
        sel = run.leg == leg
        t = run.t[sel]
        e = run.e[sel]
        late = t >= t[0] + settle
        out.append((int(leg), float(t[-1] - t[0]), float(np.sqrt(np.mean(e ** 2))),
                    float(np.sqrt(np.mean(e[late] ** 2))) if late.any() else None))
    return out


def test_spath_los_backstepping_no_current():
    """Acceptance 1: CS2 S-path of Section 13.3.12 with los_backstepping, no current."""
    s = SPATH
    run = run_cs2(s['vessel'], s['route'], spath_los(), s['duration'],
                  T_ref=s['reference']['T'], u_d=s['speed'])
    order = [w for _, w in run.reached]
    print('\nS-path (nominal hull): waypoints reached (t s, index):',
          [(round(t, 1), w) for t, w in run.reached])
    assert order == list(range(len(s['route'])))
    stats = _leg_stats(run)
    for leg, dur, rms, rms_late in stats:
        print(f'  leg {leg}: {dur:6.1f} s, cross-track RMS {rms:.4f} m, after 30 s: '
              f'{"-" if rms_late is None else f"{rms_late:.5f} m"}')
    converged = [r for r in stats if r[3] is not None]
    # legs long enough to converge: wpt4 -> wpt5 (6.4 m) and the run-out past wpt8
    assert len(converged) >= 2
    assert max(r[3] for r in converged) < 0.05
    steady = run.t > 20.0
    du = np.max(np.abs(run.u[steady] - 0.1))
    print(f'  max |u - u_d| after 20 s: {du:.2e} m/s')
    assert du < 0.005
    d = np.abs(run.alpha2 - run.v)
    print(f'  |alpha_2 - v|: max {d.max():.4f}, at 100 s {d[run.t >= 100][0]:.2e}, '
          f'end {d[-1]:.2e} m/s')
    assert d[-1] < 1e-4 and d[-1] < 1e-2 * d.max()


def test_spath_identified_hull_report():
    """The same loop on the identified (Skjetne et al. 2004) hull: reported, see README."""
    s = SPATH
    run = run_cs2('cybership2', s['route'], spath_los(), 100.0)
    print('\nS-path (identified hull): waypoints reached', [w for _, w in run.reached],
          f'max |e| {np.max(np.abs(run.e)):.2f} m, max |v| {np.max(np.abs(run.v)):.3f} m/s, '
          f'rudder saturated {np.mean(np.abs(run.rudder) > 0.6):.0%} of the time')
    assert np.all(np.isfinite(run.x))
    # the skid: sway speed reaches the surge speed in the turns
    assert np.max(np.abs(run.v)) > 0.1


def test_ilos_removes_the_current_offset():
    """Acceptance 2: 0.02 m/s current across a straight CS2 path: ILOS vs plain LOS."""
    s = SPATH['current_test']
    alpha = math.atan2(s['route'][1][1] - s['route'][0][1], s['route'][1][0] - s['route'][0][0])
    vc = s['current_speed'] * np.array([-math.sin(alpha), math.cos(alpha)])   # across
    res = {}
    for name, kw in (('los', dict(method='lookahead')),
                     ('ilos', dict(method='ilos', sigma=s['ilos_sigma']))):
        los = dict(lookahead=s['lookahead'], acceptance_radius=s['acceptance_radius'], **kw)
        run = run_cs2('cybership2_nominal', s['route'], los, s['duration'], v_c=vc,
                      x0=s['initial']['eta'], nu0=s['initial']['nu'], approach=False,
                      dt=s['dt'])
        win = (run.t >= s['steady_window'][0]) & (run.t <= s['steady_window'][1])
        res[name] = (float(np.mean(run.e[win])), float(np.max(np.abs(run.e[win]))))
        print(f'\n{name}: steady cross-track mean {res[name][0]:+.4f} m, '
              f'max |e| {res[name][1]:.4f} m')
    # plain LOS: offset about Delta tan(beta_c), beta_c = asin(V_c / U)
    expect = s['lookahead'] * math.tan(math.asin(s['current_speed'] / 0.1))
    print(f'plain LOS offset predicted Delta tan(beta_c) = {expect:.3f} m')
    assert abs(res['los'][0]) > 0.1
    assert abs(res['los'][0]) == pytest.approx(expect, rel=0.3)
    assert res['ilos'][1] < 0.02


# ============================================================================ container ship
CONTAINER = load_yaml(resolve('scenarios', 'container_route'))


def run_container(method: str, sigma: float = 0.0):
    """Container ship: LOS/ILOS -> third-order reference -> PID heading autopilot (the
    ``pid`` law on the identified Nomoto model) + speed PI on the shaft."""
    from marine_gnc.control import heading as ap
    s = CONTAINER
    ship = load_craft(s['vessel'])
    U, dt = s['speed'], s['dt']
    a = s['autopilot']
    law = ap.make_heading_law('pid', ap.heading_model(ship, U), math.radians(a['delta_max_deg']),
                              math.radians(a['delta_rate_max_deg']), wn=a['wn'])
    ref = HeadingReference('third_order', wn=s['reference']['wn'])
    g = LosGuidance(method=method, sigma=sigma, lookahead=s['guidance']['lookahead'],
                    acceptance_radius=s['guidance']['acceptance_radius'],
                    switching=s['guidance']['switching'])
    x0 = s['initial']['eta']
    x = ship.initial_state(np.array([x0[0], x0[1], 0, 0, 0, x0[2]]),
                           np.array([U, 0, 0, 0, 0, 0]))
    g.set_route(s['route'], start=x0[:2])
    ref.reset(x0[2])
    servo = ActuatorServo(ship.actuators)
    n0 = ship.trim_shaft_speed(U)
    servo.u[1] = n0
    speed = ap.SpeedPI(n0 / U, kp=a['speed_kp'], ki=a['speed_ki'], n_min=0.0,
                       n_max=ship.actuators[1].max)
    vc = np.array(s['current_ned'] + [0.0])
    rows, reached = [], []
    for k in range(int(s['duration'] / dt)):
        eta, nu = ship.eta(x), ship.nu(x)
        out = g.update(eta[:2], dt)
        if out.switched:
            reached.append((k * dt, out.target if out.finished else out.target - 1))
        if out.finished and out.remaining < -s['run_out']:
            break
        psi_d, r_d, r_d_dot = ref.update(out.chi_d, dt)
        delta = law.update(eta[5], nu[5], psi_d, r_d, r_d_dot, dt, v=nu[1])
        n = speed.update(nu[0], U, dt)
        act = servo.step(np.array([delta, n]), dt)
        rows.append((k * dt, out.cross_track, out.leg, nu[0]))
        x = rk4(ship, x, act, vc, np.zeros(6), dt)
    t, e, leg, u = np.array(rows).T
    return Run(t, None, e, leg.astype(int), None, None, None, None, u, reached, None)


@pytest.mark.slow
def test_container_ship_route_in_current_los_into_pid_autopilot():
    """Acceptance 3: full-scale route in a 0.5 m/s current, LOS and ILOS into ``pid``."""
    s = CONTAINER
    n_wp = len(s['route'])
    settled = {}
    for method, sigma in (('lookahead', 0.0), ('ilos', s['guidance']['ilos_sigma'])):
        run = run_container(method, sigma)
        print(f'\ncontainer ship, {method}: waypoints reached (t s, index)',
              [(round(t), w) for t, w in run.reached])
        assert [w for _, w in run.reached] == list(range(n_wp))
        stats = _leg_stats(run, settle=s['settle'])
        for leg, dur, rms, late in stats:
            print(f'  leg {leg}: {dur:6.0f} s, cross-track RMS {rms:6.1f} m, after '
                  f'{s["settle"]:.0f} s: {"-" if late is None else f"{late:6.1f} m"}')
        assert np.all(np.isfinite(run.e))
        settled[method] = [late for *_, late in stats]
    # leg 0 runs North across the current: plain LOS settles at Delta tan(beta_c)
    Delta, U = s['guidance']['lookahead'], s['speed']
    beta_c = math.asin(np.hypot(*s['current_ned']) / U)
    assert settled['lookahead'][0] == pytest.approx(Delta * math.tan(beta_c), rel=0.15)
    # ILOS removes most of the drift on every leg with a cross current (0, 1, 3)
    for leg in (0, 1, 3):
        assert settled['ilos'][leg] < 0.6 * settled['lookahead'][leg]
    assert max(settled['ilos']) < 0.1 * ship_length()


def ship_length() -> float:
    return float(load_craft(CONTAINER['vessel']).L)
