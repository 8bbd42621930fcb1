"""The simulator's lockstep and pacing decisions without ROS (issue 28, item 3).

:class:`marine_gnc.loops.lockstep_driver.LockstepDriver` decides, from the loop's progress
(:class:`~marine_gnc.loops.lockstep.LockstepMonitor`, fed reports here by hand) and a fake
graph, when the simulator asks a wave, resends a lost message, steps on without the
command, holds or drops the period; each test states the wall times and asserts the
decision at each one, with the timings of :class:`LockstepPolicy` (today's constants).
"""

from __future__ import annotations

import math

import pytest

from marine_gnc.loops.lockstep import LockstepMonitor, Report
from marine_gnc.loops.lockstep_driver import (
    Action, Decision, LockstepDriver, LockstepPolicy, Pacer)

CMD = '/actuators/command'
IMU, FIX, ODOM = '/imu/data', '/gnss/fix', '/odom'
T0 = 100.0          # wall time the period's measurements went out
S = 7_000_000_000   # the period's stamp (ns)


class Graph:
    """What the driver reads of the graph; every answer set by the test."""

    def __init__(self):
        self.sent = {IMU: S, FIX: S}
        self.command_topics = [CMD]
        self.sensor_topic = IMU
        self.is_settled = False
        self.outside_nodes: list = []
        self.unmatched_paths: list = []
        self.cmd_pubs = 1
        self.imu_subs = 1
        self.writers = {'/obs', '/ctl'}
        self.others: list = []          # (fq, kind)

    def settled(self):
        return self.is_settled

    def outside(self):
        return list(self.outside_nodes)

    def unmatched(self):
        return list(self.unmatched_paths)

    def best_effort(self):
        return [IMU, FIX]

    def feedback(self):
        return ['/clock']

    def command_publishers(self):
        return self.cmd_pubs

    def sensor_subscribers(self):
        return self.imu_subs

    def report_writers(self):
        return set(self.writers)

    def report_publishers(self):
        return len(self.writers)

    def nodes(self):
        for fq, kind in self.others:
            yield fq, (lambda k=kind: k)


def reports(wave: int, imu: int = S, odom: int = S, cmd: int = -1) -> list[Report]:
    """The observer and the controller of a DP loop answering ``wave``."""
    return [Report('/obs', wave, recv={IMU: imu, FIX: S}, sent={ODOM: odom},
                   matched={IMU: 1, FIX: 1}),
            Report('/ctl', wave, recv={ODOM: odom}, sent={CMD: cmd}, matched={ODOM: 1})]


class Clock:
    def __init__(self, t: float = T0):
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def setup():
    """A monitor that knows both nodes (wave 1, before the period), a driver and a graph."""
    mon = LockstepMonitor([CMD])
    mon.liveliness(2, 2, 0)
    mon.start_wave()
    for r in reports(1, imu=S - 1, odom=S - 1, cmd=S - 1):
        mon.report(r)
    clock = Clock()
    return mon, LockstepDriver(mon, clock=clock), Graph(), clock


def answer(mon: LockstepMonitor, reps: list[Report]) -> None:
    """The shell's part of an ASK: a wave goes out, the nodes answer it."""
    wave = mon.start_wave()
    for r in reps:
        r.wave = wave
        mon.report(r)


def test_policy_defaults_are_the_simulators_constants():
    p = LockstepPolicy()
    assert (p.wave_delay, p.stall_report, p.resend_after, p.drop_after, p.drop_waves,
            p.gone_grace, p.answer_lost, p.census_gap) == (0.02, 5.0, 1.0, 10.0, 5, 0.3,
                                                           2.0, 0.2)
    assert (p.recheck_balanced, p.recheck_gone, p.recheck, p.spin_slice) == (
        0.002, 0.2, 0.02, 0.02)
    assert (p.start_hold, p.start_warn_every, p.start_reask, p.start_answer_lost,
            p.match_wait, p.outside_grace) == (20.0, 10.0, 0.05, 1.0, 1.5, 1.0)
    assert (p.paused_poll, p.rtf_window) == (0.05, 1.0)


def test_first_wave_after_the_wave_delay_or_at_once_on_liveliness(setup):
    _, d, g, _ = setup
    assert d.start_period(7.0, T0) is False          # every writer known: no census wave
    assert d.tick(T0 + 0.019, g).action is Action.HOLD
    assert d.tick(T0 + 0.020, g).action is Action.ASK
    d.start_period(7.0, T0)
    d.wave_due = True                               # a writer came or went
    assert d.tick(T0 + 0.001, g).action is Action.ASK
    assert d.wave_due is False


def test_explicit_timeout_is_a_miss_and_a_settled_process_steps_on(setup):
    _, d, g, _ = setup
    d.start_period(7.0, T0, timeout=2.0)
    assert d.tick(T0 + 1.999, g).action is Action.ASK
    dec = d.tick(T0 + 2.0, g)
    assert (dec.action, dec.outcome) == (Action.STEP, 'miss')
    d.start_period(7.0, T0)                         # no timeout: never a miss
    g.is_settled = True
    dec = d.tick(T0 + 1000.0, g)
    assert (dec.action, dec.outcome) == (Action.STEP, 'settled')


