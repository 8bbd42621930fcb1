"""allocation node in-process: own rclpy Context, SingleThreadedExecutor, a helper node."""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c
from marine_gnc.nodes.allocation import AllocationNode, actuator_name
from support.rosutil import NodeHarness

pytestmark = pytest.mark.paced

TIMEOUT = 0.4       # tau_timeout used here (s)
LAYOUT = load_vessel('supply_vessel').layout
TAU = np.array([5e4, 2e4, 1e6])


class Harness(NodeHarness):
    """The node under test plus a helper node that publishes inputs and records outputs."""

    def __init__(self, domain_id: int, overrides=()):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = AllocationNode(context=self.ctx, parameter_overrides=[
            Parameter('tau_timeout', value=TIMEOUT), *overrides])
        self.helper = Node('allocation_test_helper', context=self.ctx)
        h = self.helper
        self.pub_tau = h.create_publisher(WrenchStamped, c.CONTROL_TAU, c.RELIABLE_QOS)
        self.pub_health = h.create_publisher(DiagnosticArray, c.ACTUATOR_HEALTH, c.RELIABLE_QOS)
        self.cmds: list[JointState] = []
        self.achieved: list[WrenchStamped] = []
        self.diags: list[DiagnosticStatus] = []
        self.mirror: list[Float64] = []
        h.create_subscription(JointState, c.ACTUATOR_COMMAND, self.cmds.append, c.RELIABLE_QOS)
        h.create_subscription(WrenchStamped, c.ACHIEVED_TAU, self.achieved.append,
                              c.RELIABLE_QOS)
        h.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 10)
        h.create_subscription(Float64, 'thrusters/azimuth_port/thrust', self.mirror.append,
                              c.RELIABLE_QOS)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.t = 100.0
        assert self.spin_until(lambda: self.pub_tau.get_subscription_count() > 0
                               and self.pub_health.get_subscription_count() > 0
                               and self.helper.count_publishers(c.ACTUATOR_COMMAND) > 0)

    def _on_diag(self, msg):
        self.diags += [s for s in msg.status if s.name.endswith('allocation')]

    def tau(self, tau, dt=0.1, wait=True, frame=c.BASE_FRD) -> JointState | None:
        """Publish one tau (stamp advancing by dt) and wait for the command it produces."""
        self.t += dt
        msg = c.make_wrench(np.asarray(tau, float), c.sec_to_stamp(self.t), frame)
        n, m = len(self.cmds), len(self.achieved)
        self.pub_tau.publish(msg)
        if not wait:
            self.spin_for(0.2)
            return None
        assert self.spin_until(lambda: len(self.cmds) > n and len(self.achieved) > m), \
            'no actuators/command for a tau'
        return self.cmds[-1]

    def health(self, levels: dict, prefix: str = '') -> None:
        arr = DiagnosticArray()
        for name in LAYOUT.names:
            st = DiagnosticStatus()
            st.name = f'{prefix}{name}'
            st.level = levels.get(name, DiagnosticStatus.OK)
            arr.status.append(st)
        self.pub_health.publish(arr)
        self.spin_for(0.1)


@pytest.fixture
def hx(domain_id):
    h = Harness(domain_id)
    yield h
    h.close()


def tau_of(js: JointState) -> np.ndarray:
    """[X, Y, N] of a command, computed from its thrusts and angles."""
    i = [LAYOUT.index(n) for n in js.name]
    thrust = np.zeros(LAYOUT.n)
    angle = np.zeros(LAYOUT.n)
    thrust[i] = js.effort
    angle[i] = js.position
    return LAYOUT.tau(thrust, angle)


def tau3(m: WrenchStamped) -> np.ndarray:
    return np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z])


def assert_meets(js, tau):
    scale = np.array([1e6, 1e6, 4e7])
    np.testing.assert_allclose(tau_of(js) / scale, np.asarray(tau) / scale, atol=1e-6)


def test_tau_in_command_out(hx):
    js = hx.tau(TAU)
    assert list(js.name) == LAYOUT.names
    assert c.stamp_to_sec(js.header.stamp) == pytest.approx(hx.t)
    assert_meets(js, TAU)
    for k, t in enumerate(LAYOUT.thrusters):
        assert abs(js.effort[k]) <= t.max_thrust
        assert t.thrust_from_speed(js.velocity[k]) == pytest.approx(js.effort[k], abs=1e-6)
    ach = hx.achieved[-1]
    assert ach.header.frame_id == c.BASE_FRD
    assert c.stamp_to_sec(ach.header.stamp) == pytest.approx(hx.t)
    np.testing.assert_allclose(tau3(ach), TAU, rtol=1e-6, atol=1e-3)
    # Repeated taus stay met (inside the rate limits), stamps follow the taus.
    for _ in range(3):
        js = hx.tau(TAU)
        assert_meets(js, TAU)
        assert c.stamp_to_sec(js.header.stamp) == pytest.approx(hx.t)


def test_flu_tau_is_converted(hx):
    js = hx.tau([5e4, -2e4, -1e6], frame='base_link')
    assert_meets(js, TAU)


