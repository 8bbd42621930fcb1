"""``stack``: several marine_gnc nodes in one process, on one executor (composition).

    ros2 run marine_gnc stack simulator kalman_observer dp_controller allocation \\
        --ros-args --params-file P.yaml

Each node named on the command line is built as its own executable builds it (same node
name, parameters, topics, QoS, services, ``/diagnostics``) and all of them are added to one
executor (rclpy's C++ ``EventsExecutor``, see :func:`marine_gnc.nodes.common.make_executor`)
spun by one thread. Nothing changes on the graph: a real driver or another process can still
replace any node of the set from outside, and a tool sees the same nodes as with one process
per node. Parameters come per node from a params file with one section per node name, as
``ros2 launch`` writes them (``simulator: {ros__parameters: {...}}``; ``/**`` for all), or
``-p`` for every node; rclpy applies them natively.

With the ``simulator`` in the set, its stepping loop drives the executor: it runs the other
nodes' callbacks while it waits for the command of a lockstep period, so one thread closes
the loop (no hand-over between threads, no lock) and a seeded lockstep run gives the ground
truth of the separate-process run bit for bit (``test/system/test_stack.py``). Without it, the
executor spins until SIGINT/SIGTERM.

An unknown node name ends the command with one line and exit code 2, as does a bad
parameter (the node and parameter named).
"""

from __future__ import annotations

from collections import deque
import importlib
import inspect
import sys
import threading
from threading import get_ident
import time

import rclpy
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from marine_gnc.bags import zero_cdr_padding
from marine_gnc.nodes import common as c
from marine_gnc.nodes.stepping import StepExecutor
from marine_gnc.core.params import check_values

#: node name -> (module under marine_gnc.nodes, class): the nodes a stack can run
NODES = {
    'simulator': ('simulator', 'Simulator'),
    'kalman_observer': ('kalman_observer', 'KalmanObserver'),
    'passive_observer': ('passive_observer', 'PassiveObserverNode'),
    'dp_controller': ('dp_controller', 'DPController'),
    'allocation': ('allocation', 'AllocationNode'),
    'autopilot': ('autopilot', 'Autopilot'),
    'los_guidance': ('los_guidance', 'LosGuidanceNode'),
    'rrd_controller': ('rrd_controller', 'RRDControllerNode'),
    'bag_recorder': ('bag_recorder', 'BagRecorder'),
    'bag_player': ('bag_player', 'BagPlayer'),
}

USAGE = (f'usage: stack NODE [NODE ...] [--ros-args ...]\n'
         f'  runs the named nodes in one process on one executor; NODE one of: '
         f'{", ".join(NODES)}')


def parse_names(args: list[str]) -> list[str]:
    """The node names of a command line (ROS arguments removed); ValueError with the one
    line to print for an unknown, repeated or missing name."""
    if not args:
        raise ValueError(f'stack: no node named; one or more of: {", ".join(NODES)}')
    seen: list[str] = []
    for name in args:
        if name not in NODES:
            raise ValueError(f'stack: unknown node {name!r}; known: {", ".join(NODES)}')
        if name in seen:
            raise ValueError(f'stack: node {name!r} named twice (node names must be unique)')
        seen.append(name)
    return seen


def node_class(name: str):
    """The node class of ``name`` (imported on demand: a stack loads only its nodes)."""
    module, cls = NODES[name]
    return getattr(importlib.import_module(f'marine_gnc.nodes.{module}'), cls)


def node_parameters(name: str, over: dict) -> tuple[list, str]:
    """The parameters node ``name`` declares given the ``-p`` values ``over`` (its
    ``--help``: specs, note); the vessel among ``over`` selects the vessel's specs."""
    module, _ = NODES[name]
    return importlib.import_module(f'marine_gnc.nodes.{module}').parameters(over)


#: parameters every node has that no spec of this package lists (rclpy's own)
ROS_PARAMETERS = ('use_sim_time',)


