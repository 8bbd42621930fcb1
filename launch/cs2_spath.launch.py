"""CyberShip II S-path (13.3.12): enclosure LOS + LOS backstepping.

    ros2 launch marine_gnc cs2_spath.launch.py
    ros2 launch marine_gnc cs2_spath.launch.py namespace:=vessel2   # a second vessel, own clock

Nodes: simulator, los_guidance, autopilot, with the parameter file config/params/cs2_spath.yaml
(the scenario runner starts the same nodes from the same file:
config/scenarios/cs2_spath_nodes.yaml).
Arguments (defaults): namespace:="", vessel:=cybership2_nominal, method:=enclosure,
law:=los_backstepping, real_time_factor:=1.0, lockstep:=false,
params_file:=<share>/config/params/cs2_spath.yaml.
    method: lookahead | enclosure | ilos
    law: pid | lq | feedback_linearization | backstepping | sliding_mode | sliding_mode_eigen |
        los_backstepping
Every node is required: one that fails (a refused parameter) ends the launch at ERROR with exit
code 1, as a refused argument does before any node starts.
Then publish the 8 waypoints of config/scenarios/cs2_spath.yaml on
guidance/waypoints.

The description is built by marine_gnc.runs.use_cases.generate_launch_description, which
imports launch and launch_ros (test/system/test_launch_files.py checks it without them).
"""

from marine_gnc.runs.use_cases import generate_launch_description as _use_case


def generate_launch_description():
    """The launch description of use case cs2_spath."""
    return _use_case('cs2_spath')
