"""Acceptance 1, 2 and 6 of issue 2: the DP loop closed across four OS processes.

simulator, kalman_observer, dp_controller and allocation run as separate processes (started by
the ``scenario`` runner) on this test's own ROS_DOMAIN_ID, in lockstep simulated time. The
supply vessel of Example 13.4 steps from the origin to 10 m N, 10 m E, 30 deg in current
0.5 m/s from 45 deg, waves Hs 2.5 m / Tp 9 s, slowly varying wind, with a 30 s GNSS dropout.
Each law is run once (600 s simulated): ``pid`` as four processes (about a minute of wall
time), ``lqr`` and ``fl_ned`` with ``--composed`` (the same four nodes on the runner's
executor, a quarter of the time; ``test/system/test_stack.py`` holds composed and four-process runs
bitwise equal, and ``test/system/test_golden.py`` the four-process ``lqr`` loop to its recording).
"""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

LAWS = ('pid', 'lqr', 'fl_ned')
#: the laws run composed in the runner's process (the others as four processes)
COMPOSED = ('lqr', 'fl_ned')


@pytest.fixture(scope='module', params=LAWS)
def run(request, tmp_path_factory):
    law = request.param
    out = tmp_path_factory.mktemp(f'dp_{law}')
    proc = subprocess.run(
        [sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo', '--output', str(out),
         '--set', f'dp_controller.law={law}'] + (['--composed'] if law in COMPOSED else []),
        capture_output=True, text=True, timeout=900)
    summary_path = out / 'summary.json'
    assert summary_path.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads(summary_path.read_text())
    return law, proc, summary, out


def test_scenario_passes_and_prints_progress(run):
    law, proc, s, out = run
    assert s['law'] == law
    assert 'error' not in s, s.get('error')
    assert '[scenario] t = ' in proc.stdout and 'summary' in proc.stdout
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert (out / 'dp.png').stat().st_size > 20000
    assert (out / 'bag' / 'metadata.yaml').exists()


def test_setpoint_reached_and_held(run):
    """Acceptance 1: p95 of LF position error < 1.0 m and heading < 1.5 deg over 400-600 s."""
    law, _, s, _ = run
    assert s['dp']['window'] == [400.0, 600.0]
    assert s['dp']['position_error_p95'] < 1.0, (law, s['dp'])
    assert s['dp']['heading_error_p95_deg'] < 1.5, (law, s['dp'])


def test_actuators_within_limits(run):
    """Acceptance 1: every commanded thrust, thrust rate and azimuth slew within its limit."""
    _, _, s, _ = run
    a = s['actuators']
    assert a['magnitude'] == 0 and a['rate'] == 0 and a['slew'] == 0, a
    assert 0.0 < a['max_utilization'] <= 1.0 + 1e-9


def test_observer_filters_waves_and_dead_reckons(run):
    """Acceptance 2: RMS < 0.5 m / 0.5 deg, WF power < 10 %, 30 s dropout within 3 m."""
    law, _, s, _ = run
    o = s['observer']
    assert o['position_rms'] < 0.5, (law, o)
    assert o['heading_rms_deg'] < 0.5, (law, o)
    for axis, ratio in o['wf_power_ratio'].items():
        assert ratio < 0.10, (law, axis, ratio)
    assert set(o['wf_power_ratio']) == {'north', 'east', 'heading'}
    assert o['dropout'] == [250.0, 280.0]
    assert o['dropout_max_error'] < 3.0, (law, o)
    assert o['after_dropout_max_error'] < 1.0, (law, o)


def test_messages_crossed_processes(run):
    """The figures come from messages that actually travelled between the processes (the
    composed laws: between the nodes on the runner's executor)."""
    _, _, s, _ = run
    m = s['messages']
    n_ticks = 600.0 / 0.1
    assert 0.995 * n_ticks <= m['ground_truth/odom'] <= n_ticks
    assert m['state/odom'] >= 0.95 * n_ticks
    assert m['control/tau'] >= 0.95 * n_ticks
    assert m['actuators/command'] >= 0.95 * n_ticks
    # GNSS at 2 Hz less the 30 s dropout
    assert 0.95 * 2 * 570 <= m['gnss/fix'] <= 2 * 570 + 2
    assert s['lockstep_misses'] is not None and s['lockstep_misses'] < 0.01 * n_ticks


def test_bag_has_the_run(run):
    """The runner's bag reads back with rosbags and holds the ground truth it saw."""
    from rosbags.highlevel import AnyReader
    _, _, s, out = run
    with AnyReader([out / 'bag']) as reader:
        counts = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
    # absolute names in the bag, as rosbag2 and bag_recorder write them (issue 24)
    assert counts['/ground_truth/odom'] == s['messages']['ground_truth/odom']
    assert counts['/actuators/command'] == s['messages']['actuators/command']


def test_every_node_ran_cleanly(run):
    """No node crashed or logged a traceback, and each exited 0 on SIGINT (composed: the
    runner's own output has no traceback and it exited 0)."""
    law, proc, s, out = run
    if law in COMPOSED:
        assert s['composed'] and proc.returncode == 0
        assert 'Traceback' not in proc.stdout + proc.stderr
        return
    assert s['exit_codes'] == {n: 0 for n in
                               ('simulator', 'kalman_observer', 'dp_controller', 'allocation')}
    for node in s['exit_codes']:
        assert 'Traceback' not in (out / f'{node}.log').read_text(), node


def _ground_truth(bag):
    from rosbags.highlevel import AnyReader
    out = []
    with AnyReader([bag]) as reader:
        conns = [x for x in reader.connections if x.topic.lstrip('/') == 'ground_truth/odom']
        for conn, t, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            p, q = m.pose.pose.position, m.pose.pose.orientation
            out.append((t, p.x, p.y, q.z, q.w, m.twist.twist.linear.x))
    return out


def test_lockstep_runs_are_repeatable(tmp_path):
    """Two seeded lockstep runs (60 s, setpoint step at 20 s) give identical ground truth."""
    runs = []
    for k in range(2):
        out = tmp_path / f'run{k}'
        subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo',
                        '--output', str(out), '--duration', '60', '--quiet', '--no-plot'],
                       capture_output=True, text=True, timeout=300)
        runs.append(_ground_truth(out / 'bag'))
    assert len(runs[0]) == 600
    assert runs[0] == runs[1]          # bitwise
