"""Recovery of a damaged or unfinished MCAP bag (the ``bag_recover`` command).

A bag whose recorder was killed hard has no MCAP summary and footer and no (or an old)
``metadata.yaml``; :func:`recover_bag` (like ``mcap recover``) never writes to its input: it
writes a new bag with every whole, CRC-checked chunk of each file (a bad chunk is skipped,
the good ones after it kept) and a ``metadata.yaml`` rebuilt from the files, and reports what
it dropped.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from io import BytesIO
import mmap
import os
from pathlib import Path
import re
import shutil
import struct
import zlib
from typing import Any

from marine_gnc.bags.format import (BagError, CUSTOM_DATA_RECORD, METADATA, TopicInfo, _Split,
                                    check_bag_metadata, jazzy_typestore, metadata_info,
                                    write_metadata)

_MAGIC = b'\x89MCAP0\r\n'
#: A Footer record: opcode, length (20), summary_start, summary_offset_start, summary_crc.
_FOOTER_LEN = 9 + 20
_OPCODES = frozenset(range(0x01, 0x10))
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = \
    0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07
_OP_METADATA, _OP_DATA_END = 0x0C, 0x0F


@dataclass
class FileRecovery:
    """What :func:`recover_bag` found in one MCAP file of the input bag."""

    path: str                   # file name, the same in the input and the recovered bag
    messages: int               # messages kept
    start: int
    end: int
    complete: bool              # intact from magic to footer: copied byte for byte
    dropped_bytes: int = 0      # bytes not used: bad chunks, unreadable records, torn tail
    bad_chunks: int = 0         # chunks skipped (CRC mismatch, unreadable)
    lost_messages: int = 0      # known lost: in skipped chunks (their message indexes say how
    #                             many) or on a channel whose definition was lost
    bad_magic: bool = False     # the file does not start with the MCAP magic (noted; the
    #                             records after it are read, so nothing need be lost)
    error: str = ''             # the first problem found ('' when none)
    problems: list = field(default_factory=list)    # every problem, one line each

    @property
    def lost(self) -> bool:
        """True when anything of the file's data is not in the recovered file."""
        return bool(self.dropped_bytes or self.bad_chunks or self.lost_messages)


@dataclass
class Recovery:
    """The result of :func:`recover_bag`: ``path`` is the new bag, ``source`` the input."""

    path: Path
    files: list[FileRecovery]
    counts: dict[str, int]
    metadata: dict = field(default_factory=dict)
    source: Path | None = None

    @property
    def messages(self) -> int:
        """Messages in the recovered bag."""
        return sum(self.counts.values())

    @property
    def lost(self) -> bool:
        """True when any file lost data (the ``bag_recover`` command then exits 1)."""
        return any(f.lost for f in self.files)


def _split_index(path: Path) -> tuple:
    m = re.search(r'_(\d+)$', path.stem)
    return (int(m.group(1)) if m else -1, path.name)


class _Scan:
    """Records of one MCAP file: what was kept, what was dropped and why."""

    def __init__(self):
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.counts: Counter = Counter()       # per channel id
        self.start: int | None = None
        self.end = 0
        self.custom_data: dict[str, str] = {}
        self.complete = False
        self.dropped = 0
        self.bad_chunks = 0
        self.lost = 0                           # in skipped chunks, from their indexes
        self.orphans = 0                        # on a channel whose definition was lost
        self.bad_magic = False
        self.problems: list[str] = []


def _u64(buf: bytes, off: int) -> int:
    return struct.unpack_from('<Q', buf, off)[0]


def _stream(buf: bytes, start: int, end: int):
    from mcap.data_stream import ReadDataStream  # lazy: mcap costs 20-60 ms at import
    return ReadDataStream(BytesIO(buf[start:end]))


def _read_chunk(buf: bytes, pos: int) -> tuple[list, int]:
    """The records inside the Chunk record at ``pos`` and the offset after it.

    Raises (ValueError, EOFError, mcap errors) unless the record is whole, its lengths agree
    with its content and the CRC of its content matches.
    """
    from mcap.records import Chunk  # lazy: mcap costs 20-60 ms at import
    from mcap.stream_reader import breakup_chunk  # lazy: mcap costs 20-60 ms at import
    if len(buf) - pos < 9:
        raise EOFError('record header cut off')
    length = _u64(buf, pos + 1)
    end = pos + 9 + length
    if end > len(buf):
        raise EOFError(f'chunk of {length} bytes runs past the end of the file')
    body = _stream(buf, pos + 9, end)
    chunk = Chunk.read(body)
    if body.count != length:
        raise ValueError('chunk length does not match its content')
    if chunk.compression not in ('', 'lz4', 'zstd'):
        raise ValueError(f'unknown chunk compression {chunk.compression[:16]!r}')
    return breakup_chunk(chunk, validate_crc=True), end


