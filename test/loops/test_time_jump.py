"""Issue 14, acceptance 6 (the loop core): a clock jump backwards resets each loop's time line.

A simulator restart or a bag played in a loop sends the clock back, here from 1700.5 s to
35.6 s (the issue's figures). Without :meth:`Loop.time_jump` every loop refuses the new
stamps as out of order (``out-of-order stamp 35.600 s (last 1700.500 s)``) and its watchdog
is stuck: the last input seems to have arrived in the future, so no timeout trips until the
clock passes 1700 s again. After ``time_jump(35.6)`` each loop class accepts the new stamps,
its outputs are finite, its watchdog runs from the jump (not tripped at once, tripped one
timeout after the last input), and ``restart`` (``~/reset``) clears the stamp history.
The DP loop, holding station when the clock goes back to 0 s, continues without a bump in
tau (the bound of the law switch in test_dp_fl_ned.py: the integral force kept to 1e-9).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable

import numpy as np
import pytest

from marine_gnc.control import heading as ap
from marine_gnc.control import rrd
from marine_gnc.loops.allocation import AllocationLoop
from marine_gnc.loops.autopilot import AutopilotLoop
from marine_gnc.loops.base import declared, Loop, Refused, Watchdog
from marine_gnc.loops.dp import VESSEL as VESSEL_SPEC, DPControlLoop, parameter_specs
from marine_gnc.loops.guidance import PARAMS as GUIDANCE_PARAMS, GuidanceLoop
from marine_gnc.loops.observer import ObserverLoop
from marine_gnc.loops.plant import make_plant_loop
from marine_gnc.loops.rrd import PARAMS as RRD_PARAMS, RRDLoop
from marine_gnc.models.craft import load_craft
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.params import defaults
from support.restart import restart_simulator

T_OLD = 1700.5        # the last stamp before the jump (s)
T_NEW = 35.6          # the clock after the jump (s)
V = load_vessel('supply_vessel')
SHIP = load_craft('container_ship')
PSI = math.radians(30.0)


def finite(*xs) -> bool:
    return all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in xs)


@dataclass
class Case:
    """One loop class: how to build it, feed one step of inputs at time t (stamp and node
    clock), check its outputs, and ask whether its watchdog reports the input missing."""

    name: str
    build: Callable[[], Loop]
    feed: Callable[[Loop, float], list]
    timeout: Callable[[Loop], float]
    tripped: Callable[[Loop, float], bool]


# ----------------------------------------------------------------------------- observer
def _obs_feed(lp: ObserverLoop, t: float) -> list:
    p = np.array([20.0, -8.0]) + 0.01 * (t - T_NEW)
    out = []
    if round(t * 10) % 5 == 0:                 # GNSS at 2 Hz
        out += lp.on_fix(p, t)
    est = lp.on_imu(t + 0.05, PSI, now=t + 0.05)
    assert all(finite(e.eta, e.nu, e.bias, e.eta_w, e.P_eta, e.P_nu) for e in est)
    return out + est


# ----------------------------------------------------------------------------- dp
def _dp() -> DPControlLoop:
    return DPControlLoop(V, defaults([VESSEL_SPEC] + parameter_specs(V)))


def _dp_feed(lp: DPControlLoop, t: float) -> list:
    out = lp.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), t, t)
    assert all(finite(tau) for _, tau in out)
    return out


# ----------------------------------------------------------------------------- allocation
TAU6 = np.array([5e4, 2e4, 0.0, 0.0, 0.0, 1e6])


def _alloc_feed(lp: AllocationLoop, t: float) -> list:
    out = lp.on_tau(TAU6, t, t)
    assert finite(out.thrust, out.angle, out.shaft_speed, out.tau_achieved)
    return [out]


def _alloc_tripped(lp: AllocationLoop, now: float) -> bool:
    lp.on_watchdog(now)
    return lp.stale


# ----------------------------------------------------------------------------- autopilot
DESIGN = ap.AutopilotDesign(SHIP, 7.3, 'container_ship')


def _ap_feed(lp: AutopilotLoop, t: float) -> list:
    lp.on_state(t, np.array([7.3, 0.0, 0.001]), 0.0, 0.0, t)
    out = lp.on_imu(t, np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.001]), t)
    assert out is not None and finite(out.position, out.velocity, out.effort)
    return [out]


# ----------------------------------------------------------------------------- guidance
def _guidance() -> GuidanceLoop:
    v = defaults(GUIDANCE_PARAMS)
    v['waypoints'] = None
    lp = GuidanceLoop(v)
    lp.on_route(np.array([[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0]]), 0.0)
    return lp


def _guidance_feed(lp: GuidanceLoop, t: float) -> list:
    out = lp.on_state(np.array([50.0 + 0.1 * t, 5.0, 0.0]), np.zeros(3), t, t)
    assert out is not None and finite(out.heading, out.cross_track)
    return [out]


def _guidance_tripped(lp: GuidanceLoop, now: float) -> bool:
    lp.on_watchdog(now)
    return lp.stale


# ----------------------------------------------------------------------------- rrd
def _rrd() -> RRDLoop:
    v = defaults(rrd.design_specs(SHIP))
    v.update(defaults(RRD_PARAMS))
    lp = RRDLoop(SHIP, v)
    lp.on_odom(np.array([7.3, 0.1, 0.0]))
    lp.on_heading(0.1)
    return lp


def _rrd_feed(lp: RRDLoop, t: float) -> list:
    out = lp.on_imu(0.01, 0.001, 0.1, 0.0005, t, t)
    assert out is not None and out.refused is None and finite(out.u)
    return [out]


CASES = [
    Case('observer', lambda: ObserverLoop('kalman', V, {}), _obs_feed,
         lambda lp: float(lp.values['imu_timeout']),
         lambda lp, now: lp.imu_watch.stale(now)),
    Case('dp', _dp, _dp_feed, lambda lp: lp.state_timeout,
         lambda lp, now: lp.on_watchdog(now) is not None),
    Case('allocation', lambda: AllocationLoop(V, {}, now=T_OLD - 20.0), _alloc_feed,
         lambda lp: float(lp.values['tau_timeout']), _alloc_tripped),
    Case('autopilot', lambda: AutopilotLoop(DESIGN, {}), _ap_feed,
         lambda lp: float(lp.values['state_timeout']),
         lambda lp, now: lp.on_watchdog(now) is not None),
    Case('guidance', _guidance, _guidance_feed,
         lambda lp: float(lp.values['state_timeout']), _guidance_tripped),
    # the RRD loop has no input watchdog (its roll timeout compares each sample's own
    # stamp with the clock); its time memory is the recovery timer, tested below
    Case('rrd', _rrd, _rrd_feed, lambda lp: 0.0, lambda lp, now: False),
]
IDS = [c.name for c in CASES]


def _old_time_line(case: Case) -> Loop:
    """A loop that ran 20 s up to T_OLD."""
    lp = case.build()
    for k in range(201):
        case.feed(lp, round(T_OLD - 20.0 + 0.1 * k, 1))
    return lp


@pytest.mark.parametrize('case', CASES, ids=IDS)
def test_without_time_jump_new_stamps_are_refused_and_the_watchdog_is_stuck(case):
    lp = _old_time_line(case)
    with pytest.raises(Refused, match=r'out-of-order stamp 35\.6'):
        case.feed(lp, T_NEW)
    if case.timeout(lp) > 0.0:
        # no input after the jump for 3 timeouts: the watchdog does not see it
        assert not case.tripped(lp, T_NEW + 3.0 * case.timeout(lp))


@pytest.mark.parametrize('case', CASES, ids=IDS)
def test_after_time_jump_new_stamps_are_accepted_outputs_finite_watchdog_runs(case):
    lp = _old_time_line(case)
    refused = sum(lp.refused.values())
    reply = lp.time_jump(T_NEW)
    assert isinstance(reply, str) and reply
    assert lp.events['time_jumps'] == 1
    timeout = case.timeout(lp)
    if timeout > 0.0:
        # restarted at the jump: not tripped at once
        assert not case.tripped(lp, T_NEW + 0.5 * timeout)
    outs = []
    for k in range(1, 101):
        outs += case.feed(lp, round(T_NEW + 0.1 * k, 1))
    assert outs and sum(lp.refused.values()) == refused
    t_last = round(T_NEW + 10.0, 1)
    if timeout > 0.0:
        assert not case.tripped(lp, t_last + 0.5 * timeout)
        assert case.tripped(lp, t_last + timeout + 0.2)


@pytest.mark.parametrize('case', CASES, ids=IDS)
def test_reset_service_clears_the_stamp_history(case):
    """``~/reset`` (Loop.restart): the loop's own reset and a clean time line, on the same
    clock: a stamp older than the last one is accepted afterwards."""
    lp = _old_time_line(case)
    with pytest.raises(Refused):
        case.feed(lp, T_OLD - 5.0)
    lp.restart(T_OLD)
    assert case.feed(lp, T_OLD - 5.0) is not None
    for k in range(1, 20):
        case.feed(lp, round(T_OLD - 5.0 + 0.1 * k, 1))
    assert lp.refused[next(iter(lp.refused))] == 1       # only the one before the reset


def test_observer_restarts_its_filter_at_the_new_position():
    """The estimator restarts (ObserverLoop.reset, the default Loop.on_time_jump) and
    initializes from the first fix after the jump, where the vessel is now."""
    lp = _old_time_line(CASES[0])
    assert lp.estimator.initialized
    lp.time_jump(T_NEW)
    assert not lp.estimator.initialized and lp.gnss_buffer == [] and lp.t_filter is None
    p_new = np.array([-300.0, 150.0])
    assert lp.on_fix(p_new, T_NEW + 0.5) == []
    est = lp.on_imu(T_NEW + 0.55, PSI, now=T_NEW + 0.55)
    assert len(est) == 1
    lever = V.gnss_antenna[:2] if hasattr(V, 'gnss_antenna') else np.zeros(2)
    assert np.hypot(*(est[0].eta[:2] - p_new)) <= np.hypot(*lever) + 1e-6


def test_allocation_watchdog_before_the_first_tau_runs_from_the_jump():
    """``started`` (the node-clock start, the watchdog's reference before the first tau)
    is moved to the jump too: no tau ever, the zero thrust goes out one timeout after it."""
    lp = AllocationLoop(V, {}, now=T_OLD)
    lp.time_jump(T_NEW)
    assert lp.on_watchdog(T_NEW + 0.5) is None
    out = lp.on_watchdog(T_NEW + 1.2)
    assert out is not None and not np.any(out.thrust)


def test_rrd_roll_recovery_timer_restarts_after_the_jump():
    """Roll feedback suspended on bad roll data comes back ``roll_recovery`` s after the
    data is good again; the timer started on the old time line would never run out."""
    def run(jump: bool) -> bool:
        lp = _rrd()
        t = T_OLD - 20.0
        for _ in range(50):
            t = round(t + 0.1, 1)
            lp.on_imu(math.radians(80.0), 0.0, 0.1, 0.0, t, t)     # beyond roll_limit
        for _ in range(5):
            t = round(t + 0.1, 1)
            lp.on_imu(0.01, 0.0, 0.1, 0.0, t, t)                   # good again: timer starts
        assert lp.fault and lp.good_since is not None
        if jump:
            lp.time_jump(T_NEW)
        t = T_NEW
        for _ in range(int(10.0 * (lp.values['roll_recovery'] + 2.0))):
            t = round(t + 0.1, 1)
            if not jump:
                lp.stamps.clear()      # (without the jump only the stamp history is cleared)
            lp.on_imu(0.01, 0.0, 0.1, 0.0, t, t)
        return not lp.fault
    assert run(jump=True)
    assert not run(jump=False)


# ----------------------------------------------------------------------------- plant
NAMES = V.layout.names


def test_plant_accepts_commands_of_the_new_time_line_and_lockstep_waits_again():
    """A simulator whose clients' clock went back (their commands are stamped on the new
    time line): without the jump the commands are refused and the lockstep never waits
    (the old command stamp counts as in time for every period); after it, both work."""
    def plant():
        lp = make_plant_loop('supply_vessel', {}, V)
        lp.command(NAMES, [], [], [1e4] * 4, T_OLD)
        return lp
    lp = plant()
    out = lp.step_period()
    assert not lp.command_due(out.t)            # stuck: the stamp of 1700.5 s is "in time"
    with pytest.raises(Refused, match='out-of-order'):
        lp.command(NAMES, [], [], [0.0] * 4, out.t)
    lp.time_jump(out.t)
    assert lp.command_due(out.t)
    lp.command(NAMES, [], [], [2e4] * 4, out.t)
    assert not lp.command_due(out.t)
    out = lp.step_period()
    assert lp.command_due(out.t) and finite(out.eta, out.nu)


# ----------------------------------------------------------------------------- dp bumpless
def test_dp_holding_station_continues_bumpless_after_a_jump_back_to_zero():
    """The DP holds station with an integral force built up (an offset first, then at the
    setpoint with the reference at rest there). The clock goes back to 0 s: after
    ``time_jump(0.0)`` the next state (stamp 0.1 s) gives the same tau as before the jump,
    within the bound of the bumpless law switch (test_dp_fl_ned.py: 1e-9 of the integral
    force), with no NaN; the stale-state watchdog then runs on the new clock."""
    lp = _dp()
    sp = np.array([0.0, 0.0, 0.3])
    lp.on_setpoint(sp, 0.5)
    t = 1.0
    for _ in range(400):                     # offset: the integrator winds up
        lp.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), t, t)
        t = round(t + 0.5, 1)
    for _ in range(6000):                    # at the setpoint: the reference settles on it
        (_, tau_before), = lp.on_state(sp, np.zeros(3), t, t)
        t = round(t + 0.5, 1)
    f = lp.law.integral_tau(sp[2])
    assert np.abs(f).max() > 1e3
    assert lp.time_jump(0.0).startswith('stamps cleared')
    (t_out, tau_after), = lp.on_state(sp, np.zeros(3), 0.1, 0.1)
    print(f'\ntau before the jump {tau_before}, after {tau_after}, integral force {f}')
    assert t_out == 0.1 and finite(tau_after)
    np.testing.assert_allclose(tau_after, tau_before, rtol=1e-9, atol=1e-9 * np.abs(f).max())
    np.testing.assert_allclose(lp.law.integral_tau(sp[2]), f, rtol=1e-9,
                               atol=1e-9 * np.abs(f).max())
    assert lp.events['reference_restarts'] == 1
    for k in range(2, 50):
        (_, tau), = lp.on_state(sp, np.zeros(3), 0.1 * k, 0.1 * k)
        np.testing.assert_allclose(tau, tau_before, rtol=1e-9, atol=1e-9 * np.abs(f).max())
    assert lp.on_watchdog(5.3) is None and lp.on_watchdog(6.0) is not None


def test_dp_setpoint_scheduled_on_the_old_time_line_is_dropped():
    lp = _dp()
    lp.on_state(np.zeros(3), np.zeros(3), T_OLD, T_OLD)
    lp.on_setpoint(np.array([5.0, 0.0, 0.0]), T_OLD + 10.0)
    assert lp.scheduled is not None
    lp.time_jump(T_NEW)
    assert lp.scheduled is None
    assert any('dropped' in text for _, text in lp.drain_log())


# ----------------------------------------------------------------------------- the rule
def test_the_declared_lists_name_every_loops_time_attributes():
    """What Loop.clear_time resets in each loop class: the node-clock and stamp attributes
    it declares (CLOCK_ATTRS, TIME_ATTRS) and its watchdogs (a renamed attribute would show
    up here as missing from the list)."""
    found = {}
    for case in CASES:
        lp = case.build()
        names = declared(type(lp), 'TIME_ATTRS') | declared(type(lp), 'CLOCK_ATTRS')
        found[case.name] = sorted(
            k for k, v in vars(lp).items()
            if (k in names or isinstance(v, Watchdog))
            and (v is None or isinstance(v, (int, float, Watchdog))) and not isinstance(v, bool))
    print('\n' + '\n'.join(f'{k}: {", ".join(v)}' for k, v in found.items()))
    assert found['dp'] == ['bias_first_stamp', 'bias_received', 'bias_stamp',
                           'state_received', 'state_stamp', 'velocity_received']
    assert set(found['observer']) >= {'imu_watch', 'last_gnss_stamp', 't_filter'}
    assert set(found['allocation']) >= {'last_received', 'last_stamp', 'started'}
    assert set(found['autopilot']) >= {'imu_received', 'imu_stamp', 'odom_received'}
    assert set(found['guidance']) >= {'state_received', 't_state'}
    assert set(found['rrd']) >= {'good_since', 'imu_received', 'stamp_prev'}


def test_time_jump_keeps_what_is_not_time():
    """Estimates, integrators, setpoints and parameters survive clear_time."""
    lp = _old_time_line(CASES[1])
    z, sp, values = lp.law.z.copy(), lp.setpoint.copy(), dict(lp.values)
    lp.clear_time(T_NEW)
    assert np.array_equal(lp.law.z, z) and np.array_equal(lp.setpoint, sp)
    assert lp.values == values and lp.state_stamp is None and lp.state_received == T_NEW
    assert lp.bias_stamp == -math.inf and lp.bias_first_stamp == math.inf


def test_defaults_are_recorded_per_instance():
    """The construction values of the stamp attributes are those of the instance (the
    record is made once the outermost __init__ has returned)."""
    lp = _dp()
    assert lp._stamp_defaults == {'state_stamp': None, 'bias_stamp': -math.inf,
                                  'bias_first_stamp': math.inf}

    class Sub(DPControlLoop):
        TIME_ATTRS = ('extra_stamp',)

        def __init__(self, *a: Any):
            super().__init__(*a)
            self.extra_stamp = 7.0
    sub = Sub(V, dict(lp.values))
    assert sub._stamp_defaults['extra_stamp'] == 7.0


# ----------------------------------------------------------------------------- in the loop
def test_simulator_restart_mid_run_every_loop_recovers_within_2_s():
    """Acceptance 6 in one process: the simulator restarts 300 s into dp_demo (vessel back
    at its initial state, 14 m from the setpoint, clock at 0). With the time jump the
    observer restarts from the first fix, the controller resumes from its first estimate
    within 2 s and takes the vessel to the setpoint along the restarted reference (never
    farther from it than at the restart); without it every state is refused, the watchdog
    holds zero thrust and the vessel drifts off."""
    r = restart_simulator(jump=True)
    d0 = r['dist'][0]
    back = r['t'][np.argmax(r['dist'] < 1.0)] if np.any(r['dist'] < 1.0) else math.inf
    two = restart_simulator(jump=True, outage=2.0)        # the bound: a 2 s outage more
    old = restart_simulator(jump=False, t_after=120.0)
    print(f'\nsimulator restart: control resumed {r["recovered"]:.1f} s after it; distance '
          f'to the setpoint {d0:.2f} m at the restart, max {r["dist"].max():.3f} m (with a 2 s '
          f'state outage after the restart {two["dist"].max():.3f} m), within 1 m after '
          f'{back:.0f} s, {r["refused"]} refusals; without the time jump: {old["refused"]} '
          f'refusals, {old["dist"][-1]:.1f} m off after 120 s')
    assert r['recovered'] is not None and r['recovered'] <= 2.0
    assert r['refused'] == 0
    assert r['dist'].max() - d0 <= two['dist'].max() - two['dist'][0]
    assert r['dist'][-1] < 1.0
    assert old['recovered'] is None and old['refused'] > 1000
    assert old['dist'][-1] > d0 + 10.0
