"""Runs: the scenario format and its evaluation (:mod:`.scenario`), the figures, plots and
report of a recorded run (:mod:`.analysis`), the loops in one process without ROS
(:mod:`.dp_stack`) and the command-line tools' argument parser (:mod:`.cli`). Pure Python,
no rclpy."""