def _next_chunk(buf: bytes, start: int, limit: int) -> int | None:
    """Offset of the first whole, CRC-checked chunk at or after ``start`` (None: none)."""
    p = buf.find(b'\x06', start, limit)
    while p != -1:
        try:
            _read_chunk(buf, p)
            return p
        except Exception:   # not a chunk here: any parse error of a guessed position
            p = buf.find(b'\x06', p + 1, limit)
    return None


def _summary_records(buf: bytes) -> tuple[int | None, list]:
    """(summary start, its schemas and channels) of a file whose footer and summary CRC are
    intact; (None, []) otherwise."""
    from mcap.records import Channel, Schema  # lazy: mcap costs 20-60 ms at import
    n = len(buf)
    f = n - 8 - _FOOTER_LEN
    if f < 8 or buf[n - 8:] != _MAGIC or buf[f] != _OP_FOOTER or _u64(buf, f + 1) != 20:
        return None, []
    start = _u64(buf, f + 9)
    crc = struct.unpack_from('<I', buf, f + 9 + 16)[0]
    if not 8 <= start <= f or (crc and zlib.crc32(buf[start:f + 9 + 16]) != crc):
        return None, []
    out, pos = [], start
    try:
        while pos < f:
            op, length = buf[pos], _u64(buf, pos + 1)
            if op == _OP_SCHEMA:
                out.append(Schema.read(_stream(buf, pos + 9, pos + 9 + length)))
            elif op == _OP_CHANNEL:
                out.append(Channel.read(_stream(buf, pos + 9, pos + 9 + length)))
            pos += 9 + length
    except Exception:       # a summary that does not parse: use none of it
        return None, []
    return start, out


