"""The simulator as its own process: inputs, refusals, live parameters and lockstep."""

import math

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, NavSatFix

from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]


def _refused(probe, topic):
    for arr in reversed(probe.msgs[c.DIAGNOSTICS]):
        for st in arr.status:
            if st.name.endswith('/simulator'):
                return int({kv.key: kv.value for kv in st.values}.get(f'refused {topic}', 0))
    return 0


def _set(probe, name, value):
    cli = probe.node.create_client(SetParameters, '/simulator/set_parameters')
    assert cli.wait_for_service(timeout_sec=10.0)
    req = SetParameters.Request()
    req.parameters = [ParameterMsg(name=name, value=Parameter(name, value=value)
                                   .get_parameter_value())]
    fut = cli.call_async(req)
    assert probe.spin_until(fut.done, 10.0)
    return fut.result().results[0]


def _probe(domain_id):
    p = Probe(domain_id, 'sim_probe')
    p.listen(Odometry, c.GT_ODOM, c.RELIABLE_QOS)
    p.listen(NavSatFix, c.GNSS, c.SENSOR_QOS)
    p.listen(Imu, c.IMU, c.SENSOR_QOS)
    p.listen(Clock, c.CLOCK, 10)
    p.listen(DiagnosticArray, c.DIAGNOSTICS, 100)
    return p


def test_ideal_force_commands_and_refusals(domain_id, tmp_path):
    sim = start_node('simulator', {'real_time_factor': 10.0, 'wave_hs': 0.0,
                                   'current_speed': 0.0, 'wind_speed': 0.0,
                                   'wind_mean_std': 0.0, 'wind_gust_std': 0.0,
                                   'current_speed_std': 0.0}, tmp_path)
    p = _probe(domain_id)
    try:
        pub_tau = p.node.create_publisher(c.WrenchStamped, c.TAU_IDEAL, c.RELIABLE_QOS)
        pub_cmd = p.node.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
        assert p.spin_until(lambda: len(p.msgs[c.GT_ODOM]) > 5, 20.0)
        # an ideal surge force of 200 kN for 10 s of simulated time
        X = 2e5
        t0 = c.stamp_to_sec(p.msgs[c.GT_ODOM][-1].header.stamp)
        u0 = c.odom_to_eta_nu(p.msgs[c.GT_ODOM][-1])[1][0]

        def sim_t():
            return c.stamp_to_sec(p.msgs[c.GT_ODOM][-1].header.stamp)
        while sim_t() < t0 + 10.0:
            pub_tau.publish(c.make_wrench([X, 0.0, 0.0], c.sec_to_stamp(sim_t())))
            p.spin_for(0.02)
        u1 = c.odom_to_eta_nu(p.msgs[c.GT_ODOM][-1])[1][0]
        M11 = load_vessel().M[0, 0]
        a = (u1 - u0) / (sim_t() - t0)
        assert 0.8 * X / M11 < a < 1.1 * X / M11      # damping takes a little
        # bad commands are refused and counted
        bad = JointState(name=['no_such_thruster'], effort=[1.0])
        bad.header.stamp = c.sec_to_stamp(sim_t())
        pub_cmd.publish(bad)
        nan = JointState(name=['bow_tunnel_1'], effort=[math.nan])
        nan.header.stamp = c.sec_to_stamp(sim_t())
        pub_cmd.publish(nan)
        assert p.spin_until(lambda: _refused(p, c.ACTUATOR_COMMAND) >= 2, 15.0)
        # live parameters: GNSS off stops fixes; an unknown failed actuator is refused
        assert _set(p, 'gnss_enabled', False).successful
        p.spin_for(0.5)
        n = len(p.msgs[c.GNSS])
        p.spin_for(1.5)
        assert len(p.msgs[c.GNSS]) == n
        res = _set(p, 'failed_actuators', ['bogus'])
        assert not res.successful and 'unknown actuators' in res.reason
        assert not _set(p, 'wave_hs', -1.0).successful
    finally:
        p.close()
        assert stop(sim) == 0


def test_lockstep_waits_for_the_command_of_each_period(domain_id, tmp_path):
    sim = start_node('simulator', {'lockstep': True, 'lockstep_timeout': 0.5,
                                   'real_time_factor': 1000.0}, tmp_path)
    p = _probe(domain_id)
    names = load_vessel().layout.names
    try:
        pub = p.node.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)

        def answer(msg):
            cmd = JointState(name=names, effort=[0.0] * len(names))
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)
        p.node.create_subscription(Imu, c.IMU, answer, c.SENSOR_QOS)
        assert p.spin_until(lambda: len(p.msgs[c.IMU]) >= 100, 30.0)
        stamps = [c.stamp_to_sec(m.header.stamp) for m in p.msgs[c.IMU]]
        # one IMU message per control period, none skipped
        assert all(abs(b - a - 0.1) < 1e-6 for a, b in zip(stamps, stamps[1:]))
    finally:
        p.close()
        assert stop(sim) == 0
    # without an answer, time advances one period per lockstep_timeout (wall)
    sim = start_node('simulator', {'lockstep': True, 'lockstep_timeout': 0.5,
                                   'real_time_factor': 1000.0}, tmp_path)
    p = _probe(domain_id)
    try:
        pub = p.node.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
        assert p.spin_until(lambda: len(p.msgs[c.IMU]) >= 1, 30.0)
        n = len(p.msgs[c.IMU])
        p.spin_for(2.0)
        assert len(p.msgs[c.IMU]) - n <= 5
    finally:
        p.close()
        assert stop(sim) == 0
