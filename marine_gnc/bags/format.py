"""The shared part of :mod:`marine_gnc.bags`: storage ids, the rosbag2 metadata, errors.

A bag is a directory in the layout Jazzy's ``rosbag2`` writes: ``<name>_0.mcap`` (or
``.db3``), ``<name>_1.mcap`` ... and a version-9 ``metadata.yaml``
(:func:`metadata_info`, :func:`write_metadata`, :func:`check_bag_metadata`). Here too: the
Jazzy typestore, the ``header.stamp`` of serialized bytes, zeroed CDR padding and the QoS
profiles as rosbags and rosbag2 store them.
"""

from __future__ import annotations

from dataclasses import dataclass
from io import StringIO
import os
from pathlib import Path
import struct
from typing import Any

STORAGES = ('mcap', 'sqlite3')
_SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
METADATA = 'metadata.yaml'
#: The metadata version Jazzy's rosbag2 writes (QoS profiles as a YAML list, enums as names).
VERSION = 9
#: Bytes of messages per MCAP chunk before it is closed regardless of time (as rosbags).
CHUNK_SIZE = 2 ** 20
#: Name of the MCAP metadata record that holds the bag's custom_data (read by recovery).
CUSTOM_DATA_RECORD = 'marine_gnc.custom_data'
#: custom_data key of the ROS namespace a bag was recorded in ('/v1'; absent: '/'), against
#: which :class:`~marine_gnc.bags.reader.BagReader` resolves relative topic names.
NAMESPACE_KEY = 'marine_gnc.namespace'


class BagError(Exception):
    """A bag cannot be written or read; the message names the file and the reason."""


def jazzy_typestore():
    """rosbags' typestore of ROS 2 Jazzy's message types."""
    from rosbags.typesys import Stores, get_typestore  # lazy: rosbags costs 20-100 ms at import
    return get_typestore(Stores.ROS2_JAZZY)


def header_stamp_ns(data: bytes) -> int:
    """The ``header.stamp`` (ns) of a serialized message whose first field is a Header.

    Reads the two 32-bit words after the 4-byte CDR encapsulation header (byte 1 is the
    endianness: 0 big, 1 little), so a recorder can key a message by its stamp without
    deserializing it.
    """
    if len(data) < 12:
        raise ValueError(f'{len(data)} bytes is too short for a stamped message')
    fmt = '<iI' if data[1] & 1 else '>iI'
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nsec


#: CDR sizes of the primitive types (rosbags' names)
_CDR_SIZE = {'bool': 1, 'byte': 1, 'char': 1, 'octet': 1, 'int8': 1, 'uint8': 1, 'int16': 2,
             'uint16': 2, 'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float32': 4,
             'float64': 8}
_PAD_PLANS: dict = {}


def _pad_plan(typestore, msgtype: str) -> list:
    """The CDR layout of ``msgtype`` as a flat list of ops: ('p', align, nbytes) fixed
    primitives, ('s',) a string, ('ps', width) a sequence of primitives, ('seq', ops) a
    sequence of anything else (ValueError for a type without a CDR layout here)."""
    ops: list = []
    for _, node in typestore.fielddefs[msgtype][1]:
        _plan_node(typestore, node, ops)
    return _merged(ops)


def _merged(ops: list) -> list:
    """Consecutive fixed primitives as one op where no gap can lie between them (the first
    one's alignment covers the next's and it ends aligned for it)."""
    out: list = []
    for op in ops:
        if op[0] == 'seq':
            op = ('seq', _merged(op[1]))
        if out and op[0] == 'p' and out[-1][0] == 'p' and out[-1][1] >= op[1] and \
                out[-1][2] % op[1] == 0:
            out[-1] = ('p', out[-1][1], out[-1][2] + op[2])
        else:
            out.append(op)
    return out


