"""The lockstep decision without ROS (:mod:`marine_gnc.loops.lockstep`): when can the command
of a period no longer come, who is gone, which nodes make up the loop.

The DP loop of dp_demo as the reports describe it: the simulator sends imu/data, gnss/fix
and /clock, the observer turns them into state/odom and state/bias, the controller into
control/tau, the allocation into actuators/command (and achieved_tau back to the observer).
Stamps in ns of simulated time.
"""

from __future__ import annotations

from marine_gnc.loops.lockstep import (decode, encode, GONE, LockstepMonitor, NONE, QUIET,
                                       Report, WAIT)

CMD = '/actuators/command'
MS = 1_000_000
T1, T2 = 100 * MS, 200 * MS


def sim_sent(t: int, fix: int = T1) -> dict:
    return {'/imu/data': t, '/gnss/fix': fix, '/clock': t, '/ground_truth/odom': t}


def obs(w, imu=NONE, fix=NONE, clock=NONE, tau=NONE, sent=NONE) -> Report:
    return Report('/kalman_observer', w,
                  recv={'/imu/data': imu, '/gnss/fix': fix, '/clock': clock,
                        '/allocation/achieved_tau': tau},
                  sent={'/state/odom': sent, '/state/bias': sent})


def ctl(w, state=NONE, clock=NONE, sent=NONE) -> Report:
    return Report('/dp_controller', w, recv={'/state/odom': state, '/state/bias': state,
                                             '/dp/setpoint': NONE, '/clock': clock},
                  sent={'/control/tau': sent})


def alloc(w, tau=NONE, clock=NONE, sent=NONE) -> Report:
    return Report('/allocation', w, recv={'/control/tau': tau, '/clock': clock},
                  sent={CMD: sent, '/allocation/achieved_tau': sent})


def viz(w) -> Report:
    return Report('/visualization', w, recv={'/state/odom': NONE}, sent={})


def wave(mon: LockstepMonitor, *reports) -> int:
    w = mon.start_wave()
    for r in reports:
        mon.report(Report(r.node, w, r.recv, r.sent, r.matched, r.readers))
    return w


def census(mon: LockstepMonitor) -> None:
    wave(mon, obs(0), ctl(0), alloc(0), viz(0))
    mon.start_period()


def test_the_loop_is_the_path_from_the_sensors_to_the_command():
    mon = LockstepMonitor([CMD])
    census(mon)
    assert mon.members(sim_sent(T1)) == {'/kalman_observer', '/dp_controller', '/allocation'}


def test_first_period_without_an_estimate_is_quiet_after_two_equal_waves():
    """t = 0.1 s: the observer took the fix and the IMU message and published nothing."""
    mon = LockstepMonitor([CMD])
    census(mon)
    done = (obs(0, imu=T1, fix=T1, clock=T1), ctl(0, clock=T1), alloc(0, clock=T1), viz(0))
    wave(mon, *done)
    assert mon.complete()
    v = mon.verdict(sim_sent(T1))
    assert v.kind == WAIT and v.text.startswith('balanced once')
    wave(mon, *done)
    assert mon.verdict(sim_sent(T1)).kind == QUIET


def test_a_message_in_flight_keeps_the_wait():
    """The observer has taken imu(0.2) and sent state(0.2); the controller has not taken it:
    however often asked, that is no quiet period."""
    mon = LockstepMonitor([CMD])
    census(mon)
    mon.start_period()
    for _ in range(3):
        wave(mon, obs(0, imu=T2, fix=T1, clock=T2, tau=T1, sent=T2),
             ctl(0, state=T1, clock=T2, sent=T1), alloc(0, tau=T1, clock=T2, sent=T1), viz(0))
        v = mon.verdict(sim_sent(T2))
        assert v.kind == WAIT and '/dp_controller' in v.text and '/state' in v.text
    # nor while the observer has not taken the simulator's imu/data yet
    wave(mon, obs(0, imu=T1, fix=T1, clock=T2, tau=T1, sent=T1),
         ctl(0, state=T1, clock=T2, sent=T1), alloc(0, tau=T1, clock=T2, sent=T1), viz(0))
    assert '/kalman_observer has not received the newest /imu/data' in \
        mon.verdict(sim_sent(T2)).text


