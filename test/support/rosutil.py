"""Helpers for tests that run nodes as separate OS processes."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
import yaml

REPO = Path(__file__).resolve().parents[2]


def start_node(name: str, params: dict, tmp: Path, module: str | None = None,
               remap: dict | None = None):
    """Start ``python -m marine_gnc.nodes.<name>`` in its own session with a params file
    (and ``-r from:=to`` for each ``remap`` entry)."""
    pf = tmp / f'params_{name}.yaml'
    pf.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    log = open(tmp / f'{name}.log', 'w')
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    proc = subprocess.Popen(
        [sys.executable, '-m', module or f'marine_gnc.nodes.{name}', '--ros-args',
         '--params-file', str(pf)] + [a for k, v in (remap or {}).items()
                                      for a in ('-r', f'{k}:={v}')],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    proc.log_path = tmp / f'{name}.log'
    return proc


def route_msg(route, frame: str = 'map_ned'):
    """nav_msgs/Path of (north, east) or (x, y) pairs in ``frame`` (the poses' own frames
    left empty, orientation identity)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    msg = PathMsg()
    msg.header.frame_id = frame
    for a, b in route:
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = float(a), float(b)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def stop(proc, timeout: float = 10.0) -> int:
    """SIGINT the process group; SIGKILL after ``timeout``; return the exit code."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return -9


class Spinner:
    """Mixin for test harnesses that own an executor ``self.ex``."""

    def spin_until(self, cond, timeout: float = 5.0) -> bool:
        """Spin until ``cond()`` is true or ``timeout`` wall seconds pass."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.01)
            if cond():
                return True
        return bool(cond())

    def spin_for(self, seconds: float) -> None:
        """Spin for a while."""
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.01)


class NodeHarness(Spinner):
    """In-process harness: the node under test ``self.node`` and a ``self.helper`` node on
    the context ``self.ctx``, spun by ``self.ex``."""

    def close(self) -> None:
        """Stop the executor, destroy both nodes and shut the context down."""
        self.ex.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()
        rclpy.shutdown(context=self.ctx)


class Probe(Spinner):
    """An in-process node on its own Context (the test's side of the graph)."""

    def __init__(self, domain_id: int, name: str = 'probe', use_sim_time: bool = False):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        from rclpy.parameter import Parameter
        over = [Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)]
        self.node = Node(name, context=self.ctx, parameter_overrides=over)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.msgs: dict[str, list] = {}

    def listen(self, cls, topic: str, qos) -> None:
        """Keep every message received on ``topic``."""
        self.msgs.setdefault(topic, [])
        self.node.create_subscription(cls, topic, lambda m: self.msgs[topic].append(m), qos)

    def status(self, node: str):
        """Latest /diagnostics status of ``node`` as (level, message, values), or None
        (needs ``listen`` on /diagnostics)."""
        from marine_gnc.nodes.common import DIAGNOSTICS, diag_level
        for arr in reversed(self.msgs.get(DIAGNOSTICS, [])):
            for st in arr.status:
                if st.name.endswith('/' + node):
                    return diag_level(st), st.message, {kv.key: kv.value for kv in st.values}
        return None

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)
