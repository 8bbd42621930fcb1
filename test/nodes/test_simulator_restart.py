"""Issue 14, acceptance 6 across processes: a simulator process killed and started again while
the other nodes run.

The four processes of dp_demo (simulator in lockstep, kalman_observer, dp_controller,
allocation) hold the setpoint 10 m N, 10 m E, 30 deg. 120 s in, the simulator is SIGKILLed (a
crash) and a new simulator process starts: its clock starts again at 0 and the vessel at its
initial state, 14.1 m from the setpoint. No ``~/reset`` is called. Every node must take the
new time line within 2 s of simulated time (each node's ROS time-jump callback): the
observer's estimate, the controller's tau (non-zero: the vessel is 14 m off) and the
allocation's command are stamped on it, no node logs an out-of-order refusal, and the vessel's
excursion (how much farther from the setpoint than at the restart it goes) stays within the
bound of a 2 s outage: the same restart in one process with the observer silent for 2 s
(test_time_jump.py).
"""

from __future__ import annotations

import math
import os
import signal

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop
from support.restart import restart_simulator

pytestmark = pytest.mark.slow

T_RESTART = 120.0       # s of simulated time before the crash
T_AFTER = 60.0          # s of simulated time watched after the restart
SETPOINT = np.array([10.0, 10.0, math.radians(30.0)])
NODE = {'vessel': 'supply_vessel', 'use_sim_time': True}
SIM = {'vessel': 'supply_vessel', 'lockstep': True, 'real_time_factor': 100.0, 'seed': 1,
       'gnss_dropout_windows': [250.0, 280.0]}


def stamp(m) -> float:
    return c.stamp_to_sec(m.header.stamp)


def test_a_restarted_simulator_process_is_followed_within_2_s(domain_id, tmp_path):
    procs = {n: start_node(n, NODE, tmp_path)
             for n in ('kalman_observer', 'dp_controller', 'allocation')}
    procs['simulator'] = start_node('simulator', SIM, tmp_path)
    probe = Probe(domain_id, 'restart_probe')
    got: dict[str, list] = {k: [] for k in ('clock', 'gt', 'state', 'tau', 'cmd')}
    n = probe.node
    n.create_subscription(Clock, c.CLOCK, lambda m: got['clock'].append(
        c.stamp_to_sec(m.clock)), 10)
    n.create_subscription(Odometry, c.GT_ODOM, lambda m: got['gt'].append(
        (stamp(m), m.pose.pose.position.x, m.pose.pose.position.y)), c.GROUND_TRUTH_QOS)
    n.create_subscription(Odometry, c.STATE_ODOM, lambda m: got['state'].append(stamp(m)),
                          c.RELIABLE_QOS)
    n.create_subscription(WrenchStamped, c.CONTROL_TAU, lambda m: got['tau'].append(
        (stamp(m), math.hypot(m.wrench.force.x, m.wrench.force.y))), c.RELIABLE_QOS)
    n.create_subscription(JointState, c.ACTUATOR_COMMAND, lambda m: got['cmd'].append(
        stamp(m)), c.RELIABLE_QOS)
    sp_pub = n.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
    try:
        assert probe.spin_until(lambda: got['clock'] and got['clock'][-1] > 1.0, 60.0), \
            procs['simulator'].log_path.read_text()[-2000:]
        sp_pub.publish(c.make_pose(SETPOINT, Time()))     # stamp 0: at once
        assert probe.spin_until(lambda: got['clock'][-1] >= T_RESTART, 120.0)
        os.killpg(procs['simulator'].pid, signal.SIGKILL)
        procs['simulator'].wait()
        probe.spin_for(0.5)
        for k in got:
            got[k].clear()
        (tmp_path / 'restart').mkdir()
        procs['simulator'] = start_node('simulator', SIM, tmp_path / 'restart')
        assert probe.spin_until(lambda: got['clock'] and T_AFTER <= got['clock'][-1]
                                < T_RESTART, 120.0), \
            procs['simulator'].log_path.read_text()[-2000:]
        probe.spin_for(0.5)
    finally:
        probe.close()
        for p in procs.values():
            stop(p)

    def first(key: str, ok=lambda m: True) -> float:
        """Simulated time of the first message on the new time line."""
        ts = [m[0] if isinstance(m, tuple) else m for m in got[key]
              if (m[0] if isinstance(m, tuple) else m) < T_RESTART and ok(m)]
        return min(ts) if ts else math.inf

    t_state = first('state')
    t_tau = first('tau', lambda m: m[1] > 1e3)          # N: a real command, not a zero
    t_cmd = first('cmd')
    gt = np.array([g for g in got['gt'] if g[0] <= T_AFTER])
    dist = np.hypot(gt[:, 1] - SETPOINT[0], gt[:, 2] - SETPOINT[1])
    excursion = dist.max() - dist[0]
    two = restart_simulator(jump=True, outage=2.0, t_restart=T_RESTART, t_after=T_AFTER)
    bound = two['dist'].max() - two['dist'][0]
    logs = {k: p.log_path.read_text() for k, p in procs.items() if k != 'simulator'}
    refusals = {k: t.count('out-of-order') for k, t in logs.items()}
    print(f'\nsimulator process restarted at t = {T_RESTART:.0f} s: new time line taken at '
          f't = {t_state:.2f} s (state/odom), {t_tau:.2f} s (control/tau), {t_cmd:.2f} s '
          f'(actuators/command); distance to the setpoint {dist[0]:.2f} m at the restart, '
          f'excursion {excursion:.3f} m (bound of a 2 s outage {bound:.3f} m), {dist[-1]:.2f} m '
          f'after {T_AFTER:.0f} s; out-of-order refusals {refusals}')
    assert max(t_state, t_tau, t_cmd) <= 2.0
    assert all(v == 0 for v in refusals.values()), refusals
    assert dist[0] > 13.0                           # the vessel is back at its initial state
    assert excursion <= bound + 0.05
    assert dist[-1] < dist[0] - 3.0                 # on its way back (in one process: 9.6 m)
