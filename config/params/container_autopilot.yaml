# Heading and speed autopilot of the Son & Nomoto container ship (L = 175 m; Fossen Section
# 13.2): the pid heading law on Nomoto's model, a speed PI on the shaft. Calm water (the
# craft simulator's default). Setpoints on autopilot/heading (rad) and autopilot/speed (m/s).
#   ros2 launch marine_gnc container_autopilot.launch.py
#   scenario container_autopilot                           (a 20 deg heading step)
/**:
  ros__parameters:
    vessel: container_ship
/**/simulator:
  ros__parameters:
    publish_clock: true
/**/autopilot:
  ros__parameters:
    use_sim_time: true
    law: pid
