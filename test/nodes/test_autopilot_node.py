"""The ``autopilot`` node: in-process (inputs, refusals, watchdog, live law switch) and across
processes with the simulator in lockstep (acceptance 6 of issue 3)."""

import math
import os
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool
import yaml

from marine_gnc.nodes import common as c
from marine_gnc.nodes.autopilot import Autopilot
from support.rosutil import REPO, NodeHarness, Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

TIMEOUT = 1.0     # state_timeout used in-process (s)
D = math.radians


def _imu_msg(t: float, psi: float, r: float) -> Imu:
    m = Imu()
    m.header.stamp = c.sec_to_stamp(t)
    m.header.frame_id = c.IMU_FRD
    m.orientation = c.quat_msg(0.0, 0.0, psi)
    m.angular_velocity.z = float(r)
    return m


class Harness(NodeHarness):
    """The node under test plus a helper that feeds IMU/odometry and records commands."""

    def __init__(self, domain_id: int, overrides=()):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Autopilot(context=self.ctx, parameter_overrides=[
            Parameter('state_timeout', value=TIMEOUT),
            # a node on the wall clock fed small stamps: no clock mismatch ERROR
            Parameter('clock_mismatch_lag', value=0.0), *overrides])
        h = self.helper = Node('autopilot_test_helper', context=self.ctx)
        self.pub_imu = h.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
        self.pub_odom = h.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        self.pub = {t: h.create_publisher(Float64, t, c.RELIABLE_QOS)
                    for t in (c.AUTOPILOT_HEADING, c.AUTOPILOT_SPEED, c.AUTOPILOT_DEPTH)}
        self.cmds: list[JointState] = []
        self.diags: list[DiagnosticStatus] = []
        h.create_subscription(JointState, c.ACTUATOR_COMMAND, self.cmds.append, c.RELIABLE_QOS)
        h.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 10)
        self.enable = h.create_client(SetBool, 'autopilot/enable')
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.t = 100.0
        self.psi = 0.0
        self.spin_until(lambda: self.pub_imu.get_subscription_count() > 0
                        and self.helper.count_publishers(c.ACTUATOR_COMMAND) > 0)

    def _on_diag(self, msg):
        self.diags += [s for s in msg.status if s.name.endswith('autopilot')]

    def step(self, psi=None, r=0.0, u=7.3, dt=0.1) -> JointState:
        """One IMU (and odometry) sample; returns the command it produced."""
        self.t += dt
        psi = self.psi if psi is None else psi
        self.pub_odom.publish(c.make_odom(np.zeros(3), np.array([u, 0.0, r]),
                                          c.sec_to_stamp(self.t), phi=0.0))
        n = len(self.cmds)
        self.pub_imu.publish(_imu_msg(self.t, psi, r))
        assert self.spin_until(lambda: len(self.cmds) > n, 5.0)
        return self.cmds[-1]

    def setpoint(self, topic, value):
        self.pub[topic].publish(Float64(data=float(value)))
        self.spin_for(0.1)

    def refused(self, topic):
        return self.node.refused[topic]


@pytest.fixture(scope='class')
def harness(domain_id):
    # class scope: the node is gone before the tests below share the domain with other nodes
    h = Harness(domain_id)
    yield h
    h.close()


