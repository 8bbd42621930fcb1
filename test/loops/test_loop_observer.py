"""The observer loop without ROS: marine_gnc.loops.observer.ObserverLoop fed numbers directly.

1. The sensor inputs and tau of the golden dp_demo bag (recorded through the ROS nodes before
   the loop core existed), fed to the loop in the order the bag player delivers them, give
   the recorded state/odom, state/bias and state/wave_motion within golden's stated
   tolerance (a recording of another machine: issue 23).
2. Each decision of the loop against a hand-run estimator or a hand-computed number:
   buffering and stamp order, the late-fix move, refusals with their reasons, the tau source
   and first-stamp rule, sync_tau pairing, frozen heading, the imu watchdog, reset, the
   non-finite restart, live retuning, the passive configuration.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from support import golden
from marine_gnc.estimation.kalman import DPKalmanFilter, KalmanParams
from marine_gnc.estimation.passive import PassiveObserver, PassiveParams
from marine_gnc.core.kinematics import euler_to_quat, llh_to_ned, quat_to_rotation, Rz
from marine_gnc.loops.base import OK, Refused, WARN
from marine_gnc.loops.observer import (ACHIEVED_TAU, CONTROL_TAU, Estimate, GNSS,
                                       GNSS_BUFFER, IMU, LOOP_PARAMS, loop_params,
                                       observer_params, ObserverLoop, REGISTRY)
from marine_gnc.models.vessel import load_vessel

VESSEL = load_vessel('supply_vessel')
BAG = Path(__file__).resolve().parents[1] / 'data' / 'golden' / 'dp_demo_pid_bag'
DATUM = (math.radians(63.4400), math.radians(10.4000))
PSI = math.radians(30.0)


def kalman(**values) -> ObserverLoop:
    return ObserverLoop('kalman', VESSEL, values)


def started(loop: ObserverLoop, t: float = 10.0, p=(20.0, -8.0), psi: float = PSI) -> list:
    """A fix at t and the IMU tick at t + 0.1 that starts the estimator."""
    assert loop.on_fix(np.array(p), t) == []
    return loop.on_imu(t + 0.1, psi, now=t + 0.1)


# --------------------------------------------------------------------------- 1. golden bag
def _stamp(m) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def _ns(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def _fix_ned(m) -> np.ndarray:
    """common.navsat_to_ned(m, datum)[:2] without ROS (the simulator's fixes are valid)."""
    assert m.status.status >= 0 and math.isfinite(m.altitude)
    return llh_to_ned(math.radians(m.latitude), math.radians(m.longitude), m.altitude,
                      DATUM[0], DATUM[1], 0.0)[:2]


def _imu_heading(m) -> float:
    """common.imu_attitude_rates(m)[0][2] for an imu_link_frd message."""
    assert m.header.frame_id.endswith('_frd')
    q = m.orientation
    R = quat_to_rotation(q.x, q.y, q.z, q.w)
    return float(math.atan2(R[1, 0], R[0, 0]))


def _tau3(m) -> np.ndarray:
    """common.wrench_to_tau(m)[[0, 1, 5]] for a base_link_frd (or unnamed) wrench."""
    assert m.header.frame_id in ('', 'base_link_frd')
    return np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z])


