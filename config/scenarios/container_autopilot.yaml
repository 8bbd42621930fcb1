# The container-ship autopilot use case (config/params/container_autopilot.yaml,
# launch/container_autopilot.launch.py) through the scenario runner: the Son & Nomoto
# container ship at its service speed in calm water, a 20 deg heading step at 20 s (the pid
# heading law, Nomoto model identified at 7 m/s) and the speed setpoint 7 m/s. Figures of
# the step by marine_gnc.metrics.autopilot (Fossen Section 13.2). Angles in rad.
name: container_autopilot
description: "Container ship autopilot: 20 deg heading step, 7 m/s, calm water"
params: container_autopilot
duration: 400.0
seed: 1
lockstep: true
real_time_factor: 1000.0   # upper bound; lockstep runs as fast as the loop allows
nodes:
  simulator: {}
  autopilot: {}
timeline:
  - t: 0.0
    heading: 0.0
    speed: 7.0
  - t: 20.0
    heading: 0.3490658503988659        # 20 deg
criteria:
  figures:
    autopilot.overshoot_pct: {max: 5.0}             # [H 13.2] as test_autopilot_laws.py
    autopilot.settling_time: {max: 300.0}           # s after the step, 0.2 deg band