def check_parameters(name: str, values: dict, given: dict) -> str | None:
    """The reason node ``name`` would refuse one of ``given`` at start-up (an unknown name,
    a value out of its range or choices), or None; ``values``: everything the node gets
    (its vessel selects the specs)."""
    specs = node_parameters(name, values)[0]
    by_name = {s.name: s for s in specs}
    for key, value in given.items():
        if key in ROS_PARAMETERS:
            continue
        spec = by_name.get(key)
        if spec is None:
            return f'{name} has no parameter {key!r} (`{name} --help` lists them)'
        # a command-line value has no declared type: the one rclpy would refuse at start-up
        if _family(value) != _family(spec.default):
            allowed = c.allowed_text(spec.default, spec.lo, spec.hi, spec.choices)
            return f'{name}.{key}: {value!r} refused (wrong type); allowed: {allowed}'
    reason = check_values(specs, given)
    return f'{name}.{reason}' if reason else None


def _family(value) -> str:
    """The parameter type family of a value (an integer is taken for a float)."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, (int, float)):
        return 'number'
    return 'list' if isinstance(value, (list, tuple)) else type(value).__name__


def _compatible(pub_qos, sub_qos) -> bool:
    """Would DDS match this publisher and subscription (reliability and durability)?"""
    if (sub_qos.reliability == ReliabilityPolicy.RELIABLE
            and pub_qos.reliability != ReliabilityPolicy.RELIABLE):
        return False
    return not (sub_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and pub_qos.durability != DurabilityPolicy.TRANSIENT_LOCAL)


def _message_only(callback) -> bool:
    """Does ``callback`` take the message alone (not ``(msg, info)``)? rclpy's own rule
    (``Subscription.callback``), read from the public callback, not its private
    ``_callback_type``: only those can be handed a message object here."""
    try:
        inspect.signature(callback).bind(object())
    except TypeError:
        return False
    return True


class IntraProcess(StepExecutor):
    """Executor of a stack: hands messages between the stack's own nodes without DDS.

    What it saves per message is what a process boundary does not cost but rclpy still
    does inside one process: converting the message to C, serializing it, the DDS write,
    the reader's take, deserializing and building the Python message again (40-80 us of an
    Odometry, against the 10-100 us of the algorithm that reads it). As rclcpp's
    intra-process communication does, a message published to a topic that only this
    process's nodes subscribe to is queued, the same object, for each of their
    subscriptions (serialized once for a raw one) and delivered by :meth:`spin_once`, one
    callback per call, in publish order; a topic that somebody outside subscribes to (a
    recorder, a tool, a driver's monitor) goes through DDS as usual, and then to the local
    subscriptions too, as does a message published from another thread than the one that
    spins (a node's own thread). Messages from outside (a real driver replacing a node)
    arrive through DDS. Timers, services and DDS messages run between the queued deliveries (at
    least one every :attr:`FAIR` of them), so nothing starves.

    The wrapped ``executor`` (the events executor) does everything else. As a
    :class:`~marine_gnc.nodes.stepping.StepExecutor` it tells the simulator's stepping loop
    what is queued (:meth:`pending`) and when nothing can still come (:meth:`settled`).
    """

    #: queued deliveries between two chances for the executor's own events. A poll of the
    #: events executor with nothing ready costs 50-90 us (measured, ``spin_once(0)``), most
    #: of a lockstep period's own work at 100x real time; a period queues about a dozen
    #: deliveries, and the lockstep wait gives the executor a turn whenever the queue runs
    #: dry (at least once a period), so this bound only matters for a chain that never ends.
    #: 8 here made ``make demo`` 10-20 % slower, the same bag to the byte. A message that a
    #: routed publisher sent through DDS (a reader outside, another thread) reaches the local
    #: readers through the executor: each such message earns a turn at once
    #: (:attr:`via_dds`), or a /clock read outside would hold the nodes' clocks back.
    FAIR = 64
    #: wall seconds without any event after which a closed process is taken as settled
    SETTLE = 0.02

    def __init__(self, executor):
        self.executor = executor
        self.queue: deque = deque()
        self.nodes: list = []
        self._since = 0
        self.via_dds = 0               # routed messages sent through DDS, not yet given a turn
        self._routed: list = []        # (publisher, local readers it counts)
        self.published = 0             # messages queued so far
        self.owner = threading.get_ident()  # the thread that spins (connect() sets it)

    # ----- the executor interface the nodes, the simulator and the runner use
    def add_node(self, node) -> bool:
        self.nodes.append(node)
        return self.executor.add_node(node)

    def remove_node(self, node) -> None:
        self.executor.remove_node(node)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self.queue.clear()
        return self.executor.shutdown(timeout_sec=timeout_sec)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Deliver one queued message, or run one of the executor's events (waiting up to
        ``timeout_sec`` for one when nothing is queued)."""
        if self.queue:
            callback, msg = self.queue.popleft()
            callback(msg)
            self._since += 1
            if self._since >= self.FAIR or self.via_dds:
                self._since = 0
                self.via_dds = max(self.via_dds - 1, 0)
                self.executor.spin_once(timeout_sec=0.0)
            return
        self._since = 0
        self.via_dds = max(self.via_dds - 1, 0)
        self.executor.spin_once(timeout_sec=timeout_sec)

    def pending(self) -> bool:
        """Are deliveries queued (run by :meth:`spin_once` without waiting)?"""
        return bool(self.queue)

    def spin_until_future_complete(self, future, timeout_sec: float | None = None) -> None:
        t_end = None if timeout_sec is None else time.monotonic() + timeout_sec
        while not future.done() and c.running():
            left = None if t_end is None else t_end - time.monotonic()
            if left is not None and left <= 0.0:
                return
            self.spin_once(timeout_sec=0.1 if left is None else min(left, 0.1))

    # ----- wiring
    def connect(self) -> int:
        """Route the publishers of the added nodes to their subscriptions in this process
        (call once every node is built); the number of publishers routed."""
        self.owner = threading.get_ident()
        subs: dict[str, list] = {}
        for node in self.nodes:
            for sub in node.subscriptions:
                if _message_only(sub.callback):
                    subs.setdefault(sub.topic_name, []).append(sub)
        routed = 0
        for node in self.nodes:
            for pub in node.publishers:
                local = [s for s in subs.get(pub.topic_name, [])
                         if s.msg_type is pub.msg_type
                         and _compatible(pub.qos_profile, s.qos_profile)]
                if local:
                    pub.publish = self._publisher(pub, local)
                    self._routed.append((pub, len(local)))
                    routed += 1
                elif pub.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
                    pub.publish = self._unread(pub)
                    self._routed.append((pub, 0))
        self._topics = subs
        return routed

    def closed(self) -> bool:
        """True while nobody outside this process reads what its nodes publish or writes
        what they read (graph and matched readers; a tool, a recorder or a driver outside
        makes it False)."""
        if any(pub.get_subscription_count() > n for pub, n in self._routed):
            return False
        local: dict[str, int] = {}
        for node in self.nodes:
            for pub in node.publishers:
                local[pub.topic_name] = local.get(pub.topic_name, 0) + 1
        node = self.nodes[0]
        return all(node.count_publishers(t) <= local.get(t, 0) for t in self._topics)

    def settled(self) -> bool:
        """True when nothing a node of this process waits for can still come: nothing is
        queued, the process is :meth:`closed`, and the executor had no event for
        :attr:`SETTLE` seconds that published anything. (The simulator then ends a
        lockstep wait at once: the command of the period cannot come, as at the first
        period, before the observer's first fix; the period goes on without it. A process
        that is not closed answers the simulator's lockstep waves instead,
        :mod:`marine_gnc.loops.lockstep`.)
        """
        if self.queue or not self.closed():
            return False
        before = self.published
        self.executor.spin_once(timeout_sec=self.SETTLE)
        return not self.queue and self.published == before

    @staticmethod
    def _unread(pub):
        """``pub.publish`` of a topic no node of this process reads: through DDS while a
        reader outside is matched, else dropped (converting and writing a message nobody
        reads cost 10-30 us); latched topics always go out."""
        dds_publish = type(pub).publish.__get__(pub)
        count = pub.get_subscription_count

        def publish(msg) -> None:
            if count():
                dds_publish(msg)
        return publish

    def _publisher(self, pub, local: list):
        """``pub.publish`` that queues ``msg`` for the ``local`` subscriptions, and sends it
        through DDS as well while a subscription outside this process is matched."""
        dds_publish = type(pub).publish.__get__(pub)
        count = pub.get_subscription_count
        n_local = len(local)
        # a marine_gnc node's subscription takes bytes from DDS (bounded before it
        # deserializes) and message objects from here (``typed_callback``)
        typed = [getattr(s, 'typed_callback', None) or s.callback for s in local
                 if not s.raw or hasattr(s, 'typed_callback')]
        raw = [s.callback for s in local if s.raw and not hasattr(s, 'typed_callback')]
        msg_type = pub.msg_type
        type_name = f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'
        queue = self.queue
        owner = self.owner
        note = getattr(pub, 'note_sent', None)      # the lockstep progress of the sender

        def publish(msg) -> None:
            # from another thread (a node's own, e.g. bag_player's playback), or somebody
            # outside listens: DDS, which reaches the local subscriptions too
            if get_ident() != owner or count() > n_local:
                dds_publish(msg)
                self.via_dds += 1           # the local readers get it from the executor
                return
            self.published += 1
            if isinstance(msg, bytes):
                data, obj = msg, (deserialize_message(msg, msg_type) if typed else None)
            elif isinstance(msg, msg_type):
                # padding zeroed: rclpy leaves the CDR alignment gaps as its buffer had
                # them, so a recorder here would store other bytes than one across DDS
                obj, data = msg, (zero_cdr_padding(serialize_message(msg), type_name)
                                  if raw else None)
            else:
                raise TypeError(f'Expected {msg_type}, got {type(msg)}')
            for cb in typed:
                queue.append((cb, obj))
            for cb in raw:
                queue.append((cb, data))
            if note is not None:
                note(msg)
        return publish


def spin(nodes: list, executor) -> None:
    """Spin every node of ``nodes`` on ``executor`` until a stop is requested: through the
    simulator's stepping loop when it is one of them, else plainly."""
    # lazy: node modules load by name (node_class); a stack without the simulator does not
    # pay for its plant (~0.25 s)
    from marine_gnc.nodes.simulator import Simulator
    for node in nodes:
        executor.add_node(node)
    if isinstance(executor, IntraProcess):
        executor.connect()
    sim = next((n for n in nodes if isinstance(n, Simulator)), None)
    if sim is not None:
        sim.loop_forever(executor)
    else:
        while c.running():
            executor.spin_once(timeout_sec=0.1)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run marine_gnc stack NODE ...``."""
    argv = list(sys.argv if args is None else args)
    rest = rclpy.utilities.remove_ros_args(argv)[1:]
    if rest and rest[0] in ('-h', '--help'):
        print(__doc__.split('\n\n')[0] + '\n\n' + USAGE)
        return 0
    try:
        names = parse_names(rest)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    code = c.serve([node_class(name) for name in names], argv, spin,
                   lambda: IntraProcess(c.make_executor()))
    if args is None:
        c.exit_now(code)    # within 1 s of SIGINT (the interpreter's teardown is 0.3-0.5 s)
    return code


if __name__ == '__main__':
    raise SystemExit(main())
