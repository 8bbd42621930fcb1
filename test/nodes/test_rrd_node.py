"""rrd_controller: in-process (bad roll data, service, refused designs) and across processes
(simulator with the container ship in waves, lockstep; rrd/enable switched from the command
line changes the roll-rate standard deviation)."""

import math
import os
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from marine_gnc.nodes import common as c
from marine_gnc.nodes.rrd_controller import RRDControllerNode
from support.rosutil import REPO, NodeHarness, Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

T_PHASE = 600.0     # simulated seconds per phase (off, on, off)
T_SETTLE = 60.0     # skipped after each switch
PERIOD = 0.5        # control period (s): 2 Hz is ample for a 30 s roll period


def imu_msg(t, phi=0.0, p=0.0, psi=0.0, r=0.0) -> Imu:
    m = Imu()
    m.header.stamp = c.sec_to_stamp(t)
    m.header.frame_id = c.IMU_FRD
    m.orientation = c.quat_msg(phi, 0.0, psi)
    m.angular_velocity.x, m.angular_velocity.z = float(p), float(r)
    return m


class Harness(NodeHarness):
    def __init__(self, domain_id: int, overrides=()):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = RRDControllerNode(context=self.ctx, parameter_overrides=[
            Parameter('roll_recovery', value=0.5), *overrides])
        self.helper = Node('rrd_test_helper', context=self.ctx)
        h = self.helper
        self.pub_imu = h.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
        self.pub_odom = h.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        self.pub_hdg = h.create_publisher(Float64, c.AUTOPILOT_HEADING, c.RELIABLE_QOS)
        self.cmds: list[JointState] = []
        self.diags: list[DiagnosticStatus] = []
        h.create_subscription(JointState, c.ACTUATOR_COMMAND, self.cmds.append,
                              c.RELIABLE_QOS)
        h.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 10)
        self.enable = h.create_client(SetBool, 'rrd/enable')
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.spin_until(lambda: self.pub_imu.get_subscription_count() > 0
                        and h.count_publishers(c.ACTUATOR_COMMAND) > 0)

    def _on_diag(self, msg):
        self.diags += [s for s in msg.status if s.name.endswith('rrd_controller')]

    def now(self) -> float:
        return self.node.now_sec()

    def odom(self, u=7.3, v=0.0):
        m = c.make_odom(np.zeros(3), np.array([u, v, 0.0]), c.sec_to_stamp(self.now()))
        self.pub_odom.publish(m)
        self.spin_for(0.05)

    def imu(self, t=None, **kw) -> JointState:
        n = len(self.cmds)
        self.pub_imu.publish(imu_msg(self.now() if t is None else t, **kw))
        assert self.spin_until(lambda: len(self.cmds) > n), 'no command for an IMU message'
        return self.cmds[-1]

    def call(self, on: bool):
        assert self.enable.wait_for_service(timeout_sec=5.0)
        fut = self.enable.call_async(SetBool.Request(data=on))
        assert self.spin_until(fut.done)
        return fut.result()


@pytest.fixture
def hx(domain_id):
    h = Harness(domain_id)
    yield h
    h.close()


def test_one_command_per_imu_stamp_and_roll_feedback_switched_by_service(hx):
    hx.odom()
    hx.pub_hdg.publish(Float64(data=math.radians(5.0)))
    hx.spin_for(0.05)
    t = hx.now()
    cmd = hx.imu(t, psi=0.0)
    want = c.sec_to_stamp(t)           # the IMU message's stamp, to the nanosecond
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (want.sec, want.nanosec)
    assert cmd.name == ['rudder'] and len(cmd.position) == 1
    assert cmd.position[0] > 0.0        # psi < psi_d: positive rudder turns to starboard
    assert abs(cmd.position[0]) <= math.radians(20.0) + 1e-12
    assert hx.node.roll_feedback_active
    # the roll part acts: a roll rate moves the rudder (Kr1 = 16.1 rad per rad/s)
    d0 = hx.imu(p=0.0).position[0]
    d1 = hx.imu(p=0.005).position[0]
    assert d1 - d0 == pytest.approx(-0.005 * 16.12, rel=0.2)
    assert hx.call(False).success
    assert not hx.node.rrd_enabled
    d2 = hx.imu(p=0.005).position[0]
    d3 = hx.imu(p=-0.005).position[0]
    assert abs(d3 - d2) < 1e-3          # roll rate no longer used
    assert hx.call(True).success and hx.node.rrd_enabled


