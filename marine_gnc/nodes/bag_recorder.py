"""``bag_recorder``: record topics into a rosbag2 bag (MCAP or sqlite3) that Jazzy reads.

Subscribes
    Each topic of ``topics`` (relative names resolve in the node's namespace), or with an
    empty list every topic of the node's namespace (``/rosout`` and ``/parameter_events``
    left out), types discovered from the graph and looked for again every
    ``discovery_period`` seconds, so topics that appear later are recorded too. Raw
    subscriptions: the CDR bytes rclpy receives go to the bag unchanged (no deserialize and
    serialize again). The QoS is matched to the publishers: best effort when any
    publisher is best effort (sensor topics), transient local when all are (latched routes),
    reliable otherwise; deep queues (``queue_depth``) so a burst is not lost.
Writes
    ``output`` (bag directory, must not exist) with ``storage`` ``mcap`` (default) or
    ``sqlite3``, split into a new file after ``max_bag_size`` bytes or ``max_bag_duration``
    seconds (0: never). Bag time is the node clock at reception (``use_sim_time`` honoured),
    or the header stamp with ``stamp: header``. ``metadata.yaml`` is written when a file is
    finished and when the node is destroyed: SIGINT or SIGTERM close the bag cleanly.
Crash safety (MCAP)
    The MCAP chunk in progress is closed, written and fsynced at most ``flush_interval``
    seconds of wall time after its first message (checked on every message and by a
    steady-clock timer every ``flush_interval`` / 5, so a quiet topic and a paused
    ``/clock`` are flushed too): a recorder killed with SIGKILL, or a power cut, loses at
    most the last 1.2 ``flush_interval`` of messages (0.6 s by default). ``bag_recover DIR``
    then writes a readable copy, ``DIR_recovered`` (like ``mcap recover``; DIR is only
    read, and keeps the recorder's ``.space_reserve`` file, which can be deleted).
    sqlite3 bags commit only when closed: they have no such bound.
Full disk
    A WARN line (and WARN on ``/diagnostics``) when the free space of the bag's file system
    falls below ``min_free_space`` MiB (checked every second). A write that fails (ENOSPC)
    gives one ERROR line; the bag is then cut back to its last whole chunk and closed with
    its summary and ``metadata.yaml`` (1 MiB of disk is held in reserve for that while
    recording), and the process exits with code 1 (in a ``stack`` the other nodes go on and
    the code is 1 when the stack stops).
Publishes
    ``/diagnostics`` at 1 Hz: topics recorded, messages written, topics that could not be
    recorded (type not installed) with the reason.
"""

from __future__ import annotations

from collections import Counter
import importlib
import os
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from marine_gnc.bags import (NAMESPACE_KEY, STORAGES, BagError, BagWriteError, BagWriter,
                             header_stamp_ns, qos_profile_dict)
from marine_gnc.core.config import ConfigError
from marine_gnc.nodes import common as c
from marine_gnc.core.params import ParamSpec

#: the recorder's parameters (declared in this order; ``--help`` lists them)
SPECS = (
    ParamSpec('topics', [''], 'topics to record; empty: every topic of the namespace',
              read_only=True),
    ParamSpec('output', '', 'bag directory (must not exist); empty: bag_<UTC time>',
              read_only=True),
    ParamSpec('storage', 'mcap', 'storage plugin', choices=STORAGES, read_only=True),
    ParamSpec('max_bag_size', 0, 'split after this many bytes (0: never)', lo=0,
              read_only=True),
    ParamSpec('max_bag_duration', 0.0, 'split after this many seconds (0: never)', lo=0.0,
              read_only=True),
    ParamSpec('stamp', 'receive', 'bag time: receive (node clock) or header (message stamp)',
              choices=('receive', 'header'), read_only=True),
    ParamSpec('queue_depth', 1000, 'subscription queue depth', lo=1, hi=100000,
              read_only=True),
    ParamSpec('discovery_period', 1.0, 'look for new topics this often (s)', lo=0.05,
              hi=3600.0),
    ParamSpec('flush_interval', 0.5, 'MCAP: write out and fsync the chunk in progress at '
              'most this long (s, wall time) after its first message; a SIGKILL loses at '
              'most 1.2 times this', lo=0.05, hi=60.0, read_only=True),
    ParamSpec('min_free_space', 100.0, 'warn when the free space of the bag\'s file system '
              'falls below this (MiB; 0: never)', lo=0.0, hi=1e9),
)

