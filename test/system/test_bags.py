"""Issue 7: record, replay and analyse runs with rosbags.

One closed-loop DP run (the dp_demo scenario shortened to 30 s, setpoint step at 5 s, a 2 s
GNSS dropout at 20-22 s, figures over 15-30 s) is recorded once by the ``scenario`` runner
and shared by the module. Against it:

1. round trip: its gnss/fix, imu/data, control/tau and allocation/achieved_tau replayed
   (paced: each IMU message waits for the observer's answer) into a fresh
   ``kalman_observer`` process give state/odom estimates equal to the recorded ones;
2. metadata and messages read back with rosbags' Jazzy typestore and with the independent
   ``mcap`` reader: counts per topic equal the messages the runner received, the metadata
   has the fields and version 9 that Jazzy's rosbag2 writes;
3. ``bag_recorder`` stopped by SIGINT / SIGTERM mid-run leaves a readable bag;
4. ``analyze`` on the bag reproduces the runner's summary numbers exactly;
plus the bad-input cases of the issue (path exists, no metadata, truncated, unknown
storage, corrupt message, type not installed, bad remap).
"""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys

import pytest
import yaml

from marine_gnc import bags
from marine_gnc.bags import BagError, BagReader, BagWriter

pytestmark = [pytest.mark.slow, pytest.mark.paced]

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SENSOR_AND_TAU = ['gnss/fix', 'imu/data', 'control/tau', 'allocation/achieved_tau']


def _odom_tuple(m):
    p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return (p.x, p.y, q.x, q.y, q.z, q.w, v.linear.x, v.linear.y, v.angular.z,
            tuple(m.pose.covariance))


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A 30 s lockstep DP run recorded by the scenario runner: (out dir, summary)."""
    tmp = tmp_path_factory.mktemp('dp_rec')
    sc = yaml.safe_load((REPO / 'config' / 'scenarios' / 'dp_demo.yaml').read_text())
    sc['name'] = 'dp_short'
    sc['duration'] = 30.0
    sc['timeline'][0]['t'] = 5.0
    sc['nodes']['simulator']['gnss_dropout_windows'] = [20.0, 22.0]
    # A lockstep miss (the simulator stepping on after lockstep_timeout without the command)
    # lets the observer run a tick with a late tau, which depends on arrival order and no
    # replay can reproduce. One miss is always there: the first IMU tick, before the first
    # fix, has no estimate and so no command. A 3 s timeout keeps a loaded machine from
    # adding more, and the run is recorded again (once) if it did.
    sc['nodes']['simulator']['lockstep_timeout'] = 3.0
    sc['criteria'].update({'window': [15.0, 30.0], 'observer_start': 10.0,
                           'reconverge_time': 2.0})
    path = tmp / 'dp_short.yaml'
    path.write_text(yaml.safe_dump(sc))
    for attempt in range(2):
        out = tmp / f'run{attempt}'
        proc = subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.scenario', str(path),
                               '--output', str(out), '--quiet'],
                              capture_output=True, text=True, timeout=300)
        assert (out / 'summary.json').exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
        summary = json.loads((out / 'summary.json').read_text())
        assert 'error' not in summary, summary['error']
        if summary['lockstep_misses'] <= 1:
            break
    assert summary['lockstep_misses'] <= 1, summary['lockstep_misses']
    return out, summary


# ------------------------------------------------------------------ acceptance 1
def test_replayed_sensors_and_tau_reproduce_the_observer_estimates(recorded, tmp_path,
                                                                   domain_id):
    """A fresh kalman_observer fed the recorded inputs gives the recorded estimates.

    The filter is deterministic given its inputs and stamps, and paced playback removes
    what transport could change (loss of best-effort messages, arrival order of a tau and
    the next IMU message), so the estimates are compared bitwise (tolerance 0)."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message
    from nav_msgs.msg import Odometry
    from support.rosutil import Probe, start_node, stop
    from marine_gnc.nodes.bag_player import BagPlayer

    out, _ = recorded
    obs = start_node('kalman_observer', {'vessel': 'supply_vessel'}, tmp_path)
    probe = Probe(domain_id, 'replay_probe')
    got = {}
    probe.node.create_subscription(
        Odometry, 'state/odom',
        lambda d: got.setdefault(bags.header_stamp_ns(d), deserialize_message(d, Odometry)),
        100, raw=True)
    over = [Parameter('bag', value=str(out / 'bag')),
            Parameter('topics', value=SENSOR_AND_TAU),
            Parameter('pace_topic', value='imu/data'),
            Parameter('pace_echo', value='state/odom'),
            Parameter('wait_for_subscribers', value=30.0), Parameter('start_delay', value=1.0)]
    player = BagPlayer(context=probe.ctx, parameter_overrides=over)
    probe.ex.add_node(player)
    try:
        assert probe.spin_until(player.done.is_set, timeout=90.0)
        probe.spin_for(0.3)
    finally:
        player.destroy_node()
        probe.close()
        code = stop(obs)
    recorded_est = {}
    with BagReader(out / 'bag') as r:
        for _, t, m in r.messages(['state/odom']):
            recorded_est[t] = _odom_tuple(m)
    assert len(recorded_est) > 250
    assert player.pace_misses == 0, player.missed[:5]
    assert set(got) == set(recorded_est), sorted(set(got) ^ set(recorded_est))[:5]
    diff = sorted(t for t in recorded_est if _odom_tuple(got[t]) != recorded_est[t])
    print(f'\nacceptance 1: {len(recorded_est)} recorded estimates, {len(got)} replayed, '
          f'{len(diff)} differ (tolerance 0), {player.pace_misses} pace misses')
    assert diff == [], f'{len(diff)} of {len(recorded_est)} estimates differ, first at ' \
        f'{diff[0] * 1e-9:.1f} s'
    assert code == 0
    assert rclpy  # imported for the in-process nodes


