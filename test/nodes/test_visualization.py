"""The ``visualization`` node (issue 15, acceptance 5): markers of hull, setpoint, route, LOS
point and thrust in the right frame and at the right positions, the RViz config and the
Foxglove layouts.

The geometry is checked in the pure core (:mod:`marine_gnc.loops.markers`) against hand-computed
numbers and against :class:`marine_gnc.guidance.los.LosGuidance` itself; across processes
the simulator (true pose), ``los_guidance`` (LOS outputs) and the node run as their own
processes, the test publishes the other inputs and checks the markers it receives.
"""

from __future__ import annotations

import json
import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path as PathMsg
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Int32
from visualization_msgs.msg import Marker, MarkerArray
import yaml

from marine_gnc.loops import markers as viz
from marine_gnc.core.frames import ned_to_enu, odom_eta
from marine_gnc.guidance.los import LosGuidance, Route
from marine_gnc.loops.base import Refused
from marine_gnc.models.thrusters import ThrusterLayout
from marine_gnc.nodes import common as c
from marine_gnc.core.params import defaults
from support.rosutil import REPO, Probe, route_msg, start_node, stop

pytestmark = pytest.mark.paced

SUPPLY_L, SUPPLY_B = 76.2, 18.0
ROUTE = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]


def scene(**over) -> viz.MarkerScene:
    values = defaults(viz.PARAMS)
    values.update(over)
    return viz.MarkerScene(values)


def by_ns(shapes) -> dict:
    return {(s.ns, s.id): s for s in shapes}


def R2(psi):
    return np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])


# --------------------------------------------------------------------------- pure geometry
def test_hull_outline_spans_length_and_beam_about_the_co():
    o = viz.hull_outline(SUPPLY_L, SUPPLY_B)
    assert np.allclose(o[0], o[-1])                              # closed
    assert o[:, 0].min() == pytest.approx(-SUPPLY_L / 2, abs=1e-12)
    assert o[:, 0].max() == pytest.approx(SUPPLY_L / 2, abs=1e-12)
    assert np.abs(o[:, 1]).max() == pytest.approx(SUPPLY_B / 2, abs=1e-12)
    assert np.allclose(viz.hull_centre(o), 0.0, atol=1e-12)
    # the supply vessel's thrusters lie inside the drawn hull (azimuths at x = -L/2)
    from matplotlib.path import Path as MplPath
    hull = MplPath(o)
    layout = viz.vessel_thrusters('supply_vessel')
    for t in layout.thrusters:
        assert hull.contains_point((t.x + 1e-3, t.y)), t.name
    # craft files: beam from main.B; the AUV's B is its buoyancy, so L/8
    assert viz.hull_dimensions('container_ship') == (175.0, 25.4)
    assert viz.hull_dimensions('cybership2_nominal') == (1.255, 0.29)
    assert viz.hull_dimensions('auv') == (5.3, 5.3 / 8)
    with pytest.raises(ValueError):
        viz.hull_outline(0.0, 1.0)


@pytest.mark.parametrize('eta', [(0.0, 0.0, 0.0), (12.5, -7.25, 0.7), (-300.0, 45.0, -2.9),
                                 (1e4, 2e4, math.pi / 2)])
def test_placed_hull_centre_is_the_pose(eta):
    eta = np.array(eta)
    o = viz.hull_outline(SUPPLY_L, SUPPLY_B)
    P = viz.place(o, eta)
    assert P.shape == (len(o), 3) and np.all(P[:, 2] == 0.0)
    assert np.abs(viz.hull_centre(P) - eta[:2]).max() < 1e-9
    # the stem (bow tip) is L/2 ahead along psi; a rigid placement keeps every distance
    stem = P[int(np.argmax(o[:, 0])), :2]
    ahead = np.array([math.cos(eta[2]), math.sin(eta[2])])
    assert np.allclose(stem, eta[:2] + 0.5 * SUPPLY_L * ahead)
    assert np.allclose(np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1),
                       np.linalg.norm(np.diff(o, axis=0), axis=1))
    # the area centroid moves with the hull (0.053 L aft of the centre)
    c_body = viz.polygon_centroid(o)
    assert c_body[0] == pytest.approx(-0.053 * SUPPLY_L, abs=0.001 * SUPPLY_L)
    assert np.allclose(viz.polygon_centroid(P), eta[:2] + R2(eta[2]) @ c_body, atol=1e-9)