def test_census_wave_for_a_writer_that_never_answered(setup):
    mon, d, g, _ = setup
    mon.liveliness(3, 1, 0)                         # a third node started
    assert d.start_period(7.0, T0) is True          # ask now
    assert d.tick(T0 + 0.1, g).action is Action.HOLD    # asked: waiting for the answers
    assert d.start_period(7.2, T0 + 0.15) is False  # within 0.2 s of the last census wave
    assert d.start_period(7.4, T0 + 0.21) is True


def test_quiet_after_two_balanced_waves(setup):
    mon, d, g, _ = setup
    d.start_period(7.0, T0)
    assert d.tick(T0 + 0.02, g).action is Action.ASK
    answer(mon, reports(0, cmd=S - 1))              # took everything, sent no command
    dec = d.tick(T0 + 0.03, g)
    assert dec.action is Action.HOLD and dec.verdict.text == 'balanced once; checking again'
    assert d.tick(T0 + 0.0319, g).action is Action.HOLD  # the recheck is 2 ms later
    assert d.tick(T0 + 0.0325, g).action is Action.ASK
    answer(mon, reports(0, cmd=S - 1))
    dec = d.tick(T0 + 0.04, g)
    assert (dec.action, dec.outcome) == (Action.STEP, 'quiet')
    assert d.count('quiet') is True and d.quiet_periods == 1
    assert d.count('command') is False


def test_quiet_with_a_path_unmatched_waits(setup):
    mon, d, g, _ = setup
    g.unmatched_paths = [('/ctl', ODOM)]
    d.start_period(7.0, T0)
    for now in (T0 + 0.02, T0 + 0.05):
        assert d.tick(now, g).action is Action.ASK
        answer(mon, reports(0, cmd=S - 1))
        d.tick(now + 0.001, g)
    dec = d.tick(T0 + 0.1, g)
    assert dec.action is Action.ASK
    answer(mon, reports(0, cmd=S - 1))
    dec = d.tick(T0 + 0.11, g)
    assert dec.action is Action.HOLD
    assert dec.verdict.text == 'data paths not matched yet: /ctl /odom'


def test_lost_answer_asks_again_and_gone_after_the_grace(setup):
    mon, d, g, _ = setup
    d.start_period(7.0, T0)
    assert d.tick(T0 + 0.02, g).action is Action.ASK
    mon.start_wave()
    mon.report(reports(mon.wave)[0])                # /ctl does not answer
    assert d.tick(T0 + 0.30, g).gone == []          # within the grace
    dec = d.tick(T0 + 0.33, g)
    assert dec.action is Action.HOLD and dec.gone == []   # no writer lost: only slow
    assert d.tick(T0 + 2.03, g).action is Action.HOLD     # 2 s: the answer was lost ...
    assert d.tick(T0 + 2.031, g).action is Action.ASK     # ... ask again
    mon.start_wave()
    mon.report(reports(mon.wave)[0])
    mon.liveliness(1, -1, 1)                        # SIGKILL: a writer lost
    assert d.tick(T0 + 2.3, g).gone == []
    assert d.tick(T0 + 2.34, g).gone == ['/ctl']    # 0.3 s after the wave
    dec = d.tick(T0 + 2.35, g)                      # complete without /ctl: time holds
    assert dec.action is Action.HOLD and dec.verdict.kind == 'gone'
    assert dec.verdict.nodes == ('/ctl',) and dec.text == ''
    assert d.tick(T0 + 2.54, g).action is Action.HOLD     # next wave 0.2 s later
    assert d.tick(T0 + 2.56, g).action is Action.ASK


def test_resend_after_one_second_drop_after_five_waves_and_ten_seconds(setup):
    mon, d, g, _ = setup
    d.start_period(7.0, T0)

    def wave(ask: float, judge: float):
        """A wave asked at T0 + ``ask``, answered by a loop whose observer lacks the
        newest imu message, judged at T0 + ``judge``."""
        assert d.tick(T0 + ask, g).action is Action.ASK
        answer(mon, reports(0, imu=S - 1))
        return d.tick(T0 + judge, g)

    dec = wave(0.02, 0.03)      # first seen missing at 0.03
    assert (dec.action, dec.resend) == (Action.HOLD, [])
    assert dec.verdict.missing == (('/obs', IMU, S - 1, {S}),)
    assert wave(0.06, 1.0).action is Action.HOLD                # 0.97 s: not yet
    dec = wave(1.1, 1.2)                                        # 1.17 s: sent again
    assert (dec.action, dec.resend, dec.text) == (Action.RESEND, [IMU], '')
    assert wave(1.3, 2.0).action is Action.HOLD                 # 0.8 s since the resend
    dec = wave(2.1, 5.0)        # fifth wave, 4.97 s: resend, no drop; the wait reported
    assert (dec.action, dec.resend) == (Action.RESEND, [IMU])
    assert dec.text.startswith('lockstep: waiting 5 s for the command of t = 7.00 s: '
                               '/obs has not received the newest /imu/data')
    dec = wave(5.1, 9.9)        # 9.87 s: not yet dropped; the next report at 10 s
    assert (dec.action, dec.text) == (Action.RESEND, '')
    dec = wave(10.1, 10.05 + 0.1)
    assert dec.action is Action.DROP and dec.resend == []
    assert dec.dropped == [('/obs', IMU, S - 1, {S})]
    assert 'never received /imu/data of t = 7.00 s' in dec.text
    assert 'idle for 10 s' in dec.text
    assert d.count('dropped') is True and d.dropped_periods == 1


