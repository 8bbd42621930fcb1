"""Marker geometry of the ``visualization`` node: hulls, setpoint, route, LOS point, thrust.

Pure numpy (no rclpy, no message packages). :class:`MarkerScene` takes the decoded inputs of
the node (poses as eta = [N, E, psi], the route as [North, East] points, the guidance outputs,
the actuator command) and returns :class:`Shape` rows: a marker's namespace, id, kind and its
points in ``map_ned`` coordinates (x North, y East, z Down). The node turns each row into a
``visualization_msgs/Marker`` and, through :func:`marine_gnc.core.frames.ned_to_enu`, into its ENU
copy for RViz's default ``map`` frame.

Geometry
    - Hull outline (:func:`hull_outline`): transom stern, parallel midbody, parabolic bow, from
      the craft file's length L and beam B, from x = -L/2 to +L/2 about the body origin (the
      CO midships, where the pose is; the craft files place their thrusters so). Placed at
      eta with the 3-DOF rotation R(psi) of Fossen (2.66): p_ned = [N, E] + R(psi) [x, y].
    - Thrust arrow per actuator (:func:`thrust_arrows`): from the thruster position
      [N, E] + R(psi) [x_i, y_i] along R(psi) f_i, f_i the body force of the command (tunnel:
      (0, T), main: (T, 0), azimuth: T (cos alpha, sin alpha), Section 12.3), with length
      proportional to T.
    - Route, active leg and LOS point (:func:`los_point`): ``los_guidance`` publishes the
      target waypoint (``guidance/active_leg``), the distance left to it
      (``guidance/along_track_error``), the cross-track error e and the course chi_d
      (``autopilot/heading``), not the LOS point itself. On the active leg k with angle
      alpha_k the lookahead laws give chi_d = alpha_k - atan(e / Delta) (10.57)-(10.58) and
      (13.536), so Delta = -e / tan(chi_d - alpha_k) and p_los = p_k + (s + Delta) t_k with
      s = |p_{k+1} - p_k| - distance left: the point where the commanded course meets the
      path. For ILOS the same construction gives the point the course (with its integral
      crab term) aims at on the path. The four values come on four unstamped topics; the
      latest of each is combined (``los_guidance`` publishes them together every step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np

from marine_gnc.core.config import Section, load_yaml, resolve
from marine_gnc.guidance.los import Route, clean_route
from marine_gnc.core.kinematics import R2, ssa
from marine_gnc.loops.base import OK, WARN, Loop, Status
from marine_gnc.models.thrusters import ThrusterLayout
from marine_gnc.core.names import (  # noqa: F401 - viz.MARKERS, viz.MARKERS_ENU for the node
    ACTIVE_LEG, ACTUATOR_COMMAND, ALONG_TRACK_ERROR, AUTOPILOT_HEADING, CROSS_TRACK_ERROR,
    DP_SETPOINT, GT_ODOM, LOS_POINT, MARKERS, MARKERS_ENU, STATE_ODOM, WAYPOINTS)
from marine_gnc.core.params import ParamSpec, check_values

# --------------------------------------------------------------------------- topics
# From marine_gnc.core.names: the inputs (relative names, remappable); LOS_POINT, a LOS point of a
# guidance node (geometry_msgs/PointStamped), is used instead of the derived one while fresh;
# the node publishes on MARKERS and MARKERS_ENU (visualization_msgs/MarkerArray).

#: the guidance scalars the LOS construction needs (all four from one guidance step)
GUIDANCE = (ACTIVE_LEG, ALONG_TRACK_ERROR, CROSS_TRACK_ERROR, AUTOPILOT_HEADING)

#: beam / length where the craft file has no beam (an AUV: ``main.B`` is its buoyancy)
DEFAULT_BEAM_RATIO = 0.125


def _ned_frame(v: str) -> str | None:
    return None if v.endswith('_ned') else f'must be a NED frame (suffix _ned), got "{v}"'


def _enu_frame(v: str) -> str | None:
    return (f'must be an ENU frame (no _ned suffix; empty: no ENU copy), got "{v}"'
            if v.endswith('_ned') else None)


#: The node's parameters, in declaration order.
PARAMS = (
    ParamSpec('vessel', 'supply_vessel', 'vessel file in config/vessels/ (hull length and '
              'beam, thruster positions)', read_only=True),
    ParamSpec('frame_id', 'map_ned', 'frame of visualization/markers (NED, suffix _ned)',
              validator=_ned_frame, read_only=True),
    ParamSpec('enu_frame_id', 'map', 'frame of the ENU copy visualization/markers_enu '
              '(RViz default map); empty: no copy', validator=_enu_frame, read_only=True),
    ParamSpec('rate', 10.0, 'marker publishing rate (Hz, node clock); inputs between two '
              'ticks are merged', 'Hz', lo=0.1, hi=100.0, read_only=True),
    ParamSpec('beam', 0.0, 'hull beam (m) drawn; 0: from the craft file (L/8 if it has '
              'none)', 'm', lo=0.0, hi=1000.0, read_only=True),
    ParamSpec('thrust_arrow_length', 0.3, 'thrust arrow length at the largest max thrust of '
              'the vessel, in ship lengths', lo=0.0, hi=10.0),
    ParamSpec('line_width', 0.01, 'line width in ship lengths (spheres and arrows scale '
              'with it)', lo=1e-4, hi=1.0),
    ParamSpec('stale_after', 5.0, 'a pose, command or guidance stream not received for '
              'this long (s, node clock) is not drawn; 0: drawn forever (setpoint and route '
              'never expire)', 's', lo=0.0, hi=1e6),
)

# colours (r, g, b, a)
BLUE = (0.12, 0.47, 0.95, 1.0)
GREEN = (0.15, 0.75, 0.25, 1.0)
ORANGE = (1.0, 0.55, 0.0, 1.0)
GREY = (0.55, 0.55, 0.55, 1.0)
YELLOW = (0.95, 0.8, 0.05, 1.0)
MAGENTA = (0.85, 0.1, 0.85, 1.0)
RED = (0.9, 0.15, 0.15, 1.0)

KINDS = ('line_strip', 'line_list', 'sphere', 'sphere_list', 'arrow')


@dataclass
class Shape:
    """One marker, frame-free: points in ``map_ned`` (x North, y East, z Down).

    Attributes
    ----------
    ns, id : str, int
        Marker namespace and id (unique pair per array).
    kind : str
        One of :data:`KINDS`; ``sphere`` has one point (its centre), ``arrow`` two (start,
        end), ``line_list`` pairs.
    points : numpy.ndarray, shape (n, 3)
    color : tuple
        (r, g, b, a) in [0, 1].
    width : float
        Line width / sphere diameter / arrow shaft diameter (m).
    stamp : float
        Stamp of the input the marker shows (s).
    """

    ns: str
    id: int
    kind: str
    points: np.ndarray
    color: tuple
    width: float
    stamp: float = 0.0


# --------------------------------------------------------------------------- craft geometry
def hull_dimensions(vessel: str) -> tuple[float, float]:
    """(L, B) of a craft file: ``main.L`` and ``main.B``.

    ``main.B`` is the beam when it is shorter than L; otherwise (``auv.yaml``, where B is the
    buoyancy in N) or when missing the beam is taken as L/8 (assumed slender body).

    Raises
    ------
    ConfigError
        Naming the file and key of a missing or non-positive length.
    """
    path = resolve('vessels', vessel)
    main = Section(load_yaml(path), path).sub('main')
    L = main.number('L', positive=True)
    B = main.data.get('B')
    if isinstance(B, (int, float)) and not isinstance(B, bool) and 0.0 < B < L:
        return L, float(B)
    return L, DEFAULT_BEAM_RATIO * L


def vessel_thrusters(vessel: str) -> ThrusterLayout | None:
    """The thruster layout of a DP vessel file (``thrusters:``), None for a craft steered by
    rudder and propeller (``model: "<module>:<Class>"``), whose actuators have no thrust
    direction to draw."""
    path = resolve('vessels', vessel)
    data = load_yaml(path)
    if 'thrusters' not in data:
        return None
    return ThrusterLayout.from_section(Section(data, path))


def polygon_centroid(xy: np.ndarray) -> np.ndarray:
    """Area centroid of a simple closed polygon (shoelace formula); the last point may
    repeat the first."""
    p = np.asarray(xy, dtype=float)[:, :2]
    if np.allclose(p[0], p[-1]):
        p = p[:-1]
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    if area == 0.0:
        raise ValueError('degenerate polygon (zero area)')
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)


def hull_outline(L: float, B: float, n_bow: int = 8) -> np.ndarray:
    """Closed hull outline in ``base_link_frd`` (x forward, y starboard), shape (n, 2).

    From the transom at x = -L/2 (0.9 B wide) to the stem at x = +L/2: full beam from
    -0.42 L, a parabolic pointed bow from 0.15 L. The body origin (the CO, where the pose
    is) is midships, as the craft files place it (the supply vessel's azimuths sit at the
    aft perpendicular, x = -L/2); so the hull centre, the midpoint of stem and transom, is
    the pose, and the area centroid lies 0.053 L aft of it.
    """
    if not (L > 0.0 and B > 0.0 and math.isfinite(L) and math.isfinite(B)):
        raise ValueError(f'hull needs L > 0 and B > 0, got L={L}, B={B}')
    x0 = 0.15 * L
    xs = x0 + (0.5 * L - x0) * np.arange(1, n_bow) / n_bow
    ys = 0.5 * B * (1.0 - ((xs - x0) / (0.5 * L - x0)) ** 2)
    stbd = [(-0.5 * L, 0.45 * B), (-0.42 * L, 0.5 * B), (x0, 0.5 * B)] + list(zip(xs, ys))
    pts = stbd + [(0.5 * L, 0.0)] + [(x, -y) for x, y in reversed(stbd)]
    return np.array(pts + [pts[0]])


def hull_centre(xy: np.ndarray) -> np.ndarray:
    """Midpoint of the stem and the transom centre of an outline of :func:`hull_outline`
    (placed or not: its vertex order is transom starboard, ..., stem, ..., transom port,
    first point repeated). For a placed hull it is the pose [N, E]."""
    p = np.asarray(xy, dtype=float)[:-1, :2]
    return 0.5 * (p[len(p) // 2] + 0.5 * (p[0] + p[-1]))


def place(xy_body: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Body points (n, 2) at pose eta = [N, E, psi]: [N, E] + R(psi) xy, as (n, 3), z = 0."""
    xy = np.asarray(xy_body, dtype=float) @ R2(float(eta[2])).T + np.asarray(eta[:2])
    return np.column_stack((xy, np.zeros(len(xy))))