def test_thrust_arrows_start_at_the_rotated_thruster_position():
    layout = viz.vessel_thrusters('supply_vessel')
    eta = np.array([10.0, 5.0, 0.7])
    a = math.radians(30.0)
    cmd = {'bow_tunnel_1': (0.0, -1.0e5), 'bow_tunnel_2': (0.0, 0.0),
           'azimuth_stbd': (a, 2.0e5), 'azimuth_port': (-a, 3.0e5)}
    k = 1e-4      # m/N
    arrows = {name: (i, s, e) for i, name, s, e in viz.thrust_arrows(layout, cmd, eta, k)}
    assert set(arrows) == {'bow_tunnel_1', 'azimuth_stbd', 'azimuth_port'}   # zero: no arrow
    Rm = R2(0.7)
    # bow tunnel at (34, 0): start (10, 5) + R (34, 0); force (0, -1e5) to port
    _, s, e = arrows['bow_tunnel_1']
    assert np.allclose(s[:2], [10.0 + 34.0 * math.cos(0.7), 5.0 + 34.0 * math.sin(0.7)],
                       atol=1e-9)
    assert np.allclose(e[:2] - s[:2], Rm @ [0.0, -10.0], atol=1e-9)
    # starboard azimuth at (-38.1, 7), 30 deg: force 2e5 (cos 30, sin 30)
    i, s, e = arrows['azimuth_stbd']
    assert i == 2
    assert np.allclose(s[:2], eta[:2] + Rm @ [-38.1, 7.0], atol=1e-9)
    assert np.allclose(e[:2] - s[:2], Rm @ (20.0 * np.array([math.cos(a), math.sin(a)])),
                       atol=1e-9)
    _, s, e = arrows['azimuth_port']
    assert np.allclose(s[:2], eta[:2] + Rm @ [-38.1, -7.0], atol=1e-9)
    assert math.hypot(*(e[:2] - s[:2])) == pytest.approx(30.0)
    # the tau these arrows draw is the layout's own tau = B f (Section 12.3)
    names = layout.names
    thrust = np.array([cmd[n][1] for n in names])
    angle = np.array([cmd[n][0] for n in names])
    tau = layout.tau(thrust, angle)
    F = sum(Rm.T @ (e[:2] - s[:2]) / k for _, s, e in arrows.values())
    assert np.allclose(F, tau[:2], rtol=1e-12, atol=1e-6)
    assert isinstance(layout, ThrusterLayout)
    assert viz.vessel_thrusters('container_ship') is None


def test_ned_to_enu_swaps_and_flips_down():
    p = np.array([[1.0, 2.0, 3.0], [-4.0, 5.5, 0.0]])
    e = ned_to_enu(p)
    assert np.array_equal(e, [[2.0, 1.0, -3.0], [5.5, -4.0, 0.0]])
    assert math.copysign(1.0, e[1, 2]) == 1.0      # a surface point stays +0.0
    assert np.array_equal(p, [[1.0, 2.0, 3.0], [-4.0, 5.5, 0.0]])     # input untouched


