"""``fl_ned``: MIMO feedback linearization in NED (Fossen §13.2.2, (13.189)-(13.194)).

With exact model knowledge (the law uses the supply vessel's M, C(nu) and D(nu) nu, the plant
is the same VesselModel) the closed-loop error of a step follows the designed linear error
dynamics (13.195) in every DOF, decoupled; the bias is fed forward, integral action removes a
constant disturbance, bad designs are refused with the reason, and the law is offered by the
registry (node parameters, dp_controller loop, bumpless switch).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from marine_gnc.control.dp.fl_ned import FLNedLaw, fl_ned_gains
from marine_gnc.control.dp.registry import REGISTRY, make_law
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.loops.dp import law_spec, parameter_specs
from marine_gnc.models.vessel import load_vessel
from support.dp_loop import settled_pid

V = load_vessel()
TARGET = np.array([10.0, -6.0, math.radians(30.0)])
WN = np.array([0.08, 0.1, 0.12])
ZETA = np.array([1.0, 0.8, 0.7])
NO_CURRENT = np.zeros(2)


def run(law, T=150.0, dt=0.1, target=TARGET, bias=None, bias_ff=False, ref=None):
    """Exact plant (RK4, tau held over the step); error eta - eta_d per step."""
    x = np.zeros(6)
    t, err = [0.0], [x[:3] - target]
    d = (target, np.zeros(3), np.zeros(3))
    for k in range(int(round(T / dt))):
        if ref is not None:
            d = ref.update(dt=dt)
        tau = law.update(x[:3], x[3:], *d, dt, bias=bias if bias_ff else None)
        ext = tau if bias is None else tau + Rz(x[2]).T @ bias          # (13.448)
        x = V.step(x, ext, NO_CURRENT, dt)
        t.append((k + 1) * dt)
        e = x[:3] - d[0]      # against eta_d of the step (the reference's value at t + dt)
        e[2] = ssa(e[2])
        err.append(e)
    return np.array(t), np.array(err)


def designed(t, e0, Kp, Kd, Ki):
    """Response of (13.195) per DOF from e(0) = e0, e'(0) = 0, int e (0) = 0."""
    out = np.zeros((len(t), 3))
    for i in range(3):
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-Ki[i, i], -Kp[i, i], -Kd[i, i]]])
        x0 = np.array([0.0, e0[i], 0.0])
        out[:, i] = [(expm(A * tk) @ x0)[1] for tk in t]
    return out


def test_registered_and_declared():
    assert 'fl_ned' in REGISTRY and REGISTRY['fl_ned'] is FLNedLaw
    assert REGISTRY.keys_of('fl_ned') == ('fl_ned.wn', 'fl_ned.zeta', 'fl_ned.ki_ratio')
    names = [s.name for s in parameter_specs(V)]
    assert {'fl_ned.wn', 'fl_ned.zeta', 'fl_ned.ki_ratio'} <= set(names)
    spec = law_spec()
    assert 'fl_ned' in spec.choices
    assert 'fl_ned (feedback linearization in NED, 13.189-13.194)' in spec.description
    ki = next(s for s in FLNedLaw.PARAMS if s.name == 'fl_ned.ki_ratio')
    assert ki.check(-0.1) is not None and ki.check(0.5) is None


def test_gains_are_pole_placement():
    Kp, Kd, Ki = fl_ned_gains(WN, ZETA, 0.1)
    np.testing.assert_allclose(np.diag(Kp), WN ** 2)
    np.testing.assert_allclose(np.diag(Kd), 2.0 * ZETA * WN)
    np.testing.assert_allclose(np.diag(Ki), 0.1 * WN ** 3)
    # the characteristic polynomial s^3 + Kd s^2 + Kp s + Ki for ki_ratio 0: s (s^2 + ...)
    Kp, Kd, Ki = fl_ned_gains(0.1, 0.7, 0.0)
    poles = np.roots([1.0, Kd[0, 0], Kp[0, 0]])
    np.testing.assert_allclose(np.abs(poles), 0.1)
    np.testing.assert_allclose(-poles.real / np.abs(poles), 0.7)


def test_step_follows_the_designed_second_order_response():
    """ki_ratio 0: e'' + 2 zeta wn e' + wn^2 e = 0 per DOF within 2 % of the step."""
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.0)
    t, err = run(law)
    e0 = -TARGET
    want = designed(t, e0, law.Kp, law.Kd, law.Ki)
    dev = np.abs(err - want).max(axis=0) / np.abs(e0)
    print(f'\nfl_ned step: max deviation from the designed response {dev * 100} % of the step')
    assert np.all(dev < 0.02)
    # it is the designed response, not a trivially small error: underdamped sway and yaw
    # overshoot as designed (zeta 0.8: 1.5 %, zeta 0.7: 4.6 %)
    over = (err[:, 1:] / e0[1:]).min(axis=0)
    np.testing.assert_allclose(over, (want[:, 1:] / e0[1:]).min(axis=0), atol=0.01)
    assert over[1] < -0.03
    # converged
    assert np.abs(err[-1]).max() < 0.01 * np.abs(e0).max()


def test_step_with_integral_action_follows_the_third_order_response():
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.1)
    t, err = run(law, T=200.0)
    want = designed(t, -TARGET, law.Kp, law.Kd, law.Ki)
    dev = np.abs(err - want).max(axis=0) / np.abs(TARGET)
    assert np.all(dev < 0.02), dev


