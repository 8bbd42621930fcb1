"""``bag_player``: publish a rosbag2 bag (read with rosbags) with its recorded timing.

Publishes
    Every topic of ``bag`` (or those in ``topics``) as recorded (the CDR bytes, no round
    trip), spaced by the recorded bag time divided by ``rate``, starting ``start_offset``
    seconds into the bag, again from the start with ``loop``. Topic names are remapped by
    ROS remapping (``--ros-args -r gnss/fix:=gnss2/fix``, it applies to the publishers) and
    by ``remap`` entries ``from:=to``. Each publisher offers the QoS recorded for its topic
    (best effort and transient local kept). ``/clock`` (rosgraph_msgs/Clock) with the bag
    time before every message with ``publish_clock``.
    A topic whose type is not installed gets an error naming topic and type and is not
    played; the rest plays.
Paced playback (``pace_topic``, ``pace_echo``)
    For replaying inputs into a node under test without losing or reordering anything:
    after each ``pace_topic`` message (e.g. ``imu/data``) the player waits until the node
    publishes ``pace_echo`` (e.g. ``state/odom``) with the same header stamp, when the bag
    has such an echo; messages of one bag time go out ``pace_topic`` first. Timing and
    ``rate`` are then ignored (as fast as the node answers, at most ``pace_timeout`` s per
    message; misses are counted).
Start
    By default playback waits (at most ``wait_for_subscribers`` s, 5 s) until every
    subscriber the player sees on the graph for its topics has matched its publisher, and at
    least one has: a subscriber started before the player gets every message, also on a
    loaded machine where matching takes a second (without a subscriber it plays after the
    bound; 0: play at once). At the end it waits (at most 5 s) until every reliable
    message has been acknowledged before the process exits.
``/diagnostics`` at 1 Hz: messages played, loops, pace misses, topics not played.
The process exits (code 0) at the end of the bag, unless ``loop`` is true or
``exit_when_done`` is false (to keep serving latched topics); with code 1 when playback
stopped on a damaged bag (the error is logged). Without ``bag`` it exits with code 2 and
one line saying so.
"""

from __future__ import annotations

from collections import Counter
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from marine_gnc.bags import BagError, BagReader, header_stamp_ns
from marine_gnc.core.config import ConfigError
from marine_gnc.nodes import common as c
from marine_gnc.nodes.bag_recorder import message_class
from marine_gnc.core.params import ParamSpec

#: the player's parameters (declared in this order; ``--help`` lists them)
SPECS = (
    ParamSpec('bag', '', 'bag directory to play (needed: the process exits 2 without it)',
              read_only=True),
    ParamSpec('rate', 1.0, 'playback speed factor', lo=1e-3, hi=1e4),
    ParamSpec('publish_clock', False, 'publish /clock from the bag time', read_only=True),
    ParamSpec('loop', False, 'start again at the end'),
    ParamSpec('start_offset', 0.0, 'start this many seconds after the first message',
              lo=0.0, read_only=True),
    ParamSpec('topics', [''], 'topics to play (names as in the bag, leading / optional); '
              'empty: all', read_only=True),
    ParamSpec('remap', [''], 'extra remappings from:=to (names as in the bag)',
              read_only=True),
    ParamSpec('pace_topic', '', 'paced playback: input topic after which to wait',
              read_only=True),
    ParamSpec('pace_echo', '', 'paced playback: output topic whose stamp is awaited',
              read_only=True),
    ParamSpec('pace_timeout', 5.0, 'paced playback: longest wait per message (s)', lo=0.001),
    ParamSpec('wait_for_subscribers', 5.0, 'wait up to this long (s) until every subscriber '
              'seen on the graph for the played topics (at least one) has matched its '
              'publisher before playing (0: play at once)', lo=0.0, hi=600.0,
              read_only=True),
    ParamSpec('start_delay', 0.0, 'wait this long (s) after that, so that the subscribers '
              'have matched the publishers too (best-effort messages sent before are lost)',
              lo=0.0, hi=600.0, read_only=True),
    ParamSpec('exit_when_done', True, 'end the process at the end of the bag (never with '
              'loop)', read_only=True),
)


def parse_remaps(entries: list[str]) -> dict[str, str]:
    """{from: to} of ``from:=to`` entries (ValueError naming a malformed one)."""
    out = {}
    for e in entries:
        if not e:
            continue
        src, sep, dst = e.partition(':=')
        if not sep or not src or not dst:
            raise ValueError(f'remap entry {e!r} is not from:=to')
        out[src] = dst
    return out


def _qos_of(conn) -> QoSProfile:
    profiles = getattr(conn.ext, 'offered_qos_profiles', []) or []
    best_effort = any(p.reliability.name == 'BEST_EFFORT' for p in profiles)
    latched = bool(profiles) and all(p.durability.name == 'TRANSIENT_LOCAL' for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                                   else ReliabilityPolicy.RELIABLE),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


