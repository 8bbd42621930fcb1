"""Composition (issue 16): ``stack`` runs several nodes in one process on one executor.

1. A seeded lockstep DP loop (simulator, kalman_observer, dp_controller with pid,
   allocation) composed in one ``stack`` process gives the ground truth, the actuator
   commands and the control tau of the same loop run as four processes, bit for bit (both
   run here; ``test/system/test_golden.py`` holds the four-process run to the recorded one). The
   same for the ``scenario`` runner with ``--composed`` (the nodes on the runner's
   executor, its recorder fed without DDS) against the runner's four processes, read from
   their bags, estimates included.
2. ``stack`` refuses an unknown node name with one line and exit code 2, and a params file
   section reaches the node it names (a bad ``law`` in the ``dp_controller`` section ends
   the stack with the parameter named, exit 2).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml

from support import golden
from marine_gnc.nodes.stack import NODES
from support.rosutil import REPO, stop

pytestmark = pytest.mark.slow


def start_stack(names, params: dict, tmp, remap: dict | None = None):
    """``python -m marine_gnc.nodes.stack NAMES`` with one params file section per node."""
    tmp.mkdir(parents=True, exist_ok=True)
    pf = tmp / 'params_stack.yaml'
    pf.write_text(yaml.safe_dump({n: {'ros__parameters': p} for n, p in params.items()}))
    log = open(tmp / 'stack.log', 'w')
    rargs = [a for node, r in (remap or {}).items() for k, v in r.items()
             for a in ('-r', f'{node}:{k}:={v}')]
    proc = subprocess.Popen([sys.executable, '-m', 'marine_gnc.nodes.stack', *names,
                             '--ros-args', '--params-file', str(pf), *rargs],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                            cwd=REPO)
    proc.log_path = tmp / 'stack.log'
    return proc


def run_composed(name: str, domain_id: int, tmp) -> dict[str, np.ndarray]:
    """One loop of ``golden.LOOPS`` with every node in one stack process; what it published
    (the columns of ``golden.run_loop``)."""
    loop = golden.LOOPS[name]
    proc = start_stack(list(loop['nodes']), loop['nodes'], tmp, loop['remap'])
    try:
        out = golden.probe_loop(name, domain_id, {'stack': proc}, 'stack_probe')
        assert proc.poll() is None, proc.log_path.read_text()[-2000:]
        return out
    finally:
        stop(proc)


@pytest.mark.slow
def test_composed_and_separate_lockstep_runs_are_bitwise_equal(domain_id, tmp_path):
    """The DP/PID loop of golden.LOOPS (seed 7, 40 s): one stack process and four node
    processes give the same ground truth, commands and tau, bit for bit, and both are the
    golden run recorded across processes."""
    name = 'dp_kalman_pid'
    composed = run_composed(name, domain_id, tmp_path / 'composed')
    separate = golden.run_loop(name, domain_id, tmp_path / 'separate')
    n = int(round(golden.LOOPS[name]['t_end'] / 0.1))
    # ground truth is best effort: a probe starved by a loaded machine can miss samples of
    # the fast composed run (measured: 348 of 400 with two busy loops on the 2 cores), so
    # the samples both probes got are compared; commands and tau are reliable: all of them
    gt_c, gt_s = composed['ground_truth'], separate['ground_truth']
    both = np.intersect1d(gt_c[:, 0], gt_s[:, 0])
    gt_c, gt_s = (g[np.isin(g[:, 0], both)] for g in (gt_c, gt_s))
    moved = np.ptp(gt_c[:, 1:3], axis=0).max()
    print(f'\n{name}: {len(gt_c)} ground-truth samples in both, largest position change '
          f'{moved:.2f} m, largest difference composed - separate {np.abs(gt_c - gt_s).max()}')
    assert len(both) >= n // 2 and moved > 2.0     # the setpoint step of 5 m was followed
    assert np.array_equal(gt_c, gt_s)
    for key in ('command', 'tau'):
        assert len(composed[key]) >= n - 1, (key, len(composed[key]))
        assert np.array_equal(composed[key], separate[key]), key


def run_runner(tmp, composed: bool, duration: float = 60.0) -> dict[str, np.ndarray]:
    """dp_demo through the scenario runner (as ``golden.run_scenario``); arrays of its bag."""
    from marine_gnc.bags import BagReader
    out = tmp / ('composed' if composed else 'separate')
    args = [sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo', '--output',
            str(out), '--duration', str(duration), '--quiet', '--no-plot'] + (
                ['--composed'] if composed else [])
    proc = subprocess.run(args, capture_output=True, text=True, timeout=900, cwd=REPO)
    assert (out / 'bag' / 'metadata.yaml').exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
    topics = {t: [] for t in ('ground_truth/odom', 'actuators/command', 'control/tau',
                              'state/odom')}
    with BagReader(out / 'bag') as r:
        for topic, _, m in r.messages(list(topics)):
            topics[r.relative(topic)].append(m)
    return {'ground_truth': golden._rows_odom(topics['ground_truth/odom'], duration),
            'command': golden._rows_joint(topics['actuators/command'], duration),
            'tau': golden._rows_wrench(topics['control/tau'], duration),
            'state': golden._rows_odom(topics['state/odom'], duration)}


@pytest.mark.slow
def test_runner_composed_and_separate_runs_are_bitwise_equal(tmp_path):
    """dp_demo for 60 s through the runner: --composed and four processes record the same
    ground truth, commands, tau and estimates, bit for bit (the setpoint step at 20 s from
    the runner's timeline included)."""
    composed = run_runner(tmp_path, True)
    separate = run_runner(tmp_path, False)
    assert len(composed['ground_truth']) >= 600
    assert np.ptp(composed['ground_truth'][:, 1:3], axis=0).max() > 2.0   # the step
    for key in composed:
        assert composed[key].shape == separate[key].shape, key
        assert np.array_equal(composed[key], separate[key]), key


def _stack(*args, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.stack', *args],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          stdin=subprocess.DEVNULL)


def test_unknown_node_is_refused_with_one_line_and_exit_2():
    res = _stack('simulator', 'kalman_filter', '--ros-args', '-p', 'use_sim_time:=true')
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "unknown node 'kalman_filter'" in lines[0]
    assert all(n in lines[0] for n in NODES)        # the line lists what is known
    assert res.stdout == ''
    twice = _stack('allocation', 'allocation')
    assert twice.returncode == 2 and len(twice.stderr.strip().splitlines()) == 1
    none = _stack()
    assert none.returncode == 2 and 'no node named' in none.stderr


def test_params_file_section_reaches_its_node(tmp_path):
    """A section per node name: the dp_controller's bad law ends the stack naming it, the
    allocation section (valid) does not."""
    pf = tmp_path / 'p.yaml'
    pf.write_text(yaml.safe_dump({
        'allocation': {'ros__parameters': {'method': 'pinv'}},
        'dp_controller': {'ros__parameters': {'law': 'nonsense'}}}))
    res = _stack('allocation', 'dp_controller', '--ros-args', '--params-file', str(pf))
    assert res.returncode == 2, res.stderr[-2000:]
    err = [ln for ln in res.stderr.splitlines() if 'configuration error' in ln]
    assert len(err) == 1 and 'law' in err[0] and 'nonsense' in err[0], res.stderr[-2000:]


@pytest.mark.slow
def test_stack_keeps_stepping_with_a_clock_reader_outside(domain_id, tmp_path):
    """A reliable /clock subscriber in another process (a tool, a plot) sends the stack's
    /clock through DDS, and the stack's own nodes get it from their executor: the stack must
    still give the executor its turns (issue 29: polling it only every 64 deliveries held
    the nodes' clocks back and the lockstep loop stood at t = 1 s). Decided on the clock
    reaching 30 s; the wall-clock bound only ends a failing run."""
    from rosgraph_msgs.msg import Clock
    from support.rosutil import Probe
    from marine_gnc.runs.scenario import load_scenario
    sc = load_scenario('dp_demo')          # its nodes as the scenario runner starts them
    params = {n: dict(p, vessel=sc.vessel, use_sim_time=True) for n, p in sc.nodes.items()}
    params['simulator'] = dict(sc.nodes['simulator'], vessel=sc.vessel, lockstep=sc.lockstep,
                               real_time_factor=sc.real_time_factor, seed=sc.seed)
    probe = Probe(domain_id, 'clock_reader')
    proc = start_stack(list(params), params, tmp_path)
    try:
        stamps: list = []
        probe.node.create_subscription(
            Clock, '/clock', lambda m: stamps.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
        reached = probe.spin_until(lambda: bool(stamps) and stamps[-1] >= 30.0, timeout=120.0)
        assert proc.poll() is None, proc.log_path.read_text()[-2000:]
        assert reached, (f'/clock stood at {stamps[-1] if stamps else None} s; '
                         + proc.log_path.read_text()[-1500:])
        assert 'future stamp' not in proc.log_path.read_text()
    finally:
        probe.close()
        stop(proc)
