"""``GncNode``: the base class of every marine_gnc node.

Declared parameters with descriptions, ranges and validation (:meth:`GncNode.declare`),
bounded and tracked subscriptions (:mod:`marine_gnc.nodes.bounds`), publishers that note the
stamp they sent (:mod:`marine_gnc.nodes.messages`), the stamp rules and the time line of the
node's clock, refusal logging with counters, ``/diagnostics`` at 1 Hz and the answers to the
simulator's lockstep queries. The process around a node (signals, executor, ``--help``) is
:mod:`marine_gnc.nodes.process`.
"""

from __future__ import annotations

from collections import Counter
import math
import re
import sys
import time
from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import UInt64

from marine_gnc.bags import header_stamp_ns
from marine_gnc.core.config import ConfigError
from marine_gnc.core.frames import finite, stamp_to_sec
from marine_gnc.loops.base import (CLOCK_MISMATCH, ClockCheck, FUTURE_STAMP_TOLERANCE,
                                   MAX_INPUT_RATE, rate_reason, Refused, StampGuard)
from marine_gnc.loops.datum import DATUM_SPECS, datum_followers, resolve_datum
from marine_gnc.loops.lockstep import encode as encode_report, NONE as NO_STAMP, Report
from marine_gnc.nodes.bounds import bound_check, byte_bound, type_name
from marine_gnc.nodes.messages import KeepingPublisher, NotingPublisher, stamp_reader
from marine_gnc.nodes.qos import (CHEAP_DROP_TOPICS, CLOCK, DIAGNOSTICS, DROP_LOG_EVERY,
                                  FUTURE_EXEMPT, LOCKSTEP_QUERY, LOCKSTEP_QUERY_QOS,
                                  LOCKSTEP_REPORT, LOCKSTEP_REPORT_QOS, SIDE_INPUT_BUDGET,
                                  SIDE_TOPICS)
from marine_gnc.core.params import ParamSpec

Validator = Callable[[Any], 'str | None']
#: why a held side message was dropped (:meth:`GncNode._hold`)
SUPERSEDED = (f'superseded: more than {SIDE_INPUT_BUDGET} side messages between two path '
              'messages')
#: The node being built last (its fully qualified name): a refused start-up parameter names
#: the file that gave it (:func:`marine_gnc.nodes.process.with_source`).
BUILDING = ['']


def loop_views(*names: str):
    """Class decorator: read-only properties ``node.<name>`` -> ``node.loop.<name>`` (the
    loop's state, for tests and tools that inspect a running node)."""
    def decorate(cls):
        for name in names:
            setattr(cls, name, property(lambda self, n=name: getattr(self.loop, n),
                                        doc=f'``loop.{name}`` (read-only)'))
        return cls
    return decorate


def _kind(default: Any) -> str:
    if isinstance(default, bool):
        return 'a bool (true/false)'
    if isinstance(default, int):
        return 'an integer'
    if isinstance(default, float):
        return 'a float'
    if isinstance(default, str):
        return 'a string'
    if isinstance(default, (list, tuple)):
        inner = _kind(default[0]).split(' ', 1)[-1] if default else 'value'
        return f'a list of {inner.split(" (")[0]}s'
    return 'any value'


def allowed_text(default: Any, lo: float | None = None, hi: float | None = None,
                 choices: tuple | list | None = None) -> str:
    """What a parameter accepts, for a one-line refusal: the choices, the range or the
    type."""
    if choices:
        return f'one of {list(choices)}'
    if lo is not None or hi is not None:
        return (f'{_kind(default)} in [{"-inf" if lo is None else lo}, '
                f'{"inf" if hi is None else hi}]')
    return _kind(default)


def refusal_text(value: Any, exc: Exception, allowed: str, name: str = '') -> str:
    """One line for a start-up value rclpy refused: the value, why (rclpy's reason without
    its boilerplate) and what is allowed."""
    text = ' '.join(str(exc).split())
    why = text.split('Reason: ', 1)[-1] if 'Reason: ' in text else text
    if name:
        why = why.removesuffix(f': {name}').removeprefix(f'{name}: ')
    typed = re.search(r"of type '(\w+)', expecting type '(\w+)'", why)
    if typed:
        why = f'of type {typed.group(1)}, expecting {typed.group(2)}'
    elif 'must be one of' in why:
        why = 'not one of the allowed values'
    elif 'out of range' in why:
        why = 'out of range'
    shown = repr(value) if value is not None else 'the value given'
    return f'{shown} refused ({why}); allowed: {allowed}'


