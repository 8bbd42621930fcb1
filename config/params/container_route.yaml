# The container ship on a route: LOS guidance (Section 10.3.2, per-craft defaults of
# config/vessels/container_ship.yaml: lookahead 3 L, acceptance radius 2 L, 7 m/s) -> the
# pid heading autopilot and speed PI. The route comes on guidance/waypoints (nav_msgs/Path,
# any reliable publisher). Calm water.
#   ros2 launch marine_gnc container_route.launch.py
#   scenario container_route_nodes                         (the route of container_route.yaml)
/**:
  ros__parameters:
    vessel: container_ship
/**/simulator:
  ros__parameters:
    publish_clock: true
    control_period: 0.5           # s: 2 Hz is ample for a 175 m ship (T' of minutes); the
    step_size: 0.1                # cross-track figures are those of 10 Hz, 3.7x faster
/**/los_guidance:
  ros__parameters:
    use_sim_time: true
    method: lookahead
/**/autopilot:
  ros__parameters:
    use_sim_time: true
    law: pid
