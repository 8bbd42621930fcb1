"""DPControlLoop without ROS: the dp_controller's decisions on plain arrays and stamps.

The recorded golden dp_demo run replayed into the loop gives the recorded control tau bit for
bit; the dt rule, the hold of the first state, setpoint scheduling, bias pairing by stamp,
refusals, the stale-state watchdog, enable/disable/reset, live re-design (bumpless) and the
diagnostics are checked on the loop object directly.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from support import golden
from marine_gnc.core import frames
from marine_gnc.control.dp.registry import REGISTRY, make_law
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.kinematics import Rz
from marine_gnc.loops.base import ERROR, OK, WARN, Refused
from marine_gnc.loops.dp import FIRST_DT, DPControlLoop, law_keys
from support.dp_loop import SPECS, V, loop, values

BAG = Path(__file__).resolve().parents[1] / 'data' / 'golden' / 'dp_demo_pid_bag'


def info(lp: DPControlLoop) -> list[str]:
    return [text for _, text in lp.drain_log()]


# ----------------------------------------------------------------------------- parameters


def test_specs_are_the_nodes_parameters():
    names = [s.name for s in SPECS]
    assert names[:8] == ['vessel', 'law', 'state_timeout', 'watchdog_period', 'enabled',
                         'tau_max', 'feedforward', 'bias_feedforward']
    assert names[-4:] == ['reference.wn', 'reference.zeta', 'reference.v_max',
                          'reference.a_max']
    assert len(names) == len(set(names))
    law = SPECS[1]
    assert law.choices == REGISTRY.names()
    assert law.choices[:6] == ('pid', 'lqr', 'pd_bias', 'backstepping',
                               'backstepping_accel', 'wopc')
    assert law.description.startswith(
        'control law: pid (nonlinear PID, 12.2.10), lqr (LQ, 13.1.6), pd_bias (PD + bias, '
        '13.451), backstepping (13.406), backstepping_accel (13.414-13.439), wopc '
        '(weather-optimal, 13.525)')
    # pd_bias shares the pid group, backstepping_accel the backstepping group
    assert REGISTRY.keys_of('pd_bias') == REGISTRY.keys_of('pid')
    assert REGISTRY.keys_of('backstepping_accel') == REGISTRY.keys_of('backstepping')
    for name in REGISTRY.names():
        assert set(REGISTRY.keys_of(name)) <= set(law_keys())
    tau_max = next(s for s in SPECS if s.name == 'tau_max')
    assert tau_max.check([1e5, 1e5]) == 'needs 3 values, got 2'
    assert next(s for s in SPECS if s.name == 'pid.kp').check([0.0] * 9) is None


@pytest.mark.parametrize('name', ['pid', 'lqr', 'pd_bias', 'backstepping',
                                  'backstepping_accel', 'wopc'])
def test_from_params_equals_make_law_with_the_same_arguments(name):
    """from_params at the defaults builds what make_law builds from the same arguments."""
    v = values(law=name)
    a = REGISTRY[name].from_params(V, v)
    kw = {'tau_max': v['tau_max']}
    b = make_law(name, V, **kw)
    assert type(a) is type(b) and a.name == name
    args = ([1.0, -2.0, 0.3], [0.1, 0.0, 0.01], np.zeros(3), np.zeros(3), np.zeros(3), 0.1)
    np.testing.assert_array_equal(a.update(*args), b.update(*args))


# ----------------------------------------------------------------------------- golden replay


def _replay(lp: DPControlLoop) -> dict[int, tuple]:
    from marine_gnc.bags import BagReader
    got: dict[int, tuple] = {}

    def keep(out):
        for t, tau in out:
            got.setdefault(frames.sec_to_ns(t), tuple(float(x) for x in tau))

    with BagReader(BAG) as r:
        for topic, t_ns, m in r.messages(['state/odom', 'state/bias', 'dp/setpoint']):
            now = t_ns * 1e-9
            t = frames.stamp_to_sec(m.header.stamp)
            if topic == 'state/odom':
                eta, nu = frames.odom_to_eta_nu(m)
                keep(lp.on_state(eta, nu, t, now))
            elif topic == 'state/bias':
                keep(lp.on_bias(frames.bias_from_wrench(m), t, now))
            else:
                lp.on_setpoint(frames.pose_to_eta(m), t)
    return got


def _recorded_tau() -> dict[int, tuple]:
    from marine_gnc.bags import BagReader
    with BagReader(BAG) as r:
        return {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec:
                (m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z)
                for _, _, m in r.messages(['control/tau'])}


@pytest.mark.repro
def test_golden_dp_demo_replayed_into_the_loop_gives_the_recorded_tau():
    """Regression against the recording: within golden's stated tolerance (issue 23)."""
    lp = loop(law='pid')
    got = _replay(lp)
    rec = _recorded_tau()
    assert len(rec) > 500
    assert set(got) == set(rec), sorted(set(got) ^ set(rec))[:5]
    rows = sorted(rec)
    ref = np.array([(t * 1e-9, *rec[t]) for t in rows])
    out = np.array([(t * 1e-9, *got[t]) for t in rows])
    assert golden.excess(ref, out) <= 1.0, golden.excess(ref, out)
    assert lp.refused == {}
    assert np.allclose(lp.setpoint, [10.0, 10.0, math.radians(30.0)])
    text = info(lp)
    assert any(s.startswith('no setpoint yet: holding the first received position') for s in text)
    assert any(s.startswith('setpoint N 10.00 m, E 10.00 m, heading 30.0 deg') for s in text)


