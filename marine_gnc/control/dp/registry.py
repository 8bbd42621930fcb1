"""The registry of the DP laws: one :class:`marine_gnc.core.params.Registry` ``DP``.

Every law class has a ``name``, a ``summary`` (for the ``law`` parameter's description), its
node parameters ``PARAMS`` (:class:`marine_gnc.core.params.ParamSpec`), ``from_params(vessel,
values)`` and ``continue_from(old, psi)`` (bumpless take-over). This module imports the law
classes and registers them below with ``REGISTRY.register`` (the decorator of the other
families, applied here), one line per law, in the order the ``dp_controller`` node offers
them. No law module imports this one, so there is no import circle (see
:mod:`marine_gnc.control.dp`).

Adding a law: its module (the class), its test, and one registration line here (with its
import).
"""

from __future__ import annotations

from marine_gnc.control.dp.adaptive_fl import AdaptiveFLLaw
from marine_gnc.control.dp.base import DPLaw
from marine_gnc.control.dp.fl_body import FLBodyLaw
from marine_gnc.control.dp.fl_ned import FLNedLaw
from marine_gnc.control.dp.lqr import LQLaw
from marine_gnc.control.dp.nonlinear import (BacksteppingAccelLaw, BacksteppingLaw, PDBiasLaw,
                                             WOPCLaw)
from marine_gnc.control.dp.pid import PIDLaw
from marine_gnc.control.dp.wohc import WOHCLaw
from marine_gnc.core.params import Registry

#: the DP laws by name, in the order the node offers them (one line per law)
REGISTRY = Registry('DP')
REGISTRY.register(PIDLaw)                  # pid
REGISTRY.register(LQLaw)                   # lqr
REGISTRY.register(PDBiasLaw)               # pd_bias
REGISTRY.register(BacksteppingLaw)         # backstepping
REGISTRY.register(BacksteppingAccelLaw)    # backstepping_accel
REGISTRY.register(WOPCLaw)                 # wopc
REGISTRY.register(FLNedLaw)                # fl_ned
REGISTRY.register(FLBodyLaw)               # fl_body
REGISTRY.register(AdaptiveFLLaw)           # adaptive_fl
REGISTRY.register(WOHCLaw)                 # wohc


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
