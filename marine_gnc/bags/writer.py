"""The bag writer: serialized CDR in, a rosbag2 bag out, split by size or duration.

The writer takes serialized CDR bytes (what an rclpy ``raw=True`` subscription hands over),
so nothing is deserialized and serialized again. MCAP files are written with the ``mcap``
library, sqlite3 files with ``rosbags.rosbag2.Writer``; ``metadata.yaml`` (the distro name,
splitting by size or duration, rewritten at every split so that the finished splits of a
recorder killed hard stay readable) is written here.

Crash safety (MCAP): rosbags' writer keeps the chunk in progress in memory until it holds
1 MiB (a fixed size, no option and no flush call), which at the 100 Hz of an odometry topic
is minutes of messages. The ``mcap`` writer's ``flush()`` closes the chunk in progress and
writes it out, so :class:`BagWriter` with ``flush_interval`` closes a chunk at most that
long after its first message (checked on every write and by :meth:`BagWriter.flush_if_due`
from a timer) and fsyncs the file: a process killed with SIGKILL, or a power cut, loses at
most the messages of the last ``flush_interval``
(:func:`~marine_gnc.bags.recovery.recover_bag` reads such a bag).
"""

from __future__ import annotations

from collections import Counter
import copy
import os
from pathlib import Path
import shutil
import sqlite3
import threading
import time

from marine_gnc.bags.format import (BagError, CHUNK_SIZE, CUSTOM_DATA_RECORD, METADATA, STORAGES,
                                    TopicInfo, VERSION, _SUFFIX, _Split, _qos_yaml, _to_qos,
                                    _yaml_text, jazzy_typestore, metadata_info, write_metadata)

#: The clock of ``flush_interval`` (wall time that never jumps; a test replaces it).
_now = time.monotonic

#: ``os.write`` of :class:`_DiskFile` (a test replaces it to fill the disk).
_os_write = os.write
#: Name of the file of spare disk space a :class:`BagWriter` keeps in its bag directory
#: (``reserve``), freed to finish the bag when the disk is full.
RESERVE = '.space_reserve'


class BagWriteError(BagError):
    """Writing the bag failed (a full disk: ``errno`` ENOSPC); the bag can still be closed."""

    def __init__(self, message: str, errno: int | None = None):
        super().__init__(message)
        self.errno = errno


