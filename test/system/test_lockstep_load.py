"""Issue 14, acceptance 1, 2 and 5: lockstep without wall-clock races, and pacing that never
freezes, each across processes.

1. Two seeded four-process lockstep runs of dp_demo through the ``scenario`` runner (the
   simulator with its default lockstep: no ``lockstep_timeout``, it waits while the loop is
   alive), the second one while two busy-loop processes saturate both cores: the ground
   truth is bitwise equal and neither run reports a lockstep miss.
2. ``dp_controller`` SIGKILLed in lockstep: the simulator names it within 2 s (an ERROR on
   ``/diagnostics`` and a log line), ``/clock`` stops; a restarted ``dp_controller`` resumes
   the run.
3. ``real_time_factor`` switched 4 <-> 1 twenty times on a running simulator (rclpy's
   parameter client, as ``ros2 param set``): no gap in ``/clock`` longer than two control
   periods of wall time at the slower factor, every set answered; SIGINT ends the simulator
   within 1 s at any moment (right after a change, while paused, in a lockstep wait).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from marine_gnc.nodes import common as c
from support.rosutil import Probe, REPO, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced, pytest.mark.alone]

#: simulated seconds of each dp_demo run (two runs, one under load): 120 s in CI, about 30 s
#: of wall; LOCKSTEP_LOAD_DURATION=600 for the full pair of issue 14 (about 70 s)
DURATION = float(os.environ.get('LOCKSTEP_LOAD_DURATION', '120'))
PERIOD = 0.1


def hog(n: int = 2) -> list:
    """``n`` processes that spin a busy loop (one per core), in their own sessions."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             start_new_session=True) for _ in range(n)]


def kill_all(procs: list) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait()


def run_dp_demo(out) -> tuple[np.ndarray, dict]:
    """dp_demo through the runner, four node processes, default lockstep; (ground truth
    rows, summary)."""
    from marine_gnc.bags import BagReader
    from support import golden
    args = [sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo', '--output',
            str(out), '--duration', str(DURATION), '--quiet', '--no-plot']
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=REPO)
    summary = json.loads((out / 'summary.json').read_text())
    assert 'error' not in summary, (summary['error'], proc.stdout[-2000:])
    with BagReader(out / 'bag') as r:
        gt = [m for _, _, m in r.messages(['ground_truth/odom'])]
    return golden._rows_odom(gt, DURATION), summary


@pytest.mark.slow
def test_seeded_lockstep_runs_are_bitwise_equal_under_a_cpu_hog(tmp_path):
    """Acceptance 1: quiet run, then the same seed with both cores saturated."""
    t0 = time.monotonic()
    quiet, s_quiet = run_dp_demo(tmp_path / 'quiet')
    t1 = time.monotonic()
    hogs = hog(2)
    try:
        loaded, s_loaded = run_dp_demo(tmp_path / 'loaded')
    finally:
        kill_all(hogs)
    t2 = time.monotonic()
    n = int(round(DURATION / PERIOD))
    print(f'\ndp_demo {DURATION:.0f} s: quiet {t1 - t0:.1f} s wall (RTF '
          f'{s_quiet["real_time_factor"]}), under the hog {t2 - t1:.1f} s wall (RTF '
          f'{s_loaded["real_time_factor"]}); misses {s_quiet["lockstep_misses"]} / '
          f'{s_loaded["lockstep_misses"]}; {len(quiet)} / {len(loaded)} samples; largest '
          f'difference {np.abs(quiet - loaded).max() if quiet.shape == loaded.shape else "-"}')
    assert len(quiet) >= n and quiet.shape == loaded.shape
    assert np.ptp(quiet[:, 1:3], axis=0).max() > 5.0       # the setpoint step was followed
    assert s_quiet['lockstep_misses'] == 0 and s_loaded['lockstep_misses'] == 0
    assert np.array_equal(quiet, loaded)


@pytest.mark.slow
@pytest.mark.parametrize('name', ['autopilot_container_ship', 'passive_observer_pd_bias'])
def test_other_loops_are_bitwise_equal_under_a_cpu_hog(name, domain_id, tmp_path):
    """Acceptance 1 for the container-ship autopilot and the passive observer + pd_bias
    (test_lockstep_repeatable's loops, 40 s, default lockstep): quiet run, then the hog."""
    from support.lockstep_runs import LOOPS, ground_truth_run
    quiet = ground_truth_run(LOOPS[name], domain_id, tmp_path / 'quiet')
    hogs = hog(2)
    try:
        loaded = ground_truth_run(LOOPS[name], domain_id, tmp_path / 'loaded')
    finally:
        kill_all(hogs)
    print(f'\n{name}: {len(quiet)} / {len(loaded)} samples, largest difference '
          f'{np.abs(quiet - loaded).max() if quiet.shape == loaded.shape else "-"}')
    assert len(quiet) >= 400 and quiet.shape == loaded.shape
    assert np.array_equal(quiet, loaded)    # (no lockstep_timeout: a miss cannot happen)


# --------------------------------------------------------------------------- node gone
DP = {'use_sim_time': True}


def _sim_status(probe: Probe):
    """The simulator's newest /diagnostics status (level, message), or None."""
    return probe.status('simulator')


