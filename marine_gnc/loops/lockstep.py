"""Lockstep without wall-clock races: can the command of a period still come?

Pure Python (no rclpy). In lockstep the simulator publishes a control period's measurements
and waits for the actuator command stamped with that period. Whether it comes is decided by
the nodes of the loop, not by a wall-clock timeout: at the first period of a DP run the
observer has no fix yet and publishes nothing, so no command comes, however long one waits;
later, a slow period on a loaded machine still gets its command, however late. The
simulator tells the two apart from the nodes' own progress (:class:`LockstepMonitor`):

* Every marine_gnc node (``GncNode``) answers a query of the simulator (a *wave*) with a
  :class:`Report`: for each stamped topic it subscribes the stamp of the newest message it
  has *received* (taken and handed to its callback), for each stamped topic it publishes the
  stamp of the newest message it has *sent*, and how many publishers each subscription has
  matched. A node answers between two callbacks (one thread), so a report never splits the
  work of one input.
* The *loop* is the set of nodes on a path from the simulator's outputs to its command input
  (``actuators/command``, ``sim/tau_ideal``), through the stamped topics of the reports (an
  unstamped topic, e.g. ``autopilot/heading`` Float64, is no edge: ``los_guidance`` is not
  part of the lockstep).
* The period is **quiet** when every node of the loop has received the newest message of
  every topic it subscribes that the simulator or a node sent (the stamps are equal), in two
  complete waves in a row with the same reports. Then nothing is in flight and nothing is
  being worked on: no message can still come, so neither can the command. (Each node's
  outputs come from the inputs it took; a message sent after its sender answered was caused
  by an input that sender had not taken yet, whose own sender already counted it: the
  imbalance goes back, at worst, to the simulator, whose count is exact.) The simulator
  then steps on without the command: the same decision in every run, at the same period.
* A wave is complete when every known node that is not gone has answered, and at least as
  many nodes as the simulator sees live report writers: a node that started after the
  others and has answered nothing yet holds the decision (the simulator asks it at once,
  :meth:`LockstepMonitor.unseen`). The lockstep start waits for a loop that is closed by a
  path from the measurements (:meth:`LockstepMonitor.closed`): ``/clock`` and the actuator
  health reach the allocation with or without a controller.
* A message of the simulator's best-effort sensors (``gnss/fix``, ``imu/data``: real
  drivers publish them best effort, and the nodes subscribe so) can be lost in transport; a
  node of the loop that has still not received the newest one a second after a wave first
  showed it missing gets it again (:meth:`LockstepMonitor.lost`): the same message, so a
  node that took the first one refuses the repeat (its stamp is not newer) and the run is
  unchanged; otherwise the run goes on instead of waiting for a message that cannot come.
* A message a node of the loop has still not received after five complete waves over 10 s
  (it is idle, so the message is not queued) was sent before the receiver's subscription had
  matched the sender and will not come (:meth:`LockstepMonitor.dropped`): the period goes on
  without its command, named in a WARN.
* A node of the loop that is **gone** (its liveliness lapsed: DDS reports it within the
  lease, also for a SIGKILL) is named; the simulator holds simulated time until it is back.
  A node that comes back (a restart) is not held to the messages sent before it existed.

What a wave cannot see, and so is not allowed to decide: a command publisher that is not a
marine_gnc node (a driver, a test probe: it does not report) — the simulator then waits for
as long as it is on the graph (or up to an explicit ``lockstep_timeout``); messages on a topic
with several publishers that are not all marine_gnc nodes; a node's timer that publishes into
the loop (watchdogs; they act on stale inputs, which a lockstep loop does not have).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

#: stamp of a topic with no message yet
NONE = -1
#: verdicts
WAIT, QUIET, GONE = 'wait', 'quiet', 'gone'
#: the simulator in the producer/consumer sets
SIM = '<simulator>'


@dataclass
class Report:
    """One node's progress, as it answered wave ``wave``.

    Attributes
    ----------
    node : str
        Fully qualified node name.
    wave : int
        The wave answered.
    recv : dict
        Stamped subscribed topic -> stamp (ns) of the newest message received, or NONE.
    sent : dict
        Stamped published topic -> stamp (ns) of the newest message sent, or NONE.
    matched : dict
        Subscribed topic -> publishers its subscription has matched.
    readers : dict
        Published topic -> subscriptions its publisher has matched.
    """

    node: str
    wave: int
    recv: dict[str, int] = field(default_factory=dict)
    sent: dict[str, int] = field(default_factory=dict)
    matched: dict[str, int] = field(default_factory=dict)
    readers: dict[str, int] = field(default_factory=dict)

    def signature(self) -> tuple:
        """What two waves must agree on."""
        return (tuple(sorted(self.recv.items())), tuple(sorted(self.sent.items())))


@dataclass
class Verdict:
    """What the simulator does with the command still due: ``kind`` WAIT (keep waiting),
    QUIET (it cannot come: step on), GONE (a node of the loop is gone: hold time);
    ``text`` says why, ``nodes`` names the nodes concerned."""

    kind: str
    text: str = ''
    nodes: tuple[str, ...] = ()
    #: WAIT for messages: (node, topic, newest received, newest sent) of :meth:`unbalanced`
    missing: tuple = ()


def encode(report: Report) -> list[tuple[str, str]]:
    """The report as (key, value) pairs (a DiagnosticStatus's values on the wire)."""
    out = [(f'r {t}', str(s)) for t, s in report.recv.items()]
    out += [(f's {t}', str(s)) for t, s in report.sent.items()]
    out += [(f'm {t}', str(n)) for t, n in report.matched.items()]
    out += [(f'n {t}', str(n)) for t, n in report.readers.items()]
    return out


def decode(node: str, wave: int, pairs: Iterable[tuple[str, str]]) -> Report:
    """Inverse of :func:`encode`; ValueError on a malformed pair."""
    rep = Report(node, wave)
    for key, value in pairs:
        kind, _, topic = key.partition(' ')
        target = {'r': rep.recv, 's': rep.sent, 'm': rep.matched,
                  'n': rep.readers}.get(kind)
        if target is None or not topic:
            raise ValueError(f'malformed lockstep report key {key!r}')
        target[topic] = int(value)
    return rep


def _reach(reps: dict[str, Report], topics: set[str], take: str, give: str) -> set[str]:
    """The nodes reached from ``topics``: a node whose ``take`` topics (``recv`` going
    downstream, ``sent`` going upstream) meet the topics reached so far is reached, and its
    ``give`` topics are reached with it."""
    found: set[str] = set()
    while True:
        new = {n for n, r in reps.items()
               if n not in found and topics & set(getattr(r, take))}
        if not new:
            return found
        found |= new
        for n in new:
            topics |= set(getattr(reps[n], give))


class LockstepMonitor:
    """The simulator's view of the loop's progress (see the module docstring).

    Parameters
    ----------
    command_topics : iterable of str
        The simulator's command inputs (fully qualified topic names).

    The shell feeds it: :meth:`liveliness` (live report writers, from DDS), :meth:`report`
    (each answer), :meth:`start_wave` / :meth:`start_period`; it asks :meth:`complete`,
    :meth:`verdict` and :meth:`unmatched`.
    """

    def __init__(self, command_topics: Iterable[str]):
        self.command_topics = frozenset(command_topics)
        self.alive = 0
        self.losses = 0
        self.wave = 0
        self.answers: dict[str, Report] = {}
        self.last: dict[str, Report] = {}
        self.joined: dict[str, int] = {}
        self.gone: set[str] = set()
        self.period_wave = 0
        self._prev: tuple | None = None
        self._newest: dict[tuple[str, str], int] = {}
        #: topic -> the wave whose answers first showed the newest stamp a node sent on it
        self.sent_wave: dict[str, int] = {}
        #: (topic, newest sent stamp) -> wall time it was first seen missing or last resent
        self._missing_since: dict[tuple[str, int], float] = {}
        #: messages sent again (:meth:`lost`)
        self.resent = 0
        #: (node, topic, newest sent) -> (wall time first missing, complete waves since)
        self._stuck: dict[tuple[str, str, int], tuple[float, int]] = {}

    # ------------------------------------------------------------------ inputs
    def liveliness(self, alive: int, alive_change: int = 0, not_alive_change: int = 0) -> None:
        """DDS liveliness of the report writers changed: ``alive`` writers are alive now.

        A writer that stopped (a clean exit: alive down; SIGKILL or a hung process: alive
        down, not-alive up) is a *loss*: it allows one node that does not answer to be
        named gone. A lapsed writer that asserts itself again (alive up, not-alive down)
        takes its loss back; a new writer (alive up) does not.
        """
        self.alive = max(0, int(alive))
        if alive_change < 0:
            self.losses += -alive_change
        elif alive_change > 0 and not_alive_change < 0:
            self.losses = max(0, self.losses - alive_change)

    def start_wave(self) -> int:
        """A new query goes out; its id."""
        self.wave += 1
        self.answers = {}
        return self.wave

    def start_period(self) -> None:
        """The simulator published a period's measurements; the quiet check starts over
        (nodes that answer first after this are new to the period)."""
        self.period_wave = self.wave
        self._prev = None
        self._missing_since = {}
        self._stuck = {}

    def report(self, rep: Report) -> str | None:
        """Take one answer; returns the node's name when it is new or back after being
        gone (the shell logs it), else None."""
        back = None
        if rep.node in self.gone or rep.node not in self.last:
            self.gone.discard(rep.node)
            self.joined[rep.node] = rep.wave
            back = rep.node
        for t, st in rep.sent.items():
            if self._newest.get((rep.node, t)) != st:
                self._newest[(rep.node, t)] = st
                self.sent_wave[t] = max(self.sent_wave.get(t, 0), rep.wave)
        old = self.last.get(rep.node)
        if old is None or rep.wave >= old.wave:
            self.last[rep.node] = rep
        if rep.wave == self.wave:
            self.answers[rep.node] = rep
        return back

    # ------------------------------------------------------------------ questions
    def expected(self) -> set[str]:
        """The nodes a wave waits for: every node seen, but those gone."""
        return set(self.last) - self.gone

    def complete(self) -> bool:
        """Has every node that is not gone answered the current wave, and as many nodes as
        there are live report writers? (A node that started after the lockstep start and has
        answered no wave yet is not :meth:`expected`, but it is alive: until it answers, or
        its writer is lost, nothing is decided without it.)"""
        return self.expected() <= set(self.answers) and len(self.answers) >= self.alive

    def unseen(self) -> int:
        """Live report writers beyond the nodes known (not gone): nodes that have answered
        no wave yet. The simulator asks them at once (:meth:`start_wave`), even in a period
        whose command comes, so that a node of the loop is known before it can be lost."""
        return max(0, self.alive - len(self.expected()))

    def newly_gone(self) -> list[str]:
        """The nodes that have not answered the current wave, when DDS reported at least as
        many writers lost (:meth:`liveliness`); they are added to :attr:`gone` (call after
        the live nodes had time to answer). A node that is only slow is never named: no
        writer of it was lost."""
        missing = sorted(self.expected() - set(self.answers))
        if not missing or len(missing) > self.losses:
            return []
        self.losses -= len(missing)
        self.gone.update(missing)
        return missing

    def lost(self, missing: Iterable[tuple], best_effort: Iterable[str], now: float,
             after: float) -> list[str]:
        """The simulator's best-effort topics to send again: a node of the loop has not
        received their newest message (``missing``: :attr:`Verdict.missing`) for ``after``
        wall seconds since a wave first showed it, or since it was last sent again.

        Parameters
        ----------
        missing : iterable of tuple
            (node, topic, newest received, newest sent stamps) of a WAIT verdict.
        best_effort : iterable of str
            The simulator's best-effort published topics.
        now, after : float
            Wall time (s) and the wait (s) before a message counts as lost.
        """
        best_effort = set(best_effort)
        out = []
        for _, topic, _, want in missing:
            if topic not in best_effort:
                continue
            key = (topic, max(want))
            since = self._missing_since.setdefault(key, now)
            if now - since >= after and topic not in out:
                self._missing_since[key] = now
                out.append(topic)
        if out:
            self.resent += len(out)
        return out

    def dropped(self, missing: Iterable[tuple], now: float, after: float,
                waves: int = 5) -> list[tuple]:
        """Messages of the loop's nodes that will not come: the receiver has answered at
        least ``waves`` complete waves over ``after`` wall seconds without them (it is idle
        between callbacks, so the message is not queued either): sent before the
        receiver's subscription had matched the sender (a node that has just started or
        restarted), DDS does not deliver it later. Returns the (node, topic, received,
        sent) entries of ``missing`` that are dropped; the period goes on without them."""
        out = []
        for entry in missing:
            node, topic, _, want = entry
            key = (node, topic, max(want))
            first, count = self._stuck.get(key, (now, 0))
            self._stuck[key] = (first, count + 1)
            if count + 1 >= waves and now - first >= after:
                out.append(entry)
        return out

    def _reports(self) -> dict[str, Report]:
        reps = {n: self.last[n] for n in self.gone if n in self.last}
        reps.update(self.answers)
        return reps

    def members(self, sim_sent: dict[str, int], reps: dict[str, Report] | None = None
                ) -> set[str]:
        """The nodes of the loop: on a path from a topic the simulator sends to one of its
        command topics (gone nodes by their last report)."""
        reps = self._reports() if reps is None else reps
        downstream = _reach(reps, set(sim_sent), 'recv', 'sent')
        upstream = _reach(reps, set(self.command_topics), 'sent', 'recv')
        return downstream & upstream

    def closed(self, sim_sent: dict[str, int], feedback: Iterable[str]) -> bool:
        """Is there a path from the simulator's measurements (its outputs but ``feedback``:
        the clock, the actuator health) through the nodes that answered to a command topic?
        The lockstep start waits for one: with the controller not up yet, the allocation (it
        hears ``/clock`` and the actuator health) is a loop of its own that never sends a
        command, and every period would go quiet."""
        feedback = set(feedback)
        return bool(self.members({t: s for t, s in sim_sent.items() if t not in feedback}))

    def _sent(self, reps: dict[str, Report], sim_sent: dict[str, int]) -> dict[str, set]:
        """Topic -> the newest stamps its producers sent (NONE left out)."""
        out: dict[str, set] = {}
        for r in list(reps.values()) + [Report(SIM, 0, sent=sim_sent)]:
            for t, s in r.sent.items():
                if s != NONE:
                    out.setdefault(t, set()).add(s)
        return out

    def unbalanced(self, sim_sent: dict[str, int], members: set[str] | None = None
                   ) -> list[tuple[str, str, int, set]]:
        """(node, topic, newest received, newest sent) for each topic a node of the loop
        has not received the newest message of.

        A node is held only to messages sent after it first answered (a restarted node
        cannot receive what was sent before it existed): the simulator's measurements of
        the period if it answered before they went out, a node's message if the wave that
        first showed it came after the receiver's first answer.
        """
        reps = self._reports()
        members = self.members(sim_sent, reps) if members is None else members
        sent = self._sent(reps, sim_sent)
        out = []
        for n in sorted(members):
            if n in self.gone:
                continue
            joined = self.joined.get(n, 0)
            for t, s in sorted(reps[n].recv.items()):
                if t not in sent or s in sent[t]:
                    continue
                if t in sim_sent:
                    held = joined <= self.period_wave
                else:
                    held = joined < self.sent_wave.get(t, 0)
                if held:
                    out.append((n, t, s, sent[t]))
        return out

    def unmatched(self, sim_sent: dict[str, int], sim_matched: dict[str, int],
                  sim_readers: dict[str, int] | None = None) -> list[tuple[str, str]]:
        """(node, topic) for each data path of the loop that is not up yet: a subscription
        of a node of the loop (or a command subscription of the simulator) that has matched
        fewer publishers than the reports and the simulator have for its topic, or a
        publisher (the simulator's: ``sim_readers``) that has matched fewer subscriptions
        than the nodes of the loop have. Both ends count: a best-effort writer sends only
        to the readers it has matched."""
        reps = self._reports()
        members = self.members(sim_sent, reps)
        producers: dict[str, int] = {}
        for r in list(reps.values()) + [Report(SIM, 0, sent=sim_sent)]:
            for t in r.sent:
                producers[t] = producers.get(t, 0) + 1
        consumers: dict[str, int] = {}
        for n in members:
            for t in reps[n].recv:
                consumers[t] = consumers.get(t, 0) + 1
        out = []
        for n in sorted(members):
            r = reps[n]
            for t in sorted(r.recv):
                if r.matched.get(t, 0) < producers.get(t, 0):
                    out.append((n, t))
            for t in sorted(r.sent):
                if t in r.readers and r.readers[t] < consumers.get(t, 0):
                    out.append((n, t))
        for t in sorted(self.command_topics):
            if sim_matched.get(t, 0) < producers.get(t, 0):
                out.append((SIM, t))
        for t, n in sorted((sim_readers or {}).items()):
            if n < consumers.get(t, 0):
                out.append((SIM, t))
        return out

    def verdict(self, sim_sent: dict[str, int], outside: Iterable[str] = ()) -> Verdict:
        """After a complete wave: WAIT, QUIET or GONE (see :class:`Verdict`).

        ``sim_sent``: the simulator's newest sent stamps; ``outside``: publishers of its
        command topics that do not report (not marine_gnc nodes).
        """
        reps = self._reports()
        members = self.members(sim_sent, reps)
        gone = tuple(sorted(n for n in self.gone if n in members))
        if gone:
            self._prev = None
            return Verdict(GONE, f'{", ".join(gone)} gone (liveliness lost)', gone)
        outside = tuple(sorted(outside))
        if outside:
            return Verdict(WAIT, f'{", ".join(outside)} publish the command and do not '
                           'report their progress (not marine_gnc nodes)', outside)
        missing = self.unbalanced(sim_sent, members)
        if missing:
            self._prev = None
            n, t, s, want = missing[0]
            return Verdict(WAIT, f'{n} has not received the newest {t} (has {s}, sent '
                           f'{sorted(want)})', tuple(sorted({m[0] for m in missing})),
                           tuple(missing))
        sig = (tuple(sorted((n, reps[n].signature()) for n in members)),
               tuple(sorted(sim_sent.items())))
        if self._prev == sig:
            return Verdict(QUIET, 'every node of the loop has taken every message and sent '
                           'nothing more' if members else 'no node in the loop',
                           tuple(sorted(members)))
        self._prev = sig
        return Verdict(WAIT, 'balanced once; checking again', tuple(sorted(members)))
