"""DP laws and the reference model: closed loop on the vessel model, designs, validation."""

import math

import control
import numpy as np
import pytest

from marine_gnc.allocation.thrust_allocation import dof_capability
from marine_gnc.control.dp.base import gain_matrix
from marine_gnc.control.dp.lqr import LQLaw
from marine_gnc.control.dp.pid import PIDLaw, pole_placement_gains
from marine_gnc.control.dp.registry import make_law
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.models.vessel import load_vessel

VESSEL = load_vessel('supply_vessel')
TARGET = np.array([10.0, 10.0, math.radians(30.0)])
CURRENT = np.array([0.35, 0.35])      # 0.5 m/s towards 45 deg, NED


def closed_loop(law, T=500.0, dt=0.1, wn_ref=0.05, v_c=CURRENT, bias=None, bias_ff=False):
    """Vessel model (RK4) + ideal thrust with a 2 s first-order lag + reference model."""
    ref = ReferenceModel3(wn=wn_ref)
    ref.reset(np.zeros(3))
    ref.set_setpoint(TARGET)
    x = np.zeros(6)
    tau_act = np.zeros(3)
    lag = math.exp(-dt / 2.0)
    t, err, taus = [], [], []
    for k in range(int(round(T / dt))):
        eta_d, eta_d_dot, eta_d_ddot = ref.update(dt=dt)
        tau = law.update(x[:3], x[3:], eta_d, eta_d_dot, eta_d_ddot, dt,
                         bias=bias if bias_ff else None)
        ext = tau_act if bias is None else tau_act + Rz(x[2]).T @ bias   # (13.448)
        x = VESSEL.step(x, ext, v_c, dt)
        tau_act = tau + (tau_act - tau) * lag
        t.append((k + 1) * dt)
        err.append(x[:3] - TARGET)
        taus.append(tau)
    err = np.array(err)
    err[:, 2] = ssa(err[:, 2])
    return np.array(t), err, np.array(taus)


@pytest.fixture(scope='module')
def tau_max():
    return 0.5 * dof_capability(VESSEL.layout)


@pytest.mark.parametrize('name', ['pid', 'lqr'])
def test_closed_loop_reaches_and_holds(name, tau_max):
    law = make_law(name, VESSEL, tau_max=tau_max)
    t, err, taus = closed_loop(law)
    late = t >= 400.0
    pos = np.hypot(err[late, 0], err[late, 1]).max()
    head = np.degrees(np.abs(err[late, 2])).max()
    print(f'{name}: after 400 s max |pos error| {pos:.4f} m, max heading error {head:.4f} deg')
    assert pos < 0.2
    assert head < 0.2
    assert np.all(np.isfinite(taus))
    assert np.all(np.abs(taus) <= tau_max + 1e-9)
    # it did move: halfway there after 60 s, and no large overshoot
    i60 = np.searchsorted(t, 60.0)
    assert np.all(np.abs(err[i60, :2]) < 7.0)
    assert np.all(err[:, :2].max(axis=0) < 1.0)


@pytest.mark.slow
@pytest.mark.parametrize('name', ['pid', 'lqr'])
def test_saturated_step_stays_bounded(name):
    """A raw setpoint step (no smoothing) against tight limits: bounded, converges."""
    lim = np.array([1e5, 1e5, 5e6])
    law = make_law(name, VESSEL, tau_max=lim)
    t, err, taus = closed_loop(law, T=600.0, wn_ref=50.0)
    assert np.all(np.abs(taus) <= lim + 1e-9)
    assert law.saturated is not None
    late = t >= 500.0
    assert np.hypot(err[late, 0], err[late, 1]).max() < 0.5
    assert np.degrees(np.abs(err[late, 2])).max() < 0.5
    # anti-windup: the integral force never exceeds the limits
    if name == 'pid':
        f = law.Ki @ law.z
    else:
        f = -law.G_I @ law.z
    assert math.hypot(f[0], f[1]) <= max(lim[:2]) * (1 + 1e-9)
    assert abs(f[2]) <= lim[2] * (1 + 1e-9)


@pytest.mark.slow
def test_bias_feedforward_pd():
    """PD + bias feedforward -R^T b (13.451) holds a constant NED bias without integral."""
    b = np.array([5e4, -3e4, 1e6])
    law = PIDLaw.from_vessel(VESSEL, ki_ratio=0.0)
    t, err, _ = closed_loop(law, T=500.0, v_c=np.zeros(2), bias=b, bias_ff=True)
    assert np.abs(err[-1, :2]).max() < 1e-3
    law = PIDLaw.from_vessel(VESSEL, ki_ratio=0.0)
    _, err_nff, _ = closed_loop(law, T=500.0, v_c=np.zeros(2), bias=b, bias_ff=False)
    assert np.abs(err_nff[-1, :2]).max() > 0.5          # without it: the P offset b/Kp


