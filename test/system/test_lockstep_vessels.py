"""Several DP vessels in lockstep on one ROS domain (issue 25, items 1 and 2).

Each vessel is started by hand with the README's recipe: every node a process of its own
with ``--ros-args -r __ns:=/<ns> -r /clock:=/<ns>/clock``; the simulator in lockstep (its
queries and the nodes' answers on ``/<ns>/lockstep/...``). A vessel's trajectory (ground
truth, seeded) in a group of two and of three, its nodes started one after the other in an
order mixing the vessels (a controller before its simulator, a simulator last), is bitwise
the one of the same vessel alone on the domain; each vessel starts (its clock leaves 0)
within 10 s of its last node on the graph (1-4 s quiet), without the 20 s "starting
anyway" fallback and without hearing another vessel's nodes. Meanwhile the test's node
watches ``/clock`` (no publisher, nothing sent) and each vessel's clock (one publisher,
forward only), and no node restarts its time line.
"""

from __future__ import annotations

import time
from pathlib import Path

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

#: simulated seconds compared (150 control periods)
T_END = 15.0
NODES = ('simulator', 'kalman_observer', 'dp_controller', 'allocation')
SEEDS = {'v1': 1, 'v2': 2, 'v3': 3}


def _params(node: str, seed: int) -> dict:
    if node == 'simulator':
        # real time x 10: a simulator started last (its loop already up) runs at once; the
        # probe, whose discovery lags on a loaded machine, then still finds the first 15 s in
        # the ground truth's transient-local history (1000 samples: 10 s of wall time here;
        # at x 1000 they were gone after about 2 s, and a hog run compared nothing)
        return {'lockstep': True, 'real_time_factor': 10.0, 'seed': seed}
    return {'use_sim_time': True}


def _fleet(order: list[tuple[str, str]], domain_id: int, tmp: Path) -> dict:
    """Start the (namespace, node) processes in ``order``, each once the one before is on
    the graph; run every vessel to ``T_END``. {ns: (ground-truth rows, s from its last node
    on the graph to its clock leaving 0, the logs' text, publishers seen per clock topic)}."""
    vessels = sorted({ns for ns, _ in order})
    probe = Probe(domain_id, 'fleet_probe')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    clocks: dict[str, list] = {t: [] for t in ['/clock'] + [f'/{v}/clock' for v in vessels]}
    for topic in clocks:
        probe.node.create_subscription(
            Clock, topic, lambda m, t=topic: clocks[t].append(c.stamp_to_sec(m.clock)), qos)
    for v in vessels:
        probe.listen(Odometry, f'/{v}/{c.GT_ODOM}', c.GROUND_TRUTH_QOS)
    publishers = {t: set() for t in clocks}
    procs: dict = {}
    last_node: dict[str, float] = {}
    started: dict[str, float] = {}

    def on_graph() -> set:
        return {(ns.strip('/'), n) for n, ns in probe.node.get_node_names_and_namespaces()}

    def watch() -> None:
        now = time.monotonic()
        here = on_graph()
        for v in vessels:
            if v not in last_node and all((v, n) in here for n in NODES):
                last_node[v] = now
            if v not in started and any(t > 0.0 for t in clocks[f'/{v}/clock']):
                started[v] = now
        for t in clocks:
            publishers[t].add(probe.node.count_publishers(t))

    try:
        for ns, node in order:
            (tmp / ns).mkdir(parents=True, exist_ok=True)
            procs[ns, node] = start_node(node, _params(node, SEEDS[ns]), tmp / ns,
                                         remap={'__ns': f'/{ns}', '/clock': f'/{ns}/clock'})
            assert probe.spin_until(lambda: (watch(), (ns, node) in on_graph())[1], 60.0), \
                procs[ns, node].log_path.read_text()[-2000:]

        def done() -> bool:
            watch()
            return all(probe.msgs[f'/{v}/{c.GT_ODOM}'] and c.stamp_to_sec(
                probe.msgs[f'/{v}/{c.GT_ODOM}'][-1].header.stamp) >= T_END for v in vessels)
        # a guard against a hang, not a criterion
        assert probe.spin_until(done, 240.0), {k: p.log_path.read_text()[-1500:]
                                               for k, p in procs.items()}
    finally:
        for p in procs.values():
            stop(p)
        probe.close()
    out = {}
    for v in vessels:
        rows = []
        for m in probe.msgs[f'/{v}/{c.GT_ODOM}']:
            t = c.stamp_to_sec(m.header.stamp)
            if t <= T_END:
                p, q, w = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
                rows.append((t, p.x, p.y, q.z, q.w, w.linear.x, w.linear.y, w.angular.z))
        logs = {n: procs[v, n].log_path.read_text() for n in NODES}
        out[v] = (np.array(rows), started[v] - last_node[v], logs, clocks[f'/{v}/clock'])
    out['/clock'] = (clocks['/clock'], publishers)
    return out


