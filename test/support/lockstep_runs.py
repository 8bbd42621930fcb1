"""Seeded lockstep loops across processes and their ground truth (moved from
test_lockstep_repeatable.py; test_lockstep_load runs the same loops under a CPU hog).

Each run starts the simulator paused, waits until the recorder and every node is on the
graph, sends the setpoint, then lets time run; the recorder subscribes reliably to
``ground_truth/odom`` and keeps every message stamped up to ``T_END``."""

from __future__ import annotations

import math
import time

from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

T_END = 40.0
SIM = {'lockstep': True, 'paused': True, 'real_time_factor': 1000.0, 'seed': 7}
GT = {'state/odom': 'ground_truth/odom'}

LOOPS = {
    'autopilot_container_ship': {
        'nodes': {'simulator': dict(SIM, vessel='container_ship'),
                  'autopilot': {'use_sim_time': True, 'law': 'sliding_mode'}},
        'remap': {'autopilot': GT},
        'setpoint': ('autopilot/heading', math.radians(20.0)),
    },
    'passive_observer_pd_bias': {
        'nodes': {'simulator': dict(SIM), 'passive_observer': {'use_sim_time': True},
                  'dp_controller': {'use_sim_time': True, 'law': 'pd_bias'},
                  'allocation': {'use_sim_time': True}},
        'remap': {},
        'setpoint': ('dp/setpoint', (5.0, 5.0, math.radians(10.0))),
    },
    'kalman_observer_backstepping': {
        'nodes': {'simulator': dict(SIM), 'kalman_observer': {'use_sim_time': True},
                  'dp_controller': {'use_sim_time': True, 'law': 'backstepping'},
                  'allocation': {'use_sim_time': True}},
        'remap': {},
        'setpoint': ('dp/setpoint', (5.0, 5.0, math.radians(10.0))),
    },
}


def _unpause(probe) -> None:
    cli = probe.node.create_client(SetParameters, '/simulator/set_parameters')
    try:
        assert cli.wait_for_service(timeout_sec=20.0)
        req = SetParameters.Request()
        req.parameters = [Parameter('paused', value=False).to_parameter_msg()]
        for _ in range(5):       # a request sent before the service matched is lost
            fut = cli.call_async(req)
            if probe.spin_until(fut.done, 4.0):
                assert fut.result().results[0].successful
                return
        raise AssertionError('simulator/set_parameters did not answer')
    finally:
        probe.node.destroy_client(cli)


def ground_truth_run(loop: dict, domain_id: int, tmp) -> np.ndarray:
    tmp.mkdir(parents=True, exist_ok=True)
    procs = {n: start_node(n, p, tmp, remap=loop['remap'].get(n))
             for n, p in loop['nodes'].items()}
    probe = Probe(domain_id, 'repeat_probe', use_sim_time=True)
    try:
        probe.listen(Odometry, c.GT_ODOM, c.GROUND_TRUTH_QOS)   # deep: the probe is slow
        topic, value = loop['setpoint']
        if topic == 'dp/setpoint':
            from geometry_msgs.msg import PoseStamped
            pub = probe.node.create_publisher(PoseStamped, topic, c.RELIABLE_QOS)
            msg = c.make_pose(value, c.sec_to_stamp(0.0))
        else:
            pub = probe.node.create_publisher(Float64, topic, c.RELIABLE_QOS)
            msg = Float64(data=float(value))
        consumers = [n for n in loop['nodes'] if n != 'simulator']
        names = lambda: set(probe.node.get_node_names())  # noqa: E731
        assert probe.spin_until(lambda: set(consumers) <= names()
                                and pub.get_subscription_count() >= 1
                                and probe.node.count_publishers(c.GT_ODOM) >= 1, 60.0), \
            {n: p.log_path.read_text()[-500:] for n, p in procs.items()}
        probe.spin_for(1.0)          # let the data paths match
        pub.publish(msg)
        probe.spin_for(0.5)
        _unpause(probe)
        gt = probe.msgs[c.GT_ODOM]
        t_wall = time.monotonic() + 120.0
        while time.monotonic() < t_wall and not (
                gt and c.stamp_to_sec(gt[-1].header.stamp) >= T_END):
            probe.spin_for(0.2)
        rows = []
        for m in gt:
            t = c.stamp_to_sec(m.header.stamp)
            if t <= T_END:
                p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
                rows.append((t, p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.linear.x, v.linear.y,
                             v.angular.z))
        return np.array(rows)
    finally:
        for p in procs.values():
            stop(p)
        probe.close()
