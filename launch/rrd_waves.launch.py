"""Container ship course keeping in waves with rudder-roll damping.

    ros2 launch marine_gnc rrd_waves.launch.py law:=pole_placement
    ros2 launch marine_gnc rrd_waves.launch.py namespace:=vessel2   # a second vessel, own clock

Nodes: simulator, rrd_controller, with the parameter file config/params/rrd_waves.yaml (the
scenario runner starts the same nodes from the same file: config/scenarios/rrd_waves.yaml).
Arguments (defaults): namespace:="", vessel:=container_ship, law:=lq, real_time_factor:=1.0,
lockstep:=false, params_file:=<share>/config/params/rrd_waves.yaml.
    law: lq | pole_placement
Every node is required: one that fails (a refused parameter) ends the launch at ERROR with exit
code 1, as a refused argument does before any node starts.
Roll damping off and on: ros2 service call rrd/enable
std_srvs/srv/SetBool "{data: false}".

The description is built by marine_gnc.runs.use_cases.generate_launch_description, which
imports launch and launch_ros (test/system/test_launch_files.py checks it without them).
"""

from marine_gnc.runs.use_cases import generate_launch_description as _use_case


def generate_launch_description():
    """The launch description of use case rrd_waves."""
    return _use_case('rrd_waves')
