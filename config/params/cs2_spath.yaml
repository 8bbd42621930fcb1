# CyberShip II S-path of Fossen Section 13.3.12: enclosure-based LOS (13.536) -> reference
# filters -> LOS backstepping (Theorem 13.2), on the controller model of the ship
# (cybership2_nominal; guidance and autopilot settings from its defaults: section). The
# start of the experiment: [x, y, psi] = [-0.69 m, -1.25 m, 1.78 rad] at 0.1 m/s
# (config/scenarios/cs2_spath.yaml, initial).
#   ros2 launch marine_gnc cs2_spath.launch.py
#   scenario cs2_spath_nodes                               (the 8 waypoints)
/**:
  ros__parameters:
    vessel: cybership2_nominal
/**/simulator:
  ros__parameters:
    publish_clock: true
    initial_position: [-0.69, -1.25]
    initial_heading: 1.78
    initial_speed: 0.1
/**/los_guidance:
  ros__parameters:
    use_sim_time: true
    method: enclosure
/**/autopilot:
  ros__parameters:
    use_sim_time: true
    law: los_backstepping