# ----------------------------------------------------------------------------- control steps


def test_first_state_is_held_and_dt_rule():
    """tau equals the law fed by the reference model with dt = FIRST_DT first, then
    min(t - t_prev, state_timeout)."""
    lp = loop(law='pid', state_timeout=0.5)
    law = make_law('pid', V, tau_max=lp.values['tau_max'])
    ref = ReferenceModel3(wn=[0.05] * 3, zeta=[1.0] * 3, v_max=[1.0, 1.0, math.radians(3.0)],
                          a_max=[0.05, 0.05, math.radians(0.3)])
    eta0 = np.array([3.0, -1.0, 0.2])
    ref.reset(eta0)
    ref.set_setpoint(eta0)
    out = lp.on_state(eta0, np.zeros(3), 10.0, 100.0)
    assert len(out) == 1 and out[0][0] == 10.0
    np.testing.assert_allclose(out[0][1], 0.0, atol=1e-6)     # holds the first position
    np.testing.assert_array_equal(out[0][1], law.update(eta0, np.zeros(3),
                                                        *ref.update(dt=FIRST_DT), FIRST_DT))
    assert info(lp)[0].startswith('no setpoint yet: holding the first received position '
                                  'N 3.00 m, E -1.00 m, heading 11.5 deg')
    lp.on_setpoint(np.array([10.0, 5.0, 0.5]), 9.0)     # older than the state: applied now
    ref.set_setpoint(np.array([10.0, 5.0, 0.5]))
    assert info(lp) == ['setpoint N 10.00 m, E 5.00 m, heading 28.6 deg']
    prev = 10.0
    for t in (10.2, 10.3, 12.0):                      # a gap: dt = state_timeout
        dt = min(t - prev, 0.5)
        eta = eta0 + [0.1, 0.0, 0.0]
        (stamp, tau), = lp.on_state(eta, np.zeros(3), t, 100.0 + t)
        want = law.update(eta, np.zeros(3), *ref.update(dt=dt), dt)
        assert stamp == t
        np.testing.assert_array_equal(tau, want)
        prev = t
    assert dt == 0.5
    assert np.abs(tau).max() > 0


def test_stamp_object_is_handed_back():
    lp = loop()
    token = object()
    (stamp, _), = lp.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0, token)
    assert stamp is token


