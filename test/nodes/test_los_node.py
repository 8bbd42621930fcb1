"""los_guidance across processes: a route published from the command line, replaced mid-run.

The node runs as its own process (``python -m marine_gnc.nodes.los_guidance``); the routes
come from short-lived command-line processes (a small rclpy script: ``ros2 topic pub`` is not
installed here); the test feeds ``state/odom`` and reads the guidance outputs.
"""

import json
import math
import os
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64, Int32

from marine_gnc.nodes import common as c
from marine_gnc.nodes.los_guidance import ACTIVE_LEG, LosGuidanceNode, path_to_waypoints
from support.rosutil import REPO, NodeHarness, Probe, route_msg, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

#: publish one nav_msgs/Path (reliable, transient local) like ``ros2 topic pub --once``
ROUTE_PUB = r'''
import json, sys, time
import rclpy
from rclpy.node import Node
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from marine_gnc.nodes import common as c
route, frame = json.loads(sys.argv[1]), sys.argv[2]
rclpy.init()
node = Node('route_pub')
pub = node.create_publisher(Path, c.WAYPOINTS, c.LATCHED_QOS)
msg = Path()
msg.header.frame_id = frame
msg.header.stamp = node.get_clock().now().to_msg()
for north_or_x, east_or_y in route:
    ps = PoseStamped()
    ps.header = msg.header
    ps.pose.position.x, ps.pose.position.y = float(north_or_x), float(east_or_y)
    ps.pose.orientation.w = 1.0
    msg.poses.append(ps)
t_end = time.monotonic() + 10.0
while pub.get_subscription_count() == 0 and time.monotonic() < t_end:
    rclpy.spin_once(node, timeout_sec=0.05)
pub.publish(msg)
t_end = time.monotonic() + 0.5
while time.monotonic() < t_end:
    rclpy.spin_once(node, timeout_sec=0.05)
print('route published' if pub.get_subscription_count() else 'no subscriber')
node.destroy_node()
rclpy.shutdown()
'''

POS = np.array([10.0, 5.0, 0.3])       # craft at N 10 m, E 5 m
DELTA = 20.0