def test_pole_placement_formulas():
    M, D = VESSEL.M, VESSEL.D
    wn, zeta = 0.07, 0.8
    Kp, Kd, Ki = pole_placement_gains(M, D, wn, zeta)
    assert np.allclose(Kp, M * wn ** 2)
    assert np.allclose(Kd, 2 * zeta * wn * M - D)
    assert np.allclose(Ki, Kp * wn / 10)
    # poles of M e'' + (D + Kd) e' + Kp e = 0: -zeta wn +- j wn sqrt(1 - zeta^2), each x3
    Minv = np.linalg.inv(M)
    Acl = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ Kp, -Minv @ (D + Kd)]])
    lam = np.linalg.eigvals(Acl)
    assert np.allclose(lam.real, -zeta * wn, atol=1e-9)
    assert np.allclose(np.abs(lam.imag), wn * math.sqrt(1 - zeta ** 2), atol=1e-9)
    law = PIDLaw(M, D, wn=wn, zeta=zeta)
    assert np.allclose(law.Kp, Kp) and np.allclose(law.Kd, Kd) and np.allclose(law.Ki, Ki)
    # per-DOF natural frequencies
    Kp3, _, _ = pole_placement_gains(M, D, [0.05, 0.06, 0.08])
    assert np.allclose(Kp3, M @ np.diag([0.05, 0.06, 0.08]) ** 2)


def test_lq_design_stable_and_matches_python_control():
    law = LQLaw.from_vessel(VESSEL)
    E = law.closed_loop_eigenvalues
    assert E.shape == (12,)
    assert np.all(E.real < 0)
    d = law.design_data
    assert d['rank_ctrb'] == 9 and d['rank_ctrb_aug'] == 12
    K, _, _ = control.lqr(d['model'].Aa, d['model'].Ba, d['Qa'], d['R'])
    assert np.allclose(-np.hstack((law.G_I, law.G)), K, rtol=1e-8, atol=1e-8 * np.abs(K).max())
    # the thrust model uses the layout's time constants (2 s for the supply vessel)
    assert np.allclose(np.diag(d['model'].A[6:, 6:]), -1 / VESSEL.layout.time_constants_dof)
    # bandwidth well inside a 2 s thruster lag: all modes slower than 1 rad/s
    assert np.abs(E).max() < 1.0


def test_pid_live_gain_change_validated():
    law = PIDLaw.from_vessel(VESSEL)
    Kp0 = law.Kp.copy()
    law.set_gains(Kp=[1e5, 2e5, 3e8])
    assert np.allclose(law.Kp, np.diag([1e5, 2e5, 3e8]))
    for bad in (dict(Kp=[1e5, -1.0, 3e8]), dict(Kd=[np.nan, 1.0, 1.0]),
                dict(Kp=np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),
                dict(Ki=[1.0, 2.0]), dict(wn=-0.1), dict(Kp=[1.0, 1.0, 1.0], Ki=[-1, 0, 0])):
        with pytest.raises(ValueError):
            law.set_gains(**bad)
        assert np.allclose(law.Kp, np.diag([1e5, 2e5, 3e8]))   # unchanged, all or nothing
    law.set_gains(wn=0.06)
    assert np.allclose(law.Kp, VESSEL.M * 0.06 ** 2)
    assert not np.allclose(law.Kp, Kp0)
    assert gain_matrix('K', 2.0)[1, 1] == 2.0


def test_lq_live_redesign_validated():
    law = LQLaw.from_vessel(VESSEL)
    K0 = law.G.copy()
    law.set_gains(max_error=[2.0, 2.0, math.radians(2)])
    assert not np.allclose(law.G, K0)
    K1 = law.G.copy()
    for bad in (dict(max_error=[1.0, 0.0, 1.0]), dict(max_thrust=np.nan),
                dict(integral_time=[1.0, 2.0])):
        with pytest.raises(ValueError):
            law.set_gains(**bad)
        assert np.allclose(law.G, K1)


def test_bad_input_refused_state_kept():
    for law in (PIDLaw.from_vessel(VESSEL), LQLaw.from_vessel(VESSEL)):
        tau = law.update([1.0, 0, 0], [0, 0, 0], np.zeros(3), dt=0.1)
        assert np.all(np.isfinite(tau))
        z = law.z.copy()
        for args in (([np.nan, 0, 0], [0, 0, 0], np.zeros(3)),
                     ([0, 0, 0], [0, 0], np.zeros(3)),
                     ([0, 0, 0], [0, 0, 0], [0, 0, np.inf])):
            with pytest.raises(ValueError):
                law.update(*args, dt=0.1)
        with pytest.raises(ValueError):
            law.update([1.0, 0, 0], [0, 0, 0], np.zeros(3), dt=0.0)
        with pytest.raises(ValueError):
            law.update([1.0, 0, 0], [0, 0, 0], np.zeros(3), dt=0.1, bias=[np.nan, 0, 0])
        assert np.array_equal(law.z, z)
        law.reset()
        assert np.all(law.z == 0)
    with pytest.raises(ValueError, match='unknown DP law'):
        make_law('mpc', VESSEL)


