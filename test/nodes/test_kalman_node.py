"""kalman_observer in-process: own rclpy Context, SingleThreadedExecutor, a helper node.

Synthetic sensors of a vessel at rest at (N, E, psi) = (20 m, -8 m, 30 deg): GNSS fixes of the
antenna (lever arm from the vessel YAML) at 2 Hz and gyrocompass headings at 10 Hz in stamp
time, published as fast as the node answers.
"""

import math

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
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from marine_gnc.core.kinematics import Rz, ned_to_llh
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c
from marine_gnc.nodes.kalman_observer import KalmanObserver
from support.rosutil import NodeHarness

pytestmark = pytest.mark.paced

ETA = np.array([20.0, -8.0, math.radians(30.0)])
ANT = load_vessel().gnss_antenna


def fix_msg(t: float, p_ned, status=NavSatStatus.STATUS_FIX) -> NavSatFix:
    lat, lon, _ = ned_to_llh(p_ned[0], p_ned[1], 0.0, c.DEFAULT_DATUM_LAT, c.DEFAULT_DATUM_LON)
    m = NavSatFix()
    m.header.stamp = c.sec_to_stamp(t)
    m.header.frame_id = 'gnss_link'
    m.status.status = status
    m.latitude, m.longitude, m.altitude = math.degrees(lat), math.degrees(lon), 20.0
    return m


def imu_msg(t: float, psi: float, frame: str = c.IMU_FRD) -> Imu:
    m = Imu()
    m.header.stamp = c.sec_to_stamp(t)
    m.header.frame_id = frame
    yaw = psi if frame.endswith('_frd') else math.pi / 2 - psi     # REP-103 ENU yaw
    m.orientation = c.quat_msg(0.0, 0.0, yaw)
    return m


class Harness(NodeHarness):
    def __init__(self, domain_id: int, overrides=()):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        # a node on the wall clock fed small stamps: no clock mismatch ERROR
        self.node = KalmanObserver(context=self.ctx, parameter_overrides=[
            Parameter('clock_mismatch_lag', value=0.0), *overrides])
        h = self.helper = Node('kalman_test_helper', context=self.ctx)
        self.pub_gnss = h.create_publisher(NavSatFix, c.GNSS, c.SENSOR_QOS)
        self.pub_imu = h.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
        self.pub_tau = h.create_publisher(WrenchStamped, c.CONTROL_TAU, c.RELIABLE_QOS)
        self.odom: list[Odometry] = []
        self.bias: list[WrenchStamped] = []
        self.wave: list[PoseStamped] = []
        self.diags: list[DiagnosticStatus] = []
        h.create_subscription(Odometry, c.STATE_ODOM, self.odom.append, c.RELIABLE_QOS)
        h.create_subscription(WrenchStamped, c.STATE_BIAS, self.bias.append, c.RELIABLE_QOS)
        h.create_subscription(PoseStamped, c.STATE_WAVE, self.wave.append, c.RELIABLE_QOS)
        h.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 10)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.rng = np.random.default_rng(3)
        self.t = 10.0
        self.k = -1           # the first step carries a fix
        assert self.spin_until(lambda: self.pub_imu.get_subscription_count() > 0
                               and self.pub_gnss.get_subscription_count() > 0
                               and h.count_publishers(c.STATE_ODOM) > 0)

    def _on_diag(self, msg):
        self.diags += [s for s in msg.status if s.name.endswith('kalman_observer')]

    def antenna(self, eta=ETA) -> np.ndarray:
        return eta[:2] + (Rz(eta[2]) @ np.array([ANT[0], ANT[1], 0.0]))[:2]

    def step(self, gnss=True, offset=(0.0, 0.0), frame=c.IMU_FRD, wait=True):
        """One 10 Hz period: a fix every 5th (if ``gnss``), then the heading; wait for odom."""
        self.t += 0.1
        self.k += 1
        if gnss and self.k % 5 == 0:
            p = self.antenna() + 0.3 * self.rng.standard_normal(2) + np.asarray(offset)
            self.pub_gnss.publish(fix_msg(self.t, p))
            # the fix must be in before the IMU of the same stamp (best effort, own topic)
            self.spin_until(lambda: self.node.gnss_buffer or self.node.last_gnss_stamp
                            >= self.t - 1e-9, timeout=1.0)
        psi = ETA[2] + math.radians(0.1) * self.rng.standard_normal()
        n = len(self.odom)
        self.pub_imu.publish(imu_msg(self.t, psi, frame))
        # a fix is applied at the first IMU tick stamped after it: estimates from then on
        due = any(tb < self.t - 1e-9 for tb, _ in self.node.gnss_buffer)
        if wait and (self.node.kf.initialized or due):
            assert self.spin_until(lambda: len(self.odom) > n), 'no state/odom for imu/data'


