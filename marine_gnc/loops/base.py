"""What every loop object shares: status, stamp admission, watchdogs, exact-time pairing.

Pure Python/numpy, no rclpy. A loop object is the whole decision logic of one node kind
(scheduling, gating, pairing, watchdog policy, law choice): it takes typed inputs with their
stamps (seconds) and the node-clock time ``now`` where a decision depends on it, and returns
its outputs; :meth:`Loop.status` says what ``/diagnostics`` reports. A ROS node, a composed
process, the in-process batch runner and a Dask worker all run the same object, so they make
the same decisions bit for bit.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import math
from typing import Any, Callable

#: diagnostic levels (diagnostic_msgs/DiagnosticStatus values)
OK, WARN, ERROR = 0, 1, 2


@dataclass
class Status:
    """What ``/diagnostics`` reports for a loop: level, one-line message, key/values."""

    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)


class Refused(ValueError):
    """An input the loop refuses; the loop keeps its last good state.

    Attributes
    ----------
    topic : str
        The input (ROS topic name) the refused value came from.
    reason : str
        Why, for the throttled log line and the ``refused <topic>`` counter.
    """

    def __init__(self, topic: str, reason: str):
        self.topic = topic
        self.reason = reason
        super().__init__(f'{topic}: {reason}')


#: default of ``future_stamp_tolerance`` (s): how far ahead of the node's own clock a stamp
#: may be: ten control periods of 0.1 s. An input may be processed before the ``/clock``
#: message of its period: in the composed runner (measurements delivered in the process,
#: ``/clock`` through DDS) sim-time nodes saw measurements 0.3 s (three periods) ahead of
#: their clock, and refusing them stalled the lockstep. A bag's or driver's latency is the
#: other way round.
FUTURE_STAMP_TOLERANCE = 1.0


#: default of ``max_input_rate`` (Hz): a sensor input (GNSS, IMU) stamped closer than
#: 1 / rate after the last one taken is dropped unread; 0 (the default) bounds nothing. Opt
#: in with the craft's sensor rates in mind (real IMU drivers publish at up to a few hundred
#: Hz): on by default it also dropped messages that tools and tests stamp with the wall clock
#: microseconds apart.
MAX_INPUT_RATE = 0.0


def rate_reason(t_ns: int, last_ns: int, max_rate: float) -> str | None:
    """Reason to drop a sensor message stamped ``t_ns`` that follows the last one taken
    (``last_ns``, 0: none) by less than 1 / ``max_rate`` (Hz; 0: no bound), else None.

    The bound is on the stamps, not on the wall clock: the same messages are dropped on a
    loaded machine and a quiet one, in lockstep and in real time (issue 24: a flood of
    fresh stamps costs a header read each, not a decode and an estimator step)."""
    if max_rate <= 0.0 or last_ns == 0 or t_ns - last_ns >= 1e9 / max_rate:
        return None
    return (f'{(t_ns - last_ns) * 1e-9:.6f} s after the last one, above max_input_rate '
            f'{max_rate:g} Hz')


#: margin (s) of the out-of-order reference below the node clock (:class:`StampGuard`)
STAMP_MARGIN = 1e-6


def future_reason(t: float, now: float | None, tolerance: float) -> str | None:
    """Reason to refuse a stamp ``t`` (s) more than ``tolerance`` (s) ahead of the node's
    clock ``now`` (s; None: no clock known, nothing is refused), else None."""
    if now is None or now <= 0.0 or t <= now + tolerance:
        return None
    return (f'future stamp {t:.3f} s, {t - now:.3f} s ahead of the node clock {now:.3f} s '
            f'(future_stamp_tolerance {tolerance:g} s)')


def input_status(values: dict, topic: str, received: float | None, now: float,
                 enabled: bool, stale: bool, timeout: float, age_key: str,
                 action: str) -> Status | None:
    """The status a control loop's feedback input decides, or None (fresh and enabled).

    WARN ``waiting for <topic>`` before the first message; else ``values[age_key]`` is set
    to its age and the status is OK ``disabled``, or ERROR ``<topic> stale (<age> s):
    <action>`` when ``stale`` or the age exceeds ``timeout`` (s).
    """
    if received is None:
        return Status(WARN, f'waiting for {topic}', values)
    age = now - received
    values[age_key] = f'{age:.2f}'
    if not enabled:
        return Status(OK, 'disabled', values)
    if stale or age > timeout:
        return Status(ERROR, f'{topic} stale ({age:.1f} s): {action}', values)
    return None


def try_designs(names: list[str], build: Callable[[str], Any], running: str
                ) -> tuple[Any, str | None]:
    """Build the law of each name in turn (the first is the selected one), so that a later
    switch to any of them cannot fail.

    Returns
    -------
    (law, reason)
        The selected law (None if its design failed) and, at the first ValueError, the
        reason to refuse (``'<name> design refused: ...; running law "<running>" kept'``),
        else None. Laws after the failing one are not built.
    """
    chosen = None
    for name in names:
        try:
            law = build(name)
        except ValueError as exc:
            return chosen, f'{name} design refused: {exc}; running law "{running}" kept'
        if name == names[0]:
            chosen = law
    return chosen, None


def refused(what: str, build: Callable[[], Any]) -> str | None:
    """``'<what> refused: <reason>'`` when ``build()`` raises ValueError, else None."""
    try:
        build()
    except ValueError as exc:
        return f'{what} refused: {exc}'
    return None


class StampGuard:
    """Out-of-order stamp checks per input: zero stamps and stamps not newer than the last
    accepted one are refused (``allow_equal``: equal ones pass, e.g. commands).

    With a node clock (``clock``: a function returning the node-clock time in s, set by the
    node shell; None in the in-process runs, which then behave exactly as before) a stamp
    more than ``tolerance`` s ahead of the clock is refused as a *future stamp* (counted in
    :attr:`future`), and a stamp ahead of the clock that is accepted never becomes the
    out-of-order reference beyond the clock: the reference is min(stamp, now). One injected
    message stamped ahead can then neither move the time line nor lock the real stream out
    (the real message of the same period is still accepted; an exact repeat of the newest
    stamp is still refused).
    """

    def __init__(self, clock: Callable[[], float] | None = None,
                 tolerance: float = FUTURE_STAMP_TOLERANCE):
        self.last: dict[str, float] = {}
        self.ref: dict[str, float] = {}
        self.clock = clock
        self.tolerance = tolerance
        self.future: Counter = Counter()

    def check(self, topic: str, t: float, allow_equal: bool = False) -> str | None:
        """Reason to refuse stamp ``t`` (s) on ``topic``, or None."""
        if t <= 0.0:
            return 'zero stamp'
        if self.clock is not None:
            reason = future_reason(t, self.clock(), self.tolerance)
            if reason:
                self.future[topic] += 1
                return reason
        last = self.last.get(topic)
        if last is None:
            return None
        ref = self.ref.get(topic, last)
        if t < ref or (t == last and not allow_equal):
            return f'out-of-order stamp {t:.3f} s (last {last:.3f} s)'
        return None

    def accept(self, topic: str, t: float) -> None:
        """Record the stamp of an accepted input."""
        self.last[topic] = t
        if self.clock is not None:
            now = self.clock()
            if 0.0 < now < t:
                # 1 us below the clock: the clock's seconds (ns * 1e-9) and a stamp's
                # (sec + nanosec * 1e-9) of the same instant may differ by a rounding
                self.ref[topic] = now - STAMP_MARGIN
                return
        self.ref.pop(topic, None)

    def admit(self, topic: str, t: float, allow_equal: bool = False) -> None:
        """Check and accept stamp ``t``; :class:`Refused` when it is out of order."""
        reason = self.try_admit(topic, t, allow_equal)
        if reason:
            raise Refused(topic, reason)

    def try_admit(self, topic: str, t: float, allow_equal: bool = False) -> str | None:
        """:meth:`check` and, when it passes, :meth:`accept`: the reason to refuse, or None
        (accepted)."""
        if self.clock is None and not self.ref and t > 0.0:
            # without a clock (the in-process runs) every reference is the last stamp: the
            # checks of check() and accept()'s bookkeeping in one test, a few times a period
            last = self.last.get(topic)
            if last is None or t > last or (allow_equal and t == last):
                self.last[topic] = t
                return None
        reason = self.check(topic, t, allow_equal)
        if reason is None:
            self.accept(topic, t)
        return reason

    def clear(self) -> None:
        """Forget every stamp (a reset, a clock jump backwards); the clock is kept."""
        self.last.clear()
        self.ref.clear()


#: an input stamped this far (s) behind the node's clock says the clocks disagree (a node
#: on the wall clock fed by a simulator's time line: about 1.8e9 s)
CLOCK_MISMATCH = 3600.0
#: this many future stamps on one input within one diagnostics report say the clocks disagree
#: (the other way round: a driver on the wall clock, the node on sim time)
FUTURE_RUN = 5


class ClockCheck:
    """Every stamped input against the node's own clock (the node shell applies it to each
    subscription before the callback runs).

    A stamp more than ``tolerance`` s ahead of the clock is refused (:func:`future_reason`,
    counted in :attr:`future` per input); no message, however stamped, moves the node's
    time line. :meth:`mismatch` says when the clock and the inputs' time line disagree:
    :data:`FUTURE_RUN` future stamps on an input since the last report (:meth:`report`), or its
    newest stamp more than
     ``lag_bound`` (default :data:`CLOCK_MISMATCH`) s behind the clock (sim time against wall
    time).
    """

    def __init__(self, tolerance: float = FUTURE_STAMP_TOLERANCE,
                 lag_bound: float = CLOCK_MISMATCH):
        self.tolerance = tolerance
        self.lag_bound = lag_bound      # 0: the lag is not checked
        self.future: Counter = Counter()
        self.streak: Counter = Counter()    # future stamps since the last report
        self.lead: dict[str, float] = {}
        self.lag: dict[str, float] = {}

    def check(self, topic: str, t: float, now: float) -> str | None:
        """Reason to refuse stamp ``t`` (s) of ``topic`` at node-clock time ``now``."""
        reason = future_reason(t, now, self.tolerance)
        if reason:
            self.future[topic] += 1
            self.streak[topic] += 1
            self.lead[topic] = t - now
            return reason
        if now > 0.0 and t > 0.0:
            self.lag[topic] = now - t
        return None

    def mismatch(self) -> str | None:
        """One line when the node's clock disagrees with its inputs' time line, else None."""
        for topic, n in sorted(self.streak.items()):
            if n >= FUTURE_RUN:
                return (f'clock mismatch: {n} {topic} stamped up to {self.lead[topic]:.3f} s '
                        f'ahead of this node\'s clock, refused (use_sim_time?)')
        for topic, lag in sorted(self.lag.items()):
            if 0.0 < self.lag_bound < lag:
                return (f'clock mismatch: {topic} stamped {lag:.0f} s behind this node\'s '
                        f'clock (use_sim_time?)')
        return None

    def report(self) -> str | None:
        """:meth:`mismatch` for one diagnostics report; the future stamps counted towards
        it start again."""
        out = self.mismatch()
        self.streak.clear()
        return out

    def clear(self) -> None:
        """Forget the streaks and lags (a reset, a clock jump); the counters stay."""
        self.streak.clear()
        self.lead.clear()
        self.lag.clear()


class Watchdog:
    """Tracks the age of an input on the node's clock (sim or wall)."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.last: float | None = None

    def feed(self, now: float) -> None:
        """Record a fresh input at time ``now`` (s)."""
        self.last = now

    def age(self, now: float) -> float:
        """Seconds since the last input (inf if none)."""
        return math.inf if self.last is None else now - self.last

    def stale(self, now: float) -> bool:
        """True when no input arrived within the timeout."""
        return self.age(now) > self.timeout

    def restart(self, now: float) -> None:
        """The clock jumped to ``now``: an input that had arrived counts as arrived at
        ``now``, so the timeout runs from the jump (neither stuck on an arrival time in the
        future nor tripped at once); one that never arrived stays missing."""
        if self.last is not None:
            self.last = now