def test_setpoint_ahead_of_the_state_is_scheduled_for_its_stamp():
    lp = loop()
    lp.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0)
    info(lp)
    sp = np.array([5.0, 5.0, 0.1])
    lp.on_setpoint(sp, 1.3)
    assert info(lp) == ['setpoint scheduled for t = 1.30 s']
    lp.on_state(np.zeros(3), np.zeros(3), 1.2, 1.2)
    assert np.array_equal(lp.setpoint, np.zeros(3)) and lp.scheduled is not None
    lp.on_state(np.zeros(3), np.zeros(3), 1.3, 1.3)
    assert lp.scheduled is None and np.array_equal(lp.setpoint, sp)
    assert info(lp) == ['setpoint N 5.00 m, E 5.00 m, heading 5.7 deg']
    # beyond the schedule horizon (600 s): applied at once
    lp.on_setpoint(np.array([1.0, 0.0, 0.0]), 1.3 + 601.0)
    assert np.array_equal(lp.setpoint, [1.0, 0.0, 0.0]) and lp.scheduled is None


def _bias_run(bias_first: bool) -> list:
    lp = loop(law='pd_bias')
    b = np.array([2e3, -1e3, 3e4])
    taus = []
    lp.on_bias(b, 0.5, 0.5)                      # the stream began before the first state
    for k in range(1, 6):
        t = 0.5 + 0.1 * k
        eta = np.array([0.1 * k, 0.0, 0.2])
        if bias_first:
            assert lp.on_bias(b * k, t, t) == []
            out = lp.on_state(eta, np.zeros(3), t, t)
        else:
            assert lp.on_state(eta, np.zeros(3), t, t) == []     # held for its bias
            assert lp.hold.item is not None
            out = lp.on_bias(b * k, t, t)
        assert len(out) == 1 and out[0][0] == t
        taus.append(out[0][1])
    return taus


def test_bias_pairs_with_the_state_of_its_stamp_in_either_order():
    a, b = _bias_run(True), _bias_run(False)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # the bias of the step is fed forward: -R^T b (13.451)
    lp = loop(law='pd_bias', bias_feedforward=False)
    lp.on_bias(np.array([2e3, -1e3, 3e4]), 0.5, 0.5)
    c = [lp.on_state(np.array([0.1 * k, 0.0, 0.2]), np.zeros(3), 0.5 + 0.1 * k,
                     0.5 + 0.1 * k)[0][1] for k in range(1, 6)]
    np.testing.assert_allclose(a[4] - c[4], -Rz(0.2).T @ (5 * np.array([2e3, -1e3, 3e4])),
                               rtol=1e-6)


def test_late_bias_releases_the_held_state_at_the_next_state():
    lp = loop()
    lp.on_bias(np.zeros(3), 0.5, 0.5)
    assert lp.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0) == []
    out = lp.on_state(np.zeros(3), np.zeros(3), 1.1, 1.1)      # the 1.0 bias never came
    assert [t for t, _ in out] == [1.0]
    assert lp.hold.late == 1 and lp.hold.item is not None
    # a stale bias stream (older than state_timeout on the node clock) is not waited for
    lp2 = loop()
    lp2.on_bias(np.zeros(3), 0.5, 0.5)
    assert [t for t, _ in lp2.on_state(np.zeros(3), np.zeros(3), 3.0, 3.0)] == [3.0]


def test_refusals_are_counted():
    lp = loop()
    lp.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0)
    with pytest.raises(Refused) as exc:
        lp.on_state(np.zeros(3), np.zeros(3), 0.5, 1.1)
    assert exc.value.topic == 'state/odom' and 'out-of-order' in exc.value.reason
    with pytest.raises(Refused, match='zero stamp'):
        lp.on_state(np.zeros(3), np.zeros(3), 0.0, 1.1)
    assert lp.refused['state/odom'] == 2
    # a law error inside the step: counted, queued as a refusal, no tau, state kept
    lp.drain_log()
    assert lp.on_state(np.array([np.inf, 0.0, 0.0]), np.zeros(3), 1.2, 1.2) == []
    assert lp.refused['state/odom'] == 3
    level, text = lp.drain_log()[0]
    assert level == 'refused' and text.startswith('refused message on state/odom: control law')
    assert lp.last_error and lp.status(1.2).values['last_error'] == lp.last_error


