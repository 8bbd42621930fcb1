"""Strict JSON output: no NaN or Infinity in any file the package writes (no ROS here).

Python's ``json`` writes ``NaN`` and ``Infinity``, which strict parsers (RFC 8259,
JavaScript's ``JSON.parse``, ``jq``, ``json.loads(..., parse_constant=...)`` that raises)
reject. :func:`strict` replaces every non-finite float with ``null`` and puts the reason
beside it as ``<key>_reason`` (an absent figure says why it is absent: e.g. no observer
sample after ``observer_start``); numpy scalars and arrays become plain numbers and lists.
:func:`dump` and :func:`dumps` write with ``allow_nan=False``, so a value that slipped
through is an error at writing, never a file no one can read.
"""

from __future__ import annotations

import json
import math
from typing import IO, Any, Callable

#: the reason of a non-finite figure without a more specific one
DEFAULT_REASONS = {'nan': 'not computable: no samples to compute it from',
                   'inf': 'not finite (infinite)'}

Reason = Callable[[tuple], 'str | None']


def _non_finite(v: Any) -> str | None:
    """'nan' / 'inf' for a non-finite float (numpy too), else None."""
    try:
        if isinstance(v, (bool, int, str)) or v is None:
            return None
        f = float(v)
    except (TypeError, ValueError):
        return None
    if math.isnan(f):
        return 'nan'
    return 'inf' if math.isinf(f) else None


def strict(obj: Any, reason: Reason | None = None, path: tuple = ()) -> Any:
    """A copy of ``obj`` that strict JSON holds: non-finite floats -> None with a
    ``<key>_reason`` beside them in a dict (``reason(path)`` or a default), numpy values
    -> Python numbers and lists.

    Parameters
    ----------
    obj : Any
        dicts, lists, tuples, numbers (numpy included), strings, bools, None.
    reason : callable, optional
        ``reason(path) -> str | None``: why the figure at ``path`` (the keys leading to it)
        is absent; None falls back to :data:`DEFAULT_REASONS`.
    path : tuple
        The keys leading to ``obj`` (for ``reason``).
    """
    if isinstance(obj, dict):
        out: dict = {}
        for k, v in obj.items():
            out[k] = strict(v, reason, path + (k,))
            kind = _non_finite(v)
            if kind and f'{k}_reason' not in obj:
                out[f'{k}_reason'] = (reason(path + (k,)) if reason else None) or \
                    DEFAULT_REASONS[kind]
        return out
    if isinstance(obj, (list, tuple)):
        return [strict(v, reason, path + (i,)) for i, v in enumerate(obj)]
    if hasattr(obj, 'tolist') and not isinstance(obj, (str, bytes)):   # numpy array/scalar
        return strict(obj.tolist(), reason, path)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def dumps(obj: Any, reason: Reason | None = None, **kwargs) -> str:
    """:func:`json.dumps` of :func:`strict` ``(obj)`` (``allow_nan=False``)."""
    return json.dumps(strict(obj, reason), allow_nan=False, **kwargs)


def dump(obj: Any, fp: IO[str], reason: Reason | None = None, **kwargs) -> None:
    """:func:`json.dump` of :func:`strict` ``(obj)`` (``allow_nan=False``)."""
    json.dump(strict(obj, reason), fp, allow_nan=False, **kwargs)


def loads_strict(text: str) -> Any:
    """``json.loads`` that refuses NaN / Infinity (ValueError naming the constant)."""
    def refuse(name: str):
        raise ValueError(f'non-standard JSON constant {name}')
    return json.loads(text, parse_constant=refuse)
