"""Fault injection across processes (issue 8): the four DP nodes as separate processes,
free-running sim time at real-time factor 4, the set point 10 m N, 10 m E, 30 deg.

Each case states the fault, the expected behaviour and the bound:
- the observer process crashes (SIGKILL) and is restarted;
- a burst of IMU messages with out-of-order and repeated stamps;
- parameter abuse on the controller, the observer and the allocation.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

NODES = ('kalman_observer', 'dp_controller', 'allocation', 'simulator')
SETPOINT = (10.0, 10.0, math.radians(30.0))


def _status(probe, node):
    return probe.status(node)


def _params(node):
    return {'use_sim_time': True} if node != 'simulator' else {
        'real_time_factor': 4.0, 'lockstep': False}


@pytest.fixture(scope='module')
def stack(domain_id, tmp_path_factory):
    tmp = tmp_path_factory.mktemp('node_faults')
    procs = {n: start_node(n, _params(n), tmp) for n in NODES}
    probe = Probe(domain_id, 'fault_probe', use_sim_time=True)
    probe.listen(DiagnosticArray, c.DIAGNOSTICS, 100)
    probe.listen(WrenchStamped, c.CONTROL_TAU, c.RELIABLE_QOS)
    probe.listen(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
    probe.listen(Odometry, c.GT_ODOM, c.SENSOR_QOS)
    pub_sp = probe.node.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
    ok = probe.spin_until(lambda: len(probe.msgs[c.CONTROL_TAU]) > 20, 60.0)
    assert ok, 'loop did not close: ' + str({n: p.log_path.read_text()[-600:]
                                            for n, p in procs.items()})
    pub_sp.publish(c.make_pose(SETPOINT, probe.node.get_clock().now().to_msg()))
    # settle: about 150 s simulated at RTF 4
    probe.spin_until(lambda: _err(probe) is not None and _err(probe) < 0.5
                     and probe.node.get_clock().now().nanoseconds > 160e9, 90.0)
    yield probe, procs, tmp
    for p in procs.values():
        stop(p)
    probe.close()


def _err(probe):
    gt = probe.msgs[c.GT_ODOM]
    if not gt:
        return None
    p = gt[-1].pose.pose.position
    return math.hypot(p.x - SETPOINT[0], p.y - SETPOINT[1])


def test_observer_crash_makes_the_controller_safe_and_it_resumes(stack):
    """Fault: kalman_observer is killed (SIGKILL, no goodbye) and restarted 10 s (sim)
    later. Expected: dp_controller sees state/odom go stale (state_timeout 1 s), commands
    zero tau and reports ERROR; the restarted observer initializes from the next fix and the
    controller resumes with fresh estimates. Bound: zero tau + ERROR within 3 s (sim) of the
    crash; the first estimate within 2 s of the restart (the next fix), non-zero tau on the
    first estimate's period and OK again; the vessel stays within 3 m of the set point
    throughout (10 s of zero thrust in current and wind). Sim time is paused while the new
    process starts, so the outage does not depend on how fast the machine imports Python."""
    probe, procs, tmp = stack
    clock = probe.node.get_clock
    procs['kalman_observer'].kill()
    procs['kalman_observer'].wait()
    t_kill = clock().now().nanoseconds * 1e-9

    def safe():
        st = _status(probe, 'dp_controller')
        taus = probe.msgs[c.CONTROL_TAU][-3:]
        return (st is not None and st[0] == 2 and len(taus) == 3
                and all(v == 0.0 for m in taus for v in c.wrench_to_tau(m)))
    assert probe.spin_until(safe, 30.0), _status(probe, 'dp_controller')
    t_safe = clock().now().nanoseconds * 1e-9
    assert t_safe - t_kill < 3.0
    probe.spin_until(lambda: clock().now().nanoseconds * 1e-9 > t_kill + 10.0, 30.0)
    n_odom = len(probe.msgs[c.STATE_ODOM])
    # hold sim time while the new process starts (seconds of wall time for the imports),
    # so that the outage is the stated 10 s and not the machine's start-up time
    assert _set(probe, 'simulator', {'paused': True})[0].successful
    try:
        procs['kalman_observer'] = start_node('kalman_observer', _params('kalman_observer'),
                                              tmp)
        assert probe.spin_until(lambda: probe.node.count_subscribers(c.IMU) >= 1
                                and probe.node.count_publishers(c.STATE_ODOM) >= 1, 60.0)
        # its parameter service answering is a proxy for its endpoints being matched too
        assert _set(probe, 'kalman_observer', {'imu_timeout': 1.0})[0].successful
        probe.spin_for(2.0)
    finally:
        assert _set(probe, 'simulator', {'paused': False})[0].successful
    t_restart = clock().now().nanoseconds * 1e-9

    def estimating():
        return len(probe.msgs[c.STATE_ODOM]) > n_odom
    assert probe.spin_until(estimating, 60.0)
    t_first = c.stamp_to_sec(probe.msgs[c.STATE_ODOM][n_odom].header.stamp)

    def resumed():
        taus = probe.msgs[c.CONTROL_TAU][-3:]
        return len(taus) == 3 and any(v != 0.0 for m in taus for v in c.wrench_to_tau(m))
    assert probe.spin_until(resumed, 60.0), _status(probe, 'dp_controller')
    t_resumed = c.stamp_to_sec(probe.msgs[c.CONTROL_TAU][-3].header.stamp)
    assert probe.spin_until(lambda: _status(probe, 'dp_controller')[0] == 0, 10.0)
    probe.spin_until(lambda: clock().now().nanoseconds * 1e-9 > t_resumed + 20.0, 30.0)
    since = [m for m in probe.msgs[c.GT_ODOM]
             if c.stamp_to_sec(m.header.stamp) >= t_kill]
    worst = max(math.hypot(m.pose.pose.position.x - SETPOINT[0],
                           m.pose.pose.position.y - SETPOINT[1]) for m in since)
    print(f'observer crash: safe after {t_safe - t_kill:.1f} s, first estimate '
          f'{t_first - t_restart:.1f} s after the restart, control resumed '
          f'{t_resumed - t_first:.1f} s after it; outage {t_first - t_kill:.1f} s; worst '
          f'position error {worst:.2f} m')
    assert t_first - t_restart < 2.0, procs['kalman_observer'].log_path.read_text()[-2000:]
    assert t_resumed - t_first < 0.15
    assert worst < 3.0


def test_imu_burst_with_bad_stamps_is_refused(stack):
    """Fault: a burst of 200 IMU messages within 0.4 s, with stamps 5 s in the past (out of
    order), repeated stamps and NaN orientation. Expected: kalman_observer refuses each
    with its reason and counts it; its estimates stay finite and continue at the normal
    rate. Bound: every published estimate finite, the refusal counter grows, the loop keeps
    running (state/odom keeps arriving)."""
    probe, _, _ = stack
    pub = probe.node.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 1, 20.0)
    probe.spin_for(0.5)
    now = probe.node.get_clock().now().nanoseconds * 1e-9
    for k in range(200):
        m = Imu()
        m.header.frame_id = c.IMU_FRD
        m.header.stamp = c.sec_to_stamp(now - 5.0 + (k % 3) * 0.01)
        m.orientation = c.quat_msg(0.0, 0.0, 0.5)
        if k % 4 == 0:
            m.orientation.w = math.nan
        pub.publish(m)
        if k % 5 == 4:
            probe.spin_for(0.01)     # the sensor QoS keeps the last 5: a burst in 5s
    n0 = len(probe.msgs[c.STATE_ODOM])

    def refused():
        st = _status(probe, 'kalman_observer')
        return st is not None and sum(int(v) for k, v in st[2].items()
                                      if k.startswith('refused') and 'imu' in k) >= 50
    assert probe.spin_until(refused, 20.0), _status(probe, 'kalman_observer')
    assert probe.spin_until(lambda: len(probe.msgs[c.STATE_ODOM]) > n0 + 20, 20.0)
    for m in probe.msgs[c.STATE_ODOM][n0:]:
        c.odom_to_eta_nu(m)          # raises on NaN


def _set(probe, node, params, attempts: int = 5):
    """Set parameters through the node's service; a request sent before the service's
    endpoints have matched is lost (DDS), so an unanswered call is sent again."""
    cli = probe.node.create_client(SetParameters, f'/{node}/set_parameters')
    try:
        assert cli.wait_for_service(timeout_sec=10.0)
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        for _ in range(attempts):
            fut = cli.call_async(req)
            if probe.spin_until(fut.done, 4.0):
                return fut.result().results
        raise AssertionError(f'{node}/set_parameters did not answer')
    finally:
        probe.node.destroy_client(cli)


@pytest.mark.parametrize('node, params', [
    ('dp_controller', {'pid.wn': [-0.1, 0.08, 0.08]}),
    ('dp_controller', {'pid.kp': [1.0, 2.0, 3.0, 4.0, -5.0, 6.0, 7.0, 8.0, -9.0]}),
    ('dp_controller', {'pid.zeta': [1.0, 1.0]}),
    ('dp_controller', {'law': 'magic'}),
    ('kalman_observer', {'position_std': -0.3}),
    ('kalman_observer', {'wave_std': [1.0, math.nan, 0.01]}),
    ('allocation', {'weights': [1.0, 2.0]}),
])
def test_parameter_abuse_is_refused_without_a_change(stack, node, params):
    """Fault: negative gains, a non-positive-definite gain matrix, wrong lengths, NaN, an
    unknown law. Expected: the parameter service refuses with a reason, the value stays,
    and the loop goes on. Bound: refused; tau keeps flowing and finite."""
    probe, _, _ = stack
    results = _set(probe, node, params)
    assert results and not results[0].successful
    assert results[0].reason
    n0 = len(probe.msgs[c.CONTROL_TAU])
    assert probe.spin_until(lambda: len(probe.msgs[c.CONTROL_TAU]) > n0 + 10, 20.0)
    taus = np.array([c.wrench_to_tau(m) for m in probe.msgs[c.CONTROL_TAU][n0:]])
    assert np.isfinite(taus).all()
    print(f'{node} {params}: refused: {results[0].reason}')
