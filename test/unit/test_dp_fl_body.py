"""``fl_body``: MIMO feedback linearization in BODY, velocity control (Fossen §13.2.1).

With exact model knowledge (the law uses the supply vessel's M, C(nu) and D(nu) nu, the plant
is the same VesselModel) the velocity error of a step follows the designed linear error
dynamics of (13.182)-(13.184) in every DOF; with M and D off by +-20 % the velocity error
stays bounded and the integral removes it; without a velocity command the law holds position
through its kinematic outer loop (the designed cascade). The ``dp_controller`` loop takes the
body velocity setpoint (validated, stamp-checked, watched: a stale one ramps to zero and the
position is held), the node subscribes ``dp/velocity_setpoint`` (geometry_msgs/TwistStamped),
and across processes the simulated vessel's velocity follows a published command.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import expm

from marine_gnc.core import frames
from marine_gnc.control.dp.fl_body import FLBodyLaw, fl_body_gains
from marine_gnc.control.dp.registry import REGISTRY, make_law
from marine_gnc.core.kinematics import Rz
from marine_gnc.loops.base import OK, WARN, Refused
from marine_gnc.loops.dp import (STOP_TOLERANCE, VELOCITY_SETPOINT, DPControlLoop, law_spec,
                                 parameter_specs)
from marine_gnc.models.vessel import load_vessel
from support.dp_loop import values

pytestmark = pytest.mark.paced

V = load_vessel()
NO_CURRENT = np.zeros(2)
LAM = np.array([0.1, 0.15, 0.2])
ZETA = np.array([1.0, 0.8, 0.7])
STEP = np.array([0.5, 0.2, math.radians(0.3)])      # u, v, r command


def scaled(vessel, k_m: float, k_d: float):
    """The vessel model with M (rigid body and added) scaled by k_m and every damping term
    (linear, surge resistance, cross-flow drag) by k_d."""
    return dataclasses.replace(vessel, M_RB=k_m * vessel.M_RB, M_A=k_m * vessel.M_A,
                               D_lin=k_d * vessel.D_lin, crossflow_cd=k_d * vessel.crossflow_cd,
                               surge_cd=k_d * vessel.surge_cd)


def run_velocity(law, nu_d=STEP, T=120.0, dt=0.1, nu0=np.zeros(3)):
    """Exact plant (RK4, tau held over the step) under a velocity command step; nu~ per step."""
    x = np.concatenate((np.zeros(3), nu0))
    t, err = [0.0], [x[3:] - nu_d]
    for k in range(int(round(T / dt))):
        tau = law.update(x[:3], x[3:], x[:3], dt=dt, nu_d=nu_d)
        x = V.step(x, tau, NO_CURRENT, dt)
        t.append((k + 1) * dt)
        err.append(x[3:] - nu_d)
    return np.array(t), np.array(err)


def designed_velocity(t, e0, Kp, Ki):
    """nu~(t) of nu~' + Kp nu~ + Ki int nu~ = 0 per DOF from nu~(0) = e0."""
    out = np.zeros((len(t), 3))
    for i in range(3):
        A = np.array([[0.0, 1.0], [-Ki[i, i], -Kp[i, i]]])     # [int nu~, nu~]
        out[:, i] = _propagate(A, np.array([0.0, e0[i]]), t)[:, 1]
    return out


def _propagate(A, x0, t):
    """x(t) of x' = A x on the uniform grid t (exact: powers of expm(A dt))."""
    Phi = expm(A * (t[1] - t[0]))
    x = np.empty((len(t), len(x0)))
    x[0] = x0
    for k in range(1, len(t)):
        x[k] = Phi @ x[k - 1]
    return x


