"""``los_guidance``: LOS / enclosure / integral LOS guidance along a route (Section 10.3.2,
(13.536)).

Subscribes
    ``state/odom`` (nav_msgs/Odometry, reliable): one guidance step per accepted state.
    ``guidance/waypoints`` (nav_msgs/Path): the route, poses in ``map_ned`` (x North, y
    East; an ENU frame id such as ``map`` is converted). Two subscriptions, reliable +
    transient local (a latched route published before the node started) and reliable +
    volatile (``ros2 topic pub`` with its default QoS, a planner's default publisher), so
    any reliable publisher is heard; the copy a transient-local message gives on both, and
    the same route as the last one (repeated, or re-sent later), are ignored. A new route
    replaces the old one atomically and restarts at its first leg.
Publishes (reliable, on every accepted state once a route is active)
    ``autopilot/heading`` (std_msgs/Float64, rad from North, clockwise): the LOS course
    chi_d used as heading setpoint (the ILOS integral absorbs the crab angle).
    ``autopilot/speed`` (std_msgs/Float64, m/s): the speed assignment (not published when
    ``speed`` is 0).
    ``guidance/cross_track_error`` (std_msgs/Float64, m): e of (10.55), positive to
    starboard of the path.
    ``guidance/along_track_error`` (std_msgs/Float64, m): along-track distance left to the
    active target waypoint (negative past the last waypoint).
    ``guidance/active_leg`` (std_msgs/Int32): index of the active target waypoint in the
    route (0-based); -1 once the last waypoint was reached.
    ``/diagnostics``: OK following / finished, WARN no route or waiting for state, ERROR
    state lost.
Services
    ``~/reset`` (std_srvs/Trigger): forget the time line (the state stamp history); the
    route is kept.

Behaviour
    - Route checks (:func:`marine_gnc.guidance.los.clean_route`): an empty route, fewer than
      two distinct points, NaN/Inf coordinates or a wrong frame are refused with the reason;
      the node keeps following the current route (or, with none, publishes nothing, so the
      autopilot holds its last setpoint). Repeated consecutive waypoints are dropped with a
      note. With ``approach_first`` the first leg starts at the craft's position (a single
      waypoint is then a valid route).
    - After the last waypoint the craft keeps the course of the last leg (LOS on its
      extension); ``/diagnostics`` says so.
    - No accepted state for ``state_timeout`` s (node clock): the last heading (and speed) is
      re-published every ``watchdog_period`` s, so the autopilot holds it, and
      ``/diagnostics`` reports ERROR until state returns.
    - NaN/Inf or out-of-order states are refused (throttled log, counted).
    - INFO on changes of state only (a new route, a waypoint reached, state lost and back);
      a copy of a route at DEBUG.
    - Every parameter except ``watchdog_period`` can be changed live; invalid values are
      refused with the reason (``lookahead``, ``enclosure_radius``, ``acceptance_radius`` > 0).

Every decision is made by :class:`marine_gnc.loops.guidance.GuidanceLoop`; this node declares
the parameters, converts the messages, calls the loop and publishes what it returns.

Parameters: ``vessel`` (read-only, default container_ship) selects the craft whose file
gives the defaults (:func:`marine_gnc.loops.guidance.guidance_specs`): its
``defaults.los_guidance`` section, else ``lookahead`` and ``enclosure_radius`` 3 L,
``acceptance_radius`` 2 L, ``speed`` its service speed, ``ilos_sigma`` speed / 4. For the
container ship (L = 175 m): ``method`` lookahead (lookahead | enclosure | ilos),
``lookahead`` 525 m, ``enclosure_radius`` 525 m, ``acceptance_radius`` 350 m, ``switching``
both (circle | along_track | both), ``along_track_margin`` 0 m, ``ilos_sigma`` 1.75 m/s,
``speed`` 7.0 m/s, ``approach_first`` false; for CyberShip II (L = 1.255 m) the S-path of
Section 13.3.12: enclosure, R = acceptance = L, switching circle, approach_first, 0.1 m/s.
Further ``waypoints`` [] (flat [N1, E1, N2, E2, ...] m, a route from YAML),
``state_timeout`` 2.0 s, ``watchdog_period`` 0.5 s (read-only). Explicit values override.
"""

