"""SIGINT/SIGTERM at any moment of start-up (issue 25, item 4).

A launch-like group (the four DP nodes, each started at once as ``ros2 launch`` starts them:
through its console script, here written as pip writes it) is signalled 0.5, 1 and 2 s after
it started, while the nodes import numpy, scipy and rclpy, initialize rclpy or build their
node; each process gets the signal, as ``ros2 launch`` sends it to each. Every process then
ends within 3 s of the signal (its exit is the event waited for, bounded) with exit code 0,
"process has finished cleanly" for ``ros2 launch``, and no traceback in its output (it used
to print a ``KeyboardInterrupt`` traceback from every node still importing and exit -2). The
``python -m marine_gnc.nodes.<node>`` way (the scenario runner, tests) is guarded too.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from support.rosutil import REPO

pytestmark = [pytest.mark.slow, pytest.mark.paced]

GROUP = ('simulator', 'kalman_observer', 'dp_controller', 'allocation')
#: s from the signal to the process's exit
EXIT_BOUND = 3.0
#: what pip writes for ``<name> = marine_gnc.nodes.entry:<name>`` (setup.py)
SCRIPT = '''#!{python}
import re
import sys
from marine_gnc.nodes.entry import {name}
if __name__ == '__main__':
    sys.argv[0] = re.sub(r'(-script\\.pyw|\\.exe)?$', '', sys.argv[0])
    sys.exit({name}())
'''


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    out = open(log, 'w')
    proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True, cwd=REPO)
    out.close()
    proc.log = log
    return proc


def _signal_group(procs: dict, signum: int, delay: float, t0: float) -> dict:
    """Signal every process ``delay`` s after ``t0``; {name: (exit code, s to exit, output)}."""
    time.sleep(max(0.0, t0 + delay - time.monotonic()))
    sent = {}
    for name, p in procs.items():
        sent[name] = time.monotonic()
        if p.poll() is None:
            os.kill(p.pid, signum)
    out = {}
    for name, p in procs.items():
        try:
            code = p.wait(timeout=max(0.1, sent[name] + EXIT_BOUND - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            code = 'still running'
        out[name] = (code, time.monotonic() - sent[name], p.log.read_text())
    return out


def _check(out: dict, label: str) -> None:
    for name, (code, took, text) in out.items():
        print(f'{label}: {name} exit {code} {took:.2f} s after the signal; '
              f'{len(text.splitlines())} lines of output')
    for name, (code, took, text) in out.items():
        assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, f'{name}:\n{text}'
        assert code == 0, f'{name}: exit {code}\n{text[-2000:]}'


@pytest.mark.parametrize('signum,delay', [(signal.SIGINT, 0.5), (signal.SIGINT, 1.0),
                                          (signal.SIGINT, 2.0), (signal.SIGTERM, 1.0)])
def test_console_scripts_signalled_during_start_up_stop_quietly(signum, delay, tmp_path,
                                                                domain_id):
    procs = {}
    t0 = time.monotonic()
    for name in GROUP:
        script = tmp_path / name
        script.write_text(SCRIPT.format(python=sys.executable, name=name))
        procs[name] = _start([sys.executable, str(script), '--ros-args', '-p',
                              f'use_sim_time:={"false" if name == "simulator" else "true"}'],
                             tmp_path / f'{name}.log')
    _check(_signal_group(procs, signum, delay, t0), f'{signal.Signals(signum).name} at {delay} s')


@pytest.mark.parametrize('delay', [0.5, 2.0])
def test_python_m_nodes_signalled_during_start_up_stop_quietly(delay, tmp_path, domain_id):
    t0 = time.monotonic()
    procs = {name: _start([sys.executable, '-m', f'marine_gnc.nodes.{name}'],
                          tmp_path / f'{name}.log') for name in ('simulator', 'allocation')}
    _check(_signal_group(procs, signal.SIGINT, delay, t0), f'python -m, SIGINT at {delay} s')


def test_entry_lists_every_executable_of_setup_py():
    """Every console script has its entry function; the nodes are those setup.py's tests
    start as nodes (and ``stack``). In a process of its own: importing the entry module
    installs its handlers."""
    from marine_gnc.nodes import NODE_EXECUTABLES
    from support.executables import CLI_TOOLS, EXECUTABLES
    code = ('import marine_gnc.nodes.entry as e; '
            'print(" ".join(sorted(n for n in e.EXECUTABLES if callable(getattr(e, n)))))')
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, check=True).stdout.split()
    assert set(out) == set(EXECUTABLES)
    assert set(NODE_EXECUTABLES) == (set(EXECUTABLES) - set(CLI_TOOLS)) | {'stack'}
