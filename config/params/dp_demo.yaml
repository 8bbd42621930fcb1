# DP: the supply vessel of Fossen Example 13.4 holding station with the Kalman observer
# (Section 13.3 / 11.3) in the simulator's default environment (current 0.5 m/s from 45 deg,
# wind 10 m/s from 60 deg with gusts, waves Hs 2.5 m / Tp 9 s from 60 deg).
#   ros2 launch marine_gnc dp_demo.launch.py              (launch/dp_demo.launch.py)
#   scenario dp_demo                                       (config/scenarios/dp_demo.yaml)
# Sections as ros2 launch and --params-file take them: /** for every node, /**/<node> for
# one node in any namespace (marine_gnc/runs/use_cases.py). The launch arguments (vessel,
# law, real_time_factor, lockstep) and a scenario's own parameters win over this file.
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
    law: pid
/**/allocation:
  ros__parameters:
    use_sim_time: true
