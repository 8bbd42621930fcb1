"""The allocation's per-call path, round 2 of issue 29, against the forms it replaces.

``_turn_idle`` reads only the idle azimuths' thrust and angle of the magnitude-limited
allocation; :meth:`ThrustAllocator._free` computes just those, with the steps of
``allocate(tau, failed=mask)`` (the phase-2 solve included). The projection of the previous
command and the turn step clamp with conditionals instead of ``min``/``max``. Each is compared
here with the former form: equal, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.allocation import thrust_allocation as ta
from marine_gnc.allocation.thrust_allocation import ActuatorState, ThrustAllocator
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')
N_CASES = 1500


def _bits(values) -> bytes:
    return np.asarray(values, dtype=float).tobytes()


def test_free_equals_the_full_allocation():
    """_free's thrusts and angles are those of allocate(tau, failed=mask), also where the
    phase-2 solve runs (demands near and beyond the capability) and under failures."""
    alloc = ThrustAllocator(V.layout)
    rng = np.random.default_rng(21)
    phase2 = 0
    for _ in range(N_CASES):
        tau = rng.normal(0, 1, 3) * alloc.tau_scale * rng.choice([0.05, 0.5, 0.9, 1.0, 2.0])
        mask = rng.random(V.layout.n) < 0.2
        st = alloc._structure(mask)
        ref = alloc.allocate(tau, failed=mask)
        thrust, angle = alloc._free(tau, st)
        assert _bits(thrust) == ref.thrust.tobytes()
        assert _bits(angle) == ref.angle.tobytes()
        s = alloc._scale
        tau_f = [t / k * k for t, k in zip(tau.tolist(), s)]
        x = ta.qpmod.solve(alloc._build(tau, None, None, mask)[0])
        phase1 = alloc._point(x, st, tau_f)[2]
        phase2 += ta.PHASE2_REL * alloc._norm(tau_f) < phase1 < ta.PHASE2_ABS
    assert phase2 > 20       # the phase-2 branch is exercised


def test_allocate_with_idle_azimuths_equals_the_full_free_allocation():
    """allocate with previous commands (idle azimuths turned by _turn_idle) equals the same
    allocator whose _free is the full allocate(tau, failed=mask) of before."""
    fast, ref = ThrustAllocator(V.layout), ThrustAllocator(V.layout)

    def full_free(tau, st, alloc=ref):
        mask = np.zeros(alloc.n, dtype=bool)
        mask[st.failed] = True
        res = alloc.allocate(tau, failed=mask)
        return res.thrust.tolist(), res.angle.tolist()

    ref._free = full_free
    rng = np.random.default_rng(22)
    lay = V.layout
    for _ in range(N_CASES):
        tau = rng.normal(0, 1, 3) * fast.tau_scale * rng.choice([0.02, 0.1, 0.5, 1.0, 2.0])
        # idle azimuths half the time: previous thrust zero
        thrust = rng.uniform(fast._min_thrust, fast.max_thrust) * (rng.random(lay.n) < 0.5)
        prev = ActuatorState(thrust, rng.uniform(-math.pi, math.pi, lay.n))
        failed = rng.random(lay.n) < 0.15
        dt = float(rng.choice([0.05, 0.1, 0.5]))
        a, b = fast.allocate(tau, prev, dt, failed), ref.allocate(tau, prev, dt, failed)
        for name in ('f_ext', 'thrust', 'angle', 'shaft_speed', 'tau_requested',
                     'tau_achieved', 'residual', 'failed'):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
        assert (a.residual_norm, a.feasible, a.method, a.solver) == (
            b.residual_norm, b.feasible, b.method, b.solver)


def test_conditional_clamps_equal_min_max():
    """The conditionals of _build and _turn_idle give min/max's floats, NaN and -0.0 too."""
    values = [-2.0, -1.0, -0.5, -0.0, 0.0, 0.5, 1.0, 2.0, math.inf, -math.inf, math.nan]
    for lo, hi in ((-1.0, 1.0), (0.0, 1.0), (-0.0, 0.0), (0.0, 0.0)):
        for x in values:
            got = lo if x < lo else (hi if x > hi else x)
            assert _bits([got]) == _bits([min(max(x, lo), hi)])
    for v in values:
        assert _bits([v if v > -1.0 else -1.0]) == _bits([max(-1.0, v)])
        assert _bits([v if v < 1.0 else 1.0]) == _bits([min(1.0, v)])
        for c in values:
            assert _bits([c if c < v else v]) == _bits([min(v, c)])