def _plan_node(typestore, node, ops: list) -> None:
    """Append the ops of one field (a rosbags field node) to ``ops``."""
    from rosbags.interfaces import Nodetype  # lazy: rosbags costs 20-100 ms at import
    kind, detail = node
    if kind == Nodetype.NAME:
        ops.extend(_pad_plan(typestore, detail))
    elif kind == Nodetype.BASE:
        name = detail[0]
        if name == 'string':
            ops.append(('s',))
        elif name in _CDR_SIZE:
            ops.append(('p', _CDR_SIZE[name], _CDR_SIZE[name]))
        else:
            raise ValueError(f'no CDR layout for {name}')
    elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        sub, n = detail
        prim = sub[0] == Nodetype.BASE and sub[1][0] in _CDR_SIZE
        w = _CDR_SIZE[sub[1][0]] if prim else 0
        if kind == Nodetype.ARRAY and prim:
            ops.append(('p', w, w * n))
        elif kind == Nodetype.ARRAY:
            for _ in range(n):
                _plan_node(typestore, sub, ops)
        elif prim:
            ops.append(('ps', w))
        else:
            inner: list = []
            _plan_node(typestore, sub, inner)
            ops.append(('seq', inner))
    else:
        raise ValueError(f'no CDR layout for node {kind}')


def _zero_walk(buf: bytearray, ops: list, off: int, fmt: str) -> int:
    """Walk ``ops`` over the CDR body in ``buf`` (offsets after the 4-byte encapsulation
    header) from ``off``, zeroing every alignment gap; the offset after the last field."""
    for op in ops:
        kind = op[0]
        if kind == 'p':
            a = op[1]
            new = (off + a - 1) & -a
            if new != off:
                buf[4 + off:4 + new] = bytes(new - off)
            off = new + op[2]
        else:
            new = (off + 3) & -4
            if new != off:
                buf[4 + off:4 + new] = bytes(new - off)
            n = struct.unpack_from(fmt, buf, 4 + new)[0]
            off = new + 4
            if kind == 's':
                off += n
            elif kind == 'ps':
                if n:
                    a = op[1]
                    new = (off + a - 1) & -a
                    if new != off:
                        buf[4 + off:4 + new] = bytes(new - off)
                    off = new + a * n
            else:
                for _ in range(n):
                    off = _zero_walk(buf, op[1], off, fmt)
    return off


def zero_cdr_padding(data: bytes, msgtype: str, typestore=None) -> bytes:
    """``data`` (a CDR-serialized ``msgtype``) with every padding byte zero: the alignment
    gaps between fields and any bytes after the last one.

    rclpy's ``serialize_message`` leaves the alignment gaps as they were in its buffer (not
    zeroed), so the same message serialized twice can differ in bytes while every field is
    equal. Only the gaps are written; the fields are left as they are. ``data`` is returned
    unchanged when the type has no layout here or the bytes do not fit the layout.
    """
    plan = _PAD_PLANS.get(msgtype)
    if plan is None:
        try:
            plan = _pad_plan(typestore or _pad_typestore(), msgtype)
        except (KeyError, ValueError):
            plan = ()
        _PAD_PLANS[msgtype] = plan
    if not plan or len(data) < 4:
        return data
    buf = bytearray(data)
    fmt = '<I' if buf[1] & 1 else '>I'
    try:
        end = _zero_walk(buf, plan, 0, fmt)
    except struct.error:
        return data
    if 4 + end > len(buf):
        return data
    buf[4 + end:] = bytes(len(buf) - 4 - end)
    return bytes(buf)


_TYPESTORE = []


def _pad_typestore():
    if not _TYPESTORE:
        _TYPESTORE.append(jazzy_typestore())
    return _TYPESTORE[0]


def qos_profile_dict(reliability: str = 'reliable', durability: str = 'volatile',
                     depth: int = 10) -> dict:
    """A QoS profile as rosbags' ``Qos`` fields take it (offered_qos_profiles)."""
    return {'reliability': reliability, 'durability': durability, 'depth': depth}


