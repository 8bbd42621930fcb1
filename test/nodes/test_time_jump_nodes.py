"""Issue 14 (acceptance 4 and 6, node side): a backwards clock jump and ``~/reset`` restart
every node's time line.

Each node runs with ``use_sim_time`` in this process beside a driver node that publishes
``/clock`` and the node's main input. At 100 s an input is accepted; the clock then jumps back
to 5 s (a restarted simulator, a looping bag): the node's ROS time-jump callback restarts its
loop (``Loop.time_jump``) and the next input, stamped 4.9 s, is accepted, not refused as
"out-of-order"; an older one after it still is (the stamp rule is back in force, from the new
time line). ``~/reset`` clears the stamp history the same way without a jump.
"""

from __future__ import annotations

import importlib

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from marine_gnc.nodes.common import sec_to_stamp
from support.rosutil import NodeHarness

pytestmark = pytest.mark.paced

#: node module -> (class, input topic, message type)
NODES = {
    'kalman_observer': ('KalmanObserver', 'imu/data', Imu),
    'passive_observer': ('PassiveObserverNode', 'imu/data', Imu),
    'dp_controller': ('DPController', 'state/odom', Odometry),
    'allocation': ('AllocationNode', 'control/tau', WrenchStamped),
    'autopilot': ('Autopilot', 'state/odom', Odometry),
    'los_guidance': ('LosGuidanceNode', 'state/odom', Odometry),
    'rrd_controller': ('RRDControllerNode', 'imu/data', Imu),
}
# (visualization draws the newest pose and has no stamp-order rule to restart)


def _message(msg_type, t: float):
    m = msg_type()
    m.header.stamp = sec_to_stamp(t)
    if msg_type is Imu:
        m.header.frame_id = 'imu_link'
        m.orientation.w = 1.0
        m.linear_acceleration.z = -9.81
    elif msg_type is Odometry:
        m.header.frame_id, m.child_frame_id = 'map_ned', 'base_link_frd'
        m.pose.pose.orientation.w = 1.0
    else:
        m.header.frame_id = 'base_link_frd'
    return m


class Harness(NodeHarness):
    """The node under test and a driver node (``helper``: /clock and the input)."""

    spin = NodeHarness.spin_until       # the name the tests below use

    def __init__(self, name: str, domain_id: int):
        cls_name, self.topic, self.msg_type = NODES[name]
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        cls = getattr(importlib.import_module(f'marine_gnc.nodes.{name}'), cls_name)
        self.node = cls(context=self.ctx,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.helper = rclpy.create_node(f'driver_{name}', context=self.ctx)
        self.clock = self.helper.create_publisher(Clock, '/clock', 10)
        self.pub = self.helper.create_publisher(self.msg_type, self.topic, 10)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.helper)
        self.spin_until(lambda: self.pub.get_subscription_count() > 0
                        and self.clock.get_subscription_count() > 0, 10.0)

    def set_clock(self, t: float) -> None:
        msg = Clock()
        msg.clock = sec_to_stamp(t)
        self.clock.publish(msg)
        assert self.spin(lambda: abs(self.node.now_sec() - t) < 1e-6), (
            f'node clock {self.node.now_sec()} did not follow /clock {t}')

    def refused(self) -> int:
        return sum(n for k, n in self.node.refused.items() if self.topic in k)

    def send(self, t: float) -> int:
        """Publish an input stamped t and return the node's refusals of that topic after it."""
        self.pub.publish(_message(self.msg_type, t))
        self.spin_for(0.3)
        return self.refused()


@pytest.fixture
def harness(request, domain_id):
    h = Harness(request.param, domain_id)
    yield h
    h.close()


@pytest.mark.parametrize('harness', sorted(NODES), indirect=True)
def test_backwards_clock_jump_restarts_the_time_line(harness):
    h = harness
    h.set_clock(100.0)
    r0 = h.send(99.9)
    assert h.send(99.0) == r0 + 1, 'an older stamp must be refused (the rule under test)'
    h.set_clock(5.0)
    assert h.spin(lambda: h.node.time_jumps == 1), 'no time-jump callback'
    assert h.send(4.9) == r0 + 1, f'{h.topic} at 4.9 s refused after the jump: {h.node.refused}'
    assert h.send(4.0) == r0 + 2, 'the stamp rule must hold again on the new time line'


#: every node with a ``~/reset`` service that takes stamped inputs (the simulator's resets
#: the plant: it has no input stamp rule)
RESET_NODES = ['allocation', 'autopilot', 'dp_controller', 'kalman_observer', 'los_guidance',
               'passive_observer', 'rrd_controller']


@pytest.mark.parametrize('harness', RESET_NODES, indirect=True)
def test_reset_service_clears_the_stamp_history(harness):
    h = harness
    h.set_clock(60.0)
    r0 = h.send(50.0)
    client = h.helper.create_client(Trigger, f'/{h.node.get_name()}/reset')
    assert client.wait_for_service(timeout_sec=5.0)
    fut = client.call_async(Trigger.Request())
    assert h.spin(fut.done)
    assert fut.result().success, fut.result().message
    assert h.send(40.0) == r0, f'{h.topic} at 40 s refused after ~/reset: {h.node.refused}'
    assert h.node.time_jumps == 0


@pytest.mark.parametrize('harness', ['dp_controller'], indirect=True)
def test_two_publishers_on_the_clock_are_named_once_not_a_restart_every_period(harness):
    """Two simulators on one ``/clock`` (a vessel namespaced without its clock, issue 25):
    the clock goes back every period. The node says so once, at WARN, naming both
    publishers, and keeps its time line: at most the first jump restarts it (it cannot
    yet be told from a restarted simulator), not one restart per period."""
    h = harness
    lines: list = []
    h.node.log = lambda level, text, throttle=0.0: lines.append((level, text))
    other = rclpy.create_node('second_simulator', context=h.ctx)
    h.ex.add_node(other)
    try:
        second = other.create_publisher(Clock, '/clock', 10)
        assert h.spin(lambda: h.node.count_publishers('/clock') == 2)
        h.set_clock(100.0)
        for k in range(40):          # the two clocks interleaved, 0.1 s periods
            for pub, t in ((second, 50.0 + 0.1 * k), (h.clock, 100.0 + 0.1 * k)):
                msg = Clock()
                msg.clock = sec_to_stamp(t)
                pub.publish(msg)
                h.spin_for(0.02)
        assert h.spin(lambda: h.node.time_jumps >= 20), h.node.time_jumps
    finally:
        h.ex.remove_node(other)
        other.destroy_node()
    told = [text for level, text in lines if 'publishers' in text]
    restarts = [text for _, text in lines if 'time line restarted' in text]
    print(f'\n{h.node.time_jumps} backwards jumps; WARN: {told}; restarts: {len(restarts)}')
    assert len(told) == 1 and [lv for lv, t in lines if t == told[0]] == ['warn']
    assert '/driver_dp_controller' in told[0] and '/second_simulator' in told[0]
    assert '-r /clock:=/<namespace>/clock' in told[0]
    assert len(restarts) <= 1
