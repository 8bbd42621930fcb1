"""The registry of the DP laws: one :class:`marine_gnc.params.Registry` ``DP``.

Each law module lists its law classes in ``DP_LAWS``; every class has a ``name``, a
``summary`` (for the ``law`` parameter's description), its node parameters ``PARAMS``
(:class:`marine_gnc.params.ParamSpec`), ``from_params(vessel, values)`` and
``continue_from(old, psi)`` (bumpless take-over). This module imports the law modules below
and registers their laws in this order, which is the order the ``dp_controller`` node offers
them in. The law modules never import this one, so there is no import circle;
:func:`marine_gnc.control.dp.make_law` imports it when called.

Adding a law: its module (the class and ``DP_LAWS``), its test, and one line in
``_MODULES``.
"""

from __future__ import annotations

import importlib

from marine_gnc.control.dp import DPLaw
from marine_gnc.params import Registry

#: the DP laws by name
REGISTRY = Registry('DP')

#: the modules whose ``DP_LAWS`` are registered, in this order (one line per module)
_MODULES = (
    'marine_gnc.control.dp',              # pid, lqr
    'marine_gnc.control.dp_nonlinear',    # pd_bias, backstepping, backstepping_accel, wopc
    'marine_gnc.control.dp_fl_ned',       # fl_ned
    'marine_gnc.control.dp_fl_body',      # fl_body
    'marine_gnc.control.dp_adaptive_fl',  # adaptive_fl
    'marine_gnc.control.dp_wohc',         # wohc
)

for _module in _MODULES:
    for _cls in importlib.import_module(_module).DP_LAWS:
        REGISTRY.register(_cls)


def make_law(name: str, vessel, **kw) -> DPLaw:
    """Build the law called ``name`` for a vessel model (``cls.from_vessel(vessel, **kw)``).

    Raises
    ------
    ValueError
        Unknown name (the message lists the known ones) or a failing design.
    """
    return REGISTRY[name].from_vessel(vessel, **kw)


def build_law(vessel, values: dict) -> DPLaw:
    """The law ``values['law']`` from node parameter values (:meth:`DPLaw.from_params`)."""
    return REGISTRY[values['law']].from_params(vessel, values)
