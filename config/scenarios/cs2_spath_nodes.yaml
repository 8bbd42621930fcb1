# The CyberShip II S-path use case (config/params/cs2_spath.yaml, launch/cs2_spath.launch.py)
# through the scenario runner: the 8 waypoints of cs2_spath.yaml (Fossen Section 13.3.12)
# from its start pose, enclosure LOS -> LOS backstepping. The route is sent with rclpy's
# default QoS before time starts. Long leg: wpt4 -> wpt5 (6.4 m).
name: cs2_spath_nodes
description: "CS2 S-path, 8 waypoints, u_d = 0.1 m/s, enclosure LOS + LOS backstepping"
params: cs2_spath
duration: 240.0
seed: 1
lockstep: true
real_time_factor: 1000.0   # upper bound; lockstep runs as fast as the loop allows
settle: 30.0                    # s on a leg before its cross-track figures count
route:                          # [North, East] (m), as config/scenarios/cs2_spath.yaml
  - [0.372, -0.181]
  - [-0.628, 1.320]
  - [0.372, 2.820]
  - [1.872, 3.320]
  - [6.872, -0.681]
  - [8.372, -0.181]
  - [9.372, 1.320]
  - [8.372, 2.820]
nodes:
  simulator: {}
  los_guidance: {}
  autopilot: {}
criteria:
  figures:
    route.reached_in_order: {min: 8}
    route.legs.4.rms: {max: 0.05}           # m: the long leg, after 30 s on it (issue 15)
