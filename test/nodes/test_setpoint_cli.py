"""The ``setpoint`` command-line tool delivers typed setpoints to another process."""

import math
import os
import subprocess
import sys

from geometry_msgs.msg import PoseStamped
import pytest
from std_msgs.msg import Float64

from marine_gnc.nodes import common as c
from support.rosutil import REPO, Probe

pytestmark = [pytest.mark.slow, pytest.mark.paced]


def _run(args, timeout=30):
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.Popen([sys.executable, '-m', 'marine_gnc.nodes.setpoint', *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture
def probe(domain_id):
    p = Probe(domain_id, 'setpoint_probe')
    p.listen(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
    p.listen(Float64, c.AUTOPILOT_HEADING, c.RELIABLE_QOS)
    yield p
    p.close()


def test_dp_setpoint_in_degrees_arrives(probe):
    proc = _run(['dp', '--north', '10', '--east', '5', '--heading-deg', '30'])
    assert probe.spin_until(lambda: probe.msgs[c.DP_SETPOINT], 20.0)
    assert proc.wait(timeout=20) == 0
    msg = probe.msgs[c.DP_SETPOINT][0]
    assert msg.header.frame_id == c.MAP_NED
    eta = c.pose_to_eta(msg)
    assert eta[0] == 10.0 and eta[1] == 5.0
    assert math.isclose(eta[2], math.radians(30.0), abs_tol=1e-12)


def test_heading_is_wrapped_and_nan_refused(probe):
    proc = _run(['heading', '--deg', '270'])
    assert probe.spin_until(lambda: probe.msgs[c.AUTOPILOT_HEADING], 20.0)
    assert proc.wait(timeout=20) == 0
    assert math.isclose(probe.msgs[c.AUTOPILOT_HEADING][0].data, -math.pi / 2, abs_tol=1e-12)
    bad = _run(['dp', '--north', 'nan', '--east', '0'])
    assert bad.wait(timeout=20) == 2
    assert 'finite' in bad.stderr.read()


def test_dp_setpoint_is_stamped_0_or_with_the_sim_time_of_clock(probe):
    """Issue 25 item 5: stamp 0 by default (as ``ros2 topic pub``), never the wall clock;
    with use_sim_time the ROS time of /clock (here 123.5 s, published by the probe)."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    proc = _run(['dp', '--north', '1', '--east', '2'])
    assert probe.spin_until(lambda: probe.msgs[c.DP_SETPOINT], 20.0)
    assert proc.wait(timeout=20) == 0
    st = probe.msgs[c.DP_SETPOINT][0].header.stamp
    assert (st.sec, st.nanosec) == (0, 0)
    clock = probe.node.create_publisher(Clock, '/clock', 10)
    probe.node.create_timer(0.05, lambda: clock.publish(Clock(clock=Time(sec=123,
                                                                         nanosec=500000000))))
    proc = _run(['dp', '--north', '3', '--east', '4', '--ros-args', '-p',
                 'use_sim_time:=true'])
    assert probe.spin_until(lambda: len(probe.msgs[c.DP_SETPOINT]) >= 2, 20.0)
    assert proc.wait(timeout=20) == 0
    st = probe.msgs[c.DP_SETPOINT][1].header.stamp
    assert (st.sec, st.nanosec) == (123, 500000000)


def test_setpoint_sent_during_a_recorded_sim_time_run_gives_the_scenario_p95(
        tmp_path, domain_id):
    """Issue 25 item 5, acceptance: dp_demo's loop in lockstep (45 s, the step to (10, 10,
    30 deg) at 20 s from the runner's timeline, real-time factor 3), a ``bag_recorder``
    with use_sim_time recording ground truth and dp/setpoint, and ``setpoint dp`` sending
    the step's setpoint once simulated time has passed 22 s. ``analyze`` of the recorder's
    bag (no run info: the setpoints from dp/setpoint, the CLI's stamped 0 and put at its
    receive time) reports the p95 position error of the runner's summary within 1 % over
    the same window (30-45 s), and no warning about a setpoint at a wall-clock time."""
    import json
    import signal
    import yaml
    from rosgraph_msgs.msg import Clock
    from support.rosutil import start_node
    from marine_gnc.nodes import analyze
    sc = yaml.safe_load((REPO / 'config' / 'scenarios' / 'dp_demo.yaml').read_text())
    sc.update({'name': 'dp_cli', 'duration': 45.0, 'real_time_factor': 3.0})
    sc['criteria'] = {'window': [30.0, 45.0], 'position_error_p95': 100.0}
    sc['nodes']['simulator'].pop('gnss_dropout_windows')
    path = tmp_path / 'dp_cli.yaml'
    path.write_text(yaml.safe_dump(sc))
    p = Probe(domain_id, 'clock_probe')
    p.listen(Clock, '/clock', 10)
    rec = start_node('bag_recorder', {'output': str(tmp_path / 'bag'), 'use_sim_time': True,
                                      'topics': ['ground_truth/odom', 'dp/setpoint'],
                                      'discovery_period': 0.2}, tmp_path)
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    run = subprocess.Popen([sys.executable, '-m', 'marine_gnc.nodes.scenario', str(path),
                            '--output', str(tmp_path / 'run'), '--quiet', '--no-plot'],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, start_new_session=True)
    try:
        def sim_t() -> float:
            msgs = p.msgs['/clock']
            return msgs[-1].clock.sec + msgs[-1].clock.nanosec * 1e-9 if msgs else 0.0
        p.spin_until(lambda: sim_t() > 22.0 or run.poll() is not None, 240.0)
        assert sim_t() > 22.0, f'the run did not reach 22 s: {run.poll()}'
        sent_at = sim_t()
        cli = _run(['dp', '--north', '10', '--east', '10', '--heading-deg', '30'])
        assert cli.wait(timeout=60) == 0, cli.stderr.read()
        out, _ = run.communicate(timeout=600)
        assert run.returncode in (0, 1), out[-2000:]
    finally:
        p.close()
        for proc in (run,):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        os.killpg(rec.pid, signal.SIGINT)
        rec.wait(timeout=30)
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    want = summary['dp']['position_error_p95']
    code = analyze.main([str(tmp_path / 'bag'), '-o', str(tmp_path / 'an'), '--quiet',
                         '--window', '30', '45'])
    s = json.loads((tmp_path / 'an' / 'summary.json').read_text())
    got = s['dp']['position_error_p95']
    note = next(n for n in s['notes'] if n.startswith('dp/setpoint:'))
    print(f'\nsetpoint dp sent at simulated {sent_at:.1f} s; scenario p95 {want:.4f} m, '
          f'analyze of the recorder bag p95 {got:.4f} m ({100 * (got / want - 1):+.2f} %); '
          f'{note}')
    assert code == 0
    assert abs(got - want) <= 0.01 * want
    # the CLI's setpoint (stamp 0) is timed by its receive time when the recorder got it; a
    # recorder discovered after the CLI sent (a loaded machine) has only the runner's, and
    # the p95 above must agree either way (the receive-time rule itself: test_analyze_player)
    if not note.startswith('dp/setpoint: 1 setpoint(s)'):
        assert "by the bag's receive time" in note, note
    assert not [n for n in s['notes'] if 'WARNING' in n and '1798' in n]