class HoldOne:
    """Hold at most one input until its companion message arrives (exact-time pairing).

    The pattern of message_filters' exact-time policy reduced to what the loop needs: a
    primary input (a state, an IMU tick) waits while ``due()`` says its companion (the bias
    or tau of the same step) is missing; the companion releases it, and so does the next
    primary input, which never waits behind a lost companion (counted in ``late``).
    ``run`` returns the step's output; :meth:`offer` and :meth:`release` return the outputs
    of the steps they ran (a list, possibly empty).
    """

    def __init__(self, run: Callable[..., Any]):
        self.run = run
        self.item: tuple | None = None
        self.late = 0

    def offer(self, due: Callable[[], bool], *args: Any) -> list:
        """A new primary input: flush a held one first, then hold this one while due()."""
        out = []
        if self.item is not None:
            self.late += 1
            out += self.release()
        if due():
            self.item = args
        else:
            out.append(self.run(*args))
        return out

    def release(self) -> list:
        """Run the held input now (a companion arrived, or a newer input displaced it)."""
        if self.item is None:
            return []
        item, self.item = self.item, None
        return [self.run(*item)]

    def drop(self) -> None:
        """Forget the held input without running it (it belongs to a time line that the
        clock has left)."""
        self.item = None


def _is_time(x: Any) -> bool:
    """A time value of an attribute: None (none yet) or a real number (not a bool)."""
    return x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))