def test_registered_and_declared():
    assert 'fl_body' in REGISTRY and REGISTRY['fl_body'] is FLBodyLaw
    assert REGISTRY.keys_of('fl_body') == ('fl_body.bandwidth', 'fl_body.zeta',
                                           'fl_body.integral', 'fl_body.position_gain')
    names = [s.name for s in parameter_specs(V)]
    assert set(REGISTRY.keys_of('fl_body')) <= set(names)
    assert {'velocity_timeout', 'velocity_reference.wn', 'velocity_reference.zeta',
            'velocity_reference.a_max'} <= set(names)
    spec = law_spec()
    assert 'fl_body' in spec.choices
    assert 'fl_body (feedback linearization in BODY, velocity control, 13.181-13.182)' \
        in spec.description
    timeout = next(s for s in parameter_specs(V) if s.name == 'velocity_timeout')
    assert timeout.check(0.0) is not None and timeout.check(2.0) is None


def test_gains_are_pole_placement():
    """With integral: s^2 + 2 zeta lambda s + lambda^2 (zeta 1: the double pole (13.184));
    without: the first-order pole at -lambda."""
    Kp, Ki = fl_body_gains(LAM, ZETA, True)
    np.testing.assert_allclose(np.diag(Kp), 2.0 * ZETA * LAM)
    np.testing.assert_allclose(np.diag(Ki), LAM ** 2)
    Kp, Ki = fl_body_gains(0.2, 1.0, True)
    np.testing.assert_allclose(np.roots([1.0, Kp[0, 0], Ki[0, 0]]), [-0.2, -0.2], atol=1e-7)
    Kp, Ki = fl_body_gains(LAM, ZETA, False)
    np.testing.assert_allclose(np.diag(Kp), LAM)
    assert not np.any(Ki)


@pytest.mark.parametrize('integral', [True, False])
def test_velocity_step_follows_the_designed_response(integral):
    """Acceptance 1: each DOF within 2 % of the step from the designed response."""
    law = make_law('fl_body', V, bandwidth=LAM, zeta=ZETA, integral=integral,
                   position_gain=0.5 * LAM)
    t, err = run_velocity(law)
    e0 = -STEP
    want = designed_velocity(t, e0, law.Kp, law.Ki)
    dev = np.abs(err - want).max(axis=0) / np.abs(e0)
    print(f'\nfl_body velocity step (integral {integral}): max deviation from the designed '
          f'response {np.round(dev * 100, 3)} % of the step')
    assert np.all(dev < 0.02)
    # the designed response, not a trivially small error: zeta 0.7 in yaw overshoots 4.6 %
    if integral:
        over = (err[:, 2] / e0[2]).min()
        assert over < -0.03 and over == pytest.approx((want[:, 2] / e0[2]).min(), abs=0.01)
    assert np.abs(err[-1]).max() < 0.01 * np.abs(e0).max()


@pytest.mark.parametrize('k_m,k_d', [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)])
def test_velocity_error_bounded_with_model_error(k_m, k_d):
    """Acceptance 1: M and D of the law off by +-20 %: the velocity error stays within the
    step, and the integral action removes it (the exact-model response is the reference)."""
    law = FLBodyLaw.from_vessel(scaled(V, k_m, k_d), bandwidth=LAM, zeta=ZETA)
    t, err = run_velocity(law, T=200.0)
    rel = np.abs(err) / np.abs(STEP)
    want = designed_velocity(t, -STEP, law.Kp, law.Ki)
    dev = np.abs(err - want).max(axis=0) / np.abs(STEP)
    print(f'\nfl_body M x{k_m}, D x{k_d}: peak |nu~| {np.round(rel.max(axis=0), 3)} of the step, '
          f'deviation from the design {np.round(dev * 100, 2)} %, final '
          f'{np.round(rel[-1] * 100, 4)} %')
    assert np.all(rel.max(axis=0) <= 1.0 + 1e-9)
    assert np.all(rel[-1] < 0.005)
    assert np.all(dev < 0.25)


def designed_hold(t, e0, k, Kp, Ki):
    """Position hold per DOF: e' = -k e + nu~, (int nu~)'' + Kp nu~ + Ki int nu~ = 0, from
    e(0) = e0 at rest (nu~(0) = k e0)."""
    out = np.zeros((len(t), 3))
    for i in range(3):
        A = np.array([[-k[i], 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, -Ki[i, i], -Kp[i, i]]])
        x0 = np.array([e0[i], 0.0, k[i] * e0[i]])
        out[:, i] = _propagate(A, x0, t)[:, 0]
    return out