# ------------------------------------------------------------------ acceptance 2
def test_bag_reads_back_with_jazzy_typestore_and_counts_match(recorded):
    out, s = recorded
    counts = {}
    with BagReader(out / 'bag') as r:
        for topic, _, m in r.messages():
            counts[topic] = counts.get(topic, 0) + 1
            assert m.header.stamp.sec >= 0
        assert r.corrupt == {}
        in_meta = {t: n for t, (_, n) in r.topics().items()}
    # absolute names, as rosbag2 and bag_recorder write them (issue 24)
    expected = {'/' + t: n for t, n in s['messages'].items() if n}
    print(f'\nacceptance 2: counts per topic {counts}')
    assert counts == expected
    assert in_meta == expected
    # what the simulator publishes in 30 s: 10 Hz ground truth and IMU, 2 Hz GNSS less the
    # 2 s dropout
    assert counts['/ground_truth/odom'] == 300 and counts['/imu/data'] == 300
    assert counts['/gnss/fix'] == 2 * (30 - 2)


def test_bag_reads_back_with_the_independent_mcap_reader(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out, s = recorded
    files = sorted((out / 'bag').glob('*.mcap'))
    assert [f.name for f in files] == ['bag_0.mcap']
    counts = {}
    with open(files[0], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, message, ros_msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            st = ros_msg.header.stamp
            assert st.sec * 1_000_000_000 + st.nanosec == message.log_time
    assert counts == {'/' + t: n for t, n in s['messages'].items() if n}


def test_metadata_has_jazzy_rosbag2_fields_and_version(recorded):
    """The keys rosbag2 (Jazzy) writes and reads in metadata.yaml, version 9."""
    out, s = recorded
    meta = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert set(info) == {'version', 'storage_identifier', 'duration', 'starting_time',
                         'message_count', 'topics_with_message_count', 'compression_format',
                         'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                         'ros_distro'}
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert info['message_count'] == sum(s['messages'].values())
    assert info['duration']['nanoseconds'] == 30 * 10**9 - info['starting_time'][
        'nanoseconds_since_epoch']
    (f,) = info['files']
    assert set(f) == {'path', 'starting_time', 'duration', 'message_count'}
    assert f['message_count'] == info['message_count']
    for tw in info['topics_with_message_count']:
        tm = tw['topic_metadata']
        assert set(tm) == {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                           'type_description_hash'}
        assert tm['serialization_format'] == 'cdr'
        assert tm['type_description_hash'].startswith('RIHS01_')
        # version 9: a YAML list of profiles with enum names (version 8 had a string)
        (q,) = tm['offered_qos_profiles']
        want = 'best_effort' if tm['name'] in ('/gnss/fix', '/imu/data') else 'reliable'
        assert q['reliability'] == want and q['history'] == 'keep_last'
        assert tw['message_count'] == s['messages'][tm['name'].lstrip('/')]


# ------------------------------------------------------------------ acceptance 4
def test_analyze_reproduces_the_scenario_summary_exactly(recorded, tmp_path):
    from marine_gnc.nodes import analyze
    out, s = recorded
    code = analyze.main([str(out / 'bag'), '-o', str(tmp_path / 'an'), '--quiet'])
    assert code == (0 if s['pass'] else 1)
    a = json.loads((tmp_path / 'an' / 'summary.json').read_text())
    for key in ('dp', 'observer', 'actuators', 'criteria', 'pass', 'actuator_power'):
        assert a[key] == s[key], key          # exact: same code on the same bag
    print(f'\nacceptance 4: dp {a["dp"]}, observer position RMS '
          f'{a["observer"]["position_rms"]!r} == {s["observer"]["position_rms"]!r}')
    # numbers that mean something: finite errors of a vessel on its way to the setpoint
    # (14.1 m step at 5 s, slow in the current), the dropout inside the observer figures,
    # four actuators
    assert 0.0 < s['dp']['position_error_p95'] <= s['dp']['position_error_max'] < 20.0
    assert s['observer']['dropout'] == [20.0, 22.0]
    assert s['observer']['samples'] > 100
    assert len(s['actuator_power']) == 4
    for f in s['actuator_power'].values():
        assert 0.0 <= f['power_mean_fraction'] <= f['power_max_fraction'] <= 1.0 + 1e-9
    report = (tmp_path / 'an' / 'report.md').read_text()
    assert '## Station keeping' in report and '![dp.png](dp.png)' in report
    assert (tmp_path / 'an' / 'dp.png').stat().st_size > 20000
    assert (tmp_path / 'an' / 'power.png').stat().st_size > 10000


# ------------------------------------------------------------------ acceptance 3
def _publish_burst(domain_id):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    from support.rosutil import Probe
    from marine_gnc.nodes import common as c
    probe = Probe(domain_id, 'burst')
    po = probe.node.create_publisher(Odometry, 'state/odom', c.RELIABLE_QOS)
    pi = probe.node.create_publisher(Imu, 'imu/data', c.SENSOR_QOS)
    return probe, po, pi, Odometry, Imu


@pytest.mark.parametrize('sig,storage', [(signal.SIGINT, 'mcap'), (signal.SIGTERM, 'sqlite3')])
def test_recorder_stopped_mid_run_leaves_a_readable_bag(sig, storage, tmp_path, domain_id):
    """SIGINT (MCAP, split every 0.2 s, receive time) and SIGTERM (sqlite3, header stamps as
    bag time) while messages flow: the bag is complete, QoS matched per topic (sensor best
    effort, odometry reliable)."""
    from support.rosutil import start_node
    bag = tmp_path / 'rec'
    rec = start_node('bag_recorder', {'output': str(bag), 'discovery_period': 0.1,
                                      'storage': storage,
                                      'stamp': 'receive' if storage == 'mcap' else 'header',
                                      'max_bag_duration': 0.2 if storage == 'mcap' else 0.0},
                     tmp_path)
    probe, po, pi, Odometry, Imu = _publish_burst(domain_id)
    try:
        assert probe.spin_until(lambda: po.get_subscription_count() > 0 and
                                pi.get_subscription_count() > 0, timeout=20.0), \
            rec.log_path.read_text()
        sent = 0
        for i in range(1, 201):
            m = Odometry()
            m.header.stamp.sec = i
            po.publish(m)
            k = Imu()
            k.header.stamp.sec = i
            pi.publish(k)
            sent += 1
            probe.spin_for(0.002)
        probe.spin_for(0.5)
        # killed while the publishers are still up and the bag is open
        os.killpg(rec.pid, sig)
        code = rec.wait(timeout=15)
    finally:
        probe.close()
    assert code == 0, rec.log_path.read_text()
    with BagReader(bag) as r:
        topics = r.topics()
        n = {t: sum(1 for _ in r.messages([t])) for t in ('/state/odom', '/imu/data')}
        bag_t = [t for _, _, t, _ in r.raw_messages(['/state/odom'])]
    print(f'\nacceptance 3 ({signal.Signals(sig).name}, {storage}): sent {sent} per topic, '
          f'bag has {n}')
    assert topics['/state/odom'] == ('nav_msgs/msg/Odometry', sent)
    assert n['/state/odom'] == sent       # reliable: every message
    assert n['/imu/data'] == topics['/imu/data'][1] and n['/imu/data'] >= 0.9 * sent
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           ['reliability'] for t in meta['topics_with_message_count']}
    assert qos['/imu/data'] == 'best_effort' and qos['/state/odom'] == 'reliable'
    assert meta['storage_identifier'] == storage
    if storage == 'sqlite3':        # stamp: header -> bag time is the message stamp
        assert bag_t == [i * 10**9 for i in range(1, sent + 1)]
    else:                           # receive time (wall clock), increasing
        assert bag_t == sorted(bag_t) and bag_t[0] > 10**18
    if storage == 'mcap':
        assert len(meta['relative_file_paths']) >= 2        # split by duration
    assert not [p for p in bag.iterdir() if p.is_dir()]     # no scratch left behind


# ------------------------------------------------------------------ writer / reader units
def _odom_bytes(sec):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    m = Odometry()
    m.header.stamp.sec = sec
    m.header.frame_id = 'map_ned'
    return serialize_message(m)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_writer_splits_by_duration_and_size_and_reads_back(storage, tmp_path):
    w = BagWriter(tmp_path / 'b', storage=storage, max_bag_duration=10.0).open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    for i in range(25):
        w.write('state/odom', i * 10**9, _odom_bytes(i))
    w.close()
    ext = '.mcap' if storage == 'mcap' else '.db3'
    assert sorted(p.name for p in (tmp_path / 'b').iterdir()) == \
        ['b_0' + ext, 'b_1' + ext, 'b_2' + ext, 'metadata.yaml']
    with BagReader(tmp_path / 'b') as r:
        secs = [m.header.stamp.sec for _, _, m in r.messages()]
        assert secs == list(range(25))
        part = [t for _, t, _ in r.messages(['state/odom'], 5 * 10**9, 8 * 10**9)]
        assert part == [5 * 10**9, 6 * 10**9, 7 * 10**9]
    size = len(_odom_bytes(0))
    w = BagWriter(tmp_path / 's', storage=storage, max_bag_size=4 * size).open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    for i in range(10):
        w.write('state/odom', i, _odom_bytes(i))
    w.close()
    meta = bags.check_bag(tmp_path / 's')
    assert [f['message_count'] for f in meta['files']] == [4, 4, 2]


def test_bad_bags_get_errors_naming_the_file(tmp_path):
    w = BagWriter(tmp_path / 'ok').open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    for i in range(50):
        w.write('state/odom', i, _odom_bytes(i))
    w.close()
    with pytest.raises(BagError, match='output path exists'):
        BagWriter(tmp_path / 'ok').open()
    with pytest.raises(BagError, match='unknown storage id'):
        BagWriter(tmp_path / 'x', storage='rosbag_v1')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match=r'empty/metadata\.yaml: missing'):
        BagReader(tmp_path / 'empty')
    with pytest.raises(BagError, match='no such bag'):
        BagReader(tmp_path / 'nothing')
    # unknown storage id in the metadata
    shutil.copytree(tmp_path / 'ok', tmp_path / 'unk')
    mp = tmp_path / 'unk' / 'metadata.yaml'
    mp.write_text(mp.read_text().replace('storage_identifier: mcap',
                                         'storage_identifier: rosbag_v1'))
    with pytest.raises(BagError, match=r'unk/metadata\.yaml: unknown storage id'):
        BagReader(tmp_path / 'unk')
    # truncated storage file
    shutil.copytree(tmp_path / 'ok', tmp_path / 'trunc')
    f = tmp_path / 'trunc' / 'ok_0.mcap'
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(BagError, match=r'trunc.*(truncated or corrupt)'):
        with BagReader(tmp_path / 'trunc') as r:
            list(r.messages())
    # a missing storage file
    shutil.copytree(tmp_path / 'ok', tmp_path / 'gone')
    (tmp_path / 'gone' / 'ok_0.mcap').unlink()
    with pytest.raises(BagError, match=r'gone/ok_0\.mcap: storage file .* missing'):
        BagReader(tmp_path / 'gone')


def test_corrupt_message_is_skipped_and_counted(tmp_path):
    w = BagWriter(tmp_path / 'c').open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    w.write('state/odom', 1, _odom_bytes(1))
    w.write('state/odom', 2, _odom_bytes(2)[:20])      # cut inside the message
    w.write('state/odom', 3, _odom_bytes(3))
    w.close()
    with BagReader(tmp_path / 'c') as r:
        secs = [m.header.stamp.sec for _, _, m in r.messages()]
        assert secs == [1, 3]
        assert r.corrupt == {'state/odom': 1}


def test_rclpy_padding_after_empty_sequences_is_not_corrupt(tmp_path):
    """rclpy serializes a JointState with empty velocity/effort 8 bytes longer than its
    content; rosbags' strict check would reject it, the reader accepts and counts it."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    data = serialize_message(JointState(name=['rudder'], position=[0.1]))
    w = BagWriter(tmp_path / 'j').open()
    w.add_topic('actuators/command', 'sensor_msgs/msg/JointState')
    w.write('actuators/command', 1, data)
    w.close()
    with BagReader(tmp_path / 'j') as r:
        (msg,) = [m for _, _, m in r.messages()]
        assert list(msg.name) == ['rudder'] and list(msg.position) == [0.1]
        assert r.corrupt == {}
        assert r.padded == {'actuators/command': 1}


def test_header_stamp_is_read_from_cdr_bytes():
    data = _odom_bytes(1234)
    assert bags.header_stamp_ns(data) == 1234 * 10**9
    with pytest.raises(ValueError):
        bags.header_stamp_ns(b'\x00\x01')


def test_player_plays_the_rest_when_a_type_is_not_installed(tmp_path, domain_id):
    """A topic of an uninstalled type gets an error; the others play, remapped."""
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from support.rosutil import Probe
    from marine_gnc.nodes.bag_player import BagPlayer, parse_remaps
    w = BagWriter(tmp_path / 'p').open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    w.add_topic('fake/topic', 'not_a_pkg/msg/Thing',
                msgdef='float64 x\n')
    for i in range(1, 21):
        w.write('state/odom', i * 10**7, _odom_bytes(i))
        w.write('fake/topic', i * 10**7, b'\x00\x01\x00\x00' + b'\x00' * 8)
    w.close()
    probe = Probe(domain_id, 'play_probe')
    probe.listen(Odometry, 'replayed/odom', 100)
    over = [Parameter('bag', value=str(tmp_path / 'p')), Parameter('rate', value=2.0),
            Parameter('remap', value=['state/odom:=replayed/odom']),
            Parameter('wait_for_subscribers', value=10.0)]
    player = BagPlayer(context=probe.ctx, parameter_overrides=over)
    probe.ex.add_node(player)
    try:
        assert probe.spin_until(player.done.is_set, timeout=20.0)
        probe.spin_until(lambda: len(probe.msgs['replayed/odom']) == 20, timeout=2.0)
    finally:
        player.destroy_node()
        probe.close()
    assert 'fake/topic' in player.failed and 'not_a_pkg/msg/Thing' in player.failed['fake/topic']
    assert [m.header.stamp.sec for m in probe.msgs['replayed/odom']] == list(range(1, 21))
    with pytest.raises(ValueError, match='from:=to'):
        parse_remaps(['state/odom'])


def test_player_start_offset_loop_and_clock(tmp_path, domain_id):
    """start_offset skips the first 0.1 s, loop starts again there, /clock has bag time."""
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from support.rosutil import Probe
    from marine_gnc.nodes.bag_player import BagPlayer
    w = BagWriter(tmp_path / 'p').open()
    w.add_topic('state/odom', 'nav_msgs/msg/Odometry')
    for i in range(1, 21):
        w.write('state/odom', i * 10**7, _odom_bytes(i))
    w.close()
    probe = Probe(domain_id, 'loop_probe')
    probe.listen(Odometry, 'state/odom', 100)
    probe.listen(Clock, '/clock', 100)
    over = [Parameter('bag', value=str(tmp_path / 'p')), Parameter('rate', value=5.0),
            Parameter('start_offset', value=0.1), Parameter('loop', value=True),
            Parameter('publish_clock', value=True),
            Parameter('wait_for_subscribers', value=10.0)]
    player = BagPlayer(context=probe.ctx, parameter_overrides=over)
    probe.ex.add_node(player)
    try:
        assert probe.spin_until(lambda: len(probe.msgs['state/odom']) >= 25, timeout=20.0)
    finally:
        player.destroy_node()
        probe.close()
    secs = [m.header.stamp.sec for m in probe.msgs['state/odom']]
    assert secs[:25] == list(range(11, 21)) * 2 + list(range(11, 16))
    assert player.loops >= 2
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for m in probe.msgs['/clock']]
    assert clock and set(clock) <= {i * 10**7 for i in range(11, 21)}


def test_analysis_of_a_recorder_bag_gives_cross_track_error_per_leg(tmp_path):
    """A bag as bag_recorder writes it (absolute names, no run info): the vessel runs 10 m
    North, then 10 m East along waypoints (0,0)-(10,0)-(10,10); cross-track error 0.5 m on
    the first leg and -1.0 m on the second, split at the switch."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    from marine_gnc.runs import analysis
    w = BagWriter(tmp_path / 'g').open()
    w.add_topic('/ground_truth/odom', 'nav_msgs/msg/Odometry')
    w.add_topic('/guidance/waypoints', 'nav_msgs/msg/Path')
    w.add_topic('/guidance/cross_track_error', 'std_msgs/msg/Float64')
    path = PathMsg()
    path.header.frame_id = 'map_ned'
    for x, y in ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)):
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = x, y
        path.poses.append(ps)
    w.write('/guidance/waypoints', 0, serialize_message(path))
    for k in range(1, 200):
        t = k * 0.1
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = k // 10, (k % 10) * 10**8
        m.header.frame_id, m.child_frame_id = 'map_ned', 'base_link_frd'
        m.pose.pose.position.x, m.pose.pose.position.y = (t, 0.0) if k < 100 else (10.0, t - 10)
        m.pose.pose.orientation.w = 1.0
        t_ns = k * 10**8
        w.write('/ground_truth/odom', t_ns, serialize_message(m))
        w.write('/guidance/cross_track_error', t_ns,
                serialize_message(Float64(data=0.5 if k < 100 else -1.0)))
    w.close()
    run = analysis.read_run(tmp_path / 'g')
    assert run.info.duration == pytest.approx(19.9)
    s = analysis.summarize(run)
    ct = s['cross_track']
    assert sorted(ct['legs']) == [0, 1]
    assert ct['legs'][0]['samples'] == 99 and ct['legs'][1]['samples'] == 100
    assert ct['legs'][0]['rms'] == pytest.approx(0.5) and ct['legs'][1]['rms'] == \
        pytest.approx(1.0)
    assert ct['max_abs'] == 1.0
    files = analysis.write_report(run, s, tmp_path / 'out')
    assert (tmp_path / 'out' / 'cross_track.png') in files
    assert '## Cross-track error' in (tmp_path / 'out' / 'report.md').read_text()


