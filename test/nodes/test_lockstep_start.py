"""Issue 14: a lockstep loop started by hand, one node after the other, as a user does with
``ros2 run`` in four terminals.

The simulator first, alone: simulated time holds at 0 (no sensor subscriber, no actuator
publisher; a WARN every 10 s names what is missing). Then the observer and the allocation:
still 0, because the loop is not closed (the allocation hears ``/clock`` and the actuator
health, but nothing sends it a tau: the controller is missing); this used to start the run,
and every period went quiet without a controller. Then the controller: time starts, and the
first commands come from the first periods with a fix, as in a run started all at once.
"""

from __future__ import annotations

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

DP = {'use_sim_time': True}


def test_time_holds_until_the_loop_started_by_hand_is_closed(domain_id, tmp_path):
    procs = {'simulator': start_node('simulator', {'lockstep': True, 'real_time_factor': 10.0,
                                                   'seed': 3}, tmp_path)}
    probe = Probe(domain_id, 'start_probe')
    clock: list = []
    cmds: list = []
    probe.node.create_subscription(Clock, c.CLOCK,
                                   lambda m: clock.append(c.stamp_to_sec(m.clock)), 10)
    # deep history: a probe that falls behind on a loaded machine must not lose commands
    probe.node.create_subscription(JointState, c.ACTUATOR_COMMAND,
                                   lambda m: cmds.append(c.stamp_to_sec(m.header.stamp)),
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    try:
        assert probe.spin_until(lambda: 'simulator' in probe.node.get_node_names(), 30.0)
        probe.spin_for(3.0)
        alone = max(clock, default=0.0)
        for n in ('kalman_observer', 'allocation'):
            procs[n] = start_node(n, DP, tmp_path)
        assert probe.spin_until(lambda: probe.node.count_publishers(c.ACTUATOR_COMMAND) > 0
                                and probe.node.count_subscribers(c.IMU) > 0, 30.0)
        probe.spin_for(5.0)
        unclosed = max(clock, default=0.0)
        procs['dp_controller'] = start_node('dp_controller', DP, tmp_path)
        assert probe.spin_until(lambda: clock and clock[-1] > 10.0, 60.0), \
            procs['simulator'].log_path.read_text()[-2000:]
        log = procs['simulator'].log_path.read_text()
        print(f'\nsimulated time: {alone:.1f} s with the simulator alone, {unclosed:.1f} s with '
              f'observer and allocation for 5 s, then {clock[-1]:.1f} s; first command stamped '
              f'{min(cmds):.1f} s, {len(cmds)} commands')
        assert alone == 0.0 and unclosed == 0.0
        assert 'starting anyway' not in log
        assert min(cmds) <= 1.0                     # from the first periods with a fix
        # then one for every period (none went quiet), but the last ones still in flight
        probe.spin_for(1.0)
        periods = {round(t * 10) for t in cmds}
        assert len(periods) >= round(10 * (max(cmds) - min(cmds))) + 1 - 2, sorted(periods)
    finally:
        probe.close()
        for p in procs.values():
            stop(p)