class TestShipInProcess:
    """The container-ship autopilot in-process, one node for the class."""

    def test_one_command_per_imu_message_with_its_stamp(self, harness):
        h = harness
        cmd = h.step()
        assert c.stamp_to_sec(cmd.header.stamp) == pytest.approx(h.t)
        assert list(cmd.name) == ['rudder', 'propeller']
        assert len(cmd.position) == len(cmd.velocity) == 2
        assert abs(cmd.position[0]) < D(0.1)          # holding the first heading
        assert 6.0 < cmd.velocity[1] < 9.0            # about the trim shaft speed (rad/s)

    def test_heading_setpoint_turns_the_rudder_within_limits(self, harness):
        h = harness
        h.setpoint(c.AUTOPILOT_HEADING, D(30.0) + 2 * math.pi)      # wrapped
        assert h.node.heading_sp == pytest.approx(D(30.0))
        rudders = [h.step().position[0] for _ in range(30)]
        assert rudders[-1] > D(1.0)                   # starboard rudder for a starboard turn
        assert max(map(abs, rudders)) <= D(20.0) + 1e-12
        assert np.abs(np.diff(rudders)).max() <= D(20.0) * 0.1 + 1e-12

    def test_bad_setpoints_are_refused_and_the_previous_kept(self, harness):
        h = harness
        sp = h.node.heading_sp
        n = h.refused(c.AUTOPILOT_HEADING)
        h.setpoint(c.AUTOPILOT_HEADING, math.nan)
        assert h.refused(c.AUTOPILOT_HEADING) == n + 1 and h.node.heading_sp == sp
        h.setpoint(c.AUTOPILOT_SPEED, 6.5)
        assert h.node.speed_sp == 6.5
        for bad in (math.inf, -1.0, 100.0):
            h.setpoint(c.AUTOPILOT_SPEED, bad)
        assert h.refused(c.AUTOPILOT_SPEED) == 3 and h.node.speed_sp == 6.5
        h.setpoint(c.AUTOPILOT_DEPTH, 10.0)
        assert h.refused(c.AUTOPILOT_DEPTH) == 1      # no depth mode for a surface ship
        # a NaN IMU is refused and produces no command
        n = len(h.cmds)
        h.t += 0.1
        h.pub_imu.publish(_imu_msg(h.t, math.nan, 0.0))
        h.spin_for(0.2)
        assert len(h.cmds) == n and h.refused(c.IMU) == 1

    def test_failing_design_is_refused_and_the_running_law_stays(self, harness):
        h = harness
        res = h.node.set_parameters_atomically([Parameter('law', value='lq'),
                                                Parameter('lq.criterion', value='custom'),
                                                Parameter('lq.lambda2', value=0.0),
                                                Parameter('lq.lambda1', value=0.0)])
        assert not res.successful and 'lambda2' in res.reason
        assert h.node.law.name == 'pid' and h.node.p('law') == 'pid'
        res = h.node.set_parameters([Parameter('sliding_mode.lambda', value=0.0)])
        assert not res[0].successful and 'lambda' in res[0].reason
        res = h.node.set_parameters([Parameter('law', value='bogus')])
        assert not res[0].successful

    def test_live_law_switch_is_bumpless(self, harness):
        h = harness
        for law in ('sliding_mode', 'lq', 'sliding_mode_eigen', 'backstepping',
                    'feedback_linearization', 'pid'):
            before = [h.step(r=0.001).position[0] for _ in range(3)]
            assert h.node.set_parameters([Parameter('law', value=law)])[0].successful
            after = [h.step(r=0.001).position[0] for _ in range(5)]
            seq = before + after
            assert np.degrees(np.abs(np.diff(seq)).max()) < 1.0, law
            assert h.node.law.name == law

    def test_stale_imu_puts_the_rudder_amidships_with_error(self, harness):
        h = harness
        h.setpoint(c.AUTOPILOT_HEADING, D(60.0))
        for _ in range(10):
            h.step()
        assert abs(h.cmds[-1].position[0]) > D(0.5)
        n = len(h.cmds)
        h.spin_until(lambda: len(h.cmds) > n and h.cmds[-1].position[0] == 0.0, 3.0)
        assert h.cmds[-1].position[0] == 0.0
        assert h.cmds[-1].velocity[1] > 0.0           # shaft speed held
        h.spin_until(lambda: h.diags and h.diags[-1].level == DiagnosticStatus.ERROR, 3.0)
        assert h.diags[-1].level == DiagnosticStatus.ERROR and 'stale' in h.diags[-1].message
        # fresh IMU: control resumes from amidships without a jump
        first = h.step().position[0]
        assert abs(first) <= D(20.0) * 0.1 + 1e-12

    def test_enable_service_stops_and_restarts(self, harness):
        h = harness
        req = SetBool.Request(data=False)
        fut = h.enable.call_async(req)
        assert h.spin_until(fut.done, 5.0) and fut.result().success
        assert h.cmds[-1].position[0] == 0.0
        n = len(h.cmds)
        h.t += 0.1
        h.pub_imu.publish(_imu_msg(h.t, 0.0, 0.0))
        h.spin_for(0.2)
        assert len(h.cmds) == n                        # disabled: nothing published
        fut = h.enable.call_async(SetBool.Request(data=True))
        assert h.spin_until(fut.done, 5.0) and fut.result().success
        assert abs(h.step().position[0]) <= D(2.0) + 1e-12


