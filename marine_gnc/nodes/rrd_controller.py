"""``rrd_controller``: heading keeping with rudder(-fin) roll damping (Fossen Section 13.1.5).

Subscribes
    ``imu/data`` (sensor_msgs/Imu, best effort): heading psi and roll phi from the
    orientation, roll rate p and yaw rate r from the angular velocity (``*_frd`` frame ids, or
    REP-103 FLU/ENU, converted). Every accepted message produces one ``actuators/command``
    stamped with the IMU stamp (lockstep with the simulator).
    ``state/odom`` (nav_msgs/Odometry, reliable): sway velocity v and the speed U (the last
    one received is used; before the first, v = 0 and roll feedback waits for the speed).
    ``autopilot/heading`` (std_msgs/Float64, reliable): psi_d (rad, from North, clockwise);
    until the first one the controller holds the first measured heading.
Publishes
    ``actuators/command`` (sensor_msgs/JointState, reliable): the rudder angle in
    ``position`` (rad) within +-``rudder_max``; with ``mode`` fin or fin_rudder also the fin
    angle (``fin_actuator``) within +-``fin_max``.
    ``/diagnostics`` at 1 Hz: OK running (roll feedback on/off), WARN when roll feedback is
    suspended by bad roll data (NaN, stale, |phi| > ``roll_limit``) or low speed, or while
    waiting for inputs.
Services
    ``rrd/enable`` (std_srvs/SetBool): switches the roll feedback (13.129) on and off live
    (course keeping continues), as in Figure 13.5.
    ``~/reset`` (std_srvs/Trigger): clears the yaw integrator and the filters.

Every decision is made by :class:`marine_gnc.loops.rrd.RRDLoop`; this node declares the
parameters, converts the messages, calls the loop and publishes what it returns.

Control law (the registry ``marine_gnc.control.rrd.REGISTRY``)
    LQ (``law`` lq, (13.112)-(13.116) with ``lqtracker``, weights ``Q``, ``R``) or pole
    placement (``law`` pole_placement, (13.130)-(13.133)), designed on the container ship's
    ``design_model`` at ``U0``: ``book`` is (13.134) (Example 13.3's gains), ``linearized``
    the Jacobian of the nonlinear model. Frequency separation (13.127) with ``T_l``, ``T_h``,
    integral action ``Ki`` on int(psi - psi_d). Every design change is checked (R positive
    definite, closed loop with filters and integrator stable, RRD on and off) and refused
    with the reason; the running design stays. ``law`` applies to mode rudder; the fin modes
    are LQ designs (fin: fin LQ on the roll subsystem plus the course part of the rudder LQ).

Bad input
    An IMU message with NaN/Inf roll or roll rate, a roll beyond ``roll_limit``, or a stamp
    older than ``roll_timeout`` on the node clock suspends the roll feedback (WARN on
    /diagnostics with the reason) while heading control goes on; it resumes after
    ``roll_recovery`` seconds of good data. Without a usable heading (NaN orientation) the
    heading is dead-reckoned from the yaw rate; a message without heading and yaw rate is
    refused and the last command is repeated with its stamp (never NaN).
"""

from __future__ import annotations

import math
import sys
import time

from nav_msgs.msg import Odometry
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from marine_gnc.core.config import ConfigError
from marine_gnc.loops.base import Refused
from marine_gnc.loops.rrd import node_specs, RRDCommand, RRDLoop
from marine_gnc.models.craft import load_craft
from marine_gnc.nodes import common as c
from marine_gnc.core.params import ParamSpec

#: the shell's own parameters (before the loop's)
SHELL_SPECS = (
    ParamSpec('vessel', 'container_ship', 'vessel file in config/vessels/', read_only=True),
    ParamSpec('rudder_actuator', 'rudder', 'JointState name of the rudder', read_only=True),
    ParamSpec('fin_actuator', 'fins', 'JointState name of the fin pair (modes fin, '
              'fin_rudder)', read_only=True),
)


def parameters(over: dict) -> tuple[list, str]:
    """The RRD controller's parameters for ``--help`` (for the ``vessel`` given)."""
    vessel = str(over.get('vessel', SHELL_SPECS[0].default))
    return list(SHELL_SPECS) + list(node_specs(load_craft(vessel))), f'vessel {vessel}'


def imu_roll_heading(msg: Imu) -> tuple[float, float, float, float]:
    """(phi, p, psi, r) of an Imu message; NaN where the message has no valid value.

    Orientation with covariance[0] = -1 (REP-145: no orientation) or a degenerate or
    non-finite quaternion gives NaN phi and psi; a non-finite rate gives NaN for that rate.
    """
    frd = c.is_frd(msg.header.frame_id)
    phi = psi = math.nan
    if msg.orientation_covariance[0] != -1.0:
        try:
            phi, _, psi = c.attitude_ned(msg.orientation, frd, frd)
        except ValueError:
            pass
    w = msg.angular_velocity
    rates = c.body_vector(w.x, w.y, w.z, frd)
    return float(phi), float(rates[0]), float(psi), float(rates[2])


