"""Container ship heading and speed autopilot.

    ros2 launch marine_gnc container_autopilot.launch.py law:=lq
    ros2 launch marine_gnc container_autopilot.launch.py namespace:=vessel2   # own clock

Nodes: simulator, autopilot, with the parameter file config/params/container_autopilot.yaml
(the scenario runner starts the same nodes from the same file:
config/scenarios/container_autopilot.yaml).
Arguments (defaults): namespace:="", vessel:=container_ship, law:=pid, real_time_factor:=1.0,
lockstep:=false, params_file:=<share>/config/params/container_autopilot.yaml.
    law: pid | lq | feedback_linearization | backstepping | sliding_mode | sliding_mode_eigen |
        los_backstepping
Every node is required: one that fails (a refused parameter) ends the launch at ERROR with exit
code 1, as a refused argument does before any node starts.
Then: ros2 topic pub --once autopilot/heading std_msgs/msg/Float64
"{data: 0.35}".

The description is built by marine_gnc.runs.use_cases.generate_launch_description, which
imports launch and launch_ros (test/system/test_launch_files.py checks it without them).
"""

from marine_gnc.runs.use_cases import generate_launch_description as _use_case


def generate_launch_description():
    """The launch description of use case container_autopilot."""
    return _use_case('container_autopilot')
