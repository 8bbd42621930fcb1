"""The parameter tables of doc/parameters.md are generated from the nodes' declared
parameters, and the README stays a short map.

Each node is constructed in-process and its parameters (default, range, description) are
rendered as a Markdown table between ``<!-- params:<node> -->`` markers in doc/parameters.md.
The test fails when the page is out of date; ``UPDATE_README=1 pytest test/system/test_readme.py``
rewrites the tables.
"""

import importlib
import os
from pathlib import Path
import re
import tempfile

import pytest
import rclpy
from rclpy.context import Context

from marine_gnc.core.params import format_value

REPO = Path(__file__).resolve().parents[2]
README = REPO / 'README.md'
PARAMS_DOC = REPO / 'doc' / 'parameters.md'
NODES = {
    'simulator': 'Simulator',
    'kalman_observer': 'KalmanObserver',
    'dp_controller': 'DPController',
    'allocation': 'AllocationNode',
    'autopilot': 'Autopilot',
    'los_guidance': 'LosGuidanceNode',
    'rrd_controller': 'RRDControllerNode',
    'passive_observer': 'PassiveObserverNode',
    'bag_recorder': 'BagRecorder',
    'bag_player': 'BagPlayer',
    'visualization': 'VisualizationNode',
}


_fmt = format_value


def table(node_name: str, domain_id: int) -> str:
    mod = importlib.import_module(f'marine_gnc.nodes.{node_name}')
    cls = getattr(mod, NODES[node_name])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    cwd = os.getcwd()
    try:
        # bag_recorder opens bag_<time> in the working directory with its defaults
        os.chdir(tempfile.mkdtemp(prefix='readme_'))
        node = cls(context=ctx)
        rows = ['| parameter | default | range | description |', '|---|---|---|---|']
        for name in sorted(node._parameters):
            if name in ('use_sim_time', 'start_type_description_service'):
                continue
            d = node.describe_parameter(name)
            rng = ''
            if d.floating_point_range:
                r = d.floating_point_range[0]
                rng = f'{_fmt(r.from_value)} .. {_fmt(r.to_value)}'
            elif d.integer_range:
                r = d.integer_range[0]
                rng = f'{r.from_value} .. {r.to_value}'
            elif d.additional_constraints:
                rng = d.additional_constraints
            desc = d.description.replace('|', '/') + (' (read-only)' if d.read_only else '')
            rows.append(f'| `{name}` | {_fmt(node.get_parameter(name).value)} | {rng} | '
                        f'{desc} |')
        node.destroy_node()
    finally:
        os.chdir(cwd)
        rclpy.shutdown(context=ctx)
    return '\n'.join(rows)


@pytest.mark.parametrize('node_name', sorted(NODES))
def test_readme_parameter_table_is_current(node_name, domain_id):
    text = PARAMS_DOC.read_text()
    begin, end = f'<!-- params:{node_name} -->', f'<!-- /params:{node_name} -->'
    pattern = re.compile(re.escape(begin) + r'\n(.*?)' + re.escape(end), re.S)
    m = pattern.search(text)
    assert m, f'doc/parameters.md has no {begin} ... {end} section'
    want = table(node_name, domain_id)
    have = m.group(1).strip('\n')
    if os.environ.get('UPDATE_README') == '1' and have != want:
        PARAMS_DOC.write_text(pattern.sub(lambda _: f'{begin}\n{want}\n{end}', text))
        return
    hint = 'run UPDATE_README=1 pytest test/system/test_readme.py'
    assert have == want, f'doc/parameters.md: parameters of {node_name} are stale: {hint}'


def test_readme_is_a_short_map_whose_links_resolve():
    """At most 300 lines, the two first commands first, and every relative link and
    in-page anchor of README.md and doc/*.md resolves."""
    text = README.read_text()
    assert len(text.splitlines()) <= 300
    assert 'make demo' in text.splitlines()[3] and 'make test' in text.splitlines()[4]
    for page in [README] + sorted((REPO / 'doc').glob('*.md')):
        body = page.read_text()
        anchors = {re.sub(r'[^a-z0-9 _-]', '', h.strip().lower()).replace(' ', '-')
                   for h in re.findall(r'^#+ (.*)$', body, re.M)}
        for target in re.findall(r'\]\(([^)\s]+)\)', body):
            if target.startswith(('http://', 'https://', 'mailto:')):
                continue
            path, _, anchor = target.partition('#')
            if path:
                assert (page.parent / path).exists(), f'{page.name}: broken link {target}'
            elif anchor:
                assert anchor in anchors, f'{page.name}: no heading for #{anchor}'


