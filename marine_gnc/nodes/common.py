"""The shell API of the nodes in one namespace: ``from marine_gnc.nodes import common as c``.

A facade: nothing is defined here. The shell is split by job into

- :mod:`marine_gnc.core.names` - the one rclpy-free table of topic names, frame names and the
  default datum; :mod:`marine_gnc.nodes.qos` - those names with the QoS profiles of each
  kind of topic, the lockstep's profiles and the topic sets the input handling treats apart;
- :mod:`marine_gnc.nodes.bounds` - byte, sequence and string bounds of every input
  (:func:`bound_check`, :func:`input_bound_reason`, :func:`byte_bound`);
- :mod:`marine_gnc.nodes.messages` - the publishers that note the stamp they sent and the
  builders of the outgoing messages (:func:`make_odom`, :func:`make_pose`, ...);
- :mod:`marine_gnc.nodes.gnc_node` - :class:`GncNode`, the base class of every node;
- :mod:`marine_gnc.nodes.process` - the process of a node executable: signals
  (:data:`STOP`), :func:`init_process`, :func:`make_executor`, :func:`serve`, :func:`run`,
  ``--help``, :func:`exit_now`.

This is the one adapter between ROS messages and the core's numpy vectors. Inside the stack
everything is Fossen's NED/FRD (``map_ned``, ``base_link_frd``); at the driver boundary a
position or body input in REP-103 ENU/FLU (``map``, ``base_link``) is converted by the pure
decoders of :mod:`marine_gnc.core.frames` re-exported here (p_enu = (y, x, -z)_ned,
v_flu = (u, -v, -w), w_flu = (p, -q, -r), yaw_enu = pi/2 - psi). Without tf2 the frame id is
the contract: the accepted frames are listed in :data:`marine_gnc.core.frames.WORLD_FRAMES` and
:data:`marine_gnc.core.frames.BODY_FRAMES`, and any other frame id is refused with the frame named
(an IMU's frame: ``*_frd`` FRD, else FLU).

A new shell name goes into its job's module and, if the node files use it through ``c``,
into the import list below.
"""

# every import below is a re-export (noqa: F401)
from builtin_interfaces.msg import Time  # noqa: F401
from geometry_msgs.msg import PoseStamped, Quaternion, WrenchStamped  # noqa: F401
from nav_msgs.msg import Odometry, Path  # noqa: F401

from marine_gnc.core.config import ConfigError  # noqa: F401
from marine_gnc.core.frames import (  # noqa: F401
    attitude_ned, bias_from_wrench, body_vector, covariance6, euler_of, finite,
    imu_attitude_rates, is_frd, is_ned, navsat_to_ned, odom_to_eta_nu, pose_to_eta,
    quat_xyzw, stamp_to_sec, world_position, wrench_to_tau)
from marine_gnc.loops.base import (  # noqa: F401
    CLOCK_MISMATCH, ClockCheck, FUTURE_STAMP_TOLERANCE, HoldOne, MAX_INPUT_RATE, rate_reason,
    Refused, StampGuard, Watchdog)
from marine_gnc.loops.datum import DATUM_SPECS, datum_followers, resolve_datum  # noqa: F401
from marine_gnc.loops.lockstep import (  # noqa: F401
    encode as encode_report, NONE as NO_STAMP, Report)
from marine_gnc.nodes.bounds import (  # noqa: F401
    bound_check, byte_bound, input_bound_reason, MAX_JOINTS, MAX_MESSAGE_BYTES, MAX_PATH_POSES,
    MAX_SEQUENCE, MAX_STRING, MESSAGE_BYTES, SEQUENCE_BOUNDS)
from marine_gnc.nodes.gnc_node import (  # noqa: F401
    allowed_text, GncNode, loop_views, refusal_text, SHELL_SPECS, Validator)
from marine_gnc.nodes.messages import (  # noqa: F401
    diag_level, make_odom, make_path, make_pose, make_wrench, quat_msg, sec_to_stamp,
    set_quat)
from marine_gnc.nodes.process import (  # noqa: F401
    build_node, check_overrides, closest_name, exit_now, fixed_parameters, help_text,
    init_process, make_executor, override_names, rcl_argument_error, ros_overrides, run,
    running, serve, shutdown_quietly, spin_plainly, STOP, wants_help, with_source)
from marine_gnc.nodes.qos import (  # noqa: F401
    ACHIEVED_TAU, ACTUATOR_COMMAND, ACTUATOR_HEALTH, AUTOPILOT_DEPTH, AUTOPILOT_HEADING,
    AUTOPILOT_SPEED, BASE_FRD, CHEAP_DROP_TOPICS, CLOCK, CONTROL_TAU, CROSS_TRACK_ERROR,
    DEFAULT_DATUM_LAT, DEFAULT_DATUM_LON, DIAGNOSTICS, DOF3, DP_SETPOINT, DROP_LOG_EVERY,
    FUTURE_EXEMPT, GNSS, GROUND_TRUTH_QOS, GT_ODOM, GT_WAVE, IMU, IMU_FRD, LATCHED_QOS,
    LIVELINESS_LEASE, LOCKSTEP_QUERY, LOCKSTEP_QUERY_QOS, LOCKSTEP_REPORT, LOCKSTEP_REPORT_QOS,
    MAP_NED, NEWEST_ONLY_QOS, RELIABLE_QOS, SENSOR_INPUT_QOS, SENSOR_QOS, SIDE_INPUT_BUDGET,
    SIDE_TOPICS, STATE_BIAS,
    STATE_ODOM, STATE_WAVE, TAU_IDEAL, WAYPOINTS, WIND_APPARENT)