@pytest.mark.parametrize('method', ['lookahead', 'enclosure', 'ilos'])
def test_los_point_from_guidance_outputs_is_the_books(method):
    """The point derived from (active leg, distance left, e, chi_d) against LosGuidance:
    lookahead (10.57): p_k + (s + Delta) t; enclosure (13.536): on the path at R from the
    craft; ILOS: where the course chi_d meets the path."""
    g = LosGuidance(method=method, lookahead=20.0, radius=25.0, acceptance_radius=5.0,
                    sigma=0.5)
    g.set_route(ROUTE)
    route = Route(np.array(ROUTE))
    p = np.array([30.0, 4.0])
    for _ in range(30):                      # ILOS: let the integral build up
        e_int = g.e_int                      # the value the step's chi_d uses
        out = g.update(p, dt=1.0)
    res = viz.los_point(route, out.target, out.remaining, out.cross_track, out.chi_d)
    assert res is not None
    p_craft, p_los = res
    assert np.allclose(p_craft, p, atol=1e-9)
    assert p_los[1] == pytest.approx(0.0, abs=1e-9)             # on leg 0 (East = 0)
    direction = math.atan2(p_los[1] - p[1], p_los[0] - p[0])
    assert direction == pytest.approx(out.chi_d, abs=1e-12)
    if method == 'lookahead':
        assert np.allclose(p_los, [30.0 + 20.0, 0.0], atol=1e-9)
    elif method == 'enclosure':
        assert math.hypot(*(p_los - p)) == pytest.approx(25.0, abs=1e-9)
        assert p_los[0] == pytest.approx(30.0 + math.sqrt(25.0 ** 2 - 4.0 ** 2), abs=1e-9)
    else:
        # chi_d = alpha - atan((e + sigma e_int) / Delta): the integral steers harder towards
        # the path, so the course meets it at Delta e / (e + sigma e_int) ahead
        assert e_int > 0.0
        assert p_los[0] == pytest.approx(30.0 + 20.0 * 4.0 / (4.0 + 0.5 * e_int), abs=1e-9)


def test_los_point_on_the_second_leg_and_after_the_end():
    route = Route(np.array(ROUTE))
    g = LosGuidance(method='lookahead', lookahead=10.0, acceptance_radius=5.0,
                    switching='both')
    g.set_route(ROUTE)
    for p, expect in (((103.0, 40.0), (100.0, 50.0)), ((98.0, 130.0), (100.0, 140.0))):
        out = g.update(np.array(p))
        target = -1 if out.finished else out.target
        _, p_los = viz.los_point(route, target, out.remaining, out.cross_track, out.chi_d)
        assert np.allclose(p_los, expect, atol=1e-9)
    assert g.finished
    # no leg known (approach_first's target 0), course away from the path: nothing
    assert viz.los_point(route, 0, 10.0, 1.0, 0.0) is None
    assert viz.los_point(route, 1, 10.0, 1.0, math.pi) is None
    assert viz.los_point(route, 1, 10.0, 0.0, 0.0) is None
    assert viz.los_point(route, 5, 10.0, 1.0, 0.0) is None


# --------------------------------------------------------------------------- the scene
def test_scene_draws_every_marker_at_its_input():
    s = scene()
    now = 100.0
    est, true, sp = np.array([3.0, 4.0, 0.5]), np.array([3.5, 3.0, 0.45]), \
        np.array([0.0, 0.0, 0.0])
    s.on_pose(viz.STATE_ODOM, est, 99.9, now)
    s.on_pose(viz.GT_ODOM, true, 99.9, now)
    s.on_pose(viz.DP_SETPOINT, sp, 0.0, now)
    assert s.on_route(np.array(ROUTE), 50.0, now)
    assert not s.on_route(np.array(ROUTE), 51.0, now)      # the same route again: ignored
    for topic, v in ((viz.ACTIVE_LEG, 1), (viz.ALONG_TRACK_ERROR, 60.0),
                     (viz.CROSS_TRACK_ERROR, 5.0),
                     (viz.AUTOPILOT_HEADING, -math.atan(5.0 / 20.0))):
        s.on_guidance(topic, v, now)
    s.on_command(['azimuth_stbd', 'bow_tunnel_1', 'unknown'], [0.3, 0.0, 0.0],
                 [1e5, 5e4, 1.0], 99.9, now)
    m = by_ns(s.markers(now))
    assert set(m) == {('hull/estimate', 0), ('hull/true', 0), ('setpoint', 0), ('route', 0),
                      ('route/waypoints', 0), ('route/active_leg', 0), ('los/point', 0),
                      ('los/line', 0), ('thrust', 0), ('thrust', 2)}
    for ns, eta in (('hull/estimate', est), ('hull/true', true), ('setpoint', sp)):
        assert np.abs(viz.hull_centre(m[ns, 0].points) - eta[:2]).max() < 1e-9
    assert m['setpoint', 0].stamp == now                   # zero stamp: the node clock
    assert np.array_equal(m['route', 0].points[:, :2], ROUTE)
    assert np.array_equal(m['route/active_leg', 0].points[:, :2], ROUTE[:2])
    assert np.allclose(m['los/point', 0].points[0], [60.0, 0.0, 0.0], atol=1e-9)
    assert np.allclose(m['los/line', 0].points[0], [40.0, 5.0, 0.0], atol=1e-9)
    # thrust on the estimated pose, 0.3 L at the largest max thrust (655 kN)
    k = 0.3 * SUPPLY_L / 655000.0
    a, b = m['thrust', 2].points[:, :2]
    assert np.allclose(a, est[:2] + R2(0.5) @ [-38.1, 7.0], atol=1e-9)
    assert np.allclose(b - a, R2(0.5) @ (k * 1e5 * np.array([math.cos(0.3), math.sin(0.3)])),
                       atol=1e-9)
    assert all(sh.width == pytest.approx(0.01 * SUPPLY_L * f) for sh, f in
               ((m['hull/estimate', 0], 1.0), (m['route/active_leg', 0], 2.5)))
    st = s.status(now)
    assert st.level == 0 and 'hull/true' in st.values['drawn']


