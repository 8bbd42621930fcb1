"""Per-craft defaults of the nodes: what a user gets with only ``vessel:=<craft>`` (no rclpy).

A vessel YAML (``config/vessels/<craft>.yaml``) may carry a ``defaults`` section with one
mapping per node, each value with its source::

    defaults:
      los_guidance:
        ship_lengths: {acceptance_radius: 1.0}   # in ship lengths L (main.L)
        speed: 0.1                               # m/s
      autopilot:
        law: los_backstepping

Keys are the node's parameter names; ``ship_lengths`` gives length parameters as multiples
of the craft's length ``main.L``. What a section does not give follows the node's rule
(:func:`marine_gnc.loops.guidance.guidance_specs`,
:func:`marine_gnc.loops.autopilot.base_specs`). Explicit parameters still override every
default: these only replace the ``default`` of the node's :class:`ParamSpec` rows.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Iterable

from marine_gnc.core.config import ConfigError, Section, load_yaml, resolve
from marine_gnc.core.params import ParamSpec

#: top-level key of the per-craft section in a vessel YAML
SECTION = 'defaults'
#: key of the length parameters given in ship lengths
SHIP_LENGTHS = 'ship_lengths'


def vessel_data(vessel: str) -> tuple[str, dict]:
    """(path, mapping) of the vessel YAML ``vessel`` (ConfigError on the ``vessel``
    parameter when there is none)."""
    try:
        path = resolve('vessels', vessel)
    except ConfigError as exc:
        raise ConfigError('<parameters>', 'vessel', exc.reason) from exc
    return str(path), load_yaml(path)


def craft_length(vessel: str) -> float:
    """Length L (m) of ``vessel`` (``main.L`` of its YAML)."""
    path, data = vessel_data(vessel)
    return Section(data, path).sub('main').number('L', positive=True)


def node_section(vessel: str, node: str) -> tuple[str, dict]:
    """(path, mapping) of ``defaults.<node>`` of the vessel YAML (empty when absent)."""
    path, data = vessel_data(vessel)
    sec = data.get(SECTION) or {}
    if not isinstance(sec, dict):
        raise ConfigError(path, SECTION, 'must be a mapping of node names')
    out = sec.get(node) or {}
    if not isinstance(out, dict):
        raise ConfigError(path, f'{SECTION}.{node}', 'must be a mapping of parameters')
    return path, out


def with_defaults(specs: Iterable[ParamSpec], values: dict, path: str,
                  key: str) -> list[ParamSpec]:
    """``specs`` with the defaults ``values`` (by name) swapped in, each checked against its
    spec (ConfigError names file and ``key.<name>``); a name that is no spec is refused."""
    specs = list(specs)
    names = {s.name for s in specs}
    for name in values:
        if name not in names:
            raise ConfigError(path, f'{key}.{name}', f'not a parameter of this node; '
                              f'known: {", ".join(sorted(names))}')
    out = []
    for s in specs:
        if s.name in values:
            v = values[s.name]
            if isinstance(s.default, float) and isinstance(v, int) and \
                    not isinstance(v, bool):
                v = float(v)
            if type(v) is not type(s.default):
                raise ConfigError(path, f'{key}.{s.name}', f'must be a '
                                  f'{type(s.default).__name__}, got {v!r}')
            reason = s.check(v)
            if reason:
                raise ConfigError(path, f'{key}.{s.name}', reason)
            s = replace(s, default=v)
        out.append(s)
    return out
