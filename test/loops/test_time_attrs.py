"""Issue 28 item 4: a time jump resets the attributes each loop class *declares*.

Until issue 28 ``Loop.clear_time`` found the attributes to reset by their name: node-clock
times ``*_received`` and ``started`` were set to the jump's time, stamps ``*_stamp``,
``*_since``, ``stamp_*`` and ``t_*`` put back to their value at construction, so renaming
an attribute silently changed what a time jump did. Each loop class now lists them in
``CLOCK_ATTRS`` and ``TIME_ATTRS`` (collected along the MRO). This test holds the old
rule as the reference: for every loop class in the package, the attributes its methods
assign whose names the rule matched are exactly the declared ones, so the declared lists
reset what the rule reset (the three names below excepted: the rule matched them but they
never hold a time, so it never reset them).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import math
from pathlib import Path
import re
import textwrap

import pytest

from marine_gnc.loops.base import declared, Loop

PKG = Path(__file__).resolve().parents[2] / 'marine_gnc'

#: the naming rule of the loop core before issue 28
CLOCK_SUFFIXES, CLOCK_NAMES = ('_received',), ('started',)
STAMP_SUFFIXES, STAMP_PREFIXES = ('_stamp', '_since'), ('stamp_', 't_')

#: (class, attribute) the rule matched that hold no time (a list, a bool flag): the rule
#: skipped them by their value, so they are not declared
NOT_TIMES = {('GuidanceLoop', '_received'), ('AutopilotLoop', 'started'),
             ('DPControlLoop', 'started')}


def _old_clock(name: str) -> bool:
    return name.endswith(CLOCK_SUFFIXES) or name in CLOCK_NAMES


def _old_stamp(name: str) -> bool:
    return name.endswith(STAMP_SUFFIXES) or name.startswith(STAMP_PREFIXES)


def _loop_classes() -> list[type]:
    """Every Loop subclass of the package: the modules that define a class on a loop base
    are imported (the node shells, which need rclpy, define none)."""
    for path in sorted(PKG.rglob('*.py')):
        if 'nodes' in path.parts:
            continue
        if re.search(r'^class \w+\([^)]*Loop\b', path.read_text(), re.M):
            rel = path.relative_to(PKG.parent).with_suffix('')
            importlib.import_module('.'.join(rel.parts))
    out, todo = [], [Loop]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub.__module__.startswith('marine_gnc.'):
                out.append(sub)
                todo.append(sub)
    return out


def _assigned(cls: type) -> set[str]:
    """Names of the ``self.<name>`` attributes the class's own methods assign."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            targets = [node.target]
        else:
            continue
        while targets:
            t = targets.pop()
            if isinstance(t, (ast.Tuple, ast.List)):
                targets += t.elts
            elif isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) \
                    and t.value.id == 'self':
                names.add(t.attr)
    return names


LOOPS = _loop_classes()


def test_every_loop_class_is_found():
    names = {c.__name__ for c in LOOPS}
    assert names >= {'ObserverLoop', 'DPControlLoop', 'AllocationLoop', 'AutopilotLoop',
                     'GuidanceLoop', 'RRDLoop', 'PlantLoop', 'VesselPlantLoop',
                     'CraftPlantLoop', 'MarkerScene'}


@pytest.mark.parametrize('cls', LOOPS, ids=[c.__name__ for c in LOOPS])
def test_declared_time_attributes_are_the_old_naming_rules(cls):
    assigned = set()
    for c in cls.__mro__:
        if c is not Loop and isinstance(c, type) and issubclass(c, Loop):
            assigned |= {n for n in _assigned(c) if (c.__name__, n) not in NOT_TIMES}
    assert declared(cls, 'TIME_ATTRS') == {n for n in assigned if _old_stamp(n)}
    assert declared(cls, 'CLOCK_ATTRS') == {n for n in assigned if _old_clock(n)}


class _Probe(Loop):
    TIME_ATTRS = ('prev',)
    CLOCK_ATTRS = ('heard',)

    def __init__(self):
        super().__init__()
        self.prev = -math.inf
        self.heard = None
        self.t_undeclared = 1.0        # named as the old rule's stamps, not declared
        self.flag = False


class _SubProbe(_Probe):
    TIME_ATTRS = ('since',)

    def __init__(self):
        super().__init__()
        self.since = None


def test_clear_time_resets_the_declared_attributes_only():
    lp = _SubProbe()
    assert lp._stamp_defaults == {'prev': -math.inf, 'since': None}
    lp.prev, lp.since, lp.heard, lp.t_undeclared = 10.0, 9.0, 8.0, 7.0
    lp.clear_time(2.5)
    assert (lp.prev, lp.since, lp.heard, lp.t_undeclared) == (-math.inf, None, 2.5, 7.0)


def test_a_declared_attribute_holding_no_time_is_kept():
    lp = _Probe()
    lp.heard, lp.prev = True, 'text'          # a bool and a string are no times
    lp.clear_time(2.5)
    assert lp.heard is True and lp.prev == 'text'
    lp.heard = None                           # none yet: stays none
    lp.clear_time(3.0)
    assert lp.heard is None