def test_analyze_and_recorder_refuse_bad_paths_naming_them(tmp_path, capsys):
    """analyze exits 2 on a directory without metadata; bag_recorder exits 2 when its
    output exists; both name the path."""
    from support.rosutil import start_node
    from marine_gnc.nodes import analyze
    (tmp_path / 'notabag').mkdir()
    assert analyze.main([str(tmp_path / 'notabag'), '-o', str(tmp_path / 'o')]) == 2
    assert f'{tmp_path / "notabag" / "metadata.yaml"}: missing' in capsys.readouterr().err
    (tmp_path / 'taken').mkdir()
    rec = start_node('bag_recorder', {'output': str(tmp_path / 'taken')}, tmp_path)
    assert rec.wait(timeout=30) == 2
    log = rec.log_path.read_text()
    assert f'{tmp_path / "taken"}: output path exists' in log and 'Traceback' not in log


def _ship_bag(path, roll_amp):
    """A heading step 0 -> 0.5 rad at 10 s (first-order response, T = 5 s), rudder angle,
    roll phi = roll_amp sin(0.8 t), heave acceleration 0.3 sin(0.8 t) in imu/data."""
    import math as m_
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64
    from marine_gnc.core.kinematics import euler_to_quat
    w = BagWriter(path).open()
    for topic, typ in (('/autopilot/heading', 'std_msgs/msg/Float64'),
                       ('/state/odom', 'nav_msgs/msg/Odometry'),
                       ('/imu/data', 'sensor_msgs/msg/Imu'),
                       ('/actuators/command', 'sensor_msgs/msg/JointState')):
        w.add_topic(topic, typ)
    w.write('/autopilot/heading', 10**8, serialize_message(Float64(data=0.0)))
    w.write('/autopilot/heading', 10 * 10**9, serialize_message(Float64(data=0.5)))
    for k in range(1, 1200):
        t = k * 0.05
        psi = 0.5 * (1 - m_.exp(-(t - 10) / 5.0)) if t > 10 else 0.0
        phi = roll_amp * m_.sin(0.8 * t)
        st = (k * 5 // 100, (k * 5 % 100) * 10**7)
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = st
        o.header.frame_id, o.child_frame_id = 'map_ned', 'base_link_frd'
        q = euler_to_quat(0.0, 0.0, psi)
        o.pose.pose.orientation.x, o.pose.pose.orientation.y = float(q[0]), float(q[1])
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = float(q[2]), float(q[3])
        i = Imu()
        i.header.stamp.sec, i.header.stamp.nanosec = st
        i.header.frame_id = 'imu_link_frd'
        q = euler_to_quat(phi, 0.0, psi)
        i.orientation.x, i.orientation.y, i.orientation.z, i.orientation.w = map(float, q)
        i.angular_velocity.x = 0.8 * roll_amp * m_.cos(0.8 * t)
        i.linear_acceleration.z = 9.81 + 0.3 * m_.sin(0.8 * t)
        j = JointState(name=['rudder'], position=[0.1 * m_.exp(-(t - 10) / 5.0)
                                                  if t > 10 else 0.0])
        j.header.stamp = o.header.stamp
        for topic, msg in (('/state/odom', o), ('/imu/data', i), ('/actuators/command', j)):
            w.write(topic, k * 5 * 10**7, serialize_message(msg))
    w.close()


def test_analysis_gives_autopilot_step_and_seakeeping_figures(tmp_path):
    """Heading step figures through metrics_autopilot, roll reduction (13.135) against a
    baseline with twice the roll, and the MSI (13.148) of the heave motion."""
    import math as m_
    from marine_gnc.metrics import seakeeping
    from marine_gnc.runs import analysis
    _ship_bag(tmp_path / 'rrd', 0.05)
    _ship_bag(tmp_path / 'ap', 0.10)
    run, base = analysis.read_run(tmp_path / 'rrd'), analysis.read_run(tmp_path / 'ap')
    s = analysis.summarize(run, base)
    ap = s['autopilot']
    assert ap['t_step'] == 10.0 and ap['psi_final_deg'] == pytest.approx(m_.degrees(0.5))
    assert ap['overshoot_pct'] == 0.0                        # first order: no overshoot
    assert 10.0 < ap['settling_time'] < 40.0
    assert ap['rudder'] == 'rudder' and ap['rudder_max_deg'] == pytest.approx(
        m_.degrees(0.1), rel=0.02)
    sk = s['seakeeping']
    assert sk['roll_reduction_pct'] == pytest.approx(50.0, abs=1.0)
    assert sk['roll_rms_deg'] == pytest.approx(m_.degrees(0.05) / m_.sqrt(2), rel=0.02)
    assert sk['encounter_frequency'] == pytest.approx(0.8, rel=0.05)
    assert sk['heave_acc_rms'] == pytest.approx(0.3 / m_.sqrt(2), rel=0.02)
    assert sk['msi_pct'] == pytest.approx(float(seakeeping.hm_msi(sk['heave_acc_rms'],
                                                                  sk['encounter_frequency'])))
