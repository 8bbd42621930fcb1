# The container-ship route use case (config/params/container_route.yaml,
# launch/container_route.launch.py) through the scenario runner: the route of
# container_route.yaml in calm water, LOS with the container ship's per-craft defaults
# (lookahead 3 L, acceptance radius 2 L, 7 m/s) -> pid heading autopilot. The route is sent
# on guidance/waypoints with rclpy's default QoS (as ros2 topic pub) before time starts.
name: container_route_nodes
description: "Container ship route, 4 waypoints (about 23 km), calm water, LOS + pid"
params: container_route
duration: 3600.0
seed: 1
lockstep: true
real_time_factor: 1000.0   # upper bound; lockstep runs as fast as the loop allows
settle: 300.0                   # s on a leg before its cross-track figures count
route:                          # [North, East] (m), as config/scenarios/container_route.yaml
  - [6000.0, 0.0]
  - [9000.0, 4000.0]
  - [9000.0, 10000.0]
  - [14000.0, 13000.0]
nodes:
  simulator: {}
  los_guidance: {}
  autopilot: {}
# Leg 1 (wpt0 -> wpt1) is not judged: without approach_first (the container ship's default)
# it starts at wpt0 while the ship still approaches it from 6 km away. The per-craft defaults
# (reference wn 0.03 rad/s, pid wn 0.05 rad/s, lookahead 3 L) swing about each leg with
# 100-250 m amplitude and a period of about 500 s, damped slowly (89 m and 112 m RMS).
criteria:
  figures:
    route.reached_in_order: {min: 4}
    route.legs.2.rms: {max: 175.0}          # m, one ship length, after 300 s on the leg
    route.legs.3.rms: {max: 175.0}