def test_scene_refuses_bad_input_and_keeps_the_last_good_value():
    s = scene()
    s.on_pose(viz.STATE_ODOM, np.array([1.0, 2.0, 0.0]), 1.0, 1.0)
    for bad in ([math.nan, 2.0, 0.0], [1.0, math.inf, 0.0], [1.0, 2.0, math.nan]):
        with pytest.raises(Refused, match='non-finite'):
            s.on_pose(viz.STATE_ODOM, np.array(bad), 2.0, 2.0)
    assert s.refused[viz.STATE_ODOM] == 3
    hull = by_ns(s.markers(2.0))['hull/estimate', 0]
    assert np.allclose(viz.hull_centre(hull.points), [1.0, 2.0])
    with pytest.raises(Refused, match='non-finite'):
        s.on_route(np.array([[0.0, 0.0], [math.nan, 1.0]]), 1.0, 1.0)
    with pytest.raises(Refused, match='at least two'):
        s.on_route(np.array([[1.0, 1.0]]), 1.0, 1.0)
    with pytest.raises(Refused, match='3 names with 3 positions and 2 efforts'):
        s.on_command(['a', 'b', 'c'], [0.0] * 3, [1.0, 2.0], 1.0, 1.0)
    with pytest.raises(Refused, match='non-finite'):
        s.on_command(['azimuth_port'], [math.nan], [1.0], 1.0, 1.0)
    with pytest.raises(Refused, match='none of'):
        s.on_command(['rudder'], [0.1], [0.0], 1.0, 1.0)
    with pytest.raises(Refused, match='non-finite'):
        s.on_guidance(viz.CROSS_TRACK_ERROR, math.nan, 1.0)
    assert s.refused[viz.WAYPOINTS] == 2 and s.refused[viz.ACTUATOR_COMMAND] == 3
    assert set(by_ns(s.markers(2.0))) == {('hull/estimate', 0)}
    # a craft without thrusters draws no arrows and says why
    cs2 = scene(vessel='cybership2_nominal')
    with pytest.raises(Refused, match='no thrusters'):
        cs2.on_command(['thrust', 'rudder'], [0.0, 0.1], [1.0, 0.0], 1.0, 1.0)


def test_stale_streams_disappear_setpoint_and_route_stay():
    s = scene(stale_after=2.0)
    s.on_pose(viz.STATE_ODOM, np.array([1.0, 2.0, 0.0]), 10.0, 10.0)
    s.on_pose(viz.DP_SETPOINT, np.array([0.0, 0.0, 0.0]), 10.0, 10.0)
    s.on_route(np.array(ROUTE), 10.0, 10.0)
    s.on_command(['azimuth_port'], [0.0], [1e5], 10.0, 10.0)
    assert ('thrust', 3) in by_ns(s.markers(12.0))
    assert set(by_ns(s.markers(12.5))) == {('setpoint', 0), ('route', 0),
                                           ('route/waypoints', 0)}
    assert ('hull/estimate', 0) in by_ns(s.markers(9.0))      # clock jumped back: fresh
    s.apply({'stale_after': 0.0})
    assert ('hull/estimate', 0) in by_ns(s.markers(1e6))
    assert s.validate({'line_width': 0.0}) is not None
    assert s.validate({'frame_id': 'map'}) is not None