def test_start_holds_until_the_loop_is_on_the_graph(setup):
    mon, d, g, clock = setup
    g.imu_subs, g.cmd_pubs = 0, 0
    g.writers.add('/late')          # a report writer that has not answered
    d.start_hold(T0)
    clock.t = T0 + 9.9
    assert d.start_tick(g) == Decision(Action.HOLD)     # no WARN before 10 s
    clock.t = T0 + 10.0
    text = d.start_tick(g).text
    assert text.startswith('lockstep: simulated time holds at 0 s')
    assert f'a subscriber of {IMU} and a publisher of {CMD} missing' in text
    assert d.start_tick(g).text == ''               # the next one 10 s later
    assert d.holding(T0 + 1e6)                      # however long
    g.imu_subs, g.cmd_pubs = 1, 1
    clock.t = T0 + 30.0
    assert d.start_tick(g).action is Action.ASK     # the first wave
    assert not d.holding(T0 + 50.0) and d.holding(T0 + 49.99)   # 20 s from now on
    clock.t = T0 + 30.04
    assert d.start_tick(g).action is Action.HOLD
    clock.t = T0 + 31.01
    assert d.start_tick(g).action is Action.ASK     # an answer lost: ask again after 1 s
    answer(mon, reports(0) + [Report('/late', 0)])
    g.unmatched_paths = [('/obs', IMU)]
    clock.t = T0 + 31.05
    assert d.start_tick(g).action is Action.HOLD    # answered, but within 0.05 s
    clock.t = T0 + 31.07
    assert d.start_tick(g).action is Action.ASK     # answered: ask again
    g.unmatched_paths = []
    clock.t = T0 + 31.08
    dec = d.start_tick(g)
    assert (dec.action, dec.outcome) == (Action.STEP, 'closed')
    assert d.start_anyway(g).endswith('a node of the loop not started?); starting anyway')


def test_start_census_waits_for_nodes_and_paths(setup):
    mon, d, g, clock = setup
    d.start_hold(T0)
    answer(mon, reports(0))
    g.others = [('/obs', 'reports'), ('/probe', 'plain'), ('/v2/sim', 'elsewhere')]
    clock.t = T0 + 1.0
    assert d.census(g) is False                     # /probe: first seen now
    clock.t = T0 + 1.99
    assert d.census(g) is False
    clock.t = T0 + 2.0
    assert d.census(g) is True                      # on the graph min(1, 1.5) s
    g.others.append(('/late', 'here'))              # a marine_gnc node here, not answered
    assert d.census(g) is False
    g.others.pop()
    g.unmatched_paths = [('/obs', IMU)]
    assert d.census(g) is False
    assert '/obs /imu/data not matched' in d.start_anyway(g)
    g.unmatched_paths = []
    g.writers.add('/late')                          # a writer that has not answered
    assert d.census(g) is False


def test_start_with_a_command_publisher_that_does_not_report(setup):
    _, d, g, clock = setup
    d.policy = LockstepPolicy(match_wait=0.1)       # a composed runner
    d.start_hold(T0)
    g.writers.add('/late')
    g.outside_nodes = ['/driver']
    assert d.start_tick(g).action is Action.ASK     # just seen
    clock.t = T0 + 0.11
    dec = d.start_tick(g)
    assert (dec.action, dec.outcome) == (Action.STEP, 'match')   # min(1, 0.1) s later


def test_pacer_deadlines_at_the_real_time_factor():
    p = Pacer()
    p.mark(10.0, 0.0)
    assert p.reset is False
    assert p.deadline(10.0, 0.05, 0.05, 1.0) == 10.05
    assert p.deadline(10.03, 0.10, 0.05, 2.0) == 10.05       # wall0 + 0.1 / 2
    # behind the baseline's future (the factor lowered): at most one step from now
    assert p.deadline(10.04, 1.0, 0.05, 1.0) == 10.04 + 0.05
    assert (p.wall0, p.sim0) == (10.04, 0.95)
    p.reset = True
    assert p.deadline(20.0, 3.0, 0.05, 4.0) == 20.0          # restarted from now
    p.start_rtf(0.0, 0.0)
    assert p.achieved(0.999, 5.0) is None
    assert p.achieved(2.0, 8.0) == 4.0
    assert p.achieved(2.5, 9.0) is None


def test_count_outcomes():
    d = LockstepDriver(LockstepMonitor([CMD]))
    assert [d.count(o) for o in ('command', 'quiet', 'dropped', 'miss', 'stop')] == [
        False, True, True, True, True]
    assert (d.quiet_periods, d.dropped_periods) == (1, 1)
    assert d.census_wave == -math.inf