from __future__ import annotations

import time

from nav_msgs.msg import Odometry, Path
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from std_msgs.msg import Float64, Int32
from std_srvs.srv import Trigger

from marine_gnc.core import frames as gnc_frames
from marine_gnc.core.config import ConfigError
from marine_gnc.loops.base import Refused
from marine_gnc.loops.guidance import (VESSEL, GuidanceLoop, GuidanceOutput, flat_route,
                                       guidance_specs, waypoints_param)
from marine_gnc.core.names import ACTIVE_LEG, ALONG_TRACK_ERROR
from marine_gnc.nodes import common as c
from marine_gnc.core.params import ParamSpec


def path_to_waypoints(msg: Path) -> np.ndarray:
    """[North, East] of each pose of a nav_msgs/Path (``map_ned``, empty = NED, ``map`` ENU;
    any other frame refused: :data:`marine_gnc.core.frames.WORLD_FRAMES`).

    The frame is the Path header's, or each pose's own when the header has none. Raises
    ValueError on mixed or body frames; NaN is left for :func:`clean_route` to report.
    """
    frames = {msg.header.frame_id} if msg.header.frame_id else \
        {p.header.frame_id for p in msg.poses}
    if len(frames) > 1:
        raise ValueError(f'poses in different frames {sorted(frames)}')
    fid = frames.pop() if frames else ''
    if c.is_frd(fid) or fid.startswith('base_link'):
        raise ValueError(f'route must be in a world frame (map_ned), got "{fid}"')
    ned = gnc_frames.world_frame(fid, 'a route')
    out = np.zeros((len(msg.poses), 2))
    for i, ps in enumerate(msg.poses):
        p = ps.pose.position
        out[i] = c.world_position(p.x, p.y, p.z, ned)[:2]
    return out


def route_content(msg: Path) -> bytes:
    """The content of a route message as bytes (frames and coordinates; the stamps left
    out), to recognize a copy."""
    pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                    for p in msg.poses], dtype=float).reshape(-1, 3)
    frames = '\0'.join([msg.header.frame_id] + [p.header.frame_id for p in msg.poses])
    return frames.encode() + b'\0' + pts.tobytes()


