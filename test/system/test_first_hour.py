"""A ROS user's first hour (issue 15): per-craft defaults, a route from a default-QoS
publisher, and logs one can read.

Every node runs as its own process with only ``vessel:=<craft>`` (plus ``use_sim_time`` and
the remap ``state/odom:=ground_truth/odom`` of the README's commands; the simulator also gets
the run controls ``lockstep``, ``paused`` and ``real_time_factor``, which set how time runs,
not the craft or its start). The route comes from the test's publisher with rclpy's default
QoS (reliable, volatile, keep last 10: what ``ros2 topic pub`` uses), published once the
subscribers are on the graph. The closed loop runs in lockstep simulated time; the waits end
on simulated time (a wall-clock guard only catches a hang).

Measured: waypoints reached in order (``guidance/active_leg``), the cross-track RMS of the
ground truth on the long leg of the S-path after 30 s on it (as test_los.py's ``_leg_stats``),
and a census of the INFO lines of every node's log against simulated time.
"""

from __future__ import annotations

import math
import re
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32

from marine_gnc.core.config import load_yaml, resolve
from marine_gnc.guidance.los import track_errors
from marine_gnc.nodes import common as c
from marine_gnc.nodes.los_guidance import ACTIVE_LEG
from marine_gnc.runs.scenario import reached_in_order
from support.rosutil import Probe, route_msg, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

GT = {'state/odom': 'ground_truth/odom'}
#: how simulated time runs (not the craft): lockstep, started paused. los_guidance is not
#: part of the lockstep (the simulator waits for the autopilot's command only), so its
#: heading reaches the autopilot after the wall-clock time it takes times the real-time
#: factor: the factor is kept to what a real system's delays allow (a 50 ms stall of a
#: process on this loaded machine is 0.5 s simulated at 10x)
RUN = {'lockstep': True, 'paused': True, 'lockstep_timeout': 5.0}
NODES = ('simulator', 'autopilot', 'los_guidance')
INFO = re.compile(r'^\[INFO\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$')


