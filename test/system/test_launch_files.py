"""Launch files and parameter files per use case (issue 15), without ``ros2 launch``.

``launch`` and ``launch_ros`` are not installed here, so each launch file is parsed (ast) and
then run against stand-ins of the few launch classes it builds, which record what they are
given: the declared arguments (names, defaults, the law lists of the registries), the nodes
the launch function starts (namespace, clock remap, parameter files, the arguments' values),
the required-node handlers (a node's exit shuts the launch down with its reason) and the
refusal of a vessel of the wrong kind before any node starts.

Each parameter file is read by rcl itself (``--params-file`` in an rclpy context): the nodes
of its use case are built in-process from it (so every value has the type and range its node
declares, and no key is one the node does not declare, which ROS would silently ignore), and
what rcl gives them equals the merge the pure code computes for the in-process runs
(:func:`marine_gnc.runs.use_cases.merged`), in the root namespace and in another.
"""

from __future__ import annotations

import ast
import sys
import types
from pathlib import Path

import pytest
import yaml

from marine_gnc.runs import use_cases as uc_mod
from marine_gnc.runs.scenario import load_scenario
from marine_gnc.runs.use_cases import USE_CASES

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / 'launch'


# --------------------------------------------------------------------------- stand-ins
class _Rec:
    """A launch entity stand-in: keeps its positional and keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config(_Rec):
    def perform(self, context):
        return context.values[self.args[0]]


class _Context:
    def __init__(self, values, is_shutdown: bool = False):
        self.values = values
        self.is_shutdown = is_shutdown


class _Event:
    def __init__(self, returncode):
        self.returncode = returncode


@pytest.fixture
def fake_launch(monkeypatch):
    """``launch``, ``launch.actions``, ``launch.event_handlers``, ``launch.substitutions``,
    ``launch_ros.actions`` as recording stand-ins."""
    mods = {}
    for name in ('launch', 'launch.actions', 'launch.event_handlers', 'launch.substitutions',
                 'launch_ros', 'launch_ros.actions'):
        mods[name] = types.ModuleType(name)
        monkeypatch.setitem(sys.modules, name, mods[name])
    kinds = {}
    for mod, names in (('launch', ('LaunchDescription',)),
                       ('launch.actions', ('DeclareLaunchArgument', 'LogInfo', 'OpaqueFunction',
                                           'RegisterEventHandler', 'Shutdown')),
                       ('launch.event_handlers', ('OnProcessExit',)),
                       ('launch_ros.actions', ('Node',))):
        for n in names:
            kinds[n] = type(n, (_Rec,), {})
            setattr(mods[mod], n, kinds[n])
    mods['launch.substitutions'].LaunchConfiguration = _Config
    return kinds


def _description(name: str):
    """Run ``launch/<name>.launch.py``'s generate_launch_description (stand-ins loaded)."""
    path = LAUNCH / f'{name}.launch.py'
    ns: dict = {'__file__': str(path), '__name__': f'launch_{name}'}
    exec(compile(path.read_text(), str(path), 'exec'), ns)     # noqa: S102 - our own file
    return ns['generate_launch_description']()


