"""``visualization``: markers of the craft, its setpoint, route, LOS point and thrust for RViz
and Foxglove.

Subscribes (each optional: what arrives is drawn)
    ``state/odom`` and ``ground_truth/odom`` (nav_msgs/Odometry, best effort: any publisher):
    the estimated and the true pose, each drawn as the hull outline (length and beam of the
    craft file, area centroid at the pose). ``dp/setpoint`` (geometry_msgs/PoseStamped,
    reliable): the setpoint hull. ``guidance/waypoints`` (nav_msgs/Path, reliable, transient
    local and volatile publishers alike; a repeated route is ignored): the route.
    ``guidance/active_leg`` (std_msgs/Int32), ``guidance/along_track_error``,
    ``guidance/cross_track_error`` and ``autopilot/heading`` (std_msgs/Float64, reliable):
    the active leg and the derived LOS point (:mod:`marine_gnc.loops.markers`).
    ``guidance/los_point`` (geometry_msgs/PointStamped, ``map_ned``): a LOS point published
    by a guidance node, drawn instead of the derived one while fresh.
    ``actuators/command`` (sensor_msgs/JointState, best effort): one thrust arrow per
    thruster of the vessel file (position = angle, effort = thrust), on the estimated pose
    (the true one when there is no estimate). Not subscribed for a craft without thrusters
    in its file (rudder and propeller: container ship, CyberShip II, AUV).
Publishes (reliable, at ``rate`` Hz of the node clock; a DELETEALL first, so that what is
no longer drawn disappears)
    ``visualization/markers`` (visualization_msgs/MarkerArray): points in ``frame_id``
    (``map_ned``, x North, y East, z Down).
    ``visualization/markers_enu``: the same markers in ``enu_frame_id`` (``map``, REP-103
    ENU: x East, y North, z Up), for RViz's default fixed frame (``config/rviz``).
    ``/diagnostics`` at 1 Hz: OK with the namespaces drawn, WARN while nothing is.

Marker namespaces: ``hull/estimate`` (blue), ``hull/true`` (green), ``setpoint`` (orange),
``route``, ``route/waypoints`` (grey), ``route/active_leg`` (yellow), ``los/point``,
``los/line`` (magenta, craft to LOS point), ``thrust`` (red, id = actuator index in the
vessel file). Every marker is stamped with its input's stamp.

Behaviour
    - NaN/Inf poses, commands with mismatched fields or unknown actuators and invalid routes
      are refused (throttled log, counted in ``/diagnostics``); the last good value stays.
    - A pose, command or guidance stream not received for ``stale_after`` s is not drawn.
"""

from __future__ import annotations

from geometry_msgs.msg import Point, PointStamped, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.event_handler import SubscriptionEventCallbacks
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, Int32
from visualization_msgs.msg import Marker, MarkerArray

from marine_gnc.loops import markers as viz
from marine_gnc.core.config import ConfigError
from marine_gnc.core.frames import ned_to_enu, odom_eta
from marine_gnc.loops.base import Refused
from marine_gnc.nodes import common as c

_TYPES = {'line_strip': Marker.LINE_STRIP, 'line_list': Marker.LINE_LIST,
          'sphere': Marker.SPHERE, 'sphere_list': Marker.SPHERE_LIST, 'arrow': Marker.ARROW}


def to_marker(shape: viz.Shape, frame_id: str, enu: bool) -> Marker:
    """One Marker of a shape, its points in ``frame_id`` (converted to ENU when ``enu``)."""
    pts = ned_to_enu(shape.points) if enu else shape.points
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = c.sec_to_stamp(shape.stamp)
    m.ns, m.id, m.type, m.action = shape.ns, shape.id, _TYPES[shape.kind], Marker.ADD
    m.pose.orientation.w = 1.0       # points are world coordinates
    w = shape.width
    m.scale.x = m.scale.y = m.scale.z = w
    if shape.kind == 'sphere':
        m.pose.position = Point(x=float(pts[0, 0]), y=float(pts[0, 1]), z=float(pts[0, 2]))
    else:
        m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts]
    if shape.kind == 'arrow':      # scale: shaft diameter, head diameter, head length
        length = float(((pts[1] - pts[0]) ** 2).sum() ** 0.5)
        m.scale.y, m.scale.z = 2.0 * w, min(0.3 * length, 3.0 * w)
    m.color = ColorRGBA(r=shape.color[0], g=shape.color[1], b=shape.color[2],
                        a=shape.color[3])
    return m


def marker_array(shapes: list, frame_id: str, enu: bool, stamp) -> MarkerArray:
    """DELETEALL, then one marker per shape."""
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    clear.action = Marker.DELETEALL
    return MarkerArray(markers=[clear] + [to_marker(s, frame_id, enu) for s in shapes])