@pytest.fixture(scope='module')
def alone(tmp_path_factory, domain_id) -> dict:
    """Each vessel alone on the domain: {ns: ground-truth rows}."""
    out = {}
    for v in SEEDS:
        run = _fleet([(v, n) for n in NODES], domain_id, tmp_path_factory.mktemp(f'alone_{v}'))
        out[v] = run[v][0]
    return out


def _check_group(run: dict, alone: dict, vessels) -> None:
    ticks, publishers = run['/clock']
    for v in vessels:
        rows, latency, logs, clock = run[v]
        moved = np.ptp(rows[:, 1:3], axis=0).max()
        print(f'{v}: {len(rows)} samples to t = {rows[-1, 0]:.1f} s, moved {moved:.3f} m, '
              f'started {latency:.2f} s after its last node was on the graph, largest '
              f'difference from the run alone {np.abs(rows - alone[v]).max():.3g}; '
              f'publishers of /{v}/clock seen: {sorted(publishers[f"/{v}/clock"])}')
        assert len(rows) >= round(T_END / 0.1) and moved > 0.0
        assert rows.shape == alone[v].shape and np.array_equal(rows, alone[v])
        # the start is the simulator's census of its loop (an event), not the 20 s fallback
        # (asserted below); this wall time, from the probe's view of the last node to its
        # view of the clock leaving 0, holds the probe's own discovery lag: 1-4 s quiet,
        # 5.6 s once under a 2-core hog, so the bound is half the fallback
        assert latency <= 10.0
        sim = logs['simulator']
        assert 'starting anyway' not in sim
        others = [o for o in SEEDS if o != v]
        assert not any(f'/{o}/' in sim for o in others), sim[-2000:]
        assert all('time line restarted' not in text for text in logs.values())
        assert np.all(np.diff(clock) >= 0.0) and max(publishers[f'/{v}/clock']) == 1
    print(f'/clock: {len(ticks)} ticks, publishers seen {sorted(publishers["/clock"])}')
    assert ticks == [] and publishers['/clock'] == {0}


def test_two_vessels_in_lockstep_started_interleaved(alone, domain_id, tmp_path):
    order = [('v2', 'dp_controller'), ('v1', 'simulator'), ('v2', 'allocation'),
             ('v1', 'kalman_observer'), ('v2', 'simulator'), ('v1', 'allocation'),
             ('v2', 'kalman_observer'), ('v1', 'dp_controller')]
    _check_group(_fleet(order, domain_id, tmp_path), alone, ('v1', 'v2'))


def test_three_vessels_in_lockstep_started_interleaved(alone, domain_id, tmp_path):
    order = [('v3', 'allocation'), ('v1', 'dp_controller'), ('v2', 'simulator'),
             ('v3', 'kalman_observer'), ('v1', 'allocation'), ('v2', 'dp_controller'),
             ('v1', 'kalman_observer'), ('v3', 'dp_controller'), ('v2', 'allocation'),
             ('v1', 'simulator'), ('v2', 'kalman_observer'), ('v3', 'simulator')]
    _check_group(_fleet(order, domain_id, tmp_path), alone, ('v1', 'v2', 'v3'))