def test_route_points_frames():
    xyz = [(1.0, 2.0, 0.0), (3.0, 4.0, 0.0)]
    assert np.array_equal(viz.route_points('map_ned', xyz), [[1.0, 2.0], [3.0, 4.0]])
    assert np.array_equal(viz.route_points('', xyz), [[1.0, 2.0], [3.0, 4.0]])
    assert np.array_equal(viz.route_points('map', xyz), [[2.0, 1.0], [4.0, 3.0]])
    with pytest.raises(ValueError, match='world frame'):
        viz.route_points('base_link_frd', xyz)


# --------------------------------------------------------------------------- config files
def _node_topics(domain_id, vessel='supply_vessel') -> tuple[set, set]:
    """(published, subscribed) absolute topic names of an in-process node."""
    from rclpy.parameter import Parameter
    from marine_gnc.nodes.visualization import VisualizationNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = VisualizationNode(context=ctx, parameter_overrides=[
            Parameter('vessel', Parameter.Type.STRING, vessel)])
        pubs = {p.topic_name for p in node.publishers}
        subs = {s.topic_name for s in node.subscriptions}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return pubs, subs


def _leaves(tree) -> list:
    if isinstance(tree, str):
        return [tree]
    return _leaves(tree['first']) + _leaves(tree['second'])


def test_rviz_config_and_foxglove_layouts_name_the_nodes_topics(domain_id):
    pubs, subs = _node_topics(domain_id)
    assert {'/' + viz.MARKERS, '/' + viz.MARKERS_ENU} <= pubs
    assert '/' + viz.ACTUATOR_COMMAND in subs
    # a craft with rudder and propeller has no thrust to draw: the command is not read
    assert '/' + viz.ACTUATOR_COMMAND not in _node_topics(domain_id, 'container_ship')[1]
    # RViz: YAML; the fixed frame is the ENU copy's frame, the display its topic
    rv = yaml.safe_load((REPO / 'config' / 'rviz' / 'marine_gnc.rviz').read_text())
    vm = rv['Visualization Manager']
    assert vm['Global Options']['Fixed Frame'] == defaults(viz.PARAMS)['enu_frame_id']
    arrays = [d for d in vm['Displays'] if d['Class'] == 'rviz_default_plugins/MarkerArray']
    assert len(arrays) == 1 and arrays[0]['Topic']['Value'] in pubs
    assert arrays[0]['Topic']['Reliability Policy'] == 'Reliable'   # the publisher's QoS
    assert set(arrays[0]['Namespaces']) == {
        'hull/estimate', 'hull/true', 'setpoint', 'route', 'route/waypoints',
        'route/active_leg', 'los/point', 'los/line', 'thrust'}
    # Foxglove: JSON; every panel of the layout tree is configured, the 3D panels show the
    # node's markers, the plots name topics of the stack the node reads (and diagnostics)
    stack = subs | {c.DIAGNOSTICS}
    for name in ('dp', 'route'):
        lay = json.loads((REPO / 'config' / 'foxglove' / f'{name}.json').read_text())
        leaves = _leaves(lay['layout'])
        assert sorted(leaves) == sorted(lay['configById'])
        three_d = [k for k in leaves if k.startswith('3D!')]
        assert len(three_d) == 1
        cfg = lay['configById'][three_d[0]]
        assert cfg['followTf'] == 'map'
        assert set(cfg['topics']) == {'/' + viz.MARKERS_ENU}
        paths = [p['value'] for k, v in lay['configById'].items() for p in v.get('paths', [])]
        paths += [v['topicPath'] for v in lay['configById'].values() if 'topicPath' in v]
        topics = {p.split('.')[0] for p in paths}
        assert topics and topics <= stack, topics - stack


# --------------------------------------------------------------------------- across processes
def _centre(marker: Marker) -> np.ndarray:
    return viz.hull_centre(np.array([(p.x, p.y) for p in marker.points]))


def _points(marker: Marker) -> np.ndarray:
    return np.array([(p.x, p.y, p.z) for p in marker.points])


def _index(arr: MarkerArray) -> dict:
    return {(m.ns, m.id): m for m in arr.markers if m.action == Marker.ADD}