@c.loop_views('guidance')
class LosGuidanceNode(c.GncNode):
    """The LOS guidance node (a shell around :class:`GuidanceLoop`); see the module
    docstring."""

    def __init__(self, **kwargs):
        super().__init__('los_guidance', **kwargs)
        self.vessel_name = self.declare_spec(VESSEL)
        self.declare_route_param()
        values = self.declare_specs(guidance_specs(self.vessel_name))
        self.watchdog_period = values['watchdog_period']
        values['waypoints'] = self.p('waypoints')
        try:
            self.loop = GuidanceLoop(values)
        except ValueError as exc:
            raise ConfigError('<parameters>', 'lookahead', str(exc)) from exc
        self.loop.log = self.log
        self.refused = self.loop.refused

        q = c.RELIABLE_QOS
        self.pub_heading = self.create_publisher(Float64, c.AUTOPILOT_HEADING, q)
        self.pub_speed = self.create_publisher(Float64, c.AUTOPILOT_SPEED, q)
        self.pub_xte = self.create_publisher(Float64, c.CROSS_TRACK_ERROR, q)
        self.pub_ate = self.create_publisher(Float64, ALONG_TRACK_ERROR, q)
        self.pub_leg = self.create_publisher(Int32, ACTIVE_LEG, q)
        self.create_subscription(Odometry, c.STATE_ODOM, self.on_state, q)
        self.create_service(Trigger, '~/reset', self.on_reset)
        # transient local: a latched route; volatile: any reliable publisher (a volatile
        # one cannot match the first, which then says so at DEBUG only: the second hears it)
        quiet = SubscriptionEventCallbacks(incompatible_qos=self.on_incompatible_route_qos)
        self.create_subscription(Path, c.WAYPOINTS, self.on_route, c.LATCHED_QOS,
                                 event_callbacks=quiet)
        self.create_subscription(Path, c.WAYPOINTS, self.on_route, c.RELIABLE_QOS)
        self.create_timer(self.watchdog_period, self.on_watchdog)
        wp = waypoints_param(self.p('waypoints'))
        if wp is not None:
            self._run(self.loop.on_route, wp, self.now_sec(), 'parameter waypoints')
        self.ready()

    def declare_route_param(self) -> None:
        """``waypoints``: a flat number array (ROS parameters have no nested lists).

        Declared with dynamic typing because an empty default has no array type and a
        params file may give integers; :func:`flat_route` checks the values.
        """
        desc = ParameterDescriptor(
            description='route [N1, E1, N2, E2, ...] (m, map_ned); guidance/waypoints '
                        'replaces it', dynamic_typing=True)
        self._validators['waypoints'] = flat_route
        value = self.declare_parameter('waypoints', None, desc).value
        reason = flat_route(value)
        if reason:
            raise ConfigError('<parameters>', 'waypoints', reason)

    # ------------------------------------------------------------------ shell
    def _run(self, step, *args) -> None:
        """Run a loop input; publish its output, log a refusal (counted by the loop)."""
        try:
            out = step(*args)
        except Refused as exc:
            return self.refused_input(exc)
        if out is not None:
            self._publish(out)

    def _publish(self, out: GuidanceOutput) -> None:
        self.pub_heading.publish(Float64(data=out.heading))
        if out.speed is not None:
            self.pub_speed.publish(Float64(data=out.speed))
        if out.cross_track is not None:
            self.pub_xte.publish(Float64(data=out.cross_track))
            self.pub_ate.publish(Float64(data=out.along_track))
            self.pub_leg.publish(Int32(data=out.active_leg))

    # ------------------------------------------------------------------ parameters
    def validate_parameters(self, changes):
        return self.loop.validate(changes)

    def apply_parameters(self, changes):
        self._run(self.loop.apply, changes, self.now_sec())

    # ------------------------------------------------------------------ inputs
    def on_route(self, msg: Path) -> None:
        """A new route on guidance/waypoints (refused routes leave the current one; a copy
        of one already handled is ignored)."""
        if self.loop.route_copy(route_content(msg), time.monotonic()):
            return
        try:
            wp = path_to_waypoints(msg)
        except ValueError as exc:
            return self.refused_input(self.loop.refuse_route(str(exc)))
        self._run(self.loop.on_route, wp, self.now_sec(), c.WAYPOINTS)

    def on_reset(self, request, response):
        """~/reset: forget the time line (the state stamp history; the route is kept), so a
        state older than the last one is taken again (the shell clears the history)."""
        response.success = True
        response.message = 'los_guidance time line cleared; route kept'
        return response

    def on_state(self, msg: Odometry) -> None:
        """One guidance step per accepted state."""
        try:
            eta, nu = c.odom_to_eta_nu(msg)
        except ValueError as exc:
            return self.refuse(c.STATE_ODOM, str(exc))
        self._run(self.loop.on_state, eta, nu, c.stamp_to_sec(msg.header.stamp),
                  self.now_sec())

    def on_incompatible_route_qos(self, event) -> None:
        """A volatile publisher seen by the transient-local subscription (expected)."""
        self.get_logger().debug(f'{c.WAYPOINTS}: a publisher without transient local '
                                'durability; its routes come through the volatile '
                                'subscription')

    def on_watchdog(self) -> None:
        """State lost: re-publish the last heading so the autopilot holds it."""
        self._run(self.loop.on_watchdog, self.now_sec())


#: ``waypoints`` as ``--help`` shows it (declared with dynamic typing, see
#: :meth:`LosGuidanceNode.declare_route_param`)
WAYPOINTS_SPEC = ParamSpec('waypoints', [], 'route [N1, E1, N2, E2, ...] (m, map_ned); '
                           'guidance/waypoints replaces it', 'm')


def parameters(over: dict) -> tuple[list, str]:
    """The guidance's parameters for ``--help`` (defaults for the ``vessel`` given)."""
    vessel = str(over.get(VESSEL.name, VESSEL.default))
    return [VESSEL, WAYPOINTS_SPEC] + list(guidance_specs(vessel)), f'vessel {vessel}'


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc los_guidance``."""
    return c.run(lambda: LosGuidanceNode(), args, parameters, __doc__, 'los_guidance')


if __name__ == '__main__':
    raise SystemExit(main())
