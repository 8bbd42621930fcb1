"""Issue 14, acceptance 8 (and issue 15 ``--help``): every executable of setup.py's
EXECUTABLES starts or refuses on one line.

1. ``--help`` prints what the executable does and, for a node, its parameters from its
   ParamSpecs (default, unit, allowed range), exits 0 and starts no node: it runs with an
   invalid ``ROS_DOMAIN_ID``, on which rclpy.init would fail. The parameters it lists are
   exactly those the node declares (each node built in this process with its defaults).
2. An invalid start-up parameter (a value out of its range, one not among its choices, a
   negative gain, a wrong type, a params file that cannot be read or parsed) ends the node
   with exit code 2 and one line on stderr naming the parameter, the value and what is
   allowed. The out-of-range and not-a-choice values are taken from each node's ``--help``
   (its first ranged and its first choice parameter), so the test covers every node.
3. The command-line tools refuse a bad argument on one line with exit code 2 as well.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import importlib
import math
import os
import re
import subprocess
import sys

import pytest

from support.rosutil import REPO
from support.executables import CLI_TOOLS, EXECUTABLES

pytestmark = pytest.mark.slow

NODE_EXES = [e for e in EXECUTABLES if e not in CLI_TOOLS]
#: nodes that need a parameter to start (test_package.NODE_ARGS)
GOLDEN_BAG = str(REPO / 'test' / 'data' / 'golden' / 'dp_demo_pid_bag')
RANGE = re.compile(r'^  (\S+)\s+.*\((?:a float|an integer) in \[([^,\]]+), ([^\]]+)\]', re.M)
CHOICE = re.compile(r"^  (\S+)\s+.*\(one of \[([^\]]+)\]", re.M)


def run(args: list[str], env: dict | None = None, timeout: float = 60.0):
    e = dict(os.environ)
    e['PYTHONPATH'] = str(REPO) + os.pathsep + e.get('PYTHONPATH', '')
    e.update(env or {})
    return subprocess.run([sys.executable, '-m', f'marine_gnc.nodes.{args[0]}'] + args[1:],
                          capture_output=True, text=True, timeout=timeout, env=e,
                          stdin=subprocess.DEVNULL, cwd=REPO)


def run_all(cmds: list[list[str]], env: dict | None = None) -> list:
    """Run the commands three at a time (they are mostly Python start-up)."""
    with ThreadPoolExecutor(max_workers=3) as pool:
        return list(pool.map(lambda a: run(a, env), cmds))


def one_line(proc) -> str:
    """The single non-empty stderr line of a refused start (asserts there is one)."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr[-3000:]
    return lines[0]


@pytest.fixture(scope='module')
def helps() -> dict:
    """``EXE --help`` of every executable, with a ROS_DOMAIN_ID rcl refuses."""
    procs = run_all([[exe, '--help'] for exe in EXECUTABLES], env={'ROS_DOMAIN_ID': '999'})
    return dict(zip(EXECUTABLES, procs))


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_help_says_what_it_does_and_lists_the_parameters(exe, helps):
    proc = helps[exe]
    assert proc.returncode == 0, (exe, proc.stderr[-2000:])
    first = proc.stdout.strip().splitlines()[0]
    assert len(first) > 20 and 'usage' in proc.stdout.lower(), proc.stdout[:500]
    if exe in NODE_EXES:
        assert 'parameters' in proc.stdout
        assert RANGE.search(proc.stdout) or CHOICE.search(proc.stdout), proc.stdout[:2000]


