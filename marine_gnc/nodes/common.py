"""The ROS shell shared by every node: topic names, QoS, frames, message conversion, base node.

This is the one adapter between ROS messages and the core's numpy vectors. Inside the stack
everything is Fossen's NED/FRD (``map_ned``, ``base_link_frd``); at the driver boundary a
position or body input in REP-103 ENU/FLU (``map``, ``base_link``) is converted here
(p_enu = (y, x, -z)_ned, v_flu = (u, -v, -w), w_flu = (p, -q, -r), yaw_enu = pi/2 - psi).
Without tf2 the frame id is the contract: the accepted frames are listed in
:data:`marine_gnc.frames.WORLD_FRAMES` and :data:`marine_gnc.frames.BODY_FRAMES`, and any
other frame id is refused with the frame named (an IMU's frame: ``*_frd`` FRD, else FLU).
"""

from __future__ import annotations

from collections import Counter
import math
from operator import attrgetter
import os
import signal
import sys
import threading
import time
from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Quaternion, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy, qos_profile_sensor_data)
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import UInt64

from marine_gnc.bags import header_stamp_ns
from marine_gnc.config import ConfigError
# The conversions are pure (marine_gnc.frames); re-exported here for the node shells.
from marine_gnc.frames import (  # noqa: F401
    attitude_ned, bias_from_wrench, body_vector, covariance6, euler_of, finite,
    imu_attitude_rates, is_frd, is_ned, navsat_to_ned, odom_to_eta_nu, pose_to_eta,
    quat_to_rotation, quat_xyzw, stamp_to_sec, world_position, wrench_to_tau)
from marine_gnc.loops.base import (  # noqa: F401
    CLOCK_MISMATCH, ClockCheck, FUTURE_STAMP_TOLERANCE, HoldOne, MAX_INPUT_RATE, rate_reason,
    Refused, StampGuard, Watchdog)
from marine_gnc.loops.lockstep import encode as encode_report, NONE as NO_STAMP, Report

# --------------------------------------------------------------------------- topics and frames
GNSS = 'gnss/fix'
IMU = 'imu/data'
WIND_APPARENT = 'wind/apparent'
GT_ODOM = 'ground_truth/odom'
GT_WAVE = 'ground_truth/wave_motion'
STATE_ODOM = 'state/odom'
STATE_BIAS = 'state/bias'
STATE_WAVE = 'state/wave_motion'
DP_SETPOINT = 'dp/setpoint'
CONTROL_TAU = 'control/tau'
TAU_IDEAL = 'sim/tau_ideal'
ACHIEVED_TAU = 'allocation/achieved_tau'
ACTUATOR_COMMAND = 'actuators/command'
ACTUATOR_HEALTH = 'actuators/health'
AUTOPILOT_HEADING = 'autopilot/heading'
AUTOPILOT_SPEED = 'autopilot/speed'
AUTOPILOT_DEPTH = 'autopilot/depth'
WAYPOINTS = 'guidance/waypoints'
CROSS_TRACK_ERROR = 'guidance/cross_track_error'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
#: Sensor inputs where a message byte-equal to the previous one, or with a zero stamp, is
#: never news: dropped before deserialization (counted, logged on events: the first and every
#: 1000th), so that a flood of repeats costs a comparison, not a decode and a refusal.
CHEAP_DROP_TOPICS = frozenset({GNSS, IMU})
#: Inputs outside the state -> tau -> command path (commands of an operator or a planner:
#: only the newest matters). rclpy's executors have no priorities (the events executor
#: serves messages in arrival order, the single-threaded one in wait-set order), so a node
#: gives its path inputs precedence by admission: between two messages of its path inputs
#: (any other stamped input but /clock) it serves at most :data:`SIDE_INPUT_BUDGET` of these;
#: a further one is held, unread (a newer one on the same topic replaces it: dropped,
#: counted), and served just before the next path message, in arrival order. A flood of
#: setpoints then costs the path a bounded amount of work per period, and the newest one
#: still takes effect before the state that follows it. A node with no path input (none
#: subscribed) serves every side message.
SIDE_TOPICS = frozenset({DP_SETPOINT, WAYPOINTS, AUTOPILOT_HEADING, AUTOPILOT_SPEED,
                         AUTOPILOT_DEPTH, ACTUATOR_HEALTH, 'dp/velocity_setpoint'})
#: side messages served between two path messages (:data:`SIDE_TOPICS`)
SIDE_INPUT_BUDGET = 10
#: a cheap drop is logged at the first and then every this many drops of a topic
DROP_LOG_EVERY = 1000
#: Inputs where only the newest message matters (a command): a subscription of depth 1.
NEWEST_ONLY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.VOLATILE)
#: Stamped inputs whose stamp is not checked against the node's clock: the clock itself,
#: diagnostics, and commands that are scheduled by their stamp or stamped by a tool on
#: another clock (a setpoint or a route is refused on its content, not its stamp).
FUTURE_EXEMPT = frozenset({CLOCK, DIAGNOSTICS, DP_SETPOINT, WAYPOINTS, AUTOPILOT_HEADING,
                           AUTOPILOT_SPEED, AUTOPILOT_DEPTH, 'dp/velocity_setpoint'})

MAP_NED = 'map_ned'
BASE_FRD = 'base_link_frd'
IMU_FRD = 'imu_link_frd'

#: Default local datum (Trondheimsfjorden), radians; simulator and observers share it.
DEFAULT_DATUM_LAT = math.radians(63.4400)
DEFAULT_DATUM_LON = math.radians(10.4000)

# --------------------------------------------------------------------------- QoS
#: Sensor topics: best effort, keep last 5 (subscribers of sensors use it too).
SENSOR_QOS: QoSProfile = qos_profile_sensor_data
#: Sensor inputs of a loop: best effort as SENSOR_QOS, but a queue deep enough to hold a
#: burst of a flood (up to 200 messages between two takes of the executor) so that the
#: genuine message of a period is not overwritten in the reader's history before the node
#: has dropped the flood's copies (200 IMU messages are about 60 kB).
SENSOR_INPUT_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT,
                              history=HistoryPolicy.KEEP_LAST,
                              durability=DurabilityPolicy.VOLATILE)
#: Commands, setpoints and estimates.
RELIABLE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: Ground truth: reliable with a deep history, so that a recorder that stalls for a moment
#: (a loaded machine, RTF 20: 200 messages/s) loses nothing; KEEP_LAST 10 on the writer
#: overwrote samples a slow reliable reader had not acknowledged yet. Transient local: a
#: reader that matches late (a recorder or plot started after the run, a probe on a loaded
#: machine whose discovery lags a simulator at RTF 1000) gets the last 1000 samples (100 s at
#: 10 Hz), which the writer keeps for reliability anyway; volatile readers are served as before.
GROUND_TRUTH_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_LAST,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Routes: late joiners get the last one.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

# index of surge, sway, yaw in a 6-DOF vector / a 6x6 ROS covariance (x, y, z, roll, pitch, yaw)
DOF3 = (0, 1, 5)

