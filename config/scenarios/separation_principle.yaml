# Fossen (2011) §13.3.9 experiment in simulation: pd_bias (13.452) with the passive observer
# (§11.4.1), no integral action. Supply vessel of Example 13.4 (the book's model ship scaled
# 1:70 is a supply vessel too). The nodes and pd_bias with bias feedforward:
# config/params/dp_passive.yaml (launch/dp_passive.launch.py); test/unit/test_passive_dp.py runs
# the same timeline in-process.
#
# 0-350 s no disturbance; 350 s wind step from about 30 deg off the port bow (heading -150
# deg: wind from -180 deg); 800 s waves from the same direction; 1700 s both off. Angles in rad.
name: separation_principle
description: "13.3.9: pd_bias + passive observer; wind step 350 s, waves 800 s, off 1700 s"
duration: 2000.0
seed: 1
lockstep: true
real_time_factor: 100.0
params: dp_passive         # config/params/dp_passive.yaml
nodes:
  simulator:
    initial_state: [200.0, 325.0, -2.443460952792061, 0.0, 0.0, 0.0]   # -140 deg
    current_speed: 0.0
    current_speed_std: 0.0
    current_direction_std: 0.0
    wind_speed: 0.0
    wind_mean_std: 0.0
    wind_direction_std: 0.0
    wind_gust_std: 0.0
    wave_hs: 0.0
  passive_observer: {}
  dp_controller: {}
  allocation: {}
timeline:
  - t: 1.0
    setpoint: {north: 208.0, east: 334.0, heading: -2.6179938779914944}   # -150 deg
  - t: 350.0
    set:
      simulator: {wind_speed: 15.0, wind_direction_from: -3.141592653589793}
  - t: 800.0
    set:
      simulator: {wave_hs: 2.5, wave_direction_from: -3.141592653589793}
  - t: 1700.0
    set:
      simulator: {wind_speed: 0.0, wave_hs: 0.0}
criteria:
  window: [1850.0, 2000.0]            # 150 s after the last step
  position_error_p95: 1.0             # m
  heading_error_p95: 0.0349           # rad (2 deg)
  observer_start: 60.0
  observer_position_rms: 0.5          # m
  actuator_limit_violations: 0