@pytest.fixture
def harness(domain_id):
    h = Harness(domain_id)
    yield h
    h.close()


def _finite_msgs(h: Harness) -> bool:
    vals = []
    for m in h.odom:
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        vals += [p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z,
                 *m.pose.covariance, *m.twist.covariance]
    for m in h.bias:
        vals += [m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z]
    for m in h.wave:
        vals += [m.pose.position.x, m.pose.position.y, m.pose.orientation.z]
    return bool(np.all(np.isfinite(vals)))


def test_estimates_frames_and_values(harness):
    """state/odom, state/bias, state/wave_motion: frames, stamps, LF pose of the vessel."""
    h = harness
    for _ in range(4):                       # no fix yet: heading alone publishes nothing
        h.step(gnss=False, wait=False)
    h.spin_for(0.1)
    assert h.odom == []
    for _ in range(150):                     # 15 s of stamp time
        h.step()
    m = h.odom[-1]
    assert m.header.frame_id == 'map_ned' and m.child_frame_id == 'base_link_frd'
    assert c.stamp_to_sec(m.header.stamp) == pytest.approx(h.t, abs=1e-6)
    eta, nu = c.odom_to_eta_nu(m)
    # the antenna is 10 m aft and 2 m to starboard: a missing lever arm would be 10 m off
    assert np.hypot(*(eta[:2] - ETA[:2])) < 0.5
    assert abs(math.degrees(eta[2] - ETA[2])) < 0.3
    assert np.all(np.abs(nu[:2]) < 0.1)
    cov = np.array(m.pose.covariance).reshape(6, 6)
    assert cov[0, 0] > 0 and cov[1, 1] > 0 and cov[5, 5] > 0 and cov[2, 2] == 0
    assert np.array(m.twist.covariance).reshape(6, 6)[5, 5] > 0
    assert h.spin_until(lambda: h.bias and h.wave and h.bias[-1].header.stamp == m.header.stamp
                        == h.wave[-1].header.stamp)
    assert h.bias[-1].header.frame_id == 'map_ned'
    assert h.wave and h.wave[-1].header.frame_id == 'map_ned'
    assert _finite_msgs(h)
    assert sum(h.node.refused.values()) == 0
    assert h.node.kf.counters.position_accepted == 150 // 5


def test_bad_gnss_refused_counted_never_nan(harness):
    """NaN fix, no-fix status, NaN heading and out-of-order IMU: refused, counted, no NaN."""
    h = harness
    for _ in range(20):
        h.step()
    x0 = h.node.kf.x
    bad = fix_msg(h.t + 0.05, h.antenna())
    bad.latitude = float('nan')
    h.pub_gnss.publish(bad)
    h.pub_gnss.publish(fix_msg(h.t + 0.06, h.antenna(), status=NavSatStatus.STATUS_NO_FIX))
    assert h.spin_until(lambda: h.node.refused[c.GNSS] >= 2)
    np.testing.assert_array_equal(h.node.kf.x, x0)
    assert h.node.gnss_buffer == []
    nan_imu = imu_msg(h.t + 0.07, 0.0)
    nan_imu.orientation.z = float('nan')
    h.pub_imu.publish(nan_imu)
    h.pub_imu.publish(imu_msg(h.t - 0.5, ETA[2]))          # out of order
    assert h.spin_until(lambda: h.node.refused[c.IMU] >= 2)
    n = len(h.odom)
    for _ in range(10):
        h.step()
    assert len(h.odom) == n + 10
    assert _finite_msgs(h)
    assert h.node.refused[c.GNSS] == 2 and h.node.refused[c.IMU] == 2
    # the diagnostics carry the counters
    assert h.spin_until(lambda: any(
        {kv.key: kv.value for kv in s.values}.get('refused gnss/fix') == '2'
        for s in h.diags), timeout=3.0)


