"""The simulator's lockstep and pacing decisions, without ROS: when to ask, resend, step on,
hold or drop.

Pure Python (no rclpy). :class:`~marine_gnc.loops.lockstep.LockstepMonitor` answers *can
the command still come?* from the nodes' reports; this module decides *what the simulator
does about it, and when*, with every timing in one :class:`LockstepPolicy`:

* :meth:`LockstepDriver.tick` (one call per turn of the wait for a period's command) returns
  a :class:`Decision`: :attr:`Action.ASK` (publish a wave), :attr:`Action.RESEND` (a
  best-effort message lost in transport: send it again), :attr:`Action.STEP` (the period
  goes on without the command: quiet, an explicit ``lockstep_timeout`` ran out, or a
  settled composed process), :attr:`Action.HOLD` (keep running the executor; a node named
  gone holds simulated time) or :attr:`Action.DROP` (a message of the loop will never come).
* :meth:`LockstepDriver.start_tick` holds simulated time at 0 until the loop is on the graph
  and closed (up to :attr:`LockstepPolicy.start_hold` once a sensor subscriber and an
  actuator publisher are there).
* :class:`Pacer` keeps the real-time factor: the wall-clock deadline of each plant step.

The shell (:mod:`marine_gnc.nodes.sim_lockstep`) gives the driver what it reads of the graph
(:class:`LockstepGraph`) and carries out the decisions: it publishes, logs and runs the
executor. The wall clock is read where the decision reads it (``now``, and ``clock`` for the
reads after a graph query), so a test drives every decision with stated times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
import time
from typing import Callable, Iterable, Iterator, Protocol

from marine_gnc.loops.lockstep import GONE, LockstepMonitor, QUIET, Verdict, WAIT

__all__ = ['Action', 'Decision', 'LockstepDriver', 'LockstepGraph', 'LockstepPolicy',
           'Pacer']


@dataclass(frozen=True)
class LockstepPolicy:
    """Every wall-clock time (s) of the lockstep wait, its start and the pacing."""

    #: the wait gives the command this long before it asks the loop's progress
    wave_delay: float = 0.02
    #: a wait this long is reported (WARN, what it waits for), and again every as long
    stall_report: float = 5.0
    #: a node of the loop may lack the newest best-effort sensor message this long before it
    #: is sent again (lost in transport; a repeat of one that came is refused by stamp)
    resend_after: float = 1.0
    #: a node of the loop may stay idle without a message sent to it this long (and
    #: :attr:`drop_waves` complete waves) before the message counts as never coming
    drop_after: float = 10.0
    drop_waves: int = 5
    #: a node has to answer a wave this long before, with a writer lost, it is gone
    gone_grace: float = 0.3
    #: an incomplete wave this old lost an answer: ask again
    answer_lost: float = 2.0
    #: a node that has answered no wave yet is asked at a period's start, at most this often
    census_gap: float = 0.2
    #: the next wave after a verdict: once balanced (check again soon), a node gone, else
    recheck_balanced: float = 0.002
    recheck_gone: float = 0.2
    recheck: float = 0.02
    #: the executor runs this long per turn of the wait (and of the start hold)
    spin_slice: float = 0.02
    #: the start: the rest of the loop gets this long once a sensor subscriber and an
    #: actuator publisher are on the graph; a WARN every ``start_warn_every`` until they are
    start_hold: float = 20.0
    start_warn_every: float = 10.0
    #: the start asks again this long after a complete answer, or after an answer was lost
    start_reask: float = 0.05
    start_answer_lost: float = 1.0
    #: the start waits this long for the data paths when the loop has nodes that do not
    #: report (not marine_gnc nodes; a composed process sets it shorter: every endpoint is
    #: in it); such a node (and one on the graph that does not write reports) gets
    #: :attr:`outside_wait` on the graph first
    match_wait: float = 1.5
    outside_grace: float = 1.0
    #: pacing: the poll while paused, and the window of the achieved real-time factor
    paused_poll: float = 0.05
    rtf_window: float = 1.0

    @property
    def outside_wait(self) -> float:
        """``min(outside_grace, match_wait)``: how long the start waits for a node on the
        graph that writes no reports (a composed process's short ``match_wait`` caps it)."""
        return min(self.outside_grace, self.match_wait)


class Action(enum.Enum):
    """What the simulator does next (:meth:`LockstepDriver.tick`)."""

    ASK = 'ask'          # publish a wave (the query), then run the executor
    RESEND = 'resend'    # send :attr:`Decision.resend` again, then run the executor
    STEP = 'step'        # the period goes on without the command (:attr:`Decision.outcome`)
    HOLD = 'hold'        # run the executor and tick again
    DROP = 'drop'        # the command cannot come: a message of the loop was never delivered


@dataclass
class Decision:
    """One :class:`Action` and what goes with it.

    Attributes
    ----------
    action : Action
    outcome : str
        With STEP: ``'quiet'`` (the loop took everything and sent nothing more), ``'miss'``
        (an explicit ``lockstep_timeout`` ran out), ``'settled'`` (a composed process with
        nothing in flight: ``'quiet'`` unless the command came meanwhile); at the start
        ``'match'`` (run the executor ``match_wait`` more, then start) or ``'closed'``.
    gone : list of str
        Nodes just found gone (the shell names them).
    resend : list of str
        The simulator's best-effort topics to send again.
    dropped : list of tuple
        With DROP: the (node, topic, received, sent) messages that will not come.
    text : str
        A WARN to log (a long wait, the start still waiting).
    verdict : Verdict or None
        The monitor's verdict this decision came from.
    """

    action: Action
    outcome: str = ''
    gone: list = field(default_factory=list)
    resend: list = field(default_factory=list)
    dropped: list = field(default_factory=list)
    text: str = ''
    verdict: Verdict | None = None


class LockstepGraph(Protocol):
    """What the driver reads of the ROS graph and the executor (the shell implements it)."""

    sent: dict                      # the simulator's newest sent stamps
    command_topics: list            # its command inputs (fully qualified)
    sensor_topic: str               # the IMU topic (its subscriber opens the loop)

    def settled(self) -> bool:
        """A composed process with nothing in flight and nobody outside."""

    def outside(self) -> list[str]:
        """Publishers of the command topics that do not report (not marine_gnc nodes)."""

    def unmatched(self) -> list[tuple[str, str]]:
        """Data paths of the loop not matched yet (:meth:`LockstepMonitor.unmatched`)."""

    def best_effort(self) -> list[str]:
        """The simulator's best-effort stamped topics."""

    def feedback(self) -> list[str]:
        """The simulator's outputs that close no loop (clock, actuator health and state)."""

    def command_publishers(self) -> int:
        """Publishers of the command topics on the graph."""

    def sensor_subscribers(self) -> int:
        """Subscriptions the IMU publisher has matched."""

    def report_writers(self) -> set[str]:
        """Nodes with a publisher of this vessel's report topic."""

    def report_publishers(self) -> int:
        """Publishers of this vessel's report topic."""

    def nodes(self) -> Iterator[tuple[str, Callable[[], str]]]:
        """The other nodes on the graph: (fully qualified name, kind), ``kind()`` one of
        ``'reports'`` (writes this vessel's reports), ``'here'`` (a marine_gnc node of this
        namespace), ``'elsewhere'`` (of another vessel), ``'plain'`` (not marine_gnc)."""


class LockstepDriver:
    """The lockstep decisions of one simulator (see the module docstring).

    Parameters
    ----------
    monitor : LockstepMonitor
        The loop's progress, fed by the shell (reports, liveliness).
    policy : LockstepPolicy
        The timings.
    clock : callable
        The wall clock (monotonic s) for the reads after a graph query.
    """

    def __init__(self, monitor: LockstepMonitor, policy: LockstepPolicy | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.monitor = monitor
        self.policy = policy or LockstepPolicy()
        self.clock = clock
        #: a liveliness change asks a wave at once
        self.wave_due = False
        self.census_wave = -math.inf        # wall time of the last wave for unseen nodes
        self.seen: dict[str, float] = {}    # graph node -> when the start first saw it
        self.quiet_periods = 0      # periods that went on without a command: the loop
        self.dropped_periods = 0    # periods whose command could not come: a message lost
        self.t_out = 0.0
        self.t0 = self.next_wave = self.reported = 0.0
        self.timeout = 0.0
        self.asked: float | None = None
        self.start_end = math.inf
        self.start_cmd = 0
        self.told = 0.0
        self.start_asked: float | None = None

    # ------------------------------------------------------------------ a period's wait
    def start_period(self, t_out: float, now: float, timeout: float = 0.0) -> bool:
        """The measurements of the period ending at ``t_out`` went out at wall time
        ``now``; ``timeout`` > 0: an explicit ``lockstep_timeout``. True: ask a wave now
        (a report writer of a node that has answered no wave yet, started after the
        lockstep start: it is known to the monitor before it can be lost, the command
        coming or not; a SIGKILLed controller never seen would leave a loop without
        members, quiet periods instead of time held)."""
        p = self.policy
        self.monitor.start_period()
        self.t_out, self.t0, self.timeout = t_out, now, timeout
        self.next_wave, self.asked = now + p.wave_delay, None
        ask = bool(self.monitor.unseen()) and now - self.census_wave > p.census_gap
        if ask:
            self.asked = self.census_wave = now
        self.reported = now + p.stall_report
        return ask

    def tick(self, now: float, graph: LockstepGraph) -> Decision:
        """The next step of the wait for the command, at wall time ``now`` (the shell has
        checked that the command is still due and no stop is requested)."""
        p, mon = self.policy, self.monitor
        if 0.0 < self.timeout <= now - self.t0:
            return Decision(Action.STEP, 'miss')
        if graph.settled():
            # a composed process with nothing in flight and nobody outside: it cannot come
            return Decision(Action.STEP, 'settled')
        if self.asked is None and (now >= self.next_wave or self.wave_due):
            self.wave_due = False
            self.asked = now
            return Decision(Action.ASK)
        if self.asked is not None and not mon.complete():
            gone = mon.newly_gone() if now - self.asked > p.gone_grace else []
            if now - self.asked > p.answer_lost and not mon.complete():
                self.asked = None        # an answer was lost: ask again
                self.next_wave = now
            return Decision(Action.HOLD, gone=gone)
        if self.asked is None:
            return Decision(Action.HOLD)
        return self._judge(now, graph, mon.verdict(graph.sent, graph.outside()))

    def _judge(self, now: float, graph: LockstepGraph, verdict: Verdict) -> Decision:
        """The decision after a complete wave, from the monitor's ``verdict``."""
        p, mon = self.policy, self.monitor
        if verdict.kind == QUIET:
            unmatched = graph.unmatched()
            if not unmatched:
                return Decision(Action.STEP, 'quiet', verdict=verdict)
            verdict = Verdict(WAIT, 'data paths not matched yet: ' + ', '.join(
                f'{n} {t}' for n, t in unmatched))
        resend: list = []
        if verdict.missing:
            resend = mon.lost(verdict.missing, graph.best_effort(), now, p.resend_after)
            dropped = mon.dropped(verdict.missing, now, p.drop_after, p.drop_waves)
            if len(dropped) == len(verdict.missing):
                return Decision(Action.DROP, resend=resend, dropped=dropped,
                                text=self.drop_text(dropped), verdict=verdict)
        self.asked = None
        self.next_wave = now + (p.recheck_balanced if verdict.text.startswith('balanced once')
                                else p.recheck_gone if verdict.kind == GONE else p.recheck)
        text = ''
        if verdict.kind == WAIT and now >= self.reported:
            self.reported = now + p.stall_report
            text = (f'lockstep: waiting {now - self.t0:.0f} s for the command of '
                    f't = {self.t_out:.2f} s: {verdict.text}')
        return Decision(Action.RESEND if resend else Action.HOLD, resend=resend, text=text,
                        verdict=verdict)

    def drop_text(self, dropped: Iterable[tuple]) -> str:
        """The WARN of a period whose command cannot come (messages never delivered)."""
        return (f'lockstep: the command of t = {self.t_out:.2f} s cannot come: ' +
                ', '.join(f'{n} never received {t} of t = {max(w) * 1e-9:.2f} s'
                          for n, t, _, w in dropped) +
                f' (idle for {self.policy.drop_after:.0f} s: sent before its '
                'subscription matched); simulated time goes on without it')

    def count(self, outcome: str) -> bool:
        """Count the outcome of a period's wait (``'command'``, ``'quiet'``,
        ``'dropped'``, ``'miss'``, ``'stop'``; a miss the plant loop counts); True when the
        pacing restarts (the period did not end with its command)."""
        if outcome == 'quiet':
            self.quiet_periods += 1
        elif outcome == 'dropped':
            self.dropped_periods += 1
        return outcome != 'command'

    # ------------------------------------------------------------------ the start
    def start_hold(self, now: float) -> None:
        """The lockstep start begins at wall time ``now``."""
        self.start_end = math.inf
        self.told = now + self.policy.start_warn_every
        self.start_asked, self.start_cmd = None, 0

    def holding(self, now: float) -> bool:
        """Is the start still within its time?"""
        return now < self.start_end

    def start_tick(self, graph: LockstepGraph) -> Decision:
        """The next step of the lockstep start: HOLD (text: a WARN), ASK, or STEP
        (``'match'``: the loop has nodes that do not report, give the data paths
        ``match_wait`` more; ``'closed'``: the census found the loop complete).

        Until a sensor subscriber and an actuator publisher are on the graph, time holds
        however long that takes (nodes started by hand, one terminal after the other), with
        a WARN every :attr:`LockstepPolicy.start_warn_every`; from then on the rest of the
        loop gets :attr:`LockstepPolicy.start_hold` (a controller still starting), then
        :meth:`holding` ends and the shell starts anyway (:meth:`start_anyway`)."""
        p, mon = self.policy, self.monitor
        self.start_cmd = cmd = graph.command_publishers()
        absent = ([f'a subscriber of {graph.sensor_topic}']
                  if graph.sensor_subscribers() == 0 else [])
        if cmd == 0:
            absent.append('a publisher of ' + ' or '.join(graph.command_topics))
        if absent:
            if self.clock() >= self.told:
                self.told = self.clock() + p.start_warn_every
                return Decision(Action.HOLD, text=(
                    'lockstep: simulated time holds at 0 s until the loop is on the graph '
                    f'({" and ".join(absent)} missing)'))
            return Decision(Action.HOLD)
        if self.start_end == math.inf:
            self.start_end = self.clock() + p.start_hold
        outside = graph.outside()
        now = self.clock()
        grace = p.outside_wait
        if outside and all(now - self.seen.setdefault(n, now) >= grace for n in outside):
            # a command publisher that does not report (a driver, a test probe): let the
            # data paths of both directions match too
            return Decision(Action.STEP, 'match')
        if self.census(graph):
            return Decision(Action.STEP, 'closed')
        now = self.clock()
        answered = mon.complete() and len(mon.answers) >= graph.report_publishers()
        # ask again once everybody answered (the graph or the paths were not ready), or
        # when an answer is lost
        if (self.start_asked is None or (answered and now - self.start_asked > p.start_reask)
                or now - self.start_asked > p.start_answer_lost):
            self.start_asked = now
            return Decision(Action.ASK)
        return Decision(Action.HOLD)

    def census(self, graph: LockstepGraph) -> bool:
        """Lockstep start: True once the loop is known and its data paths are up.

        Every node on the graph has answered the current wave, or has been on the graph for
        :attr:`LockstepPolicy.outside_wait` without a report writer or ``/diagnostics`` (the
        scenario runner, a tool, a test probe: not a marine_gnc node), or is a marine_gnc
        node of another namespace that does not write this vessel's reports (another
        vessel, in lockstep with its own simulator); and every data path of the loop is
        matched at both ends, and it is closed: a path of data from the sensors to the
        command, not only the clock and the actuator feedback
        (:meth:`LockstepMonitor.closed`; a controller still starting is waited for). A node
        whose endpoints are discovered only in part therefore holds the start instead of
        joining the loop after its first period (it would miss the first fix, and the run
        would differ).
        """
        mon = self.monitor
        writers = graph.report_writers()
        if not writers or not writers <= set(mon.answers):
            return False
        if not mon.closed(graph.sent, graph.feedback()):
            return False
        now = self.clock()
        grace = self.policy.outside_wait
        for fq, kind in graph.nodes():
            if fq in mon.answers:
                continue
            k = kind()
            if k in ('reports', 'here'):
                return False    # a node of this loop that has not answered (or been seen)
            if k == 'elsewhere':
                continue        # a marine_gnc node of another vessel: its own lockstep
            if now - self.seen.setdefault(fq, now) < grace:
                return False
        return not graph.unmatched()

    def start_anyway(self, graph: LockstepGraph) -> str:
        """The WARN when the start's time ran out: what is missing."""
        missing = graph.unmatched() if self.monitor.last else []
        if missing:
            why = f'{", ".join(f"{n} {t}" for n, t in missing)} not matched'
        elif not self.start_cmd:
            why = 'no actuator publisher'
        else:
            why = ('no path of data from the sensors to the command through the nodes '
                   'that answered: a node of the loop not started?')
        return f'lockstep: the loop is not complete on the graph yet ({why}); starting anyway'


class Pacer:
    """Wall-clock pacing at a real-time factor.

    Each plant step waits until its wall-clock time at the current factor, at most one step
    of wall time; :attr:`reset` (a new factor, a pause, a period without its command)
    restarts the pacing from the current time, so a factor lowered from 4 to 1 can neither
    stall on the old baseline nor freeze.
    """

    def __init__(self, rtf_window: float = LockstepPolicy.rtf_window):
        #: the window (wall s) of the achieved factor (:attr:`LockstepPolicy.rtf_window`)
        self.rtf_window = rtf_window
        self.reset = True
        self.wall0 = self.sim0 = 0.0
        self.rtf_wall = self.rtf_sim = 0.0

    def mark(self, now: float, t: float) -> None:
        """Before a plant step: a pending reset takes the baseline (``now``, ``t``)."""
        if self.reset:
            self.wall0, self.sim0 = now, t
            self.reset = False

    def deadline(self, now: float, t: float, dt: float, rtf: float) -> float:
        """The wall time to wait for after the step that reached simulated time ``t``
        (``dt``: the plant step; ``rtf``: the factor, read anew for every step)."""
        self.mark(now, t)
        deadline = self.wall0 + (t - self.sim0) / rtf
        longest = now + dt / rtf
        if deadline > longest:      # behind the baseline's future: start again from now
            self.wall0, self.sim0 = now, t - dt
            deadline = longest
        return deadline

    def start_rtf(self, now: float, t: float) -> None:
        """The achieved factor is measured from (``now``, ``t``)."""
        self.rtf_wall, self.rtf_sim = now, t

    def achieved(self, now: float, t: float) -> float | None:
        """The real-time factor achieved over the last :attr:`LockstepPolicy.rtf_window`
        wall seconds, once per window (else None)."""
        if now - self.rtf_wall < self.rtf_window:
            return None
        rtf = (t - self.rtf_sim) / (now - self.rtf_wall)
        self.rtf_wall, self.rtf_sim = now, t
        return rtf