@pytest.mark.slow
@pytest.mark.parametrize('late', [0.0, 3.0], ids=['together', 'controller_3s_late'])
def test_a_killed_node_pauses_the_run_and_its_restart_resumes_it(domain_id, tmp_path, late):
    """Acceptance 2: SIGKILL dp_controller; reported within 2 s, /clock stops; restart.

    ``controller_3s_late``: dp_controller starts 3 s after the others (a slow start on a
    loaded machine, which made this test flaky): the lockstep start waits for it, so that
    the monitor knows it before it is killed (the loop was the allocation alone, hearing
    /clock, and the periods went quiet with simulated time running on)."""
    nodes = {'kalman_observer': DP, 'allocation': DP}
    procs = {n: start_node(n, p, tmp_path) for n, p in nodes.items()}
    procs['simulator'] = start_node('simulator', {'lockstep': True, 'real_time_factor': 10.0,
                                                  'seed': 3}, tmp_path)
    time.sleep(late)
    procs['dp_controller'] = start_node('dp_controller', DP, tmp_path)
    probe = Probe(domain_id, 'kill_probe')
    clock: list = []            # (wall, sim time)
    probe.node.create_subscription(Clock, c.CLOCK, lambda m: clock.append(
        (time.monotonic(), c.stamp_to_sec(m.clock))), 10)
    probe.listen(DiagnosticArray, c.DIAGNOSTICS, 50)
    try:
        assert probe.spin_until(lambda: clock and clock[-1][1] > 5.0, 60.0), \
            procs['simulator'].log_path.read_text()
        probe.msgs[c.DIAGNOSTICS].clear()
        os.killpg(procs['dp_controller'].pid, signal.SIGKILL)
        t_kill = time.monotonic()
        procs['dp_controller'].wait()

        def reported():
            st = _sim_status(probe)
            return st is not None and st[0] == 2 and 'dp_controller' in st[1]
        assert probe.spin_until(reported, 5.0), (
            _sim_status(probe), {n: p.log_path.read_text()[-1500:] for n, p in procs.items()})
        t_seen = time.monotonic() - t_kill
        probe.spin_for(0.3)
        t_held = clock[-1][1]
        probe.spin_for(2.0)
        held = clock[-1][1] - t_held
        log = procs['simulator'].log_path.read_text()
        print(f'\ndp_controller SIGKILLed at t = {t_held:.1f} s: reported after {t_seen:.2f} s '
              f'of wall time ({_sim_status(probe)[1]!r}); /clock moved {held:.3f} s in 2 s')
        assert t_seen < 2.0
        assert held == 0.0                                  # simulated time holds
        assert 'dp_controller is gone' in log
        # the restarted node resumes the run
        (tmp_path / 'restart').mkdir()
        procs['dp_controller'] = start_node('dp_controller', DP, tmp_path / 'restart')
        t_restart = time.monotonic()
        assert probe.spin_until(lambda: clock[-1][1] > t_held + 2.0, 30.0), \
            procs['simulator'].log_path.read_text()[-2000:]
        print(f'restarted: /clock at {clock[-1][1]:.1f} s, '
              f'{time.monotonic() - t_restart:.1f} s of wall time after the restart')
        assert 'dp_controller is back' in procs['simulator'].log_path.read_text()
    finally:
        probe.close()
        for p in procs.values():
            stop(p)


# --------------------------------------------------------------------------- pacing
def _set(probe: Probe, client: AsyncParameterClient, value: float) -> float:
    """Set real_time_factor; wall seconds until the simulator answered (inf: never)."""
    t0 = time.monotonic()
    fut = client.set_parameters([Parameter('real_time_factor', value=value)])
    if not probe.spin_until(fut.done, 5.0):
        return float('inf')
    assert fut.result().results[0].successful
    return time.monotonic() - t0


def _sigint_time(proc) -> float:
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        return float('inf')
    return time.monotonic() - t0


@pytest.mark.slow
def test_live_real_time_factor_changes_never_freeze_and_sigint_is_prompt(domain_id,
                                                                         tmp_path):
    """Acceptance 5: twenty switches 4 <-> 1; /clock gaps, set latency, SIGINT time."""
    sim = start_node('simulator', {'real_time_factor': 4.0}, tmp_path)
    probe = Probe(domain_id, 'pace_probe')
    stamps: list = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    probe.node.create_subscription(Clock, c.CLOCK, lambda m: stamps.append(
        time.monotonic()), qos)
    client = AsyncParameterClient(probe.node, 'simulator')
    rng = random.Random(4)
    try:
        assert client.wait_for_services(20.0)
        assert probe.spin_until(lambda: len(stamps) > 20, 20.0)
        answers = []
        start = len(stamps)
        for i in range(20):
            answers.append(_set(probe, client, 1.0 if i % 2 == 0 else 4.0))
            probe.spin_for(rng.uniform(0.2, 0.6))
        end = len(stamps)
        gaps = np.diff(stamps[start:end])
        print(f'\n20 changes of real_time_factor 4 <-> 1: {end - start} /clock messages, '
              f'largest gap {gaps.max() * 1e3:.0f} ms (bound {2 * PERIOD * 1e3:.0f} ms), '
              f'slowest set answered in {max(answers) * 1e3:.0f} ms')
        assert gaps.max() <= 2 * PERIOD            # two periods of wall time at factor 1
        assert max(answers) < 1.0
        _set(probe, client, 1.0)
        probe.spin_for(rng.uniform(0.0, 0.2))
        t_stop = _sigint_time(sim)                  # right after a change
    finally:
        probe.close()
        stop(sim)
    times = [t_stop]
    # while paused, and in a lockstep wait (no loop: the wait for the loop's nodes)
    for params in ({'paused': True}, {'lockstep': True, 'real_time_factor': 1.0}):
        sim = start_node('simulator', params, tmp_path)
        probe = Probe(domain_id, 'pace_probe')
        try:
            assert probe.spin_until(lambda: 'simulator' in probe.node.get_node_names(), 20.0)
            probe.spin_for(random.uniform(0.5, 1.5))
            times.append(_sigint_time(sim))
        finally:
            probe.close()
            stop(sim)
    print(f'SIGINT to exit: {", ".join(f"{t:.2f} s" for t in times)} (running, paused, '
          f'lockstep wait)')
    assert max(times) < 1.0