class _Scanner:
    """One pass over the bytes of an MCAP file (:func:`_scan_mcap`): what it finds goes into
    ``scan``, the records kept to ``sink`` (schema and channel ids mapped to the sink's)."""

    def __init__(self, buf: bytes, sink):
        # lazy: mcap costs 20-60 ms at import
        from mcap.records import Channel, Message, Metadata, Schema
        self.kinds = Schema, Channel, Message, Metadata
        self.buf = buf
        self.n = len(buf)
        self.sink = sink
        self.scan = _Scan()
        self.schema_ids: dict[int, int] = {}
        self.channel_ids: dict[int, int] = {}
        self.after_bad_chunk = False
        self.data_end = False

    def take(self, rec) -> None:
        """Keep one record: a schema or channel the first time its id is seen, a message
        of a known channel, metadata (custom_data noted; rosbag2's own not copied)."""
        Schema, Channel, Message, Metadata = self.kinds
        scan, sink = self.scan, self.sink
        if isinstance(rec, Schema):
            if rec.id not in scan.schemas:
                scan.schemas[rec.id] = rec
                if sink is not None:
                    self.schema_ids[rec.id] = sink.register_schema(rec.name, rec.encoding,
                                                                   rec.data)
        elif isinstance(rec, Channel):
            if rec.id not in scan.channels:
                scan.channels[rec.id] = rec
                if sink is not None:
                    self.channel_ids[rec.id] = sink.register_channel(
                        rec.topic, rec.message_encoding, self.schema_ids.get(rec.schema_id, 0),
                        dict(rec.metadata))
        elif isinstance(rec, Message):
            if rec.channel_id not in scan.channels:
                scan.orphans += 1
                return
            scan.counts[rec.channel_id] += 1
            scan.start = rec.log_time if scan.start is None else min(scan.start, rec.log_time)
            scan.end = max(scan.end, rec.log_time)
            if sink is not None:
                sink.add_message(self.channel_ids[rec.channel_id], log_time=rec.log_time,
                                 data=rec.data, publish_time=rec.publish_time,
                                 sequence=rec.sequence)
        elif isinstance(rec, Metadata):
            if rec.name == CUSTOM_DATA_RECORD:
                scan.custom_data.update(rec.metadata)
            if sink is not None and rec.name != 'rosbag2':
                sink.add_metadata(rec.name, dict(rec.metadata))

    def first(self, limit: int) -> int:
        """Offset of the first record: after the magic; without magic and header, the first
        whole chunk (``limit``: none)."""
        buf, scan = self.buf, self.scan
        pos = 8
        if buf[:8] != _MAGIC:
            scan.bad_magic = True
            scan.problems.append('no MCAP magic at the start of the file')
            if self.n <= 8 or buf[8] != _OP_HEADER:
                nxt = _next_chunk(buf, 0, limit)
                pos = limit if nxt is None else nxt
                scan.dropped += pos
        return pos

    def record(self, pos: int, op: int, limit: int) -> int | None:
        """Read the record at ``pos`` (opcode ``op``); the offset to go on at (None: the
        data section ended). Raises when the record does not parse."""
        buf, n, scan, sink = self.buf, self.n, self.scan, self.sink
        Schema, Channel, Message, Metadata = self.kinds
        if n - pos < 9:
            raise EOFError(f'{n - pos} bytes of a record header')
        length = _u64(buf, pos + 1)
        end = pos + 9 + length
        if op not in _OPCODES:
            raise ValueError(f'unknown record opcode 0x{op:02x}')
        if end > n:
            raise EOFError(f'a record of {length} bytes runs past the end of the file')
        if op == _OP_CHUNK:
            try:
                records, _ = _read_chunk(buf, pos)
            except Exception as exc:    # CRC mismatch, bad lengths, bad compression
                return self.bad_chunk(pos, end, limit, exc)
            for rec in records:
                self.take(rec)
            if sink is not None:
                sink.flush()                        # the input's chunk boundaries
            self.after_bad_chunk = False
        elif op == _OP_MESSAGE_INDEX:
            if self.after_bad_chunk:                # entries of (time, offset): 16 bytes
                scan.lost += max(0, (length - 6) // 16)
                scan.dropped += end - pos
        elif op == _OP_SCHEMA:
            self.take(Schema.read(_stream(buf, pos + 9, end)))
        elif op == _OP_CHANNEL:
            self.take(Channel.read(_stream(buf, pos + 9, end)))
        elif op == _OP_MESSAGE:
            self.take(Message.read(_stream(buf, pos + 9, end), length))
        elif op == _OP_METADATA:
            self.take(Metadata.read(_stream(buf, pos + 9, end)))
        elif op == _OP_DATA_END:
            self.data_end = True
            return None
        elif op == _OP_FOOTER:
            return None
        return end

    def bad_chunk(self, pos: int, end: int, limit: int, exc: Exception) -> int:
        """Count the chunk at ``pos`` (ending at ``end``) skipped; the offset to go on at."""
        scan = self.scan
        scan.bad_chunks += 1
        scan.problems.append(f'bad chunk at byte {pos} ({type(exc).__name__}: '
                             f'{exc}); skipped')
        self.after_bad_chunk = True
        # on at the next whole chunk; through the bad one's message indexes
        # first (they say how many messages it held) when its length is sound
        nxt = _next_chunk(self.buf, pos + 1, limit)
        nxt = limit if nxt is None else nxt
        if end < nxt and self.buf[end] == _OP_MESSAGE_INDEX:
            nxt = end
        scan.dropped += nxt - pos
        return nxt

    def unreadable(self, pos: int, limit: int, exc: Exception) -> int:
        """Count the record at ``pos`` that does not parse dropped, up to the next whole
        chunk (the offset returned; ``limit``: none, a torn tail)."""
        scan = self.scan
        nxt = _next_chunk(self.buf, pos + 1, limit)
        what = 'torn tail' if nxt is None else 'skipped'
        scan.problems.append(f'unreadable record at byte {pos} ({type(exc).__name__}: '
                             f'{exc}); {what}')
        nxt = limit if nxt is None else nxt
        scan.dropped += nxt - pos
        return nxt

    def finish(self, summary_start: int | None) -> _Scan:
        """The scan with its last problems noted and ``complete`` set."""
        scan = self.scan
        if scan.orphans:
            scan.problems.append(f'{scan.orphans} messages on channels whose definition was '
                                 f'lost; dropped')
        if summary_start is None and not scan.problems:
            scan.problems.append('no summary and footer (the writer did not finish)')
        scan.complete = summary_start is not None and self.data_end and not scan.problems
        return scan


def _scan_mcap(buf: bytes, sink=None) -> _Scan:
    """Read one MCAP file's bytes record by record; hand schemas, channels, messages and
    metadata to ``sink`` (an mcap Writer, ids mapped, one output chunk per input chunk).

    A chunk whose CRC does not match, or that does not parse, is skipped and counted (with
    the messages its message indexes list); after a record that does not parse the scan goes
    on at the next whole, CRC-checked chunk; what cannot be read is counted in bytes. A
    missing magic is noted and the records after it are read all the same. Schemas and
    channels are taken from the summary first when it is intact, so that a bad chunk that
    held a channel's definition does not lose the channel's later messages.
    """
    scanner = _Scanner(buf, sink)
    summary_start, summary = _summary_records(buf)
    for rec in summary:
        scanner.take(rec)
    limit = scanner.n if summary_start is None else summary_start
    pos = scanner.first(limit)
    while pos < limit:
        op = buf[pos]
        try:
            nxt = scanner.record(pos, op, limit)
        except Exception as exc:    # a record that does not parse: go on at the next chunk
            nxt = scanner.unreadable(pos, limit, exc)
        if nxt is None:
            break
        pos = nxt
    return scanner.finish(summary_start)


def _topic_qos(channel) -> list:
    from ruamel.yaml import YAML  # lazy: ruamel.yaml costs 25 ms at import
    text = channel.metadata.get('offered_qos_profiles', '')
    try:
        qos = YAML(typ='safe').load(text) if text else []
    except Exception:      # a profile string this reader does not understand: keep none
        return []
    return qos if isinstance(qos, list) else []


def _type_hash(typestore, msgtype: str, schema) -> str:
    if msgtype not in typestore.fielddefs and schema is not None and \
            schema.encoding == 'ros2msg':
        from rosbags.typesys import get_types_from_msg  # lazy: rosbags costs 20-100 ms at import
        try:
            typestore.register(get_types_from_msg(schema.data.decode(), msgtype))
        except Exception:   # a definition rosbags cannot parse: no hash, still readable
            return ''
    try:
        return typestore.hash_rihs01(msgtype)
    except Exception:       # type still unknown
        return ''


def _map(path: Path):
    """The bytes of ``path``, memory-mapped read-only (a bag larger than memory is read
    by pages); an empty file as b''."""
    with open(path, 'rb') as f:
        if os.fstat(f.fileno()).st_size == 0:
            return b''
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def _create(path: Path):
    """A new file for writing (a test replaces it to make writes fail as on a full disk)."""
    return open(path, 'xb')


def recovered_path(path: Path | str) -> Path:
    """The default output of :func:`recover_bag`: ``<bag>_recovered`` beside the input."""
    path = Path(path)
    return path.with_name(path.name + '_recovered')


def _inputs(path: Path, output: Path | str | None) -> tuple[list[Path], Path, dict]:
    """The MCAP files of the bag ``path`` in split order, the output directory and the old
    metadata (``{}`` when missing or unreadable); :class:`BagError` as :func:`recover_bag`."""
    if not path.is_dir():
        raise BagError(f'{path}: no such bag directory')
    files = sorted(path.glob('*.mcap'), key=_split_index)
    if not files:
        if list(path.glob('*.db3')) or list(path.glob('*/*.db3')):
            raise BagError(f'{path}: a sqlite3 bag; only MCAP bags can be recovered '
                           f'(sqlite3 commits its messages only when the bag is closed)')
        raise BagError(f'{path}: no MCAP storage files (*.mcap) to recover')
    out = Path(output) if output is not None else recovered_path(path)
    if out.exists() or out.is_symlink():
        raise BagError(f'{out}: output path exists; not overwriting it')
    old: dict = {}
    if (path / METADATA).exists():
        try:
            old = check_bag_metadata(path / METADATA)
        except BagError:
            old = {}
    return files, out, old


def _file_recovery(name: str, scan: _Scan) -> FileRecovery:
    """The report of the file ``name`` from its scan."""
    n = sum(scan.counts.values())
    start = scan.start if scan.start is not None else 0
    return FileRecovery(
        name, n, start, scan.end, scan.complete, scan.dropped, scan.bad_chunks,
        scan.lost + scan.orphans, scan.bad_magic,
        scan.problems[0] if scan.problems else '',
        list(scan.problems))


def _add_topics(topics: dict[str, TopicInfo], scan: _Scan, typestore) -> None:
    """Add the channels of one file's scan to ``topics`` (a new topic with its type, QoS
    and type hash) and their messages to the topics' counts."""
    for cid, ch in scan.channels.items():
        schema = scan.schemas.get(ch.schema_id)
        msgtype = schema.name if schema is not None else ''
        if ch.topic not in topics:
            topics[ch.topic] = TopicInfo(ch.topic, msgtype, _topic_qos(ch),
                                         _type_hash(typestore, msgtype, schema), 0)
        topics[ch.topic].count += scan.counts.get(cid, 0)


def recover_bag(path: Path | str, output: Path | str | None = None) -> Recovery:
    """Write a readable copy of a damaged or unfinished MCAP bag; the input is only read.

    Like ``mcap recover``: every ``*.mcap`` file of the bag directory (in split order) is
    read record by record. A file that is intact from magic to footer is copied byte for
    byte. Any other file (a recorder killed before its footer, a torn tail, flipped bits, a
    zeroed magic) is rewritten from what is intact: each whole chunk whose CRC matches,
    messages byte for byte with their times, one output chunk per input chunk; a bad chunk
    is skipped and every good chunk after it kept, and what was dropped is counted (bytes,
    chunks, the messages their indexes list). ``metadata.yaml`` of the new bag is built from
    the files: message counts, topics with type, QoS and type hash, start and duration per
    file and for the bag, ``custom_data`` from the old metadata and the files.

    Parameters
    ----------
    path : Path | str
        The bag directory to recover; never written to.
    output : Path | str | None
        The new bag directory (must not exist); default :func:`recovered_path`. On any
        error (a full disk too) it is removed again, so no partial or empty file is left.

    Raises
    ------
    BagError
        Not a directory, no MCAP file (a sqlite3 bag is refused with the reason), an output
        that exists, a write that fails (``ENOSPC`` ...), a rewritten file that does not read
        back.
    """
    from mcap.writer import CompressionType, Writer  # lazy: mcap costs 20-60 ms at import
    path = Path(path)
    files, out, old = _inputs(path, output)
    typestore = jazzy_typestore()
    custom = dict(old.get('custom_data') or {})
    report: list[FileRecovery] = []
    splits: list[_Split] = []
    topics: dict[str, TopicInfo] = {}
    try:
        out.mkdir(parents=True)
    except OSError as exc:
        raise BagError(f'{out}: cannot create the recovered bag: {exc}') from exc
    try:
        for fpath in files:
            buf = _map(fpath)
            scan = _scan_mcap(buf)
            target = out / fpath.name
            if scan.complete:
                shutil.copyfile(fpath, target)
            else:
                with _create(target) as fh:
                    w = Writer(fh, chunk_size=1 << 62, compression=CompressionType.NONE)
                    w.start(profile='ros2', library='marine_gnc.bags (recovered)')
                    _scan_mcap(buf, sink=w)
                    w.finish()
                    fh.flush()
                    os.fsync(fh.fileno())
                check = _scan_mcap(_map(target))
                if not check.complete or \
                        sum(check.counts.values()) != sum(scan.counts.values()):
                    raise BagError(f'{target}: the rewritten file does not read back '
                                   f'({"; ".join(check.problems) or "message counts differ"})')
            custom.update(scan.custom_data)
            done = _file_recovery(fpath.name, scan)
            report.append(done)
            splits.append(_Split(done.path, done.start, max(done.end, done.start), done.messages))
            _add_topics(topics, scan, typestore)
        distro = old.get('ros_distro') or os.environ.get('ROS_DISTRO') or 'jazzy'
        info = metadata_info('mcap', splits, list(topics.values()), custom, distro)
        write_metadata(out, info)
    except BaseException as exc:
        shutil.rmtree(out, ignore_errors=True)
        if isinstance(exc, OSError):
            raise BagError(f'{out}: cannot write the recovered bag ({exc}); removed it, '
                           f'{path} left as it was') from exc
        raise
    return Recovery(out, report, {t: i.count for t, i in topics.items()}, info, path)
