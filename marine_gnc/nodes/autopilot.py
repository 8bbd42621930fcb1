"""``autopilot``: heading and speed autopilot of a rudder-steered craft, law by parameter.

Subscribes
    ``imu/data`` (sensor_msgs/Imu, best effort): heading and yaw rate (a real autopilot runs
    on the gyrocompass). Every accepted message produces one ``actuators/command`` stamped
    with the IMU stamp (event-driven, so the simulator's lockstep works).
    ``state/odom`` (nav_msgs/Odometry, reliable): surge and sway speed (remap to
    ``ground_truth/odom`` to run without an observer).
    ``autopilot/heading`` (std_msgs/Float64, reliable): heading setpoint (rad from North,
    clockwise; wrapped to [-pi, pi)).
    ``autopilot/speed`` (std_msgs/Float64, reliable): surge speed setpoint (m/s,
    0..``max_speed``).
    ``autopilot/depth`` (std_msgs/Float64, reliable): depth setpoint (m, positive down,
    0..``max_depth``) for a craft with stern planes (an AUV: the pitch-and-depth sliding mode
    (13.613)-(13.621) of :mod:`marine_gnc.control.depth`); refused with a reason for a ship.
Publishes
    ``actuators/command`` (sensor_msgs/JointState, reliable): the craft's rudder (angle in
    ``position``, rad), stern plane if any (``position``, rad) and propeller (shaft speed in
    ``velocity``, rad/s), always within the servo limits of the vessel YAML (magnitude and
    rate).
    ``/diagnostics`` at 1 Hz: OK running or disabled, WARN waiting for IMU / stale speed,
    ERROR stale IMU (rudder amidships).
Services
    ``autopilot/enable`` (std_srvs/SetBool): disabling commands the rudder amidships once and
    then publishes nothing; enabling restarts the reference from the current heading.
    ``~/reset`` (std_srvs/Trigger): clears the integral states, restarts the reference.

Behaviour
    - Until a heading setpoint arrives the first measured heading is held; until a speed
      setpoint arrives the first measured speed (or the service speed) is held.
    - The third-order reference model (13.210) with rate/acceleration limits turns a setpoint
      step into psi_d, r_d, r_d_dot.
    - ``law`` and every gain can be changed live (``ros2 param set``); a failing design is
      refused with the reason and the running law stays. A switch is bumpless: the new law
      starts from the running rudder command (integral state or decaying offset).
    - No accepted IMU message for ``state_timeout`` (node clock): rudder amidships (shaft
      held) once per ``watchdog_period`` and ERROR on /diagnostics.
    - NaN/Inf or out-of-range setpoints and inputs are refused (throttled log, counted); the
      previous value is kept.
    - A new setpoint value is logged at INFO; a repeated one, and each setpoint of a stream
      (a guidance at 10 Hz: setpoints less than 0.5 s apart, until a 5 s gap), at DEBUG.
    - Defaults per craft: the ``defaults.autopilot`` section of the vessel YAML (CyberShip
      II: ``los_backstepping`` and the reference limits of its S-path); without one, the
      defaults of the parameter table.

Every decision is made by :class:`marine_gnc.loops.autopilot.AutopilotLoop`; this node
declares its parameters (the laws' from :data:`marine_gnc.control.heading.HEADING_LAWS`),
converts messages and publishes what the loop returns.
"""

from __future__ import annotations

import time

from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from marine_gnc.loops import autopilot as core
from marine_gnc.loops.autopilot import HEADING_LAWS, AutopilotDesign
from marine_gnc.loops.base import Refused
from marine_gnc.nodes import common as c

#: the ``law`` choices: every registered heading law (Theorem 13.2 included)
NODE_LAWS = HEADING_LAWS.names()


@c.loop_views('craft', 'law', 'model', 'depth_ctrl', 'enabled', 'heading_sp', 'speed_sp',
              'depth_sp')