def test_bias_feedforward_cancels_the_disturbance():
    """A constant NED bias (13.448): fed forward, the step response is the designed one."""
    b = np.array([5e4, -3e4, 2e6])
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.0)
    t, err = run(law, bias=b, bias_ff=True)
    want = designed(t, -TARGET, law.Kp, law.Kd, law.Ki)
    assert np.all(np.abs(err - want).max(axis=0) / np.abs(TARGET) < 0.02)
    # without it the PD law has a steady offset Kp^-1 M^-1-ish; the integral removes it
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.0)
    _, err_pd = run(law, bias=b)
    assert np.abs(err_pd[-1, :2]).max() > 0.05
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.3)
    _, err_i = run(law, T=600.0, bias=b)
    assert np.abs(err_i[-1, :2]).max() < 0.01
    assert abs(math.degrees(err_i[-1, 2])) < 0.01


def test_tracks_the_reference_model_trajectory():
    """eta_d from the third-order reference model: with exact linearization and the
    acceleration feedforward eta_d_ddot the tracking error stays small all along (what is
    left comes from holding tau over the 0.1 s step)."""
    ref = ReferenceModel3(wn=0.05)
    ref.reset(np.zeros(3))
    ref.set_setpoint(TARGET)
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.0)
    _, err = run(law, T=300.0, ref=ref)
    err = err[1:]                     # (the first row is the step's initial error)
    print(f'\nfl_ned tracking: max position error {np.hypot(err[:, 0], err[:, 1]).max():.4f} m, '
          f'heading {np.degrees(np.abs(err[:, 2]).max()):.4f} deg')
    assert np.hypot(err[:, 0], err[:, 1]).max() < 0.02
    assert np.degrees(np.abs(err[:, 2]).max()) < 0.06
    ref = ReferenceModel3(wn=0.05)
    ref.reset(np.zeros(3))
    ref.set_setpoint(TARGET)
    law = make_law('fl_ned', V, wn=WN, zeta=ZETA, ki_ratio=0.0, feedforward=False)
    _, err_nf = run(law, T=300.0, ref=ref)
    err_nf = err_nf[1:]
    print(f'without feedforward {np.hypot(err_nf[:, 0], err_nf[:, 1]).max():.3f} m')
    assert np.hypot(err_nf[:, 0], err_nf[:, 1]).max() > 0.1


def test_saturation_and_anti_windup():
    lim = np.array([1e5, 1e5, 5e6])
    law = make_law('fl_ned', V, tau_max=lim)
    taus = []
    x = np.zeros(6)
    for _ in range(6000):
        tau = law.update(x[:3], x[3:], TARGET, np.zeros(3), np.zeros(3), 0.1)
        taus.append(tau)
        x = V.step(x, tau, NO_CURRENT, 0.1)
    taus = np.array(taus)
    assert np.all(np.abs(taus) <= lim + 1e-9)
    assert np.any(np.abs(taus[:100]) >= lim - 1e-6)          # it did saturate
    assert np.hypot(*(x[:2] - TARGET[:2])) < 0.1
    f = Rz(x[2]) @ law.M @ Rz(x[2]).T @ law.Ki @ law.z
    assert math.hypot(f[0], f[1]) <= lim[:2].max() * (1 + 1e-9)


@pytest.mark.parametrize('kw,match', [
    ({'ki_ratio': 2.0}, 'Routh-Hurwitz'),
    ({'ki_ratio': 1.5, 'zeta': [1.0, 0.7, 1.0]}, 'unstable'),
    ({'wn': [0.1, -0.1, 0.1]}, 'positive'),
    ({'zeta': [1.0, 1.0]}, '3 elements'),
    ({'ki_ratio': float('nan')}, 'finite'),
])
def test_bad_designs_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        make_law('fl_ned', V, **kw)
    law = make_law('fl_ned', V)
    with pytest.raises(ValueError, match=match):
        law.set_gains(**kw)
    assert law.ki_ratio == 0.1 and np.allclose(np.diag(law.Kp), 0.08 ** 2)


def test_dp_controller_loop_runs_refuses_and_switches_bumpless():
    lp = settled_pid()
    f = lp.law.integral_tau(0.3)
    # a bad fl_ned design is refused while pid runs (its parameters changed) ...
    bad = dict(lp.values, **{'fl_ned.ki_ratio': 2.5})
    r = lp.validate(bad, {'fl_ned.ki_ratio'})
    assert r.startswith('fl_ned design refused: ki_ratio 2.5 makes the error dynamics')
    assert r.endswith('running law "pid" kept')
    # ... and a good one is switched to, keeping the integral force
    v = dict(lp.values, law='fl_ned')
    assert lp.validate(v, {'law'}) is None
    lp.apply(v, {'law'})
    assert lp.law.name == 'fl_ned' and isinstance(lp.law, FLNedLaw)
    np.testing.assert_allclose(lp.law.integral_tau(0.3), f, rtol=1e-9,
                               atol=1e-9 * np.abs(f).max())
    (t, tau), = lp.on_state(np.array([1.0, -2.0, 0.3]), np.zeros(3), 200.0, 200.0)
    assert t == 200.0 and np.all(np.isfinite(tau))
    assert lp.status(200.0).message.startswith('running (fl_ned)')   # + deviation alarm