def _declared(exe: str, domain_id: int, tmp) -> set[str]:
    """Names of the parameters node ``exe`` declares, built in this process (defaults)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from marine_gnc.nodes.stack import NODES
    classes = dict(NODES, visualization=('visualization', 'VisualizationNode'))
    module, cls = classes[exe]
    node_class = getattr(importlib.import_module(f'marine_gnc.nodes.{module}'), cls)
    over = {'bag_recorder': [Parameter('output', value=str(tmp / 'bag'))]}.get(exe, [])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = node_class(context=ctx, parameter_overrides=over)
        names = set(node._parameters)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return names - {'use_sim_time', 'start_type_description_service'}


@pytest.mark.parametrize('exe', NODE_EXES)
def test_help_lists_exactly_what_the_node_declares(exe, helps, domain_id, tmp_path):
    listed = set(re.findall(r'^  (\S+)  ', helps[exe].stdout, re.M))
    assert listed == _declared(exe, domain_id, tmp_path)


def _bad_values(text: str) -> list[tuple[str, str, str]]:
    """(parameter, value, what the refusal must name) from a node's --help text: its first
    ranged parameter above its range (below a zero lower bound: a negative value), its first
    choice parameter with a value not among them."""
    out = []
    m = RANGE.search(text)
    if m:
        name, lo, hi = m.group(1), float(m.group(2)), float(m.group(3))
        is_int = 'an integer in' in text[m.start():m.end()]
        if lo == 0.0:
            bad = -1 if is_int else -1.5
        else:
            bad = (int(hi) * 10 + 1) if is_int else (hi * 10 + 1 if math.isfinite(hi)
                                                     else lo - 1.0)
        out.append((name, str(bad), m.group(2).strip()))
    m = CHOICE.search(text)
    if m:
        out.append((m.group(1), 'nonsense', m.group(2).split(',')[0].strip()))
    return out


@pytest.mark.slow
def test_every_node_refuses_a_bad_start_up_parameter_on_one_line(helps, tmp_path):
    bad_yaml = tmp_path / 'bad.yaml'
    bad_yaml.write_text('x: [\n')
    cases = []      # (exe, args, fragments the one line must contain)
    for exe in NODE_EXES:
        extra = ['-p', f'bag:={GOLDEN_BAG}'] if exe == 'bag_player' else []
        for name, value, allowed in _bad_values(helps[exe].stdout):
            cases.append((exe, ['--ros-args', '-p', f'{name}:={value}'] + extra,
                          [f'"{name}"', value.strip("'"), allowed.strip("'")]))
        cases.append((exe, ['--ros-args', '--params-file', str(tmp_path / 'missing.yaml')],
                      ['--params-file', 'missing.yaml', 'Error opening']))
        cases.append((exe, ['--ros-args', '--params-file', str(bad_yaml)],
                      ['--params-file', 'bad.yaml', 'allowed']))
    # a value a node refuses from a params file: the line names the file (issue 25: it
    # said <parameters>)
    refused_yaml = tmp_path / 'refused.yaml'
    refused_yaml.write_text('/**/allocation:\n  ros__parameters:\n    method: nonsense\n')
    cases.append(('allocation', ['--ros-args', '--params-file', str(refused_yaml)],
                  [f'{refused_yaml}: key "method"', 'nonsense', 'pinv']))
    # the acceptance's own examples
    cases += [
        ('dp_controller', ['--ros-args', '-p', 'law:=nonsense'], ['"law"', 'nonsense', 'pid']),
        ('dp_controller', ['--ros-args', '-p', 'pid.wn:=[-0.1,0.1,0.1]'],
         ['"pid.wn"', '-0.1', 'positive']),
        ('dp_controller', ['--ros-args', '-p', 'pid.wn:=-0.1'], ['"pid.wn"', '-0.1', 'list']),
        ('simulator', ['--ros-args', '-p', 'real_time_factor:=1e6'],
         ['"real_time_factor"', '1000000.0', '[0.01, 10000.0]']),
        ('stack', ['dp_controller', '--ros-args', '-p', 'law:=nonsense'],
         ['"law"', 'nonsense', 'pid']),
    ]
    procs = run_all([[exe] + args for exe, args, _ in cases])
    print(f'\n{len(cases)} refused start-ups, e.g.:')
    failures = []
    for (exe, args, want), proc in zip(cases, procs):
        line = ' '.join(proc.stderr.split())
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        if proc.returncode != 2 or len(lines) != 1 or not all(w in line for w in want):
            failures.append((exe, args, proc.returncode, proc.stderr[-600:]))
        elif exe in ('simulator', 'dp_controller', 'allocation'):
            print(f'  {exe} {" ".join(args)}\n    -> {lines[0]}')
    assert not failures, failures


TOOL_CASES = {
    'analyze': (['/nonexistent_bag'], ['/nonexistent_bag']),
    'bag_recover': (['/nonexistent_bag'], ['/nonexistent_bag']),
    'setpoint': (['heading', '--deg', 'abc'], ['--deg', 'abc']),
    'capability': (['--step', 'abc'], ['--step', 'abc']),
    'capability_l3': (['--case', 'nonsense'], ['nonsense', 'intact']),
    'campaign': (['/nonexistent.yaml'], ['nonexistent', 'known campaigns']),
    'scenario': (['nonexistent'], ['nonexistent', 'known scenarios']),
    'stack': (['nosuchnode'], ['nosuchnode', 'known']),
}


@pytest.mark.parametrize('exe', sorted(CLI_TOOLS))
def test_every_tool_refuses_a_bad_argument_on_one_line(exe):
    args, want = TOOL_CASES[exe]
    proc = run([exe] + args)
    assert proc.returncode == 2, proc.stdout[-1000:] + proc.stderr[-1000:]
    line = one_line(proc)
    assert all(w in line for w in want), line


@pytest.mark.parametrize('exe,args,want', [
    ('scenario', ['dp_demo', '--set', 'dp_controller.law=nonsense'],
     ['dp_controller.law', "'nonsense'", 'pid', 'lqr']),
    ('scenario', ['dp_demo', '--set', 'simulator.real_time_factor=-1'],
     ['simulator.real_time_factor', '-1', '[0.01, ']),
    ('scenario', ['dp_demo', '--set', 'dp_controller.lawx=lqr'], ["'lawx'", 'dp_controller']),
    ('scenario', ['dp_demo', '--set', 'dp_controller.pid.wn=0.1'],
     ['dp_controller.pid.wn', '0.1', 'wrong type', 'a list of floats']),
    ('campaign', ['dp_demo_seeds', '--workers', 'abc'], ['--workers', "'abc'"]),
])
def test_tools_refuse_a_bad_value_on_one_line_before_starting(exe, args, want, tmp_path):
    """A --set value is checked against the node's specs before any node starts (an invalid
    ROS_DOMAIN_ID: starting one would fail differently)."""
    extra = ['--output', str(tmp_path / 'o'), '--duration', '1', '--no-bag', '--no-plot',
             '--quiet'] if exe == 'scenario' else []
    proc = run([exe] + args + extra, env={'ROS_DOMAIN_ID': '9999'})
    assert proc.returncode == 2, proc.stdout[-1000:] + proc.stderr[-1000:]
    line = one_line(proc)
    assert all(w in line for w in want), line
    assert not (tmp_path / 'o').exists()


def test_every_scenario_passes_its_own_parameter_check():
    """The --set check refuses nothing a scenario file itself gives its nodes."""
    from marine_gnc.nodes.scenario import check_sets
    from marine_gnc.nodes.stack import NODES
    from marine_gnc.runs.scenario import load_scenario
    checked = 0
    for path in sorted((REPO / 'config' / 'scenarios').glob('*.yaml')):
        if 'nodes:' not in path.read_text(encoding='utf-8'):
            continue        # an in-process route scenario (no nodes)
        sc = load_scenario(path.stem)
        check_sets(sc, sc.nodes)        # raises with the reason
        checked += sum(node in NODES for node in sc.nodes)
    assert checked >= 20
