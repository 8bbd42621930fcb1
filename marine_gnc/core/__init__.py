"""The lowest layer: no ROS, nothing of marine_gnc imported from above.

``params`` (ParamSpec, Registry), ``config`` (YAML files and their errors), ``validation``
(the input checks every module shares), ``names`` (topic names and frames), ``frames`` and
``kinematics`` (Fossen Ch. 2 conversions), ``jsonout`` (strict JSON).
"""