#: Longest wait at the end of playback for every reliable message to be acknowledged (s).
ACK_TIMEOUT = 5.0


def subscribers_ready(state: dict) -> bool:
    """Playback may start: {topic: (matched, seen)} has a subscriber seen on the graph and
    every one seen has matched its publisher (matched >= seen on every topic)."""
    return any(seen for _, seen in state.values()) and \
        all(matched >= seen for matched, seen in state.values())


def _norm(topic: str) -> str:
    return topic.lstrip('/')


class BagPlayer(c.GncNode):
    """The player node; see the module docstring."""

    def __init__(self, on_done=None, require_bag: bool = False, **kwargs):
        """``on_done``: called at the end of playback when ``exit_when_done`` and not
        ``loop`` (the executable passes a stop request, an in-process player none);
        ``require_bag``: refuse an empty ``bag`` (the executable) instead of idling."""
        super().__init__('bag_player', **kwargs)
        self.on_done = on_done
        self.declare_specs(SPECS)
        self.pace_topic = self.p('pace_topic')
        if self.pace_topic and not self.p('pace_echo'):
            raise ConfigError('<parameters>', 'pace_echo', 'needed with pace_topic')
        try:
            self.remaps = parse_remaps(self.p('remap'))
        except ValueError as exc:
            raise ConfigError('<parameters>', 'remap', str(exc)) from exc
        self.played: Counter = Counter()
        self.loops = 0
        self.pace_misses = 0
        self.missed: list[int] = []      # stamps whose echo did not come
        self.exit_code = 0
        self.done = threading.Event()
        self.pubs: dict = {}
        self.failed: dict[str, str] = {}
        self.thread = None
        self.reader = None
        if not self.p('bag'):
            if require_bag:
                raise ConfigError('<parameters>', 'bag', 'not set: no bag to play; give its '
                                  'directory, e.g. --ros-args -p bag:=runs/dp_demo/bag')
            self.get_logger().error('no bag to play: set the parameter bag')
            self.ready()
            return
        try:
            self.reader = BagReader(self.p('bag')).__enter__()
        except BagError as exc:
            raise ConfigError('<parameters>', 'bag', str(exc)) from exc
        wanted = {_norm(t) for t in self.p('topics') if t}
        for conn in self.reader.reader.connections:
            if conn.topic in self.pubs or (wanted and _norm(conn.topic) not in wanted):
                continue
            try:
                cls = message_class(conn.msgtype)
            except (ImportError, ValueError) as exc:
                self.failed[conn.topic] = f'type {conn.msgtype} is not installed: {exc}'
                self.get_logger().error(f'cannot play {conn.topic}: {self.failed[conn.topic]}')
                continue
            name = self.remaps.get(conn.topic, self.remaps.get(_norm(conn.topic), conn.topic))
            self.pubs[conn.topic] = self.create_publisher(cls, name, _qos_of(conn))
        self.clock_pub = self.create_publisher(Clock, c.CLOCK, 10) \
            if self.p('publish_clock') else None
        self._echo_seen: set = set()
        self._echo_cv = threading.Condition()
        self.expected: set = set()
        if self.pace_topic:
            echo = self.p('pace_echo')
            cands = [t for t in self.reader.topics() if _norm(t) == _norm(echo)]
            for _, _, _, raw in self.reader.raw_messages(cands):
                self.expected.add(header_stamp_ns(raw))
            if cands:
                cls = message_class(self.reader.topics()[cands[0]][0])
                self.create_subscription(cls, echo, self._on_echo, QoSProfile(depth=1000),
                                         raw=True)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._play_guarded, daemon=True)
        self.thread.start()
        self.ready()

    # ------------------------------------------------------------------ pacing
    def _on_echo(self, data: bytes) -> None:
        with self._echo_cv:
            self._echo_seen.add(header_stamp_ns(data))
            self._echo_cv.notify_all()

    def _await_echo(self, stamp_ns: int) -> None:
        if stamp_ns not in self.expected:
            return
        deadline = time.monotonic() + self.p('pace_timeout')
        with self._echo_cv:
            while stamp_ns not in self._echo_seen and not self._stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    self.pace_misses += 1
                    self.missed.append(stamp_ns)
                    return
                self._echo_cv.wait(min(left, 0.1))
            self._echo_seen.discard(stamp_ns)

    # ------------------------------------------------------------------ playing
    def subscriber_state(self) -> dict:
        """{topic: (subscriptions matched by its publisher, subscriptions on the graph)}."""
        return {t: (p.get_subscription_count(), self.count_subscribers(p.topic_name))
                for t, p in self.pubs.items()}

    def _wait_subscribers(self) -> None:
        bound = self.p('wait_for_subscribers')
        if bound > 0 and self.pubs:
            t0 = time.monotonic()
            while not self._stop.is_set():
                state = self.subscriber_state()
                if subscribers_ready(state):
                    n = sum(m for m, _ in state.values())
                    self.get_logger().info(
                        f'{n} subscriber(s) matched after {time.monotonic() - t0:.2f} s: '
                        f'playing')
                    break
                if time.monotonic() - t0 >= bound:
                    waiting = [t for t, (m, seen) in state.items() if m < seen]
                    self.get_logger().info(
                        f'after wait_for_subscribers {bound:g} s: ' +
                        (f'not matched yet on {", ".join(waiting)}' if waiting
                         else 'no subscriber seen') + '; playing')
                    break
                self._stop.wait(0.02)
        self._stop.wait(self.p('start_delay'))

    def _wait_acked(self) -> None:
        for topic, pub in self.pubs.items():
            if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE and \
                    not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT)):
                self.get_logger().warning(f'{topic}: not every message was acknowledged '
                                          f'within {ACK_TIMEOUT:g} s')

    def _groups(self, start_ns: int):
        """Messages in bag order, grouped by equal bag time (pace topic first in a group)."""
        group: list = []
        for topic, _, t, raw in self.reader.raw_messages(list(self.pubs), start_ns=start_ns):
            if group and t != group[0][1]:
                yield group
                group = []
            group.append((topic, t, raw))
        if group:
            yield group

    def _play_guarded(self) -> None:
        try:
            self._play()
            self._wait_acked()
        except Exception as exc:     # a bag that breaks mid-way: say so, do not hang
            self.exit_code = 1
            self.get_logger().error(f'playback stopped after {sum(self.played.values())} '
                                    f'messages: {exc}')
        finally:
            self.done.set()
            if self.on_done is not None and self.p('exit_when_done') and \
                    not self.p('loop') and not self._stop.is_set():
                self.on_done()

    def _play(self) -> None:
        self._wait_subscribers()
        if not self.pubs:
            self.get_logger().error('nothing to play')
            return
        md = self.reader.metadata
        start_ns = md['starting_time']['nanoseconds_since_epoch'] + \
            int(self.p('start_offset') * 1e9)
        paced = bool(self.pace_topic)
        while not self._stop.is_set():
            t_bag0 = None
            wall0 = time.monotonic()
            for group in self._groups(start_ns):
                t = group[0][1]
                if t_bag0 is None:
                    t_bag0 = t
                if not paced:
                    delay = wall0 + (t - t_bag0) * 1e-9 / self.p('rate') - time.monotonic()
                    if delay > 0 and self._stop.wait(delay):
                        return
                else:
                    group.sort(key=lambda m: _norm(m[0]) != _norm(self.pace_topic))
                if self.clock_pub is not None:
                    self.clock_pub.publish(Clock(clock=c.sec_to_stamp(t * 1e-9)))
                for topic, _, raw in group:
                    if self._stop.is_set():
                        return
                    self.pubs[topic].publish(raw)
                    self.played[topic] += 1
                    if paced and _norm(topic) == _norm(self.pace_topic):
                        self._await_echo(header_stamp_ns(raw))
            if not self.p('loop'):
                break
            self.loops += 1
        self.get_logger().info(f'played {sum(self.played.values())} messages'
                               + (f', {self.pace_misses} pace misses' if paced else ''))

    def diagnostic_status(self):
        if self.reader is None:
            return DiagnosticStatus.ERROR, 'no bag (parameter bag)', {}
        values = {'played': sum(self.played.values()), 'loops': self.loops,
                  'pace_misses': self.pace_misses, 'done': self.done.is_set()}
        values.update({f'not played {t}': r for t, r in self.failed.items()})
        if self.failed:
            return DiagnosticStatus.WARN, f'{len(self.failed)} topic(s) not played', values
        return DiagnosticStatus.OK, 'done' if self.done.is_set() else 'playing', values

    def destroy_node(self):
        """Stop the playback thread and close the bag."""
        if getattr(self, 'thread', None) is not None:
            self._stop.set()
            self.thread.join(timeout=2.0)
        if getattr(self, 'reader', None) is not None:
            self.reader.__exit__(None, None, None)
            self.reader = None
        return super().destroy_node()


#: the node's parameters for ``--help`` (the same for any ``-p`` value)
parameters = c.fixed_parameters(SPECS)


def main(args=None) -> int:
    """Entry point of ``bag_player``."""
    return c.run(lambda: BagPlayer(on_done=c.STOP.set, require_bag=True), args,
                 parameters, __doc__, 'bag_player')


if __name__ == '__main__':
    raise SystemExit(main())
