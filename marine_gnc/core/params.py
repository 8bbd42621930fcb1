"""Parameter specifications and law registries (pure Python, no rclpy).

A law (or any configurable core object) declares its parameters once, as :class:`ParamSpec`
rows: name, default, description, unit, range, choices and a validator. From these

- a node declares its ROS parameters (``GncNode.declare_spec``: descriptor, range, the same
  validation on ``ros2 param set`` and at start-up),
- the loop core validates a set of values (:func:`check_values`) without ROS,
- the README/doc parameter tables are generated (:func:`spec_table`).

A :class:`Registry` holds one law family (DP, heading, depth, RRD): each law class is
registered under its name and declares ``PARAMS`` (its own specs) and ``from_params``. The
node offers ``law`` = one of the registry's names and the union of the laws' parameters.
Adding a law is then one module (the class, ``@REGISTRY.register``) plus its test, and one
import line in the family's registration module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import re
from typing import Any, Callable, Iterable

import yaml

Validator = Callable[[Any], 'str | None']


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: what a node declares and what the core checks.

    Attributes
    ----------
    name : str
        Parameter name, dotted per law family (``pid.wn``).
    default : Any
        Default value; its type is the parameter's type (float, int, bool, str, list).
    description : str
        One line for ``ros2 param describe`` and the doc tables.
    unit : str
        SI unit (or '' for none), shown in the doc tables.
    lo, hi : float or None
        Inclusive range of a number (the ROS descriptor's range).
    choices : tuple or None
        Allowed values of a string parameter.
    validator : callable or None
        Returns a reason (str) to refuse a value, or None.
    read_only : bool
        Fixed after start-up.
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    validator: Validator | None = field(default=None, compare=False)
    read_only: bool = False

    def check(self, value: Any) -> str | None:
        """Reason to refuse ``value`` (None: accepted)."""
        if self.choices is not None and value not in self.choices:
            return f'must be one of {list(self.choices)}, got {value!r}'
        if isinstance(value, float) and not math.isfinite(value):
            return f'must be finite, got {value}'
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.lo is not None and value < self.lo:
                return f'{value} is below the range [{self.lo}, {self.hi}]'
            if self.hi is not None and value > self.hi:
                return f'{value} is above the range [{self.lo}, {self.hi}]'
        if isinstance(value, (list, tuple)) and value and isinstance(value[0], float):
            if not all(math.isfinite(float(v)) for v in value):
                return 'must be finite'
        if self.validator is not None:
            return self.validator(value)
        return None


def n_values(n: tuple[int, ...], positive: bool = False, nonneg: bool = False,
             hi: Iterable[float] | None = None, unit: str = '',
             negative: bool = False) -> Validator:
    """Validator: a list with one of the lengths ``n`` (and positive / non-negative values;
    ``hi``: each value at most its entry, a physical range; ``negative``: negative values,
    e.g. stable poles)."""
    top = None if hi is None else [float(x) for x in hi]

    def check(v):
        if len(v) not in n:
            return f'needs {" or ".join(map(str, n))} values, got {len(v)}'
        if positive and min(v) <= 0:
            return 'values must be positive'
        if nonneg and min(v) < 0:
            return 'values must be non-negative'
        if negative and max(v) >= 0:
            return 'values must be negative (stable poles)'
        if top is not None and any(x > b for x, b in zip(v, top)):
            shown = ', '.join(f'{b:.6g}' for b in top)
            return f'values must be at most [{shown}]{" " + unit if unit else ""}'
        return None
    return check


def ordered_windows(v) -> str | None:
    """Validator of a list of [start1, end1, start2, end2, ...] windows (s): pairs of finite,
    non-negative times, each end not before its start."""
    if len(v) % 2:
        return 'needs pairs of start, end'
    for k in range(0, len(v), 2):
        a, b = float(v[k]), float(v[k + 1])
        if not (math.isfinite(a) and math.isfinite(b)) or a < 0.0:
            return f'window {k // 2 + 1} [{a}, {b}]: times must be finite and non-negative'
        if b < a:
            return f'window {k // 2 + 1} [{a}, {b}]: its end is before its start'
    return None


def check_values(specs: Iterable[ParamSpec], values: dict) -> str | None:
    """First reason to refuse one of ``values`` (keyed by spec name), or None."""
    for s in specs:
        if s.name in values:
            reason = s.check(values[s.name])
            if reason:
                return f'{s.name}: {reason}'
    return None


def defaults(specs: Iterable[ParamSpec]) -> dict:
    """{name: default} of ``specs``."""
    return {s.name: s.default for s in specs}


class Registry:
    """The laws of one family by name, each a class with ``name``, ``PARAMS`` and
    ``from_params(context, values)``.

    Parameters
    ----------
    family : str
        What the laws control (``DP``, ``heading``), for error messages.
    """

    def __init__(self, family: str):
        self.family = family
        self._laws: dict[str, type] = {}

    def register(self, cls: type) -> type:
        """Class decorator: add ``cls`` under ``cls.name`` (a name may be taken once)."""
        if not getattr(cls, 'name', ''):
            raise ValueError(f'{cls.__name__}: a registered {self.family} law needs a name')
        if cls.name in self._laws and self._laws[cls.name] is not cls:
            raise ValueError(f'{self.family} law "{cls.name}" is registered twice')
        self._laws[cls.name] = cls
        return cls

    def names(self) -> tuple[str, ...]:
        """Registered law names, in registration order."""
        return tuple(self._laws)

    def __contains__(self, name: str) -> bool:
        return name in self._laws

    def __getitem__(self, name: str) -> type:
        try:
            return self._laws[name]
        except KeyError:
            raise ValueError(f'unknown {self.family} law "{name}"; known: '
                             f'{", ".join(self._laws)}') from None

    def items(self):
        return self._laws.items()

    def specs(self) -> list[ParamSpec]:
        """Every law's parameters, each name once (laws may share a group, e.g. ``pid.*``)."""
        seen: dict[str, ParamSpec] = {}
        for cls in self._laws.values():
            for s in getattr(cls, 'PARAMS', ()):
                seen.setdefault(s.name, s)
        return list(seen.values())

    def keys_of(self, name: str) -> tuple[str, ...]:
        """The parameter names law ``name`` is built from."""
        return tuple(s.name for s in getattr(self[name], 'PARAMS', ()))


