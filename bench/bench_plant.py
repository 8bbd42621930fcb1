"""Benchmark: plant step rate against an existing Python vessel simulator (not a test).

    .venv/bin/pip install -r requirements-bench.txt     # MCSimPython
    .venv/bin/python bench/bench_plant.py [--steps 20000]

Both sides integrate a 3-DOF (surge, sway, yaw) model of a DP-capable vessel with fixed-step
RK4, in current, with a constant tau:

- baseline (measured in the same run): MCSimPython's ``GunnerusManeuvering3DoF`` (R/V
  Gunnerus, NTNU's MC-Lab toolbox, ``method='RK4'``): linear plus quadratic damping,
  rigid-body and added-mass Coriolis, current.
- ours: ``VesselModel.step`` of the supply vessel (Example 13.4 with crossflow drag and
  current), and the whole ``sim.vessel.Plant.step`` (thruster dynamics, Gauss-Markov current,
  gusty wind, wave-drift force, wave motion), which is what the simulator node calls.
- the container ship (``craft.rk4`` on the 9-state Son & Nomoto model) when present.

Printed: steps per second and the ratio to the baseline.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import statistics
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from marine_gnc.models.vessel import load_vessel  # noqa: E402
from marine_gnc.sim.vessel import Plant  # noqa: E402


def measure(cands: list, n: int, reps: int) -> dict:
    """Steps per CPU second of each ``(name, step, n_steps)``, interleaved: ``reps`` rounds,
    every candidate once per round (a load change hits all alike); returns name ->
    (min, median) of the per-round CPU time per step, as steps/s (best, median)."""
    per = {name: [] for name, _, _ in cands}
    for _ in range(reps):
        for name, step, k in cands:
            t0 = time.process_time()
            for _ in range(k):
                step()
            per[name].append((time.process_time() - t0) / k)
    return {name: (1.0 / min(v), 1.0 / statistics.median(v)) for name, v in per.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--steps', type=int, default=5000, help='steps per candidate and round')
    ap.add_argument('--reps', type=int, default=7, help='interleaved rounds')
    args = ap.parse_args()
    dt = 0.05
    rows = []
    try:
        from MCSimPython.simulator.gunnerus import GunnerusManeuvering3DoF
    except ImportError:
        print('MCSimPython is not installed: pip install -r requirements-bench.txt')
        return
    rvg = GunnerusManeuvering3DoF(dt, method='RK4')
    tau_rvg = np.array([2e3, 1e3, 5e3])
    rvg.set_nu(np.array([1.0, 0.0, 0.0]))
    base_name = 'MCSimPython GunnerusManeuvering3DoF RK4 (baseline)'
    rows.append((base_name, lambda: rvg.integrate(0.5, np.pi / 4, tau_rvg), args.steps))

    v = load_vessel()
    x = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    tau = np.array([1e5, 5e4, 1e6])
    v_c = np.array([0.35, 0.35, 0.0])
    state = {'x': x}

    def ours():
        state['x'] = v.step(state['x'], tau, v_c, dt)
    rows.append(('marine_gnc VesselModel.step RK4 (supply vessel)', ours, args.steps))

    plant = Plant(v, dt=dt, seed=1)
    plant.thrust_cmd[:] = 5e4
    rows.append(('marine_gnc sim.vessel.Plant.step (+actuators, env)', plant.step,
                 args.steps))

    try:
        from marine_gnc.models.craft import load_craft, rk4
        ship = load_craft('container_ship')
        xs = {'x': ship.initial_state(np.zeros(6), np.array([7.0, 0, 0, 0, 0, 0]))}
        u = np.array([0.05, 7.0])
        z3, z6 = np.zeros(3), np.zeros(6)

        def craft():
            xs['x'] = rk4(ship, xs['x'], u, z3, z6, dt)
        rows.append(('marine_gnc container ship craft.rk4 (9 states)', craft, args.steps))
    except Exception as exc:   # noqa: BLE001 - optional row
        print(f'(container ship row skipped: {exc})')

    res = measure(rows, args.steps, args.reps)
    base = res[base_name][0]
    print(f'plant step rate, dt = {dt} s, CPU time, {args.reps} interleaved rounds of '
          f'{args.steps} steps; numpy {np.__version__}')
    print(f'  {"model":56s} {"steps/s best":>12s} {"median":>8s} {"ratio":>6s}')
    for name, (best, med) in res.items():
        print(f'  {name:56s} {best:12.0f} {med:8.0f} {best / base:6.2f}')


if __name__ == '__main__':
    main()
