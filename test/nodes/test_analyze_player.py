"""Issue 15's bag items: ``analyze`` on a bag recorded by hand, ``bag_player``'s exits.

The bags are written with :class:`marine_gnc.bags.BagWriter` as ``bag_recorder`` writes them
(absolute topic names, no run info): a vessel held 1 m North of the setpoint (10, 5) m,
heading 0, stamps 1000-1100 s (a recorder started long after the simulator).

- no criteria in the bag: the figures are reported, ``pass`` is null, exit 0;
- the setpoint from ``dp/setpoint`` (error 1 m), missing (a WARNING line, error against
  (0, 0, 0): |(11, 5)| m), given with ``--setpoint`` (error 1 m, or 90 deg of heading),
  arriving late (a WARNING naming its time);
- the window never starts before the bag (default and ``--window``);
- a bag with a scenario's criteria still gives PASS / FAIL with exit 0 / 1;
- ``bag_player`` exits 0 after playback, stays with ``loop``, exits 2 with one line without
  a bag.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

import pytest

from marine_gnc.bags import BagWriter
from marine_gnc.nodes import analyze
from marine_gnc.runs import analysis

pytestmark = pytest.mark.paced

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

T0, T1 = 1000, 1100


def _bag(path: Path, setpoint_at: float | None = T0, run_info=None) -> Path:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    w = BagWriter(path).open()
    w.add_topic('/ground_truth/odom', 'nav_msgs/msg/Odometry')
    w.add_topic('/dp/setpoint', 'geometry_msgs/msg/PoseStamped')
    if run_info is not None:
        w.set_custom_data(analysis.RUN_INFO_KEY, run_info.to_json())
    for k in range(T0 * 10, T1 * 10 + 1):
        sec, nsec = divmod(k * 10**8, 10**9)
        if setpoint_at is not None and k == int(setpoint_at * 10):
            sp = PoseStamped()
            sp.header.stamp.sec, sp.header.stamp.nanosec = sec, nsec
            sp.header.frame_id = 'map_ned'
            sp.pose.position.x, sp.pose.position.y = 10.0, 5.0
            sp.pose.orientation.w = 1.0
            w.write('/dp/setpoint', k * 10**8, serialize_message(sp))
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.header.frame_id, m.child_frame_id = 'map_ned', 'base_link_frd'
        m.pose.pose.position.x, m.pose.pose.position.y = 11.0, 5.0
        m.pose.pose.orientation.w = 1.0
        w.write('/ground_truth/odom', k * 10**8, serialize_message(m))
    w.close()
    return path


def _analyze(bag: Path, out: Path, *args) -> tuple[int, dict]:
    code = analyze.main([str(bag), '-o', str(out), '--quiet', *args])
    return code, json.loads((out / 'summary.json').read_text())


def _warnings(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith('analyze: WARNING: ')]


def test_bag_without_criteria_gives_figures_and_exit_0(tmp_path, capsys):
    code, s = _analyze(_bag(tmp_path / 'b'), tmp_path / 'o')
    assert code == 0 and s['pass'] is None
    assert s['verdict'] == 'no pass criteria (figures only)' and s['criteria'] == {}
    assert s['dp']['position_error_p95'] == pytest.approx(1.0)
    assert s['dp']['position_error_max'] == pytest.approx(1.0)
    assert s['dp']['heading_error_p95_deg'] == pytest.approx(0.0)
    # default window: the last 200 s, but not before the bag's first message at 1000 s
    assert s['dp']['window'] == [T0, T1]
    assert _warnings(capsys.readouterr().err) == []
    assert 'verdict **no pass criteria (figures only)**' in \
        (tmp_path / 'o' / 'report.md').read_text()


def test_missing_setpoint_is_said_loudly_and_can_be_given(tmp_path, capsys):
    bag = _bag(tmp_path / 'b', setpoint_at=None)
    code, s = _analyze(bag, tmp_path / 'o1')
    (w,) = _warnings(capsys.readouterr().err)
    print(f'\n{w}')
    assert code == 0 and 'no DP setpoint' in w and '(0, 0, 0)' in w and '--setpoint' in w
    assert s['dp']['position_error_p95'] == pytest.approx(math.hypot(11.0, 5.0))
    assert any(n.startswith('WARNING: no DP setpoint') for n in s['notes'])
    code, s = _analyze(bag, tmp_path / 'o2', '--setpoint', '0', '10', '5', '0')
    assert code == 0 and _warnings(capsys.readouterr().err) == []
    assert s['dp']['position_error_p95'] == pytest.approx(1.0)
    # a history: 90 deg from 1050 s on; the window over the second part only
    code, s = _analyze(bag, tmp_path / 'o3', '--setpoint', '0', '10', '5', '0',
                       '--setpoint', '1050', '11', '5', '90', '--window', '1060', '1100')
    assert s['dp']['position_error_p95'] == pytest.approx(0.0, abs=1e-12)
    assert s['dp']['heading_error_p95_deg'] == pytest.approx(90.0)
    # a setpoint that came late (published before the recorder found the topic, then again)
    code, s = _analyze(_bag(tmp_path / 'late', setpoint_at=1050.0), tmp_path / 'o4')
    (w,) = _warnings(capsys.readouterr().err)
    assert 'no DP setpoint before t = 1050.000 s' in w
    with pytest.raises(SystemExit) as exc:
        analyze.main([str(bag), '--setpoint', '0', '1', 'nan', '0'])
    assert exc.value.code == 2


def test_window_never_starts_before_the_bag(tmp_path, capsys):
    bag = _bag(tmp_path / 'b')
    code = analyze.main([str(bag), '-o', str(tmp_path / 'o'), '--window', '500', '1050'])
    out = capsys.readouterr().out
    s = json.loads((tmp_path / 'o' / 'summary.json').read_text())
    assert code == 0 and s['dp']['window'] == [T0, 1050.0]
    assert 'window start 500.000 s is before the bag' in out
    # the in-process reading does the same for the default window of a short run
    run = analysis.read_run(bag)
    assert run.t_first == T0 and run.info.criteria['window'] == [T0, T1]


def test_bag_with_criteria_still_passes_or_fails(tmp_path):
    for limit, want in ((0.5, 1), (2.0, 0)):
        info = analysis.RunInfo(name='hand', duration=float(T1),
                                criteria={'position_error_p95': limit, 'window': [T0, T1]},
                                setpoints=[(float(T0), [10.0, 5.0, 0.0])])
        bag = _bag(tmp_path / f'c{limit}', setpoint_at=None, run_info=info)
        code, s = _analyze(bag, tmp_path / f'o{limit}')
        assert code == want and s['pass'] is (want == 0)
        assert s['verdict'] == ('PASS' if want == 0 else 'FAIL')
        assert s['criteria']['position_error_p95']['value'] == pytest.approx(1.0)


# ------------------------------------------------------------------ bag_player
def _odom_bag(path: Path) -> Path:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    w = BagWriter(path).open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    for i in range(1, 21):
        m = Odometry()
        m.header.stamp.sec = i
        w.write('state/odom', i * 10**7, serialize_message(m))
    w.close()
    return path


def test_bag_player_exits_after_playback_unless_loop(tmp_path):
    from support.rosutil import start_node, stop
    bag = _odom_bag(tmp_path / 'p')
    once = start_node('bag_player', {'bag': str(bag)}, tmp_path)
    assert once.wait(timeout=60) == 0, once.log_path.read_text()
    assert 'played 20 messages' in once.log_path.read_text()
    (tmp_path / 'l').mkdir()
    looping = start_node('bag_player', {'bag': str(bag), 'loop': True, 'rate': 10.0},
                         tmp_path / 'l')
    try:
        # the bag lasts 0.19 s / 10: a player that had stopped would be gone by now
        with pytest.raises(subprocess.TimeoutExpired):
            looping.wait(timeout=5.0)
    finally:
        code = stop(looping)
    assert code == 0, looping.log_path.read_text()


def test_bag_player_without_bag_exits_2_with_one_line(tmp_path):
    from support.rosutil import start_node
    proc = start_node('bag_player', {}, tmp_path)
    assert proc.wait(timeout=60) == 2
    lines = [ln for ln in proc.log_path.read_text().splitlines() if ln.strip()]
    print(f'\n{lines}')
    assert len(lines) == 1 and 'bag' in lines[0] and 'not set' in lines[0]


# ------------------------------------------------------------------ issue 24 item 8, 25 item 6
def test_analyze_of_a_bag_without_messages_exits_2_with_the_reason(tmp_path, capsys):
    """A bag with no message on the run's topics (here: none at all, and only
    /diagnostics): exit 2, one line naming the bag, the topics looked for and what the bag
    has; no summary.json written."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import serialize_message
    w = BagWriter(tmp_path / 'empty').open()
    w.add_topic('/ground_truth/odom', 'nav_msgs/msg/Odometry')
    w.close()
    w = BagWriter(tmp_path / 'diag').open()
    w.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
    w.write('/diagnostics', 10**9, serialize_message(DiagnosticArray()))
    w.close()
    for name, has in (('empty', 'no messages'), ('diag', '/diagnostics 1')):
        code = analyze.main([str(tmp_path / name), '-o', str(tmp_path / f'{name}_o')])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1, err
        assert f'{tmp_path / name}: nothing to analyse' in err[0] and has in err[0]
        assert 'ground_truth/odom' in err[0]
        assert not (tmp_path / f'{name}_o' / 'summary.json').exists()