@pytest.mark.repro
def test_golden_bag_inputs_give_the_recorded_estimates():
    from marine_gnc.bags import BagReader
    loop = kalman()
    outputs = ('state/odom', 'state/bias', 'state/wave_motion')
    rec = {k: {} for k in outputs}
    got: dict[int, Estimate] = {}

    def feed(topic, t_bag, m):
        if topic == 'gnss/fix':
            out = loop.on_fix(_fix_ned(m), _stamp(m))
        elif topic == 'imu/data':
            out = loop.on_imu(_stamp(m), _imu_heading(m), t_bag * 1e-9)
        else:
            out = loop.on_tau(topic, _tau3(m), _stamp(m))
        for e in out:
            got[round(e.t * 1e9)] = e

    # what the paced bag player does: messages of one bag time, imu/data first
    group: list = []

    def flush():
        group.sort(key=lambda g: g[0] != 'imu/data')
        for g in group:
            feed(*g)
        group.clear()

    with BagReader(BAG) as r:
        for topic, t, m in r.messages(['gnss/fix', 'imu/data', 'control/tau',
                                       'allocation/achieved_tau', *outputs]):
            if topic in outputs:
                rec[topic][_ns(m)] = m
                continue
            if group and t != group[0][1]:
                flush()
            group.append((topic, t, m))
    flush()
    assert len(rec['state/odom']) > 500
    assert set(got) == set(rec['state/odom']) == set(rec['state/bias'])
    assert sum(loop.refused.values()) == 0
    ref, out = [], []
    for k in sorted(rec['state/odom']):
        m, e = rec['state/odom'][k], got[k]
        q = euler_to_quat(0.0, 0.0, float(e.eta[2]))
        qw = euler_to_quat(0.0, 0.0, float(e.eta_w[2]))
        p, o, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        C = np.array(m.pose.covariance).reshape(6, 6)[np.ix_((0, 1, 5), (0, 1, 5))]
        Cv = np.array(m.twist.covariance).reshape(6, 6)[np.ix_((0, 1, 5), (0, 1, 5))]
        b = rec['state/bias'][k].wrench
        w = rec['state/wave_motion'][k].pose
        ref.append([k * 1e-9, p.x, p.y, o.x, o.y, o.z, o.w, v.linear.x, v.linear.y,
                    v.angular.z, *C.ravel(), *Cv.ravel(), b.force.x, b.force.y, b.torque.z,
                    w.position.x, w.position.y, w.orientation.z, w.orientation.w])
        out.append([k * 1e-9, e.eta[0], e.eta[1], *map(float, q), *e.nu, *e.P_eta.ravel(),
                    *e.P_nu.ravel(), *e.bias, e.eta_w[0], e.eta_w[1], float(qw[2]),
                    float(qw[3])])
    # regression against a recording: golden's stated tolerance, not bitwise (issue 23)
    assert golden.excess(np.array(ref), np.array(out)) <= 1.0


