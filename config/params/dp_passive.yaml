# DP with the passive observer (Fossen Section 11.4.1) and pd_bias (13.452) with bias
# feedforward, no integral action: the Section 13.3.9 experiment (separation principle) on
# the supply vessel of Example 13.4.
#   ros2 launch marine_gnc dp_passive.launch.py
#   scenario separation_principle                          (its wind and wave steps)
/**:
  ros__parameters:
    vessel: supply_vessel
/**/simulator:
  ros__parameters:
    publish_clock: true
/**/passive_observer:
  ros__parameters:
    use_sim_time: true
/**/dp_controller:
  ros__parameters:
    use_sim_time: true
    law: pd_bias
    bias_feedforward: true
/**/allocation:
  ros__parameters:
    use_sim_time: true
