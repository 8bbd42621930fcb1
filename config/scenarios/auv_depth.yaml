# The AUV depth use case (config/params/auv_depth.yaml, launch/auv_depth.launch.py) through
# the scenario runner: the NPS AUV II at its nominal shaft speed, a 10 m depth change at 5 s
# by the pitch-and-depth sliding mode (13.613)-(13.621); heading held.
name: auv_depth
description: "NPS AUV II: 0 -> 10 m depth change, sliding mode on the stern plane"
params: auv_depth
duration: 150.0
seed: 1
lockstep: true
real_time_factor: 1000.0   # upper bound; lockstep runs as fast as the loop allows
nodes:
  simulator: {}
  autopilot: {}
timeline:
  - t: 5.0
    depth: 10.0
criteria:
  figures:
    depth.overshoot_fraction: {max: 0.05}
    depth.final_error_max: {max: 0.1}       # m over the last 10 s
