"""The simulator node with a craft (container ship) in lockstep, as its own process."""

import math

import numpy as np
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from marine_gnc.sim.craft import CraftPlant
from marine_gnc.models import container as cs
from marine_gnc.models.craft import load_craft
from marine_gnc.models.linearize import trim
from marine_gnc.nodes import common as c
from marine_gnc.nodes.simulator import is_craft_vessel, Simulator
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

DELTA = math.radians(10.0)
T_END = 60.0


def test_rudder_command_turns_the_container_ship_as_the_core_model(domain_id, tmp_path):
    ship = load_craft('container_ship')
    x0, u0 = trim(ship, 7.3)
    sim = start_node('simulator', {'vessel': 'container_ship', 'lockstep': True,
                                   'lockstep_timeout': 2.0, 'real_time_factor': 1000.0,
                                   'initial_speed': 7.3, 'publish_clock': False}, tmp_path)
    p = Probe(domain_id, 'craft_probe')
    p.listen(Odometry, c.GT_ODOM, c.RELIABLE_QOS)
    p.listen(Imu, c.IMU, c.SENSOR_QOS)
    try:
        pub = p.node.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)

        def answer(msg):
            cmd = JointState(name=['rudder', 'propeller'], position=[DELTA, 0.0],
                             velocity=[0.0, float(u0[1])])
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)
        p.node.create_subscription(Imu, c.IMU, answer, c.SENSOR_QOS)

        def t_last():
            m = p.msgs[c.GT_ODOM]
            return c.stamp_to_sec(m[-1].header.stamp) if m else 0.0
        assert p.spin_until(lambda: t_last() >= T_END - 1e-6, 60.0), sim.log_path.read_text()
        odo = {round(c.stamp_to_sec(m.header.stamp), 3): m for m in p.msgs[c.GT_ODOM]}
        imu = p.msgs[c.IMU]
    finally:
        p.close()
        assert stop(sim) == 0
    # the core model with the same command: rudder from the first period on (the command of
    # the measurement stamped t acts from t)
    plant = CraftPlant(ship, x0, dt=0.05, u0=u0)
    ref = {}
    for k in range(int(round(T_END / 0.05))):
        if k >= 2:
            plant.command([DELTA, u0[1]])
        plant.step()
        if (k + 1) % 2 == 0:
            ref[round(plant.t, 3)] = plant.x.copy()
    common = sorted(set(odo) & set(ref))
    assert len(common) > 0.9 * T_END / 0.1
    r_sim = np.array([odo[t].twist.twist.angular.z for t in common])
    r_ref = np.array([ref[t][cs.IR] for t in common])
    # starboard turn (positive rudder gives r > 0 in this model), as fast as the core model
    assert r_sim[-1] > 0.004
    # (in lockstep the two runs are bitwise equal; a lockstep miss would shift a command)
    assert np.abs(r_sim - r_ref).max() < 1e-3 * abs(r_ref[-1])
    # roll in the IMU quaternion (VRU noise 0.05 deg), heel outward in the turn
    t_imu = round(c.stamp_to_sec(imu[-1].header.stamp), 3)
    phi_ref = ref[t_imu][cs.IPHI]
    assert phi_ref < 0.0
    assert abs(_roll(imu[-1]) - phi_ref) < math.radians(0.3)


def _roll(msg: Imu) -> float:
    q = msg.orientation
    return math.atan2(2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x ** 2 + q.y ** 2))


def _cmd(stamp, names, position=(), velocity=()):
    m = JointState(name=list(names), position=list(position), velocity=list(velocity))
    m.header.stamp = c.sec_to_stamp(stamp)
    return m


def test_craft_mode_takes_commands_by_name_and_refuses_bad_ones(domain_id):
    assert is_craft_vessel('container_ship') and not is_craft_vessel('supply_vessel')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = None
    try:
        node = Simulator(context=ctx, parameter_overrides=[
            Parameter('vessel', value='container_ship'), Parameter('wave_hs', value=2.0),
            Parameter('initial_heading', value=0.5)])
        plant = node.plant
        assert node.craft_mode and len(plant.disturbances) == 2     # constant load + waves
        assert plant.x[cs.IPSI] == 0.5 and plant.x[cs.IU] == 7.3
        n0 = plant.cmd[1]
        node.on_craft_command(_cmd(1.0, ['rudder'], position=[0.1]))
        assert plant.cmd[0] == 0.1 and plant.cmd[1] == n0     # a partial command
        node.on_craft_command(_cmd(1.1, ['rudder', 'propeller'], position=[0.2, 0.0],
                                   velocity=[0.0, 5.0]))
        assert list(plant.cmd) == [0.2, 5.0]
        bad = [_cmd(1.2, ['rudder'], position=[math.nan]),
               _cmd(1.2, ['no_such_rudder'], position=[0.1]),
               _cmd(1.2, ['propeller'], position=[1.0]),        # shaft speed not in velocity
               _cmd(1.0, ['rudder'], position=[0.3]),           # older than the last one
               _cmd(1.2, [], position=[])]
        for m in bad:
            node.on_craft_command(m)
        assert node.refused[c.ACTUATOR_COMMAND] == len(bad)
        assert list(plant.cmd) == [0.2, 5.0]                 # the last good command stays
        # watchdog: rudder amidships, shaft held
        node._craft_timeout()
        assert list(plant.cmd) == [0.0, 5.0]
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
