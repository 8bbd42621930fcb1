"""``allocation``: control/tau to per-actuator commands with limits and failures (Section 12.3).

Subscribes
    ``control/tau`` (geometry_msgs/WrenchStamped, ``base_link_frd``, reliable): X, Y, N are
    allocated (Z, K, M ignored); an FLU frame id is converted. Every accepted tau produces one
    ``actuators/command`` and one ``allocation/achieved_tau`` stamped with the tau's stamp. A
    zero stamp (``ros2 topic pub`` without a header) is replaced by the node clock.
    ``actuators/health`` (diagnostic_msgs/DiagnosticArray, reliable): one status per actuator,
    name = actuator name (or ``<prefix>: <name>``); level ERROR or STALE = failed, OK or WARN
    = healthy. A failed actuator is left out of the problem from the next command on.
Publishes
    ``actuators/command`` (sensor_msgs/JointState, reliable): name = actuators of the vessel
    YAML, position = angle (rad), velocity = shaft speed (rad/s), effort = thrust (N).
    ``allocation/achieved_tau`` (geometry_msgs/WrenchStamped): B f of the command.
    ``thrusters/<name>/thrust`` and ``thrusters/<name>/angle`` (std_msgs/Float64) when
    ``publish_per_actuator`` is true.
    ``~/reset`` (std_srvs/Trigger): forget the time line (the stamp history and the last
    tau's stamp), so a tau older than the last one is allocated again.
    ``/diagnostics`` at 1 Hz: ERROR no tau for ``tau_timeout`` after one was received (zero
    thrust sent once); WARN waiting for the first tau (zero thrust sent once after
    ``tau_timeout``), tau beyond capability (weighted residual above ``capability_warn``;
    requested vs achieved in the message), or actuators failed.

Behaviour
    - ``method`` qp: constrained allocation (magnitude, thrust rate and azimuth slew limits
      relative to the previous command, dt from the tau stamps); pinv: weighted generalized
      inverse, each actuator then saturated at its max thrust.
    - NaN/Inf or out-of-order tau is refused (throttled log, counted); nothing is published.
    - Parameters can be changed live; an invalid value is refused with the reason.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from marine_gnc.core.config import ConfigError
from marine_gnc.loops.allocation import (
    actuator_name, allocation_specs, AllocationLoop, AllocationOutput, VESSEL_SPEC)
from marine_gnc.loops.base import Refused
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c

__all__ = ['AllocationNode', 'actuator_name', 'main']

_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
           3: DiagnosticStatus.STALE}


@c.loop_views('alloc', 'commands', 'infeasible', 'result')
class AllocationNode(c.GncNode):
    """The allocation node; see the module docstring. The decisions are the
    :class:`~marine_gnc.loops.allocation.AllocationLoop`'s; this is its ROS shell."""

    def __init__(self, **kwargs):
        super().__init__('allocation', **kwargs)
        self.vessel_name = self.declare_spec(VESSEL_SPEC)
        vessel = load_vessel(self.vessel_name)
        self.layout = vessel.layout
        self.specs = allocation_specs(self.layout)
        values = self.declare_specs(self.specs)
        self.watchdog_period = values['watchdog_period']
        try:
            self.loop = AllocationLoop(vessel, values, now=self.now_sec())
        except ValueError as exc:
            raise ConfigError('<parameters>', 'allocation', str(exc)) from exc
        self.refused = self.loop.refused

        self.pub_cmd = self.create_publisher(JointState, c.ACTUATOR_COMMAND, c.RELIABLE_QOS)
        self.pub_achieved = self.create_publisher(WrenchStamped, c.ACHIEVED_TAU, c.RELIABLE_QOS)
        self.pub_mirror: dict[str, tuple] = {}
        self._mirrors(bool(self.p('publish_per_actuator')))
        self.create_subscription(WrenchStamped, c.CONTROL_TAU, self.on_tau, c.RELIABLE_QOS)
        self.create_subscription(DiagnosticArray, c.ACTUATOR_HEALTH, self.on_health,
                                 c.RELIABLE_QOS)
        self.create_timer(self.watchdog_period, self.on_watchdog)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.ready()

    # ------------------------------------------------------------------ parameters
    def _all(self, changes) -> dict:
        return self.merged([s.name for s in self.specs], changes)

    def validate_parameters(self, changes):
        return self.loop.validate(self._all(changes), changes)

    def apply_parameters(self, changes):
        self.loop.apply(self._all(changes), changes)
        if 'publish_per_actuator' in changes:
            self._mirrors(bool(changes['publish_per_actuator']))

    def _mirrors(self, on: bool) -> None:
        """Create the per-actuator Float64 publishers on first use."""
        if on and not self.pub_mirror:
            for name in self.layout.names:
                self.pub_mirror[name] = (
                    self.create_publisher(Float64, f'thrusters/{name}/thrust', c.RELIABLE_QOS),
                    self.create_publisher(Float64, f'thrusters/{name}/angle', c.RELIABLE_QOS))

    # ------------------------------------------------------------------ inputs
    def _log(self, notes) -> None:
        """Log the loop's lines."""
        for level, text in notes:
            self.log(level, text)

    def on_health(self, msg: DiagnosticArray) -> None:
        """Per-actuator health; a change takes effect with the next tau."""
        self._log(self.loop.on_health([(st.name, c.diag_level(st), st.message)
                                       for st in msg.status]))

    def on_tau(self, msg: WrenchStamped) -> None:
        """Allocate one tau and publish the command stamped with the tau's stamp."""
        try:
            tau6 = c.wrench_to_tau(msg)
        except ValueError as exc:
            return self.refuse(c.CONTROL_TAU, f'{exc}; nothing published')
        clock = self.get_clock().now()
        clock_stamp = clock.to_msg()
        try:
            out = self.loop.on_tau(tau6, c.stamp_to_sec(msg.header.stamp),
                                   clock.nanoseconds * 1e-9, c.stamp_to_sec(clock_stamp))
        except Refused as exc:
            return self.refused_input(exc)
        if out.error:
            self.get_logger().error(out.error, throttle_duration_sec=5.0)
        self._log(out.notes)
        self.publish(out, clock_stamp if out.clock_stamped else msg.header.stamp)

    def publish(self, out: AllocationOutput, stamp) -> None:
        """actuators/command (and the per-actuator mirrors), allocation/achieved_tau."""
        js = JointState()
        js.header.stamp = stamp
        js.name = list(out.names)
        js.position = out.position
        js.velocity = out.velocity
        js.effort = out.effort
        self.pub_cmd.publish(js)
        if self.p('publish_per_actuator') and self.pub_mirror:
            for k, name in enumerate(out.names):
                p_thrust, p_angle = self.pub_mirror[name]
                p_thrust.publish(Float64(data=float(out.thrust[k])))
                p_angle.publish(Float64(data=float(out.angle[k])))
        self.pub_achieved.publish(c.make_wrench(out.tau_achieved, stamp))

    # ------------------------------------------------------------------ watchdog
    def on_watchdog(self) -> None:
        """No tau for tau_timeout: zero thrust once (angles kept) and ERROR until tau returns."""
        clock = self.get_clock().now()
        out = self.loop.on_watchdog(clock.nanoseconds * 1e-9)
        if out is not None:
            self._log(out.notes)
            # the zero command carries the last tau's stamp (the time line of the inputs),
            # the node clock only when no tau came yet
            self.publish(out, clock.to_msg() if out.clock_stamped else c.sec_to_stamp(out.t))

    def on_reset(self, request, response):
        """~/reset: forget the time line (stamps, the last command's stamp, the watchdog);
        the next tau is allocated whatever its stamp (the shell clears the history)."""
        response.success = True
        response.message = 'allocation time line cleared'
        return response

    # ------------------------------------------------------------------ diagnostics
    def diagnostic_status(self):
        st = self.loop.status(self.now_sec())
        return _LEVELS[st.level], st.message, st.values


def parameters(over: dict) -> tuple[list, str]:
    """The allocation's parameters for ``--help`` (for the ``vessel`` given)."""
    vessel = str(over.get(VESSEL_SPEC.name, VESSEL_SPEC.default))
    return ([VESSEL_SPEC] + list(allocation_specs(load_vessel(vessel).layout)),
            f'vessel {vessel}')


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc allocation``."""
    return c.run(lambda: AllocationNode(), args, parameters, __doc__, 'allocation')


if __name__ == '__main__':
    raise SystemExit(main())