def body_force(kind: str, angle: float, thrust: float) -> np.ndarray:
    """Body-frame force (X, Y) of one actuator (Section 12.3): tunnel (0, T), main (T, 0),
    azimuth T (cos alpha, sin alpha), alpha from x towards starboard."""
    if kind == 'tunnel':
        return np.array([0.0, thrust])
    if kind == 'main':
        return np.array([thrust, 0.0])
    return thrust * np.array([math.cos(angle), math.sin(angle)])


def thrust_arrows(layout: ThrusterLayout, command: dict, eta: np.ndarray,
                  metres_per_newton: float) -> list[tuple[int, str, np.ndarray, np.ndarray]]:
    """(index, name, start, end) of each commanded actuator's arrow in NED ((3,) each).

    ``command`` maps actuator name to (angle rad, thrust N). Start: the thruster position
    [N, E] + R(psi) [x_i, y_i]; end: start + metres_per_newton R(psi) f_i. Actuators of the
    layout missing from the command, and zero thrust, give no arrow.
    """
    R = R2(float(eta[2]))
    out = []
    for i, t in enumerate(layout.thrusters):
        if t.name not in command:
            continue
        angle, thrust = command[t.name]
        if thrust == 0.0:
            continue
        start = np.asarray(eta[:2]) + R @ np.array([t.x, t.y])
        end = start + metres_per_newton * (R @ body_force(t.kind, angle, thrust))
        out.append((i, t.name, np.append(start, 0.0), np.append(end, 0.0)))
    return out


