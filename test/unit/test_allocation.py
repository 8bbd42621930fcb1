"""Thrust allocation (Acceptance 4): exactness when feasible, limits, failures, scipy oracle.

Constraints are checked here on the physical quantities (thrust magnitude, thrust rate, slew
angle) rather than on the allocator's own rows, and the infeasible-case reference is an
independent scipy.optimize solution (minimum weighted residual first) whose constraints this
file builds itself.
"""

import math
import re

import numpy as np
import pytest
from scipy.optimize import minimize

from marine_gnc.allocation import qp as qpmod
from marine_gnc.allocation.thrust_allocation import (
    ActuatorState, ThrustAllocator, generalized_inverse)
from marine_gnc.core.kinematics import ssa
from marine_gnc.models.thrusters import ThrusterDynamics
from marine_gnc.models.vessel import load_vessel

SIDES = 16
REL = 1e-9          # round-off allowed on limits (relative to the limit)


@pytest.fixture(scope='module')
def layout():
    return load_vessel('supply_vessel').layout


@pytest.fixture(scope='module')
def alloc(layout):
    return ThrustAllocator(layout, polygon_sides=SIDES)


# ------------------------------------------------------------------ helpers (independent)
def check_limits(layout, res, prev=None, dt=None, failed=()):
    """Assert every physical limit on a result (magnitude, rate, slew, failures)."""
    assert np.all(np.isfinite(res.f_ext))
    for i, t in enumerate(layout.thrusters):
        T = res.thrust[i]
        assert abs(T) <= t.max_thrust * (1 + REL), (t.name, T)
        if t.kind == 'azimuth':
            assert T >= 0.0
        if t.name in failed:
            assert T == 0.0 and res.shaft_speed[i] == 0.0, t.name
            continue
        # Shaft speed inverts T = k n|n|.
        assert t.thrust_from_speed(res.shaft_speed[i]) == pytest.approx(T, abs=1e-6)
        if prev is None:
            continue
        T_p, a_p = prev
        dT = t.rate_limit * dt
        assert abs(T - T_p[i]) <= dT * (1 + REL) + 1e-6, (t.name, T, T_p[i], dT)
        if t.kind == 'azimuth':     # also at zero thrust: the angle is commanded too
            assert abs(ssa(res.angle[i] - a_p[i])) <= t.max_angle_rate * dt + 1e-9, t.name
    # The reported thrusts and angles produce the reported tau.
    np.testing.assert_allclose(layout.tau(res.thrust, res.angle), res.tau_achieved,
                               rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(layout.B_ext @ res.f_ext, res.tau_achieved, rtol=1e-12, atol=1e-6)


def random_previous(layout, rng):
    """Per-actuator thrust and angle strictly inside the magnitude limits."""
    T = np.zeros(layout.n)
    a = np.zeros(layout.n)
    for i, t in enumerate(layout.thrusters):
        if t.kind == 'azimuth':
            T[i] = rng.uniform(0.0, t.max_thrust * math.cos(math.pi / SIDES))
            a[i] = rng.uniform(-math.pi, math.pi)
        else:
            T[i] = rng.uniform(-t.max_thrust, t.max_thrust)
    return T, a


def random_feasible(layout, rng, prev=None, dt=None, failed=()):
    """Per-actuator thrust/angle inside the documented constraint set (and so tau = B f)."""
    T = np.zeros(layout.n)
    a = np.zeros(layout.n) if prev is None else prev[1].copy()
    for i, t in enumerate(layout.thrusters):
        if t.name in failed:
            continue
        r_in = t.max_thrust * math.cos(math.pi / SIDES)     # circle inside the polygon
        if prev is None:
            if t.kind == 'azimuth':
                T[i] = rng.uniform(0.0, r_in)
                a[i] = rng.uniform(-math.pi, math.pi)
            else:
                T[i] = rng.uniform(-t.max_thrust, t.max_thrust)
            continue
        T_p, a_p = prev[0][i], prev[1][i]
        d = t.rate_limit * dt
        if t.kind != 'azimuth':
            T[i] = np.clip(T_p + rng.uniform(-d, d), -t.max_thrust, t.max_thrust)
            continue
        delta = t.max_angle_rate * dt
        for _ in range(100):
            th = rng.uniform(-delta, delta)
            c = math.cos(th)
            lo = max(0.0, (T_p - d) / c)
            hi = min((T_p + d) * math.cos(delta) / c, r_in)
            if lo <= hi:
                T[i] = rng.uniform(lo, hi)
                a[i] = a_p + th
                break
        else:
            raise AssertionError('no feasible sample')
    return T, a


def constraint_rows(layout, prev, dt, failed=()):
    """A x <= b and bounds on x = f / max_thrust (per extended column), built from scratch."""
    cols = layout.columns
    n = len(cols)
    A, b = [], []
    lo = -np.ones(n)
    hi = np.ones(n)
    for i, t in enumerate(layout.thrusters):
        js = [j for j, (ii, _) in enumerate(cols) if ii == i]
        if t.name in failed:
            lo[js] = hi[js] = 0.0
            continue
        if t.kind == 'azimuth':
            jx, jy = js
            # Polygon with vertices e^{i 2 pi k / N} on the unit circle: inside = left of
            # every edge (counter-clockwise order).
            v = [(math.cos(2 * math.pi * k / SIDES), math.sin(2 * math.pi * k / SIDES))
                 for k in range(SIDES + 1)]
            for (x1, y1), (x2, y2) in zip(v[:-1], v[1:]):
                row = np.zeros(n)
                # (x2-x1)(y-y1) - (y2-y1)(x-x1) >= 0
                row[jx], row[jy] = (y2 - y1), -(x2 - x1)
                A.append(row)
                b.append((y2 - y1) * x1 - (x2 - x1) * y1)
            if prev is not None:
                T_p, a_p = prev[0][i] / t.max_thrust, prev[1][i]
                delta = t.max_angle_rate * dt
                d = t.rate_limit * dt / t.max_thrust
                for ang, sgn in ((a_p - delta, 1.0), (a_p + delta, -1.0)):
                    row = np.zeros(n)
                    # cross(ray, f) >= 0 for the lower ray, <= 0 for the upper.
                    row[jx], row[jy] = sgn * math.sin(ang), -sgn * math.cos(ang)
                    A.append(row)
                    b.append(0.0)
                row = np.zeros(n)
                row[jx], row[jy] = math.cos(a_p), math.sin(a_p)
                A.append(row)
                b.append((T_p + d) * math.cos(delta))
                A.append(-row)
                b.append(-(T_p - d))
        else:
            j = js[0]
            if prev is not None:
                d = t.rate_limit * dt
                lo[j] = max(-1.0, (prev[0][i] - d) / t.max_thrust)
                hi[j] = min(1.0, (prev[0][i] + d) / t.max_thrust)
    return np.array(A), np.array(b), lo, hi


def reference_residual(layout, alloc, tau, prev=None, dt=None, failed=()):
    """Smallest weighted residual over the constraint set, by SLSQP from several starts."""
    A, b, lo, hi = constraint_rows(layout, prev, dt, failed)
    S = np.array([layout.thrusters[i].max_thrust for i, _ in layout.columns])
    Bn = layout.B_ext * S / alloc.tau_scale[:, None]
    tn = tau / alloc.tau_scale
    w = alloc.dof_weights

    def fun(x):
        r = Bn @ x - tn
        return r @ (w * r), 2.0 * Bn.T @ (w * r)

    starts = [np.clip(np.zeros(len(S)), lo, hi)]
    if prev is not None:
        starts.append(layout.ext_from_thrust_angle(*prev) / S * 0.999)
    best = math.inf
    for x0 in starts:
        res = minimize(fun, x0, jac=True, method='SLSQP', bounds=list(zip(lo, hi)),
                       constraints=[{'type': 'ineq', 'fun': lambda x: b - A @ x,
                                     'jac': lambda x: -A}],
                       options={'ftol': 1e-14, 'maxiter': 1000})
        viol = max(0.0, float(np.max(A @ res.x - b)))
        assert viol < 1e-8, viol
        best = min(best, math.sqrt(max(res.fun, 0.0)))
    return best


def rel_err(alloc, res, tau):
    r = (res.tau_achieved - tau) / alloc.tau_scale
    return np.linalg.norm(r) / np.linalg.norm(tau / alloc.tau_scale)


# ------------------------------------------------------------------ feasible tau
@pytest.mark.parametrize('solver', ['daqp', 'quadprog'])
def test_random_feasible_tau_met_exactly_with_limits(layout, solver):
    alloc = ThrustAllocator(layout, polygon_sides=SIDES, solver=solver)
    rng = np.random.default_rng(2024)
    worst = 0.0
    for k in range(200):
        if k % 4 == 0:
            prev, dt = None, None
        else:
            prev = random_previous(layout, rng)
            dt = float(rng.choice([0.05, 0.1, 0.5, 2.0]))
        T, a = random_feasible(layout, rng, prev, dt)
        tau = layout.tau(T, a)
        res = alloc.allocate(tau, None if prev is None else ActuatorState(*prev), dt)
        check_limits(layout, res, prev, dt)
        worst = max(worst, rel_err(alloc, res, tau))
        assert res.feasible, (k, res.residual_norm)
    assert worst < 1e-6, worst


def test_zero_tau_keeps_azimuth_angles(alloc, layout):
    prev = ActuatorState(np.zeros(layout.n), np.array([0.0, 0.0, 1.2, -2.5]))
    res = alloc.allocate(np.zeros(3), prev, 0.1)
    np.testing.assert_allclose(res.thrust, 0.0, atol=1e-3)
    assert res.angle[2] == pytest.approx(1.2) and res.angle[3] == pytest.approx(-2.5)


# ------------------------------------------------------------------ infeasible tau
def test_infeasible_tau_limits_hold_and_residual_matches_scipy(alloc, layout):
    rng = np.random.default_rng(7)
    for k in range(16):
        direction = rng.normal(size=3)
        # 3x capability, and 1.5x where the thrust cost still shifts the optimum a little.
        scale = 3.0 if k < 12 else 1.5
        tau = scale * alloc.tau_scale * direction / np.linalg.norm(direction)
        if k % 2:
            prev = random_previous(layout, rng)
            dt = 0.1 if k % 4 == 1 else 1.0
        else:
            prev, dt = None, None
        res = alloc.allocate(tau, None if prev is None else ActuatorState(*prev), dt)
        check_limits(layout, res, prev, dt)
        ref = reference_residual(layout, alloc, tau, prev, dt)
        assert not res.feasible and ref > 1e-3
        assert res.residual_norm == pytest.approx(ref, rel=1e-4), (k, res.residual_norm, ref)
        assert res.residual_norm == pytest.approx(alloc.weighted_residual(res.residual))


def test_three_times_capacity_per_dof(alloc, layout):
    """Pure 3x-capability requests: saturated, within limits, residual as scipy's."""
    for dof in range(3):
        tau = np.zeros(3)
        tau[dof] = 3.0 * alloc.tau_scale[dof]
        res = alloc.allocate(tau)
        check_limits(layout, res)
        ref = reference_residual(layout, alloc, tau)
        assert res.residual_norm == pytest.approx(ref, rel=1e-4)
        # Pushing as hard as possible in that DOF: at least the pure capability.
        assert res.tau_achieved[dof] >= alloc.tau_scale[dof] * (1 - 1e-6)


def test_dof_weights_prioritise_yaw(layout):
    tau = np.array([2e6, 2e6, 8e7])
    plain = ThrustAllocator(layout).allocate(tau)
    yaw_first = ThrustAllocator(layout, dof_weights=(1, 1, 100)).allocate(tau)
    assert abs(yaw_first.residual[2]) < abs(plain.residual[2])


# ------------------------------------------------------------------ rate and slew limits
def test_slew_and_rate_limits_bind(alloc, layout):
    """A request opposite to the azimuths' heading can only turn them by w dt per period."""
    prev = ActuatorState(np.array([0.0, 0.0, 3e5, 3e5]), np.array([0.0, 0.0, 0.0, 0.0]))
    dt = 0.1
    res = alloc.allocate(np.array([-8e5, 0.0, 0.0]), prev, dt)
    check_limits(layout, res, (prev.thrust, prev.angle), dt)
    assert not res.feasible
    # Turning from the command back into the plant state, repeated, stays within limits.
    dyn = ThrusterDynamics(layout)
    dyn.thrust[:] = prev.thrust
    for _ in range(20):
        res = alloc.allocate(np.array([-8e5, 0.0, 0.0]), dyn, dt)
        check_limits(layout, res, (dyn.thrust.copy(), dyn.angle.copy()), dt)
        dyn.thrust[:] = res.thrust
        dyn.angle[:] = res.angle


def test_parked_azimuths_turn_to_where_they_are_needed(alloc, layout):
    """Azimuths at zero thrust pointing ahead, asked for thrust astern: they turn at their
    slew rate (the sector alone would leave them parked) and then deliver."""
    dt = 0.1
    tau = np.array([-6e5, 0.0, 0.0])
    prev = ActuatorState(np.zeros(layout.n), np.zeros(layout.n))
    first_met = None
    for k in range(300):
        res = alloc.allocate(tau, prev, dt)
        check_limits(layout, res, (prev.thrust, prev.angle), dt)
        if res.feasible and first_met is None:
            first_met = k
        prev = res
    # 180 deg at 10 deg/s is 18 s; then the thrust ramps at its rate limit.
    assert first_met is not None and 150 < first_met < 300, first_met
    assert abs(ssa(res.angle[2] - math.pi)) < 0.2 and abs(ssa(res.angle[3] - math.pi)) < 0.2
    assert np.all(np.abs(res.residual) <= 1e-6 * alloc.tau_scale)


def test_previous_outside_limits_is_projected(alloc, layout):
    # Full thrust on the circle, at a vertex, a facet middle and between, over a period too
    # short to get back inside by the rate limit alone: the problem must stay solvable.
    for ang in (0.0, math.pi / SIDES, 0.3, -2.0):
        prev = ActuatorState(np.array([4e5, -4e5, 4.2e5, 6.55e5]),
                             np.array([0.0, 0.0, ang, ang]))
        res = alloc.allocate(np.zeros(3), prev, 0.01)
        check_limits(layout, res)
        # Stays close to the projected previous command (the thrust rate binds).
        r_in = math.cos(math.pi / SIDES)
        assert res.thrust[2] >= 4.2e5 * r_in - 84e3 * 0.01 - 1e-6


# ------------------------------------------------------------------ failures
@pytest.mark.parametrize('name', ['bow_tunnel_1', 'bow_tunnel_2', 'azimuth_stbd',
                                  'azimuth_port'])
def test_failed_actuator_zero_and_rest_meet_tau(alloc, layout, name):
    rng = np.random.default_rng(layout.index(name))
    for k in range(20):
        prev = random_previous(layout, rng) if k % 2 else None
        dt = 0.1 if prev is not None else None
        T, a = random_feasible(layout, rng, prev, dt, failed=(name,))
        tau = layout.tau(T, a)
        res = alloc.allocate(tau, None if prev is None else ActuatorState(*prev), dt,
                             failed=[name])
        # The failed actuator drops to zero at once (no rate limit); the others keep theirs.
        if prev is not None:
            prev = (prev[0].copy(), prev[1])
            prev[0][layout.index(name)] = 0.0
        check_limits(layout, res, prev, dt, failed=(name,))
        assert res.failed[layout.index(name)]
        assert rel_err(alloc, res, tau) < 1e-6


def test_failed_mask_forms(alloc):
    m = alloc.failed_mask(['azimuth_port', 0])
    assert m.tolist() == [True, False, False, True]
    assert alloc.failed_mask(np.array([False, True, False, False])).tolist() == \
        [False, True, False, False]
    with pytest.raises(ValueError, match='unknown actuator'):
        alloc.failed_mask(['nope'])
    with pytest.raises(ValueError):
        alloc.failed_mask([7])


def test_all_failed_gives_zero(alloc):
    res = alloc.allocate(np.array([1e5, 0, 0]), failed=np.ones(4, dtype=bool))
    assert np.all(res.thrust == 0.0) and not res.feasible
    np.testing.assert_allclose(res.residual, [-1e5, 0, 0])


# ------------------------------------------------------------------ capability
def test_capability(alloc, layout):
    lo, hi = alloc.capability(pure=False)
    # Polygon vertices lie on the axes (16 sides): full azimuth thrust along x and y.
    assert hi[0] == pytest.approx(420e3 + 655e3, rel=1e-9)
    assert hi[1] == pytest.approx(2 * 300e3 + 420e3 + 655e3, rel=1e-9)
    np.testing.assert_allclose(lo, -hi, rtol=1e-9)
    lo_p, hi_p = alloc.capability()
    assert np.all(hi_p <= hi * (1 + 1e-9)) and np.all(hi_p > 0)
    for dof in range(3):
        tau = np.zeros(3)
        tau[dof] = hi_p[dof] * (1 - 1e-4)
        assert alloc.allocate(tau).feasible
        tau[dof] = hi_p[dof] * 1.01
        assert not alloc.allocate(tau).feasible
    # Losing an actuator shrinks the capability.
    _, hi_f = alloc.capability(failed=['azimuth_port'])
    assert np.all(hi_f < hi_p)


# ------------------------------------------------------------------ generalized inverse
def test_generalized_inverse_closed_form_and_pinv():
    rng = np.random.default_rng(3)
    B = rng.normal(size=(3, 6))
    W = np.diag(rng.uniform(0.5, 3.0, 6))
    Wi = np.linalg.inv(W)
    Bw = generalized_inverse(B, W)
    np.testing.assert_allclose(Bw, Wi @ B.T @ np.linalg.inv(B @ Wi @ B.T), rtol=1e-12)
    np.testing.assert_allclose(B @ Bw, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(generalized_inverse(B), np.linalg.pinv(B), atol=1e-12)
    # Minimum W-norm among all solutions of B f = tau.
    tau = rng.normal(size=3)
    f = Bw @ tau
    N = np.linalg.svd(B)[2][3:].T
    for _ in range(5):
        g = f + N @ rng.normal(size=3)
        assert g @ W @ g > f @ W @ f
    with pytest.raises(ValueError):
        generalized_inverse(np.ones((3, 6)))


@pytest.mark.parametrize('W, why', [
    (np.diag([1.0, 2.0, -0.5, 1.0, 1.0, 1.0]), 'positive definite: smallest eigenvalue -0.5'),
    (np.diag([1.0, 2.0, 0.0, 1.0, 1.0, 1.0]), 'positive definite: smallest eigenvalue 0'),
    (np.eye(6) + np.diag([2.0] * 5, 1) + np.diag([2.0] * 5, -1),   # symmetric, indefinite
     'positive definite: smallest eigenvalue -'),
    (np.eye(6) + np.diag([0.1] * 5, 1), 'symmetric: max |W - W^T| = 0.1'),
])
def test_generalized_inverse_refuses_a_weight_that_is_not_spd(W, why):
    """Issue 17: W must be symmetric positive definite, the reason is in the message."""
    B = np.random.default_rng(4).normal(size=(3, 6))
    with pytest.raises(ValueError, match=re.escape(why)):
        generalized_inverse(B, W)
    # an SPD W that is not diagonal is fine
    S = np.eye(6) + np.diag([0.3] * 5, 1) + np.diag([0.3] * 5, -1)
    Si = np.linalg.inv(S)
    np.testing.assert_allclose(generalized_inverse(B, S),
                               Si @ B.T @ np.linalg.inv(B @ Si @ B.T), rtol=1e-10)


def test_pinv_method_matches_generalized_inverse(alloc, layout):
    tau = np.array([1e5, -2e5, 3e6])
    res = alloc.pinv(tau)
    np.testing.assert_allclose(res.f_ext, generalized_inverse(layout.B_ext, alloc.W) @ tau,
                               rtol=1e-9)
    np.testing.assert_allclose(res.tau_achieved, tau, rtol=1e-9)
    # Unconstrained: a large tau exceeds the limits unless saturated.
    big = 3 * alloc.tau_scale
    assert np.any(np.abs(alloc.pinv(big).thrust) > alloc.max_thrust)
    sat = alloc.pinv(big, saturate=True)
    check_limits(layout, sat)
    res = alloc.pinv(tau, failed=['bow_tunnel_1'])
    assert res.thrust[0] == 0.0
    np.testing.assert_allclose(res.tau_achieved, tau, rtol=1e-9)


# ------------------------------------------------------------------ solvers, bad input
def test_solvers_agree(alloc, layout):
    rng = np.random.default_rng(11)
    for k in range(10):
        prev = ActuatorState(*random_previous(layout, rng))
        tau = rng.uniform(-1, 1, 3) * alloc.tau_scale * (0.5 if k % 2 else 2.0)
        q = alloc.build_qp(tau, prev, 0.1)[0]
        xs = {s: qpmod.solve(q, s) for s in qpmod.SOLVERS}
        j = 0.5 * xs['daqp'] @ xs['daqp']
        assert 0.5 * xs['quadprog'] @ xs['quadprog'] == pytest.approx(j, rel=1e-9)
        assert 0.5 * xs['scipy'] @ xs['scipy'] == pytest.approx(j, rel=1e-5)
        assert q.violation(xs['daqp']) < 1e-9


def test_bad_input(alloc, layout):
    with pytest.raises(ValueError, match='finite'):
        alloc.allocate([np.nan, 0, 0])
    with pytest.raises(ValueError, match='3 values'):
        alloc.allocate([1.0, 2.0])
    prev = ActuatorState(np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match='dt'):
        alloc.allocate([0, 0, 0], prev)
    with pytest.raises(ValueError, match='dt'):
        alloc.allocate([0, 0, 0], prev, 0.0)
    with pytest.raises(ValueError):
        alloc.allocate([0, 0, 0], ActuatorState(np.zeros(3), np.zeros(3)), 0.1)
    with pytest.raises(ValueError):
        alloc.allocate([0, 0, 0], ActuatorState(np.full(4, np.inf), np.zeros(4)), 0.1)
    with pytest.raises(ValueError):
        ThrustAllocator(layout, weights=[1, 1, 1])
    with pytest.raises(ValueError):
        ThrustAllocator(layout, solver='cvx')
    with pytest.raises(ValueError):
        ThrustAllocator(layout, polygon_sides=4)


def test_missing_solver_library_falls_back(layout, monkeypatch):
    real = qpmod.available
    monkeypatch.setattr(qpmod, 'available', lambda s: s != 'daqp' and real(s))
    with pytest.warns(RuntimeWarning, match='daqp'):
        a = ThrustAllocator(layout, solver='daqp')
    assert a.solver == 'quadprog'
    assert a.allocate(np.array([1e5, 0.0, 1e6])).feasible