# --------------------------------------------------------------------------- 2. decisions
def test_pure_no_rclpy():
    code = ('import sys, marine_gnc.loops.observer; '
            'print(any(m.split(".")[0] in ("rclpy", "rosidl_runtime_py", "sensor_msgs") '
            'for m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[2])
    assert out.stdout.strip() == 'False'


def test_registry_and_parameters():
    assert REGISTRY.names() == ('kalman', 'passive')
    kf = {s.name: s.default for s in REGISTRY['kalman'].PARAMS}
    assert kf['wave_std'] == [1.0, 1.0, math.radians(1.0)]
    assert kf['gate_probability'] == KalmanParams().gate_probability
    po = {s.name: s.default for s in REGISTRY['passive'].PARAMS}
    assert po['k4'] == [0.05, 0.05, 0.05] and po['heading_gate'] == PassiveParams().heading_gate
    shared = ('frozen_heading_after', 'gnss_max_latency', 'sync_tau', 'tau_source',
              'tau_timeout', 'imu_timeout')
    assert tuple(s.name for s in LOOP_PARAMS) == shared
    assert [s.name for s in observer_params('passive')][-6:] == list(shared)
    words = {s.name: s.description for s in loop_params('observer')}
    assert 'older than the observer' in words['gnss_max_latency']
    assert words['tau_source'].startswith('observer input')
    assert {s.name: s.description for s in LOOP_PARAMS}['tau_source'].startswith('filter')
    with pytest.raises(ValueError, match='unknown observer law "ukf"'):
        ObserverLoop('ukf', VESSEL, {})
    with pytest.raises(ValueError, match='wave_std: values must be > 0'):
        kalman(wave_std=[1.0, -1.0, 0.1])
    with pytest.raises(ValueError, match='tau_source'):
        kalman(tau_source='wind')


def test_first_fix_starts_at_the_next_tick_as_a_hand_run_filter():
    loop = kalman()
    kf = DPKalmanFilter(VESSEL.M, VESSEL.D, KalmanParams(), antenna=VESSEL.gnss_antenna)
    assert loop.on_imu(9.9, PSI, now=1.0) == []          # no fix yet: nothing
    assert loop.on_fix(np.array([20.0, -8.0]), 10.0) == []
    assert loop.gnss_buffer and not loop.estimator.initialized
    out = loop.on_imu(10.1, PSI + 1e-3, now=1.1, stamp='stamp-object')
    kf.update_position(np.array([20.0, -8.0]), PSI + 1e-3)
    kf.predict(np.zeros(3), 10.1 - 10.0, PSI + 1e-3)
    kf.update_heading(PSI + 1e-3)
    assert len(out) == 1 and out[0].t == 10.1 and out[0].stamp == 'stamp-object'
    np.testing.assert_array_equal(out[0].eta, kf.eta)
    np.testing.assert_array_equal(out[0].P_eta, kf.P_eta)
    np.testing.assert_array_equal(out[0].bias, kf.bias)
    # a fix and a tick with the same stamp: the fix waits for the next tick
    loop.on_fix(np.array([20.1, -8.1]), 10.2)
    loop.on_imu(10.2, PSI, now=1.2)
    assert loop.last_gnss_stamp == 10.0 and len(loop.gnss_buffer) == 1
    out = loop.on_imu(10.3, PSI, now=1.3)
    kf.predict(np.zeros(3), 10.2 - 10.1, PSI + 1e-3)
    kf.update_heading(PSI)
    kf.predict(np.zeros(3), 0.0, PSI)                    # to the fix at 10.2 (no step)
    kf.update_position(np.array([20.1, -8.1]), PSI)
    kf.predict(np.zeros(3), 10.3 - 10.2, PSI)
    kf.update_heading(PSI)
    np.testing.assert_array_equal(out[0].eta, kf.eta)
    np.testing.assert_array_equal(out[0].P_nu, kf.P_nu)
    assert loop.estimator.counters.position_accepted == 2


def test_refusals_counted_with_reasons():
    loop = kalman(gnss_max_latency=0.3)
    started(loop)
    for t in (10.2, 10.3, 10.4):
        loop.on_imu(t, PSI, now=t)
    cases = [
        (lambda: loop.on_fix(np.zeros(2), 0.0), GNSS, 'zero stamp'),
        (lambda: loop.on_fix(np.zeros(2), 10.0), GNSS, 'out-of-order stamp 10.000 s'),
        (lambda: loop.on_fix(np.zeros(2), 10.05), GNSS,
         'fix 0.350 s older than the filter (gnss_max_latency 0.3 s)'),
        (lambda: loop.on_imu(10.4, PSI, now=2.0), IMU,
         'out-of-order stamp 10.400 s (last 10.400 s)'),
        (lambda: loop.on_tau(CONTROL_TAU, np.zeros(3), 0.0), CONTROL_TAU, 'zero stamp'),
    ]
    for call, topic, reason in cases:
        with pytest.raises(Refused) as exc:
            call()
        assert (exc.value.topic, exc.value.reason) == (topic, reason)
    assert loop.refused == {GNSS: 3, IMU: 1, CONTROL_TAU: 1}
    # equal tau stamps pass (commands), older ones do not
    loop.on_tau(CONTROL_TAU, np.ones(3), 10.4)
    loop.on_tau(CONTROL_TAU, 2 * np.ones(3), 10.4)
    with pytest.raises(Refused):
        loop.on_tau(CONTROL_TAU, np.ones(3), 10.3)
    np.testing.assert_array_equal(loop.tau, [2.0, 2.0, 2.0])
    assert loop.refused[CONTROL_TAU] == 2


def test_late_fix_moved_by_the_estimated_velocity():
    loop = kalman(sync_tau=False)
    started(loop)
    loop.on_tau(CONTROL_TAU, np.array([2e5, 5e4, 0.0]), 10.05)
    for k in range(2, 30):                       # 100 kN surge: the vessel moves
        loop.on_imu(10.0 + 0.1 * k, PSI, now=0.0)
    f = loop.estimator
    assert f.nu[0] > 0.05
    before = copy.deepcopy(f)
    p = np.array([20.5, -7.5])
    loop.on_fix(p, loop.t_filter - 0.25)         # 0.25 s late, within 0.5 s: applied now
    moved = p + (Rz(before.eta[2]) @ before.nu)[:2] * 0.25
    before.update_position(moved, loop.psi_meas)
    np.testing.assert_array_equal(f.x, before.x)
    np.testing.assert_array_equal(f.P, before.P)
    assert loop.gnss_buffer == [] and loop.last_gnss_stamp == pytest.approx(12.65)


def test_tau_source_and_first_stamp_rule():
    loop = kalman(sync_tau=False)
    started(loop)                                       # t_filter 10.1
    loop.on_tau(ACHIEVED_TAU, np.array([1.0, 2.0, 3.0]), 10.1)
    loop.on_tau(CONTROL_TAU, np.array([4.0, 5.0, 6.0]), 10.1)
    # a stream's first message is not used at its own stamp
    np.testing.assert_array_equal(loop.tau_input(10.2), [0.0, 0.0, 0.0])
    assert loop.tau_used == 'none (zero)'
    loop.on_imu(10.2, PSI, now=0.0)
    np.testing.assert_array_equal(loop.tau_input(10.3), [1.0, 2.0, 3.0])
    assert loop.tau_used == ACHIEVED_TAU
    loop.on_tau(CONTROL_TAU, np.array([7.0, 8.0, 9.0]), 12.0)
    np.testing.assert_array_equal(loop.tau_input(12.15), [7.0, 8.0, 9.0])   # achieved stale
    assert loop.tau_used == CONTROL_TAU
    np.testing.assert_array_equal(loop.tau_input(14.5), [0.0, 0.0, 0.0])    # both stale
    loop.apply(dict(loop.values, tau_source='commanded'), {'tau_source'})
    np.testing.assert_array_equal(loop.tau_input(10.3), [7.0, 8.0, 9.0])
    # the predict uses it: nu after one step against a hand-run filter
    loop.apply(dict(loop.values, tau_source='achieved'), {'tau_source'})
    ref = copy.deepcopy(loop.estimator)
    loop.on_imu(10.3, PSI, now=0.0)
    ref.predict(np.array([1.0, 2.0, 3.0]), 10.3 - 10.2, PSI)
    ref.update_heading(PSI)
    np.testing.assert_array_equal(loop.estimator.x, ref.x)


def test_sync_tau_holds_a_tick_until_its_tau():
    loop = kalman()
    started(loop)                                         # t_filter 10.1, no tau stream
    assert len(loop.on_imu(10.2, PSI, now=0.0)) == 1      # no tau stream: never waits
    assert loop.on_tau(CONTROL_TAU, np.zeros(3), 10.15) == []
    assert loop.on_imu(10.3, PSI, now=0.0) == []          # waits for the tau of 10.2
    assert loop.pending[0] == 10.3
    out = loop.on_tau(CONTROL_TAU, np.array([5e4, 0.0, 0.0]), 10.2)
    assert [e.t for e in out] == [10.3] and loop.pending is None
    assert loop.tau_used == CONTROL_TAU
    loop.on_tau(CONTROL_TAU, np.array([5e4, 0.0, 0.0]), 10.3)
    assert len(loop.on_imu(10.4, PSI, now=0.0)) == 1      # its tau is in: runs at once
    assert loop.on_imu(10.5, PSI, now=0.0) == []          # its tau never comes ...
    out = loop.on_imu(10.6, PSI, now=0.0)                 # ... released by the next tick
    assert [e.t for e in out] == [10.5] and loop.pending[0] == 10.6
    assert loop.events['tau_sync_timeouts'] == 1
    loop.apply(dict(loop.values, sync_tau=False), {'sync_tau'})
    assert [e.t for e in loop.on_imu(10.7, PSI, now=0.0)] == [10.6, 10.7]
    assert loop.events['tau_sync_timeouts'] == 2


def test_frozen_heading_dead_reckons_and_warns():
    loop = kalman(frozen_heading_after=1.0)
    started(loop)
    t = 10.1
    for _ in range(15):
        t += 0.1
        loop.on_imu(t, PSI, now=t)                         # exactly the same heading
    assert loop.heading_frozen and loop.events['heading_frozen'] == 1
    assert loop.take_log() == [('warning', 'imu/data heading frozen for 1.0 s: not used')]
    st = loop.status(t)
    assert st.level == WARN and st.message == 'heading frozen: not used, heading from the model'
    accepted = loop.estimator.counters.heading_accepted
    loop.on_imu(t + 0.1, PSI + 1e-4, now=t + 0.1)
    assert not loop.heading_frozen
    assert loop.take_log() == [('info', 'imu/data heading live again: used')]
    assert loop.estimator.counters.heading_accepted == accepted + 1
    assert loop.status(t + 0.1).level == OK


def test_status_values_and_imu_watchdog():
    loop = kalman(imu_timeout=0.5)
    st = loop.status(3.0)
    assert st.level == WARN
    assert st.message == 'waiting for the first GNSS fix; no imu/data: estimates not updated'
    assert st.values['imu_age'] == 'inf' and st.values['tau_input'] == 'none'
    started(loop)
    st = loop.status(10.4)
    assert (st.level, st.message) == (OK, 'running')
    assert list(st.values) == ['initialized', 'position_age', 'dead_reckoning',
                               'gnss_accepted', 'gnss_outliers', 'heading_accepted',
                               'heading_outliers', 'resets', 'last_gnss_nis',
                               'last_heading_nis', 'imu_age', 'tau_input']
    assert st.values['imu_age'] == '0.30' and st.values['gnss_accepted'] == 1
    st = loop.status(10.7)
    assert (st.level, st.message) == (WARN, 'no imu/data: estimates not updated')
    loop.apply(dict(loop.values, imu_timeout=1.0), {'imu_timeout'})
    assert loop.status(10.7).level == OK
    # dead reckoning after 2 s without a fix
    t = 10.1
    for _ in range(25):
        t += 0.1
        loop.on_imu(t, PSI + 1e-4 * math.sin(t), now=t)
    st = loop.status(t)
    assert st.message == 'dead reckoning: no GNSS position for 2.6 s'
    assert st.values['position_age'] == '2.60' and st.values['dead_reckoning'] is True


def test_gnss_buffer_overflow_drops_the_oldest():
    loop = kalman()
    for k in range(GNSS_BUFFER + 1):
        loop.on_fix(np.array([20.0, -8.0]), 10.0 + 0.1 * k)
    assert len(loop.gnss_buffer) == GNSS_BUFFER and loop.gnss_buffer[0][0] == 10.1
    assert loop.events['gnss_buffer_overflow'] == 1


def test_reset_and_non_finite_restart():
    loop = kalman()
    started(loop)
    old = loop.estimator
    loop.reset()
    assert loop.estimator is not old and not loop.estimator.initialized
    assert loop.t_filter is None and loop.gnss_buffer == [] and loop.tau_used == 'none'
    with pytest.raises(Refused):                          # stamps are kept over a reset
        loop.on_imu(10.1, PSI, now=0.0)
    started(loop, t=11.0)
    assert loop.estimator.initialized
    loop.estimator.kf.x[12] = math.nan                   # cannot happen with valid inputs
    assert loop.on_imu(11.2, PSI, now=0.0) == []
    assert loop.events['non_finite_restart'] == 1
    assert not loop.estimator.initialized and loop.psi_meas is None
    assert ('error', 'non-finite estimate: filter restarted') in loop.take_log()
    assert len(started(loop, t=11.3)) == 1


@pytest.mark.parametrize('name', ['kalman', 'passive'])
def test_estimate_is_what_the_estimator_reports_and_never_non_finite(name):
    """The Estimate (one published vector per tick) equals the estimator's properties bit
    for bit; a non-finite covariance entry restarts the estimator like a non-finite state."""
    loop = ObserverLoop(name, VESSEL, {})
    started(loop)
    out = []
    for k in range(2, 30):
        if k % 5 == 0:
            loop.on_fix(np.array([20.0, -8.0]), 10.0 + 0.1 * k - 0.05)
        out += loop.on_imu(10.0 + 0.1 * k, PSI + 0.01 * math.sin(k), now=0.0)
    e, f = out[-1], loop.estimator
    assert len(out) == 28
    for field in ('eta', 'nu', 'bias', 'eta_w', 'P_eta', 'P_nu'):
        np.testing.assert_array_equal(getattr(e, field), getattr(f, field), err_msg=field)
    if name == 'kalman':
        loop.estimator.kf.P[13, 14] = math.nan             # cannot happen with valid inputs
        assert loop.on_imu(13.0, PSI, now=0.0) == []
        assert loop.events['non_finite_restart'] == 1 and not loop.estimator.initialized


def test_live_retune_is_bumpless_and_invalid_designs_refused():
    loop = kalman()
    started(loop)
    for k in range(2, 10):
        loop.on_imu(10.0 + 0.1 * k, PSI, now=0.0)
    x, P = loop.estimator.x, loop.estimator.P
    assert loop.validate(dict(loop.values, wave_period=8.0), {'wave_period'}) is None
    loop.apply(dict(loop.values, wave_period=8.0), {'wave_period'})
    assert loop.estimator.params.wave_period == 8.0
    np.testing.assert_array_equal(loop.estimator.x, x)
    np.testing.assert_array_equal(loop.estimator.P, P)
    assert loop.estimator.counters.heading_accepted == 9
    assert loop.validate(dict(loop.values, wave_std=[1.0, 0.0, 0.1])) == \
        'wave_std: values must be > 0'
    passive = ObserverLoop('passive', VESSEL, {})
    assert passive.validate(dict(passive.values, k3_ratio=5.0), {'k3_ratio'}) == (
        'observer refused: k3_ratio (5.0 1/s) must be < omega_0 (0.698 rad/s): '
        'K3/K4 < omega_0 < omega_c')
    assert passive.validate(dict(passive.values, notch_damping=0.05)).startswith(
        'observer refused: notch_damping (0.05) must exceed wave_damping')


def test_passive_configuration_estimates_the_vessel():
    loop = ObserverLoop('passive', VESSEL, {})
    assert isinstance(loop.estimator, PassiveObserver) and loop.word == 'observer'
    eta = np.array([20.0, -8.0, PSI])
    ant = eta[:2] + (Rz(PSI) @ VESSEL.gnss_antenna)[:2]
    rng = np.random.default_rng(4)
    t, out = 10.0, []
    for k in range(200):
        t = round(t + 0.1, 9)
        if k % 5 == 0:
            loop.on_fix(ant + 0.3 * rng.standard_normal(2), t)
        out += loop.on_imu(t, PSI + 1e-3 * rng.standard_normal(), now=t)
    e = out[-1]
    assert len(out) == 199
    assert np.hypot(*(e.eta[:2] - eta[:2])) < 0.5 and abs(e.eta[2] - PSI) < 0.01
    assert e.P_eta[0, 0] == pytest.approx(0.3 ** 2)
    st = loop.status(t)
    assert st.level == OK and st.values['observer'] == 'passive (Fossen & Strand 1999)'
    assert 'last_gnss_innovation' in st.values and 'last_gnss_nis' not in st.values
