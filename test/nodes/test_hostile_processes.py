"""Issue 24, items 1-3 across processes: one hostile message never stops or steers the vessel.

The four DP nodes run as separate processes (free-running sim time, real-time factor 2); this
test's probe node (on sim time) injects, one at a time, and measures on the simulator's
ground truth:

1. one ``imu/data``, one ``gnss/fix`` and one ``control/tau`` copied from the live stream
   with the stamp +1000 s: each refused as a future stamp (counted on /diagnostics), the
   observer keeps publishing ``state/odom`` at its rate (>= 90 % of 10 Hz in simulated time)
   and the vessel stays within 1 m of where it was;
2. a setpoint 1e12 m away, then the hold setpoint 4 s later: the far one refused with the
   reason (``max_setpoint_distance``), the vessel within 1 m;
3. setpoints in unknown frames (``map_NED``, ``mapned``, ``base_link``, ``odom``,
   ``base_link_frd``): refused with the frame named, the setpoint unchanged, the vessel
   within 0.5 m (its mean position over 5 s, 10 s after, against the 5 s before: the
   wave-frequency motion averaged out; taken as ENU the setpoint would move it 5 m).

The figures are printed (``pytest -s``).
"""

from __future__ import annotations

import copy

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import Imu, NavSatFix

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

NODES = ('kalman_observer', 'dp_controller', 'allocation', 'simulator')
RTF = 2.0
AHEAD = 1000.0


def _values(probe, node) -> dict:
    st = probe.status(node)
    return {} if st is None else st[2]


def _count(probe, node, key) -> int:
    return int(_values(probe, node).get(key, 0))


def _position(probe) -> np.ndarray:
    m = probe.msgs[c.GT_ODOM][-1]
    return np.array([m.pose.pose.position.x, m.pose.pose.position.y])


def _mean_position(probe, seconds: float) -> np.ndarray:
    """Mean ground-truth [N, E] over the last ``seconds`` of simulated time (the
    wave-frequency motion averaged out)."""
    msgs = probe.msgs[c.GT_ODOM]
    t_end = c.stamp_to_sec(msgs[-1].header.stamp)
    pts = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in msgs
           if c.stamp_to_sec(m.header.stamp) > t_end - seconds]
    return np.mean(pts, axis=0)


def _sim(probe) -> float:
    return probe.node.get_clock().now().nanoseconds * 1e-9