# --------------------------------------------------------------------------- lockstep progress
#: The simulator's query (a wave id, std_msgs/UInt64) and every node's answer
#: (diagnostic_msgs/DiagnosticStatus: name = node, hardware_id = wave, values = the report of
#: :func:`marine_gnc.loops.lockstep.encode`); see :mod:`marine_gnc.loops.lockstep`.
#: Relative names: a vessel's lockstep is in its namespace (``/v1/lockstep/query``), as its
#: topics and its clock are, so vessels on one domain never hear each other's waves.
LOCKSTEP_QUERY = 'lockstep/query'
LOCKSTEP_REPORT = 'lockstep/report'
#: Liveliness lease of the report writers (s): a node that is gone (also SIGKILL) is seen by
#: the simulator within about this long (DDS, independent of the node's Python thread).
LIVELINESS_LEASE = 0.5
LOCKSTEP_QUERY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST,
                                durability=DurabilityPolicy.VOLATILE)
LOCKSTEP_REPORT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                 history=HistoryPolicy.KEEP_LAST,
                                 durability=DurabilityPolicy.VOLATILE,
                                 liveliness=LivelinessPolicy.AUTOMATIC,
                                 liveliness_lease_duration=Duration(seconds=LIVELINESS_LEASE))


def _type_name(msg_type) -> str:
    """``pkg/Type`` of a message class."""
    return f'{msg_type.__module__.split(".")[0]}/{msg_type.__name__}'


def _stamp_reader(msg_type) -> Callable[[Any], int] | None:
    """Function msg -> header stamp (ns) for a type with a header (``/clock``: the clock),
    else None (an unstamped type is not tracked by the lockstep progress)."""
    fields = getattr(msg_type, 'get_fields_and_field_types', lambda: {})()
    if fields.get('header') == 'std_msgs/Header':
        def read(m) -> int:
            st = m.header.stamp
            return st.sec * 1_000_000_000 + st.nanosec
        return read
    if fields.get('clock') == 'builtin_interfaces/Time':
        return lambda m: m.clock.sec * 1_000_000_000 + m.clock.nanosec
    return None


# --------------------------------------------------------------------------- input bounds
#: Largest serialized input any subscription takes (bytes); refused before deserialization.
MAX_MESSAGE_BYTES = 1 << 20
#: Per type: a larger byte bound (a route of MAX_PATH_POSES poses).
MESSAGE_BYTES = {'nav_msgs/Path': 4 << 20}
#: Longest string field (characters: frame ids, names, diagnostic texts).
MAX_STRING = 4096
#: Longest sequence field (elements), unless SEQUENCE_BOUNDS says otherwise.
MAX_SEQUENCE = 10_000
#: Poses of a route (nav_msgs/Path on guidance/waypoints).
MAX_PATH_POSES = 10_000
#: Actuators of one command (sensor_msgs/JointState name/position/velocity/effort).
MAX_JOINTS = 256
#: (type, field) -> largest length of that sequence field.
SEQUENCE_BOUNDS = {
    ('sensor_msgs/JointState', 'name'): MAX_JOINTS,
    ('sensor_msgs/JointState', 'position'): MAX_JOINTS,
    ('sensor_msgs/JointState', 'velocity'): MAX_JOINTS,
    ('sensor_msgs/JointState', 'effort'): MAX_JOINTS,
    ('nav_msgs/Path', 'poses'): MAX_PATH_POSES,
    ('diagnostic_msgs/DiagnosticArray', 'status'): 1000,
    ('diagnostic_msgs/DiagnosticStatus', 'values'): 1000,
}
#: msg_type -> its bound check (:func:`bound_check`)
_CHECKS: dict = {}