def test_watchdog_zero_tau_once_per_tick_and_resume():
    lp = loop(state_timeout=1.0)
    assert lp.on_watchdog(5.0) is None                   # no state yet: nothing
    st = lp.status(5.0)
    assert (st.level, st.message) == (WARN, 'waiting for state/odom')
    lp.on_state(np.array([3.0, 0.0, 0.0]), np.zeros(3), 10.0, 10.0)
    lp.on_setpoint(np.zeros(3), 9.0)
    lp.on_state(np.array([3.0, 0.0, 0.0]), np.zeros(3), 10.1, 10.1)
    assert np.abs(lp.tau).max() > 0
    lp.drain_log()
    assert lp.on_watchdog(11.0) is None                  # age 0.9 s
    for now in (11.2, 11.3, 11.4):
        z = lp.on_watchdog(now)
        assert z is not None and np.array_equal(z, np.zeros(3))
    assert lp.drain_log() == [('error', 'state/odom stale (1.10 s): zero tau')]   # once
    st = lp.status(11.4)
    assert st.level == ERROR and st.message == 'state/odom stale (1.3 s): zero tau'
    assert st.values['tau'] == '0, 0, 0' and st.values['state_age'] == '1.30'
    out = lp.on_state(np.array([3.0, 0.0, 0.0]), np.zeros(3), 11.5, 11.5)
    assert np.abs(out[0][1]).max() > 0
    assert lp.drain_log() == [('info', 'fresh state again: control resumed')]
    st = lp.status(11.6)
    assert st.level == OK and st.message == 'running (pid)'
    assert list(st.values) == ['law', 'enabled', 'tau', 'saturated', 'setpoint', 'state_age',
                               'position_error', 'heading_error_deg']
    assert st.values['setpoint'] == '0.00, 0.00, 0.0 deg'


def test_enable_disable_and_reset():
    lp = loop()
    lp.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0)
    lp.on_setpoint(np.array([5.0, 0.0, 0.0]), 0.5)
    for k in range(10):
        lp.on_state(np.zeros(3), np.zeros(3), 1.1 + 0.1 * k, 1.1 + 0.1 * k)
    assert np.abs(lp.law.z).max() > 0
    msg, tau = lp.enable(False)
    assert msg == 'DP disabled: zero tau sent once' and np.array_equal(tau, np.zeros(3))
    assert lp.enable(False) == ('DP already disabled', None)
    assert lp.on_state(np.zeros(3), np.zeros(3), 3.0, 3.0) == []     # disabled: nothing
    assert lp.on_watchdog(10.0) is None                              # and no watchdog
    assert lp.status(3.0).message == 'disabled'
    assert lp.enable(True) == ('DP enabled', None)
    assert np.all(lp.law.z == 0.0)
    assert len(lp.on_state(np.zeros(3), np.zeros(3), 3.1, 3.1)) == 1
    assert lp.enable(True) == ('DP already enabled', None)
    lp.on_state(np.ones(3), np.zeros(3), 3.2, 3.2)
    assert lp.reset() == 'integrator cleared, reference restarted from the current state'
    assert np.all(lp.law.z == 0.0)
    np.testing.assert_allclose(lp.ref.update(dt=1e-9)[0], [1.0, 1.0, 1.0])


# ----------------------------------------------------------------------------- re-design


