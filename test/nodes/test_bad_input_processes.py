"""Acceptance 5 of issue 2: bad input across processes gets the documented behaviour.

The four DP nodes run as separate processes (free-running sim time, real-time factor 4). This
test's own node injects a NaN setpoint and a NaN GNSS fix, then stops the observer:
- the NaN setpoint is refused and counted by dp_controller; the vessel keeps its setpoint;
- the NaN fix is refused and counted by kalman_observer; no NaN estimate is published;
- with the observer gone, dp_controller publishes zero tau and reports ERROR on /diagnostics.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import pytest
from sensor_msgs.msg import NavSatFix

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

NODES = ('kalman_observer', 'dp_controller', 'allocation', 'simulator')


def _status(probe, node):
    return probe.status(node)


def _refused(probe, node, topic):
    st = _status(probe, node)
    if st is None:
        return 0
    return sum(int(v) for k, v in st[2].items() if k.startswith('refused') and topic in k)


@pytest.fixture(scope='module')
def stack(domain_id, tmp_path_factory):
    tmp = tmp_path_factory.mktemp('bad_input')
    procs = {}
    for name in NODES:
        params = {'use_sim_time': True} if name != 'simulator' else {
            'real_time_factor': 4.0, 'lockstep': False}
        procs[name] = start_node(name, params, tmp)
    probe = Probe(domain_id, 'bad_input_probe', use_sim_time=True)
    probe.listen(DiagnosticArray, c.DIAGNOSTICS, 100)
    probe.listen(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
    probe.listen(WrenchStamped, c.CONTROL_TAU, c.RELIABLE_QOS)
    pub_sp = probe.node.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
    pub_fix = probe.node.create_publisher(NavSatFix, c.GNSS, c.SENSOR_QOS)
    ok = probe.spin_until(lambda: len(probe.msgs[c.CONTROL_TAU]) > 50, 60.0)
    logs = {n: p.log_path for n, p in procs.items()}
    assert ok, 'loop did not close: ' + str({n: open(f).read()[-800:] for n, f in logs.items()})
    yield probe, procs, pub_sp, pub_fix
    for p in procs.values():
        stop(p)
    probe.close()


def test_nan_setpoint_is_refused(stack):
    probe, _, pub_sp, _ = stack
    before = _refused(probe, 'dp_controller', 'dp/setpoint')
    sp = c.make_pose([math.nan, 5.0, 0.0], probe.node.get_clock().now().to_msg())
    pub_sp.publish(sp)
    assert probe.spin_until(lambda: _refused(probe, 'dp_controller', 'dp/setpoint') > before,
                            15.0)
    probe.msgs[c.CONTROL_TAU].clear()
    probe.spin_until(lambda: len(probe.msgs[c.CONTROL_TAU]) > 20, 20.0)
    taus = [c.wrench_to_tau(m) for m in probe.msgs[c.CONTROL_TAU]]
    assert taus and all(c.finite(t) for t in taus)


def test_nan_gnss_fix_is_refused(stack):
    probe, _, _, pub_fix = stack
    before = _refused(probe, 'kalman_observer', 'gnss/fix')
    fix = NavSatFix()
    fix.header.frame_id = 'gnss_link'
    fix.latitude = math.nan
    fix.longitude = 10.4

    def sent_and_refused() -> bool:
        # the fix goes best effort, as a receiver's does: under a CPU hog three copies sent
        # once were all lost (an empty observer log); sent again until one is refused
        fix.header.stamp = probe.node.get_clock().now().to_msg()
        pub_fix.publish(fix)
        probe.spin_for(0.2)
        return _refused(probe, 'kalman_observer', 'gnss/fix') > before
    assert probe.spin_until(sent_and_refused, 15.0)
    probe.msgs[c.STATE_ODOM].clear()
    probe.spin_until(lambda: len(probe.msgs[c.STATE_ODOM]) > 20, 20.0)
    for m in probe.msgs[c.STATE_ODOM]:
        eta, nu = c.odom_to_eta_nu(m)      # raises on NaN
        assert c.finite(list(m.pose.covariance))


def test_stale_state_gives_zero_tau_and_error(stack):
    probe, procs, _, _ = stack
    assert stop(procs['kalman_observer']) == 0

    def zero_and_error():
        st = _status(probe, 'dp_controller')
        taus = probe.msgs[c.CONTROL_TAU][-3:]
        return (st is not None and st[0] == 2 and len(taus) == 3
                and all(abs(v) == 0.0 for m in taus for v in c.wrench_to_tau(m)))
    assert probe.spin_until(zero_and_error, 30.0), _status(probe, 'dp_controller')
