"""Where the DP loop's time goes, per simulated second (cProfile; not a test).

    .venv/bin/python bench/profile_loop.py [--duration 600] [--only composed|batch]

Profiles the loop of the two in-process ways to run ``dp_demo`` and prints, per part of the
stack, its time in ms per simulated second and its share:

- ``composed``: ``make demo`` (``scenario dp_demo --composed``: the four nodes and the
  recorder in one process, messages handed over in-process, every topic recorded), the
  profiler on for the run only (``nodes.scenario._run_composed``: no start-up, analysis or
  plot);
- ``batch``: the batch runner's loop (``runs.batch``: the four loop objects, no ROS,
  :meth:`marine_gnc.runs.dp_stack.DPStack.run`).

Each function's own time goes to the part its file belongs to (:data:`PARTS`, first match);
that of a built-in (numpy, rclpy's C functions, ``float``), numpy's Python layer or the
standard library goes to the parts of its callers, by the time spent in it for each.
cProfile's clock is the wall clock (``time.thread_time`` costs a system call a reading,
which tripled the figures): run it on a quiet machine, or the time the process waits for a
core shows up wherever it happened to be. Its overhead is per call, so the figures are
about twice the loop's unprofiled cost and parts made of many small calls look dearer;
the shares say where to look, the benchmarks (``bench_composed.py``, ``bench_pvs.py``) say
how fast it is.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import os
from pathlib import Path
import pstats
import re
import sys
import tempfile

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

#: (part, regular expression on the file of a function), first match wins
PARTS = (
    ('recorder (serialize, CDR padding, MCAP)', r'marine_gnc/bags/|/mcap/|rclpy/serialization'),
    ('observer (Kalman filter, its loop)',
     r'marine_gnc/estimation/|loops/observer\.py|/filterpy/|nodes/kalman_observer\.py'),
    ('allocation (QP, its loop)', r'marine_gnc/allocation/|loops/allocation\.py|/daqp|/quadprog'
     r'|nodes/allocation\.py|models/thrusters\.py'),
    ('controller + reference model', r'marine_gnc/control/|loops/dp\.py|nodes/dp_controller\.py'),
    ('plant and sensors', r'marine_gnc/sim/|marine_gnc/models/|marine_gnc/environment/'
     r'|loops/plant\.py|nodes/simulator\.py|nodes/sim_'),
    ('message building and decoding', r'nodes/messages\.py|core/frames\.py|_msgs/msg/'
     r'|builtin_interfaces/|rosgraph_msgs/'),
    ('executor, intra-process hand-over, clock', r'nodes/stack\.py|nodes/stepping\.py|/rclpy/'),
    ('input checks, stamps, book-keeping', r'marine_gnc/nodes/|marine_gnc/loops/'
     r'|marine_gnc/core/'),
    ('in-process runner (trace, timeline)', r'marine_gnc/runs/'),
)


def part_of(filename: str) -> str:
    """The part of :data:`PARTS` a function's file belongs to ('other' if none)."""
    for name, pattern in PARTS:
        if re.search(pattern, filename):
            return name
    return 'other'


#: files whose functions are counted where they are called from: built-ins, numpy's Python
#: layer, the standard library
SHARED = re.compile(r'^~$|/numpy/|^<frozen|/python3\.\d+/[\w/]+\.py$')


def by_part(stats: pstats.Stats) -> dict[str, float]:
    """Own CPU time (s) per part; the time of a :data:`SHARED` function split over its
    callers by the time it spent for each (up the call graph until a part is reached)."""
    memo: dict = {}

    def fractions(func, seen=()) -> dict[str, float]:
        if func in memo:
            return memo[func]
        if not SHARED.search(func[0]):
            return {part_of(func[0]): 1.0}
        callers = stats.stats[func][4]
        total = sum(edge[3] for edge in callers.values())
        out: dict[str, float] = {}
        for caller, edge in callers.items():
            if caller in seen or caller not in stats.stats or total <= 0.0:
                continue
            for part, f in fractions(caller, seen + (func,)).items():
                out[part] = out.get(part, 0.0) + f * edge[3] / total
        memo[func] = out or {'other': 1.0}
        return memo[func]

    parts: dict[str, float] = {}
    for func, (_, _, tt, _, _) in stats.stats.items():
        for part, f in fractions(func).items():
            parts[part] = parts.get(part, 0.0) + f * tt
    return parts


def profile_composed(duration: float) -> pstats.Stats:
    """The composed scenario run (``make demo``) with the profiler on for its loop only."""
    from marine_gnc.nodes import scenario as sc_node     # ROS set-up only for this case
    from marine_gnc.runs.scenario import load_scenario
    prof = cProfile.Profile()
    run_composed = sc_node._run_composed

    def profiled(*args, **kw):
        prof.enable()
        try:
            return run_composed(*args, **kw)
        finally:
            prof.disable()
    sc_node._run_composed = profiled
    os.environ.setdefault('ROS_DOMAIN_ID', str(120 + os.getpid() % 50))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sc = dataclasses.replace(load_scenario('dp_demo'), duration=duration)
    out = Path(tempfile.mkdtemp(prefix='profile_loop_'))
    code, _ = sc_node.run_scenario(sc, out, {}, quiet=True, make_plot=False, composed=True)
    if code not in (0, 1):
        sys.exit(f'the composed run failed (exit code {code})')
    return pstats.Stats(prof)


def profile_batch(duration: float) -> pstats.Stats:
    """The batch runner's loop: the four loop objects in one process (``DPStack.run``)."""
    from marine_gnc.runs.dp_stack import scenario_stack
    from marine_gnc.runs.scenario import load_scenario
    stack = scenario_stack(load_scenario('dp_demo'))
    prof = cProfile.Profile()
    prof.enable()
    stack.run(duration)
    prof.disable()
    return pstats.Stats(prof)


def table(title: str, stats: pstats.Stats, duration: float) -> None:
    """Print the parts of one profile, dearest first."""
    parts = by_part(stats)
    total = sum(parts.values())
    print(f'\n{title}: {total / duration * 1e3:.2f} ms per simulated second (profiled)')
    for name, s in sorted(parts.items(), key=lambda kv: -kv[1]):
        print(f'  {name:45s} {s / duration * 1e3:7.3f} ms/s  {100 * s / total:5.1f} %')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=600.0, help='simulated s')
    ap.add_argument('--only', choices=('composed', 'batch'), action='append')
    args = ap.parse_args()
    which = args.only or ['composed', 'batch']
    if 'composed' in which:
        table('make demo (composed, recording every topic)',
              profile_composed(args.duration), args.duration)
    if 'batch' in which:
        table('batch runner loop (DPStack, no ROS)', profile_batch(args.duration),
              args.duration)


if __name__ == '__main__':
    main()