def format_value(v: Any) -> str:
    """A parameter value as the doc tables show it."""
    if isinstance(v, float):
        return f'{v:.6g}'
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(format_value(x) for x in v) + ']'
    if isinstance(v, str):
        return f'`{v}`' if v else '""'
    return str(v).lower() if isinstance(v, bool) else str(v)


def spec_table(specs: Iterable[ParamSpec]) -> str:
    """Markdown table of parameter specs (name, default, unit, range, description)."""
    rows = ['| parameter | default | unit | range | description |', '|---|---|---|---|---|']
    for s in specs:
        rng = ''
        if s.lo is not None or s.hi is not None:
            rng = f'{format_value(s.lo) if s.lo is not None else ""} .. ' \
                  f'{format_value(s.hi) if s.hi is not None else ""}'
        elif s.choices:
            rng = ', '.join(map(str, s.choices))
        desc = s.description.replace('|', '/') + (' (read-only)' if s.read_only else '')
        rows.append(f'| `{s.name}` | {format_value(s.default)} | {s.unit} | {rng} | {desc} |')
    return '\n'.join(rows)


# --------------------------------------------------------------------------- value sources
def _node_pattern(key: str) -> str:
    """The regular expression of a parameter file's node section key (rcl's rules: ``/**``
    any namespaces, ``*`` one token; a key without a leading ``/`` is from the root)."""
    key = key if key.startswith('/') else '/' + key
    out = ''
    for tok in key.strip('/').split('/'):
        out += '(/[^/]+)*' if tok == '**' else '/' + re.escape(tok).replace(r'\*', '[^/]+')
    return out or '/'


def _flat_names(d: dict, prefix: str = '') -> set[str]:
    """Dotted names of a nested ``ros__parameters`` mapping (``a: {b: 1}``: ``a.b``)."""
    out: set[str] = set()
    for k, v in d.items():
        out |= _flat_names(v, f'{prefix}{k}.') if isinstance(v, dict) else {f'{prefix}{k}'}
    return out


def parameter_source(argv: list[str], node: str, name: str) -> str | None:
    """Where parameter ``name`` of node ``node`` (fully qualified, ``/v1/allocation``) got
    its value on a ROS command line: the path of the ``--params-file`` whose section for
    the node sets it, or ``-p NAME:=VALUE``, the last one in command-line order (rcl applies
    them in that order); None when neither sets it (or a file cannot be read: rcl would
    have refused it before any node started).
    """
    node_name = node.rpartition('/')[2]
    found = None
    for flag, value in zip(argv, argv[1:]):
        if flag == '--params-file':
            try:
                with open(value, encoding='utf-8') as f:
                    data = yaml.safe_load(f) or {}
            except (OSError, yaml.YAMLError):
                continue
            for key, section in (data.items() if isinstance(data, dict) else ()):
                params = section.get('ros__parameters') if isinstance(section, dict) else None
                if isinstance(params, dict) and name in _flat_names(params) and \
                        re.fullmatch(_node_pattern(str(key)), node):
                    found = value
        elif flag in ('-p', '--param') and value.partition(':=')[0] in (
                name, f'{node_name}:{name}'):
            found = f'-p {value}'
    return found