class Autopilot(c.GncNode):
    """The autopilot node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('autopilot', **kwargs)
        self.vessel_name = self.declare_spec(core.VESSEL)
        craft = core.load_autopilot_craft(self.vessel_name)
        values = self.declare_specs(core.base_specs(craft, self.vessel_name))
        self.watchdog_period = values['watchdog_period']
        # the control model is identified here once: the laws' defaults depend on it
        design = AutopilotDesign(craft, values['design_speed'], self.vessel_name)
        self.declare_specs(core.design_specs(design))
        names = [s.name for s in core.specs(design)]
        self.loop = core.AutopilotLoop(design, self.values(names), log=self.log)
        self.refused = self.loop.refused

        self.pub_cmd = self.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
        self.create_subscription(Imu, c.IMU, self.on_imu, c.SENSOR_INPUT_QOS)
        self.create_subscription(Odometry, c.STATE_ODOM, self.on_odom, c.RELIABLE_QOS)
        self.create_subscription(Float64, c.AUTOPILOT_HEADING, self.on_heading, c.RELIABLE_QOS)
        self.create_subscription(Float64, c.AUTOPILOT_SPEED, self.on_speed, c.RELIABLE_QOS)
        self.create_subscription(Float64, c.AUTOPILOT_DEPTH, self.on_depth, c.RELIABLE_QOS)
        self.create_service(SetBool, 'autopilot/enable', self.on_enable)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.create_timer(self.watchdog_period, self.on_watchdog)
        self.ready()

    # ------------------------------------------------------------------ shell
    def _run(self, step, *args):
        """Run a loop input; log a refusal (counted by the loop); return its output."""
        try:
            return step(*args)
        except Refused as exc:
            self.get_logger().warning(f'refused message on {exc.topic}: {exc.reason}',
                                      throttle_duration_sec=5.0)
            return None

    def _publish(self, cmd: core.ActuatorCommand | None, stamp) -> None:
        if cmd is None:
            return
        msg = JointState()
        msg.header.stamp = stamp
        msg.name, msg.position, msg.velocity = cmd.name, cmd.position, cmd.velocity
        if cmd.effort:
            msg.effort = cmd.effort
        self.pub_cmd.publish(msg)

    def _now(self):
        """(node clock in seconds, the same time as a stamp)."""
        now = self.get_clock().now()
        return now.nanoseconds * 1e-9, now.to_msg()

    # ------------------------------------------------------------------ parameters
    def validate_parameters(self, changes):
        return self.loop.validate(changes)

    def apply_parameters(self, changes):
        self.loop.apply(changes)

    # ------------------------------------------------------------------ setpoints
    def on_heading(self, msg: Float64) -> None:
        """Heading setpoint (rad), wrapped; the reference model smooths the step."""
        self._run(self.loop.on_heading, msg.data, self.now_sec(), time.monotonic())

    def on_speed(self, msg: Float64) -> None:
        """Surge speed setpoint (m/s)."""
        self._run(self.loop.on_speed, msg.data, self.now_sec(), time.monotonic())

    def on_depth(self, msg: Float64) -> None:
        """Depth setpoint (m, positive down) for a craft with stern planes."""
        self._run(self.loop.on_depth, msg.data, self.now_sec(), time.monotonic())

    # ------------------------------------------------------------------ inputs
    def on_odom(self, msg: Odometry) -> None:
        """Speed (u, v), depth and heave from the state estimate (or ground truth)."""
        try:
            _, nu = c.odom_to_eta_nu(msg)
        except ValueError as exc:
            return self.refuse(c.STATE_ODOM, str(exc))
        # depth and heave (not in the 3-DOF conversion): NED z down, ENU z up; FRD/FLU body
        p, t = msg.pose.pose.position, msg.twist.twist.linear
        z = float(p.z if c.is_ned(msg.header.frame_id) else -p.z)
        w = float(t.z if c.is_frd(msg.child_frame_id) else -t.z)
        self._run(self.loop.on_state, c.stamp_to_sec(msg.header.stamp), nu, z, w,
                  self.now_sec())

    def on_imu(self, msg: Imu) -> None:
        """One control step per accepted IMU message; command stamped with its stamp."""
        try:
            att, rates = c.imu_attitude_rates(msg)
        except ValueError as exc:
            return self.refuse(c.IMU, str(exc))
        cmd = self._run(self.loop.on_imu, c.stamp_to_sec(msg.header.stamp), att, rates,
                        self.now_sec())
        self._publish(cmd, msg.header.stamp)

    # ------------------------------------------------------------------ watchdog, services
    def on_watchdog(self) -> None:
        """Rudder amidships (shaft held) once per tick while the IMU is stale."""
        now, stamp = self._now()
        self._publish(self.loop.on_watchdog(now), stamp)

    def on_enable(self, request, response):
        """autopilot/enable: false sets the rudder amidships once and stops."""
        now, stamp = self._now()
        response.message, cmd = self.loop.enable(bool(request.data), now)
        self._publish(cmd, stamp)
        response.success = True
        return response

    def on_reset(self, request, response):
        """~/reset: clear integral states, restart the reference from the current heading."""
        response.message = self.loop.reset()
        response.success = True
        return response


def parameters(over: dict) -> tuple[list, str]:
    """The autopilot's parameters for ``--help``: the craft's, then the laws' (their
    defaults from the control model identified at ``design_speed``)."""
    vessel = str(over.get(core.VESSEL.name, core.VESSEL.default))
    craft = core.load_autopilot_craft(vessel)
    base = list(core.base_specs(craft, vessel))
    speed = {s.name: s.default for s in base}['design_speed']
    design = AutopilotDesign(craft, float(over.get('design_speed', speed)), vessel)
    return [core.VESSEL] + base + list(core.design_specs(design)), f'vessel {vessel}'


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc autopilot``."""
    return c.run(lambda: Autopilot(), args, parameters, __doc__, 'autopilot')


if __name__ == '__main__':
    raise SystemExit(main())
