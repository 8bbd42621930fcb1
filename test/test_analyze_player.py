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

sys.path.insert(0, str(Path(__file__).resolve().parent))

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
    from rosutil import start_node, stop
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
    from rosutil import start_node
    proc = start_node('bag_player', {}, tmp_path)
    assert proc.wait(timeout=60) == 2
    lines = [ln for ln in proc.log_path.read_text().splitlines() if ln.strip()]
    print(f'\n{lines}')
    assert len(lines) == 1 and 'bag' in lines[0] and 'not set' in lines[0]
