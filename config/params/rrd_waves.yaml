# Course keeping of the Son & Nomoto container ship in waves with rudder-roll damping
# (Fossen Section 13.1.5, Example 13.3): the documented wave condition of doc/rrd.md, JONSWAP
# Hs = 2 m, Tp = 8 s, waves from 30 deg off the stern (travelling 30 deg off the bow:
# quartering seas, which excite roll; the craft simulator is in calm water by default), at
# U = 7.3 m/s. The LQ roll damper designed on the nonlinear model's own linearization
# (design_model linearized, which needs T_l = 0, doc/rrd.md) shares the rudder with the
# heading autopilot.
#   ros2 launch marine_gnc rrd_waves.launch.py
#   scenario rrd_waves
/**:
  ros__parameters:
    vessel: container_ship
/**/simulator:
  ros__parameters:
    publish_clock: true
    initial_speed: 7.3            # m/s, U0 of the design
    control_period: 0.5           # s: 2 Hz is ample for a 30 s roll period
    step_size: 0.1                # s
    wave_hs: 2.0                  # m
    wave_tp: 8.0                  # s
    wave_direction_from: -2.6179938779914944   # rad: 30 deg - 180 deg (from astern)
    seed: 3
/**/rrd_controller:
  ros__parameters:
    use_sim_time: true
    law: lq
    design_model: linearized
    T_l: 0.0
