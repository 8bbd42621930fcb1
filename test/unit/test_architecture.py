"""Issue 11, acceptance 4: no control, estimation or scheduling decision in a node file, and
a loop core that runs without ROS.

1. Every module of the loop core (``marine_gnc/loops``, ``frames``, ``params``, ``runs``)
   imports with rclpy and every ROS message package blocked.
2. The node shells of the GNC loops import from marine_gnc only the loop core, the shared
   shell (``nodes.common``), conversions, parameters, configuration and model loading — none
   of the algorithm modules (estimators, laws, reference models, allocators, plants, signal
   checks) a decision would need.
3. No shell calls an algorithm step itself (filter predict/update, law or reference update,
   allocation, plant step, watchdog or pairing objects): it calls its loop.
4. Issue 28, the layer rule (:data:`LAYERS`), from the parsed imports of every module: no
   import of a higher layer, no import cycle, no private name imported from another
   package, no import inside a function without a comment saying why it is lazy; each
   shown to fail on a planted example.
"""

from __future__ import annotations

import ast
import functools
import io
from pathlib import Path
import subprocess
import sys
import tokenize

import pytest

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / 'marine_gnc'
SHELLS = ('simulator', 'kalman_observer', 'passive_observer', 'dp_controller', 'allocation',
          'autopilot', 'los_guidance', 'rrd_controller', 'visualization')
#: marine_gnc modules a shell may import (prefixes)
ALLOWED = ('marine_gnc.loops', 'marine_gnc.nodes.common', 'marine_gnc.core.frames',
           'marine_gnc.core.params', 'marine_gnc.core.config', 'marine_gnc.models.vessel',
           'marine_gnc.models.craft', 'marine_gnc.core.kinematics',
           'marine_gnc.nodes.kalman_observer', 'marine_gnc.nodes.sim_lockstep',
           'marine_gnc.nodes.stepping', 'marine_gnc.core.names')
#: method calls that are algorithm steps (the loop makes them)
STEPS = ('predict', 'update_position', 'update_heading', 'allocate', 'pinv', 'set_setpoint',
         'set_integral_tau', 'offer', 'release', 'feed', 'stale', 'check_stamp')
CORE = sorted(str(p.relative_to(REPO)) for p in
              list((PKG / 'loops').glob('*.py')) + list((PKG / 'runs').glob('*.py'))
              + list((PKG / 'core').glob('*.py')))


def _imports(tree) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out += [f'{node.module}.{a.name}' for a in node.names]
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names]
    return out


BLOCKER = '''
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split('.')[0]
        if top.startswith('rclpy') or top.endswith('_msgs') or top in (
                'std_srvs', 'rcl_interfaces', 'builtin_interfaces', 'rosidl_runtime_py'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import importlib
for m in sys.argv[1:]:
    importlib.import_module(m)
print('ok', len(sys.argv) - 1)
'''


