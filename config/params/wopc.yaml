# Weather-optimal position control (Fossen Section 13.3.10, Fossen & Strand 2001): the
# supply vessel turns its bow into the mean environmental force on a circle of radius
# wopc.radius about the setpoint, without a wind sensor; Kalman observer.
#   ros2 launch marine_gnc wopc.launch.py
#   scenario wopc_turning_weather                          (weather turning 30 -> 60 deg)
/**:
  ros__parameters:
    vessel: supply_vessel
/**/simulator:
  ros__parameters:
    publish_clock: true
/**/kalman_observer:
  ros__parameters:
    use_sim_time: true
/**/dp_controller:
  ros__parameters:
    use_sim_time: true
    law: wopc
    wopc.radius: 20.0             # m (the scenario's; [H 13.3.10] uses a circle too)
/**/allocation:
  ros__parameters:
    use_sim_time: true
