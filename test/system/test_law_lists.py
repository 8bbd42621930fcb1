"""The lists of laws written in prose follow the registries (issue 28, item 5).

The registry of a law family (:data:`marine_gnc.control.dp.registry.REGISTRY` for DP) is
the one list of its laws; a copy elsewhere fails here when it drifts:

- the README's list of DP laws is generated between ``<!-- law-list:dp -->`` markers
  (``UPDATE_README=1 pytest test/system/test_law_lists.py`` rewrites it);
- the ``dp_controller`` node's docstring (its ``--help``) names every registered law, in
  registry order, in its ``Laws`` paragraph, and its ``Parameters`` paragraph names only
  declared parameters, every law's parameter group, and the default law;
- each launch file's ``<arg>: a | b | ...`` line and ``<arg>:=<default>`` are the choices
  and the default its launch argument takes from the registry and the parameter file;
- the package docstring of :mod:`marine_gnc.control.dp` names every law module.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import re

import pytest

from marine_gnc.control.dp.registry import REGISTRY as DP
from marine_gnc.loops.dp import VESSEL, law_spec, parameter_specs
from marine_gnc.models.vessel import load_vessel
from marine_gnc.runs import use_cases as uc_mod

REPO = Path(__file__).resolve().parents[2]
README = REPO / 'README.md'
HINT = 'run UPDATE_README=1 pytest test/system/test_law_lists.py'

#: the families whose law list the README shows between ``<!-- law-list:<family> -->``
README_LISTS = {'dp': DP}


def law_list(registry) -> str:
    """The README's list of a registry's laws: ``name`` (summary), in registration order."""
    return ', '.join(f'`{n}` ({cls.summary})'.replace('|', '/') if cls.summary else f'`{n}`'
                     for n, cls in registry.items())


def _docstring(path: Path) -> str:
    return ast.get_docstring(ast.parse(path.read_text()))


def _paragraph(doc: str, start: str) -> str:
    """The paragraph of ``doc`` that begins with the line starting ``start``."""
    m = re.search(r'^' + re.escape(start) + r'.*?(?=\n\s*\n|\Z)', doc, re.M | re.S)
    assert m, f'no paragraph starting {start!r}'
    return m.group(0)


@pytest.mark.parametrize('family', sorted(README_LISTS))
def test_readme_law_list_is_the_registry(family):
    text = README.read_text()
    begin, end = f'<!-- law-list:{family} -->', f'<!-- /law-list:{family} -->'
    pattern = re.compile(re.escape(begin) + r'(.*?)' + re.escape(end))
    m = pattern.search(text)
    assert m, f'README.md has no {begin} ... {end}'
    want = law_list(README_LISTS[family])
    if os.environ.get('UPDATE_README') == '1' and m.group(1) != want:
        README.write_text(pattern.sub(lambda _: f'{begin}{want}{end}', text))
        return
    assert m.group(1) == want, f'README.md: the list of {family} laws is stale: {HINT}'


DP_NODE = REPO / 'marine_gnc' / 'nodes' / 'dp_controller.py'


def test_dp_controller_docstring_names_the_registered_laws():
    laws = _paragraph(_docstring(DP_NODE), 'Laws (``law``):')
    # a law is named as ``name`` (what it is)
    assert re.findall(r'``([a-z0-9_]+)``\s+\(', laws) == list(DP.names()), \
        'nodes/dp_controller.py: the Laws paragraph does not list the registry ' \
        f'{list(DP.names())} in order'


def test_dp_controller_docstring_parameters_are_the_declared_ones():
    params = _paragraph(_docstring(DP_NODE), 'Parameters (defaults):')
    declared = {s.name for s in [VESSEL] + parameter_specs(load_vessel(VESSEL.default))}
    dotted = set(re.findall(r'``([a-z0-9_]+\.[a-z0-9_]+)``', params))
    assert dotted <= declared, f'not declared by the node: {sorted(dotted - declared)}'
    groups = {s.name.partition('.')[0] for s in DP.specs()}
    named = {d.partition('.')[0] for d in dotted}
    assert groups <= named, f'law parameter groups not named: {sorted(groups - named)}'
    m = re.search(r'``law`` (\w+)', params)
    assert m and m.group(1) == law_spec().default


@pytest.mark.parametrize('name', sorted(uc_mod.USE_CASES))
def test_launch_file_law_lists_are_the_registries(name):
    uc = uc_mod.use_case(name)
    doc = _docstring(REPO / 'launch' / f'{name}.launch.py')
    arguments = _paragraph(doc, 'Arguments (defaults):')
    args = {a.name: a for a in uc_mod.launch_arguments(uc)}
    for la in uc.laws:
        m = re.search(rf'^    {la.arg}: (.*(?:\n {{8}}.*)*)', arguments, re.M)
        assert m, f'launch/{name}.launch.py: no "    {la.arg}: a | b" line'
        listed = tuple(x.strip() for x in m.group(1).split('|'))
        assert listed == la.choices(), \
            f'launch/{name}.launch.py lists {la.arg}: {listed}, the registry {la.choices()}'
        assert f'{la.arg}:={args[la.arg].default}' in arguments.replace('\n', ' '), \
            f'launch/{name}.launch.py: default {la.arg}:={args[la.arg].default} not stated'


def test_dp_package_docstring_names_every_law_module():
    pkg = REPO / 'marine_gnc' / 'control' / 'dp'
    doc = _docstring(pkg / '__init__.py')
    modules = {cls.__module__.rpartition('.')[2] for _, cls in DP.items()}
    assert modules <= {p.stem for p in pkg.glob('*.py')}
    for mod in sorted(modules | {'base', 'registry'}):
        assert f'marine_gnc.control.dp.{mod}`' in doc, f'control/dp/__init__.py: no {mod}'
