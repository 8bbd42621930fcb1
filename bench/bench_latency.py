"""Benchmark: sensor-to-actuator latency across processes (not a test).

    .venv/bin/python bench/bench_latency.py [--seconds 20] [--rates 10 50]

The benchmark process plays the sensor drivers: it publishes ``imu/data`` at each rate (and
``gnss/fix`` at 1 Hz), stamped with the wall clock, into ``kalman_observer`` ->
``dp_controller`` -> ``allocation``, three separate processes on the wall clock. Each
``actuators/command`` carries the stamp of the IMU message it was computed from, so the
latency of every sample is the wall time from the IMU publish to the command's arrival
(three process hops, four DDS transfers, the filter, the DP law and the QP).

Baseline, measured in the same run: the round trip of the same IMU message through a
one-line Python relay process (two DDS transfers, no computation). The ratio shows what the
GNC chain costs beyond the transport. Node logs go to ``$TMPDIR/bench_latency_<node>.log``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

RELAY = '''
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
from marine_gnc.nodes import common as c
c.init_process()
n = rclpy.create_node('relay')
pub = n.create_publisher(Imu, 'bench/echo', 10)
n.create_subscription(Imu, 'imu/data', pub.publish, qos_profile_sensor_data)
ex = c.make_executor()
ex.add_node(n)
while c.running():
    ex.spin_once(timeout_sec=0.1)
n.destroy_node()
c.shutdown_quietly()
'''


def _start(name: str, args: list[str], env: dict) -> subprocess.Popen:
    log = open(Path(os.environ.get('TMPDIR', '/tmp')) / f'bench_latency_{name}.log', 'w')
    return subprocess.Popen([sys.executable] + args, env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)


def _stop(procs: list) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


class Driver:
    """The sensor drivers' side of the chain on ``node``: each :meth:`tick` publishes
    ``imu/data`` (and ``gnss/fix`` every ``rate`` ticks, at the datum) stamped with the
    wall clock; every ``actuators/command`` and relay echo is timed back to the IMU message
    it carries the stamp of (from ``warm``, a ``perf_counter`` time, on)."""

    def __init__(self, node, rate: float):
        from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus

        from marine_gnc.core.kinematics import ned_to_llh
        from marine_gnc.nodes import common as c

        self.node, self.c, self.Imu = node, c, Imu
        self.every = max(1, int(round(rate)))
        self.warm = math.inf
        self.k = 0
        self.sent: dict[int, float] = {}
        self.chain: list[float] = []
        self.echo: list[float] = []
        node.create_subscription(JointState, c.ACTUATOR_COMMAND, self._timed(self.chain),
                                 c.RELIABLE_QOS)
        node.create_subscription(Imu, 'bench/echo', self._timed(self.echo), 10)
        self.pub_imu = node.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
        self.pub_gnss = node.create_publisher(NavSatFix, c.GNSS, c.SENSOR_QOS)
        lat, lon, _ = ned_to_llh(0.0, 0.0, 0.0, c.DEFAULT_DATUM_LAT, c.DEFAULT_DATUM_LON)
        self.fix = NavSatFix()          # the same fix each second, only the stamp changes
        self.fix.header.frame_id = 'gnss_link'
        self.fix.status.status = NavSatStatus.STATUS_FIX
        self.fix.latitude, self.fix.longitude = math.degrees(lat), math.degrees(lon)

    @staticmethod
    def _key(stamp) -> int:
        return stamp.sec * 1_000_000_000 + stamp.nanosec

    def _timed(self, into: list):
        def back(msg):
            t0 = self.sent.get(self._key(msg.header.stamp))
            if t0 is not None:
                into.append(time.perf_counter() - t0)
        return back

    def matched(self, relay: bool) -> bool:
        """Every path of the graph matched (the relay's subscription too if ``relay``)."""
        return (self.pub_imu.get_subscription_count() >= 1 + relay
                and self.pub_gnss.get_subscription_count() >= 1
                and self.node.count_publishers(self.c.ACTUATOR_COMMAND) >= 1)

    def tick(self) -> None:
        stamp = self.node.get_clock().now().to_msg()
        if self.k % self.every == 0:
            self.fix.header.stamp = stamp
            self.pub_gnss.publish(self.fix)
        imu = self.Imu()
        imu.header.stamp = stamp
        imu.header.frame_id = self.c.IMU_FRD
        imu.orientation = self.c.quat_msg(0.0, 0.0, 0.1)
        if time.perf_counter() >= self.warm:
            self.sent[self._key(stamp)] = time.perf_counter()
        self.pub_imu.publish(imu)
        self.k += 1

    def result(self) -> dict:
        """Latency samples (s) of the chain and the relay, and the IMU messages timed."""
        return {'chain': np.array(self.chain), 'echo': np.array(self.echo),
                'sent': len(self.sent)}


def wait_matched(ex, drv: Driver, relay: bool, timeout: float = 30.0) -> None:
    """Spin ``ex`` until every path of the graph is matched (discovery) or ``timeout``."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not drv.matched(relay):
        ex.spin_once(timeout_sec=0.05)


def measure(rate: float, seconds: float, env: dict) -> dict:
    """Latency samples (s) of the GNC chain and of the relay round trip at ``rate`` Hz."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    procs = [_start(n, ['-m', f'marine_gnc.nodes.{n}'], env)
             for n in ('kalman_observer', 'dp_controller', 'allocation')]
    procs.append(_start('relay', ['-c', RELAY], env))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('bench_latency', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    drv = Driver(node, rate)
    try:
        wait_matched(ex, drv, relay=True)
        period = 1.0 / rate
        t_next = time.perf_counter()
        t_stop = t_next + seconds + 3.0      # 3 s warm-up: filter start, matching
        drv.warm = t_next + 3.0
        while time.perf_counter() < t_stop:
            if time.perf_counter() >= t_next:
                drv.tick()
                t_next += period
            ex.spin_once(timeout_sec=max(0.0, min(0.002, t_next - time.perf_counter())))
        t_drain = time.monotonic() + 1.0
        while time.monotonic() < t_drain:
            ex.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        _stop(procs)
    return drv.result()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--rates', type=float, nargs='+', default=[10.0, 50.0])
    args = ap.parse_args()
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    print(f'sensor-to-actuator latency, wall clock, {args.seconds:.0f} s per rate '
          f'(executor: {os.environ.get("MARINE_GNC_EXECUTOR", "events")})')
    print(f'  {"rate":>6s} {"path":34s} {"n":>6s} {"p50 ms":>8s} {"p99 ms":>8s} '
          f'{"max ms":>8s} {"lost":>6s} {"p99 ratio":>9s}')
    for rate in args.rates:
        r = measure(rate, args.seconds, env)
        e, ch = r['echo'] * 1e3, r['chain'] * 1e3
        e99 = np.percentile(e, 99) if e.size else float('nan')
        for name, x in (('relay round trip (baseline)', e),
                        ('imu -> observer -> DP -> allocation', ch)):
            if x.size == 0:
                print(f'  {rate:6.0f} {name:34s} no samples')
                continue
            p99 = np.percentile(x, 99)
            print(f'  {rate:6.0f} {name:34s} {x.size:6d} {np.percentile(x, 50):8.2f} '
                  f'{p99:8.2f} {x.max():8.2f} {r["sent"] - x.size:6d} {p99 / e99:9.2f}')


if __name__ == '__main__':
    main()
