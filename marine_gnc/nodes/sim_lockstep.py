"""The simulator's lockstep wing: its waves and reports on the graph, and the waits.

:class:`SimLockstep` is the ROS side of :mod:`marine_gnc.loops.lockstep_driver` for one
:class:`~marine_gnc.nodes.simulator.Simulator`: it publishes the waves (``lockstep/query``),
takes the reports (``lockstep/report``) and the report writers' liveliness into the
:class:`~marine_gnc.loops.lockstep.LockstepMonitor`, answers the driver's questions about the
graph (:class:`~marine_gnc.loops.lockstep_driver.LockstepGraph`), and carries out its
decisions: it runs the executor, sends a lost message again, logs and names the nodes gone.
Every timing and decision is the driver's.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import UInt64

from marine_gnc.loops.lockstep import decode, LockstepMonitor, Verdict
from marine_gnc.loops.lockstep_driver import Action, LockstepDriver
from marine_gnc.nodes import common as c
from marine_gnc.nodes.stepping import spin_until, StepExecutor

__all__ = ['SimLockstep']


def _fq(info) -> str:
    """Fully qualified node name of a graph endpoint."""
    return f'{info.node_namespace.rstrip("/")}/{info.node_name}'


class SimLockstep:
    """The lockstep of simulator ``node`` (its command subscriptions already created).

    Attributes
    ----------
    monitor : LockstepMonitor
    driver : LockstepDriver
    report_topic : str
        This vessel's report topic (``<namespace>/lockstep/report``).
    state : tuple or None
        (level, message) while a wait is long or a node of the loop is gone (diagnostics).
    """

    def __init__(self, node):
        self.node = node
        topics = (node.resolve_topic_name(c.ACTUATOR_COMMAND),
                  node.resolve_topic_name(c.TAU_IDEAL))
        self._command_subs = [sub for sub in node.subscriptions if sub.topic_name in topics]
        self.command_topics = [s.topic_name for s in self._command_subs]
        self.monitor = LockstepMonitor(self.command_topics)
        self.driver = LockstepDriver(self.monitor)
        self.pub_query = node.create_publisher(UInt64, c.LOCKSTEP_QUERY, c.LOCKSTEP_QUERY_QOS)
        reports = node.create_subscription(
            DiagnosticStatus, c.LOCKSTEP_REPORT, self.on_report, c.LOCKSTEP_REPORT_QOS,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self.on_liveliness))
        self.report_topic = reports.topic_name
        self.sensor_topic = node.pub_imu.topic_name
        self.state: tuple | None = None
        self._ex: StepExecutor | None = None

    @property
    def policy(self):
        """The driver's :class:`~marine_gnc.loops.lockstep_driver.LockstepPolicy`."""
        return self.driver.policy

    # ------------------------------------------------------------------ inputs
    def on_report(self, msg: DiagnosticStatus) -> None:
        """A node's answer to a lockstep wave."""
        try:
            rep = decode(msg.name, int(msg.hardware_id),
                         ((kv.key, kv.value) for kv in msg.values))
        except ValueError as exc:
            return self.node.refuse(self.report_topic, str(exc))
        was_gone = rep.node in self.monitor.gone
        if self.monitor.report(rep):
            self.node.get_logger().info(f'lockstep: {rep.node} is back' if was_gone else
                                        f'lockstep: {rep.node} answers (wave {rep.wave})')

    def on_liveliness(self, info) -> None:
        """DDS: the number of live report writers changed (a node started, ended or its
        process died); a wave then names who is gone."""
        self.monitor.liveliness(info.alive_count, info.alive_count_change,
                                info.not_alive_count_change)
        self.driver.wave_due = True

    def start_wave(self) -> None:
        self.pub_query.publish(UInt64(data=self.monitor.start_wave()))

    # ------------------------------------------------------------------ the graph
    @property
    def sent(self) -> dict:
        return self.node._sent

    def settled(self) -> bool:
        return self._ex is not None and self._ex.settled()

    def outside(self) -> list[str]:
        """Publishers of the command topics that do not report (not marine_gnc nodes: no
        report writer and no ``/diagnostics`` on the graph)."""
        node = self.node
        known = set(self.monitor.last) | {node.get_fully_qualified_name()}
        known |= self.report_writers()
        out = []
        for fq in sorted({_fq(i) for t in self.command_topics
                          for i in node.get_publishers_info_by_topic(t)} - known):
            ns, _, name = fq.rpartition('/')
            try:
                topics = {t for t, _ in
                          node.get_publisher_names_and_types_by_node(name, ns or '/')}
            except Exception:       # noqa: BLE001 - the node left the graph meanwhile
                continue
            if c.DIAGNOSTICS not in topics:
                out.append(fq)
        return out

    def matched(self) -> tuple[dict, dict]:
        """(command topic -> matched publishers, sent topic -> matched subscriptions)."""
        subs = {sub.topic_name: sub.get_publisher_count() for sub in self._command_subs}
        pubs = {pub.topic_name: pub.get_subscription_count()
                for pub in self.node._stamped_pubs}
        return subs, pubs

    def unmatched(self) -> list:
        return self.monitor.unmatched(self.sent, *self.matched())

    def best_effort(self) -> list[str]:
        return [p.topic_name for p in self.node._stamped_pubs
                if p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT]

    def feedback(self) -> list[str]:
        """The simulator's outputs that reach nodes without closing the loop: the clock and
        the actuator health and state (the allocation hears them, controller or not)."""
        node = self.node
        return [p.topic_name for p in (node.pub_clock, getattr(node, 'pub_health', None),
                                       getattr(node, 'pub_act', None)) if p is not None]

    def command_publishers(self) -> int:
        return sum(self.node.count_publishers(t) for t in self.command_topics)

    def sensor_subscribers(self) -> int:
        return self.node.pub_imu.get_subscription_count()

    def report_writers(self) -> set[str]:
        return {_fq(i) for i in self.node.get_publishers_info_by_topic(self.report_topic)}

    def report_publishers(self) -> int:
        return self.node.count_publishers(self.report_topic)

    def nodes(self):
        node = self.node
        me = node.get_fully_qualified_name()
        my_ns = node.get_namespace().rstrip('/')
        for name, ns in node.get_node_names_and_namespaces():
            fq = f'{ns.rstrip("/")}/{name}'
            if fq == me:
                continue

            def kind(name=name, ns=ns) -> str:
                topics = {t for t, _ in node.get_publisher_names_and_types_by_node(name, ns)}
                if self.report_topic in topics:
                    return 'reports'
                if c.DIAGNOSTICS in topics:
                    return 'here' if ns.rstrip('/') == my_ns else 'elsewhere'
                return 'plain'
            yield fq, kind

    # ------------------------------------------------------------------ the waits
    def wait_for_loop(self, ex: StepExecutor) -> None:
        """Lockstep: hold time at zero until the loop is on the graph (a sensor subscriber
        and an actuator publisher) and, for marine_gnc nodes, every node has answered and
        every data path of the loop is matched, so that no first message is lost and
        discovery does not cost the first periods (:meth:`LockstepDriver.start_tick`)."""
        d = self.driver
        d.start_hold(time.monotonic())
        while (self.node._running() and self.node._run['lockstep']
               and d.holding(time.monotonic())):
            dec = d.start_tick(self)
            if dec.text:
                self.node.get_logger().warning(dec.text)
            if dec.action is Action.STEP:
                if dec.outcome == 'match':
                    spin_until(ex, self.node._running, time.monotonic() + self.policy.match_wait)
                return
            if dec.action is Action.ASK:
                self.start_wave()
            spin_until(ex, self.node._running, time.monotonic() + self.policy.spin_slice)
        if self.node._running() and self.node._run['lockstep']:
            self.node.get_logger().warning(d.start_anyway(self))

    def await_command(self, ex: StepExecutor, t_out: float, timeout: float) -> str:
        """Lockstep: run the executor until the command of the period ending at ``t_out``
        is in ('command'), or it cannot come ('quiet'; 'dropped': a message of the loop was
        lost, see :meth:`LockstepMonitor.dropped`), or an explicit ``timeout`` (> 0) ran
        out ('miss'), or a stop is requested ('stop')."""
        loop, d = self.node.loop, self.driver
        self._ex = ex
        if d.start_period(t_out, time.monotonic(), timeout):
            self.start_wave()
        try:
            while True:
                if not loop.command_due(t_out):
                    return 'command'
                if not self.node._running():
                    return 'stop'
                dec = d.tick(time.monotonic(), self)
                if dec.gone:
                    self._gone(dec.gone)
                if dec.action is Action.ASK:
                    self.start_wave()
                if dec.resend:
                    self.resend(dec.resend, dec.verdict)
                if dec.action is Action.STEP:
                    if dec.outcome == 'settled':
                        return 'quiet' if loop.command_due(t_out) else 'command'
                    if dec.outcome == 'quiet':
                        self._quiet_note(t_out)
                    return dec.outcome
                if dec.action is Action.DROP:
                    self.node.get_logger().warning(dec.text)
                    return 'dropped'
                if dec.text:
                    self.node.get_logger().warning(dec.text)
                    self.state = (1, dec.text)
                ex.spin_step(self.policy.spin_slice)
        finally:
            self.state = None
            self._ex = None

    # ------------------------------------------------------------------ the decisions
    def _gone(self, names: list[str]) -> None:
        """Log the nodes a complete wave found gone (ERROR for a node of the loop)."""
        members = self.monitor.members(self.sent)
        for name in names:
            if name in members:
                text = (f'lockstep: {name} is gone (its liveliness lapsed); simulated time '
                        f'holds at t = {self.node.loop.t:.2f} s until it is back')
                self.node.get_logger().error(text)
                self.state = (2, text)
                self.node.publish_diagnostics()
            else:
                self.node.get_logger().warning(
                    f'lockstep: {name} is gone (not part of the loop)')

    def resend(self, topics: list[str], verdict: Verdict) -> None:
        """Publish the newest message of each of ``topics`` again (lost in transport)."""
        for pub in self.node._stamped_pubs:
            if pub.topic_name in topics and pub.newest is not None:
                pub.publish(pub.newest)
                self.node.get_logger().warning(
                    f'lockstep: {", ".join(verdict.nodes)} still without the newest '
                    f'{pub.topic_name} after {self.policy.resend_after:.0f} s (a best-effort '
                    'message lost in transport): sent again', throttle_duration_sec=5.0)

    def _quiet_note(self, t_out: float) -> None:
        """Log a period that goes on without its command because a node of the loop came
        back during it (a restart: it missed the period's messages)."""
        mon = self.monitor
        back = sorted(n for n in mon.members(self.sent)
                      if mon.joined.get(n, 0) > mon.period_wave)
        if back:
            self.node.get_logger().warning(
                f'lockstep: the command of t = {t_out:.2f} s cannot come ({", ".join(back)} '
                'restarted during the period); simulated time goes on without it')