@pytest.mark.parametrize('target', [np.array([10.0, -6.0, 0.0]),
                                    np.array([0.0, 0.0, math.radians(30.0)])])
def test_position_hold_is_the_designed_cascade(target):
    """No velocity command: nu_d = R^T (eta_d_dot - K_eta eta~); a position (or a heading)
    step follows the designed cascade within 2 % of the step."""
    k = np.array([0.04, 0.05, 0.06])
    law = make_law('fl_body', V, bandwidth=LAM, zeta=ZETA, position_gain=k)
    x, dt = np.zeros(6), 0.1
    err = [x[:3] - target]
    for _ in range(3000):
        tau = law.update(x[:3], x[3:], target, dt=dt)
        x = V.step(x, tau, NO_CURRENT, dt)
        err.append(x[:3] - target)
    assert law.holding
    err = np.array(err)
    t = np.arange(len(err)) * dt
    want = designed_hold(t, -target, k, law.Kp, law.Ki)
    big = np.abs(target).max()
    dev = np.abs(err - want).max(axis=0) / big
    print(f'\nfl_body hold {np.round(target, 3)}: max deviation {np.round(dev * 100, 3)} % '
          'of the step')
    assert np.all(dev < 0.02)
    assert np.abs(err[-1]).max() < 0.01 * big


def test_position_hold_integral_removes_a_constant_disturbance():
    b = np.array([5e4, -3e4, 2e6])          # NED, (13.448), not fed forward
    law = make_law('fl_body', V)
    x = np.zeros(6)
    for _ in range(8000):
        tau = law.update(x[:3], x[3:], np.zeros(3), dt=0.1)
        x = V.step(x, tau + Rz(x[2]).T @ b, NO_CURRENT, 0.1)
    print(f'\nfl_body hold under a constant bias: error {np.round(x[:3], 4)} (m, m, rad)')
    assert np.abs(x[:2]).max() < 0.01 and abs(math.degrees(x[2])) < 0.01
    np.testing.assert_allclose(law.integral_tau(x[2]), -Rz(x[2]).T @ b, rtol=0.01,
                               atol=1e-3 * np.abs(b).max())


@pytest.mark.parametrize('kw,match', [
    ({'position_gain': 0.1}, 'below the velocity bandwidth'),
    ({'bandwidth': [0.1, -0.1, 0.1]}, 'positive'),
    ({'zeta': [1.0, 1.0]}, '3 elements'),
    ({'position_gain': float('nan')}, 'NaN'),
])
def test_bad_designs_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        make_law('fl_body', V, **kw)
    law = make_law('fl_body', V)
    with pytest.raises(ValueError, match=match):
        law.set_gains(**kw)
    np.testing.assert_allclose(np.diag(law.Kp), 0.2)           # kept


def test_velocity_command_is_validated():
    law = make_law('fl_body', V)
    with pytest.raises(ValueError, match='nu_d'):
        law.update(np.zeros(3), np.zeros(3), np.zeros(3), nu_d=[1.0, np.nan, 0.0])
    with pytest.raises(ValueError, match='nu_d'):
        law.update(np.zeros(3), np.zeros(3), np.zeros(3), nu_d=[1.0, 0.0])


# ----------------------------------------------------------------------------- conversion


def _twist(frame_id, u=0.5, v=0.2, r=0.01):
    ns = SimpleNamespace
    return ns(header=ns(frame_id=frame_id, stamp=ns(sec=1, nanosec=0)),
              twist=ns(linear=ns(x=u, y=v, z=0.0), angular=ns(x=0.0, y=0.0, z=r)))