def _message_class(name: str):
    import importlib
    pkg, _, typ = name.partition('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), typ)


def _field_checks(msg_type, prefix: tuple = (), depth: int = 0) -> list:
    """(attribute path, kind, bound, label) of every string and sequence field of
    ``msg_type`` and of its nested (non-sequence) messages."""
    tname = _type_name(msg_type)
    out = []
    for fname, ftype in msg_type.get_fields_and_field_types().items():
        path = prefix + (fname,)
        label = '.'.join(path)
        if ftype.startswith('sequence<'):
            bound = SEQUENCE_BOUNDS.get((tname, fname), MAX_SEQUENCE)
            out.append((path, 'sequence', bound, label))
        elif ftype in ('string', 'wstring') or ftype.startswith(('string<', 'wstring<')):
            out.append((path, 'string', MAX_STRING, label))
        elif '/' in ftype and '[' not in ftype and depth < 4:
            out += _field_checks(_message_class(ftype), path, depth + 1)
    return out


def bound_check(msg_type) -> Callable[[Any], str | None] | None:
    """Function msg -> reason to refuse a deserialized input that exceeds a bound (a
    sequence longer than its :data:`SEQUENCE_BOUNDS` / :data:`MAX_SEQUENCE`, a string longer
    than :data:`MAX_STRING`) or None; None for a type without string or sequence fields.
    Built once per type (a subscription takes it when it is created)."""
    if msg_type in _CHECKS:
        return _CHECKS[msg_type]
    tname = _type_name(msg_type)
    fields = [(attrgetter(label), bound, 'elements' if kind == 'sequence' else 'characters',
               label) for _, kind, bound, label in _field_checks(msg_type)]

    def check(msg: Any) -> str | None:
        for get, bound, unit, label in fields:
            n = len(get(msg))
            if n > bound:
                return f'{label} has {n} {unit}, above the bound {bound} of {tname}'
        return None
    _CHECKS[msg_type] = check if fields else None
    return _CHECKS[msg_type]


def input_bound_reason(msg: Any, msg_type) -> str | None:
    """Reason to refuse a deserialized input that exceeds a bound (:func:`bound_check`),
    else None."""
    check = bound_check(msg_type)
    return check(msg) if check is not None else None


def byte_bound(msg_type) -> int:
    """Largest serialized size of ``msg_type`` a subscription takes (bytes)."""
    return MESSAGE_BYTES.get(_type_name(msg_type), MAX_MESSAGE_BYTES)


class _NotingPublisher(Publisher):
    """A publisher that keeps the stamp of the newest message it sent (the node's lockstep
    progress report); set up by :meth:`GncNode.create_publisher`."""

    def publish(self, msg) -> None:
        super().publish(msg)
        self.note_sent(msg)

    def note_sent(self, msg) -> None:
        """Record ``msg`` as sent (also called for an intra-process delivery)."""
        sent, topic, read = self._gnc_note
        sent[topic] = header_stamp_ns(msg) if isinstance(msg, bytes) else read(msg)


class _KeepingPublisher(_NotingPublisher):
    """A :class:`_NotingPublisher` that also keeps the newest message it published (for a
    node with ``KEEP_NEWEST``: the simulator sends a lost best-effort one again)."""

    newest = None

    def publish(self, msg) -> None:
        super().publish(msg)
        self.newest = msg


# --------------------------------------------------------------------------- time
def sec_to_stamp(t: float) -> Time:
    """Seconds to a ROS stamp (non-negative)."""
    ns = int(round(max(t, 0.0) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --------------------------------------------------------------------------- frames
def quat_msg(phi: float, theta: float, psi: float) -> Quaternion:
    """Quaternion message of zyx Euler angles (Fossen (2.18))."""
    x, y, z, w = quat_xyzw(phi, theta, psi)
    return Quaternion(x=x, y=y, z=z, w=w)


# --------------------------------------------------------------------------- conversions
def make_odom(eta: np.ndarray, nu: np.ndarray, stamp: Time,
              pose_cov: np.ndarray | None = None, twist_cov: np.ndarray | None = None,
              frame_id: str = MAP_NED, child_frame_id: str = BASE_FRD,
              phi: float = 0.0, theta: float = 0.0) -> Odometry:
    """Odometry of ``base_link_frd`` in ``map_ned`` with body twist nu = (u, v, r)."""
    m = Odometry()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.child_frame_id = child_frame_id
    m.pose.pose.position.x = float(eta[0])
    m.pose.pose.position.y = float(eta[1])
    m.pose.pose.orientation = quat_msg(phi, theta, float(eta[2]))
    m.twist.twist.linear.x = float(nu[0])
    m.twist.twist.linear.y = float(nu[1])
    m.twist.twist.angular.z = float(nu[2])
    m.pose.covariance = covariance6(pose_cov)
    m.twist.covariance = covariance6(twist_cov)
    return m


def make_pose(eta: np.ndarray, stamp: Time, frame_id: str = MAP_NED) -> PoseStamped:
    """PoseStamped of a 3-DOF eta (also used for the WF motion eta_w)."""
    m = PoseStamped()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.pose.position.x = float(eta[0])
    m.pose.position.y = float(eta[1])
    m.pose.orientation = quat_msg(0.0, 0.0, float(eta[2]))
    return m


def make_path(route, frame_id: str = MAP_NED) -> Path:
    """nav_msgs/Path of a route of (North, East) waypoints (m, unstamped, heading 0)."""
    msg = Path()
    msg.header.frame_id = frame_id
    for north, east in route:
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.pose.position.x, ps.pose.position.y = float(north), float(east)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def make_wrench(tau: np.ndarray, stamp: Time, frame_id: str = BASE_FRD) -> WrenchStamped:
    """WrenchStamped of a 3-DOF [X, Y, N] or 6-DOF tau."""
    tau = np.asarray(tau, dtype=float)
    if tau.shape == (3,):
        tau = np.array([tau[0], tau[1], 0.0, 0.0, 0.0, tau[2]])
    m = WrenchStamped()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
     m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z) = (float(v) for v in tau)
    return m


def loop_views(*names: str):
    """Class decorator: read-only properties ``node.<name>`` -> ``node.loop.<name>`` (the
    loop's state, for tests and tools that inspect a running node)."""
    def decorate(cls):
        for name in names:
            setattr(cls, name, property(lambda self, n=name: getattr(self.loop, n),
                                        doc=f'``loop.{name}`` (read-only)'))
        return cls
    return decorate


# --------------------------------------------------------------------------- base node
Validator = Callable[[Any], 'str | None']

#: ``datum_lat``/``datum_lon`` (:meth:`GncNode.declare_datum`)
# datum_lat_deg, datum_lon_deg (deg) and the deprecated radian datum_lat, datum_lon
from marine_gnc.loops.datum import DATUM_SPECS, datum_followers, resolve_datum  # noqa: E402


def _kind(default: Any) -> str:
    if isinstance(default, bool):
        return 'a bool (true/false)'
    if isinstance(default, int):
        return 'an integer'
    if isinstance(default, float):
        return 'a float'
    if isinstance(default, str):
        return 'a string'
    if isinstance(default, (list, tuple)):
        inner = _kind(default[0]).split(' ', 1)[-1] if default else 'value'
        return f'a list of {inner.split(" (")[0]}s'
    return 'any value'


def allowed_text(default: Any, lo: float | None = None, hi: float | None = None,
                 choices: tuple | list | None = None) -> str:
    """What a parameter accepts, for a one-line refusal: the choices, the range or the
    type."""
    if choices:
        return f'one of {list(choices)}'
    if lo is not None or hi is not None:
        return (f'{_kind(default)} in [{"-inf" if lo is None else lo}, '
                f'{"inf" if hi is None else hi}]')
    return _kind(default)


def refusal_text(value: Any, exc: Exception, allowed: str, name: str = '') -> str:
    """One line for a start-up value rclpy refused: the value, why (rclpy's reason without
    its boilerplate) and what is allowed."""
    import re
    text = ' '.join(str(exc).split())
    why = text.split('Reason: ', 1)[-1] if 'Reason: ' in text else text
    if name:
        why = why.removesuffix(f': {name}').removeprefix(f'{name}: ')
    typed = re.search(r"of type '(\w+)', expecting type '(\w+)'", why)
    if typed:
        why = f'of type {typed.group(1)}, expecting {typed.group(2)}'
    elif 'must be one of' in why:
        why = 'not one of the allowed values'
    elif 'out of range' in why:
        why = 'out of range'
    shown = repr(value) if value is not None else 'the value given'
    return f'{shown} refused ({why}); allowed: {allowed}'


def _shell_specs() -> tuple:
    from marine_gnc.params import ParamSpec
    return (
        ParamSpec('future_stamp_tolerance', FUTURE_STAMP_TOLERANCE,
                  'a stamped input (sensor, estimate, tau, command) more than this far ahead '
                  "of the node's clock is refused as a future stamp (s)", 's', lo=0.0,
                  hi=1e6),
        ParamSpec('clock_mismatch_lag', CLOCK_MISMATCH,
                  "an input stamped more than this far behind the node's clock: ERROR "
                  "'clock mismatch' on /diagnostics (sim time against wall time; s, 0: not "
                  'checked)', 's', lo=0.0, hi=1e12),
        ParamSpec('max_input_rate', MAX_INPUT_RATE,
                  'a sensor input (gnss/fix, imu/data) stamped closer than 1 / this after the '
                  'last one taken is dropped unread, counted (Hz, 0: no bound)', 'Hz', lo=0.0,
                  hi=1e6))


#: the parameters every GncNode declares (listed in every node's ``--help``)
SHELL_SPECS = _shell_specs()


def closest_name(name: str, names) -> str | None:
    """The declared name closest to ``name`` (a typo), or None."""
    import difflib
    best = difflib.get_close_matches(name, list(names), n=1, cutoff=0.0)
    return best[0] if best else None


def override_names(argv: list[str], node_name: str) -> list[tuple[str, str]]:
    """(name, where) of every parameter a single-node command line sets for ``node_name``:
    its ``-p`` names and the names of the params files' sections that name this node
    (``node``, ``/node``, ``/**/node``; the ``/**`` sections are shared with every node and
    not checked)."""
    import yaml
    out = [(n, '-p') for n in ros_overrides(argv)]
    for a, b in zip(argv, argv[1:]):
        if a != '--params-file':
            continue
        try:
            with open(b) as f:
                doc = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue
        for key, sec in (doc or {}).items() if isinstance(doc, dict) else ():
            if str(key).strip('/').split('/')[-1] != node_name or str(key) == '/**':
                continue
            params = (sec or {}).get('ros__parameters') if isinstance(sec, dict) else None
            out += [(str(n), b) for n in (params or {})]
    return out


def check_overrides(node: Node, argv: list[str]) -> None:
    """Refuse (ConfigError: one line, exit 2) an override for a name the node does not
    declare, naming the closest declared one."""
    declared = set(node._parameters)
    for name, where in override_names(argv, node.get_name()):
        if name not in declared:
            near = closest_name(name, declared - {'start_type_description_service'})
            raise ConfigError('<parameters>', name, f'{node.get_name()} declares no parameter '
                              f'{name!r} (given in {where})' + (
                                  f'; did you mean {near!r}?' if near else ''))


class GncNode(Node):
    """Base class of every marine_gnc node.

    Gives declared parameters with descriptions, ranges and validation (an invalid value
    is refused with a reason, on ``ros2 param set`` too), throttled refusal logging with
    counters, out-of-order stamp checks and ``/diagnostics`` at 1 Hz on the node's clock.

    Subclasses override :meth:`validate_parameters` (may refuse a change, e.g. a design that
    fails) and :meth:`apply_parameters` (act on an accepted change), and
    :meth:`diagnostic_status`.

    Every subscription is bounded (:meth:`create_subscription`): an input larger than
    :data:`MAX_MESSAGE_BYTES` (per type :data:`MESSAGE_BYTES`) is refused before it is
    deserialized, one with a sequence or string longer than its bound
    (:data:`SEQUENCE_BOUNDS`, :data:`MAX_SEQUENCE`, :data:`MAX_STRING`) before its callback
    runs: counted under ``refused <topic>`` with the reason logged, and the node goes on.
    Every node answers the simulator's lockstep queries (:data:`LOCKSTEP_QUERY`) with the
    stamps of the newest messages it received and sent (:mod:`marine_gnc.loops.lockstep`).
    """

    #: answer the simulator's lockstep queries (the simulator itself does not)
    LOCKSTEP_REPORTS = True
    #: stamped publishers keep their newest message (``pub.newest``; the simulator's)
    KEEP_NEWEST = False

    def __init__(self, node_name: str, **kwargs: Any):
        # before Node.__init__: it creates a publisher (parameter events) and, with sim
        # time, the /clock subscription through the overrides below
        self._recv: dict[str, int] = {}     # stamped topic -> newest stamp received (ns)
        self._sent: dict[str, int] = {}     # stamped topic -> newest stamp sent (ns)
        self._stamped_subs: list = []
        self._stamped_pubs: list = []
        self._clock_topics: list[str] = []  # the time source's /clock subscription (sim time)
        self.refused: Counter = Counter()   # topic -> inputs refused (also /clock's)
        # side inputs (SIDE_TOPICS): [budget left, held (topic -> (bytes, serve)), path subs]
        self._side: list = [SIDE_INPUT_BUDGET, {}, 0]
        self.held: Counter = Counter()      # topic -> side messages held past the budget
        super().__init__(node_name, **kwargs)
        _BUILDING[0] = self.get_fully_qualified_name()  # a refusal below names its file
        self._validators: dict[str, Validator] = {}
        #: list parameters by name: their declared type (an empty list of any type is taken)
        self._list_types: dict[str, Parameter.Type] = {}
        self._datum = False
        self._ready = False
        # every stamped input against the node's clock (future stamps, clock mismatch)
        self._clock_check = ClockCheck(self.declare_spec(SHELL_SPECS[0]))
        self._clock_check.lag_bound = self.declare_spec(SHELL_SPECS[1])
        self._max_rate = [self.declare_spec(SHELL_SPECS[2])]   # read by the sensor inputs
        self._stamps = self._guard()    # the loops' stamp rule, for inputs the shell checks
        self._refusal_note: dict[str, str] = {}     # topic -> the latest refusal reason
        self._dropped: Counter = Counter()  # topic -> dropped before deserialization
        self._previous_cells: list[list] = []   # the last bytes of each cheap-drop input
        self._refused_reported: Counter = Counter()  # refusals up to the last diagnostics
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        # A backwards jump of the clock (a restarted simulator, a looping bag): the loop's
        # time line restarts (Loop.time_jump) instead of refusing every newer-but-smaller stamp.
        self._time_jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=False),
            post_callback=self._on_time_jump)
        self.time_jumps = 0
        self._last_jump = -math.inf         # wall time of the last backwards jump
        self._shared_clock_told = False     # the WARN of two publishers on the clock
        if self.LOCKSTEP_REPORTS:
            self._report_pub = self.create_publisher(DiagnosticStatus, LOCKSTEP_REPORT,
                                                     LOCKSTEP_REPORT_QOS)
            self.create_subscription(UInt64, LOCKSTEP_QUERY, self._on_lockstep_query,
                                     LOCKSTEP_QUERY_QOS)

    # ----- bounded, tracked inputs and outputs
    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """As rclpy's; a publisher of a stamped type also keeps the stamp of the newest
        message it sent (the lockstep progress report)."""
        read = _stamp_reader(msg_type) if topic != DIAGNOSTICS else None
        if read is None or kwargs.get('publisher_class', Publisher) is not Publisher:
            return super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        kwargs['publisher_class'] = _KeepingPublisher if self.KEEP_NEWEST else _NotingPublisher
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        self._sent.setdefault(pub.topic_name, NO_STAMP)
        pub._gnc_note = (self._sent, pub.topic_name, read)
        self._stamped_pubs.append(pub)
        return pub

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, raw=False,
                            **kwargs):
        """As rclpy's, bounded (see the class docstring) and tracked (the stamp of the
        newest message received goes into the lockstep report).

        The subscription takes the serialized message and deserializes it only below the
        byte bound (a 10 MB message costs a length check, not seconds of Python objects);
        ``raw=True`` (the recorder) hands the bytes on unbounded. ``sub.typed_callback``
        takes a message object (the intra-process delivery of ``stack``).
        """
        read = _stamp_reader(msg_type)
        recv = self._recv
        cell = ['']            # the resolved topic name, known once the subscription is
        gate = None if (read is None or topic in FUTURE_EXEMPT or raw) else self._future_gate

        if raw:
            if read is None:
                return super().create_subscription(msg_type, topic, callback, qos_profile,
                                                   raw=True, **kwargs)

            def on_raw(data: bytes) -> None:
                recv[cell[0]] = header_stamp_ns(data)
                callback(data)
            sub = super().create_subscription(msg_type, topic, on_raw, qos_profile, raw=True,
                                              **kwargs)
            return self._track(sub, cell)
        limit = byte_bound(msg_type)
        bounded = bound_check(msg_type)
        refuse = self.refuse    # an input over its bound: counted and logged as any refusal
        cheap = read is not None and topic in CHEAP_DROP_TOPICS
        previous = [b'', 0]     # the last bytes taken, their stamp (ns)
        # (/clock is subscribed by rclpy's time source inside Node.__init__, before the
        # shell's parameters exist; it is not a sensor input)
        max_rate = self._max_rate if cheap else None
        if cheap:
            self._previous_cells.append(previous)
        drop = self._drop
        side_state = self._side
        side = topic in SIDE_TOPICS
        path = read is not None and not side and topic != CLOCK
        if path:
            side_state[2] += 1

        def checked(msg) -> None:
            reason = bounded(msg)
            if reason:
                return refuse(topic, reason)
            callback(msg)
        deliver = callback if bounded is None else checked
        if read is None:
            on_msg = deliver
        elif gate is None:
            def on_msg(msg) -> None:
                recv[cell[0]] = read(msg)
                deliver(msg)
        else:
            def on_msg(msg) -> None:
                t_ns = read(msg)
                reason = gate(topic, t_ns)
                if reason:
                    return refuse(topic, reason)
                recv[cell[0]] = t_ns
                deliver(msg)

        def on_bytes(data: bytes) -> None:
            if len(data) > limit:
                if read is not None and len(data) >= 12:
                    recv[cell[0]] = header_stamp_ns(data)
                return refuse(topic, f'{len(data)} bytes, above the bound {limit} bytes of '
                              f'{_type_name(msg_type)}')
            if cheap:
                if data == previous[0]:
                    return drop(topic, 'a repeat of the previous message')
                t_ns = header_stamp_ns(data) if len(data) >= 12 else 0
                if t_ns == 0:
                    return drop(topic, 'zero stamp')
                reason = rate_reason(t_ns, previous[1], max_rate[0])
                if reason:
                    return drop(topic, reason)
                previous[0], previous[1] = data, t_ns
            on_msg(deserialize_message(data, msg_type))
        if side:
            def serve(data: bytes) -> None:
                if side_state[0] > 0 or not side_state[2]:
                    side_state[0] -= 1
                    return on_bytes(data)
                if read is not None and len(data) >= 12:
                    recv[cell[0]] = header_stamp_ns(data)   # taken: the lockstep's count
                self._hold(topic, data, on_bytes)
        elif path:
            def serve(data: bytes) -> None:
                if side_state[1]:
                    self._serve_held()
                side_state[0] = SIDE_INPUT_BUDGET
                on_bytes(data)
        else:
            serve = on_bytes

        sub = super().create_subscription(msg_type, topic, serve, qos_profile, raw=True,
                                          **kwargs)
        sub.typed_callback = on_msg
        return self._track(sub, cell) if read is not None else sub

    def _hold(self, topic: str, data: bytes, serve: Callable[[bytes], None]) -> None:
        """Hold a side message past the budget (:data:`SIDE_TOPICS`) for the next path
        message; a newer one on the same topic replaces it (dropped, counted)."""
        held = self._side[1]
        if topic in held:
            del held[topic]         # re-inserted below: the arrival order of what is held
            self._drop(topic, f'superseded: more than {SIDE_INPUT_BUDGET} side messages '
                       'between two path messages')
        held[topic] = (data, serve)
        self.held[topic] += 1

    def _serve_held(self) -> None:
        """Serve the held side messages (arrival order), before the path message that
        follows them."""
        held = self._side[1]
        while held:
            topic = next(iter(held))
            data, serve = held.pop(topic)
            serve(data)

    def _drop(self, topic: str, reason: str) -> None:
        """A message dropped before deserialization: counted as a refusal, logged at the
        first and every :data:`DROP_LOG_EVERY` th (events, not a wall-clock window)."""
        self.refused[topic] += 1
        self._dropped[topic] += 1
        self._refusal_note[topic] = reason
        n = self._dropped[topic]
        if n == 1 or n % DROP_LOG_EVERY == 0:
            self.get_logger().warning(f'dropped message on {topic}: {reason} ({n} dropped)')

    def stamp_clock(self) -> float:
        """The clock the stamps of inputs are checked against (s): the node's clock; the
        simulator's is its simulated time."""
        return self.now_sec()

    def _guard(self) -> StampGuard:
        """A StampGuard on this node's clock (future stamps, capped reference)."""
        return StampGuard(self.stamp_clock, self._clock_check.tolerance)

    def _future_gate(self, topic: str, t_ns: int) -> str | None:
        """Reason to refuse a stamp (ns) ahead of the node's clock, else None."""
        return self._clock_check.check(topic, t_ns * 1e-9, self.stamp_clock())

    def _wire_guards(self) -> None:
        """Put the node's clock and tolerance into the loop's stamp guards."""
        loop = getattr(self, 'loop', None)
        guards = [self._stamps] + ([v for v in vars(loop).values()
                                    if isinstance(v, StampGuard)] if loop is not None else [])
        for g in guards:
            g.clock = self.stamp_clock
            g.tolerance = self._clock_check.tolerance

    def _track(self, sub, cell: list):
        """Register a stamped subscription in the lockstep report."""
        cell[0] = sub.topic_name
        self._recv.setdefault(sub.topic_name, NO_STAMP)
        self._stamped_subs.append(sub)
        if sub.msg_type is Clock:
            self._clock_topics.append(sub.topic_name)
        return sub

    def _on_lockstep_query(self, msg: UInt64) -> None:
        """Answer a lockstep wave: the newest stamps received and sent, and the publishers
        each stamped subscription has matched."""
        matched: dict[str, int] = {}
        for sub in self._stamped_subs:
            t = sub.topic_name
            matched[t] = max(matched.get(t, 0), sub.get_publisher_count())
        readers: dict[str, int] = {}
        for pub in self._stamped_pubs:
            t = pub.topic_name
            readers[t] = max(readers.get(t, 0), pub.get_subscription_count())
        rep = Report(self.get_fully_qualified_name(), int(msg.data), dict(self._recv),
                     dict(self._sent), matched, readers)
        st = DiagnosticStatus(name=rep.node, hardware_id=str(rep.wave))
        st.values = [KeyValue(key=k, value=v) for k, v in encode_report(rep)]
        self._report_pub.publish(st)

    # ----- parameters
    # ----- the time line
    def _restart_time_line(self, jumped: bool) -> str:
        """Forget every stamp seen (the shell's and the loop's): after a backwards clock jump
        (``Loop.time_jump``: also the loop's own restart) or a ``~/reset``
        (``Loop.clear_time``, after the node's own reset)."""
        now = self.now_sec()
        self._stamps = self._guard()
        self._clock_check.clear()
        for cell in self._previous_cells:   # a repeat of a message of the old time line
            cell[0], cell[1] = b'', 0
        # the lockstep progress report's stamps, in place: the subscriptions' and the
        # publishers' closures hold these dicts
        for stamps in (self._recv, self._sent):
            stamps.update(dict.fromkeys(stamps, NO_STAMP))
        # except the /clock message that moved the clock (a jump runs inside its callback):
        # it is the newest received, the first of the new time line, and the simulator's
        # lockstep waits until every node has it
        for topic in self._clock_topics:
            self._recv[topic] = self.get_clock().now().nanoseconds
        loop = getattr(self, 'loop', None)
        reply = ''
        if jumped and hasattr(loop, 'time_jump'):
            reply = loop.time_jump(now) or ''
        elif hasattr(loop, 'clear_time'):
            loop.clear_time(now)
        if isinstance(getattr(loop, 'log', None), list):
            self.drain(loop)
        return reply

    #: wall seconds within which a second backwards jump of the clock, with several
    #: publishers on the clock topic, means they share it (not a restarted simulator)
    SHARED_CLOCK_WINDOW = 2.0

    def _clock_publishers(self) -> list[str]:
        """The nodes publishing on this node's clock topic (fully qualified names)."""
        return sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                       for topic in self._clock_topics
                       for i in self.get_publishers_info_by_topic(topic)})

    def _on_time_jump(self, jump) -> None:
        back = -jump.delta.nanoseconds * 1e-9
        self.time_jumps += 1
        now = time.monotonic()
        last, self._last_jump = self._last_jump, now
        if now - last < self.SHARED_CLOCK_WINDOW:
            sources = self._clock_publishers()
            if len(sources) > 1:
                # two simulators on one clock: it goes back every period; restarting the
                # time line each time would refuse nothing and log thousands of lines
                if not self._shared_clock_told:
                    self._shared_clock_told = True
                    topic = self._clock_topics[0] if self._clock_topics else CLOCK
                    self.log('warn', f'{topic} has {len(sources)} publishers '
                             f'({", ".join(sources)}): the clock jumps back and forth '
                             'between them; the time line is kept (older stamps are '
                             'refused). Give each vessel its own clock: -r '
                             '/clock:=/<namespace>/clock on each of its nodes')
                return
        reply = self._restart_time_line(jumped=True)
        self.log('warn', f'clock jumped back by {back:.3f} s to {self.now_sec():.3f} s: time '
                 f'line restarted{": " + reply if reply else ""}')

    def create_service(self, srv_type, srv_name, callback, **kwargs):
        """As rclpy's; ``~/reset`` also clears the stamp history after the node's reset."""
        if srv_name == '~/reset':
            inner = callback

            def callback(request, response):
                response = inner(request, response)
                self._restart_time_line(jumped=False)
                return response
        return super().create_service(srv_type, srv_name, callback, **kwargs)

    def declare(self, name: str, default: Any, description: str, *,
                lo: float | None = None, hi: float | None = None,
                choices: tuple | list | None = None, validator: Validator | None = None,
                read_only: bool = False) -> Any:
        """Declare a parameter with a descriptor and a validator; return its value.

        ``lo``/``hi`` become the descriptor's range (``ros2 param describe`` shows it) and
        are checked by rclpy; ``choices`` and ``validator`` are checked here.
        """
        desc = ParameterDescriptor(description=description, read_only=read_only)
        if choices:
            desc.additional_constraints = f'one of: {", ".join(map(str, choices))}'
        if lo is not None or hi is not None:
            lo_v = -sys.float_info.max if lo is None else lo
            hi_v = sys.float_info.max if hi is None else hi
            if isinstance(default, bool):
                pass
            elif isinstance(default, int):
                desc.integer_range = [IntegerRange(from_value=int(max(lo_v, -2**62)),
                                                   to_value=int(min(hi_v, 2**62)), step=1)]
            elif isinstance(default, float):
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(lo_v), to_value=float(hi_v), step=0.0)]

        def check(value: Any) -> str | None:
            if choices is not None and value not in choices:
                return f'must be one of {list(choices)}, got {value!r}'
            if isinstance(value, float) and not math.isfinite(value):
                return f'must be finite, got {value}'
            if isinstance(value, (list, tuple)) and value and \
                    isinstance(value[0], float) and not finite(value):
                return 'must be finite'
            if validator is not None:
                return validator(value)
            return None

        self._validators[name] = check
        allowed = allowed_text(default, lo, hi, choices)
        try:
            value = self.declare_parameter(name, default, desc).value
        except ParameterException as exc:
            given = self._parameter_overrides.get(name)
            raise ConfigError('<parameters>', name, refusal_text(
                given.value if given is not None else None, exc, allowed, name)) from exc
        if isinstance(default, list):
            self._list_types[name] = Parameter(name, value=default).type_
            if value is None:
                # ``-p name:=[]`` and ``name: []`` in a params file come without a type: the
                # empty list of the declared type
                self.set_parameters([Parameter(name, self._list_types[name], [])])
                value = []
        reason = check(value)
        if reason:
            raise ConfigError('<parameters>', name,
                              f'{value!r} refused ({reason}); allowed: {allowed}')
        return value

    def declare_spec(self, spec) -> Any:
        """Declare a :class:`marine_gnc.params.ParamSpec` (descriptor, range, validation as
        :meth:`declare`); return its value."""
        return self.declare(spec.name, spec.default, spec.description, lo=spec.lo,
                            hi=spec.hi, choices=spec.choices, validator=spec.validator,
                            read_only=spec.read_only)

    def declare_specs(self, specs) -> dict:
        """Declare every spec of ``specs``; {name: value}."""
        return {s.name: self.declare_spec(s) for s in specs}

    def values(self, names) -> dict:
        """{name: current value} of declared parameters."""
        return {n: self.p(n) for n in names}

    def p(self, name: str) -> Any:
        """Current value of a declared parameter."""
        return self.get_parameter(name).value

    def ready(self) -> None:
        """Call at the end of the subclass constructor: live changes are then validated;
        the loop's stamp guards get the node's clock (:meth:`stamp_clock`)."""
        self._wire_guards()
        self._ready = True

    def validate_parameters(self, changes: dict[str, Any]) -> str | None:
        """Hook: refuse a set of changes by returning a reason (subclasses)."""
        return None

    def apply_parameters(self, changes: dict[str, Any]) -> None:
        """Hook: act on an accepted set of changes (subclasses)."""

    def _pre_set_parameters(self, params: list) -> list:
        """Before rclpy checks types: an empty list (``ros2 param set NODE NAME "[]"`` sends
        an empty *bool* array) becomes the empty list of the parameter's declared type; a
        change of the datum in one unit also sets the other (``datum_followers``)."""
        out = []
        for prm in params:
            t = self._list_types.get(prm.name)
            v = prm.value
            if t is not None and (prm.type_ == Parameter.Type.NOT_SET or (
                    v is not None and not isinstance(v, (str, bytes)) and
                    hasattr(v, '__len__') and len(v) == 0)):
                prm = Parameter(prm.name, t, [])
            out.append(prm)
        if self._datum:
            given = {p.name: p.value for p in out if p.name.startswith('datum_')}
            if given:
                out += [Parameter(k, value=float(v))
                        for k, v in datum_followers(given).items() if k not in given]
        return out

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for prm in params:
            if prm.name == 'use_sim_time' and self._ready and \
                    prm.value != self.get_parameter('use_sim_time').value:
                # the loop's time line, its stamps and watchdogs are on the clock it started
                # with: switching sim/wall time under a running loop makes every input wrong
                return SetParametersResult(successful=False, reason=(
                    'use_sim_time is read-only after start (the loop runs on its clock): '
                    'restart the node with the other value'))
            check = self._validators.get(prm.name)
            if check is not None:
                reason = check(prm.value)
                if reason:
                    return SetParametersResult(successful=False, reason=f'{prm.name}: {reason}')
            changes[prm.name] = prm.value
        if self._ready:
            try:
                reason = self.validate_parameters(changes)
            except (ValueError, ConfigError, np.linalg.LinAlgError) as exc:
                reason = str(exc)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params) -> None:
        for prm in params:
            if prm.name == 'future_stamp_tolerance' and hasattr(self, '_clock_check'):
                self._clock_check.tolerance = float(prm.value)
                self._wire_guards()
            elif prm.name == 'clock_mismatch_lag' and hasattr(self, '_clock_check'):
                self._clock_check.lag_bound = float(prm.value)
            elif prm.name == 'max_input_rate' and hasattr(self, '_max_rate'):
                self._max_rate[0] = float(prm.value)
        if self._ready:
            self.apply_parameters({prm.name: prm.value for prm in params})

    # ----- input checks
    def refuse(self, topic: str, reason: str) -> None:
        """Count and log (throttled) a refused message; the node keeps its last good state."""
        self.refused[topic] += 1
        self._refusal_note[topic] = reason
        self.get_logger().warning(f'refused message on {topic}: {reason}',
                                  throttle_duration_sec=5.0)

    def refused_input(self, exc: Refused) -> None:
        """Log (throttled) an input a loop refused; the loop has counted it."""
        self._refusal_note[exc.topic] = exc.reason
        self.get_logger().warning(f'refused message on {exc.topic}: {exc.reason}',
                                  throttle_duration_sec=5.0)

    def log(self, level: str, text: str, throttle: float = 0.0) -> None:
        """Log one line a loop returned, at its level (``debug``, ``info``, ``warn`` or
        ``warning``, ``error``; ``refused``: a refusal, throttled as :meth:`refuse`);
        ``throttle`` > 0 throttles a warning or an error (10 s); ``note``: an info line an
        input can repeat at its rate (a setpoint), throttled (5 s).

        One call site per severity: rclpy refuses a call site whose severity changes.
        """
        lg = self.get_logger()
        if level == 'refused':
            lg.warning(text, throttle_duration_sec=5.0)
        elif level == 'error':
            if throttle > 0.0:
                lg.error(text, throttle_duration_sec=10.0)
            else:
                lg.error(text)
        elif level in ('warn', 'warning'):
            if throttle > 0.0:
                lg.warning(text, throttle_duration_sec=10.0)
            else:
                lg.warning(text)
        elif level == 'debug':
            lg.debug(text)
        elif level == 'note':       # an info line an input may repeat at its rate
            lg.info(text, throttle_duration_sec=5.0)
        else:
            lg.info(text)

    def drain(self, loop) -> None:
        """Log and clear the lines a loop queued in ``loop.log`` ((level, text) pairs)."""
        while loop.log:
            self.log(*loop.log.pop(0))

    def declare_datum(self) -> None:
        """``datum_lat_deg``/``datum_lon_deg``: the origin of ``map_ned`` in degrees, as
        NavSatFix gives positions (simulator and observers must share it); ``datum_lat``/
        ``datum_lon`` are their deprecated radian copies: set either, the other follows
        (:func:`marine_gnc.loops.datum.resolve_datum`)."""
        given = self.declare_specs(DATUM_SPECS)
        try:
            fixed = resolve_datum(given)
        except ValueError as exc:
            raise ConfigError('<parameters>', 'datum_lat_deg', str(exc)) from exc
        changed = [Parameter(k, value=v) for k, v in fixed.items() if v != given[k]]
        if changed:
            self.get_logger().warning('datum_lat/datum_lon (rad) are deprecated: use '
                                      'datum_lat_deg/datum_lon_deg (deg)')
            self.set_parameters(changed)
        self._datum = True

    def merged(self, keys, changes: dict) -> dict:
        """Current values of ``keys`` with the pending ``changes`` applied (for validating a
        design that several parameters make up)."""
        out = {k: self.p(k) for k in keys}
        out.update({k: changes[k] for k in keys if k in changes})
        return out

    def check_stamp(self, topic: str, stamp: Time, allow_equal: bool = False) -> str | None:
        """Reason to refuse a stamp that is zero or not newer than the last accepted one."""
        return self._stamps.check(topic, stamp_to_sec(stamp), allow_equal)

    def admit(self, topic: str, msg: Any, convert: Callable[[Any], Any],
              allow_equal: bool = False) -> Any:
        """Convert a stamped input and check its stamp; refuse it (counted) on failure.

        Returns ``convert(msg)``, or None when the message was refused (``convert`` raises
        ValueError for bad content and must not itself return None).
        """
        try:
            value = convert(msg)
        except ValueError as exc:
            self.refuse(topic, str(exc))
            return None
        reason = self.check_stamp(topic, msg.header.stamp, allow_equal)
        if reason:
            self.refuse(topic, reason)
            return None
        self.accept_stamp(topic, msg.header.stamp)
        return value

    def accept_stamp(self, topic: str, stamp: Time) -> None:
        """Record the stamp of an accepted message."""
        self._stamps.accept(topic, stamp_to_sec(stamp))

    def now_sec(self) -> float:
        """Node clock in seconds (sim time when use_sim_time is true)."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ----- diagnostics
    def diagnostic_status(self) -> tuple[int, str, dict[str, Any]]:
        """Hook: (level, message, values) for ``/diagnostics`` (subclasses extend)."""
        return DiagnosticStatus.OK, 'ok', {}

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray with this node's status and refusal counters."""
        level, message, values = self.diagnostic_status()
        level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
        # refusals are named as refusals (not as a missing input), and a clock that
        # disagrees with the inputs' time line is an ERROR
        recent = {t: n - self._refused_reported.get(t, 0) for t, n in self.refused.items()
                  if n > self._refused_reported.get(t, 0)}
        self._refused_reported = Counter(self.refused)
        if recent:
            message += '; refusing ' + ', '.join(
                f'{t} ({n} since the last report' + (
                    f': {self._refusal_note[t]}' if t in self._refusal_note else '') + ')'
                for t, n in sorted(recent.items()))
        mismatch = self._clock_check.report()
        if mismatch:
            level = max(level, 2)
            message = f'{message}; {mismatch}'
        values = dict(values)
        for topic, n in sorted(self._clock_check.future.items()):
            values[f'future stamps {topic}'] = n
        for topic, n in sorted(self._dropped.items()):
            values[f'dropped {topic}'] = n
        for topic, n in sorted(self.held.items()):
            values[f'held {topic}'] = n
        st = DiagnosticStatus()
        st.level = level if isinstance(level, bytes) else bytes([int(level)])
        st.name = self.get_fully_qualified_name()
        st.hardware_id = 'marine_gnc'
        st.message = message
        vals = dict(values)
        for topic, n in sorted(self.refused.items()):
            vals[f'refused {topic}'] = n
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)


