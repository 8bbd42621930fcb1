# Weather-optimal position control (Fossen (2011) §13.3.10, Fossen & Strand 2001) with weather
# that turns slowly, as in the two experiments of §13.3.10. Wind, current and waves all come
# from beta_e = 30 deg; the vessel starts 40 deg off the weather and turns its bow into it
# without any wind sensor or bias feedforward, holding (N, E) = (0, 0). From 1500 s to 2100 s
# the weather turns to 60 deg in 5 deg steps every 100 s. The heading in the setpoint is not
# used by wopc. Angles in rad. The nodes and wopc (radius 20 m): config/params/wopc.yaml
# (launch/wopc.launch.py).
name: wopc_turning_weather
description: "13.3.10 WOPC: bow into the weather from 30 deg, weather turns to 60 deg"
duration: 2600.0
seed: 1
lockstep: true
real_time_factor: 100.0
params: wopc               # config/params/wopc.yaml
nodes:
  simulator:
    initial_state: [0.0, 0.0, 1.2217304763960306, 0.0, 0.0, 0.0]    # 70 deg
    wind_speed: 12.0
    wind_direction_from: 0.5235987755982988
    wind_mean_std: 0.0
    wind_direction_std: 0.0
    wind_gust_std: 0.5
    current_speed: 0.3
    current_direction_from: 0.5235987755982988
    current_speed_std: 0.0
    current_direction_std: 0.0
    wave_hs: 2.0
    wave_direction_from: 0.5235987755982988
  kalman_observer: {}
  dp_controller: {}
  allocation: {}
timeline:
  - t: 1.0
    setpoint: {north: 0.0, east: 0.0, heading: 0.0}
  - {t: 1500.0, set: {simulator: {wind_direction_from: 0.6109, current_direction_from: 0.6109, wave_direction_from: 0.6109}}}
  - {t: 1600.0, set: {simulator: {wind_direction_from: 0.6981, current_direction_from: 0.6981, wave_direction_from: 0.6981}}}
  - {t: 1700.0, set: {simulator: {wind_direction_from: 0.7854, current_direction_from: 0.7854, wave_direction_from: 0.7854}}}
  - {t: 1800.0, set: {simulator: {wind_direction_from: 0.8727, current_direction_from: 0.8727, wave_direction_from: 0.8727}}}
  - {t: 1900.0, set: {simulator: {wind_direction_from: 0.9599, current_direction_from: 0.9599, wave_direction_from: 0.9599}}}
  - {t: 2000.0, set: {simulator: {wind_direction_from: 1.0472, current_direction_from: 1.0472, wave_direction_from: 1.0472}}}
criteria:
  window: [1000.0, 2600.0]            # settled, through the turn and after
  position_error_p95: 2.0             # m, about (0, 0)
  observer_start: 60.0
  observer_position_rms: 0.5
  actuator_limit_violations: 0
