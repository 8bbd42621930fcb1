"""The golden runs of ``test/support/golden.py``: regression against the recording,
determinism here.

1. Regression: the seeded lockstep loops of ``golden.LOOPS`` and ``golden.SCENARIOS`` (DP
   with every observer and the pid, lqr, backstepping, pd_bias and wopc laws; the
   container-ship heading autopilot; RRD in waves; AUV depth; the dp_demo and
   separation_principle scenarios), every node in its own process, give the recorded ground
   truth, actuator commands and control tau within :func:`golden.tolerance` (a stored float
   result is compared with a stated tolerance, never bitwise: other CPUs round otherwise).
2. Determinism, bitwise: the same DP loop on the loop objects in this process
   (``runs.dp_stack``) equals the four-process run just made, to the last bit; the sensor
   inputs and tau of the dp_demo run just recorded, replayed (paced) into a fresh
   ``kalman_observer`` process, give that run's estimates, and its estimates, bias and
   setpoint replayed into a fresh ``dp_controller`` give its control tau, bit for bit.
"""

from __future__ import annotations

import pytest

from support import golden
from marine_gnc import bags
from marine_gnc.bags import BagReader

pytestmark = [pytest.mark.slow, pytest.mark.repro]


#: cs2_spath is recorded but not compared: across processes it is not repeatable, before the
#: refactor as after it (autopilot/heading from los_guidance races ground_truth/odom at the
#: autopilot within a lockstep period; an unstamped Float64 cannot be paired by stamp). During
#: the refactor the old and new guidance shells were fed its recorded ground truth in-process
#: and gave bitwise equal outputs (1500 of 1500).
COMPARED = [n for n in golden.LOOPS if n != 'cs2_spath'] + list(golden.SCENARIOS)
IN_PROCESS = [n for n in COMPARED if n in golden.SCENARIOS
              or 'dp_controller' in golden.LOOPS[n]['nodes']]
LIVE = 'scenario_dp_demo_pid'


@pytest.fixture(scope='module')
def live_dp_demo(tmp_path_factory):
    """The dp_demo golden scenario run here across processes: (arrays, its bag)."""
    tmp = tmp_path_factory.mktemp('live')
    return golden.run_scenario(LIVE, tmp), tmp / LIVE / 'bag'


@pytest.mark.parametrize('name', COMPARED)
def test_golden_run_matches_the_recording(name, domain_id, tmp_path, request):
    if name == LIVE:
        got = request.getfixturevalue('live_dp_demo')[0]
    elif name in golden.SCENARIOS:
        got = golden.run_scenario(name, tmp_path)
    else:
        got = golden.run_loop(name, domain_id, tmp_path)
    bad = golden.compare(name, got)
    print(f'\n{name}: {", ".join(f"{k} {v.shape}" for k, v in got.items())}: '
          f'{bad or "within tolerance"} (worst {golden.worst(name, got):.2g} of it)')
    assert bad == []
    if name in IN_PROCESS:
        one = golden.run_in_process(name)      # it also keeps signals the probe does not
        same = golden.bitwise(got, {k: one[k] for k in got})
        print(f'{name} in one process: {same or "bitwise equal"}')
        assert same == []


