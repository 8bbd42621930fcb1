"""Topic names and QoS profiles of the node shells.

The names themselves are in the rclpy-free table :mod:`marine_gnc.core.names` (re-exported here
for the shells); this module adds what needs rclpy: the QoS profile of each kind of topic,
the lockstep's profiles, and the topic sets the shell's input handling treats apart
(:data:`CHEAP_DROP_TOPICS`, :data:`FUTURE_EXEMPT`).
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy, qos_profile_sensor_data)

from marine_gnc.core.frames import DOF3  # noqa: F401 - re-exported for the shells
from marine_gnc.core.names import (  # noqa: F401 - re-exported for the shells
    ACHIEVED_TAU, ACTUATOR_COMMAND, ACTUATOR_HEALTH, AUTOPILOT_DEPTH, AUTOPILOT_HEADING,
    AUTOPILOT_SPEED, BASE_FRD, CLOCK, CONTROL_TAU, CROSS_TRACK_ERROR, DEFAULT_DATUM_LAT,
    DEFAULT_DATUM_LON, DIAGNOSTICS, DP_SETPOINT, DP_VELOCITY_SETPOINT, GNSS, GT_ODOM, GT_WAVE,
    IMU, IMU_FRD, LOCKSTEP_QUERY, LOCKSTEP_REPORT, MAP_NED, STATE_BIAS, STATE_ODOM,
    STATE_WAVE, TAU_IDEAL, WAYPOINTS, WIND_APPARENT)

# --------------------------------------------------------------------------- input handling
#: Sensor inputs where a message byte-equal to the previous one, or with a zero stamp, is
#: never news: dropped before deserialization (counted, logged on events: the first and every
#: 1000th), so that a flood of repeats costs a comparison, not a decode and a refusal.
CHEAP_DROP_TOPICS = frozenset({GNSS, IMU})
#: Commands of an operator or a planner: stamped by a tool on its own clock (checked on their
#: content, not their stamp) and only the newest one matters.
COMMAND_TOPICS = frozenset({DP_SETPOINT, WAYPOINTS, AUTOPILOT_HEADING, AUTOPILOT_SPEED,
                            AUTOPILOT_DEPTH, DP_VELOCITY_SETPOINT})
#: Inputs outside the state -> tau -> command path (the commands and actuator health: only
#: the newest matters). rclpy's executors have no priorities (the events executor
#: serves messages in arrival order, the single-threaded one in wait-set order), so a node
#: gives its path inputs precedence by admission: between two messages of its path inputs
#: (any other stamped input but /clock) it serves at most :data:`SIDE_INPUT_BUDGET` of these;
#: a further one is held, unread (a newer one on the same topic replaces it: dropped,
#: counted), and served just before the next path message, in arrival order. A flood of
#: setpoints then costs the path a bounded amount of work per period, and the newest one
#: still takes effect before the state that follows it. A node with no path input (none
#: subscribed) serves every side message.
SIDE_TOPICS = COMMAND_TOPICS | {ACTUATOR_HEALTH}
#: side messages served between two path messages (:data:`SIDE_TOPICS`)
SIDE_INPUT_BUDGET = 10
#: a cheap drop is logged at the first and then every this many drops of a topic
DROP_LOG_EVERY = 1000
#: Stamped inputs whose stamp is not checked against the node's clock: the clock itself,
#: diagnostics, and commands that are scheduled by their stamp or stamped by a tool on
#: another clock (a setpoint or a route is refused on its content, not its stamp).
FUTURE_EXEMPT = COMMAND_TOPICS | {CLOCK, DIAGNOSTICS}

# --------------------------------------------------------------------------- QoS
#: Inputs where only the newest message matters (a command): a subscription of depth 1.
NEWEST_ONLY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.VOLATILE)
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

# --------------------------------------------------------------------------- lockstep progress
#: The simulator's query (:data:`LOCKSTEP_QUERY`) and every node's answer
#: (:data:`LOCKSTEP_REPORT`: name = node, hardware_id = wave, values = the report of
#: :func:`marine_gnc.loops.lockstep.encode`); see :mod:`marine_gnc.loops.lockstep`.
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