def test_twist_to_nu_frames():
    """FRD (and empty) as is, REP-103 FLU converted (v, r negated), world frames refused."""
    np.testing.assert_array_equal(frames.twist_to_nu(_twist('base_link_frd')), [0.5, 0.2, 0.01])
    np.testing.assert_array_equal(frames.twist_to_nu(_twist('')), [0.5, 0.2, 0.01])
    np.testing.assert_array_equal(frames.twist_to_nu(_twist('base_link')), [0.5, -0.2, -0.01])
    for fid in ('map_ned', 'map', 'odom'):
        with pytest.raises(ValueError, match='body frame'):
            frames.twist_to_nu(_twist(fid))
    with pytest.raises(ValueError, match='non-finite'):
        frames.twist_to_nu(_twist('base_link_frd', v=float('inf')))


# ----------------------------------------------------------------------------- the loop


class ExactLoop:
    """DPControlLoop on the exact plant (no allocation), one state per 0.1 s."""

    def __init__(self, **kw):
        self.lp = DPControlLoop(V, values(**kw))
        self.x = np.zeros(6)
        self.t = 0.0
        self.taus = []
        self.log = []

    def step(self, nu_r=None):
        self.t = round(self.t + 0.1, 10)
        if nu_r is not None:
            self.lp.on_velocity_setpoint(nu_r, self.t, self.t)
        out = self.lp.on_state(self.x[:3].copy(), self.x[3:].copy(), self.t, self.t)
        tau = out[0][1] if out else np.zeros(3)
        self.taus.append(tau)
        self.x = V.step(self.x, tau, NO_CURRENT, 0.1)
        self.log += self.lp.drain_log()
        return tau


def test_loop_follows_the_velocity_setpoint_then_stops_and_holds():
    """Velocity mode while dp/velocity_setpoint is fresh (the reference model shapes it),
    then the documented safe behaviour when it goes stale: ramp to zero, hold position."""
    h = ExactLoop(law='fl_body', velocity_timeout=1.0)
    lp = h.lp
    for _ in range(20):
        h.step()
    assert lp.velocity_mode == 'position' and lp.status(h.t).values['mode'] == 'position'
    assert np.abs(h.taus[-1]).max() < 1e-6          # holding the first position at rest
    cmd = np.array([0.5, 0.2, math.radians(0.2)])
    for k in range(2000):                            # 200 s, re-sent every 0.5 s
        h.step(cmd if k % 5 == 0 else None)
    st = lp.status(h.t)
    assert lp.velocity_mode == 'velocity' and st.level == OK
    assert st.values['velocity_setpoint'] == '0.500, 0.200, 0.20 deg/s'
    err = h.x[3:] - cmd
    print(f'\nvelocity error after 200 s: {err} (u, v m/s, r rad/s); status '
          f'{st.values["velocity_error"]}')
    assert np.abs(err[:2]).max() < 0.005 and abs(err[2]) < math.radians(0.005)
    assert any(m.startswith('velocity control: u 0.50 m/s, v 0.20 m/s, r 0.20 deg/s')
               for _, m in h.log)
    # the command reached the vessel through the reference: no step in tau at the start
    jumps = np.abs(np.diff(np.array(h.taus), axis=0)) / lp.values['tau_max']
    assert jumps.max() < 0.02, jumps.max()
    # stale: after velocity_timeout the command ramps to zero ...
    h.step()
    for _ in range(10):
        h.step()
    assert lp.velocity_mode == 'stopping'
    assert ('error', 'dp/velocity_setpoint stale (1.10 s): velocity command ramps to zero, '
                     'then the position is held') in h.log
    st = lp.status(h.t)
    assert st.level == WARN and 'stale, stopping' in st.message
    u = []
    while lp.velocity_mode == 'stopping' and len(u) < 3000:
        h.step()
        u.append(h.x[3])
    assert lp.velocity_mode == 'position', 'did not stop'
    held = lp.setpoint.copy()
    assert np.all(np.abs(lp.law.nu_d) <= 2 * STOP_TOLERANCE)
    # ... decelerating within the reference model's limit (0.05 m/s^2), then holds
    assert np.abs(np.diff(u)).max() / 0.1 < 0.05 + 1e-3
    assert any(m.startswith('velocity command at zero: holding position') for _, m in h.log)
    for _ in range(1500):
        h.step()
    drift = math.hypot(*(h.x[:2] - held[:2]))
    print(f'stopped after {len(u) * 0.1:.1f} s; 150 s later {drift:.4f} m from the held '
          'position')
    assert drift < 0.05 and np.abs(h.x[3:5]).max() < 1e-3
    assert np.abs(np.diff(np.array(h.taus), axis=0) / lp.values['tau_max']).max() < 0.02