def test_outlier_gated_and_dropout_warns(harness):
    """A 50 m jump is gated out and counted; a GNSS dropout gives a dead-reckoning WARN."""
    h = harness
    for _ in range(100):
        h.step()
    eta_before = c.odom_to_eta_nu(h.odom[-1])[0]
    k_jump = 5 - h.k % 5
    for i in range(k_jump):
        h.step(offset=(50.0, 0.0) if i == k_jump - 1 else (0.0, 0.0))
    h.step()                                 # a fix is applied at the next IMU tick
    assert h.node.kf.counters.position_rejected == 1
    eta_after = c.odom_to_eta_nu(h.odom[-1])[0]
    assert np.hypot(*(eta_after[:2] - eta_before[:2])) < 0.3
    # dropout: 5 s of stamp time without fixes
    for _ in range(50):
        h.step(gnss=False)
    assert h.node.kf.dead_reckoning
    assert h.node.kf.position_age >= 5.0 - 1e-6

    def warned():
        return any(s.level == DiagnosticStatus.WARN and 'dead reckoning' in s.message
                   for s in h.diags)
    assert h.spin_until(warned, timeout=3.0)
    s = [s for s in h.diags if 'dead reckoning' in s.message][-1]
    vals = {kv.key: kv.value for kv in s.values}
    assert float(vals['position_age']) > 4.9 and vals['gnss_outliers'] == '1'
    eta_dr = c.odom_to_eta_nu(h.odom[-1])[0]
    assert np.hypot(*(eta_dr[:2] - ETA[:2])) < 1.0
    for _ in range(10):
        h.step()
    assert not h.node.kf.dead_reckoning
    assert _finite_msgs(h)


def test_enu_imu_and_late_fix(domain_id):
    """A REP-103 IMU (ENU/FLU, frame 'imu_link') gives the same heading; late fixes apply."""
    h = Harness(domain_id, overrides=[Parameter('gnss_max_latency', value=0.3)])
    try:
        for _ in range(63):                  # k = 0..62: the last fix came 0.2 s ago
            h.step(frame='imu_link')
        eta = c.odom_to_eta_nu(h.odom[-1])[0]
        assert abs(math.degrees(eta[2] - ETA[2])) < 0.3
        assert np.hypot(*(eta[:2] - ETA[:2])) < 0.7
        n_acc = h.node.kf.counters.position_accepted
        h.pub_gnss.publish(fix_msg(h.t - 0.1, h.antenna()))      # 0.1 s late: applied
        assert h.spin_until(lambda: h.node.kf.counters.position_accepted == n_acc + 1)
        h.pub_gnss.publish(fix_msg(h.t - 0.15, h.antenna()))     # older than the last fix
        assert h.spin_until(lambda: h.node.refused[c.GNSS] == 1)
        for _ in range(5):
            h.step(gnss=False, frame='imu_link')
        h.pub_gnss.publish(fix_msg(h.t - 0.4, h.antenna()))      # 0.4 s > 0.3 s: refused
        assert h.spin_until(lambda: h.node.refused[c.GNSS] == 2)
        assert h.node.kf.counters.position_accepted == n_acc + 1
    finally:
        h.close()


def test_parameters_validated_and_live_retune(harness):
    """An invalid tuning is refused with a reason; a valid one keeps the estimate."""
    h = harness
    for _ in range(30):
        h.step()
    x = h.node.kf.x
    res = h.node.set_parameters([Parameter('wave_std', value=[1.0, -1.0, 0.01])])
    assert not res[0].successful and 'wave_std' in res[0].reason
    res = h.node.set_parameters([Parameter('gate_probability', value=1.5)])
    assert not res[0].successful
    res = h.node.set_parameters([Parameter('wave_period', value=8.0)])
    assert res[0].successful
    np.testing.assert_array_equal(h.node.kf.x, x)
    assert h.node.kf.params.wave_period == 8.0
    h.step()


def test_tau_input_used_and_bad_tau_refused(harness):
    """control/tau becomes the filter input (X, Y, N); a NaN wrench is refused."""
    h = harness
    # an open-loop input here: nobody answers each estimate with a tau
    assert h.node.set_parameters([Parameter('sync_tau', value=False)])[0].successful
    for _ in range(10):
        h.step()
    h.pub_tau.publish(c.make_wrench(np.zeros(3), c.sec_to_stamp(h.t - 0.05)))
    h.pub_tau.publish(c.make_wrench(np.array([1e5, -2e4, 3e6]), c.sec_to_stamp(h.t)))
    assert h.spin_until(lambda: h.node.tau[0] == 1e5)
    np.testing.assert_array_equal(h.node.tau, [1e5, -2e4, 3e6])
    bad = c.make_wrench(np.array([1e5, 0.0, 0.0]), c.sec_to_stamp(h.t + 0.01))
    bad.wrench.force.y = float('nan')
    h.pub_tau.publish(bad)
    assert h.spin_until(lambda: h.node.refused[c.CONTROL_TAU] == 1)
    np.testing.assert_array_equal(h.node.tau, [1e5, -2e4, 3e6])
    u0 = h.node.kf.nu[0]
    for _ in range(10):                      # 1 s of 100 kN surge force accelerates
        h.step(gnss=False)
    assert h.node.kf.nu[0] > u0 + 0.5 * 1e5 / h.node.vessel.M[0, 0]
    assert _finite_msgs(h)