def publish_route(route, frame='map_ned') -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.Popen([sys.executable, '-c', ROUTE_PUB, json.dumps(route), frame],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Feeder(Probe):
    """The test's side: state/odom at 20 Hz (wall timer), records the guidance outputs."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'los_probe')
        for topic in (c.AUTOPILOT_HEADING, c.AUTOPILOT_SPEED, c.CROSS_TRACK_ERROR):
            self.listen(Float64, topic, c.RELIABLE_QOS)
        self.listen(Int32, ACTIVE_LEG, c.RELIABLE_QOS)
        self.diags = []
        self.node.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._diag, 10)
        self.pub = self.node.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        self.t = 100.0
        self.feeding = True
        self.node.create_timer(0.05, self._odom)

    def _diag(self, msg):
        self.diags += [s for s in msg.status if s.name.endswith('los_guidance')]

    def _odom(self):
        if self.feeding:
            self.t += 0.05
            self.pub.publish(c.make_odom(POS, np.array([2.0, 0.0, 0.0]),
                                         c.sec_to_stamp(self.t)))

    def last(self, topic):
        m = self.msgs[topic]
        return m[-1].data if m else None

    def heading(self):
        return self.last(c.AUTOPILOT_HEADING)

    def wait_for(self, topic, value, tol=1e-9, timeout=10.0) -> bool:
        return self.spin_until(lambda: self.last(topic) is not None
                               and abs(self.last(topic) - value) <= tol, timeout)


@pytest.fixture
def feeder(domain_id):
    f = Feeder(domain_id)
    yield f
    f.close()


def test_route_from_command_line_replaced_mid_run_heading_follows(feeder, tmp_path):
    """Acceptance 4: two routes from command-line processes; the heading follows each."""
    proc = start_node('los_guidance', {
        'method': 'lookahead', 'lookahead': DELTA, 'acceptance_radius': 5.0, 'speed': 2.0,
        'state_timeout': 0.5}, tmp_path)
    try:
        f = feeder
        assert f.spin_until(lambda: f.pub.get_subscription_count() > 0, 20.0), \
            proc.log_path.read_text()
        # no route yet: WARN, nothing published
        assert f.spin_until(lambda: any(s.message.startswith('no route') for s in f.diags), 5)
        assert f.heading() is None
        # route A, North-going, NED frame: chi_d = -atan(e / Delta), e = 5 m to starboard
        pa = publish_route([[0.0, 0.0], [100.0, 0.0]])
        want_a = -math.atan(5.0 / DELTA)
        assert f.wait_for(c.AUTOPILOT_HEADING, want_a, timeout=20.0)
        assert pa.wait(timeout=20) == 0, pa.stderr.read()
        assert f.wait_for(c.CROSS_TRACK_ERROR, 5.0)
        assert f.wait_for(c.AUTOPILOT_SPEED, 2.0)
        assert f.wait_for(ACTIVE_LEG, 1)
        # route B replaces it mid-run, given in ENU ("map": x East): East-going in NED
        pb = publish_route([[0.0, 0.0], [100.0, 0.0]], frame='map')
        want_b = math.pi / 2 + math.atan(10.0 / DELTA)      # 10 m to port of the new path
        assert f.wait_for(c.AUTOPILOT_HEADING, want_b, timeout=20.0)
        assert pb.wait(timeout=20) == 0
        assert f.wait_for(c.CROSS_TRACK_ERROR, -10.0)
        # a route with NaN is refused: route B stays
        n_before = len(f.msgs[c.AUTOPILOT_HEADING])
        pn = publish_route([[0.0, 0.0], [float('nan'), 5.0]])
        assert pn.wait(timeout=20) == 0
        assert f.spin_until(lambda: len(f.msgs[c.AUTOPILOT_HEADING]) > n_before + 20, 5.0)
        assert f.heading() == pytest.approx(want_b)
        assert f.spin_until(lambda: any(
            kv.key == 'refused guidance/waypoints' and kv.value == '1'
            for s in f.diags for kv in s.values), 5.0)
        # state lost: the last heading is held (re-published) and /diagnostics says ERROR
        f.feeding = False
        f.diags.clear()
        assert f.spin_until(lambda: any(c.diag_level(s) == 2 for s in f.diags), 5.0)
        n_before = len(f.msgs[c.AUTOPILOT_HEADING])
        assert f.spin_until(lambda: len(f.msgs[c.AUTOPILOT_HEADING]) >= n_before + 2, 5.0)
        held = f.msgs[c.AUTOPILOT_HEADING][n_before:]
        assert all(m.data == pytest.approx(want_b) for m in held)
    finally:
        assert stop(proc) == 0, proc.log_path.read_text()


def _setpoint_has_route() -> bool:
    from marine_gnc.nodes import setpoint
    return hasattr(setpoint, 'route_path')


SETPOINT_CMD = [sys.executable, '-m', 'marine_gnc.nodes.setpoint']


@pytest.mark.skipif(not _setpoint_has_route(), reason='setpoint has no "route" sub-command yet')
def test_route_from_the_setpoint_cli(feeder, tmp_path):
    """Acceptance 4 with the ``setpoint`` helper: ``setpoint route N,E N,E ...``."""
    proc = start_node('los_guidance', {'lookahead': DELTA, 'acceptance_radius': 5.0,
                                       'speed': 0.0}, tmp_path)
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    try:
        f = feeder
        assert f.spin_until(lambda: f.pub.get_subscription_count() > 0, 20.0)
        cli = subprocess.Popen(SETPOINT_CMD + ['route', '0,0', '100,0'], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert f.wait_for(c.AUTOPILOT_HEADING, -math.atan(5.0 / DELTA), timeout=20.0)
        assert cli.wait(timeout=20) == 0, cli.stderr.read()
        cli = subprocess.Popen(SETPOINT_CMD + ['route', '0,0', '0,100'], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert f.wait_for(c.AUTOPILOT_HEADING, math.pi / 2 + math.atan(10.0 / DELTA),
                          timeout=20.0)
        assert cli.wait(timeout=20) == 0
        assert not f.msgs[c.AUTOPILOT_SPEED]           # speed 0: not published
        bad = subprocess.run(SETPOINT_CMD + ['route', '0,0', 'nan,1'], env=env,
                             capture_output=True, text=True, timeout=20)
        assert bad.returncode == 2 and 'finite' in bad.stderr
    finally:
        assert stop(proc) == 0, proc.log_path.read_text()


def _autopilot_has_los_backstepping() -> bool:
    from marine_gnc.nodes import autopilot
    return 'los_backstepping' in autopilot.NODE_LAWS


def _start(name, params, tmp, remap=()):
    """Like rosutil.start_node, with remappings."""
    import yaml
    pf = tmp / f'params_{name}.yaml'
    pf.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    args = [sys.executable, '-m', f'marine_gnc.nodes.{name}', '--ros-args', '--params-file',
            str(pf)]
    for r in remap:
        args += ['-r', r]
    proc = subprocess.Popen(args, env=env, stdout=open(tmp / f'{name}.log', 'w'),
                            stderr=subprocess.STDOUT, start_new_session=True)
    proc.log_path = tmp / f'{name}.log'
    return proc


@pytest.mark.skipif(not _autopilot_has_los_backstepping(),
                    reason='autopilot node has no los_backstepping law yet')
def test_cs2_spath_across_processes(domain_id, tmp_path):
    """simulator (CS2, lockstep, the book's initial state) + autopilot + los_guidance with
    their CS2 defaults (``vessel`` only: los_backstepping, enclosure LOS, R = acceptance = L,
    0.1 m/s; config/vessels/cybership2_nominal.yaml ``defaults``): the S-path route from a
    parameter, every waypoint in order, converged on the run-out."""
    from marine_gnc.core.config import load_yaml, resolve
    s = load_yaml(resolve('scenarios', 'cs2_spath'))
    x0 = s['initial']['eta']
    remap = ['state/odom:=ground_truth/odom']
    procs = [
        _start('simulator', {
            'vessel': s['vessel'], 'initial_position': x0[:2], 'initial_heading': x0[2],
            'initial_speed': s['initial']['nu'][0], 'lockstep': True, 'paused': True,
            'real_time_factor': 1000.0, 'step_size': 0.05, 'control_period': 0.1},
            tmp_path),
        _start('autopilot', {'vessel': s['vessel'], 'use_sim_time': True}, tmp_path, remap),
        _start('los_guidance', {
            'vessel': s['vessel'], 'use_sim_time': True,
            'waypoints': [float(v) for p in s['route'] for v in p]}, tmp_path, remap),
    ]
    p = Probe(domain_id, 'cs2_probe')
    p.listen(Int32, ACTIVE_LEG, c.RELIABLE_QOS)
    p.listen(Float64, c.CROSS_TRACK_ERROR, c.RELIABLE_QOS)
    try:
        # start simulated time once every node and the probe are on the graph
        node = p.node
        assert p.spin_until(lambda: node.count_publishers(ACTIVE_LEG) > 0
                            and node.count_publishers(c.ACTUATOR_COMMAND) > 0
                            and node.count_subscribers(c.GT_ODOM) >= 2, 60.0)
        client = AsyncParameterClient(node, 'simulator')
        assert client.wait_for_services(timeout_sec=30.0)
        fut = client.set_parameters([Parameter('paused', value=False)])
        assert p.spin_until(fut.done, 30.0) and fut.result().results[0].successful
        legs = p.msgs[ACTIVE_LEG]
        done = p.spin_until(lambda: legs and legs[-1].data == -1, 180.0)
        logs = '\n'.join(pr.log_path.read_text()[-1500:] for pr in procs)
        assert done, logs
        seq = [legs[0].data] + [b.data for a, b in zip(legs, legs[1:]) if b.data != a.data]
        assert seq == list(range(len(s['route']))) + [-1]
        p.spin_for(3.0)                 # the run-out past the last waypoint
        assert abs(p.msgs[c.CROSS_TRACK_ERROR][-1].data) < 0.05
    finally:
        p.close()
        codes = [stop(pr) for pr in procs]
    assert codes == [0, 0, 0]


# ---------------------------------------------------------------------------- in-process
class Harness(NodeHarness):
    def __init__(self, domain_id, overrides=()):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = LosGuidanceNode(context=self.ctx, parameter_overrides=list(overrides))
        self.helper = Node('los_helper', context=self.ctx)
        self.pub_odom = self.helper.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        self.pub_route = self.helper.create_publisher(Path, c.WAYPOINTS, c.LATCHED_QOS)
        self.heading = []
        self.helper.create_subscription(Float64, c.AUTOPILOT_HEADING,
                                        lambda m: self.heading.append(m.data), c.RELIABLE_QOS)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.helper)
        self.t = 10.0
        self.spin_until(lambda: self.pub_odom.get_subscription_count() > 0)

    def odom(self, n, e, psi=0.0):
        self.t += 0.1
        k = len(self.heading)
        self.pub_odom.publish(c.make_odom(np.array([n, e, psi]), np.zeros(3),
                                          c.sec_to_stamp(self.t)))
        self.spin_until(lambda: len(self.heading) > k, 2.0)


_path = route_msg          # the name the assertions below use


def test_path_conversion_and_frames():
    assert path_to_waypoints(_path([[1, 2], [3, 4]])).tolist() == [[1, 2], [3, 4]]
    assert path_to_waypoints(_path([[1, 2], [3, 4]], 'map')).tolist() == [[2, 1], [4, 3]]
    with pytest.raises(ValueError, match='world frame'):
        path_to_waypoints(_path([[1, 2]], 'base_link_frd'))


def test_approach_first_single_waypoint_and_finish(domain_id):
    h = Harness(domain_id, [Parameter('approach_first', value=True),
                            Parameter('lookahead', value=10.0),
                            Parameter('acceptance_radius', value=2.0),
                            Parameter('waypoints', value=[0.0, 50.0])])
    try:
        # the route waits for the first state, then runs from the craft to the waypoint
        h.odom(0.0, 0.0)
        assert h.node.guidance.route is not None
        assert h.heading[-1] == pytest.approx(math.pi / 2)
        h.odom(0.0, 49.0)                       # inside the circle: finished
        assert h.node.guidance.finished
        assert h.heading[-1] == pytest.approx(math.pi / 2)
        # a repeated waypoint is dropped, an empty Path is refused and the route kept
        h.pub_route.publish(_path([]))
        assert h.spin_until(lambda: h.node.refused[c.WAYPOINTS] == 1)
        assert h.node.guidance.finished
        h.pub_route.publish(_path([[100.0, 49.0], [100.0, 49.0]]))
        assert h.spin_until(lambda: not h.node.guidance.finished)
        assert h.node.guidance.route.n_legs == 1   # craft -> (100, 49)
        h.odom(0.0, 49.0)
        assert h.heading[-1] == pytest.approx(0.0, abs=1e-12)
        res = h.node.set_parameters([Parameter('acceptance_radius', value=0.0)])
        assert not res[0].successful and '> 0' in res[0].reason
    finally:
        h.close()