def test_auv_depth_mode_commands_the_stern_plane(domain_id):
    h = Harness(domain_id, overrides=[Parameter('vessel', value='auv')])
    try:
        def step(z):
            h.t += 0.1
            m = c.make_odom(np.zeros(3), np.array([1.885, 0.0, 0.0]), c.sec_to_stamp(h.t))
            m.pose.pose.position.z = float(z)
            h.pub_odom.publish(m)
            h.spin_for(0.02)
            n = len(h.cmds)
            h.pub_imu.publish(_imu_msg(h.t, 0.0, 0.0))
            assert h.spin_until(lambda: len(h.cmds) > n, 5.0)
            return h.cmds[-1]
        cmd = step(0.0)
        assert list(cmd.name) == ['rudder', 'stern_plane', 'propeller']
        h.setpoint(c.AUTOPILOT_DEPTH, 10.0)
        planes = [step(0.0).position[1] for _ in range(40)]
        assert planes[-1] > D(0.5)                  # positive plane dives (bow down)
        assert max(map(abs, planes)) <= D(20.0) + 1e-12
        assert np.abs(np.diff([0.0] + planes)).max() <= D(20.0) * 0.1 + 1e-12
        h.setpoint(c.AUTOPILOT_DEPTH, -5.0)
        h.setpoint(c.AUTOPILOT_DEPTH, math.nan)
        assert h.refused(c.AUTOPILOT_DEPTH) == 2 and h.node.depth_sp == 10.0
    finally:
        h.close()