def diag_level(status: DiagnosticStatus) -> int:
    """Level of a DiagnosticStatus as an int (the field is a byte in Python)."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def shutdown_quietly() -> None:
    """rclpy.try_shutdown(), tolerating a context that is already shut down."""
    try:
        rclpy.try_shutdown()
    except RuntimeError:
        if rclpy.ok():
            raise


#: Set by SIGINT/SIGTERM in a process started through :func:`init_process`.
STOP = threading.Event()
#: The command line of :func:`init_process` and the node being built last (its fully
#: qualified name): a refused start-up parameter names the file that gave it
#: (:func:`with_source`).
_ARGS: list[str] = []
_BUILDING = ['']


def _request_stop(signum, frame) -> None:
    STOP.set()


def init_process(args: list[str] | None = None) -> None:
    """rclpy.init for a node executable, with SIGINT/SIGTERM only *requesting* a stop.

    rclpy's own handler shuts the context down from the signal, under whatever callback is
    running (a publish then raises, a take fails); the process may then exit 1. Here the
    signal only sets :data:`STOP`; the main thread leaves its loop, destroys the node and
    shuts rclpy down itself, in that order. (Until here, a signal ended the process at once:
    :mod:`marine_gnc.nodes.entry`, installed before the imports.)

    Raises
    ------
    ConfigError
        rcl refused the command line (a ``--params-file`` that cannot be read or parsed,
        a malformed ``-p``): one line naming the argument.
    """
    # rcl logs its own line ("Failed to parse global arguments") before it raises; the
    # ConfigError below says it all on one line, so rcl's stderr is held back meanwhile
    import tempfile
    with tempfile.TemporaryFile() as held:
        fd = os.dup(2)
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            error = None
        except RuntimeError as exc:     # rclpy's RCLError
            error = exc
        finally:
            os.dup2(fd, 2)
            os.close(fd)
        if error is None:
            held.seek(0)
            text = held.read()
            if text:                    # anything else rcl said goes out as it was
                os.write(2, text)
    if error is not None:
        raise ConfigError('<command line>', *rcl_argument_error(str(error))) from None
    _ARGS[:] = list(sys.argv if args is None else args)
    STOP.clear()
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)


def rcl_argument_error(text: str) -> tuple[str, str]:
    """(argument, reason) of rcl's refusal of a command line, without its source
    locations (``, at /project/src/...``)."""
    import re
    text = ' '.join(text.split())
    m = re.search(r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*)", text)
    if m:
        reason = re.sub(r',? at [^ ,]+:\d+', '', m.group(2)).strip()
        return '--params-file', f'{m.group(1)}: {reason} (allowed: a readable YAML file ' \
                                f'with <node>: {{ros__parameters: {{name: value}}}} sections)'
    reason = re.sub(r',? at [^ ,]+:\d+', '', text.split('failed to initialize rcl: ')[-1])
    return '--ros-args', reason.strip()


def with_source(exc: ConfigError) -> ConfigError:
    """A node's refusal of a start-up parameter (``<parameters>``) with the file (or
    ``-p``) of the command line that gave the value in its place
    (:func:`marine_gnc.params.parameter_source`); ``exc`` itself when that is not known."""
    if exc.file != '<parameters>' or not _BUILDING[0]:
        return exc
    from marine_gnc.params import parameter_source
    source = parameter_source(_ARGS, _BUILDING[0], exc.key)
    return ConfigError(source, exc.key, exc.reason) if source else exc


def exit_now(code: int) -> None:
    """End the process with ``code`` after a clean shutdown (node destroyed, rclpy shut
    down), without the interpreter's finalization: tearing down numpy, scipy and the DDS
    libraries took 0.3-0.5 s more, and a simulator must end within 1 s of SIGINT."""
    import logging
    logging.shutdown()
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def running(context=None) -> bool:
    """True until a stop is requested or the context is shut down."""
    return not STOP.is_set() and rclpy.ok(context=context)


def make_executor(context=None):
    """The executor of a node process: rclpy's C++ ``EventsExecutor`` where it exists.

    The Python ``SingleThreadedExecutor`` rebuilds its wait set on every wake-up (about
    0.6 ms per message here, most of a lockstep period); the events executor dispatches from
    C++. ``MARINE_GNC_EXECUTOR=single`` selects the Python executor.
    """
    if os.environ.get('MARINE_GNC_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:
            pass
    return SingleThreadedExecutor(context=context)


def build_node(node_factory: Callable[[], Node]) -> Node:
    """``node_factory()``, a parameter rclpy refuses at start-up (a value out of its
    range, of the wrong type, refused by a validator) raised as a :class:`ConfigError`,
    so that the executable prints one line naming it and exits 2 instead of a traceback."""
    try:
        return node_factory()
    except ParameterException as exc:
        # rclpy's text is '<what>: <parameter name(s)>'
        text, _, name = ' '.join(str(exc).split()).rpartition(': ')
        raise ConfigError('<parameters>', name, text or name) from exc


def ros_overrides(argv: list[str]) -> dict[str, Any]:
    """The ``-p name:=value`` pairs of a command line (values as YAML), for ``--help``."""
    import yaml
    out: dict[str, Any] = {}
    for a, b in zip(argv, argv[1:]):
        if a in ('-p', '--param') and ':=' in b:
            name, _, text = b.partition(':=')
            try:
                out[name] = yaml.safe_load(text)
            except yaml.YAMLError:
                out[name] = text
    return out


def wants_help(argv: list[str] | None) -> bool:
    """True when the command line (ROS arguments removed) asks for ``-h``/``--help``."""
    argv = list(sys.argv if argv is None else argv)
    try:
        rest = rclpy.utilities.remove_ros_args(argv)[1:]
    except RuntimeError:        # rcl refuses the ROS arguments: init_process says why
        rest = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    return any(a in ('-h', '--help') for a in rest)


def help_text(prog: str, doc: str, specs: list | tuple, note: str = '') -> str:
    """``--help`` of a node executable: what it does (the module docstring's first
    paragraph) and its parameters from their ParamSpecs (default, unit, range, meaning)."""
    from marine_gnc.params import format_value
    summary = ' '.join((doc or '').strip().split('\n\n')[0].split())
    lines = [summary, '',
             f'usage: ros2 run marine_gnc {prog} [--ros-args [-p NAME:=VALUE ...] '
             f'[--params-file FILE]]', '',
             f'parameters{f" ({note})" if note else ""}:']
    width = max([len(s.name) for s in specs] + [4])
    for s in specs:
        rng = allowed_text(s.default, s.lo, s.hi, s.choices)
        unit = f' {s.unit}' if s.unit else ''
        ro = ', read-only' if s.read_only else ''
        value = format_value(s.default).strip('`')
        lines.append(f'  {s.name:<{width}}  {value}{unit}  ({rng}{ro})')
        lines.append(f'  {"":<{width}}  {s.description}')
    lines += ['', 'A value refused at start-up ends the node with one line naming it '
              '(exit code 2).']
    return '\n'.join(lines)


def spin_plainly(nodes: list, executor) -> None:
    """Add ``nodes`` to ``executor`` and spin it until a stop is requested."""
    for node in nodes:
        executor.add_node(node)
    # spin_once with a timeout: the Python signal handler runs between calls
    while running():
        executor.spin_once(timeout_sec=0.1)


def serve(node_factories: list, args: list[str] | None = None,
          spin: Callable[[list, Any], None] = spin_plainly,
          executor_factory: Callable[[], Any] = make_executor) -> int:
    """Init rclpy, build the nodes, ``spin(nodes, executor)`` until SIGINT/SIGTERM and shut
    down cleanly (executor, nodes in reverse order, rclpy); return the exit code.

    A configuration error (bad YAML, bad parameter, a params file that cannot be read) is
    printed on one line with file and key and gives exit code 2.
    """
    nodes: list = []
    executor = None
    code = 0
    try:
        init_process(args)
        for factory in node_factories:
            if STOP.is_set():       # SIGINT/SIGTERM while the nodes are built: no more
                break
            nodes.append(build_node(factory))
        if not STOP.is_set():
            if len(nodes) == 1:     # one node per process: every override is its own
                check_overrides(nodes[0], list(sys.argv if args is None else args))
            executor = executor_factory()
            spin(nodes, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f'configuration error: {with_source(exc)}', file=sys.stderr)
        code = 2
    finally:
        STOP.set()      # a node's own thread (a playback) ends too
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        for node in reversed(nodes):
            node.destroy_node()
        shutdown_quietly()
    # a node that stopped on an error of its own (a full disk, a damaged bag) sets exit_code
    return code or max((getattr(n, 'exit_code', 0) or 0 for n in nodes), default=0)


def fixed_parameters(specs) -> Callable[[dict], tuple[list, str]]:
    """The ``parameters`` function of a node whose specs do not depend on its ``-p`` values
    (for :func:`run`'s ``--help`` and ``stack.node_parameters``)."""
    return lambda over: (list(specs), '')


def run(node_factory: Callable[[], Node], args: list[str] | None = None,
        parameters: Callable[[dict], tuple[list, str]] | None = None,
        doc: str = '', prog: str = '',
        spin: Callable[[list, Any], None] = spin_plainly) -> int:
    """Run one node until SIGINT/SIGTERM (:func:`serve`); return the exit code.

    ``--help`` prints ``doc``'s summary and the parameters ``parameters(overrides)`` gives
    ((specs, note); overrides: the ``-p`` values, e.g. the vessel) and exits 0 without
    starting a node.
    """
    argv = list(sys.argv if args is None else args)
    if wants_help(argv):
        try:
            specs, note = parameters(ros_overrides(argv)) if parameters else ([], '')
        except ValueError as exc:
            print(f'configuration error: {exc}', file=sys.stderr)
            return 2
        names = {s.name for s in specs}
        specs = list(specs) + [s for s in SHELL_SPECS if s.name not in names]
        print(help_text(prog or os.path.basename(argv[0]).removesuffix('.py'), doc, specs,
                        note))
        return 0
    return serve([node_factory], args, spin)