@c.loop_views('ctl', 'design', 'rrd_enabled', 'roll_feedback_active')
class RRDControllerNode(c.GncNode):
    """The RRD controller node (a shell around :class:`RRDLoop`); see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('rrd_controller', **kwargs)
        self.vessel_name = self.declare_spec(SHELL_SPECS[0])
        self.ship = load_craft(self.vessel_name)
        self.declare_specs(SHELL_SPECS[1:])
        values = self.declare_specs(node_specs(self.ship))
        try:
            self.loop = RRDLoop(self.ship, values)
        except ValueError as exc:
            raise ConfigError('<parameters>', 'design', str(exc)) from exc
        self.loop.log = self.log
        self.refused = self.loop.refused

        self.pub_cmd = self.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
        self.create_subscription(Imu, c.IMU, self.on_imu, c.SENSOR_INPUT_QOS)
        self.create_subscription(Odometry, c.STATE_ODOM, self.on_odom, c.RELIABLE_QOS)
        self.create_subscription(Float64, c.AUTOPILOT_HEADING, self.on_heading,
                                 c.RELIABLE_QOS)
        self.create_service(SetBool, 'rrd/enable', self.on_enable)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.ready()

    # ------------------------------------------------------------------ shell
    def validate_parameters(self, changes):
        return self.loop.validate(changes)

    def apply_parameters(self, changes):
        self.loop.apply(changes)

    # ------------------------------------------------------------------ inputs
    def on_heading(self, msg: Float64) -> None:
        try:
            self.loop.on_heading(msg.data)
        except Refused as exc:
            self.refused_input(exc)

    def on_odom(self, msg: Odometry) -> None:
        try:
            _, nu = c.odom_to_eta_nu(msg)
        except ValueError as exc:
            return self.refuse(c.STATE_ODOM, str(exc))
        self.loop.on_odom(nu)

    def on_imu(self, msg: Imu) -> None:
        """One control step per IMU message; the command carries the IMU stamp."""
        phi, p, psi, r = imu_roll_heading(msg)
        try:
            out = self.loop.on_imu(phi, p, psi, r, c.stamp_to_sec(msg.header.stamp),
                                   self.now_sec())
        except Refused as exc:
            return self.refused_input(exc)
        if out is not None:
            self._publish(out, msg.header.stamp)

    def _publish(self, out: RRDCommand, stamp) -> None:
        if out.refused is not None:
            self.refused_input(out.refused)
        m = JointState()
        m.header.stamp = stamp
        names = [self.p('rudder_actuator')]
        if len(out.u) > 1:
            names.append(self.p('fin_actuator'))
        m.name = names
        m.position = [float(x) for x in out.u]
        self.pub_cmd.publish(m)

    # ------------------------------------------------------------------ services
    def on_enable(self, request, response):
        response.message = self.loop.on_enable(request.data)
        response.success = True
        return response

    def on_reset(self, request, response):
        response.message = self.loop.reset()
        response.success = True
        return response


# the name the brief asks for
RRDController = RRDControllerNode


def call_enable(on: bool, timeout: float = 20.0, args: list[str] | None = None) -> int:
    """Call ``rrd/enable`` once (the command-line switch); exit code 0 on success.

    ``python -m marine_gnc.nodes.rrd_controller enable|disable [--ros-args -r ...]`` does
    what ``ros2 service call rrd/enable std_srvs/srv/SetBool "{data: true}"`` does where the
    ros2 CLI is installed.
    """
    rclpy.init(args=args)
    node = Node('rrd_enable_cli')
    try:
        cli = node.create_client(SetBool, 'rrd/enable')
        if not cli.wait_for_service(timeout_sec=timeout):
            print('rrd/enable: no service', file=sys.stderr)
            return 1
        fut = cli.call_async(SetBool.Request(data=bool(on)))
        t_end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.1)
        res = fut.result() if fut.done() else None
        if res is None or not res.success:
            print('rrd/enable: no answer' if res is None else res.message, file=sys.stderr)
            return 1
        print(res.message)
        return 0
    finally:
        node.destroy_node()
        c.shutdown_quietly()


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc rrd_controller`` (``enable``/``disable``: the
    command-line switch of a running controller, see :func:`call_enable`)."""
    argv = list(sys.argv if args is None else args)
    if len(argv) > 1 and argv[1] in ('enable', 'disable'):
        return call_enable(argv[1] == 'enable', args=[argv[0]] + argv[2:])
    return c.run(lambda: RRDControllerNode(), args, parameters, __doc__, 'rrd_controller')


if __name__ == '__main__':
    raise SystemExit(main())
