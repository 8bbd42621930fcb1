"""``dp_controller``: station keeping and low-speed tracking, law selectable.

A thin shell around :class:`marine_gnc.loops.dp.DPControlLoop`, which makes every decision
below; the laws and their parameters are those registered in
:mod:`marine_gnc.control.dp.registry`.

Laws (``law``): ``pid`` (nonlinear PID, 12.2.10), ``lqr`` (LQ, 13.1.6), ``pd_bias`` (PD with
observer bias compensation (13.451)-(13.452), the separation-principle design of §13.3.9: run
it with a bias estimate on ``state/bias``), ``backstepping`` (vectorial backstepping
(13.406), optional integral action by parameter adaptation, §13.3.4), ``backstepping_accel``
(with acceleration feedback (13.414)-(13.439); the acceleration is a filtered derivative of
the state's nu) and ``wopc`` (weather-optimal position control (13.466)-(13.529): the heading
setpoint is ignored, the bow turns into the weather; no bias feedforward), ``fl_ned``
(feedback linearization in NED, (13.189)-(13.194)), ``fl_body`` (feedback linearization in
BODY, velocity control (13.181)-(13.182): follows ``dp/velocity_setpoint``, holds position
without one) and ``adaptive_fl`` (adaptive feedback linearization (13.213)-(13.226), the
parameter estimates on /diagnostics); ``wohc`` (weather-optimal heading, §13.3.10 without the
circle: PID position hold, the heading into the estimated mean force b_hat + K_i int e; the
heading setpoint is ignored). The trajectory laws take eta_d, eta_d_dot, eta_d_ddot
from the reference model below.

Subscribes
    ``state/odom`` (nav_msgs/Odometry, reliable): the estimated LF state; every accepted
    message produces one ``control/tau`` stamped with the state's stamp.
    ``state/bias`` (geometry_msgs/WrenchStamped, reliable, optional): bias b in ``map_ned``
    (force.x = North, force.y = East, torque.z = yaw), (13.448); fed forward as -R^T b when
    ``bias_feedforward`` is true and the bias is not older than ``state_timeout``.
    ``dp/setpoint`` (geometry_msgs/PoseStamped, reliable): x = North, y = East in ``map_ned``
    (an ENU frame id such as ``map`` is converted), heading from the quaternion.
    ``dp/velocity_setpoint`` (geometry_msgs/TwistStamped, reliable): body velocity command
    for ``fl_body``: linear.x = u, linear.y = v (m/s), angular.z = r (rad/s) in
    ``base_link_frd`` (empty frame id: the same; an FLU ``base_link`` is converted; a world
    frame is refused). Shaped by the velocity reference model (``velocity_reference.*``);
    older than ``velocity_timeout``: the command ramps to zero, then the position where the
    vessel stopped is held. Position laws ignore it.
Publishes
    ``control/tau`` (geometry_msgs/WrenchStamped, ``base_link_frd``, reliable): X, Y, N.
    ``/diagnostics`` at 1 Hz: OK running or disabled, WARN waiting for the first state or a
    stale velocity setpoint (stopping), ERROR stale state (while enabled); the law's own
    key/values (``adaptive_fl``: each parameter estimate and which sit on their bound).
Services
    ``dp/enable`` (std_srvs/SetBool): disabling publishes zero tau once, then nothing until
    enabled again; enabling restarts the reference model from the current state.
    ``~/reset`` (std_srvs/Trigger): clears integrator and internal states and restarts the
    reference model from the current state towards the current setpoint.

Behaviour
    - Until a setpoint arrives the controller holds the first received position and heading.
    - A third-order reference model (Section 10.2.1) turns setpoint steps into smooth
      eta_d, eta_d_dot, eta_d_ddot.
    - A NaN/Inf or wrong-frame input is refused (throttled log, counted on /diagnostics); the
      previous setpoint/state is kept. Out-of-order state stamps are refused.
    - No accepted state for ``state_timeout`` seconds (node clock, honours use_sim_time):
      zero tau once per watchdog tick (``watchdog_period``, stamped with the last state's stamp)
      and ERROR on /diagnostics until
      fresh state returns.
    - ``law`` and every gain can be changed live; an invalid value or a failing design is
      refused with the reason and the running law stays. Changes keep the integral action's
      force (bumpless).

Parameters (defaults): ``vessel`` supply_vessel (read-only), ``law`` pid, ``state_timeout``
1.0 s, ``watchdog_period`` 0.1 s (read-only), ``enabled`` true (read-only, start state),
``tau_max`` thruster capability per DOF, ``feedforward`` true, ``bias_feedforward`` true,
``pid.wn`` [0.08]*3 rad/s, ``pid.zeta`` [1]*3, ``pid.ki_ratio`` 0.1, ``pid.kp``/``kd``/``ki``
(3 diagonal or 9 values; zeros = pole placement), ``lqr.max_error`` [1 m, 1 m, 1 deg],
``lqr.max_velocity`` [0.5, 0.5 m/s, 0.5 deg/s], ``lqr.max_thrust`` [1e5, 1e5 N, 5e6 N m],
``lqr.integral_time`` [50]*3 s, ``reference.wn`` [0.05]*3 rad/s, ``reference.zeta`` [1]*3,
``reference.v_max`` [1, 1 m/s, 3 deg/s], ``reference.a_max`` [0.05, 0.05 m/s^2, 0.3 deg/s^2].
``pd_bias`` uses the ``pid.wn``/``pid.zeta``/``pid.kp``/``pid.kd`` gains (no Ki).
``backstepping.wn`` [0.08]*3 rad/s, ``backstepping.zeta`` [1]*3, ``backstepping.lambda_ratio``
0.5, ``backstepping.adaptive`` false, ``backstepping.adaptation_ratio`` 0.1,
``backstepping.delta_k`` [0, 0] kg (zeros = M22 each, for backstepping_accel),
``backstepping.accel_filter`` 1.0 s; ``wopc.radius`` 20 m, ``wopc.rho_min`` 2 m, ``wopc.wn``
[0.08]*3 rad/s, ``wopc.tangential_damping`` 0.06 1/s, ``wopc.k0`` 0.1 1/s, ``wopc.kp0`` 0 N/m
(0 = 0.002 M22), ``wopc.sigma_ratio`` 0.1; ``fl_ned.wn`` [0.08]*3 rad/s, ``fl_ned.zeta``
[1]*3, ``fl_ned.ki_ratio`` 0.1; ``fl_body.bandwidth`` [0.1]*3 rad/s,
``fl_body.zeta`` [1]*3, ``fl_body.integral`` true, ``fl_body.position_gain`` [0.04]*3 1/s;
``adaptive_fl.wn`` [0.08]*3 rad/s, ``adaptive_fl.zeta`` [1]*3, ``adaptive_fl.c0`` 0.04 1/s,
``adaptive_fl.gamma`` [10, 100, 40, 0.2], ``adaptive_fl.bounds`` [0.4, 2.5]; ``wohc.wn``
[0.08]*3 rad/s, ``wohc.zeta`` [1]*3, ``wohc.ki_ratio`` 0.1, ``wohc.time_constant`` 200 s,
``wohc.rate_max`` 0.5 deg/s, ``wohc.reference_wn`` 0.15 rad/s, ``wohc.force_time_constant``
5 s, ``wohc.hold_radius`` 2 m, ``wohc.min_force`` 1e4 N;
``velocity_timeout`` 1.0 s, ``velocity_reference.wn`` [0.1]*3 rad/s,
``velocity_reference.zeta`` [1]*3, ``velocity_reference.a_max`` [0.05, 0.05 m/s^2,
0.3 deg/s^2]. The full table with ranges: ``doc/parameters.md``.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from std_srvs.srv import SetBool, Trigger

from marine_gnc.core import frames
from marine_gnc.core.config import ConfigError
from marine_gnc.loops.base import Refused
from marine_gnc.loops.dp import VESSEL, DPControlLoop, parameter_specs
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.names import DP_VELOCITY_SETPOINT as VELOCITY_SETPOINT
from marine_gnc.nodes import common as c

#: decoder of state/bias (map_ned or ENU world frame), kept here for old callers
bias_from_wrench = c.bias_from_wrench


@c.loop_views('law', 'setpoint', 'enabled')
class DPController(c.GncNode):
    """The DP controller node; see the module docstring. The decisions are
    :class:`marine_gnc.loops.dp.DPControlLoop`'s; this shell declares the parameters,
    converts messages, publishes what the loop returns and logs what it queued."""

    def __init__(self, **kwargs):
        super().__init__('dp_controller', **kwargs)
        self.vessel_name = self.declare_spec(VESSEL)
        self.vessel = load_vessel(self.vessel_name)
        self._specs = [VESSEL] + parameter_specs(self.vessel)
        values = {VESSEL.name: self.vessel_name}
        values.update(self.declare_specs(self._specs[1:]))
        self._names = tuple(values)
        self.watchdog_period = values['watchdog_period']
        try:
            self.loop = DPControlLoop(self.vessel, values)
        except ValueError as exc:
            raise ConfigError('<parameters>', 'law', str(exc)) from exc
        self.refused = self.loop.refused

        self.pub_tau = self.create_publisher(WrenchStamped, c.CONTROL_TAU, c.RELIABLE_QOS)
        self.create_subscription(Odometry, c.STATE_ODOM, self.on_state, c.RELIABLE_QOS)
        self.create_subscription(WrenchStamped, c.STATE_BIAS, self.on_bias, c.RELIABLE_QOS)
        # only the newest setpoint matters: depth 1, so a flood cannot queue behind state/odom
        self.create_subscription(PoseStamped, c.DP_SETPOINT, self.on_setpoint,
                                 c.NEWEST_ONLY_QOS)
        self.create_subscription(TwistStamped, VELOCITY_SETPOINT, self.on_velocity_setpoint,
                                 c.RELIABLE_QOS)
        self.create_service(SetBool, 'dp/enable', self.on_enable)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.create_timer(self.watchdog_period, self.on_watchdog)
        self.ready()

    # ------------------------------------------------------------------ shell helpers
    def _drain_log(self) -> None:
        """Log what the loop queued."""
        for level, text in self.loop.drain_log():
            self.log(level, text)

    def _publish(self, out) -> None:
        """Publish the (stamp, tau) outputs of the loop."""
        for stamp, tau in out:
            self.pub_tau.publish(c.make_wrench(tau, stamp))

    # ------------------------------------------------------------------ parameters
    def validate_parameters(self, changes):
        try:
            return self.loop.validate(self.merged(self._names, changes), set(changes))
        finally:
            self._drain_log()

    def apply_parameters(self, changes):
        self.loop.apply(self.values(self._names), set(changes))
        self._drain_log()

    # ------------------------------------------------------------------ inputs
    def on_setpoint(self, msg: PoseStamped) -> None:
        """New setpoint (the reference model smooths the step)."""
        try:
            eta_r = c.pose_to_eta(msg)
        except ValueError as exc:
            return self.refuse(c.DP_SETPOINT, f'{exc}; previous setpoint kept')
        try:
            self.loop.on_setpoint(eta_r, c.stamp_to_sec(msg.header.stamp))
        except Refused as exc:
            self.refused_input(exc)
        self._drain_log()

    def on_velocity_setpoint(self, msg: TwistStamped) -> None:
        """Body velocity command for a velocity law (the loop shapes and watches it)."""
        try:
            nu_r = frames.twist_to_nu(msg)
        except ValueError as exc:
            return self.refuse(VELOCITY_SETPOINT, f'{exc}; previous velocity setpoint kept')
        try:
            self.loop.on_velocity_setpoint(nu_r, c.stamp_to_sec(msg.header.stamp),
                                           self.now_sec())
        except Refused as exc:
            self.refused_input(exc)
            return
        self._drain_log()

    def on_bias(self, msg: WrenchStamped) -> None:
        """Bias estimate in NED from the observer."""
        try:
            b = bias_from_wrench(msg)
        except ValueError as exc:
            return self.refuse(c.STATE_BIAS, str(exc))
        out = self.loop.on_bias(b, c.stamp_to_sec(msg.header.stamp), self.now_sec())
        self._drain_log()
        self._publish(out)

    def on_state(self, msg: Odometry) -> None:
        """One control step per accepted state; publishes control/tau with the state's stamp."""
        try:
            eta, nu = c.odom_to_eta_nu(msg)
        except ValueError as exc:
            return self.refuse(c.STATE_ODOM, str(exc))
        try:
            out = self.loop.on_state(eta, nu, c.stamp_to_sec(msg.header.stamp),
                                     self.now_sec(), msg.header.stamp)
        except Refused as exc:
            self.refused_input(exc)
            return
        self._drain_log()
        self._publish(out)

    # ------------------------------------------------------------------ watchdog, services
    def on_watchdog(self) -> None:
        """Zero tau once per tick while the state is stale (after a first state)."""
        tau = self.loop.on_watchdog(self.now_sec())
        self._drain_log()
        if tau is not None:
            self.pub_tau.publish(c.make_wrench(tau, self._zero_stamp()))

    def _zero_stamp(self):
        """Stamp of a zero tau the watchdog or dp/enable sends: the last state's (the
        inputs' time line, whatever this node's clock says), the node clock before any."""
        t = self.loop.state_stamp
        return self.get_clock().now().to_msg() if t is None else c.sec_to_stamp(t)

    def on_enable(self, request, response):
        """dp/enable: false publishes zero tau once and stops; true restarts smoothly."""
        response.message, tau = self.loop.enable(bool(request.data))
        self._drain_log()
        if tau is not None:
            self.pub_tau.publish(c.make_wrench(tau, self._zero_stamp()))
        response.success = True
        return response

    def on_reset(self, request, response):
        """~/reset: clear integrator and internal states, restart the reference."""
        response.message = self.loop.reset()
        self._drain_log()
        response.success = True
        return response


def parameters(over: dict) -> tuple[list, str]:
    """The controller's parameters for ``--help`` (every law's, for the ``vessel`` given)."""
    vessel = str(over.get(VESSEL.name, VESSEL.default))
    return [VESSEL] + list(parameter_specs(load_vessel(vessel))), f'vessel {vessel}'


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc dp_controller``."""
    return c.run(lambda: DPController(), args, parameters, __doc__, 'dp_controller')


if __name__ == '__main__':
    raise SystemExit(main())