def _registries():
    from marine_gnc.control.heading import HEADING_LAWS
    from marine_gnc.control.depth import DEPTH_LAWS
    from marine_gnc.control.dp.registry import REGISTRY as DP
    from marine_gnc.control.rrd import REGISTRY as RRD
    from marine_gnc.loops.observer import REGISTRY as OBSERVERS
    return {'dp': DP, 'heading': HEADING_LAWS, 'depth': DEPTH_LAWS, 'rrd': RRD,
            'observer': OBSERVERS}


def law_tables(family: str) -> str:
    """One table per law of a registry, from the laws' own ParamSpecs."""
    from marine_gnc.core.params import spec_table
    out = []
    for name, cls in _registries()[family].items():
        doc = getattr(cls, 'summary', '') or \
            ' '.join((cls.__doc__ or '').strip().split('\n\n')[0].split())
        out.append(f'#### `{name}`: {doc}')
        specs = tuple(getattr(cls, 'PARAMS', ()))
        out.append(spec_table(specs) if specs else 'No parameters of its own.')
        out.append('')
    return '\n'.join(out).rstrip('\n')


@pytest.mark.parametrize('family', ['dp', 'heading', 'depth', 'rrd', 'observer'])
def test_law_tables_are_generated_from_the_registries(family):
    """doc/parameters.md lists every law of every family with the parameters it declares."""
    text = PARAMS_DOC.read_text()
    begin, end = f'<!-- laws:{family} -->', f'<!-- /laws:{family} -->'
    pattern = re.compile(re.escape(begin) + r'\n(.*?)' + re.escape(end), re.S)
    want = law_tables(family)
    m = pattern.search(text)
    if os.environ.get('UPDATE_README') == '1' and (m is None or m.group(1).strip('\n') != want):
        block = f'{begin}\n{want}\n{end}'
        text = pattern.sub(lambda _: block, text) if m else \
            text.rstrip('\n') + f'\n\n### {family} laws\n{block}\n'
        PARAMS_DOC.write_text(text)
        return
    assert m, f'doc/parameters.md has no {begin} ... {end} section'
    hint = 'run UPDATE_README=1 pytest test/system/test_readme.py'
    assert m.group(1).strip('\n') == want, f'doc/parameters.md: {family} laws are stale: {hint}'


#: pages with ``<!-- specs:<node> -->`` tables rendered from a node module's ``SPECS``
SPEC_PAGES = {'bags.md': ('bag_recorder', 'bag_player')}


@pytest.mark.parametrize('page,node_name', [(p, n) for p, ns in SPEC_PAGES.items()
                                            for n in ns])
def test_doc_spec_tables_are_the_param_specs(page, node_name):
    """doc/bags.md's parameter tables are :func:`marine_gnc.core.params.spec_table` of the nodes'
    ParamSpecs, the same ones ``--help`` prints (issue 25: the page said exit_when_done
    defaults to false while --help said true). ``UPDATE_README=1`` rewrites them."""
    from marine_gnc.core.params import spec_table
    doc = REPO / 'doc' / page
    text = doc.read_text()
    begin, end = f'<!-- specs:{node_name} -->', f'<!-- /specs:{node_name} -->'
    pattern = re.compile(re.escape(begin) + r'\n(.*?)' + re.escape(end), re.S)
    m = pattern.search(text)
    assert m, f'doc/{page} has no {begin} ... {end} section'
    want = spec_table(importlib.import_module(f'marine_gnc.nodes.{node_name}').SPECS)
    have = m.group(1).strip('\n')
    if os.environ.get('UPDATE_README') == '1' and have != want:
        doc.write_text(pattern.sub(lambda _: f'{begin}\n{want}\n{end}', text))
        return
    assert have == want, f'doc/{page}: parameters of {node_name} are stale: run ' \
        f'UPDATE_README=1 pytest test/system/test_readme.py'
