"""Input bounds of every subscription: bytes, sequence lengths and string lengths.

A serialized input larger than :func:`byte_bound` is refused before it is deserialized
(:meth:`marine_gnc.nodes.gnc_node.GncNode.create_subscription`); a deserialized one with a
sequence or a string longer than its bound is refused before its callback runs
(:func:`bound_check`).
"""

from __future__ import annotations

import importlib
from operator import attrgetter
from typing import Any, Callable

#: Largest serialized input any subscription takes (bytes); refused before deserialization.
MAX_MESSAGE_BYTES = 1 << 20
#: Per type: a larger byte bound (a route of MAX_PATH_POSES poses).
MESSAGE_BYTES = {'nav_msgs/Path': 4 << 20}
#: Longest string field (characters: frame ids, names, diagnostic texts).
MAX_STRING = 4096
#: Longest sequence field (elements), unless SEQUENCE_BOUNDS says otherwise.
MAX_SEQUENCE = 10_000
#: Poses of a route (nav_msgs/Path on guidance/waypoints).
MAX_PATH_POSES = 10_000
#: Actuators of one command (sensor_msgs/JointState name/position/velocity/effort).
MAX_JOINTS = 256
#: (type, field) -> largest length of that sequence field.
SEQUENCE_BOUNDS = {
    ('sensor_msgs/JointState', 'name'): MAX_JOINTS,
    ('sensor_msgs/JointState', 'position'): MAX_JOINTS,
    ('sensor_msgs/JointState', 'velocity'): MAX_JOINTS,
    ('sensor_msgs/JointState', 'effort'): MAX_JOINTS,
    ('nav_msgs/Path', 'poses'): MAX_PATH_POSES,
    ('diagnostic_msgs/DiagnosticArray', 'status'): 1000,
    ('diagnostic_msgs/DiagnosticStatus', 'values'): 1000,
}
#: msg_type -> its bound check (:func:`bound_check`)
_CHECKS: dict = {}


def type_name(msg_type) -> str:
    """``pkg/Type`` of a message class."""
    return f'{msg_type.__module__.split(".")[0]}/{msg_type.__name__}'


def _message_class(name: str):
    """The message class of a ``pkg/Type`` field type."""
    pkg, _, typ = name.partition('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), typ)


def _field_checks(msg_type, prefix: tuple = (), depth: int = 0) -> list:
    """(attribute path, kind, bound, label) of every string and sequence field of
    ``msg_type`` and of its nested (non-sequence) messages."""
    tname = type_name(msg_type)
    out = []
    for fname, ftype in msg_type.get_fields_and_field_types().items():
        path = prefix + (fname,)
        label = '.'.join(path)
        if ftype.startswith('sequence<'):
            bound = SEQUENCE_BOUNDS.get((tname, fname), MAX_SEQUENCE)
            out.append((path, 'sequence', bound, label))
        elif ftype in ('string', 'wstring') or ftype.startswith(('string<', 'wstring<')):
            out.append((path, 'string', MAX_STRING, label))
        elif '/' in ftype and '[' not in ftype and depth < 4:
            out += _field_checks(_message_class(ftype), path, depth + 1)
    return out


def bound_check(msg_type) -> Callable[[Any], str | None] | None:
    """Function msg -> reason to refuse a deserialized input that exceeds a bound (a
    sequence longer than its :data:`SEQUENCE_BOUNDS` / :data:`MAX_SEQUENCE`, a string longer
    than :data:`MAX_STRING`) or None; None for a type without string or sequence fields.
    Built once per type (a subscription takes it when it is created)."""
    if msg_type in _CHECKS:
        return _CHECKS[msg_type]
    tname = type_name(msg_type)
    fields = [(attrgetter(label), bound, 'elements' if kind == 'sequence' else 'characters',
               label) for _, kind, bound, label in _field_checks(msg_type)]

    def check(msg: Any) -> str | None:
        for get, bound, unit, label in fields:
            n = len(get(msg))
            if n > bound:
                return f'{label} has {n} {unit}, above the bound {bound} of {tname}'
        return None
    _CHECKS[msg_type] = check if fields else None
    return _CHECKS[msg_type]


def input_bound_reason(msg: Any, msg_type) -> str | None:
    """Reason to refuse a deserialized input that exceeds a bound (:func:`bound_check`),
    else None."""
    check = bound_check(msg_type)
    return check(msg) if check is not None else None


def byte_bound(msg_type) -> int:
    """Largest serialized size of ``msg_type`` a subscription takes (bytes)."""
    return MESSAGE_BYTES.get(type_name(msg_type), MAX_MESSAGE_BYTES)