def test_loop_refuses_bad_velocity_setpoints_with_reason():
    lp = DPControlLoop(V, values(law='fl_body'))
    lp.on_velocity_setpoint([0.5, 0.0, 0.0], 2.0, 2.0)
    for bad, match in (([0.5, np.nan, 0.0], 'non-finite'), ([0.5, 0.0], '3 values'),
                       ('fast', 'numeric')):
        with pytest.raises(Refused, match=match) as exc:
            lp.on_velocity_setpoint(bad, 3.0, 3.0)
        assert exc.value.topic == VELOCITY_SETPOINT
    with pytest.raises(Refused, match='out-of-order stamp'):
        lp.on_velocity_setpoint([1.0, 0.0, 0.0], 1.5, 3.0)
    with pytest.raises(Refused, match='zero stamp'):
        lp.on_velocity_setpoint([1.0, 0.0, 0.0], 0.0, 3.0)
    assert lp.refused[VELOCITY_SETPOINT] == 5
    np.testing.assert_array_equal(lp.velocity_setpoint, [0.5, 0.0, 0.0])     # kept
    # velocity reference parameters are validated like the position reference's
    r = lp.validate(dict(lp.values, **{'velocity_reference.a_max': [0.05, -1.0, 0.01]}))
    assert r.startswith('velocity reference model refused:')


def test_position_laws_ignore_the_velocity_setpoint_bitwise():
    """pid with and without velocity setpoints gives the same tau to the last bit; the
    status says it is ignored."""
    a, b = ExactLoop(law='pid'), ExactLoop(law='pid')
    for lp in (a.lp, b.lp):
        lp.on_setpoint(np.array([5.0, 2.0, 0.1]), 0.05)
    for k in range(300):
        ta = a.step(np.array([1.0, 0.0, 0.0]) if k % 3 == 0 else None)
        tb = b.step()
        assert np.array_equal(ta, tb)
    v = a.lp.status(a.t).values
    assert v['velocity_setpoint'] == '1.000, 0.000, 0.00 deg/s (ignored by pid)'
    assert 'mode' not in v and 'velocity_setpoint' not in b.lp.status(b.t).values


def test_live_switches_to_and_from_fl_body():
    """pid -> fl_body keeps the integral force; a position law taking over a vessel in
    velocity mode holds where it is; a redesign of fl_body continues the command."""
    h = ExactLoop(law='pid')
    lp = h.lp
    lp.on_setpoint(np.array([3.0, -2.0, 0.1]), 0.05)
    for _ in range(400):
        h.step()
    psi = lp.eta[2]                  # the heading of the last state: the switch's
    f = lp.law.integral_tau(psi)
    v = dict(lp.values, law='fl_body')
    assert lp.validate(v, {'law'}) is None
    lp.apply(v, {'law'})
    np.testing.assert_allclose(lp.law.integral_tau(psi), f, rtol=1e-9,
                               atol=1e-9 * np.abs(f).max())
    for k in range(1000):
        h.step(np.array([0.3, 0.0, 0.0]) if k % 5 == 0 else None)
    assert lp.velocity_mode == 'velocity'
    bad = dict(lp.values, **{'fl_body.position_gain': [0.2, 0.2, 0.2]})
    r = lp.validate(bad, {'fl_body.position_gain'})
    assert r.startswith('fl_body design refused: position_gain [0.2, 0.2, 0.2] must be below')
    v = dict(lp.values, **{'fl_body.bandwidth': [0.12, 0.12, 0.12]})
    assert lp.validate(v, {'fl_body.bandwidth'}) is None
    nu_d = lp.law.nu_d.copy()
    lp.apply(v, {'fl_body.bandwidth'})
    np.testing.assert_array_equal(lp.law.nu_d, nu_d)
    assert lp.velocity_mode == 'velocity'
    h.step(np.array([0.3, 0.0, 0.0]))
    v = dict(lp.values, law='pid')
    lp.apply(v, {'law'})
    assert lp.velocity_mode == 'position'
    np.testing.assert_array_equal(lp.setpoint, lp.eta)
    assert any(m.startswith('position law took over: holding position') for _, m in h.log
               + lp.drain_log())


