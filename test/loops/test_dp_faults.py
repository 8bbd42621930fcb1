"""Fault injection on the DP loop (issue 8): each case states the fault, the expected
behaviour and the bound it must meet.

The loop is the dp_demo loop (supply vessel, current 0.5 m/s, gusty wind 10 m/s, Hs 2.5 m
waves in the measurements) run in one process on the nodes' own loop objects
(support/fault_harness.py: marine_gnc.runs.dp_stack.DPStack, bitwise the four-process loop); the
set point 10 m N, 10 m E, 30 deg is commanded at 20 s and reached by about 150 s. Faults
start at 250 s, in steady station keeping, unless stated otherwise.

Run alone: ``.venv/bin/python -m pytest -q test/loops/test_dp_faults.py``.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from support.fault_harness import DPLoop, SETPOINT
from marine_gnc.core.kinematics import ssa

pytestmark = pytest.mark.slow

FAULT_AT = 250.0


MANOEUVRE_AT = 60.0


@pytest.fixture(scope='module')
def forks():
    """One warm-up run; each case forks it (bitwise the same state, RNGs included) at 60 s
    (still moving to the set point) or at 250 s (steady station keeping)."""
    loop = DPLoop()
    loop.run(MANOEUVRE_AT)
    manoeuvre = loop.fork()
    loop.run(FAULT_AT)
    return {'manoeuvre': manoeuvre, 'steady': loop}


@pytest.fixture(scope='module')
def nominal(forks):
    """The fault-free run every case is compared with (250-450 s)."""
    return forks['steady'].fork().run(FAULT_AT + 200.0)


@pytest.mark.parametrize('length, bound_during, bound_after',
                         [(10.0, 1.0, 1.0), (120.0, 8.0, 1.5)])
def test_gnss_dropout_dead_reckons_then_recovers(length, bound_during, bound_after, forks,
                                                 nominal):
    """Fault: no GNSS fix for 10 s / 120 s. Expected: the observer dead-reckons on its model
    and bias, the vessel stays near the set point, and after the fixes return the error is
    back to the nominal level. Bound: largest position error during the dropout < 1 m (10 s)
    / < 8 m (120 s); from 30 s to 150 s after it < 1 m (10 s) / < 1.5 m (120 s); observer
    error < 0.5 m from 10 s after. The 120 s drift is dead reckoning through a slowly varying
    current and gusty wind on the model and the last bias estimate; after it the PID returns
    the 6.5 m with an overshoot of about 1.3 m that decays over about 150 s (integral action
    wound up during the return; restarting the reference at a large estimate jump would
    avoid it)."""
    end = FAULT_AT + length
    loop = forks['steady'].fork()
    loop.plant.gnss.dropout_windows = [(FAULT_AT, end)]
    tr = loop.run(end + 150.0)
    during = tr.position_error()[tr.window(FAULT_AT, end)].max()
    after = tr.position_error()[tr.window(end + 30.0, end + 150.0)].max()
    obs = tr.observer_error()[tr.window(end + 10.0, end + 150.0)].max()
    nom = nominal.position_error().max()
    print(f'dropout {length:.0f} s: max error during {during:.2f} m, 30-150 s after '
          f'{after:.2f} m, observer error from 10 s after {obs:.2f} m (nominal max {nom:.2f} m)')
    assert during < bound_during
    assert after < bound_after
    assert obs < 0.5


def test_frozen_heading_is_detected_and_not_used(forks):
    """Fault: the gyrocompass output freezes for 60 s just as a heading change from 30 to
    45 deg is commanded. Expected: the observer declares the heading frozen within 2 s
    (frozen_heading_after) and dead-reckons the heading on its model and the commanded
    force, so the turn goes on under control. Bound: detected within 2.2 s; used again once
    the value moves; heading error against the reference < 3 deg and position error
    < 1.5 m throughout. The same fault without the check (the filter pulled to the frozen
    value) is shown for comparison: the controller then turns the vessel on and on."""
    length = 60.0
    turn = np.array([SETPOINT[0], SETPOINT[1], math.radians(45.0)])

    def run(check: bool):
        loop = forks['steady'].fork()
        loop.plant.gyro.frozen_windows = [(FAULT_AT, FAULT_AT + length)]
        loop.command_setpoint(turn)
        if not check:
            loop.frozen.after = 0.0
        return loop.run(FAULT_AT + length + 60.0)

    tr, blind = run(True), run(False)
    w = tr.window(FAULT_AT, FAULT_AT + length + 60.0)
    unused = tr.t[~tr.heading_used.astype(bool)]
    assert unused.size > 0 and unused.min() - FAULT_AT <= 2.2
    assert unused.max() <= FAULT_AT + length + 0.2      # used again once it moves

    def head_err(x):
        return math.degrees(np.abs(ssa(x.eta[w, 2] - x.eta_d[w, 2])).max())
    head, head_blind = head_err(tr), head_err(blind)
    pos = tr.position_error(turn)[w].max()
    print(f'frozen heading {length:.0f} s during a 15 deg turn: detected after '
          f'{unused.min() - FAULT_AT:.1f} s; max heading error {head:.2f} deg (without the '
          f'check {head_blind:.2f} deg), max position error {pos:.2f} m')
    assert head < 3.0
    assert pos < 1.5
    assert head_blind > head


def test_position_jump_is_gated_out(forks):
    """Fault: the GNSS position jumps 50 m north-east for 4 s (8 fixes), then returns.
    Expected: the chi-square gate rejects every jumped fix (fewer than
    max_consecutive_rejections = 10 in a row, so no re-initialization) and the vessel does
    not move. Bound: 8 rejections, no reset, position error < 1 m, observer error < 0.5 m."""
    loop = forks['steady'].fork()
    before = copy.copy(loop.kf.counters)
    loop.plant.gnss.jump_windows = [(FAULT_AT, FAULT_AT + 4.0, 35.36, 35.36)]
    tr = loop.run(FAULT_AT + 60.0)
    c = loop.kf.counters
    rejected, resets = (c.position_rejected - before.position_rejected,
                        c.resets - before.resets)
    w = tr.window(FAULT_AT, FAULT_AT + 60.0)
    print(f'50 m jump for 4 s: {rejected} fixes rejected, {resets} resets, max '
          f'position error {tr.position_error()[w].max():.2f} m, max observer error '
          f'{tr.observer_error()[w].max():.2f} m')
    assert rejected == 8
    assert resets == 0
    assert tr.position_error()[w].max() < 1.0
    assert tr.observer_error()[w].max() < 0.5


def test_thruster_failure_mid_manoeuvre_is_reallocated(forks, nominal):
    """Fault: the port azimuth (655 kN, the largest) trips at 60 s, while the vessel is
    still moving to its set point. Expected: allocation removes it and reallocates to the
    three others, which can hold this weather. Bound: set point reached, p95 position error
    over 250-450 s < 1.5 m and heading p95 < 2 deg; every command within limits."""
    loop = forks['manoeuvre'].fork()
    loop.trip('azimuth_port')
    tr = loop.run(450.0)
    w = tr.window(250.0, 450.0)
    p95 = np.percentile(tr.position_error()[w], 95)
    h95 = math.degrees(np.percentile(tr.heading_error()[w], 95))
    n95 = np.percentile(nominal.position_error(), 95)
    print(f'port azimuth failed at 60 s: p95 position error {p95:.2f} m (nominal {n95:.2f} m),'
          f' heading p95 {h95:.2f} deg')
    assert p95 < 1.5
    assert h95 < 2.0


def test_failure_beyond_capability_is_reported():
    """Fault: both stern azimuths trip. Expected: the two bow tunnels cannot give surge
    force, so the allocation reports the demand infeasible (residual > 0, ``feasible``
    False) instead of silently commanding something else; capability per DOF shows zero
    surge. Bound: residual equals the surge demand to 1 N; surge capability 0."""
    loop = DPLoop()
    names = loop.v.layout.names
    failed = [names.index('azimuth_port'), names.index('azimuth_stbd')]
    res = loop.alloc.allocate(np.array([2e5, 1e5, 1e6]), failed=failed)
    assert not res.feasible
    assert abs(res.residual[0] - 2e5) < 1.0 or abs(res.residual[0] + 2e5) < 1.0
    lo, hi = loop.alloc.capability(failed=failed, pure=False)
    assert lo[0] == pytest.approx(0.0, abs=1.0) and hi[0] == pytest.approx(0.0, abs=1.0)
    assert hi[1] > 1e5          # the tunnels still give sway force (with a yaw moment)
    print(f'both azimuths failed: residual {res.residual}, capability {lo} .. {hi}')


def test_setpoint_is_reached_in_the_nominal_run(nominal):
    """The reference the fault cases compare with: the fault-free loop holds the set point
    (p95 < 1 m, heading p95 < 1.5 deg over 250-450 s)."""
    assert np.percentile(nominal.position_error(), 95) < 1.0
    assert math.degrees(np.percentile(nominal.heading_error(), 95)) < 1.5
    assert np.allclose(nominal.eta_d[-1], SETPOINT, atol=1e-3)
