"""The allocation's per-call path against its array form (issue 29).

The whitened QP is filled into one buffer per pattern of rate and slew rows (one indexed
assignment), its rows come from ``_azimuth_rows`` already whitened, daqp takes it in its LDP
form (H = I and f = 0 passed as None), and the result's residual and requested tau are formed
in floats. Each is compared here with the array form over random demands, previous commands,
periods and failures: equal, since both take the same floating-point operations.
"""

from __future__ import annotations

import math

import daqp
import numpy as np
import pytest

from marine_gnc.allocation import qp as qpmod
from marine_gnc.allocation.thrust_allocation import ActuatorState, ThrustAllocator
from marine_gnc.loops.allocation import AllocationLoop
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')
N_CASES = 1500


def _cases(alloc: ThrustAllocator, n: int, seed: int):
    """Random (tau, previous, dt, failed): a fifth without previous, failures at 20 %."""
    rng = np.random.default_rng(seed)
    lay = V.layout
    for _ in range(n):
        tau = rng.normal(0, 1, 3) * alloc.tau_scale * rng.choice([0.1, 0.5, 1.0, 2.0])
        failed = rng.random(lay.n) < 0.2
        prev = None
        if rng.random() < 0.8:
            thrust = rng.uniform(alloc._min_thrust, alloc.max_thrust) * 1.1
            prev = ActuatorState(thrust, rng.uniform(-math.pi, math.pi, lay.n))
        yield tau, prev, float(rng.choice([0.05, 0.1, 0.5, 20.0])), failed


def test_stacked_problem_equals_the_array_form():
    """Every field of the per-call problem (views into the one buffer) equals the row-by-row
    reference, also when the templates are reused across patterns."""
    alloc = ThrustAllocator(V.layout)
    for tau, prev, dt, failed in _cases(alloc, N_CASES, 11):
        fast = alloc._build(tau, prev, dt, failed)[0]
        ref = alloc.build_qp_reference(tau, prev, dt, failed)
        for name in ('h', 'A_eq', 'b_eq', 'A_in', 'b_in', 'lb', 'ub'):
            np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), name)
        np.testing.assert_array_equal(fast.A_stack, np.vstack((ref.A_eq, ref.A_in)))
        np.testing.assert_array_equal(fast.bu, np.concatenate((ref.ub, ref.b_eq, ref.b_in)))
        assert fast.n == ref.n and fast.violation(np.zeros(fast.n)) == ref.violation(
            np.zeros(ref.n))


def _daqp_identity(qp):
    """daqp on the problem with its Hessian I and zero cost given (the former call)."""
    nb, m_eq = qp.lb.size, qp.b_eq.size
    sense = np.zeros(qp.bu.size, dtype=np.int32)
    sense[nb:nb + m_eq] = 5
    x, _, flag, _ = daqp.solve(np.eye(qp.n), np.zeros(qp.n), np.ascontiguousarray(qp.A_stack),
                               qp.bu, qp.bl, sense, primal_tol=1e-10)
    return x, flag


def test_daqp_ldp_form_equals_the_identity_hessian():
    """H = I and f = 0 as None (daqp's LDP form): the same point, bit for bit, in phase 1
    and in the phase-2 problem without slack columns."""
    alloc = ThrustAllocator(V.layout)
    for tau, prev, dt, failed in _cases(alloc, N_CASES, 12):
        problem, st = alloc._build(tau, prev, dt, failed)[:2]
        m = st.cols.size
        hard = qpmod.StackedQP(problem.h[:m], st.H_hard, problem.A_stack[:, :m], problem.bu,
                               problem.bl, m, 3)
        for q in (problem, hard):
            x_ref, flag = _daqp_identity(q)
            if flag in (1, 2):
                np.testing.assert_array_equal(qpmod.solve_daqp(q), x_ref)
            else:
                with pytest.raises(qpmod.QPError):
                    qpmod.solve_daqp(q)


def test_result_floats_equal_the_array_form():
    """tau_requested = (tau / tau_scale) tau_scale, tau_achieved = B f_ext and the residual
    as arrays."""
    alloc = ThrustAllocator(V.layout)
    for tau, prev, dt, failed in _cases(alloc, N_CASES // 3, 13):
        res = alloc.allocate(tau, prev, dt, failed)
        np.testing.assert_array_equal(res.tau_requested,
                                      (tau / alloc.tau_scale) * alloc.tau_scale)
        np.testing.assert_array_equal(res.tau_achieved, alloc.B @ res.f_ext)
        np.testing.assert_array_equal(res.residual, res.tau_achieved - res.tau_requested)
        assert res.residual_norm == alloc.weighted_residual_reference(res.residual)


def test_build_qp_returns_its_own_arrays():
    """build_qp's problem does not share the per-call buffers (the caller may keep it)."""
    alloc = ThrustAllocator(V.layout)
    prev = ActuatorState(np.full(V.layout.n, 1e4), np.zeros(V.layout.n))
    q1 = alloc.build_qp(alloc.tau_scale * 0.3, prev, 0.1)[0]
    kept = q1.bu.copy()
    alloc.build_qp(-alloc.tau_scale * 0.2, prev, 0.1)
    np.testing.assert_array_equal(q1.bu, kept)
    assert np.shares_memory(q1.bu, q1.ub)       # its fields are views of its stacked arrays


def test_loop_passes_the_health_mask_without_aliasing_it():
    """The loop hands its health mask to the allocator as it is; the result keeps a copy."""
    loop = AllocationLoop('supply_vessel')
    out = loop.on_tau(np.array([1e4, 2e4, 0.0, 0.0, 0.0, 1e5]), 1.0, 1.0)
    assert out is not None and loop.result.failed is not loop.health_failed
    loop.health_failed[0] = True
    assert not loop.result.failed[0]
    loop.values['failed_actuators'] = [V.layout.names[1]]
    loop.on_tau(np.array([1e4, 2e4, 0.0, 0.0, 0.0, 1e5]), 1.1, 1.1)
    np.testing.assert_array_equal(loop.result.failed, [True, True, False, False])
