"""Every hand-optimised path against its matrix-form reference (issue 23, item 4).

The plant's right-hand side and RK4 on Python floats, the thrusters' tau and dynamics summed
actuator by actuator, the WF motion step, the reference model's per-DOF RK4 and the
allocation's bookkeeping (previous-thrust projection, rate rows, in-place stacking, weighted
residual) were rewritten for speed. Each is compared here with the short numpy reference next
to it (the book's equations, ``*_reference``) over a few thousand random states, inputs, gains
and limits, to round-off: relative to the scale of the quantity, 1e-12 (a handful of roundings
of O(1) terms), or equal where both take the same operations.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from marine_gnc.allocation.thrust_allocation import ThrustAllocator
from marine_gnc.control.dp.pid import PIDLaw
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.environment.waves import WaveMotion
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.models.thrusters import ThrusterDynamics
from marine_gnc.models.vessel import load_vessel, rk4

V = load_vessel('supply_vessel')
N_CASES = 3000
REL = 1e-12


def _rel(a, b, scale) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / scale, initial=0.0))


def test_vessel_rhs_and_rk4_equal_the_matrix_form():
    rng = np.random.default_rng(1)
    worst_f = worst_x = 0.0
    for _ in range(N_CASES):
        x = np.concatenate((rng.normal(0, 50, 2), rng.uniform(-4, 4, 1),
                            rng.normal(0, 2, 2), rng.normal(0, 0.05, 1)))
        tau = rng.normal(0, [3e5, 3e5, 3e7])
        v_c = rng.normal(0, 1.0, 2)
        dt = float(rng.choice([0.01, 0.05, 0.1]))
        f, f_ref = V.derivatives(x, tau, v_c), V.derivatives_reference(x, tau, v_c)
        scale = np.maximum(np.abs(f_ref), np.abs(f_ref).max() * 1e-3)
        worst_f = max(worst_f, _rel(f, f_ref, scale))
        xs = V.step(x, tau, v_c, dt)
        x_ref = rk4(lambda s: V.derivatives_reference(s, tau, v_c), x, dt)
        worst_x = max(worst_x, _rel(xs, x_ref, np.maximum(np.abs(x_ref), 1.0)))
    print(f'\nvessel: derivatives {worst_f:.2g}, RK4 step {worst_x:.2g} relative')
    assert worst_f <= 1e-9 and worst_x <= REL


def _random_thrusts(rng, lay):
    thrust = np.array([rng.uniform(t.min_thrust, t.max_thrust) for t in lay.thrusters])
    angle = rng.uniform(-math.pi, math.pi, lay.n) * np.array(
        [t.kind == 'azimuth' for t in lay.thrusters])
    return thrust, angle


def test_thruster_tau_and_dynamics_equal_the_array_form():
    rng = np.random.default_rng(2)
    lay = V.layout
    cap = np.array([sum(t.max_thrust for t in lay.thrusters)] * 2 + [1e8])
    worst_tau = worst_T = worst_a = 0.0
    for _ in range(N_CASES):
        thrust, angle = _random_thrusts(rng, lay)
        worst_tau = max(worst_tau, _rel(lay.tau(thrust, angle),
                                        lay.tau_reference(thrust, angle), cap))
        fast = ThrusterDynamics(lay)
        fast.thrust, fast.angle = _random_thrusts(rng, lay)
        fast.failed = rng.random(lay.n) < 0.15
        ref = copy.deepcopy(fast)
        cmd = rng.uniform(-1.5, 1.5, lay.n) * np.array([t.max_thrust for t in lay.thrusters])
        angle_cmd = rng.uniform(-4.0, 4.0, lay.n)
        dt = float(rng.choice([0.05, 0.1, 0.5, 3.0]))
        fast.step(cmd, angle_cmd, dt)
        ref.step_reference(cmd, angle_cmd, dt)
        worst_T = max(worst_T, _rel(fast.thrust, ref.thrust, cap[0]))
        worst_a = max(worst_a, _rel(fast.angle, ref.angle, math.pi))
    print(f'\nthrusters: tau {worst_tau:.2g}, thrust {worst_T:.2g}, angle {worst_a:.2g}')
    assert worst_tau <= REL and worst_T <= REL and worst_a <= REL


def test_wave_motion_step_equals_the_matrix_form():
    rng = np.random.default_rng(3)
    worst = 0.0
    for k in range(300):
        w = WaveMotion(float(rng.uniform(0.5, 8)), float(rng.uniform(5, 15)),
                       float(rng.uniform(0.05, 0.3)), tuple(rng.uniform(0.05, 0.5, 3)),
                       float(rng.choice([0.05, 0.1])))
        w.x = rng.normal(0, 1, (3, 2))
        ref = copy.deepcopy(w)
        a, b = np.random.default_rng(k), np.random.default_rng(k)
        for _ in range(10):
            w.step_floats(a)
            ref.step_reference(b)
        worst = max(worst, _rel(w.x, ref.x, np.abs(ref.x).max()))
    print(f'\nwave motion: {worst:.2g} relative after 10 steps')
    assert worst <= REL


def test_saturated_reference_model_equals_the_matrix_form():
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(N_CASES // 3):
        kw = dict(wn=rng.uniform(0.01, 0.5, 3), zeta=rng.uniform(0.5, 1.5, 3),
                  v_max=rng.uniform(0.1, 2.0, 3), a_max=rng.uniform(0.01, 0.5, 3))
        fast = ReferenceModel3(**kw)
        fast.reset(rng.normal(0, 5, 3) * [1, 1, 0.1], rng.normal(0, 0.5, 3))
        fast.set_setpoint(rng.normal(0, 20, 3) * [1, 1, 0.05])
        if rng.random() < 0.3:
            fast.restart(fast.output()[0])           # the straight-line limits
        ref = copy.deepcopy(fast)
        for _ in range(20):
            dt = float(rng.choice([0.05, 0.1, 0.2]))
            got, want = fast.update(dt=dt), ref.update_reference(dt)
            for g, r in zip(got, want):
                worst = max(worst, _rel(g, r, np.maximum(np.abs(r), 1.0)))
    print(f'\nreference model: {worst:.2g} relative over 20 steps')
    assert worst <= REL


class _Previous:
    def __init__(self, thrust, angle):
        self.thrust, self.angle = thrust, angle


def test_allocation_bookkeeping_equals_the_array_form():
    rng = np.random.default_rng(5)
    alloc = ThrustAllocator(V.layout)
    lay = V.layout
    worst = worst_res = 0.0
    for _ in range(N_CASES // 3):
        tau = rng.normal(0, 1, 3) * alloc.tau_scale
        failed = rng.random(lay.n) < 0.2
        prev = _Previous(*_random_thrusts(rng, lay)) if rng.random() < 0.8 else None
        prev_b = None if prev is None else _Previous(prev.thrust * 1.3, prev.angle)
        dt = float(rng.choice([0.05, 0.1, 0.5]))
        fast = alloc.build_qp(tau, prev_b, dt, failed)[0]
        ref = alloc.build_qp_reference(tau, prev_b, dt, failed)
        for name in ('h', 'A_eq', 'b_eq', 'A_in', 'b_in', 'lb', 'ub'):
            a, b = getattr(fast, name), getattr(ref, name)
            assert a.shape == b.shape, name
            worst = max(worst, _rel(a, b, max(np.abs(b).max(initial=0.0), 1.0)))
        np.testing.assert_array_equal(fast.A_stack, np.vstack((fast.A_eq, fast.A_in)))
        r = rng.normal(0, 1, 3) * alloc.tau_scale
        worst_res = max(worst_res, abs(alloc.weighted_residual(r)
                                       - alloc.weighted_residual_reference(r)))
    print(f'\nallocation set-up: {worst:.2g}, weighted residual {worst_res:.2g}')
    assert worst <= REL and worst_res <= 1e-14


def test_pid_law_is_the_matrix_form_of_its_docstring():
    """The law (13.451) with integral action written out again here, for random states,
    setpoints, pole-placement gains and dt (the shipped law is on floats since issue 29;
    its branches against PIDLaw._law_reference are in test_fast_paths_control.py)."""
    rng = np.random.default_rng(6)
    worst, n = 0.0, 0
    for _ in range(1000):
        try:
            c = PIDLaw(V.M, V.D, wn=rng.uniform(0.02, 0.2, 3), zeta=rng.uniform(0.6, 1.5, 3),
                       ki_ratio=float(rng.uniform(0.0, 0.3)))
        except ValueError:          # an unstable random design is refused: not a law
            continue
        n += 1
        c.z = rng.normal(0, 1, 3)
        eta, nu = rng.normal(0, [5, 5, 1]), rng.normal(0, [0.5, 0.5, 0.01])
        eta_d, dd, ddd = rng.normal(0, [5, 5, 1]), rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3)
        bias = rng.normal(0, 1e4, 3)
        R = Rz(eta[2])
        e = eta - eta_d
        e[2] = ssa(e[2])
        want = (-R.T @ (c.Kp @ e + c.Ki @ c.z) - c.Kd @ (nu - R.T @ dd)
                + V.M @ (R.T @ ddd) + V.D @ (R.T @ dd) - R.T @ bias)
        got = c.update(eta, nu, eta_d, dd, ddd, dt=float(rng.uniform(0.01, 0.5)), bias=bias)
        worst = max(worst, _rel(got, want, np.maximum(np.abs(want), 1e3)))
    print(f'\npid: {n} designs, {worst:.2g} relative')
    assert n >= 500 and worst <= REL