@pytest.mark.parametrize('bad', ['nan_rate', 'big_roll', 'stale'])
def test_bad_roll_data_suspends_roll_feedback_with_warn_and_keeps_heading(hx, bad):
    hx.odom()
    hx.imu(psi=0.0)
    hx.pub_hdg.publish(Float64(data=math.radians(10.0)))
    hx.spin_for(0.05)
    n = len(hx.diags)
    if bad == 'nan_rate':
        cmd = hx.imu(p=math.nan, psi=0.0)
    elif bad == 'big_roll':
        cmd = hx.imu(phi=math.radians(70.0), psi=0.0)
    else:
        hx.node.set_parameters([Parameter('roll_timeout', value=0.2)])
        hx.spin_for(0.7)
        cmd = hx.imu(t=hx.now() - 0.5, psi=0.0)      # newer than the last, but 0.5 s old
    assert all(math.isfinite(x) for x in cmd.position)
    assert cmd.position[0] > 0.0                 # heading control goes on
    assert not hx.node.roll_feedback_active
    # the first status that is not OK after the bad input (a 1 Hz status published before it
    # may still arrive after it on a loaded machine: an event, not a count of messages)
    ok = c.diag_level(DiagnosticStatus(level=DiagnosticStatus.OK))
    assert hx.spin_until(lambda: any(c.diag_level(d) != ok for d in hx.diags[n:]), 5.0)
    st = next(d for d in hx.diags[n:] if c.diag_level(d) != ok)
    assert c.diag_level(st) == c.diag_level(DiagnosticStatus(level=DiagnosticStatus.WARN))
    assert 'suspended' in st.message
    if bad != 'stale':
        # good data again for roll_recovery (0.5 s): roll feedback resumes
        for _ in range(8):
            hx.spin_for(0.1)
            hx.imu(psi=0.0)
        assert hx.node.roll_feedback_active


def test_bad_designs_are_refused_with_the_reason(hx):
    res = hx.node.set_parameters([Parameter('R', value=0.0)])[0]
    assert not res.successful and 'positive definite' in res.reason
    res = hx.node.set_parameters_atomically([Parameter('design_model', value='linearized'),
                                             Parameter('T_l', value=10.0)])
    assert not res.successful and 'unstable' in res.reason
    assert hx.node.p('R') == 5.0
    ok = hx.node.set_parameters_atomically([Parameter('design_model', value='linearized'),
                                            Parameter('T_l', value=0.0)])
    assert ok.successful
    assert hx.node.design[2][0, 2] == pytest.approx(-46.71, abs=0.01)   # Jacobian LQ gain


def test_fin_modes_publish_rudder_and_fin_and_pole_placement_is_selectable(hx):
    hx.odom()
    res = hx.node.set_parameters_atomically([Parameter('mode', value='fin_rudder'),
                                             Parameter('design_model', value='linearized'),
                                             Parameter('T_l', value=0.0)])
    assert res.successful, res.reason
    hx.imu(p=0.0, phi=0.0)                # the high pass starts in steady state
    cmd = hx.imu(p=0.02, phi=0.0)
    assert cmd.name == ['rudder', 'fins'] and len(cmd.position) == 2
    assert abs(cmd.position[1]) <= math.radians(25.0) + 1e-12
    assert cmd.position[1] < 0.0          # fins oppose a starboard roll rate
    assert hx.node.set_parameters([Parameter('mode', value='fin')])[0].successful
    cmd = hx.imu(p=0.0, phi=0.0)
    assert len(cmd.position) == 2
    res = hx.node.set_parameters_atomically([Parameter('mode', value='rudder'),
                                             Parameter('law', value='pole_placement')])
    # pole placement on the Jacobian with the book's poles is unstable behind T_h = 20 s
    assert not res.successful and 'unstable' in res.reason
    res = hx.node.set_parameters_atomically([Parameter('mode', value='rudder'),
                                             Parameter('law', value='pole_placement'),
                                             Parameter('design_model', value='book')])
    assert res.successful, res.reason
    assert len(hx.imu().position) == 1
    bad = hx.node.set_parameters([Parameter('pole.yaw_poles', value=[-0.1, 0.1, -0.2])])[0]
    assert not bad.successful


# --------------------------------------------------------------------------- acceptance 5
def _cli(*args):
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.rrd_controller', *args],
                          env=env, capture_output=True, text=True, timeout=60)