@pytest.fixture(scope='module')
def stack(domain_id, tmp_path_factory):
    tmp = tmp_path_factory.mktemp('hostile')
    procs = {}
    for name in NODES:
        params = {'use_sim_time': True} if name != 'simulator' else {
            'real_time_factor': RTF, 'lockstep': False}
        procs[name] = start_node(name, params, tmp)
    probe = Probe(domain_id, 'hostile_probe', use_sim_time=True)
    probe.listen(DiagnosticArray, c.DIAGNOSTICS, 100)
    probe.listen(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
    probe.listen(Odometry, c.GT_ODOM, c.GROUND_TRUTH_QOS)
    probe.listen(Imu, c.IMU, c.SENSOR_QOS)
    probe.listen(NavSatFix, c.GNSS, c.SENSOR_QOS)
    probe.listen(WrenchStamped, c.CONTROL_TAU, c.RELIABLE_QOS)
    pubs = {c.IMU: probe.node.create_publisher(Imu, c.IMU, c.SENSOR_QOS),
            c.GNSS: probe.node.create_publisher(NavSatFix, c.GNSS, c.SENSOR_QOS),
            c.CONTROL_TAU: probe.node.create_publisher(WrenchStamped, c.CONTROL_TAU,
                                                       c.RELIABLE_QOS)}
    try:        # the processes stop also when the loop does not close (no orphan on the domain)
        ok = probe.spin_until(lambda: len(probe.msgs[c.CONTROL_TAU]) > 50
                              and probe.msgs[c.GNSS], 90.0)
        logs = {n: p.log_path for n, p in procs.items()}
        assert ok, 'loop did not close: ' + str({n: open(f).read()[-800:]
                                                 for n, f in logs.items()})
        # let the hold settle (integral action against the current) before measuring
        t0 = _sim(probe)
        probe.spin_until(lambda: _sim(probe) - t0 > 60.0, 60.0 / RTF + 30.0)
        yield probe, procs, pubs
    finally:
        for p in procs.values():
            stop(p)
        probe.close()


def _hold_window(probe, seconds: float) -> tuple[float, float, int]:
    """Spin for ``seconds`` of simulated time; (largest distance from the start (m),
    simulated seconds, state/odom messages received)."""
    p0 = _position(probe)
    t0 = _sim(probe)
    n0 = len(probe.msgs[c.STATE_ODOM])
    worst = 0.0
    while _sim(probe) - t0 < seconds:
        probe.spin_for(0.2)
        worst = max(worst, float(np.hypot(*(_position(probe) - p0))))
    return worst, _sim(probe) - t0, len(probe.msgs[c.STATE_ODOM]) - n0


def test_baseline_hold_without_injection(stack):
    """The same window with nothing injected: the figure the others compare with."""
    probe, _, _ = stack
    worst, dt, n = _hold_window(probe, 20.0)
    print(f'\nbaseline: state/odom {n / dt:.1f} Hz over {dt:.1f} sim s, vessel within '
          f'{worst:.3f} m')
    assert n / dt >= 9.0 and worst < 1.0


@pytest.mark.parametrize('topic,node', [(c.IMU, 'kalman_observer'),
                                        (c.GNSS, 'kalman_observer'),
                                        (c.CONTROL_TAU, 'allocation')])
def test_one_message_stamped_1000_s_ahead_is_refused(stack, topic, node):
    probe, _, pubs = stack
    key = f'future stamps {topic}'
    before = _count(probe, node, key)
    msg = copy.deepcopy(probe.msgs[topic][-1])
    t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 + AHEAD
    msg.header.stamp = c.sec_to_stamp(t)
    pubs[topic].publish(msg)
    worst, dt, n = _hold_window(probe, 20.0)
    refused = _count(probe, node, key) - before
    rate = n / dt
    print(f'\n{topic} +{AHEAD:.0f} s: {refused} refused as future, state/odom {rate:.1f} Hz '
          f'over {dt:.1f} sim s, vessel within {worst:.3f} m')
    assert refused == 1
    assert rate >= 9.0
    assert worst < 1.0
    level = probe.status(node)[0]
    assert level < 2 or 'clock mismatch' not in probe.status(node)[1]


def test_a_wall_clock_stamp_is_a_clock_mismatch(stack):
    """Inputs stamped with the wall clock (a driver on the wall clock, the node on sim
    time): every one refused, ERROR 'clock mismatch' on /diagnostics; the loop goes on."""
    probe, _, pubs = stack
    msg = copy.deepcopy(probe.msgs[c.GNSS][-1])
    import time
    for k in range(8):      # back to back: a driver on the wall clock
        msg.header.stamp = c.sec_to_stamp(time.time() + 0.1 * k)
        pubs[c.GNSS].publish(msg)
    n = len(probe.msgs[c.DIAGNOSTICS])

    def reported():
        return [(c.diag_level(st), st.message) for arr in probe.msgs[c.DIAGNOSTICS][n:]
                for st in arr.status if st.name.endswith('/kalman_observer')
                and 'clock mismatch' in st.message]
    assert probe.spin_until(reported, 10.0)
    level, text = reported()[0]
    print(f'\nkalman_observer: level {level}: {text}')
    assert level == 2 and 'gnss/fix' in text
    worst, dt, n = _hold_window(probe, 5.0)
    assert n / dt >= 9.0 and worst < 1.0


UNKNOWN_FRAMES = ('map_NED', 'mapned', 'base_link', 'odom', 'base_link_frd')


def test_setpoints_in_unknown_frames_are_refused(stack):
    """x = 5 m in a frame outside the documented list: refused with the frame named (no
    silent ENU), the vessel holds within 0.5 m."""
    from geometry_msgs.msg import PoseStamped
    probe, _, _ = stack
    pub = probe.node.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    before = sum(int(v) for k, v in _values(probe, 'dp_controller').items()
                 if k == f'refused {c.DP_SETPOINT}')
    n = len(probe.msgs[c.DIAGNOSTICS])
    p0 = _mean_position(probe, 5.0)
    sp0 = _values(probe, 'dp_controller').get('setpoint')
    for frame in UNKNOWN_FRAMES:
        pub.publish(c.make_pose([5.0, 0.0, 0.0], c.sec_to_stamp(_sim(probe)), frame_id=frame))
        probe.spin_for(0.1)
    _, dt, _ = _hold_window(probe, 10.0)
    worst = float(np.hypot(*(_mean_position(probe, 5.0) - p0)))
    texts = [st.message for arr in probe.msgs[c.DIAGNOSTICS][n:] for st in arr.status
             if st.name.endswith('/dp_controller')]
    refused = int(_values(probe, 'dp_controller').get(f'refused {c.DP_SETPOINT}', 0)) - before
    print(f'\nsetpoints in {len(UNKNOWN_FRAMES)} unknown frames: {refused} refused, mean '
          f'position moved {worst:.3f} m after {dt:.1f} sim s')
    assert refused == len(UNKNOWN_FRAMES)
    assert any('unknown world frame' in t for t in texts)
    assert _values(probe, 'dp_controller').get('setpoint') == sp0
    assert worst < 0.5


# --------------------------------------------------------------------------- parameters
@pytest.mark.parametrize('args,name,near', [
    (['-p', 'state_timout:=2.0'], 'state_timout', 'state_timeout'),
    (['-p', 'referense.v_max:=1.0'], 'referense.v_max', 'reference.v_max'),
])
def test_an_unknown_override_is_refused_at_start(args, name, near):
    """A typo in a -p name: one line naming it and the closest declared name, exit 2."""
    import os
    import subprocess
    import sys
    from support.rosutil import REPO
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.dp_controller', '--ros-args',
                           *args], capture_output=True, text=True, timeout=60, env=env,
                          stdin=subprocess.DEVNULL)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    print('\n' + '\n'.join(lines))
    assert proc.returncode == 2
    assert len(lines) == 1 and repr(name) in lines[0] and repr(near) in lines[0]