def test_live_redesign_validates_and_switches_bumpless():
    lp = loop(law='pid')
    lp.on_setpoint(np.zeros(3), 0.5)
    for k in range(200):
        lp.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), 1.0 + 0.5 * k, 1.0 + 0.5 * k)
    f = lp.law.integral_tau(0.3)
    assert np.abs(f).max() > 0
    lp.drain_log()
    v = dict(lp.values, law='lqr')
    assert lp.validate(v, {'law'}) is None
    lp.apply(v, {'law'})
    assert lp.law.name == 'lqr'
    assert lp.drain_log() == [('info', 'control law switched from pid to lqr')]
    np.testing.assert_allclose(lp.law.integral_tau(0.3), f, rtol=1e-9,
                               atol=1e-9 * np.abs(f).max())
    # a bad design is refused with the reason, the running law stays
    bad = dict(lp.values, **{'lqr.max_error': [1.0, 0.0, 0.1]})
    r = lp.validate(bad, {'lqr.max_error'})
    assert r.startswith('lqr design refused:') and 'positive' in r
    assert r.endswith('running law "lqr" kept')
    # another law's parameters are checked when they change
    r = lp.validate(dict(lp.values, **{'pid.kp': [1e5, -1.0, 1e8]}), {'pid.kp'})
    assert r.startswith('pid design refused:') and 'positive definite' in r
    r = lp.validate(dict(lp.values, **{'wopc.radius': 2.0}), {'wopc.radius'})
    assert r.startswith('wopc design refused:') and 'rho_min' in r
    r = lp.validate(dict(lp.values, **{'reference.v_max': [1.0, 1.0, -1.0]}))
    assert r.startswith('reference model refused:')
    assert lp.law.name == 'lqr'
    # changed keys default to those that differ
    assert lp.changed_keys(dict(lp.values, **{'pid.wn': [0.06, 0.06, 0.07]})) == {'pid.wn'}
    # gains change without a law switch: same law name, new design, no switch log
    v = dict(lp.values, law='pid', **{'pid.wn': [0.06, 0.06, 0.07]})
    assert lp.validate(v) is None
    lp.apply(v, {'law', 'pid.wn'})
    assert lp.law.name == 'pid'
    assert lp.drain_log() == [('info', 'control law switched from lqr to pid')]
    np.testing.assert_allclose(lp.law.Kp, V.M @ np.diag([0.06, 0.06, 0.07]) ** 2)
    old = lp.law
    v = dict(lp.values, **{'pid.zeta': [0.9, 0.9, 0.9]})
    assert lp.validate(v, {'pid.zeta'}) is None
    lp.apply(v, {'pid.zeta'})
    assert lp.law is not old and lp.law.name == 'pid' and lp.drain_log() == []
    np.testing.assert_allclose(lp.law.integral_tau(0.3), old.integral_tau(0.3), rtol=1e-9,
                               atol=1e-9 * np.abs(f).max())
    # state_timeout and bias_feedforward take effect from apply
    lp.apply(dict(lp.values, state_timeout=0.2), {'state_timeout'})
    assert lp.state_timeout == 0.2


def test_constructor_refuses_a_bad_design():
    with pytest.raises(ValueError, match='positive definite'):
        loop(**{'pid__kp': [1e5, -1.0, 1e8]})


def test_a_setpoint_republished_every_period_is_followed_as_one():
    """The same setpoint again at every state (a planner, ``ros2 topic pub -r 10``) gives the
    reference and tau of one setpoint, to the last bit: a copy is no new step (each copy
    restarted the reference's low-pass stage, and the vessel stayed where it was)."""
    sp = np.array([10.0, 10.0, math.radians(30.0)])
    runs = []
    for again in (False, True):
        lp = loop(law='pid')
        lp.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0)
        lp.on_setpoint(sp.copy(), 1.0)
        taus = []
        for k in range(1, 600):
            t = 1.0 + 0.1 * k
            if again:
                lp.on_setpoint(sp.copy(), t - 0.05)
            (_, tau), = lp.on_state(np.zeros(3), np.zeros(3), t, t)
            taus.append(tau)
        runs.append((np.array(taus), lp.eta_d.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert math.hypot(*runs[1][1][:2]) > 5.0      # the reference went most of the way
