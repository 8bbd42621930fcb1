"""Container ship on a route: LOS guidance + autopilot.

    ros2 launch marine_gnc container_route.launch.py method:=ilos
    ros2 launch marine_gnc container_route.launch.py namespace:=vessel2   # own clock

Nodes: simulator, los_guidance, autopilot, with the parameter file
config/params/container_route.yaml (the scenario runner starts the same nodes from the same
file: config/scenarios/container_route_nodes.yaml).
Arguments (defaults): namespace:="", vessel:=container_ship, method:=lookahead, law:=pid,
real_time_factor:=1.0, lockstep:=false,
params_file:=<share>/config/params/container_route.yaml.
    method: lookahead | enclosure | ilos
    law: pid | lq | feedback_linearization | backstepping | sliding_mode | sliding_mode_eigen |
        los_backstepping
Every node is required: one that fails (a refused parameter) ends the launch at ERROR with exit
code 1, as a refused argument does before any node starts.
Then publish the route on guidance/waypoints (nav_msgs/Path in map_ned,
any reliable QoS).

The description is built by marine_gnc.runs.use_cases.generate_launch_description, which
imports launch and launch_ros (test/system/test_launch_files.py checks it without them).
"""

from marine_gnc.runs.use_cases import generate_launch_description as _use_case


def generate_launch_description():
    """The launch description of use case container_route."""
    return _use_case('container_route')
