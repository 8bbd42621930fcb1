"""Issue 14, acceptance 3: a recorder killed hard loses at most the last second; bag_recover.

The MCAP writer (:class:`marine_gnc.bags.BagWriter` with ``flush_interval``) closes and
fsyncs its chunk at most ``flush_interval`` after the chunk's first message, so what a
SIGKILL leaves on disk is every chunk flushed before it. A copy of the bag directory taken
while the writer is still open is exactly that state (the unflushed chunk is in the
process's memory only), which the unit tests use; the acceptance test kills a real
``bag_recorder`` process.

1. ``recover_bag`` on such a copy writes a new bag beside it (the input unchanged, byte for
   byte): the flushed messages read back with rosbags and with the ``mcap`` reader, the
   unflushed ones are gone, metadata rebuilt (counts, types, QoS, start, duration) equal to
   what the writer itself writes for a finished bag;
2. a torn last chunk (cut mid-way) and a garbage tail are dropped, counted in bytes;
   damage (issue 24, item 6): three flipped bits mid-file, a cut at 50 %, a zeroed magic,
   a bit flipped in an already recovered bag: every intact chunk is kept, the input is
   unchanged and ``bag_recover`` exits 1; a write that fails (ENOSPC, injected, and on a
   2 MiB tmpfs where mount is permitted) leaves no file behind (item 7);
3. the time bound, on a fake monotonic clock: flushed when the oldest unflushed message is
   ``flush_interval`` old, by the next write or by ``flush_if_due``;
4. splits and custom_data of a bag that was never closed; the ``bag_recover`` command's exit
   codes;
5. acceptance (across processes): ``bag_recorder`` SIGKILLed 10 s into a 30 s run of a
   publisher process (odometry and IMU at 100 Hz, GNSS at 5 Hz, each stamped with its
   publish time); after ``bag_recover`` every message published more than 1 s before the
   kill is read back by rosbags and by the ``mcap`` reader; ``analyze`` and ``bag_player``
   open the recovered bag.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml

from marine_gnc import bags
from marine_gnc.bags import recovery as bag_recovery, writer as bag_writer
from marine_gnc.bags import BagError, BagReader, BagWriter, qos_profile_dict, recover_bag

pytestmark = pytest.mark.paced

HERE = Path(__file__).resolve().parents[1]          # test/
sys.path.insert(0, str(HERE))


def _odom(sec: int, nsec: int = 0) -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.header.frame_id = 'map_ned'
    return serialize_message(m)


def _imu(sec: int) -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    m = Imu()
    m.header.stamp.sec = sec
    return serialize_message(m)


def _tree_bytes(path: Path) -> dict:
    """{relative path: bytes} of every file under ``path``."""
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob('*'))
            if p.is_file()}


def _two_topic_writer(path: Path, **kw) -> BagWriter:
    w = BagWriter(path, **kw).open()
    w.add_topic('/state/odom', 'nav_msgs/msg/Odometry', [qos_profile_dict('reliable')])
    w.add_topic('/imu/data', 'sensor_msgs/msg/Imu', [qos_profile_dict('best_effort')])
    return w


def _write(w: BagWriter, secs) -> None:
    for s in secs:
        w.write('/state/odom', s * 10**9, _odom(s))
        w.write('/imu/data', s * 10**9, _imu(s))


def _mcap_stamps(bag: Path) -> dict:
    """{topic: [header stamp s]} read with the mcap library's reader and ROS 2 decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out: dict = {}
    for f in sorted(bag.glob('*.mcap')):
        with open(f, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages():
                st = msg.header.stamp
                out.setdefault(channel.topic, []).append(st.sec * 10**9 + st.nanosec)
                assert message.log_time == message.publish_time
    return out


def _rosbags_stamps(bag: Path) -> dict:
    out: dict = {}
    with BagReader(bag) as r:
        for topic, _, m in r.messages():
            out.setdefault(topic, []).append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
        assert r.corrupt == {}
    return out


# ------------------------------------------------------------------ 1. flushed chunks
def test_what_a_kill_leaves_is_recovered_up_to_the_last_flush(tmp_path):
    w = _two_topic_writer(tmp_path / 'b', flush_interval=3600.0)
    _write(w, range(1, 51))
    w.flush()
    _write(w, range(51, 61))            # in the chunk in progress: memory only
    shutil.copytree(tmp_path / 'b', tmp_path / 'killed')
    w.close()
    killed = tmp_path / 'killed'
    with pytest.raises(BagError, match=r'metadata\.yaml: missing.*bag_recover'):
        BagReader(killed)
    before = _tree_bytes(killed)
    rec = recover_bag(killed)
    print(f'\nrecovered {rec.counts} of 60 per topic written, 50 flushed; '
          f'{rec.files[0].dropped_bytes} bytes dropped')
    assert _tree_bytes(killed) == before                    # the input is only read
    assert rec.path == tmp_path / 'killed_recovered' and rec.source == killed
    assert rec.counts == {'/state/odom': 50, '/imu/data': 50}
    (f,) = rec.files
    assert not f.complete and f.messages == 100 and not rec.lost
    want = [s * 10**9 for s in range(1, 51)]
    assert _rosbags_stamps(rec.path) == {'/state/odom': want, '/imu/data': want}
    assert _mcap_stamps(rec.path) == {'/state/odom': want, '/imu/data': want}
    with pytest.raises(BagError, match='output path exists; not overwriting it'):
        recover_bag(killed)
    info = bags.check_bag(rec.path)
    assert info['message_count'] == 100
    assert info['starting_time']['nanoseconds_since_epoch'] == 10**9
    assert info['duration']['nanoseconds'] == 49 * 10**9
    assert info['relative_file_paths'] == ['b_0.mcap']     # the copy keeps the names
    # the finished bag, its metadata removed and rebuilt: exactly what the writer wrote
    written = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    (tmp_path / 'b' / 'metadata.yaml').unlink()
    again = recover_bag(tmp_path / 'b')
    assert again.files[0].complete and again.counts == {'/state/odom': 60, '/imu/data': 60}
    assert yaml.safe_load((again.path / 'metadata.yaml').read_text()) == written
    assert (again.path / 'b_0.mcap').read_bytes() == (tmp_path / 'b' / 'b_0.mcap').read_bytes()
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           ['reliability'] for t in info['topics_with_message_count']}
    assert qos == {'/state/odom': 'reliable', '/imu/data': 'best_effort'}
    # recovery of a recovered bag changes nothing
    twice = recover_bag(rec.path)
    assert twice.files[0].complete and not twice.lost
    assert (twice.path / 'metadata.yaml').read_text() == \
        (rec.path / 'metadata.yaml').read_text()