class RouteProbe(Probe):
    """The test's side: the route publisher (default QoS), active leg, ground truth and
    the simulated time against the wall clock (for the log census)."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'first_hour_probe')
        self.t_sim = None
        self.clock = []                 # (wall s, simulated s)
        self.legs = []                  # (simulated s, active leg)
        self.gt = []                    # (stamp s, N, E)
        n = self.node
        n.create_subscription(Clock, c.CLOCK, self._clock, 10)
        n.create_subscription(Int32, ACTIVE_LEG, self._leg, c.RELIABLE_QOS)
        n.create_subscription(Odometry, c.GT_ODOM, self._gt, c.GROUND_TRUTH_QOS)
        # rclpy's default QoS, as `ros2 topic pub`: reliable, volatile, keep last 10
        self.route_pub = n.create_publisher(Path, c.WAYPOINTS, 10)

    def _clock(self, msg):
        self.t_sim = c.stamp_to_sec(msg.clock)
        self.clock.append((time.time(), self.t_sim))

    def _leg(self, msg):
        self.legs.append((self.t_sim or 0.0, msg.data))

    def _gt(self, msg):
        p = msg.pose.pose.position
        self.gt.append((c.stamp_to_sec(msg.header.stamp), p.x, p.y))

    def publish_route(self, route) -> None:
        self.route_pub.publish(route_msg(route, c.MAP_NED))

    def sim_after(self, t_sim: float, wall_guard: float) -> bool:
        """Spin until simulated time passes ``t_sim`` (False on the wall-clock guard)."""
        return self.spin_until(lambda: self.t_sim is not None and self.t_sim >= t_sim,
                               wall_guard)

    def sim_time_of(self, wall: float) -> float:
        """Simulated time at wall-clock time ``wall`` (before the first /clock: 0)."""
        if not self.clock:
            return 0.0
        w, s = np.array(self.clock).T
        return float(np.interp(wall, w, s, left=0.0))


def leg_sequence(legs) -> list[int]:
    """The active legs in the order they came, repeats dropped."""
    seq = []
    for _, leg in legs:
        if not seq or seq[-1] != leg:
            seq.append(leg)
    return seq


def census(tmp, probe: RouteProbe, t_from: float) -> dict:
    """INFO lines per node: {node: (all lines, lines at simulated time >= t_from)}."""
    out = {}
    for name in NODES:
        lines = []
        for line in (tmp / f'{name}.log').read_text().splitlines():
            m = INFO.match(line)
            if m:
                lines.append((probe.sim_time_of(float(m.group(1))), m.group(3)))
        out[name] = (lines, [x for x in lines if x[0] >= t_from])
    return out


def print_census(title: str, counts: dict, minutes: float) -> None:
    print(f'\n{title}: INFO lines per node over {minutes:.1f} simulated minutes')
    for name, (lines, steady) in counts.items():
        print(f'  {name}: {len(lines)} INFO lines, {len(steady)} in steady state '
              f'({len(steady) / max(minutes, 1e-9):.2f} per simulated minute)')
        for t, text in lines:
            print(f'      t = {t:8.1f} s  {text[:100]}')


def run_route(domain_id, tmp, vessel: str, route, t_max: float, run_out: float,
              wall_guard: float, rtf: float):
    """simulator + autopilot + los_guidance with only ``vessel`` (and sim time and the
    ground-truth remap); the route from a default-QoS publisher. Returns (probe, exit codes,
    simulated end time)."""
    procs = [start_node('simulator', dict(RUN, vessel=vessel, real_time_factor=rtf), tmp),
             start_node('autopilot', {'vessel': vessel, 'use_sim_time': True}, tmp, remap=GT),
             start_node('los_guidance', {'vessel': vessel, 'use_sim_time': True}, tmp,
                        remap=GT)]
    p = RouteProbe(domain_id)
    try:
        node = p.node
        up = p.spin_until(lambda: node.count_publishers(ACTIVE_LEG) > 0
                          and node.count_publishers(c.ACTUATOR_COMMAND) > 0
                          and node.count_subscribers(c.GT_ODOM) >= 3
                          and p.route_pub.get_subscription_count() >= 1, 90.0)
        assert up, '\n'.join(pr.log_path.read_text()[-1500:] for pr in procs)
        p.publish_route(route)
        p.spin_for(1.0)                 # delivered (reliable) before time starts
        client = AsyncParameterClient(node, 'simulator')
        assert client.wait_for_services(timeout_sec=30.0)
        fut = client.set_parameters([Parameter('paused', value=False)])
        assert p.spin_until(fut.done, 30.0) and fut.result().results[0].successful
        done = p.spin_until(lambda: (p.legs and p.legs[-1][1] == -1)
                            or (p.t_sim or 0.0) >= t_max, wall_guard)
        assert done, '\n'.join(pr.log_path.read_text()[-1500:] for pr in procs)
        if p.legs and p.legs[-1][1] == -1:
            assert p.sim_after(p.t_sim + run_out, wall_guard)
        t_end = p.t_sim
    except BaseException:
        p.close()
        for pr in procs:
            stop(pr)
        raise
    codes = [stop(pr) for pr in procs]
    return p, codes, t_end


def test_cs2_spath_with_only_the_vessel_parameter(domain_id, tmp_path):
    """Acceptance 1 (CS2): 8 of 8 waypoints in order, cross-track RMS on the long leg
    (wpt4 -> wpt5, 6.4 m) after 30 s on it < 0.05 m; each INFO line a change of state."""
    s = load_yaml(resolve('scenarios', 'cs2_spath'))
    route = s['route']
    p, codes, t_end = run_route(domain_id, tmp_path, s['vessel'], route, t_max=400.0,
                                run_out=20.0, wall_guard=600.0, rtf=10.0)
    try:
        assert codes == [0, 0, 0]
        seq = leg_sequence(p.legs)
        n = reached_in_order(seq, len(route))
        switches = [(round(t, 1), b) for (_, a), (t, b) in zip(p.legs, p.legs[1:]) if a != b]
        print(f'\nCS2 S-path, vessel:={s["vessel"]} only: targets {seq}, {n} of {len(route)} '
              f'waypoints in order; switches (t s, new target) {switches}')
        assert n == len(route) and seq[-1] == -1
        # the long leg: target wpt5 (index 4), from wpt4 (index 3)
        t_in = [t for t, leg in p.legs if leg == 4]
        t_on, t_off = min(t_in), max(t for t, leg in p.legs if leg in (4,)) + 0.1
        gt = np.array(p.gt)
        a, b = np.array(route[3]), np.array(route[4])
        alpha = math.atan2(b[1] - a[1], b[0] - a[0])
        sel = (gt[:, 0] >= t_on + 30.0) & (gt[:, 0] <= t_off)
        e = np.array([track_errors(q[1:], a, alpha)[1] for q in gt[sel]])
        rms = float(np.sqrt(np.mean(e ** 2)))
        print(f'  long leg {t_on:.1f} .. {t_off:.1f} s: cross-track RMS after 30 s on it '
              f'{rms:.4f} m ({sel.sum()} samples), max |e| {np.max(np.abs(e)):.4f} m')
        assert sel.sum() > 100 and rms < 0.05
        counts = census(tmp_path, p, 60.0)
        print_census('CS2 S-path', counts, (t_end or 0.0) / 60.0)
        los = [t for _, t in counts['los_guidance'][0]]
        # state changes: the route (waiting for the first state, then set), each waypoint
        assert len(los) <= 2 + len(route)
        assert all(re.match(r'(new route|route from|waypoint reached|last waypoint)', x)
                   for x in los)
        ap = [t for _, t in counts['autopilot'][0]]
        # the design line, the held heading before the first setpoint, first setpoints
        assert len(ap) <= 4, ap
        assert sum(x.startswith('heading setpoint') for x in ap) <= 1
        assert sum(x.startswith('speed setpoint') for x in ap) <= 1
    finally:
        p.close()


def test_container_route_with_only_the_vessel_parameter_and_log_census(domain_id, tmp_path):
    """Acceptance 1 (container ship) and 3: the route of container_route.yaml reached in
    order as in its scenario; over the whole route (about 3300 s simulated) no node logs
    more than one INFO line per simulated minute after the first minute."""
    s = load_yaml(resolve('scenarios', 'container_route'))
    route = s['route']
    p, codes, t_end = run_route(domain_id, tmp_path, s['vessel'], route,
                                t_max=s['duration'], run_out=120.0, wall_guard=1500.0,
                                rtf=100.0)
    try:
        assert codes == [0, 0, 0]
        seq = leg_sequence(p.legs)
        n = reached_in_order(seq, len(route))
        gt = np.array(p.gt)
        # without approach_first (the container ship's default) the first waypoint starts
        # the first leg: reached when the craft passes it within the circle of acceptance
        d0 = float(np.min(np.hypot(gt[:, 1] - route[0][0], gt[:, 2] - route[0][1])))
        print(f'\ncontainer route, vessel:=container_ship only: targets {seq}, waypoints '
              f'{n} of {len(route)} in order, closest to waypoint 0: {d0:.1f} m; route done '
              f'at {p.legs[-1][0]:.0f} s simulated')
        # the scenario's own run (test_los.py) reaches all four in order
        assert seq == [1, 2, 3, -1] and n == len(route)
        assert d0 < 350.0
        counts = census(tmp_path, p, 60.0)
        minutes = (t_end - 60.0) / 60.0
        print_census('container route', counts, minutes)
        assert t_end >= 600.0
        for name, (lines, steady) in counts.items():
            assert len(steady) <= minutes, (name, steady)
        los = [t for _, t in counts['los_guidance'][0]]
        assert len(los) <= 1 + len(route)
        ap = [t for _, t in counts['autopilot'][0]]
        assert len(ap) <= 4, ap
    finally:
        p.close()


@pytest.mark.parametrize('durability', ['volatile', 'transient_local'])
def test_route_from_either_durability_taken_once(domain_id, tmp_path, durability):
    """guidance/waypoints from a volatile and from a transient-local publisher: the route is
    taken once (the transient-local message arrives on both subscriptions: one copy
    ignored); a repeat at 1 Hz (``ros2 topic pub`` without ``--once``) does not restart it."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    los = start_node('los_guidance', {'method': 'lookahead', 'lookahead': 20.0,
                                      'acceptance_radius': 5.0, 'speed': 2.0}, tmp_path)
    p = Probe(domain_id, 'qos_probe')
    try:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL
                         if durability == 'transient_local' else DurabilityPolicy.VOLATILE)
        pub = p.node.create_publisher(Path, c.WAYPOINTS, qos)
        odom = p.node.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        p.listen(Int32, ACTIVE_LEG, c.RELIABLE_QOS)
        p.listen(DiagnosticArray, c.DIAGNOSTICS, 10)
        want = 2 if durability == 'transient_local' else 1
        assert p.spin_until(lambda: pub.get_subscription_count() == want
                            and odom.get_subscription_count() > 0, 30.0)
        msg = route_msg(((0.0, 0.0), (100.0, 0.0), (100.0, 100.0)), c.MAP_NED)
        t = [10.0]

        def state(north):
            t[0] += 0.1
            odom.publish(c.make_odom(np.array([north, 1.0, 0.0]), np.zeros(3),
                                     c.sec_to_stamp(t[0])))
        for k in range(3):              # the same route three times at 1 Hz
            state(50.0)                 # before waypoint 1: a restart would target it
            p.spin_for(0.2)
            pub.publish(msg)
            p.spin_for(0.3)
            state(99.0)                 # inside the circle of waypoint 1: on leg 2
            p.spin_for(0.5)
        legs = [m.data for m in p.msgs[ACTIVE_LEG]]
        print(f'\n{durability} publisher: active legs {legs}')
        # one route: leg 1 once, then leg 2 (a restart would go back to leg 1)
        assert legs[0] == 1 and 2 in legs
        assert set(legs[legs.index(2):]) == {2}
        pub.publish(Path())              # an empty route: refused once, not per copy
        p.spin_for(1.0)
        p.msgs[c.DIAGNOSTICS].clear()
        assert p.spin_until(lambda: p.status('los_guidance') is not None, 5.0)
        values = p.status('los_guidance')[2]
        assert values['refused guidance/waypoints'] == '1', values
    finally:
        p.close()
        assert stop(los) == 0
    text = los.log_path.read_text()
    assert text.count('new route from guidance/waypoints') == 1, text
    assert 'incompatible QoS' not in text, text


