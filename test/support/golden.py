"""Golden runs: seeded lockstep loops across processes, recorded once; two kinds of check.

*Regression against a recording* (:func:`compare`): a run of the current code against the
``.npz`` files in ``test/data/golden`` (recorded on one machine; ``README.md`` there says
which), with the stated tolerance :func:`tolerance`. The same code gives other last bits on
another CPU (numpy dispatches its float64 kernels by CPU feature, OpenBLAS picks its kernels
by CPU), so a stored float result is never compared bitwise or by hash.

*Determinism* (:func:`bitwise`): two runs made in the same test session on the same machine
(four processes against one, composed against separate, replay against live), compared to
the last bit.

Each run: every node in its own process, the simulator in lockstep without a
``lockstep_timeout`` (it waits while the loop's nodes are alive: no wall-clock miss however
loaded the machine is), started paused; the probe waits until every node is on the graph,
publishes the setpoint, then unpauses; it keeps every message stamped up to ``t_end`` of
``ground_truth/odom``, ``actuators/command`` and (DP) ``control/tau``. The DP pid run also
keeps its bag (via the ``scenario`` runner) so the recorded sensor inputs can be replayed
into the current observer and controller.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

TESTS = Path(__file__).resolve().parents[1]
DATA = TESTS / 'data' / 'golden'
if str(TESTS) not in sys.path:          # run as a script: support.rosutil from test/
    sys.path.insert(0, str(TESTS))

SIM = {'lockstep': True, 'paused': True, 'real_time_factor': 1000.0, 'seed': 7}
GT = {'state/odom': 'ground_truth/odom'}
DP_SP = ('dp/setpoint', (5.0, 5.0, math.radians(10.0)))


def _dp(observer: str, law: str, t_end: float = 40.0) -> dict:
    return {'nodes': {'simulator': dict(SIM), observer: {'use_sim_time': True},
                      'dp_controller': {'use_sim_time': True, 'law': law},
                      'allocation': {'use_sim_time': True}},
            'remap': {}, 'setpoint': DP_SP, 't_end': t_end, 'tau': True}


def _cs2() -> dict:
    from marine_gnc.core.config import load_yaml, resolve
    s = load_yaml(resolve('scenarios', 'cs2_spath'))
    x0, g = s['initial']['eta'], s['guidance']
    nodes = {
        'simulator': dict(SIM, vessel=s['vessel'], initial_position=x0[:2],
                          initial_heading=x0[2], initial_speed=s['initial']['nu'][0],
                          step_size=0.05, control_period=0.1),
        'autopilot': {'vessel': s['vessel'], 'law': 'los_backstepping', 'use_sim_time': True,
                      'reference.wn': 1.0, 'reference.r_max': 1.0, 'reference.a_max': 1.0},
        'los_guidance': {
            'method': g['method'], 'enclosure_radius': g['enclosure_radius'],
            'acceptance_radius': g['acceptance_radius'], 'switching': g['switching'],
            'approach_first': g['approach_first'], 'speed': s['speed'], 'use_sim_time': True,
            'waypoints': [float(v) for p in s['route'] for v in p]}}
    return {'nodes': nodes, 'remap': {'autopilot': GT, 'los_guidance': GT},
            'setpoint': None, 't_end': 30.0, 'tau': False}


LOOPS = {
    'dp_kalman_pid': _dp('kalman_observer', 'pid'),
    'dp_kalman_lqr': _dp('kalman_observer', 'lqr'),
    'dp_kalman_backstepping': _dp('kalman_observer', 'backstepping'),
    'dp_passive_pd_bias': _dp('passive_observer', 'pd_bias'),
    'dp_kalman_wopc': _dp('kalman_observer', 'wopc'),
    'autopilot_container_ship': {
        'nodes': {'simulator': dict(SIM, vessel='container_ship'),
                  'autopilot': {'use_sim_time': True, 'law': 'sliding_mode'}},
        'remap': {'autopilot': GT}, 'setpoint': ('autopilot/heading', math.radians(20.0)),
        't_end': 40.0, 'tau': False},
    'rrd_container_ship': {
        'nodes': {'simulator': dict(SIM, vessel='container_ship', initial_speed=7.3,
                                    step_size=0.1, wave_hs=2.0, wave_tp=8.0,
                                    wave_direction_from=math.radians(30.0) - math.pi),
                  'rrd_controller': {'use_sim_time': True, 'enabled': True,
                                     'design_model': 'linearized', 'T_l': 0.0}},
        'remap': {'rrd_controller': GT}, 'setpoint': None, 't_end': 40.0, 'tau': False},
    'auv_depth': {
        'nodes': {'simulator': dict(SIM, vessel='auv'),
                  'autopilot': {'use_sim_time': True, 'vessel': 'auv'}},
        'remap': {'autopilot': GT}, 'setpoint': ('autopilot/depth', 5.0),
        't_end': 30.0, 'tau': False},
    'cs2_spath': _cs2(),
}

#: scenario-runner golden runs (the runner's own timeline), bag kept for ``dp_pid``
SCENARIOS = {
    'scenario_dp_demo_pid': ('dp_demo', ['dp_controller.law=pid'], 60.0),
    'scenario_separation_principle': ('separation_principle', [], 60.0),
}


def _rows_odom(msgs, t_end):
    from marine_gnc.nodes import common as c
    rows = []
    for m in msgs:
        t = c.stamp_to_sec(m.header.stamp)
        if t <= t_end + 1e-9:
            p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            rows.append((t, p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.linear.x, v.linear.y,
                         v.linear.z, v.angular.x, v.angular.y, v.angular.z))
    return np.array(rows)


def _rows_joint(msgs, t_end):
    from marine_gnc.nodes import common as c
    rows = []
    for m in msgs:
        t = c.stamp_to_sec(m.header.stamp)
        if t <= t_end + 1e-9:
            rows.append([t] + list(m.position) + list(m.velocity) + list(m.effort))
    return np.array(rows)


def _rows_wrench(msgs, t_end):
    from marine_gnc.nodes import common as c
    rows = []
    for m in msgs:
        t = c.stamp_to_sec(m.header.stamp)
        if t <= t_end + 1e-9:
            f, q = m.wrench.force, m.wrench.torque
            rows.append((t, f.x, f.y, f.z, q.x, q.y, q.z))
    return np.array(rows)


def run_loop(name: str, domain_id: int, tmp: Path) -> dict[str, np.ndarray]:
    """Run one loop of LOOPS across processes; arrays of what it published."""
    from support.rosutil import start_node, stop

    loop = LOOPS[name]
    tmp.mkdir(parents=True, exist_ok=True)
    procs = {n: start_node(n, p, tmp, remap=loop['remap'].get(n))
             for n, p in loop['nodes'].items()}
    try:
        return probe_loop(name, domain_id, procs)
    finally:
        for p in procs.values():
            stop(p)


def probe_loop(name: str, domain_id: int, procs: dict,
               probe_name: str = 'golden_probe') -> dict[str, np.ndarray]:
    """Drive the started loop ``name`` of LOOPS (``procs``: its processes, whose logs a
    failure shows): wait for its graph, send the setpoint, unpause the simulator, record
    until ``t_end``; arrays of what it published."""
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from marine_gnc.nodes import common as c
    from support.rosutil import Probe

    loop = LOOPS[name]
    t_end = loop['t_end']
    deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
    probe = Probe(domain_id, probe_name, use_sim_time=True)
    try:
        probe.listen(Odometry, c.GT_ODOM, c.GROUND_TRUTH_QOS)
        probe.listen(JointState, c.ACTUATOR_COMMAND, deep)
        if loop['tau']:
            probe.listen(WrenchStamped, c.CONTROL_TAU, deep)
        pub = msg = None
        if loop['setpoint'] is not None:
            topic, value = loop['setpoint']
            if topic == 'dp/setpoint':
                pub = probe.node.create_publisher(PoseStamped, topic, c.RELIABLE_QOS)
                msg = c.make_pose(value, c.sec_to_stamp(0.0))
            else:
                pub = probe.node.create_publisher(Float64, topic, c.RELIABLE_QOS)
                msg = Float64(data=float(value))
        consumers = [n for n in loop['nodes'] if n != 'simulator']
        node = probe.node

        def graph_ready():
            names = set(node.get_node_names())
            return (set(consumers) <= names and node.count_publishers(c.GT_ODOM) >= 1
                    and node.count_publishers(c.ACTUATOR_COMMAND) >= 1
                    and (pub is None or pub.get_subscription_count() >= 1))
        assert probe.spin_until(graph_ready, 90.0), \
            {n: p.log_path.read_text()[-800:] for n, p in procs.items()}
        probe.spin_for(1.5)          # let the data paths match
        if pub is not None:
            pub.publish(msg)
            probe.spin_for(0.5)
        client = AsyncParameterClient(node, 'simulator')
        assert client.wait_for_services(timeout_sec=30.0)
        for _ in range(5):
            fut = client.set_parameters([Parameter('paused', value=False)])
            if probe.spin_until(fut.done, 5.0):
                assert fut.result().results[0].successful
                break
        else:
            raise AssertionError('simulator did not unpause')
        gt = probe.msgs[c.GT_ODOM]
        t_wall = time.monotonic() + 300.0
        while time.monotonic() < t_wall and not (
                gt and c.stamp_to_sec(gt[-1].header.stamp) >= t_end + 0.25):
            probe.spin_for(0.2)
        probe.spin_for(0.5)
        out = {'ground_truth': _rows_odom(gt, t_end),
               'command': _rows_joint(probe.msgs[c.ACTUATOR_COMMAND], t_end)}
        if loop['tau']:
            out['tau'] = _rows_wrench(probe.msgs[c.CONTROL_TAU], t_end)
        return out
    finally:
        probe.close()


def run_scenario(name: str, tmp: Path, keep_bag: Path | None = None) -> dict[str, np.ndarray]:
    """Run one SCENARIOS entry through the ``scenario`` runner; arrays from its bag."""
    from marine_gnc.bags import BagReader
    scenario, sets, duration = SCENARIOS[name]
    out = tmp / name
    args = [sys.executable, '-m', 'marine_gnc.nodes.scenario', scenario, '--output', str(out),
            '--duration', str(duration), '--quiet', '--no-plot']
    for s in sets:
        args += ['--set', s]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert (out / 'bag' / 'metadata.yaml').exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary.get('lockstep_misses') <= 1, summary.get('lockstep_misses')  # start-up
    topics = {'ground_truth/odom': [], 'actuators/command': [], 'control/tau': [],
              'state/odom': []}
    with BagReader(out / 'bag') as r:
        for topic, _, m in r.messages(list(topics)):
            topics[r.relative(topic)].append(m)
    res = {'ground_truth': _rows_odom(topics['ground_truth/odom'], duration),
           'command': _rows_joint(topics['actuators/command'], duration),
           'tau': _rows_wrench(topics['control/tau'], duration),
           'state': _rows_odom(topics['state/odom'], duration)}
    if keep_bag is not None:
        shutil.rmtree(keep_bag, ignore_errors=True)
        shutil.copytree(out / 'bag', keep_bag)
    return res


def _overrides(sets: list[str]) -> dict:
    out: dict = {}
    for s in sets:
        key, value = s.split('=', 1)
        node, name = key.split('.', 1)
        out.setdefault(node, {})[name] = value
    return out


def run_in_process(name: str, nodes_override: dict | None = None) -> dict[str, np.ndarray]:
    """The DP golden loop or scenario ``name`` on the loop objects in this process
    (``marine_gnc.runs.dp_stack``); ``nodes_override``: {node: {param: value}} on top."""
    from marine_gnc.runs.dp_stack import DPStack, scenario_stack
    from marine_gnc.runs.scenario import load_scenario
    extra = nodes_override or {}
    if name in SCENARIOS:
        scenario, sets, duration = SCENARIOS[name]
        over = _overrides(sets)
        for n, p in extra.items():
            over.setdefault(n, {}).update(p)
        return scenario_stack(load_scenario(scenario), over).run(duration).arrays()
    loop = LOOPS[name]
    nodes = {n: {k: v for k, v in p.items() if k not in ('paused', 'lockstep_timeout')}
             for n, p in loop['nodes'].items()}
    for n, p in extra.items():
        nodes[n].update(p)
    stack = DPStack(nodes)
    stack.send_setpoint(loop['setpoint'][1], 0.0)   # published (stamp 0) before time starts
    return stack.run(loop['t_end']).arrays()


#: Regression tolerance (issue 23): column j of a signal may differ from the recording by
#: ``scale_j * (REL_0 + REL_RATE * t)`` at simulated time t, scale_j = max_t |ref_j| (a column
#: that is zero throughout must stay exactly zero, the stamps exactly equal). Measured on
#: every golden run: numpy's X86_V2 baseline against its AVX-512 kernels and OpenBLAS forced
#: to Sandybridge against SkylakeX/Zen differ by at most 2.1e-2 of this bound (backstepping
#: commands; 1e-5..1e-3 elsewhere, 1e-15 m on the craft runs), while a 1e-3 relative change
#: of the pid law's ``wn`` exceeds it 1.1e5 times and another seed 3.7e7 times
#: (``test_golden_tolerance_catches_a_gain_change_and_a_seed``).
REL_0 = 1e-8
REL_RATE = 1e-8     # per simulated second: round-off grows along a closed-loop run


def tolerance(ref: np.ndarray) -> np.ndarray:
    """Allowed |got - ref| per sample and column of a golden signal (t in column 0)."""
    scale = np.abs(ref[:, 1:]).max(axis=0) if len(ref) else np.zeros(ref.shape[1] - 1)
    return scale[None, :] * (REL_0 + REL_RATE * ref[:, :1])


def excess(ref: np.ndarray, got: np.ndarray) -> float:
    """Largest |got - ref| / tolerance over a signal (inf where stamps, shapes or an exactly
    zero column differ)."""
    if ref.shape != got.shape or not np.array_equal(ref[:, :1], got[:, :1]):
        return math.inf
    d = np.abs(got[:, 1:] - ref[:, 1:])
    tol = tolerance(ref)
    if np.any(d[tol == 0.0] != 0.0) or not np.all(np.isfinite(got)):
        return math.inf
    return float((d[tol > 0.0] / tol[tol > 0.0]).max(initial=0.0))


def compare(name: str, got: dict[str, np.ndarray]) -> list[str]:
    """Signals of ``got`` beyond :func:`tolerance` of the recorded golden run ``name`` (empty:
    within it)."""
    ref = np.load(DATA / f'{name}.npz')
    bad = []
    for key in ref.files:
        a, b = ref[key], got.get(key)
        if b is None:
            bad.append(f'{key}: missing')
            continue
        r = excess(a, b)
        if r > 1.0:
            bad.append(f'{key}: {r:.3g} x the tolerance' if math.isfinite(r) else
                       f'{key}: stamps or shape {b.shape} differ from the golden {a.shape}')
    return bad


def worst(name: str, got: dict[str, np.ndarray]) -> float:
    """The largest :func:`excess` over the signals of a golden run (for the logs)."""
    ref = np.load(DATA / f'{name}.npz')
    return max(excess(ref[k], got[k]) if k in got else math.inf for k in ref.files)


def bitwise(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> list[str]:
    """Determinism: the signals of two runs made here that are not equal to the last bit."""
    bad = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if x is None or y is None:
            bad.append(f'{key}: in one run only')
        elif x.shape != y.shape:
            bad.append(f'{key}: shape {x.shape} against {y.shape}')
        elif not np.array_equal(x, y):
            d = np.abs(x - y)
            i = int(np.argmax(d.max(axis=1)))
            bad.append(f'{key}: differs from t = {x[i, 0]:.2f} s by up to {d.max():.3g}')
    return bad


def main() -> None:
    import os
    cmd = sys.argv[1] if len(sys.argv) > 1 else 'record'
    names = sys.argv[2:] or list(LOOPS) + list(SCENARIOS)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = int(os.environ.setdefault('ROS_DOMAIN_ID', '77'))
    DATA.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix='golden_'))
    for name in names:
        t0 = time.monotonic()
        if name in SCENARIOS:
            keep = DATA / 'dp_demo_pid_bag' if name == 'scenario_dp_demo_pid' else None
            got = run_scenario(name, tmp, keep if cmd == 'record' else None)
        else:
            got = run_loop(name, domain, tmp / name)
        if cmd == 'record':
            np.savez_compressed(DATA / f'{name}.npz', **got)
            print(f'{name}: recorded {", ".join(f"{k} {v.shape}" for k, v in got.items())} '
                  f'in {time.monotonic() - t0:.0f} s')
        else:
            print(f'{name}: {compare(name, got) or "within tolerance"} '
                  f'(worst {worst(name, got):.2g} of the tolerance)')


if __name__ == '__main__':
    main()