def _replay(domain_id, tmp_path, bag, node, params, topics, pace, echo, echo_type):
    """Play ``topics`` of ``bag`` into a fresh ``node`` process, paced on ``pace``
    (each message waits for ``echo``); {stamp ns: message} of what the node published."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message
    from support.rosutil import Probe, start_node, stop
    from marine_gnc.nodes.bag_player import BagPlayer

    proc = start_node(node, params, tmp_path)
    probe = Probe(domain_id, 'golden_replay')
    got = {}
    probe.node.create_subscription(
        echo_type, echo,
        lambda d: got.setdefault(bags.header_stamp_ns(d), deserialize_message(d, echo_type)),
        1000, raw=True)
    over = [Parameter('bag', value=str(bag)),
            Parameter('topics', value=topics), Parameter('pace_topic', value=pace),
            Parameter('pace_echo', value=echo),
            Parameter('wait_for_subscribers', value=30.0), Parameter('start_delay', value=1.0)]
    player = BagPlayer(context=probe.ctx, parameter_overrides=over)
    probe.ex.add_node(player)
    try:
        assert probe.spin_until(player.done.is_set, timeout=180.0)
        probe.spin_for(0.3)
        misses = player.pace_misses
    finally:
        player.destroy_node()
        probe.close()
        code = stop(proc)
    assert code == 0
    return got, misses


def _recorded(bag, topic):
    with BagReader(bag) as r:
        return {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec: m
                for _, _, m in r.messages([topic])}


def _odom(m):
    p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return (p.x, p.y, q.x, q.y, q.z, q.w, v.linear.x, v.linear.y, v.angular.z,
            tuple(m.pose.covariance), tuple(m.twist.covariance))


def _wrench(m):
    f, t = m.wrench.force, m.wrench.torque
    return (f.x, f.y, f.z, t.x, t.y, t.z)


def test_recorded_sensors_replayed_into_the_observer_give_the_recorded_estimates(
        domain_id, tmp_path, live_dp_demo):
    bag = live_dp_demo[1]
    got, misses = _replay(domain_id, tmp_path, bag, 'kalman_observer', {'vessel': 'supply_vessel'},
                          ['gnss/fix', 'imu/data', 'control/tau', 'allocation/achieved_tau'],
                          'imu/data', 'state/odom', _odom_type())
    rec = _recorded(bag, 'state/odom')
    assert len(rec) > 500 and misses == 0
    assert set(got) == set(rec), sorted(set(got) ^ set(rec))[:5]
    diff = [t for t in rec if _odom(got[t]) != _odom(rec[t])]
    print(f'\nobserver: {len(rec)} recorded estimates, {len(got)} replayed, {len(diff)} differ')
    assert diff == []


def test_recorded_estimates_replayed_into_the_controller_give_the_recorded_tau(
        domain_id, tmp_path, live_dp_demo):
    """Each stamp's state/odom, state/bias (and a setpoint) are published, then the test waits
    for the control/tau of that stamp (the controller pairs state and bias by stamp, so the
    bag player's pacing, which waits right after the paced topic, cannot be used)."""
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from support.rosutil import Probe, start_node, stop
    from marine_gnc.nodes import common as c

    bag = live_dp_demo[1]
    proc = start_node('dp_controller', {'vessel': 'supply_vessel', 'law': 'pid'}, tmp_path)
    probe = Probe(domain_id, 'golden_replay')
    node = probe.node
    got = {}
    node.create_subscription(
        WrenchStamped, c.CONTROL_TAU,
        lambda d: got.setdefault(bags.header_stamp_ns(d),
                                 deserialize_message(d, WrenchStamped)), 1000, raw=True)
    pubs = {c.STATE_ODOM: node.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS),
            c.STATE_BIAS: node.create_publisher(WrenchStamped, c.STATE_BIAS, c.RELIABLE_QOS),
            c.DP_SETPOINT: node.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)}
    groups: dict[int, list] = {}
    with BagReader(bag) as r:
        for topic, msgtype, t, raw in r.raw_messages(list(pubs)):
            groups.setdefault(t, []).append((r.relative(topic), raw))
    cls = {c.STATE_ODOM: Odometry, c.STATE_BIAS: WrenchStamped, c.DP_SETPOINT: PoseStamped}
    misses = 0
    try:
        assert probe.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values())
                                and node.count_publishers(c.CONTROL_TAU) > 0, 30.0)
        probe.spin_for(1.0)
        for t in sorted(groups):
            for topic, raw in groups[t]:
                pubs[topic].publish(deserialize_message(bytes(raw), cls[topic]))
            if any(topic == c.STATE_ODOM for topic, _ in groups[t]):
                misses += not probe.spin_until(lambda: t in got, 5.0)
    finally:
        probe.close()
        code = stop(proc)
    assert code == 0
    rec = _recorded(bag, 'control/tau')
    assert len(rec) > 500 and misses == 0, misses
    assert set(got) == set(rec), sorted(set(got) ^ set(rec))[:5]
    diff = [t for t in rec if _wrench(got[t]) != _wrench(rec[t])]
    print(f'\ncontroller: {len(rec)} recorded tau, {len(got)} replayed, {len(diff)} differ')
    assert diff == []


def _odom_type():
    from nav_msgs.msg import Odometry
    return Odometry