# ----------------------------------------------------------------------------- the node


def test_node_subscribes_and_converts_the_velocity_setpoint(domain_id):
    """dp_controller (in-process, own context): a TwistStamped on dp/velocity_setpoint
    drives fl_body; bad ones are refused and counted."""
    from geometry_msgs.msg import TwistStamped
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from geometry_msgs.msg import WrenchStamped
    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.dp_controller import DPController

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = DPController(context=ctx, parameter_overrides=[
        Parameter('law', value='fl_body'), Parameter('velocity_timeout', value=1000.0)])
    helper = Node('fl_body_helper', context=ctx)
    pub_v = helper.create_publisher(TwistStamped, VELOCITY_SETPOINT, c.RELIABLE_QOS)
    from nav_msgs.msg import Odometry
    pub_odom = helper.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
    taus = []
    helper.create_subscription(WrenchStamped, c.CONTROL_TAU, taus.append, c.RELIABLE_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(helper)

    def spin_until(cond, timeout=5.0):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end and not cond():
            ex.spin_once(timeout_sec=0.01)
        return cond()

    try:
        assert spin_until(lambda: pub_v.get_subscription_count() > 0
                          and pub_odom.get_subscription_count() > 0)

        def twist(u, v, r, t, frame='base_link'):
            m = TwistStamped()
            m.header.stamp = c.sec_to_stamp(t)
            m.header.frame_id = frame
            m.twist.linear.x, m.twist.linear.y, m.twist.angular.z = u, v, r
            return m

        t = 10.0
        pub_odom.publish(c.make_odom(np.zeros(3), np.zeros(3), c.sec_to_stamp(t)))
        assert spin_until(lambda: len(taus) == 1)
        pub_v.publish(twist(0.5, -0.1, -0.01, t))          # FLU: v, r negated
        assert spin_until(lambda: node.loop.velocity_setpoint is not None)
        np.testing.assert_allclose(node.loop.velocity_setpoint, [0.5, 0.1, 0.01])
        for k in range(50):
            t += 0.1
            pub_odom.publish(c.make_odom(np.zeros(3), np.zeros(3), c.sec_to_stamp(t)))
            assert spin_until(lambda: len(taus) == k + 2)
        tau = taus[-1].wrench
        assert node.loop.velocity_mode == 'velocity'
        assert tau.force.x > 0 and tau.force.y > 0          # accelerating ahead, starboard
        for bad in (twist(float('nan'), 0.0, 0.0, t + 1.0),
                    twist(0.5, 0.0, 0.0, t + 2.0, frame='map_ned')):
            pub_v.publish(bad)
        assert spin_until(lambda: node.refused[VELOCITY_SETPOINT] == 2)
        np.testing.assert_allclose(node.loop.velocity_setpoint, [0.5, 0.1, 0.01])
        values = node.diagnostic_status()[2]
        assert values['mode'] == 'velocity' and 'velocity_error' in values
    finally:
        ex.shutdown()
        node.destroy_node()
        helper.destroy_node()
        rclpy.shutdown(context=ctx)


# ----------------------------------------------------------------------------- processes

SCENARIO = """
name: fl_body_velocity
description: "fl_body: follow a body velocity command from dp/velocity_setpoint"
duration: {duration}
seed: 1
lockstep: true
real_time_factor: 100.0
nodes:
  simulator: {{}}
  kalman_observer: {{}}
  dp_controller:
    law: fl_body
    velocity_timeout: 10000.0
  allocation: {{}}
timeline: []
criteria:
  observer_start: 60.0
  observer_position_rms: 0.5
  observer_heading_rms: 0.008727
  actuator_limit_violations: 0
"""


@pytest.mark.slow
def test_velocity_setpoint_across_processes(tmp_path, domain_id):
    """Acceptance 2 (velocity law): simulator, kalman_observer, dp_controller (fl_body) and
    allocation in their own processes, lockstep sim time, the dp_demo environment (the
    simulator's defaults: current, wind, waves); this test process publishes a TwistStamped
    on dp/velocity_setpoint and the simulated vessel's velocity follows it."""
    from geometry_msgs.msg import TwistStamped
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rosbags.highlevel import AnyReader
    from marine_gnc.nodes import common as c

    duration = 300.0
    sc = tmp_path / 'fl_body_velocity.yaml'
    sc.write_text(SCENARIO.format(duration=duration))
    out = tmp_path / 'run'
    cmd = np.array([0.6, 0.0, 0.0])        # 0.6 m/s ahead, heading kept (r = 0)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    helper = Node('velocity_commander', context=ctx)
    pub = helper.create_publisher(TwistStamped, VELOCITY_SETPOINT, c.RELIABLE_QOS)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'marine_gnc.nodes.scenario', str(sc), '--output', str(out),
         '--quiet', '--no-plot'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    n = 0
    try:
        # re-sent (reliable, newer stamps) until the run ends: no timing assumption on the
        # lockstep speed, the command is fresh whenever the controller looks (timeout 1e4 s)
        t_end = time.monotonic() + 600.0
        while proc.poll() is None and time.monotonic() < t_end:
            n += 1
            m = TwistStamped()
            m.header.stamp = c.sec_to_stamp(float(n))
            m.header.frame_id = frames.BASE_FRD
            m.twist.linear.x = float(cmd[0])
            pub.publish(m)
            time.sleep(0.05)
        stdout = proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
        helper.destroy_node()
        rclpy.shutdown(context=ctx)
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['law'] == 'fl_body' and 'error' not in summary, stdout[-3000:]
    assert summary['exit_codes']['dp_controller'] == 0
    # the observer follows the moving vessel and the thrusters stay within their limits
    assert summary['pass'], summary['criteria']
    gt = []
    with AnyReader([out / 'bag']) as reader:
        conns = [x for x in reader.connections if x.topic.lstrip('/') == 'ground_truth/odom']
        for conn, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            eta, nu = frames.odom_to_eta_nu(msg)
            gt.append((t * 1e-9, *eta, *nu))
    gt = np.array(gt)
    t = gt[:, 0]
    late = t >= 200.0
    u, v, r = gt[late, 4], gt[late, 5], gt[late, 6]
    speed = np.hypot(np.diff(gt[late, 1]), np.diff(gt[late, 2])) / np.diff(t[late])
    heading_drift = math.degrees(abs(gt[late, 3][-1] - gt[late, 3][0]))
    print(f'\nacross processes ({n} TwistStamped sent): 200-300 s mean u {u.mean():.4f} m/s '
          f'(command {cmd[0]}), |u - 0.6| max {np.abs(u - cmd[0]).max():.4f}, mean v '
          f'{v.mean():.4f} m/s, mean r {math.degrees(r.mean()):.4f} deg/s, SOG '
          f'{speed.mean():.4f} m/s, heading drift {heading_drift:.3f} deg, distance run '
          f'{math.hypot(gt[-1, 1], gt[-1, 2]):.1f} m')
    assert abs(u.mean() - cmd[0]) < 0.01
    assert np.abs(u - cmd[0]).max() < 0.05
    assert abs(v.mean()) < 0.01 and abs(math.degrees(r.mean())) < 0.01
    assert math.hypot(gt[-1, 1], gt[-1, 2]) > 0.5 * cmd[0] * duration
