"""Per-call cost of the constrained thrust allocation: daqp vs quadprog vs scipy SLSQP.

Run on demand (not a test):  .venv/bin/python bench/bench_allocation.py [--problems N]
[--dp-demo SECONDS]

The same set of QPs (supply vessel, random tau from 10 % to 300 % of capability, with and
without rate limits around a random previous command) is solved by each solver in the same run.
Two figures per solver: the solver call alone on prebuilt QP data, and the whole
ThrustAllocator.allocate() call (set-up, solve, thrust/angle/shaft-speed recovery). Ratios are
against scipy.optimize SLSQP, the general-purpose baseline.

``--dp-demo`` measures the allocation inside the in-process DP loop instead (its caches as
cold as the loop leaves them: a call costs more there than in the passes above):
``scenario_stack(load_scenario('dp_demo'), {'simulator': {'step_size': 0.05}})`` run for
SECONDS simulated, perf_counter wrappers around AllocationLoop.on_tau and
ThrustAllocator.allocate (the idle-azimuth turn calls allocate again inside allocate).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marine_gnc.allocation import qp as qpmod  # noqa: E402
from marine_gnc.allocation.thrust_allocation import ActuatorState, ThrustAllocator  # noqa: E402
from marine_gnc.loops.allocation import AllocationLoop  # noqa: E402
from marine_gnc.models.vessel import load_vessel  # noqa: E402
from marine_gnc.runs.dp_stack import scenario_stack  # noqa: E402
from marine_gnc.runs.scenario import load_scenario  # noqa: E402

DT = 0.1


def cases(alloc: ThrustAllocator, n: int, seed: int = 7):
    """Random (tau, previous) pairs; half with a previous command (rate limits on)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        tau = rng.uniform(-1, 1, 3) * alloc.tau_scale * rng.choice([0.1, 0.5, 1.0, 3.0])
        prev = None
        if k % 2:
            thrust = rng.uniform(alloc._min_thrust, alloc.max_thrust)
            prev = ActuatorState(thrust * 0.9, rng.uniform(-np.pi, np.pi, alloc.n))
        out.append((tau, prev))
    return out


def per_call_us(fn, items) -> float:
    """Mean wall time per item (µs) of one pass over ``items``."""
    t0 = time.perf_counter()
    for it in items:
        fn(it)
    return (time.perf_counter() - t0) / len(items) * 1e6


def in_loop(seconds: float) -> dict:
    """Per-call wall time (µs) and calls per period of on_tau and allocate in dp_demo."""
    acc = {}

    def timed(cls, name):
        fn = getattr(cls, name)
        tally = acc[name] = [0.0, 0]

        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                tally[0] += time.perf_counter() - t0
                tally[1] += 1
        return fn, wrapper

    originals = []
    for cls, name in ((AllocationLoop, 'on_tau'), (ThrustAllocator, 'allocate')):
        fn, wrapper = timed(cls, name)
        originals.append((cls, name, fn))
        setattr(cls, name, wrapper)
    try:
        stack = scenario_stack(load_scenario('dp_demo'), {'simulator': {'step_size': 0.05}})
        stack.run(seconds)
    finally:
        for cls, name, fn in originals:
            setattr(cls, name, fn)
    periods = int(round(seconds / stack.plant.period))
    return {k: (t / n * 1e6, n / periods) for k, (t, n) in acc.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--problems', type=int, default=200)
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--dp-demo', type=float, default=0.0, metavar='SECONDS',
                    help='measure in the DP loop instead (e.g. 600)')
    args = ap.parse_args()
    if args.dp_demo > 0:
        for name, (us, per) in in_loop(args.dp_demo).items():
            print(f'{name:<10}{us:8.1f} µs per call, {per:.3f} calls per period')
        return 0

    layout = load_vessel('supply_vessel').layout
    allocs = {s: ThrustAllocator(layout, solver=s) for s in qpmod.SOLVERS}
    ref = allocs['daqp']
    items = cases(ref, args.problems)
    qps = [ref.build_qp(tau, prev, DT if prev is not None else None)[0] for tau, prev in items]
    p0 = qps[1]
    print(f'supply vessel: {p0.n} variables, {p0.b_eq.size} equalities, '
          f'{p0.b_in.size} inequality rows, {p0.lb.size} bounds (with rate limits); '
          f'{len(qps)} problems, best of {args.repeat} passes')

    # Agreement with daqp on the same QPs (objective, relative), and SLSQP failures.
    x_ref = [qpmod.solve(q, 'daqp') for q in qps]
    agree, fails = {}, {}
    for s in qpmod.SOLVERS:
        worst, nfail = 0.0, 0
        for q, xr in zip(qps, x_ref):
            try:
                x = qpmod.solve(q, s)
            except qpmod.QPError:
                nfail += 1
                continue
            jr = 0.5 * xr @ xr
            worst = max(worst, abs(0.5 * x @ x - jr) / max(jr, 1e-300), q.violation(x))
        agree[s], fails[s] = worst, nfail

    def solver_only(s):
        def run(q):
            try:
                qpmod.solve(q, s)
            except qpmod.QPError:
                pass
        return run

    def full(s):
        a = allocs[s]
        return lambda it: a.allocate(it[0], it[1], DT if it[1] is not None else None)

    # Passes interleave the solvers so that load from other processes hits all of them; the
    # best pass is reported (timeit's rule: slower passes measure interference, not the code).
    best = {s: [float('inf'), float('inf')] for s in qpmod.SOLVERS}
    for _ in range(args.repeat):
        for s in qpmod.SOLVERS:
            best[s][0] = min(best[s][0], per_call_us(solver_only(s), qps))
            best[s][1] = min(best[s][1], per_call_us(full(s), items))
    rows = [(s, best[s][0], best[s][1]) for s in qpmod.SOLVERS]
    base_solve, base_full = rows[-1][1], rows[-1][2]
    print(f'\n{"solver":<10}{"solve µs":>10}{"x faster":>10}{"allocate µs":>13}{"x faster":>10}'
          f'{"max rel. dev.":>15}{"fails":>7}')
    for s, t_s, t_f in rows:
        print(f'{s:<10}{t_s:>10.1f}{base_solve / t_s:>10.1f}{t_f:>13.1f}{base_full / t_f:>10.1f}'
              f'{agree[s]:>15.1e}{fails[s]:>7d}')
    print('\nx faster: scipy SLSQP time / solver time (same run). max rel. dev.: largest relative '
          'objective difference or constraint violation against daqp. fails: SLSQP exits '
          'without a solution (allocate() then falls back to quadprog).')
    return 0


if __name__ == '__main__':
    sys.exit(main())