# ------------------------------------------------------------------ 2. torn tails
def test_torn_last_chunk_and_garbage_tail_are_dropped(tmp_path):
    w = _two_topic_writer(tmp_path / 'b', flush_interval=3600.0)
    _write(w, range(1, 31))
    w.flush()
    size1 = (tmp_path / 'b' / 'b_0.mcap').stat().st_size
    _write(w, range(31, 61))
    w.flush()
    size2 = (tmp_path / 'b' / 'b_0.mcap').stat().st_size
    for name, cut, tail in (('torn', (size1 + size2) // 2, b''),
                            ('garbage', size2, os.urandom(5000))):
        d = tmp_path / name
        d.mkdir()
        data = (tmp_path / 'b' / 'b_0.mcap').read_bytes()[:cut] + tail
        (d / f'{name}_0.mcap').write_bytes(data)
        rec = recover_bag(d)
        (f,) = rec.files
        n = 30 if name == 'torn' else 60
        print(f'\n{name}: {f.messages} messages kept, {f.dropped_bytes} bytes dropped '
              f'({f.error})')
        assert rec.counts == {'/state/odom': n, '/imu/data': n} and rec.lost
        assert f.dropped_bytes == len(data) - (size1 if name == 'torn' else size2)
        assert (d / f'{name}_0.mcap').read_bytes() == data
        assert _mcap_stamps(rec.path)['/imu/data'] == [s * 10**9 for s in range(1, n + 1)]
    w.close()


# ------------------------------------------------------------------ 2b. damage (issue 24)
def _killed_bag(tmp_path: Path, chunks: int = 121) -> tuple[Path, list]:
    """A killed recorder's bag: ``chunks`` flushed chunks of 0.5 s (odometry and IMU at
    50 Hz), copied while the writer is open; and the finished file's chunk index
    (start offset, end offset incl. its message indexes, first and last log time)."""
    from mcap.reader import make_reader
    w = _two_topic_writer(tmp_path / 'rec', flush_interval=3600.0)
    for k in range(chunks):
        for j in range(25):
            t = (k * 25 + j) * 20_000_000
            w.write('/state/odom', t, _odom(t // 10**9, t % 10**9))
            w.write('/imu/data', t, _imu(t // 10**9))
        w.flush()
    shutil.copytree(tmp_path / 'rec', tmp_path / 'killed')
    w.close()
    with open(tmp_path / 'rec' / 'rec_0.mcap', 'rb') as fh:
        summary = make_reader(fh).get_summary()
    index = [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length +
              c.message_index_length, c.message_start_time, c.message_end_time)
             for c in summary.chunk_indexes]
    assert len(index) == chunks
    return tmp_path / 'killed', index


def _log_times(bag: Path) -> list:
    with BagReader(bag) as r:
        return sorted({t for _, _, t, _ in r.raw_messages()})


def test_flipped_bits_cut_and_zeroed_magic_keep_every_intact_chunk(tmp_path, capsys):
    """Three bits flipped in three chunks of the middle third, the file cut at 50 %, its
    magic zeroed, a chunk's length field corrupted: the recovered bag has every message of
    every chunk that is intact (no more, no fewer), the input is unchanged and bag_recover
    exits 1 (0 for the magic alone, which loses nothing). A recovered bag keeps the input's
    chunking, so one later flip in it loses one chunk, not the bag."""
    from marine_gnc.nodes import bag_recover
    killed, index = _killed_bag(tmp_path)
    data = (killed / 'rec_0.mcap').read_bytes()
    times = [t for _, _, a, b in index for t in range(a, b + 1, 20_000_000)]
    total = 2 * len(times)

    def kept_unless(hit) -> list:
        return [t for (_, _, a, b) in [c for c in index if not hit(c)]
                for t in range(a, b + 1, 20_000_000)]

    def damaged(name: str, content: bytes) -> Path:
        d = tmp_path / name
        d.mkdir()
        (d / 'rec_0.mcap').write_bytes(content)
        return d

    lines = []
    # three bits, each in the data of a different chunk of the middle third
    flips = [index[k][0] + 100 + 997 * k for k in (50, 60, 70)]
    flipped = bytearray(data)
    for i, bit in zip(flips, (0, 3, 7)):
        flipped[i] ^= 1 << bit
    cases = [('flipped', bytes(flipped), lambda c: any(c[0] <= i < c[1] for i in flips), 1),
             ('cut', data[:len(data) // 2], lambda c: c[1] > len(data) // 2, 1),
             ('magic', b'\0' * 8 + data[8:], lambda c: False, 0),
             # a chunk's length field hit (+2**32): the scan resyncs at the next chunk
             ('length', data[:index[80][0] + 5] + b'\x01' + data[index[80][0] + 6:],
              lambda c: c[0] == index[80][0], 1)]
    for name, content, hit, code in cases:
        d = damaged(name, content)
        assert bag_recover.main([str(d)]) == code
        out = capsys.readouterr()
        want = kept_unless(hit)
        got = _log_times(bags.recovered_path(d))
        assert (d / 'rec_0.mcap').read_bytes() == content and not (d / 'metadata.yaml').exists()
        assert got == want, f'{name}: {len(got)} log times, want {len(want)}'
        kept = 2 * len(got)
        lines.append(f'{name}: {kept} of {total} messages kept ({100 * kept / total:.1f} %), '
                     f'{sum(map(hit, index))} of {len(index)} chunks not intact; exit {code}')
        if code:
            assert 'data was lost' in out.err and 'bad chunks skipped' in out.out
    flipped_kept = 2 * len(_log_times(bags.recovered_path(tmp_path / 'flipped')))
    assert flipped_kept >= 0.9 * total and flipped_kept == total - 3 * 50
    assert _mcap_stamps(bags.recovered_path(tmp_path / 'flipped'))['/imu/data'] == \
        [t // 10**9 * 10**9 for t in kept_unless(cases[0][2])]
    # a bit flipped later in the recovered bag: one more chunk lost, not the bag
    rec1 = bags.recovered_path(tmp_path / 'flipped') / 'rec_0.mcap'
    again = bytearray(rec1.read_bytes())
    again[len(again) // 4] ^= 0x10
    d = damaged('again', bytes(again))
    rec = recover_bag(d)
    print('\n  ' + '\n  '.join(lines) + f'\n  recovered bag with one more flip: '
          f'{rec.messages} of {flipped_kept} kept ({rec.files[0].bad_chunks} bad chunk)')
    assert rec.lost and rec.files[0].bad_chunks == 1 and rec.messages == flipped_kept - 50


class _FullDisk:
    """A file object whose writes fail with ENOSPC after ``room`` bytes (a full disk)."""

    def __init__(self, path: Path, room: int):
        self.f, self.room = open(path, 'xb'), room

    def write(self, data) -> int:
        import errno
        if len(data) > self.room:
            self.f.write(bytes(data[:self.room]))
            self.room = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(data)
        return self.f.write(data)

    def __getattr__(self, name):
        return getattr(self.f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()


def test_recovery_on_a_full_disk_leaves_no_file(tmp_path, monkeypatch, capsys):
    """ENOSPC injected through the output file object after 100 kB: BagError naming the
    reason, exit 2, the output directory removed (no 0-byte or partial file), input kept."""
    from marine_gnc.nodes import bag_recover
    killed, _ = _killed_bag(tmp_path, chunks=20)
    before = _tree_bytes(killed)
    monkeypatch.setattr(bag_recovery, '_create', lambda p: _FullDisk(p, 100_000))
    with pytest.raises(BagError, match='No space left on device.*removed it'):
        recover_bag(killed)
    assert not bags.recovered_path(killed).exists() and _tree_bytes(killed) == before
    assert bag_recover.main([str(killed)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'No space left on device' in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['killed', 'rec']


def test_recovery_on_a_full_tmpfs_leaves_no_file(tmp_path):
    """The same on a real full file system: a 2 MiB tmpfs holding a 1.3 MB bag (skipped
    where mount is not permitted)."""
    mnt = tmp_path / 'small'
    mnt.mkdir()
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mnt)],
                       capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f'cannot mount a tmpfs here: {r.stderr.strip()}')
    try:
        killed, _ = _killed_bag(tmp_path, chunks=60)
        shutil.copytree(killed, mnt / 'killed')
        size = (mnt / 'killed' / 'rec_0.mcap').stat().st_size
        assert size < 2**21 < 2 * size                      # fits once, not twice
        with pytest.raises(BagError, match='No space left on device'):
            recover_bag(mnt / 'killed')
        assert sorted(p.name for p in mnt.iterdir()) == ['killed']
        assert (mnt / 'killed' / 'rec_0.mcap').read_bytes() == \
            (killed / 'rec_0.mcap').read_bytes()
    finally:
        subprocess.run(['umount', str(mnt)], check=False)


# ------------------------------------------------------------------ 2c. full disk (issue 24)
class _Disk:
    """``os.write`` on a disk with ``room`` bytes left (None: unlimited): a write that does
    not fit is cut short as the kernel does, the next one fails with ENOSPC."""

    def __init__(self):
        self.room = None
        self.real = os.write

    def __call__(self, fd, data) -> int:
        import errno
        if self.room is None:
            return self.real(fd, data)
        if self.room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = self.real(fd, bytes(data[:self.room]))
        self.room -= n
        return n


@pytest.mark.parametrize('summary_fits', [True, False])
def test_writer_on_a_full_disk_closes_the_bag_with_what_is_on_disk(
        tmp_path, monkeypatch, summary_fits):
    """The disk fills during a flush (a short write, then ENOSPC, injected through the
    writer's file object): BagWriteError with errno ENOSPC, for every later write too;
    close() cuts the file back to its last whole chunk and finishes it in the space the
    reserve freed: the bag opens with rosbags and mcap, metadata.yaml counts the 80
    messages on disk, ``lost`` the 20 that were not. When not even the summary fits, the
    file is left cut back and unfinished (said in close_error), metadata.yaml still
    written, and bag_recover reads the 80 messages from it."""
    import errno
    from marine_gnc.bags import BagWriteError
    disk = _Disk()
    monkeypatch.setattr(bag_writer, '_os_write', disk)
    w = _two_topic_writer(tmp_path / 'b', flush_interval=3600.0, reserve=2**20)
    assert (tmp_path / 'b' / bags.RESERVE).stat().st_size == 2**20
    _write(w, range(0, 40))
    w.flush()
    _write(w, range(40, 50))                # in memory, not on disk
    disk.room = 1000
    with pytest.raises(BagWriteError, match='No space left on device') as exc:
        w.flush()
    assert exc.value.errno == errno.ENOSPC
    assert not (tmp_path / 'b' / bags.RESERVE).exists()     # freed at once for closing
    with pytest.raises(BagWriteError, match='No space left on device'):
        w.write('/imu/data', 51 * 10**9, _imu(51))
    disk.room = 2**20 if summary_fits else 0
    w.close()
    assert w.closed and w.lost == 20 and dict(w.counts) == {'/state/odom': 40,
                                                            '/imu/data': 40}
    info = bags.check_bag(tmp_path / 'b')
    assert info['message_count'] == 80
    want = [s * 10**9 for s in range(40)]
    if summary_fits:
        assert w.close_error == ''
        assert _rosbags_stamps(tmp_path / 'b') == {'/state/odom': want, '/imu/data': want}
        assert _mcap_stamps(tmp_path / 'b') == {'/state/odom': want, '/imu/data': want}
    else:
        assert 'b_0.mcap left unfinished' in w.close_error and 'bag_recover' in w.close_error
        monkeypatch.setattr(bag_writer, '_os_write', os.write)
        rec = recover_bag(tmp_path / 'b')
        assert not rec.lost and rec.counts == {'/state/odom': 40, '/imu/data': 40}
        assert _rosbags_stamps(rec.path) == {'/state/odom': want, '/imu/data': want}


# ------------------------------------------------------------------ 3. time bound
def test_chunk_is_flushed_when_its_oldest_message_is_flush_interval_old(tmp_path, monkeypatch):
    now = [0.0]
    monkeypatch.setattr(bag_writer, '_now', lambda: now[0])
    w = _two_topic_writer(tmp_path / 'b', flush_interval=0.5)

    def on_disk() -> int:
        d = tmp_path / f'copy{now[0]}'
        shutil.copytree(tmp_path / 'b', d)
        return recover_bag(d).counts.get('/state/odom', 0)

    for t, sec in ((0.0, 1), (0.3, 2), (0.49, 3)):
        now[0] = t
        w.write('/state/odom', sec * 10**9, _odom(sec))
    assert w.flushes == 0 and on_disk() == 0
    now[0] = 0.5                         # a write 0.5 s after the oldest: flushed with it
    w.write('/state/odom', 4 * 10**9, _odom(4))
    assert w.flushes == 1 and on_disk() == 4
    now[0] = 0.7
    w.write('/state/odom', 5 * 10**9, _odom(5))
    now[0] = 1.19                        # the timer: not yet due ...
    assert not w.flush_if_due() and on_disk() == 4
    now[0] = 1.2                         # ... due (no message came to trigger it)
    assert w.flush_if_due() and on_disk() == 5
    assert not w.flush_if_due()          # nothing pending
    w.close()
    with pytest.raises(BagError, match='flush_interval must be >= 0'):
        BagWriter(tmp_path / 'x', flush_interval=-1.0)


# ------------------------------------------------------------------ 4. splits, CLI
def test_splits_and_custom_data_of_a_bag_never_closed(tmp_path):
    w = _two_topic_writer(tmp_path / 'b', max_bag_duration=10.0, flush_interval=3600.0)
    w.set_custom_data('marine_gnc.test', 'kept')
    _write(w, range(25))                # files b_0 (0-9), b_1 (10-19) finished, b_2 open
    w.flush()
    _write(w, range(25, 28))            # lost
    shutil.copytree(tmp_path / 'b', tmp_path / 'k')
    w.close()
    meta_before = bags.check_bag(tmp_path / 'k')   # written at the last split
    assert meta_before['message_count'] == 40
    (tmp_path / 'k' / 'metadata.yaml').unlink()     # killed before the first split, say
    rec = recover_bag(tmp_path / 'k')
    assert [(f.path, f.messages, f.complete) for f in rec.files] == [
        ('b_0.mcap', 20, True), ('b_1.mcap', 20, True), ('b_2.mcap', 10, False)]
    info = bags.check_bag(rec.path)
    assert info['custom_data'] == {'marine_gnc.test': 'kept'}
    assert [f['message_count'] for f in info['files']] == [20, 20, 10]
    assert info['duration']['nanoseconds'] == 24 * 10**9
    assert _rosbags_stamps(rec.path)['/state/odom'] == [s * 10**9 for s in range(25)]


def test_bag_recover_command(tmp_path, capsys):
    from marine_gnc.nodes import bag_recover
    w = _two_topic_writer(tmp_path / 'b', flush_interval=3600.0)
    _write(w, range(1, 11))
    w.flush()
    shutil.copytree(tmp_path / 'b', tmp_path / 'k')
    w.close()
    assert bag_recover.main([str(tmp_path / 'k'), '-o', str(tmp_path / 'r')]) == 0
    out = capsys.readouterr().out
    assert 'b_0.mcap: 20 messages kept' in out
    assert 'unfinished, rewritten (nothing dropped)' in out
    assert f'wrote {tmp_path / "r"}: 20 messages (/state/odom 10, /imu/data 10)' in out
    assert bag_recover.main([str(tmp_path / 'k'), '-o', str(tmp_path / 'r')]) == 2
    assert 'output path exists' in capsys.readouterr().err
    assert bag_recover.main([str(tmp_path / 'nothing')]) == 2
    assert f'{tmp_path / "nothing"}: no such bag directory' in capsys.readouterr().err
    w = BagWriter(tmp_path / 'sq', storage='sqlite3').open()
    w.add_topic('/state/odom', 'nav_msgs/msg/Odometry')
    w.write('/state/odom', 1, _odom(1))
    w.close()
    assert bag_recover.main([str(tmp_path / 'sq')]) == 2
    assert 'only MCAP bags can be recovered' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        bag_recover.main(['--help'])
    assert exc.value.code == 0 and 'reindex' in capsys.readouterr().out


# ------------------------------------------------------------------ 5. acceptance
def _published(log: Path) -> tuple[int, dict]:
    start, out = None, {}
    for line in log.read_text().splitlines():
        key, value = line.split()
        if key == 'start':
            start = int(value)
        elif key != 'end':
            out.setdefault('/' + key, []).append(int(value))
    return start, out


def _rate_publisher(tmp_path: Path, log: Path, rate: int, duration: int):
    """``rate_publisher.py`` (IMU at ``rate`` Hz, GNSS at 5 Hz) in its own session, its
    output in ``tmp_path/publisher.log``, what it published listed in ``log``."""
    env = dict(os.environ)
    env['PYTHONPATH'] = str(HERE.parent) + os.pathsep + env.get('PYTHONPATH', '')
    with open(tmp_path / 'publisher.log', 'w') as plog:
        return subprocess.Popen([sys.executable, str(HERE / 'support' / 'rate_publisher.py'),
                                 str(log),
                                 '--rate', str(rate), '--gnss-rate', '5',
                                 '--duration', str(duration)],
                                env=env, stdout=plog, stderr=subprocess.STDOUT,
                                start_new_session=True)


@pytest.mark.slow
def test_recorder_sigkilled_mid_run_loses_at_most_one_second(tmp_path, domain_id, capsys):
    """bag_recorder (defaults: MCAP, flush_interval 0.5 s) and a publisher process; the
    recorder is SIGKILLed 10 s into the publisher's 30 s run."""
    from support.rosutil import start_node
    from marine_gnc.nodes import analyze, bag_recover
    bag = tmp_path / 'crash'
    rec = start_node('bag_recorder', {'output': str(bag), 'discovery_period': 0.2}, tmp_path)
    log = tmp_path / 'published.txt'
    pub = _rate_publisher(tmp_path, log, rate=100, duration=30)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not (log.exists() and log.read_text()):
            assert pub.poll() is None, (tmp_path / 'publisher.log').read_text()
            time.sleep(0.05)
        t_start = int(log.read_text().split()[1])
        time.sleep(max(0.0, (t_start + 10 * 10**9 - time.time_ns()) * 1e-9))
        t_kill = time.time_ns()
        os.killpg(rec.pid, signal.SIGKILL)
        assert rec.wait(timeout=10) == -signal.SIGKILL
        assert pub.wait(timeout=120) == 0, (tmp_path / 'publisher.log').read_text()
    finally:
        for p in (rec, pub):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    _, sent = _published(log)
    assert len(sent['/ground_truth/odom']) == 3001          # 30 s at 100 Hz, all published
    assert not (bag / 'metadata.yaml').exists()             # killed before any split
    assert bag_recover.main([str(bag)]) == 0
    recovered = capsys.readouterr().out.strip()
    bag = bags.recovered_path(bag)
    got = _rosbags_stamps(bag)
    got_mcap = _mcap_stamps(bag)
    assert got == got_mcap
    bound = t_kill - 10**9
    lines = []
    for topic, stamps in sorted(sent.items()):
        before = [s for s in stamps if s <= bound]
        in_bag = set(got.get(topic, []))
        missing = [s for s in before if s not in in_bag]
        newest = max(in_bag) if in_bag else 0
        lines.append(f'{topic}: published {len(stamps)}, before kill '
                     f'{sum(s <= t_kill for s in stamps)}, before kill - 1 s {len(before)}; '
                     f'bag (rosbags = mcap) {len(in_bag)}, missing of those {len(missing)}, '
                     f'newest {(t_kill - newest) * 1e-9:.3f} s before the kill')
        assert in_bag and max(in_bag) <= t_kill, lines[-1]  # nothing from after the kill
        assert newest >= bound, lines[-1]            # at most the last second lost
        if topic == '/ground_truth/odom':
            assert missing == [], lines[-1]          # reliable: every message
        else:                                        # best effort: transport may drop some
            assert len(missing) <= 0.01 * len(before), lines[-1]
    with capsys.disabled():
        print('\n' + recovered + '\nacceptance 3 (issue 14): SIGKILL 10 s into a 30 s run\n  '
              + '\n  '.join(lines))
    # the recovered bag opens in analyze (figures, no criteria: exit 0) ...
    assert analyze.main([str(bag), '-o', str(tmp_path / 'an'), '--quiet']) == 0
    s = json.loads((tmp_path / 'an' / 'summary.json').read_text())
    assert s['pass'] is None and 'no DP setpoint' in capsys.readouterr().err
    first = min(got['/ground_truth/odom']) * 1e-9
    assert s['dp']['window'][0] >= first - 1e-6
    # a vessel about (10 +- 0.5, 5) m measured against (0, 0, 0)
    assert 10.5 < s['dp']['position_error_p95'] <= s['dp']['position_error_max'] < 11.7
    # ... and in bag_player, which plays it all and exits by itself
    player = start_node('bag_player', {'bag': str(bag), 'rate': 20.0}, tmp_path)
    assert player.wait(timeout=60) == 0, player.log_path.read_text()
    n = sum(len(v) for v in got.values())
    assert f'played {n} messages' in player.log_path.read_text()


@pytest.mark.slow
def test_recorder_on_a_full_disk_warns_closes_the_bag_and_exits_1(tmp_path, domain_id):
    """bag_recorder writing to a 3 MiB tmpfs (skipped where mount is not permitted) while a
    publisher sends odometry and IMU at 200 Hz: one WARN when the free space falls below
    min_free_space (1 MiB), then on ENOSPC one ERROR line, no traceback, exit code 1; the
    bag has its metadata.yaml and summary and reads back with rosbags (every message in it
    was published, counts equal to the metadata's), no reserve file left; bag_recover on
    the full disk then fails with exit 2 and leaves no file."""
    from support.rosutil import start_node
    from marine_gnc.nodes import bag_recover
    mnt = tmp_path / 'small'
    mnt.mkdir()
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=3m', 'tmpfs', str(mnt)],
                       capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f'cannot mount a tmpfs here: {r.stderr.strip()}')
    rec = pub = None
    try:
        bag = mnt / 'full'
        rec = start_node('bag_recorder', {'output': str(bag), 'discovery_period': 0.2,
                                          'min_free_space': 1.0}, tmp_path)
        log = tmp_path / 'published.txt'
        pub = _rate_publisher(tmp_path, log, rate=200, duration=90)
        code = rec.wait(timeout=180)        # the event: the recorder ends by itself
        text = rec.log_path.read_text()
        errors = [ln for ln in text.splitlines() if '[ERROR]' in ln]
        warns = [ln for ln in text.splitlines() if '[WARN]' in ln and 'MiB free' in ln]
        print(f'\nrecorder exit {code}\n  ' + '\n  '.join(warns + errors))
        assert code == 1, text
        assert len(errors) == 1 and 'No space left on device' in errors[0], text
        assert 'closed with its metadata' in errors[0], text
        assert len(warns) == 1 and 'below min_free_space 1 MiB' in warns[0], text
        assert 'Traceback' not in text and 'FATAL' not in text, text
        assert not (bag / bags.RESERVE).exists()
        info = bags.check_bag(bag)
        got = _rosbags_stamps(bag)
        assert info['message_count'] == sum(len(v) for v in got.values()) > 2000
        _, sent = _published(log)
        for topic, stamps in got.items():
            if topic in sent:
                assert set(stamps) <= set(sent[topic]), topic
        # bag_recover on the full disk: refused, nothing left behind
        before = sorted(p.name for p in mnt.iterdir())
        assert bag_recover.main([str(bag)]) == 2
        assert sorted(p.name for p in mnt.iterdir()) == before == ['full']
    finally:
        for p in (rec, pub):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        subprocess.run(['umount', str(mnt)], check=False)
