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
"""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parent.parent
PKG = REPO / 'marine_gnc'
SHELLS = ('simulator', 'kalman_observer', 'passive_observer', 'dp_controller', 'allocation',
          'autopilot', 'los_guidance', 'rrd_controller', 'visualization')
#: marine_gnc modules a shell may import (prefixes)
ALLOWED = ('marine_gnc.loops', 'marine_gnc.nodes.common', 'marine_gnc.frames',
           'marine_gnc.params', 'marine_gnc.config', 'marine_gnc.models.vessel',
           'marine_gnc.models.craft', 'marine_gnc.kinematics', 'marine_gnc.nodes.kalman_observer',
           'marine_gnc.viz', 'marine_gnc.nodes.sim_lockstep', 'marine_gnc.nodes.stepping',
           'marine_gnc.names')
#: method calls that are algorithm steps (the loop makes them)
STEPS = ('predict', 'update_position', 'update_heading', 'allocate', 'pinv', 'set_setpoint',
         'set_integral_tau', 'offer', 'release', 'feed', 'stale', 'check_stamp')
CORE = sorted(str(p.relative_to(REPO)) for p in
              list((PKG / 'loops').glob('*.py')) + list((PKG / 'runs').glob('*.py'))
              + [PKG / 'frames.py', PKG / 'params.py'])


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
