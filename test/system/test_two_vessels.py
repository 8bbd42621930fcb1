"""Two DP vessels on one ROS graph (issue 15 acceptance 4): a namespace isolates everything,
simulated time included.

Two ``scenario`` runners on this test's ROS domain at once, each a DP vessel holding its
setpoint in its own lockstep loop: ``/vessel1`` with its four nodes in four processes,
``/vessel2`` composed in its runner's process, each started with ``--namespace`` (every node
``-r __ns:=/<ns> -r /clock:=/<ns>/clock``), different seeds. The test's own node watches the
graph meanwhile: ``/clock`` has no publisher and carries nothing; ``/vessel1/clock`` and
``/vessel2/clock`` have one publisher each and each runs forward only (with both
simulators on one clock topic it jumps back and forth, issue 15). Both hold their setpoint
within the dp_demo criteria (position p95 < 1 m, heading p95 < 1.5 deg over the last 100 s).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
import numpy as np
import pytest
import yaml

from marine_gnc.nodes.common import stamp_to_sec
from marine_gnc.runs import analysis

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
CLOCKS = ('/clock', '/vessel1/clock', '/vessel2/clock')


def _hold_scenario(tmp: Path) -> Path:
    """dp_demo (params: dp_demo) shortened to 300 s without the GNSS dropout: the 14 m
    setpoint step at 20 s, figures over 200-300 s."""
    sc = yaml.safe_load((REPO / 'config' / 'scenarios' / 'dp_demo.yaml').read_text())
    sc['name'] = 'dp_hold'
    sc['duration'] = 300.0
    sc['nodes']['simulator'] = {}
    crit = sc['criteria']
    sc['criteria'] = {'window': [200.0, 300.0], 'position_error_p95':
                      crit['position_error_p95'], 'heading_error_p95': crit['heading_error_p95']}
    path = tmp / 'dp_hold.yaml'
    path.write_text(yaml.safe_dump(sc))
    return path


def test_two_namespaced_dp_vessels_each_in_its_own_time(tmp_path, domain_id):
    path = _hold_scenario(tmp_path)
    base = [sys.executable, '-m', 'marine_gnc.nodes.scenario', str(path), '--quiet',
            '--no-plot']
    runs = {'vessel1': ['--namespace', 'vessel1'],
            'vessel2': ['--namespace', 'vessel2', '--composed', '--set', 'simulator.seed=2']}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Node('two_vessel_watch', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    seen = {t: [] for t in CLOCKS}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    for topic in CLOCKS:
        node.create_subscription(Clock, topic,
                                 lambda m, t=topic: seen[t].append(stamp_to_sec(m.clock)), qos)
    procs, logs, pubs = {}, {}, {t: set() for t in CLOCKS}
    try:
        for name, extra in runs.items():
            logs[name] = open(tmp_path / f'{name}.out', 'w')
            procs[name] = subprocess.Popen(base + ['--output', str(tmp_path / name)] + extra,
                                           stdout=logs[name], stderr=subprocess.STDOUT,
                                           env=dict(os.environ), cwd=REPO)
        t_end = time.monotonic() + 240.0       # a guard against a hang, not a criterion
        while time.monotonic() < t_end and any(p.poll() is None for p in procs.values()):
            ex.spin_once(timeout_sec=0.05)
            for t in CLOCKS:
                pubs[t].add(node.count_publishers(t))
        assert all(p.poll() is not None for p in procs.values()), 'runners did not finish'
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)

    out = {n: (tmp_path / f'{n}.out').read_text() for n in runs}
    summaries = {}
    for name, p in procs.items():
        summaries[name] = json.loads((tmp_path / name / 'summary.json').read_text())
        s = summaries[name]
        dp = s['dp']
        print(f'\n{name}: exit {p.returncode}, position p95 {dp["position_error_p95"]:.3f} m, '
              f'heading p95 {dp["heading_error_p95_deg"]:.3f} deg over {dp["window"]}, '
              f'lockstep misses {s["lockstep_misses"]}, wall {s["wall_time_s"]} s, '
              f'composed {s["composed"]}; /{name}/clock: {len(seen["/" + name + "/clock"])} '
              f'ticks seen')
        assert p.returncode == 0 and s['pass'], out[name][-3000:]
        assert s['namespace'] == f'/{name}'
        assert dp['position_error_p95'] < 1.0
        assert dp['heading_error_p95_deg'] < 1.5
        # each runner saw only its own vessel's nodes
        assert s['nodes_diagnostics'] and all(k.startswith(f'/{name}/')
                                              for k in s['nodes_diagnostics'])
        assert s['lockstep_misses'] <= 1
    print(f'publishers seen: { {t: sorted(v) for t, v in pubs.items()} }; ticks on /clock: '
          f'{len(seen["/clock"])}')
    # nothing on the global clock; one simulator per vessel clock, each running forward
    assert seen['/clock'] == [] and pubs['/clock'] == {0}
    for name in runs:
        ticks = np.array(seen[f'/{name}/clock'])
        assert ticks.size > 100
        assert np.all(np.diff(ticks) >= 0.0), f'/{name}/clock went back in time'
        assert max(pubs[f'/{name}/clock']) == 1
    # two vessels, not one seen twice: the ground truths differ (seeds 1 and 2), each
    # sampled once per control period of its own plant
    gt = {}
    for name in runs:
        rec = analysis.read_run(tmp_path / name / 'bag').rec
        t = np.asarray(rec.gt_t)
        assert np.allclose(np.diff(t), 0.1, atol=1e-6)
        assert math.isclose(t[-1], 300.0, abs_tol=1e-6)
        gt[name] = np.asarray(rec.gt_eta)
    assert gt['vessel1'].shape == gt['vessel2'].shape
    assert np.max(np.abs(gt['vessel1'] - gt['vessel2'])) > 0.05