def test_loop_core_imports_without_ros():
    mods = [p[:-3].replace('/', '.') for p in CORE if not p.endswith('__init__.py')]
    res = subprocess.run([sys.executable, '-c', BLOCKER] + mods, cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == f'ok {len(mods)}'
    assert len(mods) >= 10


@pytest.mark.parametrize('name', SHELLS)
def test_shell_imports_no_algorithm_module(name):
    tree = ast.parse((PKG / 'nodes' / f'{name}.py').read_text())
    ours = [m for m in _imports(tree) if m.startswith('marine_gnc')]
    bad = [m for m in ours if not m.startswith(ALLOWED)]
    assert bad == [], f'{name} imports algorithm modules {bad}'
    assert any(m.startswith(('marine_gnc.loops', 'marine_gnc.nodes.kalman_observer'))
               for m in ours), f'{name} runs no loop'


@pytest.mark.parametrize('name', SHELLS)
def test_shell_makes_no_algorithm_step(name):
    tree = ast.parse((PKG / 'nodes' / f'{name}.py').read_text())
    calls = sorted({n.func.attr for n in ast.walk(tree)
                    if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
                    and n.func.attr in STEPS})
    assert calls == [], f'{name} calls {calls} itself'


# --------------------------------------------------------------------------- layer rule
#: Issue 28: the layers, lowest first; a module may import its own layer and those below.
#: A package (or top-level module) of marine_gnc missing here fails the test: a new one is
#: placed on purpose.
LAYERS = (
    ('core', {'core', 'bags'}),
    ('models', {'models', 'environment'}),
    ('laws', {'control', 'estimation', 'allocation', 'guidance', 'sim', 'metrics'}),
    ('loops', {'loops'}),
    ('runs', {'runs', 'capability'}),
    ('nodes', {'nodes'}),
)


def _module_name(pkg: Path, path: Path) -> str:
    parts = list(path.relative_to(pkg.parent).with_suffix('').parts)
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def package_imports(pkg: Path) -> dict[str, list[tuple[str, str, int]]]:
    """{module: [(imported module, imported name or '', line)]} of every import of a
    ``pkg`` module (module level and inside functions, parsed, not run) that names a module
    of ``pkg`` (a ``from m import name`` of a submodule counts as that submodule)."""
    root = pkg.name
    paths = {_module_name(pkg, p): p for p in pkg.rglob('*.py')}

    def resolve(name: str) -> str | None:
        while name and name not in paths:
            name = name.rpartition('.')[0]
        return name or None
    out: dict[str, list] = {}
    for mod, path in paths.items():
        found = out.setdefault(mod, [])
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                pairs = [(resolve(f'{node.module}.{a.name}'), a.name) for a in node.names]
            elif isinstance(node, ast.Import):
                pairs = [(resolve(a.name), '') for a in node.names]
            else:
                continue
            for target, name in pairs:
                if target and target.split('.')[0] == root and target != mod and \
                        not mod.startswith(target + '.'):      # a package's own __init__
                    found.append((target, '' if target.endswith('.' + name) else name,
                                  node.lineno))
    return out


def layer_of(module: str) -> int:
    """Index in :data:`LAYERS` of ``marine_gnc.<part>...``."""
    part = module.split('.')[1]
    for k, (_, parts) in enumerate(LAYERS):
        if part in parts:
            return k
    raise LookupError(f'{module}: no layer (add {part!r} to LAYERS)')


def upward_imports(imports: dict) -> list[str]:
    """'importer -> imported (line)' for every import of a higher layer."""
    return [f'{m} -> {t} (line {n})' for m, found in sorted(imports.items())
            for t, _, n in found if layer_of(t) > layer_of(m)]


def private_imports(imports: dict) -> list[str]:
    """Private names (``_x``) imported from another package of marine_gnc."""
    return [f'{m} imports {t}.{name} (line {n})' for m, found in sorted(imports.items())
            for t, name, n in found if name.startswith('_') and not name.startswith('__')
            and m.split('.')[:2] != t.split('.')[:2]]


def import_cycles(imports: dict) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    graph = {m: {t for t, _, _ in found} for m, found in imports.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def uncommented_function_imports(pkg: Path) -> list[str]:
    """'module (line n): statement' for every import inside a function or method body of a
    ``pkg`` module (parsed, not run; nested functions and classes included) with no
    comment on one of its lines or the line above: an import left in a function says why
    it is lazy (issue 28). Comments are the tokenizer's, so a ``#`` in a string is none."""
    out = []
    for path in sorted(pkg.rglob('*.py')):
        src = path.read_text()
        tree = ast.parse(src, str(path))
        comments = {tok.start[0] for tok in tokenize.generate_tokens(io.StringIO(src).readline)
                    if tok.type == tokenize.COMMENT}
        lines = src.splitlines()
        found = {}
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        found[node.lineno] = node     # once, however deeply nested
        for n, node in sorted(found.items()):
            if not comments.intersection(range(n - 1, node.end_lineno + 1)):
                out.append(f'{_module_name(pkg, path)} (line {n}): {lines[n - 1].strip()}')
    return out


@functools.cache
def _uncommented_in_marine_gnc() -> tuple[str, ...]:
    return tuple(uncommented_function_imports(PKG))


#: the top-level packages and modules of marine_gnc (``__init__``: the package's own)
PARTS = sorted({p.relative_to(PKG).parts[0].removesuffix('.py') for p in PKG.rglob('*.py')})


@pytest.mark.parametrize('part', PARTS)
def test_no_uncommented_import_in_a_function(part):
    """An import inside a function has a comment saying why it is not at the top of its
    module (an import cycle, a module heavy for a command's start-up, an optional package,
    rclpy where the module imports without ROS): issue 28. One case per top-level package
    of marine_gnc, all of them together the whole package."""
    def part_of(found: str) -> str:
        names = found.split(' ', 1)[0].split('.')
        return names[1] if len(names) > 1 else '__init__'
    assert [x for x in _uncommented_in_marine_gnc() if part_of(x) == part] == []


#: issue 28: the longest a function of marine_gnc may be (``def`` line to last line)
MAX_FUNCTION_LINES = 80


def long_functions(pkg: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """'path:line name (n lines)' of every function or method of ``pkg`` longer than
    ``limit`` lines (parsed)."""
    out = []
    for path in sorted(pkg.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    out.append(f'{path.relative_to(pkg.parent)}:{node.lineno} {node.name} '
                               f'({n} lines)')
    return out


def test_no_function_of_marine_gnc_is_longer_than_80_lines(tmp_path):
    """Issue 28: a function longer than 80 lines is cut into named steps; the check itself
    catches a planted 81-line function and lets an 80-line one pass."""
    assert long_functions(PKG) == []
    body = ''.join(f'    x{i} = {i}\n' for i in range(79))
    _plant(tmp_path, {'core/a.py': 'def ok():\n' + body,
                      'core/b.py': 'def too_long():\n' + body + '    return x0\n'})
    assert long_functions(tmp_path / 'marine_gnc') == [
        'marine_gnc/core/b.py:1 too_long (81 lines)']


def test_the_layer_rule_holds_for_marine_gnc():
    """core < models, environment < control, estimation, allocation, guidance, sim, metrics
    < loops < runs, capability < nodes: no upward import, no cycle, no private name imported
    from another package (issue 28)."""
    imports = package_imports(PKG)
    for m in imports:
        if m != 'marine_gnc':
            layer_of(m)     # every module has a layer
    assert upward_imports(imports) == []
    assert import_cycles(imports) == []
    assert private_imports(imports) == []


def _plant(tmp_path: Path, files: dict[str, str]) -> dict:
    pkg = tmp_path / 'marine_gnc'
    for rel, text in files.items():
        p = pkg / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        for d in [p.parent] + list(p.parent.parents):
            if d == pkg.parent:
                break
            (d / '__init__.py').touch()
        p.write_text(text)
    return package_imports(pkg)


def test_the_layer_rule_catches_a_planted_cycle(tmp_path):
    imports = _plant(tmp_path, {
        'control/a.py': 'from marine_gnc.control.b import f\n',
        'control/b.py': 'def f():\n    from marine_gnc.control import a  # in a function\n'})
    assert import_cycles(imports) == [['marine_gnc.control.a', 'marine_gnc.control.b']]
    assert upward_imports(imports) == [] and private_imports(imports) == []


def test_the_layer_rule_catches_a_planted_upward_import(tmp_path):
    imports = _plant(tmp_path, {'models/m.py': 'from marine_gnc.nodes.common import X\n',
                                'nodes/common.py': 'X = 1\n'})
    assert upward_imports(imports) == ['marine_gnc.models.m -> marine_gnc.nodes.common '
                                       '(line 1)']
    assert import_cycles(imports) == []


def test_the_layer_rule_catches_a_planted_private_import(tmp_path):
    imports = _plant(tmp_path, {'sim/s.py': 'from marine_gnc.control.rrd import _mat\n',
                                'control/rrd.py': 'def _mat():\n    pass\n',
                                'control/ok.py': 'from marine_gnc.control.rrd import _mat\n'})
    assert private_imports(imports) == ['marine_gnc.sim.s imports marine_gnc.control.rrd._mat '
                                        '(line 1)']
    assert upward_imports(imports) == []    # sim and control share a layer


def test_uncommented_function_imports_catches_a_planted_one(tmp_path):
    _plant(tmp_path, {
        'control/a.py': (
            'import math\n'                                  # module level: not counted
            '\n\n'
            'def f():\n'
            '    import json\n'                              # line 5: caught
            '    return json, math\n'
            '\n\n'
            'def g():\n'
            '    import numpy  # lazy: a reason\n'           # a comment on the line
            '    # lazy: a reason above\n'
            '    from os import path\n'                      # a comment on the line above
            '    from os.path import (join,\n'
            '                         split)  # lazy: why\n'  # on the statement's last line
            '    s = "# a string, no comment"\n'
            '    import re\n'                                # line 16: caught
            '    return numpy, path, join, split, s, re\n'
            '\n\n'
            'class C:\n'
            '    def m(self):\n'
            '        def inner():\n'
            '            from marine_gnc.control import b\n'  # line 23: caught once
            '            return b\n'
            '        return inner\n'),
        'control/b.py': 'from marine_gnc.control.a import f  # module level\n'})
    assert uncommented_function_imports(tmp_path / 'marine_gnc') == [
        'marine_gnc.control.a (line 5): import json',
        'marine_gnc.control.a (line 16): import re',
        'marine_gnc.control.a (line 23): from marine_gnc.control import b']