def _shell_specs() -> tuple:
    return (
        ParamSpec('future_stamp_tolerance', FUTURE_STAMP_TOLERANCE,
                  'a stamped input (sensor, estimate, tau, command) more than this far ahead '
                  "of the node's clock is refused as a future stamp (s)", 's', lo=0.0,
                  hi=1e6),
        ParamSpec('clock_mismatch_lag', CLOCK_MISMATCH,
                  "an input stamped more than this far behind the node's clock: ERROR "
                  "'clock mismatch' on /diagnostics (sim time against wall time; s, 0: not "
                  'checked)', 's', lo=0.0, hi=1e12),
        ParamSpec('max_input_rate', MAX_INPUT_RATE,
                  'a sensor input (gnss/fix, imu/data) stamped closer than 1 / this after the '
                  'last one taken is dropped unread, counted (Hz, 0: no bound)', 'Hz', lo=0.0,
                  hi=1e6))


#: the parameters every GncNode declares (listed in every node's ``--help``)
SHELL_SPECS = _shell_specs()


class GncNode(Node):
    """Base class of every marine_gnc node.

    Gives declared parameters with descriptions, ranges and validation (an invalid value
    is refused with a reason, on ``ros2 param set`` too), throttled refusal logging with
    counters, out-of-order stamp checks and ``/diagnostics`` at 1 Hz on the node's clock.

    Subclasses override :meth:`validate_parameters` (may refuse a change, e.g. a design that
    fails) and :meth:`apply_parameters` (act on an accepted change), and
    :meth:`diagnostic_status`.

    Every subscription is bounded (:meth:`create_subscription`): an input larger than
    :data:`MAX_MESSAGE_BYTES` (per type :data:`MESSAGE_BYTES`) is refused before it is
    deserialized, one with a sequence or string longer than its bound
    (:data:`SEQUENCE_BOUNDS`, :data:`MAX_SEQUENCE`, :data:`MAX_STRING`) before its callback
    runs: counted under ``refused <topic>`` with the reason logged, and the node goes on.
    Every node answers the simulator's lockstep queries (:data:`LOCKSTEP_QUERY`) with the
    stamps of the newest messages it received and sent (:mod:`marine_gnc.loops.lockstep`).
    """

    #: answer the simulator's lockstep queries (the simulator itself does not)
    LOCKSTEP_REPORTS = True
    #: stamped publishers keep their newest message (``pub.newest``; the simulator's)
    KEEP_NEWEST = False

    def __init__(self, node_name: str, **kwargs: Any):
        # before Node.__init__: it creates a publisher (parameter events) and, with sim
        # time, the /clock subscription through the overrides below
        self._recv: dict[str, int] = {}     # stamped topic -> newest stamp received (ns)
        self._sent: dict[str, int] = {}     # stamped topic -> newest stamp sent (ns)
        self._stamped_subs: list = []
        self._stamped_pubs: list = []
        self._clock_topics: list[str] = []  # the time source's /clock subscription (sim time)
        self.refused: Counter = Counter()   # topic -> inputs refused (also /clock's)
        # side inputs (SIDE_TOPICS): the budget left until the next path message, whether
        # the node has a path input at all, the messages held past the budget
        self._side_budget = SIDE_INPUT_BUDGET
        self._has_path = False
        self._held_side: dict[str, tuple[bytes, Callable[[bytes], None]]] = {}
        self.held: Counter = Counter()      # topic -> side messages held past the budget
        self._clock_memo: list | None = None    # [reading or None] inside a message callback
        super().__init__(node_name, **kwargs)
        BUILDING[0] = self.get_fully_qualified_name()  # a refusal below names its file
        self._validators: dict[str, Validator] = {}
        #: list parameters by name: their declared type (an empty list of any type is taken)
        self._list_types: dict[str, Parameter.Type] = {}
        self._datum = False
        self._ready = False
        # every stamped input against the node's clock (future stamps, clock mismatch)
        self._clock_check = ClockCheck(self.declare_spec(SHELL_SPECS[0]))
        self._clock_check.lag_bound = self.declare_spec(SHELL_SPECS[1])
        self._max_rate = [self.declare_spec(SHELL_SPECS[2])]   # read by the sensor inputs
        self._stamps = self._guard()    # the loops' stamp rule, for inputs the shell checks
        self._refusal_note: dict[str, str] = {}     # topic -> the latest refusal reason
        self._dropped: Counter = Counter()  # topic -> dropped before deserialization
        self._previous_cells: list[list] = []   # the last bytes of each cheap-drop input
        self._refused_reported: Counter = Counter()  # refusals up to the last diagnostics
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        # A backwards jump of the clock (a restarted simulator, a looping bag): the loop's
        # time line restarts (Loop.time_jump) instead of refusing every newer-but-smaller stamp.
        self._time_jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=False),
            post_callback=self._on_time_jump)
        self.time_jumps = 0
        self._last_jump = -math.inf         # wall time of the last backwards jump
        self._shared_clock_told = False     # the WARN of two publishers on the clock
        if self.LOCKSTEP_REPORTS:
            self._report_pub = self.create_publisher(DiagnosticStatus, LOCKSTEP_REPORT,
                                                     LOCKSTEP_REPORT_QOS)
            self.create_subscription(UInt64, LOCKSTEP_QUERY, self._on_lockstep_query,
                                     LOCKSTEP_QUERY_QOS)

    # ----- bounded, tracked inputs and outputs
    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """As rclpy's; a publisher of a stamped type also keeps the stamp of the newest
        message it sent (the lockstep progress report)."""
        read = stamp_reader(msg_type) if topic != DIAGNOSTICS else None
        if read is None or kwargs.get('publisher_class', Publisher) is not Publisher:
            return super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        kwargs['publisher_class'] = KeepingPublisher if self.KEEP_NEWEST else NotingPublisher
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        self._sent.setdefault(pub.topic_name, NO_STAMP)
        pub._gnc_note = (self._sent, pub.topic_name, read)
        self._stamped_pubs.append(pub)
        return pub

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, raw=False,
                            **kwargs):
        """As rclpy's, bounded (see the class docstring) and tracked (the stamp of the
        newest message received goes into the lockstep report).

        The subscription takes the serialized message and deserializes it only below the
        byte bound (a 10 MB message costs a length check, not seconds of Python objects);
        ``raw=True`` (the recorder) hands the bytes on unbounded. ``sub.typed_callback``
        takes a message object (the intra-process delivery of ``stack``).
        """
        read = stamp_reader(msg_type)
        recv = self._recv
        cell = ['']            # the resolved topic name, known once the subscription is
        if raw:
            return self._raw_subscription(msg_type, topic, callback, qos_profile, read, recv,
                                          cell, kwargs)
        gate = None if (read is None or topic in FUTURE_EXEMPT) else self._future_gate
        on_msg = self._typed_receiver(topic, callback, bound_check(msg_type), read, gate,
                                      recv, cell)
        on_bytes = self._byte_receiver(msg_type, topic, on_msg, read, recv, cell)
        sub = super().create_subscription(msg_type, topic, on_bytes, qos_profile, raw=True,
                                          **kwargs)
        sub.typed_callback = on_msg
        return self._track(sub, cell) if read is not None else sub

    def _raw_subscription(self, msg_type, topic: str, callback, qos_profile, read, recv: dict,
                          cell: list, kwargs: dict):
        """The subscription of :meth:`create_subscription` with ``raw=True``: the bytes
        handed on unbounded, the stamp of a stamped type read from them for the report.

        Parameters
        ----------
        msg_type, topic, callback, qos_profile
            As :meth:`create_subscription` got them.
        read : callable or None
            The type's stamp reader (:func:`stamp_reader`); None for a type without one.
        recv : dict
            The newest stamp received per topic (``self._recv``).
        cell : list
            One item, the resolved topic name once the subscription exists.
        kwargs : dict
            The other keyword arguments of rclpy's ``create_subscription``.

        Returns
        -------
        rclpy.subscription.Subscription
            Tracked (:meth:`_track`) when the type is stamped.
        """
        if read is None:
            return super().create_subscription(msg_type, topic, callback, qos_profile,
                                               raw=True, **kwargs)

        def on_raw(data: bytes) -> None:
            recv[cell[0]] = header_stamp_ns(data)
            callback(data)
        sub = super().create_subscription(msg_type, topic, on_raw, qos_profile, raw=True,
                                          **kwargs)
        return self._track(sub, cell)

    def _typed_receiver(self, topic: str, callback, bounded, read, gate, recv: dict,
                        cell: list) -> Callable[[Any], None]:
        """The callback of a deserialized input: its stamp checked against the node's clock
        (``gate``) and noted, its sequences and strings checked (``bounded``), then the
        node's ``callback``; a refusal is counted and logged (:meth:`refuse`).

        Parameters
        ----------
        topic : str
            The topic as subscribed.
        callback : callable
            The node's callback, called with the message.
        bounded : callable or None
            :func:`bound_check` of the type (msg -> reason or None); None: nothing to check.
        read : callable or None
            The type's stamp reader; None for a type without a stamp.
        gate : callable or None
            (topic, stamp ns) -> reason to refuse a future stamp, or None; None: no check.
        recv, cell
            As for :meth:`_raw_subscription`.

        Returns
        -------
        callable
            msg -> None (``sub.typed_callback``, and what the byte callback calls).
        """
        refuse = self.refuse    # an input over its bound: counted and logged as any refusal

        def checked(msg) -> None:
            reason = bounded(msg)
            if reason:
                return refuse(topic, reason)
            callback(msg)
        deliver = callback if bounded is None else checked
        if read is None:
            return deliver
        if gate is None:        # FUTURE_EXEMPT: /clock (it sets the clock) and commands
            def on_msg(msg) -> None:
                recv[cell[0]] = read(msg)
                deliver(msg)
            return on_msg

        def gated(msg) -> None:
            t_ns = read(msg)
            reason = gate(topic, t_ns)
            if reason:
                return refuse(topic, reason)
            recv[cell[0]] = t_ns
            deliver(msg)

        def on_stamped(msg) -> None:
            # one clock reading for the message and its checks (see now_sec)
            outer, self._clock_memo = self._clock_memo, [None]
            try:
                gated(msg)
            finally:
                self._clock_memo = outer
        return on_stamped

    def _byte_receiver(self, msg_type, topic: str, on_msg: Callable[[Any], None], read,
                       recv: dict, cell: list) -> Callable[[bytes], None]:
        """The callback of the serialized input: refused above the byte bound; on a cheap-drop
        topic (:data:`CHEAP_DROP_TOPICS`) a repeat, a zero stamp or one above the rate
        dropped unread; a side input (:data:`SIDE_TOPICS`) past its budget held for the next
        path message (:meth:`_hold`); otherwise deserialized and handed to ``on_msg``.

        Parameters
        ----------
        msg_type : type
            The message type.
        topic : str
            The topic as subscribed.
        on_msg : callable
            The callback of the deserialized message (:meth:`_typed_receiver`).
        read : callable or None
            The type's stamp reader; None for a type without a stamp.
        recv, cell
            As for :meth:`_raw_subscription`.

        Returns
        -------
        callable
            bytes -> None, the callback of the raw rclpy subscription.
        """
        limit = byte_bound(msg_type)
        refuse = self.refuse    # an input over its bound: counted and logged as any refusal
        cheap = read is not None and topic in CHEAP_DROP_TOPICS
        previous = [b'', 0]     # the last bytes taken, their stamp (ns)
        # (/clock is subscribed by rclpy's time source inside Node.__init__, before the
        # shell's parameters exist; it is not a sensor input)
        max_rate = self._max_rate if cheap else None
        if cheap:
            self._previous_cells.append(previous)
        drop = self._drop
        side = topic in SIDE_TOPICS
        path = read is not None and not side and topic != CLOCK
        self._has_path = self._has_path or path
        held = self._held_side

        def note(data: bytes) -> None:
            """Count a message taken unread in the lockstep report."""
            if read is not None and len(data) >= 12:
                recv[cell[0]] = header_stamp_ns(data)

        def take(data: bytes) -> None:      # a held message, served later
            on_msg(deserialize_message(data, msg_type))

        def on_bytes(data: bytes) -> None:
            if len(data) > limit:
                note(data)
                return refuse(topic, f'{len(data)} bytes, above the bound {limit} bytes of '
                              f'{type_name(msg_type)}')
            if cheap:
                if data == previous[0]:
                    return drop(topic, 'a repeat of the previous message')
                t_ns = header_stamp_ns(data) if len(data) >= 12 else 0
                if t_ns == 0:
                    return drop(topic, 'zero stamp')
                reason = rate_reason(t_ns, previous[1], max_rate[0])
                if reason:
                    return drop(topic, reason)
                previous[0], previous[1] = data, t_ns
            if path:                # taken: what is held goes first, the budget is renewed
                if held:
                    self._serve_held()
                self._side_budget = SIDE_INPUT_BUDGET
            elif side:
                if self._side_budget <= 0 and self._has_path:
                    note(data)
                    return self._hold(topic, data, take)
                self._side_budget -= 1
            on_msg(deserialize_message(data, msg_type))     # as take(): one call fewer
        return on_bytes

    def _hold(self, topic: str, data: bytes, take: Callable[[bytes], None]) -> None:
        """Hold a side message past the budget (:data:`SIDE_TOPICS`) for the next path
        message; a newer one on the same topic replaces it (dropped, counted)."""
        held = self._held_side
        if topic in held:
            del held[topic]         # re-inserted below: the arrival order of what is held
            self._drop(topic, SUPERSEDED)
        held[topic] = (data, take)
        self.held[topic] += 1

    def _serve_held(self) -> None:
        """Serve the held side messages (arrival order), before the path message that
        follows them."""
        held = self._held_side
        while held:
            topic = next(iter(held))
            data, serve = held.pop(topic)
            serve(data)

    def _drop(self, topic: str, reason: str) -> None:
        """A message dropped before deserialization: counted as a refusal, logged at the
        first and every :data:`DROP_LOG_EVERY` th (events, not a wall-clock window)."""
        self.refused[topic] += 1
        self._dropped[topic] += 1
        self._refusal_note[topic] = reason
        n = self._dropped[topic]
        if n == 1 or n % DROP_LOG_EVERY == 0:
            self.get_logger().warning(f'dropped message on {topic}: {reason} ({n} dropped)')

    def stamp_clock(self) -> float:
        """The clock the stamps of inputs are checked against (s): the node's clock; the
        simulator's is its simulated time."""
        return self.now_sec()

    def _guard(self) -> StampGuard:
        """A StampGuard on this node's clock (future stamps, capped reference)."""
        return StampGuard(self.stamp_clock, self._clock_check.tolerance)

    def _future_gate(self, topic: str, t_ns: int) -> str | None:
        """Reason to refuse a stamp (ns) ahead of the node's clock, else None."""
        return self._clock_check.check(topic, t_ns * 1e-9, self.stamp_clock())

    def _wire_guards(self) -> None:
        """Put the node's clock and tolerance into the loop's stamp guards."""
        loop = getattr(self, 'loop', None)
        guards = [self._stamps] + ([v for v in vars(loop).values()
                                    if isinstance(v, StampGuard)] if loop is not None else [])
        for g in guards:
            g.clock = self.stamp_clock
            g.tolerance = self._clock_check.tolerance

    def _track(self, sub, cell: list):
        """Register a stamped subscription in the lockstep report."""
        cell[0] = sub.topic_name
        self._recv.setdefault(sub.topic_name, NO_STAMP)
        self._stamped_subs.append(sub)
        if sub.msg_type is Clock:
            self._clock_topics.append(sub.topic_name)
        return sub

    def _on_lockstep_query(self, msg: UInt64) -> None:
        """Answer a lockstep wave: the newest stamps received and sent, and the publishers
        each stamped subscription has matched."""
        matched: dict[str, int] = {}
        for sub in self._stamped_subs:
            t = sub.topic_name
            matched[t] = max(matched.get(t, 0), sub.get_publisher_count())
        readers: dict[str, int] = {}
        for pub in self._stamped_pubs:
            t = pub.topic_name
            readers[t] = max(readers.get(t, 0), pub.get_subscription_count())
        rep = Report(self.get_fully_qualified_name(), int(msg.data), dict(self._recv),
                     dict(self._sent), matched, readers)
        st = DiagnosticStatus(name=rep.node, hardware_id=str(rep.wave))
        st.values = [KeyValue(key=k, value=v) for k, v in encode_report(rep)]
        self._report_pub.publish(st)

    # ----- the time line
    def _restart_time_line(self, jumped: bool) -> str:
        """Forget every stamp seen (the shell's and the loop's): after a backwards clock jump
        (``Loop.time_jump``: also the loop's own restart) or a ``~/reset``
        (``Loop.clear_time``, after the node's own reset)."""
        now = self.now_sec()
        self._stamps = self._guard()
        self._clock_check.clear()
        for cell in self._previous_cells:   # a repeat of a message of the old time line
            cell[0], cell[1] = b'', 0
        # the lockstep progress report's stamps, in place: the subscriptions' and the
        # publishers' closures hold these dicts
        for stamps in (self._recv, self._sent):
            stamps.update(dict.fromkeys(stamps, NO_STAMP))
        # except the /clock message that moved the clock (a jump runs inside its callback):
        # it is the newest received, the first of the new time line, and the simulator's
        # lockstep waits until every node has it
        for topic in self._clock_topics:
            self._recv[topic] = self.get_clock().now().nanoseconds
        loop = getattr(self, 'loop', None)
        reply = ''
        if jumped and hasattr(loop, 'time_jump'):
            reply = loop.time_jump(now) or ''
        elif hasattr(loop, 'clear_time'):
            loop.clear_time(now)
        if isinstance(getattr(loop, 'log', None), list):
            self.drain(loop)
        return reply

    #: wall seconds within which a second backwards jump of the clock, with several
    #: publishers on the clock topic, means they share it (not a restarted simulator)
    SHARED_CLOCK_WINDOW = 2.0

    def _clock_publishers(self) -> list[str]:
        """The nodes publishing on this node's clock topic (fully qualified names)."""
        return sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                       for topic in self._clock_topics
                       for i in self.get_publishers_info_by_topic(topic)})

    def _on_time_jump(self, jump) -> None:
        back = -jump.delta.nanoseconds * 1e-9
        self.time_jumps += 1
        now = time.monotonic()
        last, self._last_jump = self._last_jump, now
        if now - last < self.SHARED_CLOCK_WINDOW:
            sources = self._clock_publishers()
            if len(sources) > 1:
                # two simulators on one clock: it goes back every period; restarting the
                # time line each time would refuse nothing and log thousands of lines
                if not self._shared_clock_told:
                    self._shared_clock_told = True
                    topic = self._clock_topics[0] if self._clock_topics else CLOCK
                    self.log('warn', f'{topic} has {len(sources)} publishers '
                             f'({", ".join(sources)}): the clock jumps back and forth '
                             'between them; the time line is kept (older stamps are '
                             'refused). Give each vessel its own clock: -r '
                             '/clock:=/<namespace>/clock on each of its nodes')
                return
        reply = self._restart_time_line(jumped=True)
        self.log('warn', f'clock jumped back by {back:.3f} s to {self.now_sec():.3f} s: time '
                 f'line restarted{": " + reply if reply else ""}')

    def create_service(self, srv_type, srv_name, callback, **kwargs):
        """As rclpy's; ``~/reset`` also clears the stamp history after the node's reset."""
        if srv_name == '~/reset':
            inner = callback

            def callback(request, response):
                response = inner(request, response)
                self._restart_time_line(jumped=False)
                return response
        return super().create_service(srv_type, srv_name, callback, **kwargs)

    def declare(self, name: str, default: Any, description: str, *,
                lo: float | None = None, hi: float | None = None,
                choices: tuple | list | None = None, validator: Validator | None = None,
                read_only: bool = False) -> Any:
        """Declare a parameter with a descriptor and a validator; return its value.

        ``lo``/``hi`` become the descriptor's range (``ros2 param describe`` shows it) and
        are checked by rclpy; ``choices`` and ``validator`` are checked here.
        """
        desc = ParameterDescriptor(description=description, read_only=read_only)
        if choices:
            desc.additional_constraints = f'one of: {", ".join(map(str, choices))}'
        if lo is not None or hi is not None:
            lo_v = -sys.float_info.max if lo is None else lo
            hi_v = sys.float_info.max if hi is None else hi
            if isinstance(default, bool):
                pass
            elif isinstance(default, int):
                desc.integer_range = [IntegerRange(from_value=int(max(lo_v, -2**62)),
                                                   to_value=int(min(hi_v, 2**62)), step=1)]
            elif isinstance(default, float):
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(lo_v), to_value=float(hi_v), step=0.0)]

        def check(value: Any) -> str | None:
            if choices is not None and value not in choices:
                return f'must be one of {list(choices)}, got {value!r}'
            if isinstance(value, float) and not math.isfinite(value):
                return f'must be finite, got {value}'
            if isinstance(value, (list, tuple)) and value and \
                    isinstance(value[0], float) and not finite(value):
                return 'must be finite'
            if validator is not None:
                return validator(value)
            return None

        self._validators[name] = check
        allowed = allowed_text(default, lo, hi, choices)
        try:
            value = self.declare_parameter(name, default, desc).value
        except ParameterException as exc:
            given = self._parameter_overrides.get(name)
            raise ConfigError('<parameters>', name, refusal_text(
                given.value if given is not None else None, exc, allowed, name)) from exc
        if isinstance(default, list):
            self._list_types[name] = Parameter(name, value=default).type_
            if value is None:
                # ``-p name:=[]`` and ``name: []`` in a params file come without a type: the
                # empty list of the declared type
                self.set_parameters([Parameter(name, self._list_types[name], [])])
                value = []
        reason = check(value)
        if reason:
            raise ConfigError('<parameters>', name,
                              f'{value!r} refused ({reason}); allowed: {allowed}')
        return value

    def declare_spec(self, spec) -> Any:
        """Declare a :class:`marine_gnc.core.params.ParamSpec` (descriptor, range, validation as
        :meth:`declare`); return its value."""
        return self.declare(spec.name, spec.default, spec.description, lo=spec.lo,
                            hi=spec.hi, choices=spec.choices, validator=spec.validator,
                            read_only=spec.read_only)

    def declare_specs(self, specs) -> dict:
        """Declare every spec of ``specs``; {name: value}."""
        return {s.name: self.declare_spec(s) for s in specs}

    def values(self, names) -> dict:
        """{name: current value} of declared parameters."""
        return {n: self.p(n) for n in names}

    def p(self, name: str) -> Any:
        """Current value of a declared parameter."""
        return self.get_parameter(name).value

    def ready(self) -> None:
        """Call at the end of the subclass constructor: live changes are then validated;
        the loop's stamp guards get the node's clock (:meth:`stamp_clock`)."""
        self._wire_guards()
        self._ready = True

    def validate_parameters(self, changes: dict[str, Any]) -> str | None:
        """Hook: refuse a set of changes by returning a reason (subclasses)."""
        return None

    def apply_parameters(self, changes: dict[str, Any]) -> None:
        """Hook: act on an accepted set of changes (subclasses)."""

    def _pre_set_parameters(self, params: list) -> list:
        """Before rclpy checks types: an empty list (``ros2 param set NODE NAME "[]"`` sends
        an empty *bool* array) becomes the empty list of the parameter's declared type; a
        change of the datum in one unit also sets the other (``datum_followers``)."""
        out = []
        for prm in params:
            t = self._list_types.get(prm.name)
            v = prm.value
            if t is not None and (prm.type_ == Parameter.Type.NOT_SET or (
                    v is not None and not isinstance(v, (str, bytes)) and
                    hasattr(v, '__len__') and len(v) == 0)):
                prm = Parameter(prm.name, t, [])
            out.append(prm)
        if self._datum:
            given = {p.name: p.value for p in out if p.name.startswith('datum_')}
            if given:
                out += [Parameter(k, value=float(v))
                        for k, v in datum_followers(given).items() if k not in given]
        return out

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for prm in params:
            if prm.name == 'use_sim_time' and self._ready and \
                    prm.value != self.get_parameter('use_sim_time').value:
                # the loop's time line, its stamps and watchdogs are on the clock it started
                # with: switching sim/wall time under a running loop makes every input wrong
                return SetParametersResult(successful=False, reason=(
                    'use_sim_time is read-only after start (the loop runs on its clock): '
                    'restart the node with the other value'))
            check = self._validators.get(prm.name)
            if check is not None:
                reason = check(prm.value)
                if reason:
                    return SetParametersResult(successful=False, reason=f'{prm.name}: {reason}')
            changes[prm.name] = prm.value
        if self._ready:
            try:
                reason = self.validate_parameters(changes)
            except (ValueError, ConfigError, np.linalg.LinAlgError) as exc:
                reason = str(exc)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params) -> None:
        for prm in params:
            if prm.name == 'future_stamp_tolerance' and hasattr(self, '_clock_check'):
                self._clock_check.tolerance = float(prm.value)
                self._wire_guards()
            elif prm.name == 'clock_mismatch_lag' and hasattr(self, '_clock_check'):
                self._clock_check.lag_bound = float(prm.value)
            elif prm.name == 'max_input_rate' and hasattr(self, '_max_rate'):
                self._max_rate[0] = float(prm.value)
        if self._ready:
            self.apply_parameters({prm.name: prm.value for prm in params})

    # ----- input checks
    def refuse(self, topic: str, reason: str) -> None:
        """Count and log (throttled) a refused message; the node keeps its last good state."""
        self.refused[topic] += 1
        self._refusal_note[topic] = reason
        self.get_logger().warning(f'refused message on {topic}: {reason}',
                                  throttle_duration_sec=5.0)

    def refused_input(self, exc: Refused) -> None:
        """Log (throttled) an input a loop refused; the loop has counted it."""
        self._refusal_note[exc.topic] = exc.reason
        self.get_logger().warning(f'refused message on {exc.topic}: {exc.reason}',
                                  throttle_duration_sec=5.0)

    def log(self, level: str, text: str, throttle: float = 0.0) -> None:
        """Log one line a loop returned, at its level (``debug``, ``info``, ``warn`` or
        ``warning``, ``error``; ``refused``: a refusal, throttled as :meth:`refuse`);
        ``throttle`` > 0 throttles a warning or an error (10 s); ``note``: an info line an
        input can repeat at its rate (a setpoint), throttled (5 s).

        One call site per severity: rclpy refuses a call site whose severity changes.
        """
        lg = self.get_logger()
        if level == 'refused':
            lg.warning(text, throttle_duration_sec=5.0)
        elif level == 'error':
            if throttle > 0.0:
                lg.error(text, throttle_duration_sec=10.0)
            else:
                lg.error(text)
        elif level in ('warn', 'warning'):
            if throttle > 0.0:
                lg.warning(text, throttle_duration_sec=10.0)
            else:
                lg.warning(text)
        elif level == 'debug':
            lg.debug(text)
        elif level == 'note':       # an info line an input may repeat at its rate
            lg.info(text, throttle_duration_sec=5.0)
        else:
            lg.info(text)

    def drain(self, loop) -> None:
        """Log and clear the lines a loop queued in ``loop.log`` ((level, text) pairs)."""
        while loop.log:
            self.log(*loop.log.pop(0))

    def declare_datum(self) -> None:
        """``datum_lat_deg``/``datum_lon_deg``: the origin of ``map_ned`` in degrees, as
        NavSatFix gives positions (simulator and observers must share it); ``datum_lat``/
        ``datum_lon`` are their deprecated radian copies: set either, the other follows
        (:func:`marine_gnc.loops.datum.resolve_datum`)."""
        given = self.declare_specs(DATUM_SPECS)
        try:
            fixed = resolve_datum(given)
        except ValueError as exc:
            raise ConfigError('<parameters>', 'datum_lat_deg', str(exc)) from exc
        changed = [Parameter(k, value=v) for k, v in fixed.items() if v != given[k]]
        if changed:
            self.get_logger().warning('datum_lat/datum_lon (rad) are deprecated: use '
                                      'datum_lat_deg/datum_lon_deg (deg)')
            self.set_parameters(changed)
        self._datum = True

    def merged(self, keys, changes: dict) -> dict:
        """Current values of ``keys`` with the pending ``changes`` applied (for validating a
        design that several parameters make up)."""
        out = {k: self.p(k) for k in keys}
        out.update({k: changes[k] for k in keys if k in changes})
        return out

    def check_stamp(self, topic: str, stamp: Time, allow_equal: bool = False) -> str | None:
        """Reason to refuse a stamp that is zero or not newer than the last accepted one."""
        return self._stamps.check(topic, stamp_to_sec(stamp), allow_equal)

    def admit(self, topic: str, msg: Any, convert: Callable[[Any], Any],
              allow_equal: bool = False) -> Any:
        """Convert a stamped input and check its stamp; refuse it (counted) on failure.

        Returns ``convert(msg)``, or None when the message was refused (``convert`` raises
        ValueError for bad content and must not itself return None).
        """
        try:
            value = convert(msg)
        except ValueError as exc:
            self.refuse(topic, str(exc))
            return None
        reason = self.check_stamp(topic, msg.header.stamp, allow_equal)
        if reason:
            self.refuse(topic, reason)
            return None
        self.accept_stamp(topic, msg.header.stamp)
        return value

    def accept_stamp(self, topic: str, stamp: Time) -> None:
        """Record the stamp of an accepted message."""
        self._stamps.accept(topic, stamp_to_sec(stamp))

    def now_sec(self) -> float:
        """Node clock in seconds (sim time when use_sim_time is true).

        Inside the callback of a stamped input (not /clock), the reading of its first
        call: the time the message is handled at, for all its checks and its step alike
        (rclpy's ``Clock.now`` builds a ``Time``, and one message read the clock up to five
        times: 5 % of ``make demo``). One memo per node: the package's executors run a
        node's callbacks one at a time (not a ``MultiThreadedExecutor``).
        """
        memo = self._clock_memo
        if memo is None:
            return self.get_clock().now().nanoseconds * 1e-9
        if memo[0] is None:
            memo[0] = self.get_clock().now().nanoseconds * 1e-9
        return memo[0]

    # ----- diagnostics
    def diagnostic_status(self) -> tuple[int, str, dict[str, Any]]:
        """Hook: (level, message, values) for ``/diagnostics``: the loop's ``Status`` for a
        shell with a ``loop`` (subclasses extend), else OK."""
        loop = getattr(self, 'loop', None)
        if loop is None:
            return DiagnosticStatus.OK, 'ok', {}
        st = loop.status(self.now_sec())
        return st.level, st.message, st.values

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray with this node's status and refusal counters."""
        level, message, values = self.diagnostic_status()
        level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
        # refusals are named as refusals (not as a missing input), and a clock that
        # disagrees with the inputs' time line is an ERROR
        recent = {t: n - self._refused_reported.get(t, 0) for t, n in self.refused.items()
                  if n > self._refused_reported.get(t, 0)}
        self._refused_reported = Counter(self.refused)
        if recent:
            message += '; refusing ' + ', '.join(
                f'{t} ({n} since the last report' + (
                    f': {self._refusal_note[t]}' if t in self._refusal_note else '') + ')'
                for t, n in sorted(recent.items()))
        mismatch = self._clock_check.report()
        if mismatch:
            level = max(level, 2)
            message = f'{message}; {mismatch}'
        values = dict(values)
        for topic, n in sorted(self._clock_check.future.items()):
            values[f'future stamps {topic}'] = n
        for topic, n in sorted(self._dropped.items()):
            values[f'dropped {topic}'] = n
        for topic, n in sorted(self.held.items()):
            values[f'held {topic}'] = n
        for topic, n in sorted(self.refused.items()):
            values[f'refused {topic}'] = n
        st = DiagnosticStatus()
        st.level = bytes([level])
        st.name = self.get_fully_qualified_name()
        st.hardware_id = 'marine_gnc'
        st.message = message
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)
