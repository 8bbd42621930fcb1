"""Dynamic positioning (DP) control laws in surge, sway and yaw (pure numpy/scipy, no ROS).

The package, by layer (each module imports only those above it):

- :mod:`~marine_gnc.control.dp.base`: what the laws share: the :class:`DPLaw` interface
  (input checks, feedforward, saturation, anti-windup, bumpless transfer) and the gain and
  input helpers;
- one module per law family, each importing ``base`` (and the family it extends):
  :mod:`~marine_gnc.control.dp.pid` (``pid``, nonlinear MIMO PID 12.2.10, with its pole
  placement and closed-loop design check), :mod:`~marine_gnc.control.dp.lqr` (``lqr``,
  (13.153)-(13.177)), :mod:`~marine_gnc.control.dp.nonlinear` (``pd_bias``,
  ``backstepping``, ``backstepping_accel``, ``wopc``), :mod:`~marine_gnc.control.dp.fl_ned`,
  :mod:`~marine_gnc.control.dp.fl_body`, :mod:`~marine_gnc.control.dp.adaptive_fl`,
  :mod:`~marine_gnc.control.dp.wohc`;
- :mod:`~marine_gnc.control.dp.registry`: ``REGISTRY`` (``Registry('DP')``),
  :func:`~marine_gnc.control.dp.registry.make_law` and
  :func:`~marine_gnc.control.dp.registry.build_law`. It imports the law classes and
  registers each with ``REGISTRY.register`` (the decorator the other families use on their
  classes, applied here: one registration line per law).

Registration scheme, and why: the registry lives in ``registry.py`` and no law module
imports it, so there is no import circle, and the registration order (the order of the
node's ``law`` choices, of its parameters and of the generated docs) is the order of the lines
in ``registry.py``, whichever law module a caller imports first. (A decorator on each class
would register the laws in import order, which a test importing one law module first would
change.)

Adding a DP law: its module (the class, a :class:`DPLaw` with ``name``, ``summary``,
``PARAMS``, ``from_vessel`` and ``from_params``), its test, and one registration line in
``registry.py``. The lists of laws in the README, the node's docstring and the launch file
follow the registry (``test/system/test_law_lists.py``).

This package's ``__init__`` imports nothing: import the module you need.
"""