def test_a_slow_node_is_waited_for_and_never_named_gone():
    mon = LockstepMonitor([CMD])
    census(mon)
    wave(mon, obs(0, imu=T1), alloc(0), viz(0))         # the controller has not answered
    assert not mon.complete() and mon.newly_gone() == []
    mon.liveliness(4, +1, 0)                            # a new writer is no loss
    assert mon.newly_gone() == []


def test_a_lost_writer_names_the_node_that_stopped_answering_and_holds_time():
    mon = LockstepMonitor([CMD])
    census(mon)
    mon.liveliness(3, -1, +1)                           # SIGKILL: alive down, not-alive up
    wave(mon, obs(0, imu=T1, fix=T1, clock=T1), alloc(0, clock=T1), viz(0))
    assert mon.newly_gone() == ['/dp_controller'] and mon.complete()
    v = mon.verdict(sim_sent(T1))
    assert v.kind == GONE and v.nodes == ('/dp_controller',)
    # the restarted node is back; it cannot have what was sent before it existed
    w = wave(mon, obs(0, imu=T1, fix=T1, clock=T1, sent=T1), ctl(0), alloc(0, clock=T1),
             viz(0))
    assert '/dp_controller' not in mon.gone and mon.joined['/dp_controller'] == w
    wave(mon, obs(0, imu=T1, fix=T1, clock=T1, sent=T1), ctl(0), alloc(0, clock=T1), viz(0))
    assert mon.verdict(sim_sent(T1)).kind in (WAIT, QUIET)
    wave(mon, obs(0, imu=T1, fix=T1, clock=T1, sent=T1), ctl(0), alloc(0, clock=T1), viz(0))
    assert mon.verdict(sim_sent(T1)).kind == QUIET
    # from the next period on it is held to what it is sent
    mon.start_period()
    wave(mon, obs(0, imu=T2, fix=T1, clock=T2, sent=T2), ctl(0, clock=T2),
         alloc(0, clock=T2), viz(0))
    assert mon.verdict(sim_sent(T2)).kind == WAIT


def test_a_lapse_that_recovers_names_nobody():
    mon = LockstepMonitor([CMD])
    census(mon)
    mon.liveliness(3, -1, +1)
    mon.liveliness(4, +1, -1)                           # the writer asserted itself again
    wave(mon, obs(0), alloc(0), viz(0))
    assert mon.newly_gone() == []


def test_a_gone_node_outside_the_loop_does_not_hold_time():
    mon = LockstepMonitor([CMD])
    census(mon)
    mon.liveliness(3, -1, 0)                            # visualization ended
    done = (obs(0, imu=T1, fix=T1, clock=T1), ctl(0, clock=T1), alloc(0, clock=T1))
    wave(mon, *done)
    assert mon.newly_gone() == ['/visualization']
    mon.verdict(sim_sent(T1))
    wave(mon, *done)
    assert mon.verdict(sim_sent(T1)).kind == QUIET


def test_a_command_publisher_that_does_not_report_is_waited_for():
    mon = LockstepMonitor([CMD])
    wave(mon)
    assert mon.verdict(sim_sent(T1), outside=['/probe']).kind == WAIT


def test_unmatched_data_paths_are_named():
    mon = LockstepMonitor([CMD])
    r = obs(0)
    r.matched = {'/imu/data': 0}
    wave(mon, r, ctl(0), alloc(0))
    out = mon.unmatched(sim_sent(T1), {CMD: 1}, {'/imu/data': 1})
    assert ('/kalman_observer', '/imu/data') in out


def test_reports_survive_the_wire():
    r = Report('/n', 7, {'/a': 5}, {'/b': NONE}, {'/a': 1}, {'/b': 2})
    back = decode('/n', 7, encode(r))
    assert back == r