#: Disk space the writer holds in reserve to close the bag on a full disk (bytes).
RESERVE_BYTES = 2 ** 20

#: Graph topics that are never recorded automatically: rclpy's own, and the simulator's
#: lockstep queries and the nodes' answers (marine_gnc.loops.lockstep; in any namespace).
IGNORED = ('/rosout', '/parameter_events')
IGNORED_SUFFIXES = ('/' + c.LOCKSTEP_QUERY, '/' + c.LOCKSTEP_REPORT)


def message_class(msgtype: str):
    """The Python class of an installed ROS type ``pkg/msg/Name`` (ImportError if not)."""
    pkg, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except AttributeError as exc:
        raise ImportError(f'{msgtype} is not installed ({exc})') from exc


def matched_qos(publishers, depth: int) -> tuple[QoSProfile, str, str]:
    """Subscription QoS compatible with every publisher (and the profile names recorded)."""
    best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                      for p in publishers)
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                     reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                                  else ReliabilityPolicy.RELIABLE),
                     durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                 else DurabilityPolicy.VOLATILE))
    return (qos, 'best_effort' if best_effort else 'reliable',
            'transient_local' if latched else 'volatile')


class BagRecorder(c.GncNode):
    """The recorder node; see the module docstring."""

    def __init__(self, on_failed=None, **kwargs):
        """``on_failed``: called once the bag is closed after a failed write (the executable
        passes a stop request; in a ``stack`` the other nodes go on, the recorder idles with
        ERROR on ``/diagnostics`` and the process exits 1 when it stops)."""
        super().__init__('bag_recorder', **kwargs)
        self.on_failed = on_failed
        self.declare_specs(SPECS)
        self.wanted = [self.resolve_topic_name(t) for t in self.p('topics') if t]
        out = self.p('output') or time.strftime('bag_%Y_%m_%d-%H_%M_%S', time.gmtime())
        try:
            self.bag = BagWriter(Path(out), storage=self.p('storage'),
                                 max_bag_size=self.p('max_bag_size'),
                                 max_bag_duration=self.p('max_bag_duration'),
                                 flush_interval=self.p('flush_interval'),
                                 reserve=RESERVE_BYTES).open()
        except BagError as exc:
            raise ConfigError('<parameters>', 'output', str(exc)) from exc
        if self.get_namespace() != '/':     # readers resolve relative names against it
            self.bag.set_custom_data(NAMESPACE_KEY, self.get_namespace().rstrip('/'))
        self.subs: dict = {}
        self.failed: dict[str, str] = {}
        self.lost = Counter()
        self.header_stamp = self.p('stamp') == 'header'
        self.exit_code = 0
        self.low_space = False
        self.free_mib = float('inf')
        self.discover()
        self.timer = self.create_timer(self.p('discovery_period'), self.discover)
        # steady clock: with use_sim_time a node timer stops with /clock, the flush must not
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.flush_timer = self.create_timer(self.p('flush_interval') / 5.0, self._flush_if_due,
                                             clock=steady)
        self.space_timer = self.create_timer(1.0, self.check_space, clock=steady)
        self.check_space()
        self.get_logger().info(f'recording to {out} ({self.p("storage")}): '
                               f'{self.wanted or "every topic of " + self.get_namespace()}')
        self.ready()

    def apply_parameters(self, changes):
        if 'discovery_period' in changes:
            self.timer.cancel()
            self.timer = self.create_timer(self.p('discovery_period'), self.discover)

    def _flush_if_due(self) -> None:
        try:
            self.bag.flush_if_due()
        except BagWriteError as exc:
            self.write_failed(exc)

    def check_space(self) -> None:
        """WARN once when the free space falls below ``min_free_space`` MiB (again after
        it has risen above 1.1 times the bound)."""
        bound = self.p('min_free_space')
        try:
            st = os.statvfs(self.bag.path)
        except OSError:
            return
        self.free_mib = st.f_bavail * st.f_frsize / 2 ** 20
        if bound and self.free_mib < bound and not self.low_space:
            self.low_space = True
            self.get_logger().warning(
                f'{self.free_mib:.1f} MiB free on the file system of {self.bag.path} (below '
                f'min_free_space {bound:g} MiB): the recording stops when the disk is full')
        elif self.low_space and (not bound or self.free_mib > 1.1 * bound):
            self.low_space = False

    def write_failed(self, exc: BagWriteError) -> None:
        """One ERROR line, the bag closed with what is on disk, the process to exit 1."""
        if self.exit_code:
            return
        self.exit_code = 1
        for sub in self.subs.values():
            self.destroy_subscription(sub)
        self.subs = {}
        self.bag.close()
        kept = sum(self.bag.counts.values())
        closed = (f'closed with its metadata: {kept} messages kept' if not self.bag.close_error
                  else f'{kept} messages kept, {self.bag.close_error}')
        self.get_logger().error(f'recording stopped: {exc}; {self.bag.path} {closed}, '
                                f'{self.bag.lost} lost')
        if self.on_failed is not None:
            self.on_failed()

    def _in_scope(self, topic: str) -> bool:
        if self.wanted:
            return topic in self.wanted
        ns = self.get_namespace().rstrip('/') + '/'
        return topic.startswith(ns) and topic not in IGNORED and \
            not topic.endswith(IGNORED_SUFFIXES)

    def discover(self) -> None:
        """Subscribe to every wanted topic now on the graph that is not recorded yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in self.failed or not self._in_scope(topic):
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue        # only subscribers so far: nothing to match the QoS to
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
                qos, rel, dur = matched_qos(pubs, self.p('queue_depth'))
                self.bag.add_topic(topic, msgtype, [qos_profile_dict(rel, dur)])
            except (ImportError, ValueError, BagError) as exc:
                self.failed[topic] = str(exc)
                self.get_logger().error(f'cannot record {topic} ({msgtype}): {exc}')
                continue
            self.subs[topic] = self.create_subscription(cls, topic, self._make_cb(topic, cls), qos,
                                                        raw=True)
            self.get_logger().info(f'recording {topic} ({msgtype}, {rel}, {dur})')

    def _make_cb(self, topic: str, cls):
        bag = self.bag
        clock = self.get_clock()
        # header time only for types whose first field is a std_msgs/Header
        fields = list(cls.get_fields_and_field_types().items())
        stamped = bool(fields) and fields[0] == ('header', 'std_msgs/Header')

        def cb(data: bytes) -> None:
            if self.header_stamp and stamped:
                try:
                    t_ns = header_stamp_ns(data)
                except ValueError:
                    t_ns = clock.now().nanoseconds
            else:
                t_ns = clock.now().nanoseconds
            try:
                bag.write(topic, t_ns, data)
            except BagWriteError as exc:
                self.lost[topic] += 1
                self.write_failed(exc)
            except BagError:
                self.lost[topic] += 1       # bag already closed (shutting down)
        return cb

    @property
    def counts(self) -> Counter:
        """Messages written per topic."""
        return self.bag.counts

    def diagnostic_status(self):
        values = {'topics': len(self.subs), 'messages': sum(self.bag.counts.values()),
                  'files': len(self.bag.splits) + 1, 'flushes': self.bag.flushes}
        values.update({f'failed {t}': r for t, r in self.failed.items()})
        values['free space (MiB)'] = round(self.free_mib, 1)
        if self.exit_code:
            return DiagnosticStatus.ERROR, f'stopped: {self.bag.error}', values
        if self.low_space:
            return DiagnosticStatus.WARN, 'low disk space', values
        if self.failed:
            return DiagnosticStatus.WARN, f'{len(self.failed)} topic(s) not recorded', values
        return DiagnosticStatus.OK, 'recording', values

    def destroy_node(self):
        """Close the bag (writes metadata.yaml) before the node goes."""
        if getattr(self, 'bag', None) is not None and not self.bag.closed:
            for sub in self.subs.values():
                self.destroy_subscription(sub)
            self.subs = {}
            self.bag.close()
            if self.bag.error is not None:      # the last flush at close hit a full disk
                self.exit_code = 1
                self.get_logger().error(f'closing: {self.bag.error}; '
                                        f'{sum(self.bag.counts.values())} messages kept, '
                                        f'{self.bag.lost} lost {self.bag.close_error}'.strip())
            else:
                self.get_logger().info(f'closed {self.bag.path}: '
                                       f'{sum(self.bag.counts.values())} messages')
        return super().destroy_node()


#: the node's parameters for ``--help`` (the same for any ``-p`` value)
parameters = c.fixed_parameters(SPECS)


def main(args=None) -> int:
    """Entry point of ``bag_recorder``."""
    return c.run(lambda: BagRecorder(on_failed=c.STOP.set), args, parameters, __doc__,
                 'bag_recorder')


if __name__ == '__main__':
    raise SystemExit(main())
