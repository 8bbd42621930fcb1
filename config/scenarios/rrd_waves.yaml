# The RRD use case (config/params/rrd_waves.yaml, launch/rrd_waves.launch.py) through the
# scenario runner: the container ship keeping its course in the documented wave condition
# with roll damping on (the controller's default). The same run with
# --set rrd_controller.enabled=false is the autopilot-only baseline; the roll reduction
# (13.135) is 1 - std(p with RRD) / std(p without) (test/system/test_use_cases.py).
name: rrd_waves
description: "Container ship in quartering seas (Hs 2 m, Tp 8 s), rudder-roll damping"
params: rrd_waves
duration: 660.0
seed: 3
lockstep: true
real_time_factor: 1000.0   # upper bound; lockstep runs as fast as the loop allows
nodes:
  simulator: {}
  rrd_controller: {}
criteria:
  figures:
    seakeeping.roll_rms_deg: {max: 5.0}