def test_failed_actuator_zero_from_next_command(hx):
    hx.tau(TAU)
    i = LAYOUT.index('azimuth_port')
    assert hx.cmds[-1].effort[i] > 0.0
    hx.health({'azimuth_port': DiagnosticStatus.ERROR}, prefix='thrusters: ')
    js = hx.tau(TAU)
    assert js.effort[i] == 0.0 and js.velocity[i] == 0.0
    # The others take over as fast as their rate limits allow, then meet tau again.
    for _ in range(30):
        js = hx.tau(TAU)
        assert js.effort[i] == 0.0
    assert_meets(js, TAU)
    hx.health({'azimuth_port': DiagnosticStatus.STALE})
    assert hx.tau(TAU).effort[i] == 0.0
    hx.health({})
    for _ in range(5):
        js = hx.tau(TAU)
    assert js.effort[i] > 0.0
    assert_meets(js, TAU)


def test_failed_actuators_parameter(hx):
    hx.node.set_parameters([Parameter('failed_actuators', value=['bow_tunnel_1'])])
    js = hx.tau(TAU)
    assert js.effort[0] == 0.0
    assert_meets(js, TAU)
    res = hx.node.set_parameters([Parameter('failed_actuators', value=['nope'])])[0]
    assert not res.successful and 'unknown' in res.reason


def test_nan_and_out_of_order_refused(hx):
    hx.tau(TAU)
    n = len(hx.cmds)
    assert hx.tau([math.nan, 0.0, 0.0], wait=False) is None
    assert hx.tau([math.inf, 0.0, 0.0], wait=False) is None
    assert len(hx.cmds) == n
    assert hx.node.refused[c.CONTROL_TAU] == 2
    assert hx.tau(TAU, dt=-1.0, wait=False) is None      # older stamp
    assert hx.node.refused[c.CONTROL_TAU] == 3
    hx.t += 1.0
    js = hx.tau(TAU)
    assert all(math.isfinite(v) for v in list(js.effort) + list(js.position))
    assert_meets(js, TAU)


def test_timeout_zero_thrust_once_and_error(hx):
    hx.tau(TAU)
    n = len(hx.cmds)
    assert hx.spin_until(lambda: len(hx.cmds) > n, timeout=3.0)
    zero = hx.cmds[-1]
    assert list(zero.effort) == [0.0] * LAYOUT.n
    hx.spin_for(TIMEOUT * 2)
    assert len(hx.cmds) == n + 1            # once
    assert hx.spin_until(lambda: hx.diags and hx.diags[-1].level == DiagnosticStatus.ERROR,
                         timeout=3.0)
    assert 'zero thrust' in hx.diags[-1].message
    js = hx.tau(TAU)             # ramps from zero again, within the rate limits
    assert np.all(np.abs(js.effort) <= np.array([t.rate_limit * 0.1 + 1e-6
                                                 for t in LAYOUT.thrusters]))


def test_infeasible_tau_warns(hx):
    big = np.array([5e6, 0.0, 0.0])
    hx.tau(big)
    js = hx.tau(big)
    for k, t in enumerate(LAYOUT.thrusters):
        assert abs(js.effort[k]) <= t.max_thrust * (1 + 1e-9)
    assert tau3(hx.achieved[-1])[0] < 2e6
    level, message, values = hx.node.diagnostic_status()   # before the tau timeout
    assert level == DiagnosticStatus.WARN and 'capability' in message
    assert float(values['tau_achieved'].split(',')[0]) < 2e6
    assert hx.node.infeasible >= 2


def test_pinv_method_and_parameter_checks(hx):
    assert hx.node.set_parameters([Parameter('method', value='pinv')])[0].successful
    js = hx.tau(TAU)
    assert_meets(js, TAU)
    res = hx.node.set_parameters([Parameter('weights', value=[1.0, 2.0])])[0]
    assert not res.successful and '4 values' in res.reason
    res = hx.node.set_parameters([Parameter('method', value='magic')])[0]
    assert not res.successful
    assert hx.node.set_parameters([Parameter('weights', value=[1.0, 1.0, 2.0, 2.0]),
                                   Parameter('method', value='qp')])[0].successful
    assert hx.node.alloc.weights.tolist() == [1.0, 1.0, 2.0, 2.0]
    assert_meets(hx.tau(TAU), TAU)


def test_per_actuator_mirrors(hx):
    assert hx.node.set_parameters([Parameter('publish_per_actuator', value=True)])[0].successful
    hx.spin_until(lambda: hx.helper.count_publishers('thrusters/azimuth_port/thrust') > 0)
    hx.spin_for(0.2)
    js = hx.tau(TAU)
    assert hx.spin_until(lambda: len(hx.mirror) > 0)
    assert hx.mirror[-1].data == pytest.approx(js.effort[LAYOUT.index('azimuth_port')])


def test_actuator_name_forms():
    assert actuator_name('bow_tunnel_1') == 'bow_tunnel_1'
    assert actuator_name('thrusters: bow_tunnel_1') == 'bow_tunnel_1'