def _start(ld, values: dict):
    """The declared arguments and what the launch function returns for ``values`` (the
    arguments' defaults, updated)."""
    entities = ld.args[0]
    declared = [e for e in entities if type(e).__name__ == 'DeclareLaunchArgument']
    opaque = [e for e in entities if type(e).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    given = {d.args[0]: d.kwargs['default_value'] for d in declared}
    given.update(values)
    return declared, opaque[0].kwargs['function'](_Context(given))


# --------------------------------------------------------------------------- the files
def test_one_launch_file_and_one_params_file_per_use_case():
    launch = {p.name[:-len('.launch.py')] for p in LAUNCH.glob('*.launch.py')}
    params = {p.stem for p in (REPO / 'config' / 'params').glob('*.yaml')}
    assert launch == set(USE_CASES) == params
    assert {'dp_demo', 'dp_passive', 'container_autopilot', 'container_route', 'rrd_waves',
            'cs2_spath', 'auv_depth', 'wopc'} <= set(USE_CASES)


@pytest.mark.parametrize('name', sorted(USE_CASES))
def test_launch_file_parses_and_builds_its_use_case(name):
    tree = ast.parse((LAUNCH / f'{name}.launch.py').read_text())
    funcs = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert [f.name for f in funcs] == ['generate_launch_description']
    calls = [n for n in ast.walk(funcs[0]) if isinstance(n, ast.Call)]
    assert [c.args[0].value for c in calls] == [name]
    # no import of launch at module level: the file imports where launch is not installed
    tops = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert all(not (getattr(n, 'module', '') or '').startswith('launch') for n in tops)


@pytest.mark.parametrize('name', sorted(USE_CASES))
def test_launch_arguments_and_nodes(name, fake_launch):
    uc = USE_CASES[name]
    declared, actions = _start(_description(name), {})
    args = {d.args[0]: d.kwargs for d in declared}
    assert set(uc_mod.COMMON_ARGUMENTS) <= set(args)
    laws = {la.arg: la for la in uc.laws}
    assert set(args) == set(uc_mod.COMMON_ARGUMENTS) | set(laws)
    for arg, la in laws.items():
        # the real list: the node's registry, and the default the params file gives
        assert tuple(args[arg]['choices']) == uc_mod.law_choices(la.node, la.param)
        assert len(args[arg]['choices']) >= (2 if la.node == 'rrd_controller' else 3)
        assert args[arg]['default_value'] == uc_mod.file_params(uc.params_file,
                                                                la.node)[la.param]
    assert args['vessel']['default_value'] == uc_mod.default_vessel(uc)
    assert args['params_file']['default_value'] == str(uc.params_file)
    assert args['lockstep']['choices'] == ['true', 'false']
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    handlers = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    assert [n.kwargs['name'] for n in nodes] == list(uc.nodes)
    assert len(handlers) == len(nodes)
    for node, h in zip(nodes, handlers):
        k = node.kwargs
        assert k['executable'] == k['name'] and k['package'] == 'marine_gnc'
        assert k['namespace'] == '/'
        assert k['parameters'][0] == str(uc.params_file)
        own = k['parameters'][1]
        assert own['vessel'] == uc_mod.default_vessel(uc)
        if k['name'] == 'simulator':
            assert own['real_time_factor'] == 1.0 and own['lockstep'] is False
        else:
            assert own['use_sim_time'] is True
        for la in uc.laws:
            if la.node == k['name']:
                assert own[la.param] == args[la.arg]['default_value']
        assert dict(k['remappings']) == uc.remap.get(k['name'], {})
        # required: a failure ends the launch non-zero (raised: ros2 launch logs it at
        # ERROR and exits 1), with the node and the code in the reason
        on_exit = h.args[0]
        assert on_exit.kwargs['target_action'] is node
        with pytest.raises(uc_mod.LaunchRefused) as refused:
            on_exit.kwargs['on_exit'](_Event(2), _Context({}))
        reason = str(refused.value)
        assert k['name'] in reason and 'code 2' in reason and 'configuration error' in reason
        with pytest.raises(uc_mod.LaunchRefused, match='code -2: it failed'):
            on_exit.kwargs['on_exit'](_Event(-2), _Context({}, is_shutdown=True))


@pytest.mark.parametrize('name', ['dp_demo', 'container_route'])
def test_nodes_stopping_say_so_once(name, fake_launch):
    """A node that stops (code 0) stops the launch with one line; the others stopping then,
    or every node on a Ctrl-C, add nothing."""
    _, actions = _start(_description(name), {})
    exits = [h.args[0].kwargs['on_exit'] for h in actions
             if type(h).__name__ == 'RegisterEventHandler']
    first = exits[0](_Event(0), _Context({}))
    assert [type(a).__name__ for a in first] == ['LogInfo', 'Shutdown']
    assert 'exited with code 0: it stopped' in first[0].kwargs['msg']
    assert all(on_exit(_Event(0), _Context({}, is_shutdown=True)) == []
               for on_exit in exits[1:])
    # a Ctrl-C: the launch is shutting down before any node ends
    _, actions = _start(_description(name), {})
    exits = [h.args[0].kwargs['on_exit'] for h in actions
             if type(h).__name__ == 'RegisterEventHandler']
    assert all(on_exit(_Event(0), _Context({}, is_shutdown=True)) == [] for on_exit in exits)


@pytest.mark.parametrize('name', ['dp_demo', 'cs2_spath'])
def test_namespace_argument_gives_each_node_the_vessels_clock(name, fake_launch):
    uc = USE_CASES[name]
    law = uc.laws[0]
    other = [x for x in law.choices() if x != uc_mod.default_of(uc, law.node, law.param)][0]
    _, actions = _start(_description(name), {'namespace': 'vessel2', law.arg: other,
                                             'real_time_factor': '20', 'lockstep': 'true'})
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    assert len(nodes) == len(uc.nodes)
    for n in nodes:
        k = n.kwargs
        assert k['namespace'] == '/vessel2'
        assert ('/clock', '/vessel2/clock') in k['remappings']
        if k['name'] == law.node:
            assert k['parameters'][1][law.param] == other
        if k['name'] == 'simulator':
            assert k['parameters'][1]['real_time_factor'] == 20.0
            assert k['parameters'][1]['lockstep'] is True


@pytest.mark.parametrize('name,vessel,why', [
    ('dp_demo', 'container_ship', 'is a rudder/propeller craft'),
    ('container_route', 'supply_vessel', 'is a DP vessel with thrusters'),
    ('cs2_spath', 'no_such_craft', 'no such file'),
])
def test_a_vessel_the_use_case_cannot_run_stops_the_launch_before_any_node(
        name, vessel, why, fake_launch):
    """Raised from the launch function (no node built): ros2 launch logs ``Caught exception
    in launch ...: [<use case>] not started: <reason>`` at ERROR and exits 1."""
    with pytest.raises(uc_mod.LaunchRefused) as refused:
        _start(_description(name), {'vessel': vessel})
    reason = str(refused.value)
    assert reason.startswith(f'[{name}] not started: ')
    assert why in reason and vessel in reason, reason


def test_bad_namespace_factor_and_params_file_are_refused(fake_launch, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('simulator:\n  ros__parameters:\n    wave_hs: 2.0\n')
    for values, why in (({'namespace': '1bad'}, 'namespace'),
                        ({'namespace': '2nd vessel'}, 'namespace'),
                        ({'vessel': 'nosuch'}, 'vessel:=nosuch'),
                        ({'real_time_factor': 'abc'}, 'not a number'),
                        ({'real_time_factor': '0'}, 'outside'),
                        ({'params_file': str(tmp_path / 'missing.yaml')}, 'missing.yaml'),
                        ({'params_file': str(bad)}, str(bad))):
        with pytest.raises(uc_mod.LaunchRefused, match='not started') as refused:
            _start(_description('dp_demo'), values)
        assert why in str(refused.value), (values, str(refused.value))


def test_params_file_sections_are_refused_unless_wildcard(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('simulator:\n  ros__parameters:\n    wave_hs: 2.0\n')
    with pytest.raises(uc_mod.ConfigError, match='root namespace'):
        uc_mod.read_params_file(bad)
    bad.write_text('/**/simulator:\n  wave_hs: 2.0\n')
    with pytest.raises(uc_mod.ConfigError, match='ros__parameters'):
        uc_mod.read_params_file(bad)


def test_a_refused_parameter_names_the_file_or_argument_that_gave_it(tmp_path):
    """:func:`marine_gnc.core.params.parameter_source`: the last ``--params-file`` (in
    command-line order) whose section for the node sets the parameter, or ``-p``."""
    from marine_gnc.core.params import parameter_source
    first, second = tmp_path / 'first.yaml', tmp_path / 'second.yaml'
    first.write_text('/**:\n  ros__parameters:\n    method: qp\n    pid: {wn: 1.0}\n')
    second.write_text('/**/allocation:\n  ros__parameters:\n    method: nonsense\n'
                      '/v2/allocation:\n  ros__parameters:\n    rate: 3\n')
    argv = ['allocation', '--ros-args', '-r', '__node:=allocation', '--params-file',
            str(first), '--params-file', str(second), '--params-file', str(tmp_path / 'no')]
    assert parameter_source(argv, '/allocation', 'method') == str(second)
    assert parameter_source(argv, '/v1/allocation', 'method') == str(second)
    assert parameter_source(argv, '/v1/allocation', 'pid.wn') == str(first)
    assert parameter_source(argv, '/v1/allocation', 'rate') is None
    assert parameter_source(argv, '/v2/allocation', 'rate') == str(second)
    assert parameter_source(argv, '/v1/dp_controller', 'method') == str(first)
    assert parameter_source(argv + ['-p', 'method:=x'], '/allocation', 'method') == \
        '-p method:=x'
    assert parameter_source(argv, '/allocation', 'nothing') is None


# --------------------------------------------------------------------------- scenarios
@pytest.mark.parametrize('name', sorted(USE_CASES))
def test_each_use_case_has_a_scenario_on_its_params_file(name):
    uc = USE_CASES[name]
    sc = load_scenario(uc.scenario)
    assert sc.use_case == name and sc.params_file == uc.params_file
    assert list(sc.nodes) == list(uc.nodes)
    for node in uc.nodes:
        assert sc.nodes[node] == uc_mod.merged(uc.params_file, node, sc.own[node])
    assert sc.remap == uc.remap


def test_cs2_params_start_where_the_book_experiment_starts():
    s = yaml.safe_load((REPO / 'config' / 'scenarios' / 'cs2_spath.yaml').read_text())
    sim = uc_mod.file_params(USE_CASES['cs2_spath'].params_file, 'simulator')
    assert sim['initial_position'] == s['initial']['eta'][:2]
    assert sim['initial_heading'] == s['initial']['eta'][2]
    assert sim['initial_speed'] == s['initial']['nu'][0]
    assert load_scenario('cs2_spath_nodes').route == s['route']


# --------------------------------------------------------------------------- rcl reads them
@pytest.mark.parametrize('namespace', ['', 'vessel2'])
@pytest.mark.parametrize('name', sorted(USE_CASES))
def test_rcl_gives_each_node_what_the_pure_merge_says(name, namespace, domain_id, tmp_path):
    """The use case's nodes built from its params file and a run's own parameters keyed by
    the full node name (as the runner and ros2 launch write them): every value as declared
    and equal to :func:`use_cases.merged`; every key of the file a declared parameter."""
    import rclpy
    from rclpy.context import Context
    from marine_gnc.nodes.stack import node_class
    uc = USE_CASES[name]
    ns = uc_mod.namespace_prefix(namespace)
    own = {'simulator': {'seed': 7, 'lockstep': True}}
    own_file = tmp_path / 'own.yaml'
    own_file.write_text(yaml.safe_dump({f'{ns}/{n}': {'ros__parameters': p}
                                        for n, p in own.items()}))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, args=[
        'x', '--ros-args', '--params-file', str(uc.params_file), '--params-file',
        str(own_file)] + uc_mod.ros_arguments(ns))
    built = []
    try:
        for node in uc.nodes:
            n = node_class(node)(context=ctx)
            built.append(n)
            assert n.get_namespace() == (ns or '/')
            want = uc_mod.merged(uc.params_file, node, own.get(node))
            for key, value in want.items():
                assert n.has_parameter(key), f'{name}: {node} declares no {key}'
                got = n.get_parameter(key).value
                got = list(got) if isinstance(got, (list, tuple)) or hasattr(got, 'tolist') \
                    else got
                assert got == value and type(got) is type(value), (node, key, got, value)
    finally:
        for n in built:
            n.destroy_node()
        rclpy.shutdown(context=ctx)
