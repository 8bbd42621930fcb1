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


def test_a_lost_best_effort_message_is_sent_again_after_a_second():
    """The CI run that waited 330 s: the first gnss/fix (0.6 s) never reached the observer.
    It is resent 1 s after a wave first showed it missing, and again each second while it
    is still missing; a reliable topic (the controller's state/odom) never is."""
    mon = LockstepMonitor([CMD])
    census(mon)
    mon.start_period()
    fix = 60 * MS
    wave(mon, obs(0, imu=T2, fix=NONE, clock=T2, tau=T1), ctl(0, clock=T2),
         alloc(0, clock=T2), viz(0))
    v = mon.verdict(sim_sent(T2, fix=fix))
    assert v.kind == WAIT and v.missing == (('/kalman_observer', '/gnss/fix', NONE, {fix}),)
    best_effort = ['/imu/data', '/gnss/fix']
    assert mon.lost(v.missing, best_effort, 10.0, 1.0) == []         # first seen
    assert mon.lost(v.missing, best_effort, 10.9, 1.0) == []
    assert mon.lost(v.missing, best_effort, 11.0, 1.0) == ['/gnss/fix']
    assert mon.lost(v.missing, best_effort, 11.5, 1.0) == []
    assert mon.lost(v.missing, best_effort, 12.0, 1.0) == ['/gnss/fix'] and mon.resent == 2
    # a reliable topic in flight is only waited for
    wave(mon, obs(0, imu=T2, fix=fix, clock=T2, tau=T1, sent=T2), ctl(0, state=T1, clock=T2),
         alloc(0, clock=T2), viz(0))
    v = mon.verdict(sim_sent(T2, fix=fix))
    assert v.missing and mon.lost(v.missing, best_effort, 20.0, 1.0) == []
    assert mon.lost(v.missing, best_effort, 30.0, 1.0) == []
    # a new period starts the count again
    mon.start_period()
    assert mon.lost([('/kalman_observer', '/imu/data', T1, {T2})], best_effort, 40.0,
                    1.0) == []


def test_a_message_sent_before_its_path_matched_is_dropped_after_idle_waves():
    """A controller that joined a running loop sent its first tau before the allocation's
    subscription had matched it: the allocation answers wave after wave without it. After
    five complete waves over 10 s the message counts as never coming (and only then)."""
    mon = LockstepMonitor([CMD])
    census(mon)
    mon.start_period()
    missing = (('/allocation', '/control/tau', NONE, {T2}),)
    assert mon.dropped(missing, 0.0, 10.0) == []
    for k in range(1, 4):
        assert mon.dropped(missing, 3.0 * k, 10.0) == []     # 4 waves by 9 s
    assert mon.dropped(missing, 9.9, 10.0) == []              # 5 waves, but 9.9 s
    assert mon.dropped(missing, 10.0, 10.0) == list(missing)
    mon.start_period()                                        # a new period: counted anew
    assert mon.dropped(missing, 20.0, 10.0) == []
    # five waves in quick succession are not enough either
    for k in range(6):
        assert mon.dropped((('/dp_controller', '/state/odom', T1, {T2}),), 30.0 + 0.1 * k,
                           10.0) == []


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


def test_a_node_that_answered_no_wave_yet_holds_the_period_while_it_is_alive():
    """The flaky acceptance 2 of issue 14: the controller started after the lockstep start
    and every period's command came before a wave was needed, so the monitor had never seen
    it; SIGKILLed, the loop left without it had no members and the periods went quiet
    (simulated time ran on, nobody named). Its live writer now counts: the wave is not
    complete without it, the simulator asks it at once (``unseen``), and once it answered
    its loss names it."""
    mon = LockstepMonitor([CMD])
    wave(mon, obs(0), alloc(0), viz(0))                 # the census, before the controller
    mon.start_period()
    mon.liveliness(4, +1, 0)                            # the controller's writer is up
    assert mon.unseen() == 1
    wave(mon, obs(0, imu=T1, fix=T1, clock=T1, sent=T1), alloc(0, clock=T1), viz(0))
    assert not mon.complete()                           # no verdict without it
    wave(mon, obs(0, imu=T1, fix=T1, clock=T1, sent=T1), ctl(0, state=T1, clock=T1, sent=T1),
         alloc(0, tau=T1, clock=T1, sent=T1), viz(0))
    assert mon.complete() and mon.unseen() == 0 and '/dp_controller' in mon.expected()
    mon.start_period()
    mon.liveliness(3, -1, +1)                           # SIGKILL
    wave(mon, obs(0, imu=T2, fix=T1, clock=T2, sent=T2), alloc(0, tau=T1, clock=T2, sent=T1),
         viz(0))
    assert mon.newly_gone() == ['/dp_controller']
    assert mon.verdict(sim_sent(T2)).kind == GONE


def test_the_start_waits_for_a_path_of_data_not_only_the_clock():
    """The other half of that flake: the controller was not on the graph at the lockstep
    start; the allocation hears /clock, so it alone was 'the loop', the start went ahead
    and every period went quiet. Without the controller the loop is not closed."""
    mon = LockstepMonitor([CMD])
    health = '/actuators/health'
    sent = dict(sim_sent(NONE), **{health: NONE})
    allocation = alloc(0)
    allocation.recv[health] = NONE
    wave(mon, obs(0), allocation, viz(0))
    assert mon.members(sent) == {'/allocation'}         # through /clock and the health
    assert not mon.closed(sent, ['/clock', health])
    assert mon.closed(sent, ['/clock'])                 # the health alone closes it
    wave(mon, obs(0), ctl(0), allocation, viz(0))
    assert mon.closed(sent, ['/clock', health])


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


def test_the_simulator_sends_the_newest_best_effort_message_again(domain_id):
    """The shell of :meth:`LockstepMonitor.lost`: the simulator republishes exactly the
    period's message (same stamp and content) on a best-effort sensor topic, and only
    there."""
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import Imu, NavSatFix

    from marine_gnc.loops.lockstep import Verdict
    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.simulator import Simulator
    from support.rosutil import Probe
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    sim = Simulator(context=ctx)
    probe = Probe(domain_id, 'resend_probe')
    try:
        probe.listen(Imu, c.IMU, c.SENSOR_QOS)
        probe.listen(NavSatFix, c.GNSS, c.SENSOR_QOS)
        assert probe.spin_until(lambda: sim.pub_imu.get_subscription_count() > 0, 10.0)
        assert {'/imu/data', '/gnss/fix'} <= set(sim.lockstep.best_effort())
        assert '/ground_truth/odom' not in sim.lockstep.best_effort()    # reliable: never resent

        def period():
            step = sim.loop.step()
            while step.period is None:
                step = sim.loop.step()
            sim.publish_measurements(step.period)
        for _ in range(50):                     # until the probe's reader has matched too
            period()
            if probe.spin_until(lambda: probe.msgs[c.IMU], 0.1):
                break
        probe.msgs[c.IMU].clear()
        period()
        assert probe.spin_until(lambda: probe.msgs[c.IMU], 5.0)
        sim.lockstep.resend(['/imu/data'], Verdict('wait', '', ('/kalman_observer',)))
        assert probe.spin_until(lambda: len(probe.msgs[c.IMU]) >= 2, 5.0)
        first, again = probe.msgs[c.IMU][:2]
        assert again.header.stamp == first.header.stamp
        assert again.orientation == first.orientation
        assert again.angular_velocity == first.angular_velocity
    finally:
        probe.close()
        sim.destroy_node()
        rclpy.shutdown(context=ctx)
