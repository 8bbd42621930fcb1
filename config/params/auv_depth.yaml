# NPS AUV II (Healey & Lienard 1993) depth autopilot: the pitch-and-depth sliding mode
# (13.613)-(13.621) on the stern plane, heading on the rudder, shaft speed held at the
# nominal speed. Depth setpoints on autopilot/depth (m, positive down).
#   ros2 launch marine_gnc auv_depth.launch.py
#   scenario auv_depth                                     (a 10 m depth change)
/**:
  ros__parameters:
    vessel: auv
/**/simulator:
  ros__parameters:
    publish_clock: true
/**/autopilot:
  ros__parameters:
    use_sim_time: true
    law: pid