# --------------------------------------------------------------------------- setpoints
def _hold_setpoint(probe) -> np.ndarray:
    """dp_controller's current setpoint [N, E, psi] (from /diagnostics)."""
    n, e, h = _values(probe, 'dp_controller')['setpoint'].split(',')
    return np.array([float(n), float(e), np.radians(float(h.split()[0]))])


def _setpoint_pub(probe):
    from geometry_msgs.msg import PoseStamped
    pub = probe.node.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    return pub


def _spin_sim(probe, seconds: float) -> None:
    t0 = _sim(probe)
    probe.spin_until(lambda: _sim(probe) - t0 >= seconds, seconds / RTF + 30.0)


def test_a_far_setpoint_then_the_hold_setpoint_is_refused_and_held(stack):
    """1e12 m, then the hold setpoint 4 s later: the far one refused with the reason, the
    vessel within 1 m (mean over 5 s) of the hold point 30 s on."""
    probe, _, _ = stack
    pub = _setpoint_pub(probe)
    hold = _hold_setpoint(probe)
    key = f'refused {c.DP_SETPOINT}'
    before = int(_values(probe, 'dp_controller').get(key, 0))
    n = len(probe.msgs[c.DIAGNOSTICS])
    pub.publish(c.make_pose([1e12, 1e12, 0.0], c.sec_to_stamp(_sim(probe))))
    _spin_sim(probe, 4.0)
    pub.publish(c.make_pose(hold, c.sec_to_stamp(_sim(probe))))
    _spin_sim(probe, 30.0)
    off = float(np.hypot(*(_mean_position(probe, 5.0) - hold[:2])))
    refused = int(_values(probe, 'dp_controller').get(key, 0)) - before
    texts = [st.message for arr in probe.msgs[c.DIAGNOSTICS][n:] for st in arr.status
             if st.name.endswith('/dp_controller')]
    print(f'\n1e12 m setpoint: {refused} refused, vessel {off:.3f} m from the hold point')
    assert refused == 1
    assert any('max_setpoint_distance' in t for t in texts)
    assert off < 1.0


def test_a_500_m_setpoint_corrected_after_4_s_comes_back(stack):
    """500 m to the north-east, the hold setpoint 4 s later: back within 2 m (mean over
    5 s) 60 s after the correction."""
    probe, _, _ = stack
    pub = _setpoint_pub(probe)
    hold = _hold_setpoint(probe)
    far = hold + np.array([500.0 / np.sqrt(2.0), 500.0 / np.sqrt(2.0), 0.0])
    pub.publish(c.make_pose(far, c.sec_to_stamp(_sim(probe))))
    _spin_sim(probe, 4.0)
    pub.publish(c.make_pose(hold, c.sec_to_stamp(_sim(probe))))
    worst = 0.0
    t0 = _sim(probe)
    while _sim(probe) - t0 < 60.0:
        probe.spin_for(0.2)
        worst = max(worst, float(np.hypot(*(_position(probe) - hold[:2]))))
    off = float(np.hypot(*(_mean_position(probe, 5.0) - hold[:2])))
    print(f'\n500 m corrected after 4 s: furthest {worst:.3f} m, {off:.3f} m from the hold '
          'point 60 s after the correction')
    assert off < 2.0


