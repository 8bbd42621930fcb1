"""Issue 14, acceptance 7: after a state outage the DP returns within its reference limits.

The dp_demo loop in one process (:func:`marine_gnc.runs.dp_stack.scenario_stack`): the
vessel holds the setpoint of the scenario (10 m N, 10 m E, 30 deg) until the observer stops
for 120 s. With no state the controller's watchdog sends zero tau every tick, the thrusters
stop and the vessel drifts in the current (0.8 m/s from 45 deg; dp_demo's 0.5 m/s drifts it
only 40 m), the wind and the waves. Then a new observer starts (a restarted process: its
filter initializes from the next fix, at zero velocity) and the controller gets fresh states
again. It must take the vessel back along its reference model: the reference restarts at
rest at the estimate with the setpoint kept, on a straight line with ``v_max`` as its speed
over ground, and waits for a vessel that lags it (DPControlLoop._resume and _govern).

Before the fix the controller resumed against the old reference, which had reached the
setpoint long before: the whole drift became a position error at once (issue 14: 10 m
overshoot, a 25 deg heading swing, surge up to 5.4 m/s).
``test_the_old_resume_breaks_the_bound`` runs the same outage with the restart switched off
and shows that the acceptance bounds then fail, so the figures measure the fix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.kinematics import ssa
from marine_gnc.loops.dp import DPControlLoop
from marine_gnc.loops.observer import ObserverLoop
from marine_gnc.runs.dp_stack import scenario_stack
from marine_gnc.runs.scenario import load_scenario

T_STOP = 300.0          # observer stops (after the scenario's GNSS dropout at 250-280 s)
OUTAGE = 120.0          # s
T_AFTER = 300.0         # s watched after the restart
MIN_DRIFT = 50.0        # m (acceptance 7)
SPEED_MARGIN = 1.2      # speed over ground <= 1.2 v_max (acceptance 7)
#: dp_demo's current (0.5 m/s) drifts the vessel 40 m in 120 s: a stronger one makes it 50 m+
CURRENT = {'simulator': {'current_speed': 0.8}}
MAX_HEADING_OVERSHOOT = math.radians(5.0)


class StoppedObserver:
    """An observer process that is gone: no estimate for any input."""

    def on_fix(self, *args):
        return []

    def on_imu(self, *args):
        return []

    def on_tau(self, *args):
        return []


def run_outage(t_stop: float = T_STOP, outage: float = OUTAGE,
               t_after: float = T_AFTER) -> dict:
    """dp_demo with the observer stopped over [t_stop, t_stop + outage) and restarted.

    Returns per-period arrays after the restart (t, true LF pose, body velocity, reference
    velocity) and the drift figures.
    """
    stack = scenario_stack(load_scenario('dp_demo'), CURRENT)
    stack.record = False
    stack.run(t_stop)
    sp = stack.dp.setpoint.copy()
    p_stop = stack.last_period.eta.copy()
    observer, values = stack.observer, dict(stack.observer.values)
    stack.observer = StoppedObserver()
    stack.run(t_stop + outage)
    assert stack.dp.stale, 'the watchdog did not trip during the outage'
    assert np.array_equal(stack.dp.tau, np.zeros(3))
    p_restart = stack.last_period.eta.copy()
    # a restarted observer process: a new filter, initialized from the next fix
    stack.observer = ObserverLoop(observer.name, stack.vessel, values)
    rows = []
    n_end = int(round((t_stop + outage + t_after) / stack.plant.period))
    while int(round(stack.t / stack.plant.period)) < n_end:
        out = stack.period()
        rows.append((out.t, *out.eta, *out.nu, *stack.dp.ref.output()[1]))
    a = np.array(rows)
    return {'setpoint': sp, 'p_stop': p_stop, 'p_restart': p_restart,
            't': a[:, 0], 'eta': a[:, 1:4], 'nu': a[:, 4:7], 'eta_d_dot': a[:, 7:10],
            'stack': stack}


def figures(r: dict) -> dict:
    """The acceptance figures of a run after the restart."""
    sp, eta, nu = r['setpoint'], r['eta'], r['nu']
    drift = float(np.hypot(*(r['p_restart'][:2] - r['p_stop'][:2])))
    sog = np.hypot(nu[:, 0], nu[:, 1])           # LF body velocity is over ground
    # heading: how far past the setpoint, on the far side of where the vessel came from
    e_psi = ssa(eta[:, 2] - sp[2])
    side = math.copysign(1.0, float(ssa(r['p_restart'][2] - sp[2])))
    overshoot_psi = max(0.0, float(np.max(-side * e_psi)))
    swing_psi = max(0.0, float(np.max(np.abs(e_psi)) - abs(float(e_psi[0]))))
    # position: how far past the setpoint along the way back
    d = sp[:2] - r['p_restart'][:2]
    d = d / np.linalg.norm(d)
    overshoot_p = max(0.0, float(np.max((eta[:, :2] - sp[:2]) @ d)))
    err = np.hypot(eta[:, 0] - sp[0], eta[:, 1] - sp[1])
    back = r['t'][np.argmax(err < 1.0)] - r['t'][0] if np.any(err < 1.0) else math.inf
    return {'drift': drift, 'sog_max': float(sog.max()),
            'surge_max': float(np.abs(nu[:, 0]).max()),
            'overshoot_heading': overshoot_psi, 'heading_swing': swing_psi,
            'overshoot_position': overshoot_p, 'back_within_1m': back,
            'final_error': float(err[-1]), 'heading_at_restart': float(e_psi[0])}


def report(name: str, f: dict, v_max: float) -> None:
    print(f'\n{name}: drift {f["drift"]:.1f} m in {OUTAGE:.0f} s; after the restart: max speed '
          f'over ground {f["sog_max"]:.3f} m/s (bound {SPEED_MARGIN * v_max:.2f} m/s), max |u| '
          f'{f["surge_max"]:.3f} m/s, heading {math.degrees(f["heading_at_restart"]):+.1f} deg '
          f'off at the restart, overshoot {math.degrees(f["overshoot_heading"]):.2f} deg, '
          f'swing beyond the start {math.degrees(f["heading_swing"]):.2f} deg, position '
          f'overshoot {f["overshoot_position"]:.2f} m, within 1 m after '
          f'{f["back_within_1m"]:.0f} s, error at the end {f["final_error"]:.2f} m')


@pytest.fixture(scope='module')
def outage_run():
    return run_outage()


def test_after_an_observer_outage_the_return_is_bounded_by_the_reference(outage_run):
    r = outage_run
    dp: DPControlLoop = r['stack'].dp
    v_max = float(np.min(dp.ref.v_max[:2]))
    f = figures(r)
    report('observer outage (restart from the estimate)', f, v_max)
    assert f['drift'] >= MIN_DRIFT
    assert dp.events['reference_restarts'] == 1
    assert f['sog_max'] <= SPEED_MARGIN * v_max
    assert f['overshoot_heading'] < MAX_HEADING_OVERSHOOT
    assert f['overshoot_position'] < 1.0
    # and it gets back: on station again, within the scenario's regulation figure
    assert f['final_error'] < 1.0
    # the reference kept v_max as its speed over ground on the way back (a straight line,
    # not v_max per axis), and waited for the vessel while it was still drifting away
    ref_speed = np.hypot(r['eta_d_dot'][:, 0], r['eta_d_dot'][:, 1])
    print(f'reference: max speed over ground {ref_speed.max():.3f} m/s, waited for the vessel '
          f'{dp.events["reference_waits"]} times')
    assert ref_speed.max() <= v_max * (1.0 + 1e-6)
    assert dp.events['reference_waits'] >= 1 and not dp.returning


def test_the_integrator_keeps_its_force_through_the_outage():
    """The integral force (NED) is the same after the outage as before it: nothing was
    integrated without a state, and the restart keeps it (see DPControlLoop._resume)."""
    stack = scenario_stack(load_scenario('dp_demo'), CURRENT)
    stack.record = False
    stack.run(T_STOP)
    z = stack.dp.law.z.copy()
    observer, values = stack.observer, dict(stack.observer.values)
    stack.observer = StoppedObserver()
    stack.run(T_STOP + 20.0)
    assert np.array_equal(stack.dp.law.z, z)
    stack.observer = ObserverLoop(observer.name, stack.vessel, values)
    while stack.dp.stale:
        stack.period()
    # one step integrated since: the error of that step (the reference starts at the
    # estimate, so it is small) times its dt
    step = np.abs(stack.dp.law.z - z)
    assert np.all(step <= np.array([0.5, 0.5, 0.01]))
    assert np.abs(z).max() > 1.0       # there was an integral to keep


def test_the_old_resume_breaks_the_bound(monkeypatch):
    """The same outage with the restart switched off (the controller resumes against the
    old reference): the acceptance bound fails, so the test above measures the fix."""
    monkeypatch.setattr(DPControlLoop, '_resume', lambda self, nu: None)
    r = run_outage(t_after=120.0)
    v_max = float(np.min(r['stack'].dp.ref.v_max[:2]))
    f = figures(r)
    report('observer outage (old resume, for comparison)', f, v_max)
    assert f['drift'] >= MIN_DRIFT
    assert f['sog_max'] > SPEED_MARGIN * v_max
    assert f['overshoot_heading'] >= MAX_HEADING_OVERSHOOT


# ----------------------------------------------------------------------------- the reference


def _speeds(ref: ReferenceModel3, dt: float = 0.1, n: int = 20000):
    """Speed over ground of the reference, its path, per step until it is at rest."""
    path = [ref.output()[0]]
    for _ in range(n):
        path.append(ref.update(dt=dt)[0])
    p = np.array(path)
    return np.hypot(*np.diff(p[:, :2], axis=0).T) / dt, p


def test_restart_runs_a_straight_line_with_v_max_as_the_speed_over_ground():
    """A restart 800 m away on the diagonal (the issue's largest drift): per-DOF limits move
    the reference at sqrt(2) v_max over ground, the restart at v_max, on a straight line,
    and accelerating within a_max; a new setpoint gives the per-DOF limits back."""
    kw = dict(wn=0.05, zeta=1.0, v_max=[1.0, 1.0, math.radians(3.0)],
              a_max=[0.05, 0.05, math.radians(0.3)])
    sp = np.array([10.0, 10.0, math.radians(30.0)])
    start = sp + np.array([-560.0, -570.0, math.radians(-25.0)])
    per_dof = ReferenceModel3(**kw)
    per_dof.reset(start)
    per_dof.set_setpoint(sp)
    v_dof, _ = _speeds(per_dof)
    ref = ReferenceModel3(**kw)
    ref.reset(sp)
    ref.restart(start)
    np.testing.assert_allclose(ref.setpoint, sp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref.output()[0], start, rtol=0, atol=1e-12)
    v, p = _speeds(ref)
    d = (sp[:2] - start[:2]) / np.linalg.norm(sp[:2] - start[:2])
    cross = (p[:, :2] - start[:2]) @ np.array([-d[1], d[0]])
    print(f'\n800 m restart: max speed over ground {v.max():.4f} m/s (per-DOF limits '
          f'{v_dof.max():.4f} m/s), max off the straight line {np.abs(cross).max():.2e} m, '
          f'max acceleration {np.abs(np.diff(v)).max() / 0.1:.4f} m/s^2')
    assert v_dof.max() > 1.4
    assert v.max() <= 1.0 + 1e-9 and v.max() > 0.99
    assert np.abs(cross).max() < 1e-6
    assert np.abs(np.diff(v)).max() / 0.1 <= 0.05 + 1e-6
    np.testing.assert_allclose(p[-1], sp, atol=1e-6)
    # a new setpoint is a step of its own, with the per-DOF limits again
    ref.set_setpoint(start)
    v_new, _ = _speeds(ref)
    np.testing.assert_allclose(v_new, v_dof, rtol=0, atol=1e-9)     # (from about sp)


def test_restart_of_north_and_east_keeps_the_heading_going():
    ref = ReferenceModel3(wn=0.05, v_max=[1.0, 1.0, math.radians(3.0)],
                          a_max=[0.05, 0.05, math.radians(0.3)])
    ref.reset([0.0, 0.0, 0.0])
    ref.set_setpoint([0.0, 0.0, 1.0])
    for _ in range(100):
        ref.update(dt=0.1)
    _, v0, _ = ref.output()
    psi = ref.output()[0][2]
    ref.restart([3.0, -4.0, 0.7], dofs=(0, 1))
    eta_d, v, _ = ref.output()
    assert eta_d[0] == 3.0 and eta_d[1] == -4.0 and v[0] == v[1] == 0.0
    assert eta_d[2] == psi and v[2] == v0[2] > 0.0
    # North and East go back to (0, 0) on a straight line within v_max
    v, p = _speeds(ref, n=3000)
    assert v.max() <= 1.0 + 1e-9
    assert np.abs(p[:, 0] * 4.0 + p[:, 1] * 3.0).max() < 1e-9      # on the line 4 N + 3 E = 0
    np.testing.assert_allclose(p[-1], [0.0, 0.0, 1.0], atol=1e-3)