class _DiskFile:
    """An unbuffered output file whose writes are whole or raise ``OSError``: a short write
    on a full disk is never lost silently, and nothing is left in a buffer to flush again at
    close. ``truncate_to`` drops a torn tail."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.pos = 0

    def write(self, data) -> int:
        view = memoryview(data).cast('B')
        while view.nbytes:
            n = _os_write(self.fd, view)
            self.pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def fileno(self) -> int:
        return self.fd

    def truncate_to(self, size: int) -> None:
        os.ftruncate(self.fd, size)
        os.lseek(self.fd, size, os.SEEK_SET)
        self.pos = size

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class _McapFile:
    """One MCAP storage file of a bag, written with the ``mcap`` library (profile ros2).

    Schemas are the ``ros2msg`` text rosbags generates from the typestore (what rosbag2
    stores), channels carry ``offered_qos_profiles``, chunks are uncompressed with CRCs.
    The end of the last chunk known to be whole on disk is kept (``good``), with the
    writer's statistics and indexes at that point, so that after a failed write the file is
    cut back there and finished with a summary of what it holds (:meth:`close_after_failure`).
    """

    def __init__(self, path: Path, typestore):
        from mcap.writer import CompressionType, Writer  # lazy: mcap costs 20-60 ms at import
        self.path = path
        self.typestore = typestore
        try:
            self.file = _DiskFile(path)
        except OSError as exc:
            raise BagError(f'{path}: cannot create the storage file: {exc}') from exc
        self.writer = Writer(self.file, chunk_size=CHUNK_SIZE,
                             compression=CompressionType.NONE)
        try:
            self.writer.start(profile='ros2', library='marine_gnc.bags (mcap)')
        except OSError:         # not even the header fits: leave no stub behind
            self.file.close()
            path.unlink()
            raise
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self._chunks = getattr(self.writer, '_Writer__chunk_indices', None)
        self.good: tuple = ()
        self._mark_good()

    def _mark_good(self) -> None:
        w = self.writer
        stats = getattr(w, '_Writer__statistics', None)
        self.good = (self.file.tell(), copy.deepcopy(stats),
                     len(self._chunks) if self._chunks is not None else 0,
                     len(getattr(w, '_Writer__metadata_indexes', ())))

    def add_connection(self, topic: str, msgtype: str, qos: list) -> None:
        if msgtype not in self.schemas:
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            fmt = 'ros2idl' if msgdef.startswith('=' * 80 + '\nIDL: ') else 'ros2msg'
            self.schemas[msgtype] = self.writer.register_schema(msgtype, fmt, msgdef.encode())
        self.channels[topic] = self.writer.register_channel(
            topic, 'cdr', self.schemas[msgtype], {'offered_qos_profiles': _qos_yaml(qos)})

    def write(self, topic: str, t_ns: int, data: bytes) -> bool:
        """Add one message; True when a chunk (holding it) was written out whole."""
        self.writer.add_message(self.channels[topic], log_time=t_ns, data=bytes(data),
                                publish_time=t_ns)
        if self._chunks is not None and len(self._chunks) != self.good[2]:
            self._mark_good()
            return True
        return False

    def add_metadata(self, name: str, data: dict) -> None:
        self.writer.add_metadata(name, data)
        self._mark_good()

    def flush(self) -> None:
        """Close the chunk in progress, write it out and fsync (power-cut safe)."""
        self.writer.flush()
        os.fsync(self.file.fileno())
        self._mark_good()

    def close(self, metadata_yaml: str) -> None:
        """Summary, footer; the bag's metadata as rosbag2's MCAP plugin stores it."""
        self.writer.add_metadata('rosbag2', {'serialized_metadata': metadata_yaml})
        self.writer.finish()
        os.fsync(self.file.fileno())
        self.file.close()

    def close_after_failure(self, metadata_yaml: str) -> None:
        """Cut the file back to the end of its last whole chunk and finish it there (summary
        of what it holds, footer). OSError when that fails too: the file is then left cut
        back, unfinished, for :func:`recover_bag`."""
        pos, stats, nchunks, nmeta = self.good
        try:
            self.file.truncate_to(pos)
            w = self.writer
            if stats is None or self._chunks is None:
                raise OSError('this mcap library version cannot be finished after a failure')
            stats = copy.deepcopy(stats)
            stats.schema_count = len(w._Writer__schemas)
            stats.channel_count = len(w._Writer__channels)
            w._Writer__statistics = stats
            del self._chunks[nchunks:]
            del w._Writer__metadata_indexes[nmeta:]
            if w._Writer__chunk_builder is not None:
                w._Writer__chunk_builder.reset()
            w._Writer__record_builder.end()
            self.close(metadata_yaml)
        except OSError:
            self.file.truncate_to(pos)
            self.file.close()
            raise


class BagWriter:
    """Write a rosbag2 bag from serialized messages, split by size and/or duration.

    Parameters
    ----------
    path : Path
        Bag directory; must not exist (:class:`BagError` otherwise).
    storage : str
        ``mcap`` (default) or ``sqlite3``.
    max_bag_size : int
        Bytes of message data per storage file before a new one is started (0: no limit).
    max_bag_duration : float
        Seconds of message time per storage file (0: no limit).
    ros_distro : str | None
        ``ros_distro`` in the metadata (default ``$ROS_DISTRO`` or ``jazzy``).
    flush_interval : float
        MCAP only: close the chunk in progress and fsync the file at most this many seconds
        (monotonic wall time) after its first message (0: chunks closed by size only, as
        rosbags does). Checked on every write; call :meth:`flush_if_due` from a timer so that
        a quiet topic is flushed too. A message is then on disk within ``flush_interval``
        plus the timer's period after it was written.
    reserve : int
        Bytes of disk space held in ``<path>/.space_reserve`` while the bag is open and
        freed when a write fails (a full disk) or the bag is closed, so that the bag can be
        finished (summary, footer, ``metadata.yaml``) on a full disk (0: none).

    A write that fails (``OSError``: ENOSPC ...) raises :class:`BagWriteError`, and so does
    every later write; :meth:`close` then cuts the file back to its last whole chunk,
    finishes it and writes ``metadata.yaml`` with what is on disk (``lost``: messages
    accepted but not on disk; ``close_error``: what could not be finished, if anything).
    """

    def __init__(self, path: Path | str, storage: str = 'mcap', max_bag_size: int = 0,
                 max_bag_duration: float = 0.0, ros_distro: str | None = None,
                 flush_interval: float = 0.0, reserve: int = 0):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f'{self.path}: unknown storage id {storage!r}; '
                           f'known: {", ".join(STORAGES)}')
        if max_bag_size < 0 or max_bag_duration < 0:
            raise BagError(f'{self.path}: split limits must be >= 0')
        if not flush_interval >= 0:
            raise BagError(f'{self.path}: flush_interval must be >= 0, got {flush_interval}')
        self.storage = storage
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(max_bag_duration * 1e9)
        self.flush_interval = float(flush_interval)
        self.ros_distro = ros_distro or os.environ.get('ROS_DISTRO') or 'jazzy'
        self.typestore = jazzy_typestore()
        self.topics: dict[str, tuple[str, list, None]] = {}
        self.counts: Counter = Counter()
        self.custom_data: dict[str, str] = {}
        self.splits: list[_Split] = []
        self.flushes = 0
        self._writer = None
        self._conns: dict = {}
        self._split_bytes = 0
        self._split_start: int | None = None
        self._split_end = 0
        self._split_count = 0
        self._pending_since: float | None = None    # monotonic time of the oldest unflushed
        # The recorder writes from its executor and flushes from a timer; a lock keeps a
        # flush from cutting into a write whatever executor runs them.
        self._lock = threading.Lock()
        self.closed = False
        self.reserve = max(0, int(reserve))
        self.error: BagWriteError | None = None
        self.lost = 0
        self.close_error = ''
        self._good_state: tuple | None = None   # counts when the last whole chunk was written

    # ----------------------------------------------------------------- life cycle
    def open(self) -> 'BagWriter':
        """Create the bag directory and the first storage file."""
        if self.path.exists():
            raise BagError(f'{self.path}: output path exists; not overwriting it')
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create the bag directory: {exc}') from exc
        if self.reserve:
            try:
                fd = os.open(self.path / RESERVE, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
                try:
                    os.posix_fallocate(fd, 0, self.reserve)
                finally:
                    os.close(fd)
            except OSError as exc:
                (self.path / RESERVE).unlink(missing_ok=True)
                raise BagError(f'{self.path}: cannot reserve {self.reserve} bytes of disk '
                               f'space: {exc}') from exc
        self._start_split()
        self._mark()
        return self

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _file_stem(self, k: int) -> str:
        return f'{self.path.name}_{k}'

    def _start_split(self) -> None:
        stem = self._file_stem(len(self.splits))
        if self.storage == 'mcap':
            self._writer = _McapFile(self.path / (stem + _SUFFIX['mcap']), self.typestore)
            for key, value in self.custom_data.items():
                self._writer.add_metadata(CUSTOM_DATA_RECORD, {key: value})
        else:
            # lazy: rosbags costs 20-100 ms at import
            from rosbags.rosbag2 import StoragePlugin, Writer
            # rosbags writes <dir>/<dir>.<ext>: a scratch directory per split, moved on close
            self._writer = Writer(self.path / stem, version=VERSION,
                                  storage_plugin=StoragePlugin.SQLITE3)
            self._writer.open()
        self._conns = {}
        for topic in self.topics:
            self._add_conn(topic)
        if self.flush_interval and self.storage == 'mcap':
            self._writer.flush()    # magic, header, schemas: a valid start on disk at once
        self._split_bytes = 0
        self._split_start = None
        self._split_end = 0
        self._split_count = 0
        self._pending_since = None

    def _mark(self) -> None:
        """Everything written so far is on disk in whole chunks (MCAP)."""
        self._good_state = (Counter(self.counts), self._split_count, self._split_start,
                            self._split_end, self._split_bytes, len(self.splits))

    def _fail(self, exc: BaseException) -> BagWriteError:
        """Record the first failed write (and free the reserve for closing)."""
        if self.error is None:
            name = getattr(self._writer, 'path', self.path)
            self.error = BagWriteError(f'{name}: write failed: {exc}',
                                       getattr(exc, 'errno', None))
            (self.path / RESERVE).unlink(missing_ok=True)
        return self.error

    def _add_conn(self, topic: str) -> None:
        msgtype, qos, _ = self.topics[topic]
        if self.storage == 'mcap':
            self._writer.add_connection(topic, msgtype, [_to_qos(q) for q in qos])
            self._conns[topic] = topic
        else:
            self._conns[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=[_to_qos(q) for q in qos])

    def _finish_split(self) -> None:
        w = self._writer
        if w is None:
            return
        stem = self._file_stem(len(self.splits))
        name = stem + _SUFFIX[self.storage]
        start = self._split_start if self._split_start is not None else 0
        split = _Split(name, start, max(self._split_end, start), self._split_count)
        if self.storage == 'mcap':
            w.close(_yaml_text(self._metadata_info(self.splits + [split])).strip())
        else:
            w.close()
            scratch = self.path / stem
            (scratch / name).replace(self.path / name)
            shutil.rmtree(scratch)
        self._writer = None
        self.splits.append(split)
        self._write_metadata()

    def close(self) -> None:
        """Finish the storage file and write ``metadata.yaml`` (idempotent); after a failed
        write, finish what is on disk (see the class docstring)."""
        with self._lock:
            if self.closed:
                return
            if self.error is None:
                try:
                    self._finish_split()
                except (OSError, sqlite3.Error) as exc:
                    self._fail(exc)
            if self.error is not None:
                self._close_after_failure()
            (self.path / RESERVE).unlink(missing_ok=True)
            self.closed = True

    def _close_after_failure(self) -> None:
        w, self._writer = self._writer, None
        written = sum(self.counts.values())
        # back to the last whole chunk of the open file (none open: a split was finished
        # and the next one could not be started; everything counted is in finished files)
        if w is not None and self._good_state is not None and \
                self._good_state[5] == len(self.splits):
            counts, self._split_count, self._split_start, self._split_end, \
                self._split_bytes, _ = self._good_state
            self.counts = Counter(counts)
        self.lost = max(0, written - sum(self.counts.values()))
        problems = []
        if w is not None:
            stem = self._file_stem(len(self.splits))
            name = stem + _SUFFIX[self.storage]
            start = self._split_start if self._split_start is not None else 0
            split = _Split(name, start, max(self._split_end, start), self._split_count)
            try:
                if self.storage == 'mcap':
                    w.close_after_failure(
                        _yaml_text(self._metadata_info(self.splits + [split])).strip())
                else:
                    w.close()
                    scratch = self.path / stem
                    (scratch / name).replace(self.path / name)
                    shutil.rmtree(scratch)
            except (OSError, sqlite3.Error) as exc:
                problems.append(f'{self.path / name} left unfinished ({exc}); bag_recover '
                                f'reads it')
            self.splits.append(split)
        try:
            self._write_metadata()
        except OSError as exc:
            problems.append(f'{self.path / METADATA} not written ({exc})')
        self.close_error = '; '.join(problems)

    # ----------------------------------------------------------------- writing
    def add_topic(self, topic: str, msgtype: str, qos: list[dict] | None = None,
                  msgdef: str | None = None) -> None:
        """Register a topic (type ``pkg/msg/Name``) with its publishers' QoS profiles.

        ``msgdef`` is the ``.msg`` text of a type that is not in the Jazzy typestore (it is
        registered, and its definition and hash go into the bag); an unknown type without
        it is a :class:`BagError` naming the type.
        """
        if topic in self.topics:
            return
        if msgtype not in self.typestore.fielddefs:
            if msgdef is None:
                raise BagError(f'{self.path}: message type {msgtype!r} of {topic} is not in '
                               f'the Jazzy typestore and no definition was given')
            # lazy: rosbags costs 20-100 ms at import
            from rosbags.typesys import get_types_from_msg
            try:
                self.typestore.register(get_types_from_msg(msgdef, msgtype))
            except Exception as exc:    # rosbags parse errors of the definition
                raise BagError(f'{self.path}: definition of {msgtype} for {topic}: {exc}') \
                    from exc
        with self._lock:
            self.topics[topic] = (msgtype, list(qos or []), None)
            if self._writer is not None:
                self._add_conn(topic)

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Append one serialized message at bag time ``t_ns`` (ns); rolls the file over
        when the size or duration limit is reached, flushes when ``flush_interval`` is due."""
        with self._lock:
            if self.error is not None:
                raise self.error
            if self._writer is None:
                raise BagError(f'{self.path}: bag is not open')
            if topic not in self.topics:
                raise BagError(f'{self.path}: topic {topic} was not added')
            try:
                if self._split_count and (
                        (self.max_bag_size and
                         self._split_bytes + len(data) > self.max_bag_size) or
                        (self.max_bag_duration_ns and
                         t_ns - self._split_start >= self.max_bag_duration_ns)):
                    self._finish_split()
                    self._start_split()
                    self._mark()
                whole = self._writer.write(self._conns[topic], t_ns, data)
            except (OSError, sqlite3.Error) as exc:
                raise self._fail(exc) from exc
            self.counts[topic] += 1
            self._split_bytes += len(data)
            self._split_count += 1
            self._split_start = t_ns if self._split_start is None \
                else min(self._split_start, t_ns)
            self._split_end = max(self._split_end, t_ns)
            if whole:
                self._mark()
            if self.flush_interval and self.storage == 'mcap':
                now = _now()
                if self._pending_since is None:
                    self._pending_since = now
                elif now - self._pending_since >= self.flush_interval:
                    self._flush()

    def _flush(self) -> None:
        if self.error is not None:
            raise self.error
        try:
            self._writer.flush()
        except OSError as exc:
            raise self._fail(exc) from exc
        self._mark()
        self._pending_since = None
        self.flushes += 1

    def flush(self) -> None:
        """Write out the MCAP chunk in progress now and fsync (no-op for sqlite3)."""
        with self._lock:
            if self._writer is not None and self.storage == 'mcap' and \
                    self._pending_since is not None:
                self._flush()

    def flush_if_due(self) -> bool:
        """Flush when the oldest unflushed message is ``flush_interval`` old; True if so."""
        with self._lock:
            if self._writer is None or self._pending_since is None or \
                    _now() - self._pending_since < self.flush_interval:
                return False
            self._flush()
            return True

    def set_custom_data(self, key: str, value: str) -> None:
        """A string entry of the metadata's ``custom_data`` (also stored in the MCAP file at
        once, so that :func:`recover_bag` finds it in a bag that was never closed)."""
        with self._lock:
            self.custom_data[str(key)] = str(value)
            if self._writer is not None and self.storage == 'mcap' and self.error is None:
                try:
                    self._writer.add_metadata(CUSTOM_DATA_RECORD, {str(key): str(value)})
                except OSError as exc:
                    raise self._fail(exc) from exc

    # ----------------------------------------------------------------- metadata
    def _metadata_info(self, splits: list) -> dict:
        from rosbags.rosbag2.metadata import dump_qos_v9  # lazy: rosbags costs 20-100 ms at import
        topics = [TopicInfo(topic, msgtype, dump_qos_v9([_to_qos(q) for q in qos]),
                            self.typestore.hash_rihs01(msgtype), self.counts[topic])
                  for topic, (msgtype, qos, _) in self.topics.items()]
        return metadata_info(self.storage, splits, topics, self.custom_data, self.ros_distro)

    def _write_metadata(self) -> None:
        write_metadata(self.path, self._metadata_info(self.splits))
