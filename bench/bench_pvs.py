"""Benchmark: the in-process DP loop and the plant against PythonVehicleSimulator (not a test).

    .venv/bin/python bench/bench_pvs.py [--pvs DIR] [--baseline REV] [--reps 7] [--seconds 60]
                                        [--no-fetch]

Candidates, each in its own subprocess (so that two versions of ``marine_gnc`` can be
compared), run round-robin ``--reps`` times (interleaved: a load change hits every candidate
alike) and timed in CPU time (``time.process_time``) per simulated second, each with a
single-threaded BLAS (``ONE_BLAS_THREAD``); the min and the median over the repetitions are
printed, with the numpy version. Each ratio is the median over the rounds of the ratio within
a round (paired: the two runs of a round are seconds apart; ``pvs`` runs between ``full``
and ``loop``), beside the ratio of the minima. On a shared host whose speed drifts by tens of
percent within a minute (seen here: the same run 2.3 to 3.8 ms per simulated second in ten
consecutive runs, load below 1), the minima of two candidates can come from different
phases; the paired ratio cannot.

- ``pvs``: PythonVehicleSimulator's (PVS, Fossen's own Python simulator) supply vessel in
  ``DPcontrol`` mode, its ``mainLoop.simulate`` loop without the logging (the loop appends a
  row to a growing array every step, which is quadratic): ``DPcontrol`` (PID by pole
  placement + pseudo-inverse allocation) every step, ``dynamics`` (3 DOF, Euler) and
  ``attitudeEuler``.
- ``loop``: ours, the control loop *without sensors or observer*, at the same step:
  ``Plant.step`` (RK4, C(nu), cross-flow drag, thruster dynamics, current, wind, waves), and
  at 10 Hz the reference model, the ``pid`` law (fed the true state) and the QP allocation
  with rate limits.
- ``full``: ours, the whole DP loop ``make demo`` runs (``runs.dp_stack``, the dp_demo
  scenario's first ``--seconds``): the plant as above at the step, and at the 10 Hz control
  period the sensors (GNSS, gyrocompass, rate gyro with noise and the WF motion), the
  15-state Kalman filter at the IMU rate (predict and the Joseph-form heading/position
  updates), the reference model, the ``pid`` law on the estimate, the QP allocation and the
  run's trace.
  Only at its own step: ``--dt`` sets the plant's ``step_size``.
- ``plant``: ``Plant.step`` alone.

PVS computes per step only its DP PID, a pseudo-inverse allocation, 3-DOF Euler dynamics and
the Euler kinematics: it has no sensors, observer, reference model or constrained allocation,
so ``loop / pvs`` compares like with like and ``full / pvs`` says what the observer and the
sensors add.
- ``loop@REV``, ``plant@REV``: the same on the code of git revision ``--baseline`` (default
  ``BEFORE_ISSUE_17``, the figure "today" of issue 17), exported with ``git archive`` to a
  scratch folder.

PVS is not a dependency and is not in the repository: give its checkout with ``--pvs``
(the folder holding ``python_vehicle_simulator``, e.g. ``PythonVehicleSimulator/src``) or
``PVS_PATH``; without either the benchmark clones it (``git clone --depth 1``) into the temp
folder and keeps it there; where that is not possible the PVS rows are left out, saying why.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parent.parent
PVS_REPO = 'https://github.com/cybergalactic/PythonVehicleSimulator'
#: the code before issue 17, the "today" of its acceptance figures
BEFORE_ISSUE_17 = 'c15b663'
#: Every candidate runs with a single-threaded BLAS: the loops' matrices are 3 x 3 to 15 x 15,
#: and a BLAS thread pool that a set-up product (the allocator's capability LP, expm) woke
#: keeps spinning into the timed loop for up to a second, which process CPU time counts
#: (measured: 4 ms bursts in the first 60 simulated seconds of a fresh process).
ONE_BLAS_THREAD = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}


def _pvs_loop(seconds: float, dt: float) -> float:
    import numpy as np
    from python_vehicle_simulator.lib.gnc import attitudeEuler
    from python_vehicle_simulator.vehicles.supply import supply
    vehicle = supply('DPcontrol', 5.0, 5.0, 10.0, 0.5, 225.0)
    eta = np.zeros(6)
    nu, u_actual = vehicle.nu, vehicle.u_actual
    n = int(round(seconds / dt))
    t0 = time.process_time()
    for _ in range(n):
        u_control = vehicle.DPcontrol(eta, nu, dt)
        nu, u_actual = vehicle.dynamics(eta, nu, u_actual, u_control, dt)
        eta = attitudeEuler(eta, nu, dt)
    return time.process_time() - t0


def _our_loop(seconds: float, dt: float, plant_only: bool) -> float:
    import math

    import numpy as np
    from marine_gnc.allocation.thrust_allocation import ThrustAllocator
    try:
        from marine_gnc.control.dp.registry import make_law
    except ImportError:     # a --baseline revision from before the control/dp package
        from marine_gnc.control.dp_laws import make_law
    from marine_gnc.control.reference import ReferenceModel3
    from marine_gnc.models.vessel import load_vessel
    from marine_gnc.sim.vessel import Plant
    vessel = load_vessel('supply_vessel')
    plant = Plant(vessel, dt=dt, seed=1)
    ref = ReferenceModel3(wn=0.05, v_max=[1.0, 1.0, math.radians(3.0)],
                          a_max=[0.05, 0.05, math.radians(0.3)])
    law = make_law('pid', vessel)
    alloc = ThrustAllocator(vessel.layout)
    # the setpoint once, as the DP loop gets it (DPControlLoop: ReferenceModel3.update(dt=))
    ref.set_setpoint(np.array([5.0, 5.0, math.radians(10.0)]))
    per = max(1, int(round(0.1 / dt)))
    n = int(round(seconds / dt))
    res = None
    t0 = time.process_time()
    for k in range(n):
        if not plant_only and k % per == 0:
            eta_d, eta_d_dot, eta_d_ddot = ref.update(dt=0.1)
            tau = law.update(plant.eta, plant.nu, eta_d, eta_d_dot, eta_d_ddot, dt=0.1)
            res = alloc.allocate(tau, previous=res, dt=0.1)
            plant.thrust_cmd[:] = res.thrust
            plant.angle_cmd[:] = res.angle
        elif plant_only and k == 0:
            plant.thrust_cmd[:] = 0.3 * np.array([t.max_thrust for t in vessel.layout.thrusters])
        plant.step()
    return time.process_time() - t0


def _full_loop(seconds: float, dt: float) -> float:
    from marine_gnc.runs.dp_stack import scenario_stack
    from marine_gnc.runs.scenario import load_scenario
    stack = scenario_stack(load_scenario('dp_demo'), {'simulator': {'step_size': dt}})
    t0 = time.process_time()
    stack.run(seconds)
    return time.process_time() - t0


def worker(kind: str, seconds: float, dt: float) -> None:
    """Run one candidate once and print its CPU seconds (in a fresh process)."""
    if kind == 'pvs':
        cpu = _pvs_loop(seconds, dt)
    elif kind == 'full':
        cpu = _full_loop(seconds, dt)
    else:
        cpu = _our_loop(seconds, dt, plant_only=(kind == 'plant'))
    print(json.dumps({'cpu': cpu}))


def _export(rev: str) -> Path | None:
    """The package at git revision ``rev`` in a scratch folder (None: not in this clone)."""
    arch = subprocess.run(['git', '-C', str(REPO), 'archive', rev, 'marine_gnc', 'config'],
                          capture_output=True)
    if arch.returncode:
        err = (arch.stderr.decode().strip().splitlines() or [''])[-1]
        print(f'rows @{rev} left out: git archive {rev} failed ({err}); not in this clone?')
        return None
    out = Path(tempfile.mkdtemp(prefix='bench_pvs_'))
    subprocess.run(['tar', '-x', '-C', str(out)], input=arch.stdout, check=True)
    return out


def _pvs(path: str, fetch: bool) -> Path | None:
    """PVS's ``src`` folder: the one given, else a shallow clone in the temp folder (kept
    there for the next run; never in the repository). None: not to be had."""
    if path:
        if not (Path(path) / 'python_vehicle_simulator').is_dir():
            sys.exit(f'--pvs {path}: no python_vehicle_simulator folder there')
        return Path(path)
    dest = Path(tempfile.gettempdir()) / 'bench_pvs_PythonVehicleSimulator'
    if (dest / 'src' / 'python_vehicle_simulator').is_dir():
        return dest / 'src'
    why = 'fetching switched off (--no-fetch)'
    if fetch:
        try:
            r = subprocess.run(['git', 'clone', '--quiet', '--depth', '1', PVS_REPO, str(dest)],
                               capture_output=True, text=True, timeout=300)
            if r.returncode == 0:
                return dest / 'src'
            why = f'git clone failed: {(r.stderr.strip().splitlines() or [""])[-1]}'
        except (OSError, subprocess.TimeoutExpired) as exc:
            why = f'git clone {PVS_REPO}: {exc}'
    print(f'PVS rows left out ({why}); give a checkout of its src/ with --pvs DIR or PVS_PATH')
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--pvs', default=os.environ.get('PVS_PATH', ''),
                    help='folder holding python_vehicle_simulator (PVS src/)')
    ap.add_argument('--baseline', default=BEFORE_ISSUE_17,
                    help='git revision to compare against ("" for none; default: the code '
                         'before issue 17)')
    ap.add_argument('--no-fetch', action='store_true',
                    help='without --pvs, do not clone PVS into the temp folder')
    ap.add_argument('--reps', type=int, default=7)
    ap.add_argument('--seconds', type=float, default=60.0, help='simulated s per run')
    ap.add_argument('--dt', type=float, nargs='+', default=[0.05, 0.02])
    ap.add_argument('--worker', default='', help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker, args.seconds, args.dt[0])
        return
    import numpy
    roots = {'': REPO}
    if args.baseline:
        old = _export(args.baseline)
        if old is not None:
            roots['@' + args.baseline] = old
    cands = []
    for tag, root in roots.items():
        cands += [(f'full{tag}', 'full', root), (f'loop{tag}', 'loop', root),
                  (f'plant{tag}', 'plant', root)]
    pvs = _pvs(args.pvs, not args.no_fetch)
    if pvs is not None:         # between full and loop: next to both in each round
        cands.insert(1, ('pvs', 'pvs', pvs))
    print(f'numpy {numpy.__version__}, python {sys.version.split()[0]}, '
          f'{os.cpu_count()} CPUs; {args.seconds:.0f} s simulated per run, '
          f'{args.reps} interleaved repetitions, CPU time, BLAS single-threaded')
    for dt in args.dt:
        cpu = {name: [] for name, _, _ in cands}
        for _ in range(args.reps):
            for name, kind, root in cands:
                if name not in cpu:
                    continue
                env = dict(os.environ, PYTHONPATH=str(root), **ONE_BLAS_THREAD)
                out = subprocess.run(
                    [sys.executable, str(Path(__file__).resolve()), '--worker', kind,
                     '--seconds', str(args.seconds), '--dt', str(dt)],
                    env=env, capture_output=True, text=True, cwd=str(root))
                if out.returncode:
                    err = (out.stderr.strip().splitlines() or ['?'])[-1]
                    print(f'  {name} left out at step {dt} s: {err}')
                    del cpu[name]
                    continue
                cpu[name].append(json.loads(out.stdout.strip().splitlines()[-1])['cpu'])
        print(f'\nstep {dt} s: CPU ms per simulated second (min / median)')
        per_s = {k: [c / args.seconds * 1e3 for c in v] for k, v in cpu.items()}
        for name, v in per_s.items():
            print(f'  {name:22s} {min(v):8.2f} / {statistics.median(v):8.2f}')
        if 'pvs' in per_s:
            for kind, what in (('loop', 'control loop, no sensors/observer'),
                               ('full', 'the full DP loop of make demo')):
                if kind in per_s:
                    print(f'  {kind} / pvs              {_ratio(per_s[kind], per_s["pvs"])}: '
                          f'{what}')
        for tag in roots:
            if tag:
                for kind in ('plant', 'loop', 'full'):
                    if kind + tag in per_s and kind in per_s:
                        print(f'  {kind} speed-up vs {tag[1:]:9s} '
                              f'{_ratio(per_s[kind + tag], per_s[kind])}')


def _ratio(a: list, b: list) -> str:
    """a / b paired round by round: the median of the rounds' ratios, their range, and the
    ratio of the minima (a candidate left out in a round is left out of every round)."""
    r = sorted(x / y for x, y in zip(a, b))
    return (f'{statistics.median(r):.2f}x (rounds {r[0]:.2f}-{r[-1]:.2f}x; '
            f'min / min {min(a) / min(b):.2f}x)')


if __name__ == '__main__':
    main()