def test_a_tau_10_ms_ahead_does_not_lock_out_the_controller(stack):
    """A copy of the controller's latest tau stamped 10 ms ahead of the *next* one (one
    period + 10 ms; within the tolerance: taken): the controller's own tau of that period,
    which arrives after it with a smaller stamp, and the later ones are not refused."""
    probe, _, pubs = stack
    key = f'refused {c.CONTROL_TAU}'
    before = int(_values(probe, 'allocation').get(key, 0))
    for _ in range(5):
        msg = copy.deepcopy(probe.msgs[c.CONTROL_TAU][-1])
        msg.header.stamp = c.sec_to_stamp(c.stamp_to_sec(msg.header.stamp) + 0.11)
        pubs[c.CONTROL_TAU].publish(msg)
        _spin_sim(probe, 1.0)
    n = len(probe.msgs[c.DIAGNOSTICS])
    probe.spin_until(lambda: len(probe.msgs[c.DIAGNOSTICS]) > n + 8, 10.0)
    refused = int(_values(probe, 'allocation').get(key, 0)) - before
    print(f'\n5 taus 10 ms ahead: {refused} of the controller\'s taus refused')
    assert refused == 0


# --------------------------------------------------------------------------- floods
FLOOD = '''
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Imu
kind, rate, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = rclpy.create_node('flood')
last = []
if kind == 'imu':
    node.create_subscription(Imu, 'imu/data', lambda m: last[:1].__len__() or last.append(m),
                             qos_profile_sensor_data)
    pub = node.create_publisher(Imu, 'imu/data', qos_profile_sensor_data)
else:
    last.append(PoseStamped())
    last[0].header.frame_id = 'map_ned'
    last[0].pose.orientation.w = 1.0
    pub = node.create_publisher(PoseStamped, 'dp/setpoint',
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
give_up = time.monotonic() + 30.0
while (not last or pub.get_subscription_count() == 0) and time.monotonic() < give_up:
    rclpy.spin_once(node, timeout_sec=0.01)
t0 = time.monotonic()
k = 0
while time.monotonic() - t0 < seconds:
    burst = int((time.monotonic() - t0) * rate) - k
    for _ in range(max(0, min(burst, 200))):
        pub.publish(last[0])
        k += 1
    if burst <= 0:
        time.sleep(0.0005)
print(k, flush=True)
'''


def _cpu_s(pid: int) -> float:
    """CPU time (user + system, s) of process ``pid`` so far."""
    import os
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _rss_kb(pid: int) -> int:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


# a 10 kHz publisher loads a core itself: with the CPU hogs, one at a time, last
@pytest.mark.alone
@pytest.mark.parametrize('kind,node', [('imu', 'kalman_observer'), ('setpoint', 'dp_controller')])
def test_a_10_khz_flood_for_20_s_keeps_the_commands(stack, kind, node):
    """A 10 kHz flood (copies of the live IMU message; or the hold setpoint) for 20 s: the
    loop keeps at least 95 % of its commands (per simulated control period) and the flooded
    node's memory returns within 10 MB."""
    import os
    import subprocess
    import sys
    from sensor_msgs.msg import JointState
    from support.rosutil import REPO
    probe, procs, _ = stack
    if c.ACTUATOR_COMMAND not in probe.msgs:
        probe.listen(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
    rss0 = _rss_kb(procs[node].pid)
    cpu0 = _cpu_s(procs[node].pid)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    flood = subprocess.Popen([sys.executable, '-c', FLOOD, kind, '10000', '20'], env=env,
                             stdout=subprocess.PIPE, text=True)
    try:
        probe.spin_for(3.0)                 # the flood's start-up (discovery)
        n0 = len(probe.msgs[c.ACTUATOR_COMMAND])
        t0 = _sim(probe)
        while flood.poll() is None:
            probe.spin_for(0.1)
        t1 = _sim(probe)
        n1 = len(probe.msgs[c.ACTUATOR_COMMAND])
        sent = int(flood.stdout.read().strip() or 0)
    finally:
        if flood.poll() is None:
            flood.kill()
    cpu = _cpu_s(procs[node].pid) - cpu0
    probe.spin_for(3.0)
    rss1 = _rss_kb(procs[node].pid)
    share = (n1 - n0) / ((t1 - t0) / 0.1)
    held = _count(probe, node, f'held {c.DP_SETPOINT}')
    print(f'\n{kind} flood: {sent} messages in 20 s ({sent / 20:.0f} Hz); commands '
          f'{n1 - n0} in {t1 - t0:.1f} sim s ({100 * share:.1f} % of the periods); '
          f'{node} RSS {rss0 / 1024:.1f} -> {rss1 / 1024:.1f} MB, CPU {cpu:.1f} s; held past '
          f'the side budget: {held}')
    assert sent > 0.5 * 10000 * 20 * 0.8
    assert share >= 0.95
    assert rss1 - rss0 < 10 * 1024
    if kind == 'setpoint':      # the state -> tau path first: most setpoints held unread
        assert held > 1000, (held, sent)