def test_summary_json_is_strict_json_with_a_reason_for_each_absent_figure(tmp_path):
    """A 30 s bag with ground truth and estimate (shorter than observer_start = 60 s): the
    observer figures are absent. summary.json parses with a parser that refuses NaN, each
    absent figure is null with a reason naming observer_start, the present ones stay."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from marine_gnc.core.jsonout import loads_strict
    w = BagWriter(tmp_path / 'short').open()
    for topic in ('/ground_truth/odom', '/state/odom'):
        w.add_topic(topic, 'nav_msgs/msg/Odometry')
    for k in range(301):
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 10**8, 10**9)
        m.header.frame_id, m.child_frame_id = 'map_ned', 'base_link_frd'
        m.pose.pose.position.x = 1.0
        m.pose.pose.orientation.w = 1.0
        for topic in ('/ground_truth/odom', '/state/odom'):
            w.write(topic, k * 10**8, serialize_message(m))
    w.close()
    assert analyze.main([str(tmp_path / 'short'), '-o', str(tmp_path / 'o'), '--quiet',
                         '--setpoint', '0', '0', '0', '0']) == 0
    text = (tmp_path / 'o' / 'summary.json').read_text()
    assert 'NaN' not in text
    s = loads_strict(text)
    obs = s['observer']
    assert obs['samples'] == 0
    for key in ('position_rms', 'heading_rms_deg'):
        assert obs[key] is None
        assert 'observer_start = 60 s' in obs[f'{key}_reason'], obs
        assert 'the run ends at 30.0 s' in obs[f'{key}_reason'], obs
    assert s['dp']['position_error_p95'] == pytest.approx(1.0)
    assert 'position_error_p95_reason' not in s['dp']


def test_strict_json_replaces_every_non_finite_value():
    import numpy as np
    from marine_gnc.core.jsonout import dumps, loads_strict, strict
    obj = {'a': math.nan, 'b': [1.0, math.inf, np.float64('nan')], 'c': {'d': -math.inf},
           'e': np.array([1.5, np.nan]), 'f': np.int64(3), 'g': 2.5,
           'h': {'x': math.nan, 'x_reason': 'given'}}
    s = loads_strict(dumps(obj, reason=lambda path: 'why ' + '/'.join(map(str, path))
                           if path == ('a',) else None))
    assert s == {'a': None, 'a_reason': 'why a', 'b': [1.0, None, None],
                 'c': {'d': None, 'd_reason': 'not finite (infinite)'}, 'e': [1.5, None],
                 'f': 3, 'g': 2.5, 'h': {'x': None, 'x_reason': 'given'}}
    assert strict(obj)['c'] == {'d': None, 'd_reason': 'not finite (infinite)'}
    with pytest.raises(ValueError, match='NaN'):
        loads_strict('{"a": NaN}')


def test_every_json_file_the_package_writes_goes_through_jsonout():
    """No json.dump / json.dumps in the package outside marine_gnc/core/jsonout.py, except the
    run info stored in a bag (exact floats of a scenario, all finite: RunInfo.to_json)."""
    import re
    root = Path(analysis.__file__).resolve().parent.parent
    allowed = {('runs/analysis.py', 'return json.dumps(asdict(self))')}
    found = set()
    for f in root.rglob('*.py'):
        rel = str(f.relative_to(root))
        if rel == 'core/jsonout.py':
            continue
        for line in f.read_text().splitlines():
            if re.search(r'\bjson\.dumps?\(', line):
                found.add((rel, line.strip()))
    assert found == allowed, found - allowed


def _damaged_odom_bag(path: Path) -> Path:
    """109 odometry messages in 0.1 s chunks, one chunk in the middle with a flipped bit."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    w = BagWriter(path, flush_interval=3600.0).open()
    w.add_topic('/state/odom', 'nav_msgs/msg/Odometry')
    for i in range(109):
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 10**7, 10**9)
        w.write('/state/odom', i * 10**7, serialize_message(m))
        if i % 10 == 9:
            w.flush()
    w.close()
    f = path / f'{path.name}_0.mcap'
    data = bytearray(f.read_bytes())
    data[len(data) // 3] ^= 0x04
    f.write_bytes(bytes(data))
    return path


@pytest.mark.slow
def test_bag_player_exits_1_when_it_stops_on_a_damaged_bag(tmp_path):
    from support.rosutil import start_node
    bag = _damaged_odom_bag(tmp_path / 'd')
    proc = start_node('bag_player', {'bag': str(bag), 'rate': 10.0,
                                     'wait_for_subscribers': 0.0}, tmp_path)
    assert proc.wait(timeout=60) == 1, proc.log_path.read_text()
    text = proc.log_path.read_text()
    print('\n' + text.strip())
    assert 'playback stopped after' in text and 'Traceback' not in text


@pytest.mark.slow
def test_bag_player_started_after_a_subscriber_delivers_every_message(tmp_path, domain_id):
    """Issue 23 item 5: a subscriber is up (its node created and spinning) before the
    player process starts with its defaults; the player waits until the subscriber it sees
    has matched, plays the 109 messages at 100 Hz and waits for their acknowledgement: the
    subscriber has 109 of 109 when the player has exited. Decided on events (the player's
    exit, the count), no wall-clock window."""
    import threading
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from nav_msgs.msg import Odometry
    from support.rosutil import start_node
    w = BagWriter(tmp_path / 'b').open()
    w.add_topic('/state/odom', 'nav_msgs/msg/Odometry')
    from rclpy.serialization import serialize_message
    for i in range(109):
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 10**7, 10**9)
        w.write('/state/odom', i * 10**7, serialize_message(m))
    w.close()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    got = []
    stop = threading.Event()
    th = None
    try:
        node = rclpy.create_node('probe_subscriber', context=ctx)
        node.create_subscription(Odometry, '/state/odom', lambda m: got.append(m.header.stamp),
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        def spin() -> None:
            while not stop.is_set():
                ex.spin_once(timeout_sec=0.05)
        th = threading.Thread(target=spin, daemon=True)
        th.start()
        proc = start_node('bag_player', {'bag': str(tmp_path / 'b')}, tmp_path)
        assert proc.wait(timeout=120) == 0, proc.log_path.read_text()
        text = proc.log_path.read_text()
        n_at_exit = len(got)
        print(f'\n{text.strip()}\nsubscriber: {n_at_exit} of 109 when the player exited')
        assert 'subscriber(s) matched after' in text
        assert n_at_exit == 109
    finally:
        stop.set()
        if th is not None:
            th.join()
        rclpy.shutdown(context=ctx)


def test_old_relative_and_namespaced_bags_give_the_same_figures(tmp_path):
    """Issue 24 item 10: bags now carry absolute topic names (``/ground_truth/odom``, in a
    namespace ``/v1/ground_truth/odom`` with the namespace in custom_data); a bag written
    before, with relative names, and a namespaced one give the same figures."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from marine_gnc.bags import NAMESPACE_KEY
    figures = {}
    for name, prefix, ns in (('absolute', '/', None), ('relative', '', None),
                             ('namespaced', '/v1/', '/v1')):
        w = BagWriter(tmp_path / name).open()
        if ns:
            w.set_custom_data(NAMESPACE_KEY, ns)
        w.add_topic(prefix + 'ground_truth/odom', 'nav_msgs/msg/Odometry')
        for k in range(100, 201):
            m = Odometry()
            m.header.stamp.sec = k
            m.header.frame_id, m.child_frame_id = 'map_ned', 'base_link_frd'
            m.pose.pose.position.x, m.pose.pose.position.y = 3.0, 4.0
            m.pose.pose.orientation.w = 1.0
            w.write(prefix + 'ground_truth/odom', k * 10**9, serialize_message(m))
        w.close()
        code, s = _analyze(tmp_path / name, tmp_path / f'{name}_o', '--setpoint', '0', '0',
                           '0', '0')
        assert code == 0
        figures[name] = (s['dp']['position_error_p95'], s['dp']['window'])
    assert figures['absolute'][0] == pytest.approx(5.0)
    assert figures['relative'] == figures['absolute'] == figures['namespaced']


def _sim_time_bag(path: Path, stamp: float | None, receive: float, run_info=None) -> Path:
    """A run in simulated time 0-100 s (ground truth at 10 Hz, bag time = stamp, as a
    recorder with use_sim_time writes it): the vessel 1 m North of (0, 0) before 50 s and of
    (10, 5) after; a dp/setpoint (10, 5) with header ``stamp`` received at ``receive``."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    w = BagWriter(path).open()
    w.add_topic('/ground_truth/odom', 'nav_msgs/msg/Odometry')
    w.add_topic('/dp/setpoint', 'geometry_msgs/msg/PoseStamped')
    if run_info is not None:
        w.set_custom_data(analysis.RUN_INFO_KEY, run_info.to_json())
    if stamp is not None:
        sp = PoseStamped()
        sp.header.stamp.sec, sp.header.stamp.nanosec = divmod(int(round(stamp * 1e9)), 10**9)
        sp.header.frame_id = 'map_ned'
        sp.pose.position.x, sp.pose.position.y = 10.0, 5.0
        sp.pose.orientation.w = 1.0
        w.write('/dp/setpoint', int(round(receive * 1e9)), serialize_message(sp))
    for k in range(1, 1001):
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 10**8, 10**9)
        m.header.frame_id, m.child_frame_id = 'map_ned', 'base_link_frd'
        m.pose.pose.position.x, m.pose.pose.position.y = (11.0, 5.0) if k >= 500 else (1.0, 0.0)
        m.pose.pose.orientation.w = 1.0
        w.write('/ground_truth/odom', k * 10**8, serialize_message(m))
    w.close()
    return path