@c.loop_views('scene')
class VisualizationNode(c.GncNode):
    """The marker node (a shell around :class:`marine_gnc.loops.markers.MarkerScene`); see the
    module docstring."""

    def __init__(self, **kwargs):
        super().__init__('visualization', **kwargs)
        values = self.declare_specs(viz.PARAMS)
        try:
            self.loop = viz.MarkerScene(values)
        except ValueError as exc:
            raise ConfigError('<parameters>', 'beam', str(exc)) from exc
        self.refused = self.loop.refused
        self.frame_id = values['frame_id']
        self.enu_frame_id = values['enu_frame_id']
        self.get_logger().info(
            f'{values["vessel"]}: hull {self.loop.L:g} m x {self.loop.B:g} m, '
            f'{len(self.loop.layout.thrusters) if self.loop.layout else 0} thrusters drawn; '
            f'markers in {self.frame_id}' +
            (f' and {self.enu_frame_id}' if self.enu_frame_id else ''))

        self.pub = self.create_publisher(MarkerArray, viz.MARKERS, c.RELIABLE_QOS)
        self.pub_enu = (self.create_publisher(MarkerArray, viz.MARKERS_ENU, c.RELIABLE_QOS)
                        if self.enu_frame_id else None)
        for topic in (viz.STATE_ODOM, viz.GT_ODOM):
            self.create_subscription(Odometry, topic, lambda m, t=topic: self.on_odom(t, m),
                                     c.SENSOR_QOS)
        self.create_subscription(PoseStamped, viz.DP_SETPOINT, self.on_setpoint,
                                 c.RELIABLE_QOS)
        # a latched route (late joiner) and a volatile one (``ros2 topic pub``): two readers,
        # the repeated route is ignored; the latched reader says nothing about volatile
        # publishers, which the other reader takes
        quiet = SubscriptionEventCallbacks(incompatible_qos=lambda event: None)
        self.create_subscription(Path, viz.WAYPOINTS, self.on_route, c.LATCHED_QOS,
                                 event_callbacks=quiet)
        self.create_subscription(Path, viz.WAYPOINTS, self.on_route, c.RELIABLE_QOS)
        self.create_subscription(Int32, viz.ACTIVE_LEG,
                                 lambda m: self.on_guidance(viz.ACTIVE_LEG, m), c.RELIABLE_QOS)
        for topic in (viz.ALONG_TRACK_ERROR, viz.CROSS_TRACK_ERROR, viz.AUTOPILOT_HEADING):
            self.create_subscription(Float64, topic,
                                     lambda m, t=topic: self.on_guidance(t, m), c.RELIABLE_QOS)
        self.create_subscription(PointStamped, viz.LOS_POINT, self.on_los_point,
                                 c.RELIABLE_QOS)
        if self.loop.layout is not None:     # None: rudder and propeller, no thrust to draw
            self.create_subscription(JointState, viz.ACTUATOR_COMMAND, self.on_command,
                                     c.SENSOR_QOS)
        self.create_timer(1.0 / values['rate'], self.on_timer)
        self.ready()

    # ------------------------------------------------------------------ parameters
    def validate_parameters(self, changes):
        return self.loop.validate(changes)

    def apply_parameters(self, changes):
        self.loop.apply(changes)

    # ------------------------------------------------------------------ inputs
    def _run(self, step, *args) -> None:
        try:
            step(*args)
        except Refused as exc:
            self.refused_input(exc)

    def _refuse(self, topic: str, reason: str) -> None:
        self.refused_input(self.loop.refuse(topic, f'{reason}: not drawn'))

    def on_odom(self, topic: str, msg: Odometry) -> None:
        try:
            eta = odom_eta(msg)
        except ValueError as exc:
            return self._refuse(topic, str(exc))
        self._run(self.loop.on_pose, topic, eta, c.stamp_to_sec(msg.header.stamp),
                  self.now_sec())

    def on_setpoint(self, msg: PoseStamped) -> None:
        try:
            eta = c.pose_to_eta(msg)
        except ValueError as exc:
            return self._refuse(viz.DP_SETPOINT, str(exc))
        self._run(self.loop.on_pose, viz.DP_SETPOINT, eta, c.stamp_to_sec(msg.header.stamp),
                  self.now_sec())

    def on_route(self, msg: Path) -> None:
        frames = {msg.header.frame_id} if msg.header.frame_id else \
            {p.header.frame_id for p in msg.poses}
        if len(frames) > 1:
            return self._refuse(viz.WAYPOINTS, f'poses in different frames {sorted(frames)}')
        try:
            pts = viz.route_points(frames.pop() if frames else '',
                                   [(p.pose.position.x, p.pose.position.y, p.pose.position.z)
                                    for p in msg.poses])
            new = self.loop.on_route(pts, c.stamp_to_sec(msg.header.stamp), self.now_sec())
        except Refused as exc:
            return self.refused_input(exc)
        except ValueError as exc:
            return self._refuse(viz.WAYPOINTS, str(exc))
        if new:
            self.get_logger().info(f'route: {self.loop.route.n_legs + 1} waypoints')

    def on_guidance(self, topic: str, msg) -> None:
        self._run(self.loop.on_guidance, topic, msg.data, self.now_sec())

    def on_los_point(self, msg: PointStamped) -> None:
        if not c.is_ned(msg.header.frame_id) and msg.header.frame_id:
            p = c.world_position(msg.point.x, msg.point.y, msg.point.z, False)
        else:
            p = (msg.point.x, msg.point.y)
        self._run(self.loop.on_los_point, p, c.stamp_to_sec(msg.header.stamp), self.now_sec())

    def on_command(self, msg: JointState) -> None:
        self._run(self.loop.on_command, list(msg.name), list(msg.position), list(msg.effort),
                  c.stamp_to_sec(msg.header.stamp), self.now_sec())

    # ------------------------------------------------------------------ output
    def on_timer(self) -> None:
        """Publish the scene (throttled to ``rate``)."""
        clock = self.get_clock().now()
        shapes = self.loop.markers(clock.nanoseconds * 1e-9)
        stamp = clock.to_msg()
        self.pub.publish(marker_array(shapes, self.frame_id, False, stamp))
        if self.pub_enu is not None:
            self.pub_enu.publish(marker_array(shapes, self.enu_frame_id, True, stamp))


#: the node's parameters for ``--help`` (the same for any ``-p`` value)
parameters = c.fixed_parameters(viz.PARAMS)


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc visualization``."""
    return c.run(lambda: VisualizationNode(), args, parameters,
                 __doc__, 'visualization')


if __name__ == '__main__':
    raise SystemExit(main())