class Feeder(Probe):
    """The test's side: publishes the inputs at 10 Hz, records markers and ground truth."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'viz_probe')
        self.listen(MarkerArray, viz.MARKERS, c.RELIABLE_QOS)
        self.listen(MarkerArray, viz.MARKERS_ENU, c.RELIABLE_QOS)
        self.listen(DiagnosticArray, c.DIAGNOSTICS, 10)
        self.truth: dict = {}
        self.node.create_subscription(Odometry, c.GT_ODOM, self._truth, c.SENSOR_QOS)
        self.pubs = {
            viz.STATE_ODOM: self.node.create_publisher(Odometry, viz.STATE_ODOM,
                                                       c.RELIABLE_QOS),
            viz.DP_SETPOINT: self.node.create_publisher(PoseStamped, viz.DP_SETPOINT,
                                                        c.RELIABLE_QOS),
            viz.WAYPOINTS: self.node.create_publisher(PathMsg, viz.WAYPOINTS,
                                                      c.RELIABLE_QOS),  # volatile, as a CLI
            viz.ACTUATOR_COMMAND: self.node.create_publisher(JointState, viz.ACTUATOR_COMMAND,
                                                             c.RELIABLE_QOS)}
        self.inputs: dict = {}
        self.node.create_timer(0.1, self._tick)

    def _truth(self, msg):
        self.truth[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = odom_eta(msg)

    def _tick(self):
        for topic, make in list(self.inputs.items()):
            self.pubs[topic].publish(make())

    def last(self, topic, need=()):
        for arr in reversed(self.msgs.get(topic, [])):
            if set(need) <= set(_index(arr)):
                return arr
        return None


@pytest.fixture
def feeder(domain_id):
    f = Feeder(domain_id)
    yield f
    f.close()


def test_markers_across_processes_in_both_frames(feeder, tmp_path):
    """Simulator (true pose) and the node as processes; the test publishes estimate,
    setpoint, route, guidance outputs and the actuator command."""
    sim = start_node('simulator', {'vessel': 'supply_vessel', 'real_time_factor': 2.0},
                     tmp_path)
    node = start_node('visualization', {'vessel': 'supply_vessel', 'use_sim_time': True},
                      tmp_path)
    guid = {viz.ACTIVE_LEG: (Int32, 1), viz.ALONG_TRACK_ERROR: (Float64, 60.0),
            viz.CROSS_TRACK_ERROR: (Float64, 5.0),
            viz.AUTOPILOT_HEADING: (Float64, -math.atan(5.0 / 20.0))}
    for topic, (cls, _) in guid.items():
        feeder.pubs[topic] = feeder.node.create_publisher(cls, topic, c.RELIABLE_QOS)
    try:
        est = np.array([12.0, -4.0, 0.6])
        sp = np.array([20.0, 10.0, -0.4])
        cmd_angle = math.radians(40.0)
        t0 = [1.0]

        def odom():
            t0[0] += 0.1
            return c.make_odom(est, np.zeros(3), c.sec_to_stamp(t0[0]))

        def command():
            js = JointState()
            js.header.stamp = c.sec_to_stamp(t0[0])
            js.name = ['bow_tunnel_1', 'bow_tunnel_2', 'azimuth_stbd', 'azimuth_port']
            js.position = [0.0, 0.0, cmd_angle, -cmd_angle]
            js.effort = [1.0e5, -5.0e4, 2.0e5, 1.5e5]
            return js

        feeder.inputs = {
            viz.STATE_ODOM: odom,
            viz.DP_SETPOINT: lambda: c.make_pose(sp, c.sec_to_stamp(t0[0])),
            viz.WAYPOINTS: lambda: route_msg(ROUTE),
            viz.ACTUATOR_COMMAND: command}
        for topic, (cls, v) in guid.items():
            feeder.inputs[topic] = (lambda cls=cls, v=v: cls(data=v))
        need = [('hull/estimate', 0), ('hull/true', 0), ('setpoint', 0), ('route', 0),
                ('route/active_leg', 0), ('los/point', 0), ('thrust', 3)]

        def stamp_key(arr):
            st = _index(arr)['hull/true', 0].header.stamp
            return st.sec, st.nanosec

        def tick(arr):
            st = arr.markers[0].header.stamp      # the DELETEALL: the publishing tick
            return st.sec, st.nanosec

        def matched():
            """The latest NED array with every marker, whose true hull's stamp is one of
            the ground truth messages received here and whose ENU copy was received."""
            enu = {tick(a) for a in feeder.msgs.get(viz.MARKERS_ENU, [])}
            return next((a for a in reversed(feeder.msgs.get(viz.MARKERS, []))
                         if set(need) <= set(_index(a)) and stamp_key(a) in feeder.truth
                         and tick(a) in enu), None)

        ok = feeder.spin_until(lambda: matched() is not None, 60.0)
        assert ok, (node.log_path.read_text()[-3000:], sim.log_path.read_text()[-2000:],
                    len(feeder.truth))
        feeder.spin_for(1.0)
        ned = matched()
        m = _index(ned)
        assert all(mk.header.frame_id == 'map_ned' for mk in ned.markers)
        assert ned.markers[0].action == Marker.DELETEALL
        assert m['hull/estimate', 0].type == Marker.LINE_STRIP
        assert np.abs(_centre(m['hull/estimate', 0]) - est[:2]).max() < 1e-6
        assert np.abs(_centre(m['setpoint', 0]) - sp[:2]).max() < 1e-6
        # the true hull is at the simulator's ground truth of the same stamp
        truth = feeder.truth[stamp_key(ned)]
        assert np.abs(_centre(m['hull/true', 0]) - truth[:2]).max() < 1e-6
        # route, active leg (target 1: waypoints 0 -> 1) and the LOS point p_k + (s + D) t
        assert np.allclose(_points(m['route', 0])[:, :2], ROUTE)
        assert np.allclose(_points(m['route/active_leg', 0])[:, :2], ROUTE[:2])
        los = m['los/point', 0]
        assert los.type == Marker.SPHERE
        assert abs(los.pose.position.x - 60.0) < 1e-6 and abs(los.pose.position.y) < 1e-6
        # thrust arrows start at the thruster position rotated by psi
        layout = viz.vessel_thrusters('supply_vessel')
        k = 0.3 * SUPPLY_L / 655000.0
        js = command()
        for i, t in enumerate(layout.thrusters):
            arrow = m['thrust', i]
            assert arrow.type == Marker.ARROW
            a, b = _points(arrow)[:, :2]
            assert np.abs(a - (est[:2] + R2(est[2]) @ [t.x, t.y])).max() < 1e-6, t.name
            f = viz.body_force(t.kind, js.position[i], js.effort[i])
            assert np.abs((b - a) - k * R2(est[2]) @ f).max() < 1e-6, t.name
        # the ENU copy of the same tick: x = East, y = North, frame map
        enu = next(a for a in feeder.msgs[viz.MARKERS_ENU] if tick(a) == tick(ned))
        me = _index(enu)
        assert set(me) == set(m)
        assert all(mk.header.frame_id == 'map' for mk in enu.markers)
        for key, mk in m.items():
            if mk.type == Marker.SPHERE:
                p = mk.pose.position
                q = me[key].pose.position
                assert (q.x, q.y, q.z) == (p.y, p.x, -p.z + 0.0), key
            else:
                assert np.array_equal(_points(me[key]), ned_to_enu(_points(mk))), key
        e_hull = _points(me['hull/estimate', 0])
        assert np.abs(viz.hull_centre(e_hull[:, :2]) - [est[1], est[0]]).max() < 1e-6
        # bad input: a NaN estimate is refused and the last good hull stays

        def n_refused():
            st = feeder.status('visualization') or (0, '', {})
            return int(st[2].get(f'refused {viz.STATE_ODOM}', '0'))

        # counted from here: the feeder's own stamps may run ahead of the simulator's clock
        # and be refused as future stamps before (issue 24), which is not this check
        before = n_refused()
        feeder.inputs[viz.STATE_ODOM] = lambda: c.make_odom(
            np.array([math.nan, 0.0, 0.0]), np.zeros(3), c.sec_to_stamp(t0[0] + 0.1))
        n_before = len(feeder.msgs[viz.MARKERS])
        refused = feeder.spin_until(lambda: n_refused() > before
                                    and len(feeder.msgs[viz.MARKERS]) > n_before, 20.0)
        assert refused, node.log_path.read_text()[-2000:]
        later = feeder.msgs[viz.MARKERS][n_before:]
        assert later
        for arr in later:
            hull = _index(arr).get(('hull/estimate', 0))
            if hull is not None:
                assert np.abs(_centre(hull) - est[:2]).max() < 1e-6
                assert np.all(np.isfinite(_points(hull)))
    finally:
        code = stop(node)
        stop(sim)       # always: an orphaned simulator would talk into the next test's domain
        assert code == 0, node.log_path.read_text()[-2000:]


def test_los_point_from_the_los_guidance_process(feeder, tmp_path):
    """los_guidance computes the outputs; the node's LOS point is (10.57)'s p_los."""
    delta = 20.0
    guid = start_node('los_guidance', {'method': 'lookahead', 'lookahead': delta,
                                       'acceptance_radius': 5.0, 'switching': 'both',
                                       'speed': 2.0}, tmp_path)
    node = start_node('visualization', {'vessel': 'cybership2_nominal'}, tmp_path)
    try:
        p = np.array([103.0, 40.0, 1.4])      # past leg 0: on leg 1, 3 m to its port side
        t0 = [1.0]

        def odom():
            t0[0] += 0.1
            return c.make_odom(p, np.array([0.5, 0.0, 0.0]), c.sec_to_stamp(t0[0]))

        # los_guidance takes routes from transient-local publishers (as ``setpoint`` sends)
        feeder.pubs[viz.WAYPOINTS] = feeder.node.create_publisher(PathMsg, viz.WAYPOINTS,
                                                                  c.LATCHED_QOS)
        feeder.inputs = {viz.STATE_ODOM: odom, viz.WAYPOINTS: lambda: route_msg(ROUTE)}
        need = [('los/point', 0), ('route/active_leg', 0), ('hull/estimate', 0)]
        ok = feeder.spin_until(lambda: feeder.last(viz.MARKERS, need) is not None, 60.0)
        assert ok, (node.log_path.read_text()[-3000:], guid.log_path.read_text()[-2000:])
        feeder.spin_for(0.5)
        m = _index(feeder.last(viz.MARKERS, need))
        # leg 1 runs East along N = 100 from (100, 0) to (100, 100): e = -3 (port), s = 40
        assert np.allclose(_points(m['route/active_leg', 0])[:, :2], ROUTE[1:])
        los = m['los/point', 0].pose.position
        assert abs(los.x - 100.0) < 1e-6 and abs(los.y - (40.0 + delta)) < 1e-6
        line = _points(m['los/line', 0])
        assert np.abs(line[0, :2] - p[:2]).max() < 1e-6
        assert np.abs(_centre(m['hull/estimate', 0]) - p[:2]).max() < 1e-6
        # CyberShip II: hull 1.255 m x 0.29 m, no thrust arrows (rudder and propeller)
        pts = _points(m['hull/estimate', 0])
        assert np.ptp(pts[:, :2] @ R2(p[2])[:, 0]) == pytest.approx(1.255, abs=1e-9)
        assert not [k for k in m if k[0] == 'thrust']
    finally:
        assert stop(node) == 0, node.log_path.read_text()[-2000:]
        stop(guid)


def test_to_marker_fields():
    """to_marker: sphere centre in pose.position, arrow head no longer than 0.3 of it."""
    from marine_gnc.nodes.visualization import marker_array, to_marker
    sph = viz.Shape('los/point', 0, 'sphere', np.array([[1.0, 2.0, 0.0]]), viz.MAGENTA, 0.5,
                    3.25)
    m = to_marker(sph, 'map', True)
    assert (m.pose.position.x, m.pose.position.y) == (2.0, 1.0) and m.scale.x == 0.5
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (3, 250000000)
    arr = viz.Shape('thrust', 2, 'arrow', np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
                    viz.RED, 0.5, 1.0)
    m = to_marker(arr, 'map_ned', False)
    assert m.type == Marker.ARROW and len(m.points) == 2
    assert (m.scale.x, m.scale.y, m.scale.z) == (0.5, 1.0, pytest.approx(0.3))
    ma = marker_array([sph, arr], 'map_ned', False, c.sec_to_stamp(1.0))
    assert [x.action for x in ma.markers] == [Marker.DELETEALL, Marker.ADD, Marker.ADD]