def declared(cls: type, kind: str) -> frozenset[str]:
    """The attribute names a loop class declares in ``kind`` (``'TIME_ATTRS'`` or
    ``'CLOCK_ATTRS'``), collected along its MRO (a subclass adds to its bases' lists)."""
    return frozenset(n for c in cls.__mro__ for n in vars(c).get(kind, ()))


class _LoopType(type):
    """Records, once a loop is built, the values its declared stamp attributes
    (:attr:`Loop.TIME_ATTRS`) had at construction (None, or a -inf/+inf "no stamp yet"):
    :meth:`Loop.clear_time` puts them back."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        loop = super().__call__(*args, **kwargs)
        names = declared(cls, 'TIME_ATTRS')
        loop._stamp_defaults = {k: v for k, v in vars(loop).items()
                                if k in names and _is_time(v)}
        return loop


class Loop(metaclass=_LoopType):
    """Base of the loop objects: refusal counters, a status hook and time jumps.

    Subclasses raise :class:`Refused` from their input methods (after counting it with
    :meth:`refuse`, which :meth:`guard` does for them) and implement :meth:`status`.

    Notes
    -----
    Time jumps. A simulated clock that jumps backwards (a simulator restart, a bag played
    in a loop) leaves every time the loop remembers in a future that may take hours to
    come: each stamp is refused as out of order, the step dt from the previous stamp is
    negative and a watchdog never trips. :meth:`time_jump` makes the loop start a clean
    time line at ``now``: :meth:`clear_time` (every loop gets it from this class) and the
    loop's own :meth:`on_time_jump`. What :meth:`clear_time` finds, by type or because the
    loop class declares it (:attr:`CLOCK_ATTRS`, :attr:`TIME_ATTRS`, collected along the
    MRO; a renamed attribute stays in the list or the time-jump test fails):

    - the stamp history (:class:`StampGuard` attributes): cleared, the next stamp of every
      input is accepted;
    - watchdog timers (:class:`Watchdog` attributes and the node-clock attributes of
      :attr:`CLOCK_ATTRS`, when an input arrived or the loop started): an input that had
      arrived counts as arrived at ``now``;
    - the previous stamps and condition starts of :attr:`TIME_ATTRS`: back to their value
      at construction (None, -inf), so the first step after the jump is a first step;
    - an input held for its companion (:class:`HoldOne`): dropped, it belongs to the old
      time line.

    A declared attribute is reset only while it holds a time (None or a number, not a
    bool).
    """

    #: stamps of the loop's time line (the previous input's stamp, from which the next
    #: step's dt is taken; the start of a condition): a time jump puts them back to their
    #: value at construction
    TIME_ATTRS: tuple[str, ...] = ()
    #: node-clock times (when an input arrived, when the loop started): a time jump sets
    #: them to the jump's ``now`` where they hold a time
    CLOCK_ATTRS: tuple[str, ...] = ()

    def __init__(self):
        self.refused: Counter = Counter()
        self.stamps = StampGuard()
        self.events: Counter = Counter()

    def refuse(self, topic: str, reason: str) -> Refused:
        """Count a refusal and return the exception to raise."""
        self.refused[topic] += 1
        return Refused(topic, reason)

    def went_stale(self, received: float | None, now: float, timeout: float,
                   text: Callable[[float], str], log: Callable[[str, str], None]) -> bool:
        """Watchdog tick at ``now``: True, and ``self.stale`` set, when the input last
        received at ``received`` is older than ``timeout`` (s); the first such tick logs
        ``text(age)`` at ``'error'`` through ``log(level, text)``. False before any input
        or while it is fresh (``self.stale`` unchanged)."""
        if received is None:
            return False
        age = now - received
        if not age > timeout:
            return False
        if not self.stale:
            log('error', text(age))
        self.stale = True
        return True

    def admit_stamp(self, topic: str, t: float, allow_equal: bool = False) -> None:
        """Refuse (counted) an out-of-order stamp, else accept it."""
        reason = self.stamps.try_admit(topic, t, allow_equal)
        if reason:
            raise self.refuse(topic, reason)

    def status(self, now: float) -> Status:
        """What ``/diagnostics`` reports at node-clock time ``now``."""
        return Status(OK, 'ok')

    # ------------------------------------------------------------------ time jumps
    def clear_time(self, now: float) -> None:
        """Forget the time line: stamp history, watchdog timers (restarted at ``now``),
        previous stamps and held inputs (see the class docstring). The loop's other state
        (estimates, integrators, setpoints, parameters) is kept."""
        defaults = getattr(self, '_stamp_defaults', {})
        clocks = declared(type(self), 'CLOCK_ATTRS')
        for name, value in list(vars(self).items()):
            if isinstance(value, StampGuard):
                value.clear()
            elif isinstance(value, Watchdog):
                value.restart(now)
            elif isinstance(value, HoldOne):
                value.drop()
            elif name in clocks and value is not None and _is_time(value):
                setattr(self, name, float(now))
            elif name in defaults and _is_time(value):
                setattr(self, name, defaults[name])

    def on_time_jump(self, now: float) -> str:
        """Hook: the loop's own restart after :meth:`clear_time` (the reply text).

        Default: the loop's ``reset()`` where it has one (an observer restarts its filter,
        a controller its integrator and reference), else nothing.
        """
        reset = getattr(self, 'reset', None)
        if callable(reset):
            return reset() or 'restarted'
        return 'time line cleared'

    def time_jump(self, now: float) -> str:
        """The clock jumped (backwards) to ``now`` (s): start a clean time line
        (:meth:`clear_time`, then :meth:`on_time_jump`); counted in ``events['time_jumps']``.
        Returns what was done, for the log line."""
        self.clear_time(now)
        self.events['time_jumps'] += 1
        return self.on_time_jump(now)

    def restart(self, now: float) -> str | None:
        """``~/reset``: the loop's own ``reset()`` (its reply) and a clean time line
        (:meth:`clear_time`), so that a reset really resets: stamps older than the last
        one are accepted again."""
        reset = getattr(self, 'reset', None)
        reply = reset() if callable(reset) else None
        self.clear_time(now)
        return reply