def test_achieved_tau_preferred_when_fresh(harness):
    """tau_source 'achieved': allocation/achieved_tau while fresh, else control/tau."""
    h = harness
    for _ in range(5):
        h.step()
    pub_ach = h.helper.create_publisher(WrenchStamped, c.ACHIEVED_TAU, c.RELIABLE_QOS)
    assert h.spin_until(lambda: pub_ach.get_subscription_count() > 0)
    # streams that began before the filter time (a stream's first tau is not used at its
    # own stamp: the start of a run must not depend on arrival order)
    h.pub_tau.publish(c.make_wrench(np.zeros(3), c.sec_to_stamp(h.t - 0.05)))
    pub_ach.publish(c.make_wrench(np.zeros(3), c.sec_to_stamp(h.t - 0.05)))
    assert h.spin_until(lambda: h.node.taus[c.ACHIEVED_TAU][1] == pytest.approx(h.t - 0.05)
                        and h.node.taus[c.CONTROL_TAU][1] == pytest.approx(h.t - 0.05))
    h.pub_tau.publish(c.make_wrench(np.array([1e5, 0.0, 0.0]), c.sec_to_stamp(h.t)))
    pub_ach.publish(c.make_wrench(np.array([6e4, 1e3, 2e5]), c.sec_to_stamp(h.t)))
    assert h.spin_until(lambda: h.node.taus[c.ACHIEVED_TAU][1] == pytest.approx(h.t)
                        and h.node.taus[c.CONTROL_TAU][1] == pytest.approx(h.t))
    np.testing.assert_array_equal(h.node.loop.tau_input(h.t + 0.1), [6e4, 1e3, 2e5])
    assert h.node.tau_used == c.ACHIEVED_TAU
    # the achieved tau goes stale first (tau_timeout 2 s): the command is used
    h.pub_tau.publish(c.make_wrench(np.array([1e5, 0.0, 0.0]), c.sec_to_stamp(h.t + 2.0)))
    assert h.spin_until(lambda: h.node.taus[c.CONTROL_TAU][1] == pytest.approx(h.t + 2.0))
    np.testing.assert_array_equal(h.node.loop.tau_input(h.t + 2.5), [1e5, 0.0, 0.0])
    assert h.node.tau_used == c.CONTROL_TAU
    np.testing.assert_array_equal(h.node.loop.tau_input(h.t + 10.0), [0.0, 0.0, 0.0])
    assert h.node.set_parameters([Parameter('tau_source', value='commanded')])[0].successful
    np.testing.assert_array_equal(h.node.loop.tau_input(h.t + 0.1), [1e5, 0.0, 0.0])
    assert not h.node.set_parameters([Parameter('tau_source', value='wind')])[0].successful


def test_sync_tau_holds_a_tick_until_its_tau_arrives(harness):
    """With sync_tau, an IMU tick waits for the tau answering the previous estimate."""
    h = harness
    for _ in range(10):
        h.step()
    h.pub_tau.publish(c.make_wrench(np.zeros(3), c.sec_to_stamp(h.t - 0.05)))
    h.pub_tau.publish(c.make_wrench(np.array([5e4, 0.0, 0.0]), c.sec_to_stamp(h.t)))
    assert h.spin_until(lambda: h.node.taus[c.CONTROL_TAU][1] == pytest.approx(h.t))
    h.step()                                  # tau for the previous estimate is in: runs
    n = len(h.odom)
    h.step(wait=False)                        # its tau (stamp h.t - 0.1) is missing: waits
    h.spin_for(0.3)
    assert len(h.odom) == n and h.node.pending is not None
    h.pub_tau.publish(c.make_wrench(np.array([5e4, 0.0, 0.0]), c.sec_to_stamp(h.t - 0.1)))
    assert h.spin_until(lambda: len(h.odom) == n + 1)
    assert c.stamp_to_sec(h.odom[-1].header.stamp) == pytest.approx(h.t)
    # a tau that never comes holds a tick only until the next IMU message
    h.step(wait=False)
    h.spin_for(0.2)
    assert len(h.odom) == n + 1
    h.step(wait=False)
    assert h.spin_until(lambda: len(h.odom) == n + 2)
    assert h.node.events['tau_sync_timeouts'] == 1
