"""The package as a ROS user gets it: ``colcon build``, installed layout, executables run.

One ``colcon build`` per test module into a temporary directory (nothing is written into the
source tree). Every long-running executable is then started from ``install/`` as its own OS
process, must appear on the ROS graph of this test process's private domain and exit with
code 0 on SIGINT; the command-line tools must answer ``--help``.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context

from support.executables import CLI_TOOLS, EXECUTABLES

pytestmark = [pytest.mark.slow, pytest.mark.paced]

REPO = Path(__file__).resolve().parents[2]
PKG = 'marine_gnc'
PYVER = f'python{sys.version_info.major}.{sys.version_info.minor}'

# without an output the recorder would write bag_<time> into the working directory
NODE_ARGS: dict = {'bag_recorder': ['--ros-args', '-p', 'output:=' + os.path.join(
    tempfile.gettempdir(), f'marine_gnc_pkg_bag_{os.getpid()}')],
    # without a bag the player exits 2 (test_analyze_player.py); looping it stays up
    'bag_player': ['--ros-args', '-p', 'bag:=' + os.path.join(
        str(REPO), 'test', 'data', 'golden', 'dp_demo_pid_bag'),
        '-p', 'loop:=true']}

BUILD_TIMEOUT = 300.0   # s, colcon build (generous: a loaded 2-core machine)
GRAPH_TIMEOUT = 30.0    # s, all nodes started at once must be on the graph within this
EXIT_TIMEOUT = 10.0     # s, from SIGINT to exit


NODES = [e for e in EXECUTABLES if e not in CLI_TOOLS]


def _tail(path: Path, n: int = 30) -> str:
    try:
        lines = path.read_text(encoding='utf-8', errors='replace').splitlines()
    except OSError:
        return '(no output file)'
    return '\n'.join(lines[-n:])


@pytest.fixture(scope='module')
def install(tmp_path_factory) -> Path:
    """``colcon build`` of the repo into a temp dir; returns the install base."""
    tmp = tmp_path_factory.mktemp('colcon')
    before = set(os.listdir(REPO))
    cmd = [sys.executable, '-m', 'colcon', '--log-base', str(tmp / 'log'), 'build',
           '--paths', str(REPO),  # this package only: no crawl (the venv has package.xml files)
           '--build-base', str(tmp / 'build'), '--install-base', str(tmp / 'install'),
           '--event-handlers', 'console_direct-']
    proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    assert proc.returncode == 0, (
        f'colcon build failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}')
    new = set(os.listdir(REPO)) - before
    assert not new, f'colcon build wrote into the source tree: {sorted(new)}'
    return tmp / 'install'


@pytest.fixture(scope='module')
def node_env(install, domain_id) -> dict:
    """Environment for the installed executables: the installed copy, not the source tree."""
    env = dict(os.environ)
    env['PYTHONPATH'] = str(install / PKG / 'lib' / PYVER / 'site-packages')
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(install / PKG), sys.prefix])
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('MPLBACKEND', 'Agg')
    return env


def test_marker_and_share_files(install):
    share = install / PKG / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    assert (share / PKG / 'package.xml').is_file()
    assert (share / PKG / 'config' / 'vessels' / 'supply_vessel.yaml').is_file()
    for src in sorted((REPO / 'config').rglob('*.yaml')):
        rel = src.relative_to(REPO)
        assert (share / PKG / rel).is_file(), f'{rel} not installed'
    for src in sorted((REPO / 'launch').glob('*.launch.py')):
        assert (share / PKG / 'launch' / src.name).is_file(), f'{src.name} not installed'


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_executable_installed(install, exe):
    path = install / PKG / 'lib' / PKG / exe
    assert path.is_file(), f'{path} missing'
    assert os.access(path, os.X_OK), f'{path} not executable'


@pytest.mark.parametrize('exe', sorted(CLI_TOOLS))
def test_cli_tool_runs(install, node_env, exe):
    path = install / PKG / 'lib' / PKG / exe
    proc = subprocess.run([str(path)] + CLI_TOOLS[exe], env=node_env, capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (
        f'{exe} {" ".join(CLI_TOOLS[exe])} exited {proc.returncode}:\n'
        f'{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}')


@pytest.fixture(scope='module')
def graph(domain_id):
    """A probe node in its own Context on this process's domain, to read the ROS graph."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    probe = rclpy.create_node('test_package_probe', context=ctx)
    yield probe
    probe.destroy_node()
    rclpy.shutdown(context=ctx)


@pytest.fixture(scope='module')
def started(install, node_env, graph, tmp_path_factory) -> dict:
    """Start every node at once (as its own process group); wait until all are on the graph.

    Returns {exe: (Popen, log path, seen on graph)}; leftovers are killed at teardown.
    """
    logs = tmp_path_factory.mktemp('node_logs')
    procs = {}
    for exe in NODES:
        log = logs / f'{exe}.log'
        with open(log, 'w') as out:
            procs[exe] = (subprocess.Popen(
                [str(install / PKG / 'lib' / PKG / exe)] + NODE_ARGS.get(exe, []),
                env=node_env, stdout=out, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True), log)
    seen = set()
    deadline = time.monotonic() + GRAPH_TIMEOUT
    while time.monotonic() < deadline:
        seen |= set(graph.get_node_names()) & set(NODES)
        running = {e for e, (p, _) in procs.items() if p.poll() is None}
        if seen >= running:  # every process still alive is on the graph (or has died)
            break
        time.sleep(0.2)
    yield {e: (p, log, e in seen) for e, (p, log) in procs.items()}
    for p, _ in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.mark.parametrize('exe', NODES)
def test_node_starts_and_stops_on_sigint(started, exe):
    proc, log, seen = started[exe]
    early = proc.poll()
    assert early is None, f'{exe} exited early with code {early}:\n{_tail(log)}'
    assert seen, f'{exe} not on the ROS graph within {GRAPH_TIMEOUT:.0f} s:\n{_tail(log)}'
    os.killpg(proc.pid, signal.SIGINT)
    try:
        code = proc.wait(timeout=EXIT_TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f'{exe} still running {EXIT_TIMEOUT:.0f} s after SIGINT:\n{_tail(log)}')
    assert code == 0, f'{exe} exited {code} on SIGINT:\n{_tail(log)}'
