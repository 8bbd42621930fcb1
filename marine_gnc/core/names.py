"""The one table of topic names, frame names and the default datum (no rclpy, no messages).

Every node, loop and run names its topics from here, so that a topic is spelled once. Topic
names are relative (remappable, and a vessel's nodes in ``/<namespace>`` find each other's
topics there); ``/diagnostics`` and ``/clock`` are absolute, as ROS has them (a namespaced
vessel remaps ``/clock`` to its own, see :mod:`marine_gnc.runs.use_cases`).

Inside the stack everything is Fossen's NED/FRD (``map_ned``, ``base_link_frd``); the
frames accepted at the driver boundary are listed in :data:`marine_gnc.core.frames.WORLD_FRAMES`
and :data:`marine_gnc.core.frames.BODY_FRAMES`. The QoS of each topic is in
:mod:`marine_gnc.nodes.qos` (it needs rclpy).
"""

from __future__ import annotations

import math

# --------------------------------------------------------------------------- sensors
#: sensor_msgs/NavSatFix (best effort)
GNSS = 'gnss/fix'
#: sensor_msgs/Imu (best effort)
IMU = 'imu/data'
#: apparent wind of the simulator's anemometer
WIND_APPARENT = 'wind/apparent'

# --------------------------------------------------------------------------- simulator
#: nav_msgs/Odometry of the simulated craft
GT_ODOM = 'ground_truth/odom'
#: geometry_msgs/PoseStamped: the simulated wave-frequency motion eta_w
GT_WAVE = 'ground_truth/wave_motion'
#: geometry_msgs/WrenchStamped: a tau applied to the plant as it is (no actuators)
TAU_IDEAL = 'sim/tau_ideal'
#: sensor_msgs/JointState: the simulated actuators' state
ACTUATOR_STATE = 'actuators/state'

# --------------------------------------------------------------------------- observers
STATE_ODOM = 'state/odom'
STATE_BIAS = 'state/bias'
STATE_WAVE = 'state/wave_motion'

# --------------------------------------------------------------------------- DP and allocation
DP_SETPOINT = 'dp/setpoint'
DP_VELOCITY_SETPOINT = 'dp/velocity_setpoint'
CONTROL_TAU = 'control/tau'
ACHIEVED_TAU = 'allocation/achieved_tau'
ACTUATOR_COMMAND = 'actuators/command'
ACTUATOR_HEALTH = 'actuators/health'

# --------------------------------------------------------------------------- autopilot, guidance
AUTOPILOT_HEADING = 'autopilot/heading'
AUTOPILOT_SPEED = 'autopilot/speed'
AUTOPILOT_DEPTH = 'autopilot/depth'
WAYPOINTS = 'guidance/waypoints'
CROSS_TRACK_ERROR = 'guidance/cross_track_error'
ALONG_TRACK_ERROR = 'guidance/along_track_error'
ACTIVE_LEG = 'guidance/active_leg'
#: geometry_msgs/PointStamped: a LOS point published by a guidance node
LOS_POINT = 'guidance/los_point'

# --------------------------------------------------------------------------- visualization
MARKERS = 'visualization/markers'
MARKERS_ENU = 'visualization/markers_enu'

# --------------------------------------------------------------------------- graph-wide
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
#: The simulator's lockstep query (a wave id, std_msgs/UInt64) and every node's answer
#: (diagnostic_msgs/DiagnosticStatus); see :mod:`marine_gnc.loops.lockstep`. Relative names:
#: a vessel's lockstep is in its namespace (``/v1/lockstep/query``), as its topics and its
#: clock are, so vessels on one domain never hear each other's waves.
LOCKSTEP_QUERY = 'lockstep/query'
LOCKSTEP_REPORT = 'lockstep/report'

# --------------------------------------------------------------------------- frames
MAP_NED = 'map_ned'
BASE_FRD = 'base_link_frd'
IMU_FRD = 'imu_link_frd'
GNSS_LINK = 'gnss_link'

#: Default local datum (Trondheimsfjorden): the origin of ``map_ned`` that the simulator and
#: the observers share, in degrees as NavSatFix gives positions (the one place it is written;
#: :mod:`marine_gnc.loops.datum`, :mod:`marine_gnc.runs.analysis` and
#: :mod:`marine_gnc.runs.dp_stack` derive theirs from it).
DEFAULT_DATUM_DEG = (63.4400, 10.4000)
#: The default datum in radians (the deprecated ``datum_lat``/``datum_lon`` parameters).
DEFAULT_DATUM_LAT = math.radians(DEFAULT_DATUM_DEG[0])
DEFAULT_DATUM_LON = math.radians(DEFAULT_DATUM_DEG[1])
#: the same (lat, lon) in radians
DEFAULT_DATUM = (DEFAULT_DATUM_LAT, DEFAULT_DATUM_LON)
