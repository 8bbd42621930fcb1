"""The package's executables: setup.py's ``EXECUTABLES`` and which of them are command-line
tools (moved from test_package.py; test_cli_startup and test_signal_startup check them too)."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# Command-line tools (not nodes) and the arguments they are run with; every other executable
# is a node that must start with no arguments. A node needing arguments goes into NODE_ARGS
# (test_package.py).
CLI_TOOLS = {'scenario': ['--help'], 'setpoint': ['--help'], 'analyze': ['--help'],
             'campaign': ['--help'], 'capability': ['--help'],
             'capability_l3': ['--help'], 'bag_recover': ['--help'], 'stack': ['--help']}


def _executables() -> list:
    """EXECUTABLES from setup.py, read without running setup()."""
    tree = ast.parse((REPO / 'setup.py').read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'EXECUTABLES' for t in node.targets):
            return list(ast.literal_eval(node.value))
    raise AssertionError('setup.py has no EXECUTABLES list')


EXECUTABLES = _executables()
