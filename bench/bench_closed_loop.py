"""Benchmark: real-time factor of the DP loop closed across four processes (not a test).

    .venv/bin/python bench/bench_closed_loop.py [--duration 200]

Runs the ``dp_demo`` scenario (simulator, kalman_observer, dp_controller, allocation as
separate processes, lockstep, plus the scenario runner recording every topic) for
``--duration`` simulated seconds and reports the achieved real-time factor (simulated s per
wall s); then the four node processes alone (no recorder, a probe counting ``/clock``).
The baseline, measured in the same run, is the same loop objects in one process
(``marine_gnc.runs.dp_stack.DPStack``, the trajectory of the four processes bit for bit): the
ratio shows what the process boundaries and DDS cost.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from marine_gnc.runs.dp_stack import scenario_stack  # noqa: E402
from marine_gnc.runs.scenario import load_scenario  # noqa: E402


def in_process(duration: float) -> tuple[float, float]:
    """Simulated seconds per wall second and per CPU second (one core) of the dp_demo
    loop's four loop objects in one process (``DPStack``: the same trajectory as the four
    processes, bit for bit)."""
    stack = scenario_stack(load_scenario('dp_demo'))
    stack.record = False
    t0, c0 = time.perf_counter(), time.process_time()
    stack.run(duration)
    return (duration / (time.perf_counter() - t0), duration / (time.process_time() - c0))


def across_processes(duration: float) -> dict:
    """Run the scenario and return its summary."""
    import subprocess
    out = Path(tempfile.mkdtemp(prefix='bench_loop_'))
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    env.setdefault('ROS_DOMAIN_ID', str(90 + os.getpid() % 9))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo', '--output',
                    str(out), '--duration', str(duration), '--quiet', '--no-plot', '--no-bag'],
                   env=env, check=False, timeout=duration * 5 + 300)
    return json.loads((out / 'summary.json').read_text())


def four_processes(seconds: float = 10.0) -> float:
    """Real-time factor of the four node processes alone (lockstep, no recorder): a probe
    counts /clock (one message per 0.1 s control period) over ``seconds`` of wall time."""
    import signal
    import subprocess

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    env['ROS_DOMAIN_ID'] = str(int(env.get('ROS_DOMAIN_ID', str(90 + os.getpid() % 9))) + 1)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    procs = []
    for name in ('kalman_observer', 'dp_controller', 'allocation'):
        procs.append(subprocess.Popen(
            [sys.executable, '-m', f'marine_gnc.nodes.{name}', '--ros-args', '-p',
             'use_sim_time:=true'], env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True))
    procs.append(subprocess.Popen(
        [sys.executable, '-m', 'marine_gnc.nodes.simulator', '--ros-args', '-p',
         'lockstep:=true', '-p', 'real_time_factor:=1000.0'], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('rtf_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    samples = []
    node.create_subscription(Clock, '/clock', lambda m: samples.append(
        (time.perf_counter(), m.clock.sec + m.clock.nanosec * 1e-9)), 100)
    try:
        t_end = time.monotonic() + 60.0
        while time.monotonic() < t_end and (not samples or samples[-1][1] < 20.0):
            ex.spin_once(timeout_sec=0.05)     # start-up and the first 20 s simulated
        start = len(samples)
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        (w0, s0), (w1, s1) = samples[start], samples[-1]
        return (s1 - s0) / (w1 - w0)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        for p in procs:
            os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            p.wait(timeout=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=200.0)
    args = ap.parse_args()
    base, base_cpu = in_process(args.duration)
    s = across_processes(args.duration)
    rtf = s['real_time_factor']
    rtf4 = four_processes()
    print(f'closed loop, {args.duration:.0f} s simulated, lockstep, 4 processes + runner')
    print(f'  {"setup":44s} {"real-time factor":>17s} {"ratio":>8s}')
    print(f'  {"in one process (baseline)":44s} {base:17.1f} {1.0:8.2f}')
    print(f'  {"  the same per CPU second (one core)":44s} {base_cpu:17.1f}')
    print(f'  {"4 node processes (DDS, lockstep)":44s} {rtf4:17.1f} {rtf4 / base:8.3f}')
    print(f'  {"4 node processes + scenario runner recording":44s} {rtf:17.1f} '
          f'{rtf / base:8.3f}')
    print(f'  lockstep misses: {s.get("lockstep_misses")}, wall time {s["wall_time_s"]} s '
          f'(whole run, start-up included)')


if __name__ == '__main__':
    main()