# ----------------------------------------------------------------------------- processes
def _start_autopilot(tmp, params, remaps=()):
    pf = tmp / 'params_autopilot.yaml'
    pf.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    log = open(tmp / 'autopilot.log', 'w')
    args = [sys.executable, '-m', 'marine_gnc.nodes.autopilot', '--ros-args',
            '--params-file', str(pf)]
    for a, b in remaps:
        args += ['-r', f'{a}:={b}']
    proc = subprocess.Popen(args, env=dict(os.environ), stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    proc.log_path = tmp / 'autopilot.log'
    return proc


def _set_remote(probe, params):
    cli = probe.node.create_client(SetParameters, '/autopilot/set_parameters')
    assert cli.wait_for_service(timeout_sec=10.0)
    req = SetParameters.Request()
    req.parameters = [ParameterMsg(name=k, value=Parameter(k, value=v).get_parameter_value())
                      for k, v in params.items()]
    fut = cli.call_async(req)
    assert probe.spin_until(fut.done, 10.0)
    return fut.result().results


def test_setpoint_cli_turns_the_ship_and_a_live_switch_keeps_the_rudder(domain_id, tmp_path):
    """Acceptance 6: simulator (container ship, lockstep) + autopilot on ground truth."""
    sim = start_node('simulator', {'vessel': 'container_ship', 'lockstep': True,
                                   'real_time_factor': 1000.0, 'heading_noise_std': 0.0,
                                   'rate_noise_std': 0.0}, tmp_path)
    ap = _start_autopilot(tmp_path, {'use_sim_time': True},
                          remaps=[(c.STATE_ODOM, c.GT_ODOM)])
    probe = Probe(domain_id, 'autopilot_probe')
    probe.listen(Odometry, c.GT_ODOM, c.RELIABLE_QOS)
    probe.listen(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
    try:
        # lockstep: time only advances when the autopilot answers
        assert probe.spin_until(lambda: len(probe.msgs[c.ACTUATOR_COMMAND]) > 10, 40.0), \
            ap.log_path.read_text()
        env = dict(os.environ)
        env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
        cli = subprocess.Popen([sys.executable, '-m', 'marine_gnc.nodes.setpoint', 'heading',
                                '--deg', '30'], env=env, stdout=subprocess.PIPE, text=True)
        while cli.poll() is None:
            probe.spin_for(0.1)
        assert cli.returncode == 0

        def heading():
            eta, _ = c.odom_to_eta_nu(probe.msgs[c.GT_ODOM][-1])
            return math.degrees(eta[2])

        assert probe.spin_until(lambda: heading() > 15.0, 60.0), heading()
        # mid-turn: switch laws live; every command is recorded with its stamp
        for law in ('sliding_mode', 'lq'):
            n0 = len(probe.msgs[c.ACTUATOR_COMMAND])
            res = _set_remote(probe, {'law': law})
            assert res[0].successful, res[0].reason
            probe.spin_until(lambda: len(probe.msgs[c.ACTUATOR_COMMAND]) > n0 + 200, 30.0)
            cmds = probe.msgs[c.ACTUATOR_COMMAND][n0 - 50:]
            rud = np.array([m.position[0] for m in cmds])
            # per control period: under load the probe's depth-10 reader can miss commands
            # (hog run of e017600: a 3.7 deg step across a gap), the rate limit allows more
            gap = np.diff([c.stamp_to_sec(m.header.stamp) for m in cmds])
            periods = np.maximum(1.0, np.round(gap / np.median(gap)))
            jump = np.degrees((np.abs(np.diff(rud)) / periods).max())
            print(f'switch to {law} at {heading():.1f} deg: largest rudder step {jump:.4f} deg '
                  f'per period ({int(np.sum(periods > 1))} gaps in what the probe got)')
            assert jump < 1.0, law
        # a failing design is refused across processes too
        res = _set_remote(probe, {'sliding_mode.lambda': 0.0})
        assert not res[0].successful and 'lambda' in res[0].reason
        assert probe.spin_until(lambda: heading() > 29.0, 60.0), heading()
        stamps = [c.stamp_to_sec(m.header.stamp) for m in probe.msgs[c.ACTUATOR_COMMAND]]
        assert np.all(np.diff(stamps) > 0)          # one command per IMU tick, in order
    finally:
        probe.close()
        assert stop(ap) == 0, ap.log_path.read_text()
        stop(sim)


def test_auv_depth_change_across_processes(domain_id, tmp_path):
    """Simulator (NPS AUV II, lockstep) + autopilot: a 10 m depth setpoint from the CLI."""
    sim = start_node('simulator', {'vessel': 'auv', 'lockstep': True,
                                   'real_time_factor': 1000.0}, tmp_path)
    ap = _start_autopilot(tmp_path, {'use_sim_time': True, 'vessel': 'auv'},
                          remaps=[(c.STATE_ODOM, c.GT_ODOM)])
    probe = Probe(domain_id, 'autopilot_auv_probe')
    probe.listen(Odometry, c.GT_ODOM, c.RELIABLE_QOS)
    probe.listen(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
    try:
        assert probe.spin_until(lambda: len(probe.msgs[c.ACTUATOR_COMMAND]) > 10, 40.0), \
            ap.log_path.read_text()
        cli = subprocess.Popen([sys.executable, '-m', 'marine_gnc.nodes.setpoint', 'depth',
                                '10'], env=dict(os.environ), stdout=subprocess.PIPE)
        while cli.poll() is None:
            probe.spin_for(0.1)
        assert cli.returncode == 0
        t0 = c.stamp_to_sec(probe.msgs[c.GT_ODOM][-1].header.stamp)

        def t_sim():
            return c.stamp_to_sec(probe.msgs[c.GT_ODOM][-1].header.stamp) - t0

        assert probe.spin_until(lambda: t_sim() > 150.0, 60.0), t_sim()
        z = np.array([m.pose.pose.position.z for m in probe.msgs[c.GT_ODOM]])
        planes = np.array([m.position[1] for m in probe.msgs[c.ACTUATOR_COMMAND]])
        print(f'AUV depth: max {z.max():.3f} m, final {z[-1]:.3f} m, '
              f'max plane {np.degrees(np.abs(planes).max()):.2f} deg')
        assert z.max() < 11.0                              # overshoot < 10 %
        assert abs(z[-1] - 10.0) < 0.1
        assert np.abs(planes).max() <= D(20.0) + 1e-12
    finally:
        probe.close()
        assert stop(ap) == 0, ap.log_path.read_text()
        stop(sim)