def test_setpoints_off_the_run_time_line_are_matched_by_receive_time(tmp_path, capsys):
    """Issue 25 item 5: a setpoint stamped 0 (``setpoint dp``, ``ros2 topic pub``) or with
    the wall clock, received at simulated 50 s, is put at 50 s by the bag's receive time;
    one stamped 50 s (on the time line) by its stamp even when the recorder's bag time is
    the wall clock. Each gives the p95 of the scenario's own record of the run (setpoint at
    50 s in its run info): 1 m, within 1 % (here exactly); the note says which time was
    used. Without the matching: 11.2 m (stamp 0 taken as 0 s: 10.3 m)."""
    ref = analysis.RunInfo(name='ref', duration=100.0, criteria={'window': [0.0, 100.0]},
                           setpoints=[(50.0, [10.0, 5.0, 0.0])])
    _, want = _analyze(_sim_time_bag(tmp_path / 'ref', None, 0.0, ref), tmp_path / 'ref_o')
    p95 = want['dp']['position_error_p95']
    assert p95 == pytest.approx(1.0)
    wall = 1798064720.186
    lines = [f'scenario record (setpoint at 50 s in its run info): p95 {p95:.4f} m']
    for name, stamp, receive, how in (('zero', 0.0, 50.0, 'by the bag\'s receive time'),
                                      ('wall', wall, 50.0, 'by the bag\'s receive time'),
                                      ('sim', 50.0, wall, 'by their stamps')):
        code, s = _analyze(_sim_time_bag(tmp_path / name, stamp, receive),
                           tmp_path / f'{name}_o', '--window', '0', '100')
        got = s['dp']['position_error_p95']
        note = next(n for n in s['notes'] if n.startswith('dp/setpoint:'))
        lines.append(f'{name}: stamp {stamp:.3f} s, received {receive:.3f} s: p95 {got:.4f} '
                     f'm; {note}')
        assert code == 0 and abs(got - p95) <= 0.01 * p95, lines[-1]
        assert how in note, note
        # before 50 s the run has no setpoint, which is said, at 50 s (not at a wall time)
        warned = _warnings(capsys.readouterr().err)
        assert warned and all('before t = 50.000 s' in w for w in warned), warned
    print('\n  ' + '\n  '.join(lines))
    # what the stamps alone give (the behaviour before): far off
    code, s = _analyze(_sim_time_bag(tmp_path / 'z2', 0.0, 50.0), tmp_path / 'z2_o',
                       '--window', '0', '100', '--setpoint', '0', '10', '5', '0')
    assert s['dp']['position_error_p95'] > 10.0
