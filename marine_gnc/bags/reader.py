"""The bag reader: a bag directory checked, then read with rosbags.

A message that does not deserialize is skipped and counted (``BagReader.corrupt``).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Iterator

from marine_gnc.bags.format import (BagError, METADATA, NAMESPACE_KEY, check_bag_metadata,
                                    jazzy_typestore)
from marine_gnc.bags.recovery import recovered_path


def check_bag(path: Path | str) -> dict:
    """Check that ``path`` is a readable bag directory; return its metadata dict.

    Raises
    ------
    BagError
        No such path, no ``metadata.yaml``, unreadable metadata, unknown storage id, a
        storage file that is missing.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    if not path.is_dir():
        raise BagError(f'{path}: a bag is a directory with {METADATA}')
    meta_path = path / METADATA
    if not meta_path.exists():
        hint = (f'; if the recorder was killed, run: bag_recover {path} (it writes '
                f'{recovered_path(path)})'
                if list(path.glob('*.mcap')) else '')
        raise BagError(f'{meta_path}: missing; {path} is not a finished rosbag2 bag '
                       f'(recorder killed hard, or not a bag){hint}')
    info = check_bag_metadata(meta_path)
    for f in info['relative_file_paths']:
        if not (path / Path(f).name).exists():
            raise BagError(f'{path / Path(f).name}: storage file listed in {meta_path} '
                           f'is missing')
    return info


class BagReader:
    """Read a bag with rosbags (Jazzy typestore, plus the definitions stored in the bag).

    Use as a context manager. ``messages()`` yields (topic, t_ns, message) with a topic
    filter and a time range; a message that does not deserialize is skipped and counted in
    ``corrupt`` (per topic).
    """

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.metadata = check_bag(self.path)
        self.corrupt: Counter = Counter()
        self.padded: Counter = Counter()
        self.errors: dict[str, str] = {}
        self._reader = None

    def __enter__(self) -> 'BagReader':
        from rosbags.highlevel import AnyReader  # lazy: rosbags costs 20-100 ms at import
        try:
            self._reader = AnyReader([self.path], default_typestore=jazzy_typestore())
            self._reader.open()
        except Exception as exc:    # truncated / corrupt storage files: rosbags errors
            files = ', '.join(str(self.path / Path(f).name)
                              for f in self.metadata['relative_file_paths'])
            raise BagError(f'{files}: truncated or corrupt bag ({type(exc).__name__}: {exc})') \
                from exc
        return self

    def __exit__(self, *exc) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def reader(self):
        """The open ``rosbags.highlevel.AnyReader``."""
        if self._reader is None:
            raise BagError(f'{self.path}: reader is not open (use "with BagReader(...)")')
        return self._reader

    @property
    def custom_data(self) -> dict:
        """The metadata's ``custom_data`` (empty dict when absent)."""
        return dict(self.metadata.get('custom_data') or {})

    @property
    def namespace(self) -> str:
        """The namespace the bag was recorded in ('' for the root, else '/v1')."""
        return self.custom_data.get(NAMESPACE_KEY, '').rstrip('/')

    def bag_names(self, topics) -> set:
        """The names in the bag that ``topics`` may have: an absolute name itself; a
        relative one (``gnss/fix``) resolved in the bag's namespace (``/gnss/fix``,
        ``/v1/gnss/fix``) and as it is (bags written before topic names were absolute)."""
        out = set()
        for t in topics:
            out.add(t)
            if not t.startswith('/'):
                out.add(f'{self.namespace}/{t}')
        return out

    def relative(self, topic: str) -> str:
        """``topic`` of the bag relative to the bag's namespace (``/v1/gnss/fix`` ->
        ``gnss/fix``; an old bag's relative name as it is)."""
        ns = self.namespace + '/'
        return topic[len(ns):] if topic.startswith(ns) else topic.lstrip('/')

    def topics(self) -> dict[str, tuple[str, int]]:
        """{topic: (type, message count)} from the bag."""
        return {t: (i.msgtype, i.msgcount) for t, i in self.reader.topics.items()}

    def raw_messages(self, topics: list[str] | tuple | None = None,
                     start_ns: int | None = None, stop_ns: int | None = None
                     ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, type, t_ns, CDR bytes) in bag-time order, filtered by topic (names as
        :meth:`bag_names` resolves them) and [start_ns, stop_ns); topics as in the bag."""
        wanted = None if topics is None else self.bag_names(topics)
        conns = [x for x in self.reader.connections if wanted is None or x.topic in wanted]
        if not conns:
            return
        try:
            for conn, t, raw in self.reader.messages(connections=conns, start=start_ns,
                                                     stop=stop_ns):
                yield conn.topic, conn.msgtype, t, raw
        except Exception as exc:    # a storage file that ends in the middle of a record
            raise BagError(f'{self.path}: truncated or corrupt storage file while reading '
                           f'({type(exc).__name__}: {exc})') from exc

    def deserialize(self, raw: bytes, msgtype: str, topic: str = '') -> Any:
        """One CDR message as a rosbags message object.

        Trailing bytes after a complete message are accepted (counted in ``padded``): Fast
        DDS / rclpy serialize e.g. a JointState with empty float64 sequences 8 bytes longer
        than its content, which rosbags' strict size check calls a mismatch.
        """
        from rosbags.serde import SerdeError  # lazy: rosbags costs 20-100 ms at import
        ts = self.reader.typestore
        try:
            return ts.deserialize_cdr(raw, msgtype)
        except SerdeError as exc:
            if 'size mismatch' not in str(exc):
                raise
        msgdef = ts.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
        msg, _ = func(memoryview(raw)[4:], 0, msgdef.cls, ts)
        self.padded[topic] += 1
        return msg

    def messages(self, topics: list[str] | tuple | None = None,
                 start_ns: int | None = None, stop_ns: int | None = None
                 ) -> Iterator[tuple[str, int, Any]]:
        """(topic, t_ns, message) deserialized; corrupt messages skipped and counted."""
        for topic, msgtype, t, raw in self.raw_messages(topics, start_ns, stop_ns):
            try:
                msg = self.deserialize(raw, msgtype, topic)
            except Exception as exc:    # any decoding failure of one message
                self.corrupt[topic] += 1
                self.errors.setdefault(topic, f'{type(exc).__name__}: {exc}')
                continue
            yield topic, t, msg
