"""The ROS shell shared by every node: topic names, QoS, frames, message conversion, base node.

This is the one adapter between ROS messages and the core's numpy vectors. Inside the stack
everything is Fossen's NED/FRD (``map_ned``, ``base_link_frd``); at the driver boundary a
message whose frame id does not end in ``_ned`` / ``_frd`` is taken as REP-103 ENU/FLU and
converted here (p_enu = (y, x, -z)_ned, v_flu = (u, -v, -w), w_flu = (p, -q, -r),
yaw_enu = pi/2 - psi). Without tf2 the frame id is the contract.
"""

from __future__ import annotations

from collections import Counter
import math
import os
import signal
import sys
import threading
from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Quaternion, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.signals import SignalHandlerOptions

from marine_gnc.config import ConfigError
# The conversions are pure (marine_gnc.frames); re-exported here for the node shells.
from marine_gnc.frames import (  # noqa: F401
    attitude_ned, bias_from_wrench, body_vector, covariance6, euler_of, finite,
    imu_attitude_rates, is_frd, is_ned, navsat_to_ned, odom_to_eta_nu, pose_to_eta,
    quat_to_rotation, quat_xyzw, stamp_to_sec, world_position, wrench_to_tau)
from marine_gnc.loops.base import HoldOne, Refused, StampGuard, Watchdog  # noqa: F401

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

MAP_NED = 'map_ned'
BASE_FRD = 'base_link_frd'
IMU_FRD = 'imu_link_frd'

#: Default local datum (Trondheimsfjorden), radians; simulator and observers share it.
DEFAULT_DATUM_LAT = math.radians(63.4400)
DEFAULT_DATUM_LON = math.radians(10.4000)

# --------------------------------------------------------------------------- QoS
#: Sensor topics: best effort, keep last 5 (subscribers of sensors use it too).
SENSOR_QOS: QoSProfile = qos_profile_sensor_data
#: Commands, setpoints and estimates.
RELIABLE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: Ground truth: reliable with a deep history, so that a recorder that stalls for a moment
#: (a loaded machine, RTF 20: 200 messages/s) loses nothing; KEEP_LAST 10 on the writer
#: overwrote samples a slow reliable reader had not acknowledged yet.
GROUND_TRUTH_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_LAST,
                              durability=DurabilityPolicy.VOLATILE)
#: Routes: late joiners get the last one.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

# index of surge, sway, yaw in a 6-DOF vector / a 6x6 ROS covariance (x, y, z, roll, pitch, yaw)
DOF3 = (0, 1, 5)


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


class GncNode(Node):
    """Base class of every marine_gnc node.

    Gives declared parameters with descriptions, ranges and validation (an invalid value
    is refused with a reason, on ``ros2 param set`` too), throttled refusal logging with
    counters, out-of-order stamp checks and ``/diagnostics`` at 1 Hz on the node's clock.

    Subclasses override :meth:`validate_parameters` (may refuse a change, e.g. a design that
    fails) and :meth:`apply_parameters` (act on an accepted change), and
    :meth:`diagnostic_status`.
    """

    def __init__(self, node_name: str, **kwargs: Any):
        super().__init__(node_name, **kwargs)
        self._validators: dict[str, Validator] = {}
        self._ready = False
        self.refused: Counter = Counter()
        self._stamps = StampGuard()     # the loops' stamp rule, for inputs the shell checks
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)

    # ----- parameters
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
        value = self.declare_parameter(name, default, desc).value
        reason = check(value)
        if reason:
            raise ConfigError('<parameters>', name, reason)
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
        """Call at the end of the subclass constructor: live changes are then validated."""
        self._ready = True

    def validate_parameters(self, changes: dict[str, Any]) -> str | None:
        """Hook: refuse a set of changes by returning a reason (subclasses)."""
        return None

    def apply_parameters(self, changes: dict[str, Any]) -> None:
        """Hook: act on an accepted set of changes (subclasses)."""

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for prm in params:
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
        if self._ready:
            self.apply_parameters({prm.name: prm.value for prm in params})

    # ----- input checks
    def refuse(self, topic: str, reason: str) -> None:
        """Count and log (throttled) a refused message; the node keeps its last good state."""
        self.refused[topic] += 1
        self.get_logger().warning(f'refused message on {topic}: {reason}',
                                  throttle_duration_sec=5.0)

    def refused_input(self, exc: Refused) -> None:
        """Log (throttled) an input a loop refused; the loop has counted it."""
        self.get_logger().warning(f'refused message on {exc.topic}: {exc.reason}',
                                  throttle_duration_sec=5.0)

    def log(self, level: str, text: str, throttle: float = 0.0) -> None:
        """Log one line a loop returned, at its level (``debug``, ``info``, ``warn`` or
        ``warning``, ``error``; ``refused``: a refusal, throttled as :meth:`refuse`);
        ``throttle`` > 0 throttles a warning or an error (10 s).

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
        else:
            lg.info(text)

    def drain(self, loop) -> None:
        """Log and clear the lines a loop queued in ``loop.log`` ((level, text) pairs)."""
        while loop.log:
            self.log(*loop.log.pop(0))

    def declare_datum(self) -> None:
        """``datum_lat``/``datum_lon``: the origin of ``map_ned`` (simulator and observers
        must share it)."""
        self.declare('datum_lat', DEFAULT_DATUM_LAT, 'latitude of the map_ned origin (rad)',
                     lo=-1.57, hi=1.57)
        self.declare('datum_lon', DEFAULT_DATUM_LON, 'longitude of the map_ned origin (rad)',
                     lo=-math.pi, hi=math.pi)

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


def _request_stop(signum, frame) -> None:
    STOP.set()


def init_process(args: list[str] | None = None) -> None:
    """rclpy.init for a node executable, with SIGINT/SIGTERM only *requesting* a stop.

    rclpy's own handler shuts the context down from the signal, under whatever callback is
    running (a publish then raises, a take fails); the process may then exit 1. Here the
    signal only sets :data:`STOP`; the main thread leaves its loop, destroys the node and
    shuts rclpy down itself, in that order.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    STOP.clear()
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)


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


def run(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Init rclpy, spin one node until SIGINT/SIGTERM, shut down cleanly; return exit code.

    A configuration error (bad YAML, bad parameter) is printed with file and key and gives
    exit code 2.
    """
    init_process(args)
    node = None
    code = 0
    try:
        node = build_node(node_factory)
        executor = make_executor()
        executor.add_node(node)
        # spin_once with a timeout: the Python signal handler runs between calls
        while running():
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f'configuration error: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        shutdown_quietly()
    return code
