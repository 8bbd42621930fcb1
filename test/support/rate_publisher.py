"""A test publisher process: ground-truth odometry and IMU at ``rate`` Hz, a GNSS fix at
``gnss_rate`` Hz, for ``duration`` s of wall time, each message stamped with the wall
time at which it is published (so the stamps say when a message was sent).

    python rate_publisher.py LOG [--rate 100] [--gnss-rate 5] [--duration 30] [--wait 60]

Waits (up to ``--wait`` s) until every publisher has a subscriber, then writes ``start
<t>`` to LOG and one line ``<topic> <stamp_ns>`` per published message (flushed every
line, so a reader sees them while the run goes on), and ``end <t>`` at the end.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from marine_gnc.nodes import common as c


def _stamp(msg, t_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('log')
    ap.add_argument('--rate', type=float, default=100.0)
    ap.add_argument('--gnss-rate', type=float, default=5.0)
    ap.add_argument('--duration', type=float, default=30.0)
    ap.add_argument('--wait', type=float, default=60.0)
    args = ap.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node('rate_publisher')
    odom = node.create_publisher(Odometry, 'ground_truth/odom', c.RELIABLE_QOS)
    imu = node.create_publisher(Imu, 'imu/data', c.SENSOR_QOS)
    gnss = node.create_publisher(NavSatFix, 'gnss/fix', c.SENSOR_QOS)
    pubs = (odom, imu, gnss)
    deadline = time.monotonic() + args.wait
    while not all(p.get_subscription_count() for p in pubs):
        if time.monotonic() > deadline:
            print('rate_publisher: no subscriber', file=sys.stderr)
            return 1
        time.sleep(0.05)
    time.sleep(0.5)         # the subscriber has matched the writers too
    log = open(args.log, 'w', encoding='utf-8')
    t0 = time.monotonic()
    log.write(f'start {time.time_ns()}\n')
    log.flush()
    k = 0
    every = max(1, round(args.rate / args.gnss_rate))
    while True:
        due = t0 + k / args.rate
        if due - t0 > args.duration:
            break
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        t_ns = time.time_ns()
        t = k / args.rate
        o = Odometry()
        _stamp(o, t_ns)
        o.header.frame_id, o.child_frame_id = 'map_ned', 'base_link_frd'
        # a vessel holding about (10, 5) m with a slow 0.5 m surge oscillation
        o.pose.pose.position.x = 10.0 + 0.5 * math.sin(0.2 * t)
        o.pose.pose.position.y = 5.0
        o.pose.pose.orientation.w = 1.0
        odom.publish(o)
        lines = [f'ground_truth/odom {t_ns}']
        m = Imu()
        _stamp(m, t_ns)
        m.header.frame_id = 'imu_link_frd'
        m.orientation.w = 1.0
        m.linear_acceleration.z = 9.81
        imu.publish(m)
        lines.append(f'imu/data {t_ns}')
        if k % every == 0:
            f = NavSatFix()
            _stamp(f, t_ns)
            f.header.frame_id = 'gnss_link'
            f.status.status = NavSatStatus.STATUS_FIX
            f.latitude, f.longitude = 63.44, 10.40
            gnss.publish(f)
            lines.append(f'gnss/fix {t_ns}')
        log.write('\n'.join(lines) + '\n')
        log.flush()
        k += 1
    log.write(f'end {time.time_ns()}\n')
    log.close()
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
