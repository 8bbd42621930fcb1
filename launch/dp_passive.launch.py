"""DP with the passive observer (13.3.9: pd_bias with bias feedforward).

    ros2 launch marine_gnc dp_passive.launch.py
    ros2 launch marine_gnc dp_passive.launch.py namespace:=vessel2   # a second vessel, own clock

Nodes: simulator, passive_observer, dp_controller, allocation, with the parameter file
config/params/dp_passive.yaml (the scenario runner starts the same nodes from the same file:
config/scenarios/separation_principle.yaml).
Arguments (defaults): namespace:="", vessel:=supply_vessel, law:=pd_bias,
real_time_factor:=1.0, lockstep:=false, params_file:=<share>/config/params/dp_passive.yaml.
    law: pid | lqr | pd_bias | backstepping | backstepping_accel | wopc | fl_ned | fl_body |
        adaptive_fl | wohc
Every node is required: one that fails (a refused parameter) ends the launch at ERROR with exit
code 1, as a refused argument does before any node starts.
Then publish a setpoint on dp/setpoint (README).

The description is built by marine_gnc.runs.use_cases.generate_launch_description, which
imports launch and launch_ros (test/system/test_launch_files.py checks it without them).
"""

from marine_gnc.runs.use_cases import generate_launch_description as _use_case


def generate_launch_description():
    """The launch description of use case dp_passive."""
    return _use_case('dp_passive')