def test_rrd_enable_from_the_command_line_switches_roll_damping_in_a_running_simulation(
        domain_id, tmp_path):
    """Figure 13.5 across processes: RRD off, on, off again (600 s each, simulated).

    ``python -m marine_gnc.nodes.rrd_controller enable`` switches roll damping on (as
    ``ros2 service call rrd/enable ...`` would), a service call from the test switches it off.
    The simulator is paused during each switch, so it lands on a known simulated time. The
    controller is designed on the nonlinear model's own linearization (``design_model``
    linearized, T_l = 0). A lightly damped roll (zeta 0.043 open loop) makes short windows
    noisy, hence the moderate thresholds; the long core runs in test_rrd.py give the figures.
    """
    sim = start_node('simulator', {
        'vessel': 'container_ship', 'lockstep': True, 'lockstep_timeout': 2.0,
        'real_time_factor': 1000.0, 'initial_speed': 7.3, 'publish_clock': True,
        'control_period': PERIOD, 'step_size': 0.1,
        'wave_hs': 2.0, 'wave_tp': 8.0, 'wave_direction_from': math.radians(30.0) - math.pi,
        'seed': 3}, tmp_path)
    wall = [time.monotonic()]
    p = Probe(domain_id, 'rrd_probe')
    p.listen(Odometry, c.GT_ODOM, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    # the probe listens before the loop closes (the lockstep simulator starts then)
    assert p.spin_until(lambda: p.node.count_publishers(c.GT_ODOM) > 0, 20.0)
    pf = tmp_path / 'params_rrd.yaml'
    pf.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n    enabled: false\n'
                  '    design_model: linearized\n    T_l: 0.0\n')
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    log = open(tmp_path / 'rrd.log', 'w')
    ctl = subprocess.Popen(
        [sys.executable, '-m', 'marine_gnc.nodes.rrd_controller', '--ros-args', '--params-file',
         str(pf), '-r', f'{c.STATE_ODOM}:={c.GT_ODOM}'], env=env, stdout=log,
        stderr=subprocess.STDOUT, start_new_session=True)
    params = AsyncParameterClient(p.node, 'simulator')
    enable = p.node.create_client(SetBool, 'rrd/enable')

    def t_last():
        m = p.msgs[c.GT_ODOM]
        return c.stamp_to_sec(m[-1].header.stamp) if m else 0.0

    def pause(on: bool):
        fut = params.set_parameters([Parameter('paused', value=on)])
        assert p.spin_until(fut.done, 10.0) and fut.result().results[0].successful

    def logs():
        return (sim.log_path.read_text()[-2000:] + (tmp_path / 'rrd.log').read_text()[-2000:])

    switches = []
    try:
        assert params.wait_for_services(timeout_sec=20.0)
        for on, t_at in ((True, T_PHASE), (False, 2 * T_PHASE)):
            assert p.spin_until(lambda: t_last() >= t_at - 10.0, 60.0), logs()
            wall.append(time.monotonic())
            pause(True)
            p.spin_for(0.1)
            t0 = t_last()
            if on:      # the command line switches it on, a service call from here off
                res = _cli('enable')
                assert res.returncode == 0, res.stderr
                assert 'roll feedback enabled' in res.stdout
            else:
                assert enable.wait_for_service(timeout_sec=10.0)
                fut = enable.call_async(SetBool.Request(data=False))
                assert p.spin_until(fut.done, 10.0) and fut.result().success
                assert 'disabled' in fut.result().message
            wall.append(time.monotonic())
            pause(False)
            switches.append(t0)
        assert p.spin_until(lambda: t_last() >= switches[1] + T_PHASE, 60.0), logs()
        wall.append(time.monotonic())
        print('\nwall times (s):', np.round(np.diff(wall), 1))
    finally:
        p.close()
        code = stop(ctl)
        assert stop(sim) == 0
    assert code == 0, logs()
    t = np.array([c.stamp_to_sec(m.header.stamp) for m in p.msgs[c.GT_ODOM]])
    rate = np.array([m.twist.twist.angular.x for m in p.msgs[c.GT_ODOM]])

    def std(a, b):
        k = (t >= a) & (t <= b)
        assert k.sum() > 0.7 * (b - a) / PERIOD
        return float(np.std(rate[k]))

    s_off1 = std(T_SETTLE, switches[0])
    s_on = std(switches[0] + T_SETTLE, switches[1])
    s_off2 = std(switches[1] + T_SETTLE, switches[1] + T_PHASE)
    red = 100.0 * (s_off1 - s_on) / s_off1
    print(f'\nacross processes: roll-rate std off {s_off1:.4f}, on {s_on:.4f}, off again '
          f'{s_off2:.4f} rad/s; reduction {red:.0f} %; switched at {switches} s')
    assert s_on < 0.7 * s_off1
    assert s_off2 > 1.4 * s_on