def test_autopilot_setpoints_from_volatile_and_transient_local_publishers(domain_id):
    """autopilot/heading, speed (and depth for the AUV) from a volatile publisher (``ros2
    topic pub``'s default) and from a transient-local one: each value taken."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from marine_gnc.nodes.autopilot import Autopilot
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Autopilot(context=ctx, parameter_overrides=[Parameter('vessel', value='auv')])
    helper = Node('setpoint_pubs', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(helper)
    try:
        pubs = {}
        for durability in (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL):
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=durability)
            for topic in (c.AUTOPILOT_HEADING, c.AUTOPILOT_SPEED, c.AUTOPILOT_DEPTH):
                pubs[durability, topic] = helper.create_publisher(Float64, topic, qos)
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end and not all(
                p.get_subscription_count() > 0 for p in pubs.values()):
            ex.spin_once(timeout_sec=0.01)
        for k, durability in enumerate((DurabilityPolicy.VOLATILE,
                                        DurabilityPolicy.TRANSIENT_LOCAL)):
            want = (0.1 * (k + 1), 0.5 * (k + 1), 2.0 * (k + 1))
            for topic, v in zip((c.AUTOPILOT_HEADING, c.AUTOPILOT_SPEED, c.AUTOPILOT_DEPTH),
                                want):
                pubs[durability, topic].publish(Float64(data=v))

            def done(want=want):
                got = [node.heading_sp, node.speed_sp, node.depth_sp]
                return None not in got and np.allclose(got, want, rtol=0.0, atol=1e-12)
            t_end = time.monotonic() + 5.0
            while time.monotonic() < t_end and not done():
                ex.spin_once(timeout_sec=0.01)
            assert done(), (durability, node.heading_sp, node.speed_sp, node.depth_sp)
    finally:
        ex.shutdown()
        node.destroy_node()
        helper.destroy_node()
        rclpy.shutdown(context=ctx)
