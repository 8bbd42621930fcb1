"""dp_controller in-process: own rclpy Context, SingleThreadedExecutor, a helper node."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

from marine_gnc.nodes import common as c
from marine_gnc.nodes.dp_controller import DPController, bias_from_wrench
from support.rosutil import NodeHarness

pytestmark = pytest.mark.paced

TIMEOUT = 0.3     # state_timeout used here (s)


class Harness(NodeHarness):
    """The node under test plus a helper node that publishes inputs and records outputs."""

    def __init__(self, domain_id: int, overrides=()):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = DPController(context=self.ctx, parameter_overrides=[
            Parameter('state_timeout', value=TIMEOUT),
            # a node on the wall clock fed stamps from 100 s on: no clock mismatch ERROR
            Parameter('clock_mismatch_lag', value=0.0), *overrides])
        self.helper = Node('dp_test_helper', context=self.ctx)
        h = self.helper
        self.pub_odom = h.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        self.pub_sp = h.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
        self.pub_bias = h.create_publisher(WrenchStamped, c.STATE_BIAS, c.RELIABLE_QOS)
        self.taus: list[WrenchStamped] = []
        self.diags: list[DiagnosticStatus] = []
        h.create_subscription(WrenchStamped, c.CONTROL_TAU, self.taus.append, c.RELIABLE_QOS)
        h.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 10)
        self.enable = h.create_client(SetBool, 'dp/enable')
        self.reset = h.create_client(Trigger, '/dp_controller/reset')
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.t = 100.0
        self.spin_until(lambda: self.pub_odom.get_subscription_count() > 0
                        and self.helper.count_publishers(c.CONTROL_TAU) > 0)

    def _on_diag(self, msg):
        self.diags += [s for s in msg.status if s.name.endswith('dp_controller')]

    def odom(self, eta, nu=(0.0, 0.0, 0.0), dt=0.1, wait=True) -> WrenchStamped | None:
        """Publish one state (stamp advancing by dt) and wait for the tau it produces."""
        self.t += dt
        msg = c.make_odom(np.asarray(eta, float), np.asarray(nu, float), c.sec_to_stamp(self.t))
        n = len(self.taus)
        self.pub_odom.publish(msg)
        if not wait:
            self.spin_for(0.05)
            return None
        assert self.spin_until(lambda: len(self.taus) > n), 'no control/tau for a state'
        return self.taus[-1]

    def setpoint(self, north, east, heading):
        m = c.make_pose(np.array([north, east, heading]), c.sec_to_stamp(self.t))
        self.pub_sp.publish(m)
        self.spin_for(0.05)

    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=5.0)
        fut = client.call_async(request)
        assert self.spin_until(fut.done)
        return fut.result()


@pytest.fixture
def hx(domain_id):
    h = Harness(domain_id)
    yield h
    h.close()


def tau3(m: WrenchStamped) -> np.ndarray:
    return np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z])


def test_tau_on_every_state_with_its_stamp(hx):
    w = hx.odom([0.0, 0.0, 0.0])
    assert w.header.frame_id == c.BASE_FRD
    assert c.stamp_to_sec(w.header.stamp) == pytest.approx(hx.t)
    assert np.allclose(tau3(w), 0.0, atol=1e-6)     # holds the first position: no error
    hx.setpoint(10.0, -5.0, math.radians(30))
    for _ in range(30):
        w = hx.odom([0.0, 0.0, 0.0])
        assert c.stamp_to_sec(w.header.stamp) == pytest.approx(hx.t)
    tau = tau3(w)
    assert np.all(np.isfinite(tau))
    assert tau[0] > 0 and tau[1] < 0 and tau[2] > 0    # towards N, towards W, turn starboard
    assert w.wrench.force.z == 0.0 and w.wrench.torque.x == 0.0
    assert np.allclose(hx.node.setpoint, [10.0, -5.0, math.radians(30)])


def test_nan_inputs_refused(hx):
    hx.odom([1.0, 2.0, 0.3])
    hx.setpoint(5.0, 5.0, 0.0)
    before = hx.node.setpoint.copy()
    m = c.make_pose(np.array([5.0, 5.0, 0.0]), c.sec_to_stamp(hx.t))
    m.pose.position.x = float('nan')
    hx.pub_sp.publish(m)
    assert hx.spin_until(lambda: hx.node.refused[c.DP_SETPOINT] == 1)
    assert np.array_equal(hx.node.setpoint, before)
    # NaN state: refused, no tau
    n = len(hx.taus)
    bad = c.make_odom(np.array([np.nan, 0.0, 0.0]), np.zeros(3), c.sec_to_stamp(hx.t + 0.1))
    hx.pub_odom.publish(bad)
    assert hx.spin_until(lambda: hx.node.refused[c.STATE_ODOM] == 1)
    hx.spin_for(0.1)
    assert len(hx.taus) == n
    # out-of-order stamp: refused
    old = c.make_odom(np.zeros(3), np.zeros(3), c.sec_to_stamp(hx.t - 1.0))
    hx.pub_odom.publish(old)
    assert hx.spin_until(lambda: hx.node.refused[c.STATE_ODOM] == 2)
    # NaN bias: refused; the controller keeps working
    b = WrenchStamped()
    b.header.frame_id = c.MAP_NED
    b.wrench.force.x = float('inf')
    hx.pub_bias.publish(b)
    assert hx.spin_until(lambda: hx.node.refused[c.STATE_BIAS] == 1)
    w = hx.odom([1.0, 2.0, 0.3])
    assert np.all(np.isfinite(tau3(w)))


def test_stale_state_zero_tau_and_error(hx):
    hx.odom([3.0, 0.0, 0.0])                # held position ...
    hx.setpoint(0.0, 0.0, 0.0)              # ... then 3 m away from the setpoint
    for _ in range(20):
        w = hx.odom([3.0, 0.0, 0.0])
    assert abs(tau3(w)[0]) > 0
    n = len(hx.taus)
    # no more state: after state_timeout zero tau once per watchdog tick, ERROR diagnostics
    assert hx.spin_until(lambda: any(d.level == DiagnosticStatus.ERROR for d in hx.diags),
                         timeout=4.0)
    zeros = hx.taus[n:]
    assert len(zeros) >= 2
    assert all(np.all(tau3(z) == 0.0) for z in zeros)
    err = [d for d in hx.diags if d.level == DiagnosticStatus.ERROR][-1]
    assert 'stale' in err.message
    # fresh state returns: control resumes, diagnostics back to OK
    w = hx.odom([3.0, 0.0, 0.0])
    assert np.any(tau3(w) != 0.0)
    k = len(hx.diags)
    end = time.monotonic() + 3.0            # keep feeding past a diagnostics period
    while time.monotonic() < end and not (
            len(hx.diags) > k and hx.diags[-1].level == DiagnosticStatus.OK):
        hx.odom([3.0, 0.0, 0.0])
        hx.spin_for(0.05)
    assert len(hx.diags) > k and hx.diags[-1].level == DiagnosticStatus.OK
    assert 'running' in hx.diags[-1].message


def test_live_law_switch_and_gain_validation(hx):
    node = hx.node
    hx.odom([0.0, 0.0, 0.0])
    r = node.set_parameters([Parameter('law', value='lqr')])[0]
    assert r.successful
    assert node.law.name == 'lqr'
    w = hx.odom([0.5, 0.0, 0.0])
    assert tau3(w)[0] < 0                       # pushes back towards the held position
    r = node.set_parameters([Parameter('lqr.max_error', value=[1.0, 0.0, 0.1])])[0]
    assert not r.successful and 'positive' in r.reason
    assert node.law.name == 'lqr'
    r = node.set_parameters([Parameter('law', value='mpc')])[0]
    assert not r.successful
    r = node.set_parameters([Parameter('pid.wn', value=[0.1, float('nan'), 0.1])])[0]
    assert not r.successful
    r = node.set_parameters([Parameter('pid.kp', value=[1e5, -1.0, 1e8])])[0]
    assert not r.successful and 'positive definite' in r.reason and 'kept' in r.reason
    assert node.law.name == 'lqr' and node.p('law') == 'lqr'
    # an unstable design (negative damping; issue 17: stable ones with a Kd that is not
    # positive definite are accepted) is refused with the eigenvalue
    r = node.set_parameters_atomically([Parameter('law', value='pid'),
                                        Parameter('pid.kd', value=[-1e6, -1.5e6, -3e8])])
    assert not r.successful and 'pid design refused' in r.reason and 'unstable' in r.reason
    assert node.law.name == 'lqr' and node.p('law') == 'lqr'
    r = node.set_parameters([Parameter('law', value='pid'),
                             Parameter('pid.wn', value=[0.06, 0.06, 0.07])])[0]
    assert r.successful
    assert node.law.name == 'pid'
    assert np.allclose(node.law.Kp, node.vessel.M @ np.diag([0.06, 0.06, 0.07]) ** 2)
    r = node.set_parameters([Parameter('tau_max', value=[1e5, 1e5])])[0]
    assert not r.successful
    r = node.set_parameters([Parameter('tau_max', value=[1e3, 1e3, 1e5])])[0]
    assert r.successful
    w = hx.odom([5.0, 5.0, 0.5])
    assert np.all(np.abs(tau3(w)) <= [1e3, 1e3, 1e5])


def test_enable_disable_and_reset(hx):
    hx.odom([0.0, 0.0, 0.0])
    hx.setpoint(5.0, 0.0, 0.0)
    for _ in range(10):
        hx.odom([0.0, 0.0, 0.0])
    res = hx.call(hx.enable, SetBool.Request(data=False))
    assert res.success
    assert hx.spin_until(lambda: np.all(tau3(hx.taus[-1]) == 0.0))
    n = len(hx.taus)
    for _ in range(3):
        hx.odom([0.0, 0.0, 0.0], wait=False)
    assert len(hx.taus) == n                    # disabled: nothing published
    res = hx.call(hx.enable, SetBool.Request(data=True))
    assert res.success
    w = hx.odom([0.0, 0.0, 0.0])
    assert np.all(np.isfinite(tau3(w)))
    res = hx.call(hx.reset, Trigger.Request())
    assert res.success
    assert np.all(hx.node.law.z == 0.0)


def test_bias_frames():
    m = WrenchStamped()
    m.header.frame_id = 'map_ned'
    m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z = 1.0, 2.0, 3.0
    assert np.allclose(bias_from_wrench(m), [1.0, 2.0, 3.0])
    m.header.frame_id = 'map'
    assert np.allclose(bias_from_wrench(m), [2.0, 1.0, -3.0])
    m.header.frame_id = 'base_link_frd'
    with pytest.raises(ValueError):
        bias_from_wrench(m)


@pytest.mark.parametrize('law', ['pid', 'lqr'])
def test_closed_loop_through_node(domain_id, law):
    """The node's tau drives the vessel model to a setpoint: frames and signs end to end."""
    from marine_gnc.models.vessel import load_vessel
    vessel = load_vessel('supply_vessel')
    h = Harness(domain_id, overrides=[Parameter('law', value=law)])
    try:
        x = np.zeros(6)
        tau_act = np.zeros(3)
        dt = 0.2
        lag = math.exp(-dt / 2.0)
        w = h.odom(x[:3], x[3:], dt=dt)
        h.setpoint(5.0, 3.0, math.radians(20))
        for _ in range(int(150 / dt)):
            tau = tau3(w)
            x = vessel.step(x, tau_act, np.array([0.2, 0.1]), dt)
            tau_act = tau + (tau_act - tau) * lag
            w = h.odom(x[:3], x[3:], dt=dt)
        e = x[:3] - [5.0, 3.0, math.radians(20)]
        assert math.hypot(e[0], e[1]) < 0.5
        assert abs(math.degrees(e[2])) < 1.0
    finally:
        h.close()