def _to_qos(p: dict):
    # lazy: rosbags costs 20-100 ms at import
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    # rosbag2 writes "infinite" durations as max int64 ns split into sec / nsec
    inf = QosTime(9223372036, 854775807)
    rel = (QosReliability.BEST_EFFORT if p.get('reliability') == 'best_effort'
           else QosReliability.RELIABLE)
    dur = (QosDurability.TRANSIENT_LOCAL if p.get('durability') == 'transient_local'
           else QosDurability.VOLATILE)
    return Qos(history=QosHistory.KEEP_LAST, depth=int(p.get('depth', 10)), reliability=rel,
               durability=dur, deadline=inf, lifespan=inf, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=inf, avoid_ros_namespace_conventions=False)


def _qos_yaml(qos: list) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (version 9), as rosbag2 and
    rosbags write it: the YAML of the list of profiles."""
    from rosbags.rosbag2.metadata import dump_qos_v9  # lazy: rosbags costs 20-100 ms at import
    dumped = dump_qos_v9(list(qos))
    if isinstance(dumped, str):
        return dumped
    return _yaml_text(dumped).strip()


@dataclass
class _Split:
    path: str
    start: int
    end: int
    count: int


@dataclass
class TopicInfo:
    """One topic of a bag's metadata."""

    name: str
    msgtype: str
    qos: list                   # offered_qos_profiles as metadata version 9 dumps them
    type_hash: str
    count: int


def metadata_info(storage: str, splits: list, topics: list[TopicInfo], custom_data: dict,
                  ros_distro: str) -> dict:
    """The ``rosbag2_bagfile_information`` of a bag (version 9, as Jazzy writes it)."""
    done = [s for s in splits if s.count]
    start = min((s.start for s in done), default=0)
    end = max((s.end for s in done), default=0)
    return {
        'version': VERSION,
        'storage_identifier': storage,
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(s.count for s in splits),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                'offered_qos_profiles': t.qos, 'type_description_hash': t.type_hash},
             'message_count': t.count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [s.path for s in splits],
        'files': [{'path': s.path,
                   'starting_time': {'nanoseconds_since_epoch': s.start},
                   'duration': {'nanoseconds': s.end - s.start},
                   'message_count': s.count} for s in splits],
        'custom_data': dict(custom_data),
        'ros_distro': ros_distro,
    }


def _yaml_text(data: Any) -> str:
    """``data`` as block-style YAML (ruamel safe dumper, as rosbag2's metadata)."""
    from ruamel.yaml import YAML  # lazy: ruamel.yaml costs 25 ms at import
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


def write_metadata(path: Path, info: dict) -> None:
    """Write ``<path>/metadata.yaml`` atomically (temporary file, fsync, rename)."""
    tmp = Path(path) / (METADATA + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(_yaml_text({'rosbag2_bagfile_information': info}))
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(Path(path) / METADATA)


def check_bag_metadata(meta_path: Path | str) -> dict:
    """The ``rosbag2_bagfile_information`` of a ``metadata.yaml``; :class:`BagError` naming
    the file when it is unreadable or has an unknown storage id."""
    from ruamel.yaml import YAML  # lazy: ruamel.yaml costs 25 ms at import
    meta_path = Path(meta_path)
    try:
        info = YAML(typ='safe').load(meta_path.read_text(encoding='utf-8'))
        info = info['rosbag2_bagfile_information']
        storage = info['storage_identifier']
        info['relative_file_paths']
    except Exception as exc:    # YAML errors, missing keys, wrong structure
        raise BagError(f'{meta_path}: unreadable metadata ({type(exc).__name__}: {exc})') \
            from exc
    if storage not in STORAGES:
        raise BagError(f'{meta_path}: unknown storage id {storage!r}; known: '
                       f'{", ".join(STORAGES)}')
    return info