def test_heading_error_uses_ssa():
    law = PIDLaw.from_vessel(VESSEL, ki_ratio=0.0, feedforward=False)
    a = law.update([0, 0, math.radians(179)], np.zeros(3), [0, 0, math.radians(-179)], dt=0.1)
    b = law.update([0, 0, math.radians(-1)], np.zeros(3), [0, 0, math.radians(1)], dt=0.1)
    assert a[2] == pytest.approx(b[2], rel=1e-9)   # both a -2 deg error: same yaw moment
    assert a[2] > 0


# ----------------------------------------------------------------------------- reference


def test_reference_step_no_overshoot_and_consistent_derivatives():
    dt = 0.05
    ref = ReferenceModel3(wn=[0.1, 0.08, 0.12], zeta=1.0)
    ref.reset(np.zeros(3))
    ref.set_setpoint(TARGET)
    out = [ref.update(dt=dt) for _ in range(int(200 / dt))]
    x = np.array([o[0] for o in out])
    v = np.array([o[1] for o in out])
    a = np.array([o[2] for o in out])
    assert np.allclose(x[-1], TARGET, atol=1e-3)
    assert np.all(x <= TARGET + 1e-9)                     # zeta = 1: no overshoot
    assert np.all(np.diff(x, axis=0) >= -1e-12)           # monotone
    assert np.allclose(np.gradient(x, dt, axis=0)[5:-5], v[5:-5], atol=1e-4)
    assert np.allclose(np.gradient(v, dt, axis=0)[5:-5], a[5:-5], atol=1e-5)
    # exact step response of (s + w)^3 for zeta = 1: 1 - e^-wt (1 + wt + (wt)^2 / 2)
    w, tt = 0.1, 30.0
    expect = TARGET[0] * (1 - math.exp(-w * tt) * (1 + w * tt + (w * tt) ** 2 / 2))
    assert x[int(tt / dt) - 1, 0] == pytest.approx(expect, rel=1e-9)


def test_reference_overshoot_for_low_damping():
    ref = ReferenceModel3(wn=0.1, zeta=0.3)
    ref.set_setpoint([1.0, 1.0, 0.1])
    x = np.array([ref.update(dt=0.1)[0] for _ in range(4000)])
    assert x[:, 0].max() > 1.01 and x[-1, 0] == pytest.approx(1.0, abs=1e-3)


def test_reference_saturation():
    ref = ReferenceModel3(wn=0.2, v_max=[0.5, 0.5, 0.02], a_max=[0.02, 0.02, 1e-3])
    ref.set_setpoint([50.0, -50.0, 1.0])
    out = [ref.update(dt=0.1) for _ in range(6000)]
    v = np.array([o[1] for o in out])
    a = np.array([o[2] for o in out])
    x = np.array([o[0] for o in out])
    assert np.all(np.abs(v) <= np.array([0.5, 0.5, 0.02]) + 1e-12)
    assert np.all(np.abs(a) <= np.array([0.02, 0.02, 1e-3]) + 1e-12)
    assert np.abs(v[:, 0]).max() == pytest.approx(0.5)      # the limit was reached
    assert np.allclose(x[-1], [50.0, -50.0, 1.0], atol=1e-2)


def test_reference_heading_short_way_and_continuous():
    ref = ReferenceModel3(wn=0.1)
    ref.reset([0.0, 0.0, math.radians(170)])
    ref.set_setpoint([0.0, 0.0, math.radians(-170)])      # 20 deg turn through 180
    psi = np.array([ref.update(dt=0.1)[0][2] for _ in range(2000)])
    assert psi[-1] == pytest.approx(math.radians(-170), abs=1e-4)
    assert np.all(psi >= -math.pi) and np.all(psi < math.pi)
    assert np.abs(ssa(np.diff(psi))).max() < math.radians(1)      # no jump
    assert np.all((psi >= math.radians(169.9)) | (psi <= math.radians(-169.9)))
    with pytest.raises(ValueError):
        ref.set_setpoint([0.0, np.nan, 0.0])
    with pytest.raises(ValueError):
        ref.update(dt=-1.0)


@pytest.mark.parametrize('src,dst', [('pid', 'lqr'), ('lqr', 'pid'), ('pid', 'pid')])
def test_bumpless_integral_transfer(src, dst):
    """set_integral_tau(integral_tau()) carries the integral force across a law change."""
    a = make_law(src, VESSEL)
    for _ in range(200):
        a.update([1.0, -2.0, 0.3], [0.0, 0.0, 0.0], np.zeros(3), dt=0.5)
    psi = 0.3
    f = a.integral_tau(psi)
    assert np.abs(f).max() > 0
    b = make_law(dst, VESSEL, **({'wn': 0.05} if dst == 'pid' else {}))
    b.set_integral_tau(psi, f)
    assert np.allclose(b.integral_tau(psi), f, rtol=1e-9, atol=1e-9 * np.abs(f).max())