# --------------------------------------------------------------------------- route
def route_points(frame_id: str, xyz: list) -> np.ndarray:
    """[North, East] of route points given in ``frame_id`` (``*_ned`` or empty: NED, a body
    frame is refused, anything else ENU as REP-103); NaN is left for :func:`clean_route`."""
    if frame_id.endswith('_frd') or frame_id.startswith('base_link'):
        raise ValueError(f'route must be in a world frame (map_ned), got "{frame_id}"')
    p = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if frame_id == '' or frame_id.endswith('_ned'):
        return p[:, :2].copy()
    return p[:, [1, 0]].copy()


def los_point(route: Route, target: int, remaining: float, cross_track: float,
              chi_d: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(craft position, LOS point), both [N, E], from the outputs of one guidance step.

    Parameters
    ----------
    route : Route
        The cleaned route ``los_guidance`` follows (without an ``approach_first`` start).
    target : int
        ``guidance/active_leg``: target waypoint index (>= 1: the leg from point target-1),
        -1 once finished (the last leg, LOS on its extension).
    remaining : float
        ``guidance/along_track_error``: distance left to the target along the leg (m).
    cross_track : float
        e of (10.55) (m, positive to starboard).
    chi_d : float
        ``autopilot/heading``: the commanded course (rad).

    Returns
    -------
    tuple or None
        p = p_k + s t + e n and p_los = p_k + (s + Delta) t, Delta = -e / tan(chi_d -
        alpha_k) (10.57); None when the leg is unknown (target 0: the ``approach_first``
        leg starts where the craft was) or the course does not meet the path ahead
        (|chi_d - alpha_k| >= 90 deg, or e = 0 with the course along the path).
    """
    k = route.n_legs - 1 if target == -1 else target - 1
    if not 0 <= k < route.n_legs:
        return None
    alpha = float(route.alpha[k])
    t = np.array([math.cos(alpha), math.sin(alpha)])
    n = np.array([-math.sin(alpha), math.cos(alpha)])   # starboard normal: e > 0
    s = float(route.length[k]) - remaining
    p = route.points[k] + s * t + cross_track * n
    beta = ssa(chi_d - alpha)
    tb = math.tan(beta)
    if abs(beta) >= 0.5 * math.pi or tb == 0.0:
        return None
    delta = -cross_track / tb
    if not (delta > 0.0 and math.isfinite(delta)):
        return None
    return p, route.points[k] + (s + delta) * t


# --------------------------------------------------------------------------- the scene
@dataclass
class _Stream:
    value: Any = None
    stamp: float = 0.0
    received: float | None = None    # node clock (s)


@dataclass
class _Guidance:
    values: dict = field(default_factory=dict)
    received: dict = field(default_factory=dict)


class MarkerScene(Loop):
    """What the ``visualization`` node draws, from its latest inputs.

    Inputs are checked (finite, known actuators, a route :func:`clean_route` accepts) and a
    bad one is refused (counted, :class:`Refused` raised) without touching the last good
    value: a NaN pose is not drawn, the previous pose stays. There is no stamp-order check:
    a viewer shows the latest message, and a bag replayed in a loop jumps back in time.

    Parameters
    ----------
    values : dict
        Parameter values by name (:data:`PARAMS`).

    Raises
    ------
    ConfigError
        A bad craft file.
    ValueError
        A hull that cannot be drawn (non-positive length or beam).
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('route_stamp',)

    def __init__(self, values: dict):
        super().__init__()
        self.values = dict(values)
        self.L, B = hull_dimensions(values['vessel'])
        self.B = float(values['beam']) or B
        self.outline = hull_outline(self.L, self.B)
        self.layout = vessel_thrusters(values['vessel'])
        self.max_thrust = (max(t.max_thrust for t in self.layout.thrusters)
                           if self.layout is not None else 0.0)
        self.poses = {STATE_ODOM: _Stream(), GT_ODOM: _Stream(), DP_SETPOINT: _Stream()}
        self.route: Route | None = None
        self.route_stamp = 0.0
        self.command = _Stream()
        self.guidance = _Guidance()
        self.los_published = _Stream()

    # ------------------------------------------------------------------ parameters
    def validate(self, values: dict) -> str | None:
        """Reason to refuse a change of the live parameters, or None."""
        return check_values(PARAMS, values)

    def apply(self, values: dict) -> None:
        """Take accepted changes (drawing scales and ``stale_after``)."""
        self.values.update(values)

    # ------------------------------------------------------------------ inputs
    def on_pose(self, topic: str, eta: np.ndarray, stamp: float, now: float) -> None:
        """A pose eta = [N, E, psi] on ``state/odom``, ``ground_truth/odom`` or
        ``dp/setpoint``; :class:`Refused` when not finite."""
        eta = np.asarray(eta, dtype=float)
        if eta.shape != (3,) or not np.all(np.isfinite(eta)):
            raise self.refuse(topic, f'non-finite pose {eta.tolist()}: not drawn')
        self.poses[topic] = _Stream(eta.copy(), stamp or now, now)

    def on_route(self, points: np.ndarray, stamp: float, now: float) -> bool:
        """A route ([North, East] per waypoint); False when it equals the current one (the
        same route from a transient-local and a volatile subscription)."""
        try:
            pts, _ = clean_route(points)
        except ValueError as exc:
            raise self.refuse(WAYPOINTS, f'{exc}; keeping the current route') from None
        if self.route is not None and np.array_equal(pts, self.route.points):
            return False
        self.route, self.route_stamp = Route(pts), stamp or now
        return True

    def on_guidance(self, topic: str, value: float, now: float) -> None:
        """One guidance output (:data:`GUIDANCE`); :class:`Refused` when not finite."""
        if not math.isfinite(value):
            raise self.refuse(topic, f'non-finite value {value}')
        self.guidance.values[topic] = float(value)
        self.guidance.received[topic] = now

    def on_los_point(self, p: np.ndarray, stamp: float, now: float) -> None:
        """A published LOS point [N, E] (preferred to the derived one while fresh)."""
        p = np.asarray(p, dtype=float).reshape(-1)[:2]
        if not np.all(np.isfinite(p)):
            raise self.refuse(LOS_POINT, 'non-finite point')
        self.los_published = _Stream(p.copy(), stamp or now, now)

    def on_command(self, names: list, position: list, effort: list, stamp: float,
                   now: float) -> None:
        """``actuators/command``: angle (position, rad) and thrust (effort, N) per name.

        Refused: fields of other lengths than ``name`` (position may be empty: angle 0),
        NaN/Inf, or no actuator of the vessel file in it.
        """
        n = len(names)
        if len(effort) != n or len(position) not in (0, n):
            raise self.refuse(ACTUATOR_COMMAND, f'{n} names with {len(position)} positions '
                              f'and {len(effort)} efforts')
        pos = list(position) if len(position) else [0.0] * n
        if not all(math.isfinite(v) for v in list(pos) + list(effort)):
            raise self.refuse(ACTUATOR_COMMAND, 'non-finite angle or thrust')
        if self.layout is None:
            raise self.refuse(ACTUATOR_COMMAND, f'{self.values["vessel"]} has no thrusters '
                              'to draw')
        known = set(self.layout.names)
        cmd = {nm: (float(a), float(f)) for nm, a, f in zip(names, pos, effort) if nm in known}
        if not cmd:
            raise self.refuse(ACTUATOR_COMMAND, f'none of {list(names)} is a thruster of '
                              f'{self.values["vessel"]}')
        self.command = _Stream(cmd, stamp or now, now)

    # ------------------------------------------------------------------ output
    def fresh(self, received: float | None, now: float) -> bool:
        """A stream received within ``stale_after`` (0: forever); a clock that jumped
        back (a replayed bag's loop) counts as fresh."""
        if received is None:
            return False
        limit = float(self.values['stale_after'])
        return limit == 0.0 or now - received <= limit

    def _los(self, now: float) -> tuple[np.ndarray | None, np.ndarray, float] | None:
        """(craft position or None, LOS point, stamp) to draw, or None."""
        if self.fresh(self.los_published.received, now):
            return None, self.los_published.value, self.los_published.stamp
        g = self.guidance
        if self.route is None or not all(k in g.values and self.fresh(g.received[k], now)
                                         for k in GUIDANCE):
            return None
        res = los_point(self.route, int(g.values[ACTIVE_LEG]), g.values[ALONG_TRACK_ERROR],
                        g.values[CROSS_TRACK_ERROR], g.values[AUTOPILOT_HEADING])
        if res is None:
            return None
        return res[0], res[1], max(g.received.values())

    def markers(self, now: float) -> list[Shape]:
        """The markers to publish at node-clock time ``now`` (NED points)."""
        L = self.L
        w = float(self.values['line_width']) * L
        out: list[Shape] = []
        for topic, ns, color in ((DP_SETPOINT, 'setpoint', ORANGE), (GT_ODOM, 'hull/true', GREEN),
                                 (STATE_ODOM, 'hull/estimate', BLUE)):
            st = self.poses[topic]
            if st.value is not None and (topic == DP_SETPOINT or self.fresh(st.received, now)):
                out.append(Shape(ns, 0, 'line_strip', place(self.outline, st.value), color,
                                 w, st.stamp))
        if self.route is not None:
            pts = np.column_stack((self.route.points, np.zeros(len(self.route.points))))
            out.append(Shape('route', 0, 'line_strip', pts, GREY, w, self.route_stamp))
            out.append(Shape('route/waypoints', 0, 'sphere_list', pts, GREY, 4.0 * w,
                             self.route_stamp))
            g = self.guidance
            if ACTIVE_LEG in g.values and self.fresh(g.received[ACTIVE_LEG], now):
                tgt = int(g.values[ACTIVE_LEG])
                k = self.route.n_legs - 1 if tgt == -1 else tgt - 1
                if 0 <= k < self.route.n_legs:
                    out.append(Shape('route/active_leg', 0, 'line_strip', pts[k:k + 2],
                                     YELLOW, 2.5 * w, g.received[ACTIVE_LEG]))
        los = self._los(now)
        if los is not None:
            p, p_los, stamp = los
            p_los3 = np.array([[p_los[0], p_los[1], 0.0]])
            out.append(Shape('los/point', 0, 'sphere', p_los3, MAGENTA, 6.0 * w, stamp))
            if p is not None:
                seg = np.array([[p[0], p[1], 0.0], p_los3[0]])
                out.append(Shape('los/line', 0, 'line_list', seg, MAGENTA, w, stamp))
        out += self._thrust(now, w)
        return out

    def _thrust(self, now: float, w: float) -> list[Shape]:
        """Arrows on the estimated pose (the controller's view), else on the true one."""
        if self.layout is None or not self.fresh(self.command.received, now):
            return []
        eta = None
        for topic in (STATE_ODOM, GT_ODOM):
            st = self.poses[topic]
            if st.value is not None and self.fresh(st.received, now):
                eta = st.value
                break
        if eta is None:
            return []
        scale = float(self.values['thrust_arrow_length']) * self.L / self.max_thrust
        return [Shape('thrust', i, 'arrow', np.vstack((a, b)), RED, 2.0 * w, self.command.stamp)
                for i, _, a, b in thrust_arrows(self.layout, self.command.value, eta, scale)]

    # ------------------------------------------------------------------ status
    def status(self, now: float) -> Status:
        """OK with what is drawn; WARN while nothing is."""
        shapes = self.markers(now)
        drawn = sorted({s.ns for s in shapes})
        values = {'drawn': ', '.join(drawn) or '-', 'vessel': self.values['vessel'],
                  'L': f'{self.L:g}', 'B': f'{self.B:g}'}
        for topic, st in self.poses.items():
            if st.received is not None:
                values[f'age {topic}'] = f'{now - st.received:.2f}'
        if not shapes:
            return Status(WARN, 'nothing to draw yet: waiting for state/odom, '
                          'ground_truth/odom, dp/setpoint or guidance/waypoints', values)
        return Status(OK, f'drawing {len(shapes)} markers', values)
