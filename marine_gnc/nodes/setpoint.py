"""``setpoint``: typed command-line setpoints, for machines without the ``ros2`` command.

    setpoint dp --north 10 --east 5 --heading-deg 30      # dp/setpoint (PoseStamped, map_ned)
    setpoint heading --deg 45                              # autopilot/heading (Float64, rad)
    setpoint speed 2.5                                     # autopilot/speed (Float64, m/s)
    setpoint depth 10                                      # autopilot/depth (Float64, m)
    setpoint route 0,0 500,0 500,800                       # guidance/waypoints (nav_msgs/Path)

Waits (``--wait`` s) until every subscriber it sees on the graph (at least one) has matched
and no new one has shown up for ``SETTLE`` s (a recorder discovered after the controller gets
the message too), publishes once (reliable), waits until it is acknowledged, lingers
briefly and exits 0; with no subscriber it still publishes and exits 1. A route
is published reliable + transient local (``--linger`` s, so late joiners get it too), as
[North, East] pairs in ``map_ned`` (``--frame map`` takes [x East, y North] ENU pairs). Topic
names are relative, so ``--ros-args -r __ns:=/vessel1`` or ``-r dp/setpoint:=...`` work.

Stamps (``dp``, ``route``): 0, as ``ros2 topic pub`` sends them, so the message never claims
a time of another clock (a DP loop in simulated time, a recorded run analysed later:
``analyze`` then takes the bag's receive time); with ``--ros-args -p use_sim_time:=true``
the node's ROS time, i.e. the simulated time of ``/clock`` (waits up to ``--wait`` s for
the first ``/clock`` message; without one it stamps 0 and says so).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from nav_msgs.msg import Path
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float64

from marine_gnc.core.kinematics import ssa
from marine_gnc.nodes import common as c
from marine_gnc.runs import cli


def _parser() -> argparse.ArgumentParser:
    ap = cli.ArgumentParser(prog='setpoint', description=__doc__.split('\n\n')[0])
    ap.add_argument('--wait', type=float, default=5.0, help='seconds to wait for a subscriber')
    sub = ap.add_subparsers(dest='kind', required=True)
    dp = sub.add_parser('dp', help='DP position and heading (dp/setpoint)')
    dp.add_argument('--north', type=float, required=True, help='m, map_ned x')
    dp.add_argument('--east', type=float, required=True, help='m, map_ned y')
    g = dp.add_mutually_exclusive_group()
    g.add_argument('--heading', type=float, help='rad from North, clockwise')
    g.add_argument('--heading-deg', type=float, help='deg from North, clockwise')
    hd = sub.add_parser('heading', help='autopilot/heading')
    g = hd.add_mutually_exclusive_group(required=True)
    g.add_argument('--rad', type=float)
    g.add_argument('--deg', type=float)
    sp = sub.add_parser('speed', help='autopilot/speed (m/s)')
    sp.add_argument('value', type=float)
    dep = sub.add_parser('depth', help='autopilot/depth (m, positive down)')
    dep.add_argument('value', type=float)
    rt = sub.add_parser('route', help='guidance/waypoints: N,E pairs (m, map_ned)')
    rt.add_argument('points', nargs='+', help='waypoints as north,east (e.g. 0,0 500,0)')
    rt.add_argument('--frame', default=c.MAP_NED, help='frame id (map_ned, or ENU: map)')
    rt.add_argument('--linger', type=float, default=0.5,
                    help='seconds to stay up after publishing (transient local)')
    return ap


def route_path(points: list[str], frame: str) -> Path:
    """nav_msgs/Path of "a,b" strings; ValueError on a malformed or non-finite pair."""
    pairs = []
    for i, txt in enumerate(points):
        try:
            a, b = (float(x) for x in txt.split(','))
        except ValueError:
            raise ValueError(f'waypoint {i} "{txt}" is not a pair a,b') from None
        if not c.finite(a, b):
            raise ValueError(f'waypoint {i} must be finite, got "{txt}"')
        pairs.append((a, b))
    return c.make_path(pairs, frame)


def build(args: argparse.Namespace):
    """(topic, message) for parsed arguments; ValueError on a non-finite value."""
    if args.kind == 'dp':
        psi = args.heading if args.heading is not None else \
            math.radians(args.heading_deg or 0.0)
        vals = (args.north, args.east, psi)
        if not c.finite(vals):
            raise ValueError('setpoint must be finite')
        msg = c.make_pose([args.north, args.east, ssa(psi)], c.sec_to_stamp(0.0))
        return c.DP_SETPOINT, msg
    if args.kind == 'route':
        return c.WAYPOINTS, route_path(args.points, args.frame)
    if args.kind == 'heading':
        v = args.rad if args.rad is not None else math.radians(args.deg)
        topic = c.AUTOPILOT_HEADING
        v = ssa(v) if math.isfinite(v) else v
    else:
        v = args.value
        topic = c.AUTOPILOT_SPEED if args.kind == 'speed' else c.AUTOPILOT_DEPTH
    if not math.isfinite(v):
        raise ValueError('setpoint must be finite')
    return topic, Float64(data=float(v))


#: seconds without a new subscriber on the graph before a setpoint is published
SETTLE = 1.0


def wait_for_subscribers(node: Node, pub, deadline: float) -> None:
    """Spin until every subscriber seen on the graph for ``pub``'s topic (at least one)
    has matched it and none has shown up for :data:`SETTLE` s (the participants of a graph
    are discovered one after another: the controller's, then a recorder's), or until the
    monotonic ``deadline``."""
    seen, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        n = node.count_subscribers(pub.topic_name)
        if n != seen:
            seen, since = n, time.monotonic()
        if 0 < n <= pub.get_subscription_count() and time.monotonic() - since >= SETTLE:
            return
        rclpy.spin_once(node, timeout_sec=0.05)


def stamp_for(node: Node, deadline: float):
    """The stamp of a setpoint: zero, or with ``use_sim_time`` the node's ROS time once
    ``/clock`` has been heard (waiting until the monotonic ``deadline``; zero without it)."""
    zero = c.sec_to_stamp(0.0)
    if not node.get_parameter('use_sim_time').value:
        return zero
    while node.get_clock().now().nanoseconds == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    now = node.get_clock().now()
    if now.nanoseconds == 0:
        print('setpoint: use_sim_time and no /clock heard: stamp 0', file=sys.stderr)
        return zero
    return now.to_msg()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run marine_gnc setpoint``."""
    argv = sys.argv if argv is None else argv
    args = _parser().parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        topic, msg = build(args)
    except ValueError as exc:
        print(f'setpoint: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = Node('setpoint')
    try:
        qos = c.LATCHED_QOS if topic == c.WAYPOINTS else c.RELIABLE_QOS
        pub = node.create_publisher(type(msg), topic, qos)
        wait_for_subscribers(node, pub, time.monotonic() + args.wait)
        matched = pub.get_subscription_count() > 0
        if hasattr(msg, 'header'):
            msg.header.stamp = stamp_for(node, time.monotonic() + args.wait)
            for ps in getattr(msg, 'poses', ()):
                ps.header.stamp = msg.header.stamp
        pub.publish(msg)
        pub.wait_for_all_acked(Duration(seconds=max(args.wait, 0.5)))
        t_end = time.monotonic() + (args.linger if args.kind == 'route' else 0.5)
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        name = pub.topic_name
        print(f'published on {name}' + ('' if matched else ' (no subscriber)'))
        return 0 if matched else 1
    finally:
        node.destroy_node()
        c.shutdown_quietly()


if __name__ == '__main__':
    raise SystemExit(main())
