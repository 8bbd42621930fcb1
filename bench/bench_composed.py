"""Benchmark: the DP stack composed in one process against four processes (not a test).

    .venv/bin/python bench/bench_composed.py [--duration 600] [--seconds 20] [--rates 10 50]
                                             [--only rtf|runner|latency]

1. Real-time factor of the ``dp_demo`` loop in lockstep (its parameters and seed, no
   recorder; a probe in this process counts ``/clock``) for ``--duration`` simulated
   seconds: the four nodes composed in one ``stack`` process, against the four node
   processes, both measured here, one after the other; beside them the same four loop
   objects in one process without ROS (``DPStack``, the same trajectory bit for bit).
2. The same through the ``scenario`` runner recording every topic into its bag (composed
   with ``--composed``, which is ``make demo``, and separate processes), and through the
   batch runner (``python -m marine_gnc.runs.batch dp_demo``: the loop objects, no ROS, no
   bag; the real-time factor of its loop as it prints it).
3. Sensor-to-actuator latency on the wall clock, imu -> observer -> DP -> allocation ->
   actuators/command, as ``bench/bench_latency.py`` measures it (the driver plays the IMU
   and GNSS, stamped with the wall clock, and times every command back): the three nodes
   composed in one ``stack`` process, with the driver in this process (two process hops)
   and with the driver composed too (a node on the stack's executor, no process hop),
   against three node processes (four hops) and the relay round trip of
   ``bench_latency`` (two hops, no computation).

Each figure is printed with its ratio against the four-process (three-process) run of the
same benchmark. Node logs go to ``$TMPDIR/bench_composed_<what>.log``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'bench'))

from bench_closed_loop import in_process  # noqa: E402
from bench_latency import _start, _stop, Driver, RELAY, wait_matched  # noqa: E402
from marine_gnc.runs.scenario import load_scenario  # noqa: E402

LOOP = ('simulator', 'kalman_observer', 'dp_controller', 'allocation')
CHAIN = ('kalman_observer', 'dp_controller', 'allocation')


def _env(offset: int) -> dict:
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    base = int(os.environ.get('ROS_DOMAIN_ID', str(100 + os.getpid() % 50)))
    env['ROS_DOMAIN_ID'] = str(base + offset)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def dp_demo_params() -> dict:
    """{node: parameters} of the dp_demo loop as the scenario runner gives them."""
    sc = load_scenario('dp_demo')
    out = {}
    for node, p in sc.nodes.items():
        q = dict(p, vessel=sc.vessel)
        if node == 'simulator':
            q.update(lockstep=sc.lockstep, real_time_factor=sc.real_time_factor, seed=sc.seed)
        else:
            q['use_sim_time'] = True
        out[node] = q
    return out


def write_params(path: Path, params: dict) -> Path:
    """A params file with one section per node (as ``ros2 launch`` writes them)."""
    path.write_text(yaml.safe_dump({n: {'ros__parameters': p} for n, p in params.items()}))
    return path


def start_loop(composed: bool, params: dict, env: dict, tmp: Path, tag: str) -> list:
    """Start the nodes of ``params``: one ``stack`` process, or one process per node."""
    pf = write_params(tmp / f'params_{tag}.yaml', params)
    if composed:
        return [_start(f'{tag}_stack', ['-m', 'marine_gnc.nodes.stack', *params,
                                        '--ros-args', '--params-file', str(pf)], env)]
    return [_start(f'{tag}_{n}', ['-m', f'marine_gnc.nodes.{n}', '--ros-args', '--params-file',
                                  str(pf)], env) for n in params]


def clock_rtf(composed: bool, duration: float, tmp: Path, offset: int) -> float:
    """Real-time factor of the dp_demo loop (lockstep) from t = 1 s to ``duration``: a probe
    in this process takes the time of each /clock message."""
    import rclpy
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock

    from marine_gnc.nodes import common as c

    env = _env(offset)
    tag = 'rtf_composed' if composed else 'rtf_separate'
    procs = start_loop(composed, dp_demo_params(), env, tmp, tag)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('rtf_probe', context=ctx)
    ex = c.make_executor(context=ctx)
    ex.add_node(node)
    marks: dict = {}

    def on_clock(m):
        t = m.clock.sec + m.clock.nanosec * 1e-9
        if t >= 1.0 and 'start' not in marks:
            marks['start'] = (time.perf_counter(), t)
        if t >= duration - 1e-6 and 'end' not in marks:
            marks['end'] = (time.perf_counter(), t)
    node.create_subscription(Clock, '/clock', on_clock, 100)
    try:
        t_end = time.monotonic() + 60.0 + duration / 5.0
        while time.monotonic() < t_end and 'end' not in marks:
            ex.spin_once(timeout_sec=0.05)
            if any(p.poll() is not None for p in procs):
                raise RuntimeError('a node process exited (see $TMPDIR/bench_composed_*)')
        if 'end' not in marks:
            raise RuntimeError(f'no /clock at {duration} s in time: {marks}')
        (w0, s0), (w1, s1) = marks['start'], marks['end']
        return (s1 - s0) / (w1 - w0)
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        _stop(procs)


def runner(composed: bool, duration: float, offset: int) -> dict:
    """Run dp_demo through the scenario runner (bag of every topic); its summary."""
    out = Path(tempfile.mkdtemp(prefix='bench_composed_runner_'))
    env = _env(offset)
    args = [sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo', '--output',
            str(out), '--duration', str(duration), '--quiet', '--no-plot']
    if composed:
        args.append('--composed')
    t0 = time.monotonic()
    subprocess.run(args, env=env, check=False, timeout=duration * 5 + 300,
                   stdout=subprocess.DEVNULL)
    s = json.loads((out / 'summary.json').read_text())
    s['process_wall_s'] = round(time.monotonic() - t0, 1)
    return s


def batch(duration: float) -> dict:
    """Run dp_demo through the batch runner (``python -m marine_gnc.runs.batch``: the loop
    objects, no ROS, no bag); its summary (the RTF of its loop, as it prints it)."""
    out = Path(tempfile.mkdtemp(prefix='bench_composed_batch_'))
    t0 = time.monotonic()
    subprocess.run([sys.executable, '-m', 'marine_gnc.runs.batch', 'dp_demo', '--output',
                    str(out), '--duration', str(duration), '--quiet', '--no-plot'],
                   env=_env(0), check=False, timeout=duration + 300, stdout=subprocess.DEVNULL)
    s = json.loads((out / 'summary.json').read_text())
    s['process_wall_s'] = round(time.monotonic() - t0, 1)
    return s


# --------------------------------------------------------------------------- latency
def latency(rate: float, seconds: float, mode: str, offset: int) -> dict:
    """Latency samples (s) of imu -> ... -> actuators/command at ``rate`` Hz, and of the
    relay round trip. ``mode``: ``separate`` (three node processes), ``composed`` (one
    stack process) or ``driver`` (the three nodes on this process's executor, with the
    driver node)."""
    import rclpy
    from rclpy.context import Context

    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.stack import IntraProcess, node_class

    env = _env(offset)
    procs = []
    if mode != 'driver':
        procs = start_loop(mode == 'composed', {n: {} for n in CHAIN}, env,
                           Path(tempfile.gettempdir()), f'lat_{mode}')
        procs.append(_start(f'lat_{mode}_relay', ['-c', RELAY], env))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('bench_latency', context=ctx)
    ex = c.make_executor(context=ctx)
    chain_nodes = []
    if mode == 'driver':      # the driver composed with the stack: the stack's executor
        ex = IntraProcess(ex)
        for n in CHAIN:
            chain_nodes.append(node_class(n)(context=ctx))
            ex.add_node(chain_nodes[-1])
    ex.add_node(node)
    drv = Driver(node, rate)
    try:
        wait_matched(ex, drv, relay=mode != 'driver')
        drv.warm = time.perf_counter() + 3.0     # filter start, matching
        t_stop = time.perf_counter() + seconds + 3.0
        # the driver's ticks come from a wall-clock timer on the executor
        node.create_timer(1.0 / rate, drv.tick)
        if mode == 'driver':
            ex.connect()
        while time.perf_counter() < t_stop:
            ex.spin_once(timeout_sec=0.05)
        t_drain = time.monotonic() + 1.0
        while time.monotonic() < t_drain:
            ex.spin_once(timeout_sec=0.01)
    finally:
        ex.shutdown(timeout_sec=1.0)
        for n in chain_nodes:
            n.destroy_node()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        _stop(procs)
    return drv.result()


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=600.0, help='simulated s per RTF run')
    ap.add_argument('--seconds', type=float, default=20.0, help='wall s per latency run')
    ap.add_argument('--rates', type=float, nargs='+', default=[10.0, 50.0])
    ap.add_argument('--only', choices=('rtf', 'runner', 'latency'), action='append')
    args = ap.parse_args()
    only = set(args.only or ('rtf', 'runner', 'latency'))
    tmp = Path(tempfile.mkdtemp(prefix='bench_composed_'))
    print(f'dp_demo, lockstep, {args.duration:.0f} s simulated; machine: {os.cpu_count()} '
          f'cores; executor: {os.environ.get("MARINE_GNC_EXECUTOR", "events")}', flush=True)
    if 'rtf' in only:
        base = in_process(args.duration)[0]      # wall, as the two runs below
        sep = clock_rtf(False, args.duration, tmp, 1)
        comp = clock_rtf(True, args.duration, tmp, 2)
        print(f'  {"real-time factor":52s} {"RTF":>7s} {"/ 4 processes":>14s}')
        print(f'  {"4 node processes (baseline)":52s} {sep:7.1f} {1.0:14.2f}')
        print(f'  {"4 nodes composed in one stack process":52s} {comp:7.1f} {comp / sep:14.2f}')
        print(f'  {"the 4 loop objects, one process, no ROS (DPStack)":52s} {base:7.1f} '
              f'{base / sep:14.2f}', flush=True)
    if 'runner' in only:
        s_sep = runner(False, args.duration, 3)
        s_comp = runner(True, args.duration, 4)
        s_batch = batch(args.duration)
        r0 = s_sep['real_time_factor']
        print(f'  {"scenario runner recording every topic":52s} {"RTF":>7s} '
              f'{"/ 4 processes":>14s} {"wall s":>7s} {"misses":>6s} {"pass":>5s}')
        for name, s in (('4 node processes (baseline)', s_sep),
                        ('--composed (one stack process): make demo', s_comp),
                        ('batch runner (runs.batch: loop objects, no bag)', s_batch)):
            print(f'  {name:52s} {s["real_time_factor"]:7.1f} '
                  f'{s["real_time_factor"] / r0:14.2f} {s["process_wall_s"]:7.1f} '
                  f'{s.get("lockstep_misses")!s:>6s} {s.get("pass")!s:>5s}', flush=True)
    if 'latency' in only:
        print(f'  latency imu -> observer -> DP -> allocation -> actuators/command, wall '
              f'clock, {args.seconds:.0f} s per rate')
        print(f'  {"rate":>5s} {"setup":44s} {"n":>5s} {"p50 ms":>7s} {"p99 ms":>7s} '
              f'{"max ms":>7s} {"lost":>5s} {"p99 / 3 proc":>12s}')
        for rate in args.rates:
            rows = []
            for i, mode in enumerate(('separate', 'composed', 'driver')):
                r = latency(rate, args.seconds, mode, 5 + i)
                rows.append((mode, r))
            p99_sep = _pct(rows[0][1]['chain'] * 1e3, 99)
            names = {'separate': '3 node processes (baseline, 4 hops)',
                     'composed': 'composed, driver in another process (2 hops)',
                     'driver': 'composed, driver on the same executor'}
            echo = rows[0][1]['echo'] * 1e3
            print(f'  {rate:5.0f} {"relay round trip (2 hops, no computation)":44s} '
                  f'{echo.size:5d} {_pct(echo, 50):7.2f} {_pct(echo, 99):7.2f} '
                  f'{echo.max() if echo.size else math.nan:7.2f}')
            for mode, r in rows:
                x = r['chain'] * 1e3
                print(f'  {rate:5.0f} {names[mode]:44s} {x.size:5d} {_pct(x, 50):7.2f} '
                      f'{_pct(x, 99):7.2f} {x.max() if x.size else math.nan:7.2f} '
                      f'{r["sent"] - x.size:5d} {_pct(x, 99) / p99_sep:12.2f}', flush=True)


if __name__ == '__main__':
    main()
