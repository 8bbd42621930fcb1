# DP demo and acceptance scenario of issue 2: supply vessel (Fossen Example 13.4) holding
# station in current, wind and waves; four nodes in separate processes, lockstep sim time.
# The nodes and their parameters: config/params/dp_demo.yaml (launch/dp_demo.launch.py starts
# the same); the nodes below only add this run's own.
#
# Environment (the simulator's defaults): current 0.5 m/s from 45 deg, waves Hs 2.5 m / Tp 9 s
# from 60 deg in the measurements, wind 10 m/s from 60 deg, slowly varying, with gusts.
# A 30 s GNSS dropout at 250-280 s tests dead reckoning. Angles in rad.
name: dp_demo
description: "Setpoint step to 10 m N, 10 m E, 30 deg; hold 600 s in current, wind and waves"
duration: 600.0            # simulated seconds
seed: 1
lockstep: true
real_time_factor: 1000.0   # upper bound; lockstep runs as fast as the loop allows (about 120)
params: dp_demo            # config/params/dp_demo.yaml
nodes:
  simulator:
    gnss_dropout_windows: [250.0, 280.0]
  kalman_observer: {}
  dp_controller: {}
  allocation: {}
timeline:
  - t: 20.0
    setpoint: {north: 10.0, east: 10.0, heading: 0.5235987755982988}   # 30 deg
criteria:
  window: [400.0, 600.0]              # where the regulation figures are taken
  position_error_p95: 1.0             # m
  heading_error_p95: 0.02618          # rad (1.5 deg)
  observer_start: 60.0                # s, observer figures after convergence
  observer_position_rms: 0.5          # m
  observer_heading_rms: 0.008727      # rad (0.5 deg)
  wf_power_ratio: 0.10                # estimate / measurement near the wave peak
  dropout_max_error: 3.0              # m, during the GNSS dropout
  reconverge_time: 60.0               # s after the dropout, error back below 1 m
  actuator_limit_violations: 0
