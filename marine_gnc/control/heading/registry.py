"""The heading laws in the order of the README table: importing this module registers them.

Each law module registers its class with ``@HEADING_LAWS.register``
(:data:`marine_gnc.control.heading.base.HEADING_LAWS`); the imports below fix the order of
:data:`HEADING_LAWS` (the node's ``law`` choices). Nothing in
:mod:`marine_gnc.control.heading` imports this module except the package's ``__init__``.
Adding a law: its module, plus one import line here.
"""

from __future__ import annotations

import math

from marine_gnc.control.heading.base import HEADING_LAWS, HeadingLaw, HeadingModel, _build_law
from marine_gnc.control.heading.pid import HeadingPIDLaw
from marine_gnc.control.heading.lq import HeadingLQLaw
from marine_gnc.control.heading.fl import FeedbackLinearizationLaw
from marine_gnc.control.heading.backstepping import HeadingBacksteppingLaw
from marine_gnc.control.heading.sliding_mode import SlidingModeEigenLaw, SlidingModeLaw
from marine_gnc.control.heading.los_backstepping import HeadingLosBacksteppingLaw

__all__ = ['HEADING_LAWS', 'LAWS', 'make_heading_law', 'HeadingPIDLaw', 'HeadingLQLaw',
           'FeedbackLinearizationLaw', 'HeadingBacksteppingLaw', 'SlidingModeLaw',
           'SlidingModeEigenLaw', 'HeadingLosBacksteppingLaw']

#: Heading laws on a :class:`HeadingModel` (what :func:`make_heading_law` builds).
LAWS = tuple(n for n, cls in HEADING_LAWS.items() if issubclass(cls, HeadingLaw))


def make_heading_law(name: str, model: HeadingModel, delta_max: float,
                     delta_rate_max: float = math.inf, **params) -> HeadingLaw:
    """Build heading law ``name`` (one of :data:`LAWS`) from its design parameters.

    Raises
    ------
    ValueError
        Unknown law, bad parameter, or a design that fails (the reason is in the message).
    """
    if name not in LAWS:
        raise ValueError(f'unknown heading law {name!r}; one of {list(LAWS)}')
    return _build_law(HEADING_LAWS[name], model, delta_max, delta_rate_max, **params)
