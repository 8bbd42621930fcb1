"""The Kalman observer's per-tick paths (issue 29, round 2) against written-out references.

Round 2 had shortcuts here (predict without ``_step_inputs`` and ``discretize``'s calls, the
heading gate and ``FrozenSignal._changed`` written out, a tick past ``HoldOne.offer``); the
review put the calls back, with the quick paths where they belong (``finite_scalar``,
``remove_lever_arm``). The tests stay and hold the code to the same references:

- :meth:`DPKalmanFilter.predict` with the loop's inputs (a float64 3-vector, float step and
  heading): bit for bit the same inputs as a list and numpy scalars and the written-out
  reference (discretize, the products, the heading wrap); bad inputs take the checks and
  their errors.
- :meth:`DPKalmanFilter.update_heading`: the same state and counters as the reference with
  ``_passes``, accepted, rejected and reset.
- :class:`FrozenSignal.check`: the same answers as ``_changed``.
- The observer loop: the estimate's views are the slices of ``published``; ``on_tau`` keeps
  its own copy of tau. (The tick's shortcut past ``HoldOne.offer`` is gone: ``on_imu`` is
  that path, and no longer has a written-out copy here to be compared with.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from marine_gnc.core.kinematics import ssa
from marine_gnc.estimation.kalman import DPKalmanFilter, HEADING_ROWS, joseph_update_scalar
from marine_gnc.estimation.signal_checks import FrozenSignal
from marine_gnc.loops.observer import CONTROL_TAU, ObserverLoop
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')


def _filter() -> DPKalmanFilter:
    f = DPKalmanFilter(V.M, V.D, antenna=V.gnss_antenna)
    f.update_position(np.array([20.0, -8.0]), 0.3)
    return f


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _predict_reference(f: DPKalmanFilter, tau, dt: float, psi: float) -> None:
    """predict as it was written: discretize, the products with np.dot, the wrap."""
    f.time += dt
    Phi, Gam, Qd = f.discretize(dt, psi)
    f.kf.x = np.dot(Phi, f.kf.x) + np.dot(Gam, tau)
    f.kf.P = np.dot(np.dot(Phi, f.kf.P), Phi.T) + Qd
    if not -math.pi <= f.kf.x[8] < math.pi:
        f.kf.x[8] = ssa(f.kf.x[8])
    f.position_age += dt


def _steps(n=300, seed=3):
    rng = np.random.default_rng(seed)
    for k in range(n):
        tau = rng.normal(0.0, 3e5, 3)
        dt = 0.1 if k % 7 else float(rng.uniform(0.01, 0.3))
        psi = float(rng.uniform(-4.0, 4.0))
        yield tau, dt, psi


def test_predict_fast_path_is_the_general_path_and_the_reference():
    fast, slow, ref = _filter(), _filter(), _filter()
    for tau, dt, psi in _steps():
        fast.predict(tau, dt, psi)
        slow.predict(tau.tolist(), np.float64(dt), np.float64(psi))     # the checked path
        _predict_reference(ref, tau, dt, psi)
        for f in (slow, ref):
            assert _same(fast.kf.x, f.kf.x) and _same(fast.kf.P, f.kf.P)
            assert fast.time == f.time and fast.position_age == f.position_age


def test_predict_fast_path_keeps_the_checks():
    f = _filter()
    x, P, time = f.kf.x.copy(), f.kf.P.copy(), f.time
    for tau, dt, psi, text in ((np.array([1.0, math.nan, 0.0]), 0.1, 0.2, 'tau: must be'),
                               (np.array([1.0, math.inf, 0.0]), 0.1, 0.2, 'tau: must be'),
                               (np.zeros(4), 0.1, 0.2, 'tau: expected shape'),
                               (np.zeros(3), -0.1, 0.2, 'dt: must be >= 0'),
                               (np.zeros(3), math.nan, 0.2, 'dt'),
                               (np.zeros(3), 0.1, math.nan, 'psi_meas')):
        with pytest.raises(ValueError, match=text):
            f.predict(tau, dt, psi)
        assert _same(f.kf.x, x) and _same(f.kf.P, P) and f.time == time
    f.predict(np.zeros(3), 0.0, 0.2)                   # dt 0: nothing
    assert _same(f.kf.x, x) and f.time == time
    g = DPKalmanFilter(V.M, V.D)                       # not initialized: only the clock
    g.predict(np.ones(3), 0.1, 0.2)
    assert g.time == 0.1 and not g.initialized
    big = np.array([1e308, 1e308, -1e308])             # finite, its sum is not
    a, b = _filter(), _filter()
    with np.errstate(all='ignore'):
        a.predict(big, 0.1, 0.2)
        _predict_reference(b, big, 0.1, 0.2)
    assert _same(a.kf.x, b.kf.x)


def _update_heading_reference(f: DPKalmanFilter, psi: float) -> bool:
    """update_heading as it was written: with _passes and _wrap_heading."""
    kf = f.kf
    x, P = kf.x, kf.P
    i, j = HEADING_ROWS
    y = ssa(psi - (x.item(i) + x.item(j)))
    c = P[:, i] + P[:, j]
    s = c.item(i) + c.item(j) + f._R_hdg
    if not f._passes('heading', y * y / s, 1):
        return f._rejected('heading', np.array([psi]))
    kf.x, kf.P = joseph_update_scalar(x, P, y, c, s, HEADING_ROWS)
    f._wrap_heading()
    return True


def test_update_heading_gate_written_out_is_passes():
    fast, ref = _filter(), _filter()
    rng = np.random.default_rng(5)
    psis = [float(0.3 + rng.normal(0.0, 0.002)) for _ in range(40)]
    psis += [2.5] * 12 + [float(-3.1 + rng.normal(0.0, 0.001)) for _ in range(20)]
    for k, psi in enumerate(psis):
        tau = np.array([1e4, -2e3, 3e4])
        fast.predict(tau, 0.1, psi)
        ref.predict(tau, 0.1, psi)
        assert fast.update_heading(psi) == _update_heading_reference(ref, psi)
        assert _same(fast.kf.x, ref.kf.x) and _same(fast.kf.P, ref.kf.P)
        assert fast.counters == ref.counters
    c = fast.counters
    assert c.heading_rejected >= 10 and c.resets >= 1 and c.heading_accepted > 40


def test_frozen_signal_check_written_out_is_changed():
    rng = np.random.default_rng(7)
    for angle in (True, False):
        fast = FrozenSignal(0.5, tol=1e-6, angle=angle)
        ref = FrozenSignal(0.5, tol=1e-6, angle=angle)
        t, v = 0.0, 3.1
        for k in range(400):
            t += 0.1
            if k % 20 < 12:
                v = float(ssa(v + rng.normal(0.0, 0.05))) if angle else v + rng.normal()
            # the reference: check() as it was, with _changed
            if ref.value is None or ref._changed(v):
                ref.frozen = False
                ref.value, ref.since = float(v), float(t)
                expected = False
            else:
                if not ref.frozen and t - ref.since >= ref.after:
                    ref.frozen = True
                    ref.episodes += 1
                expected = ref.frozen
            assert fast.check(t, v) == expected
            assert (fast.value, fast.since, fast.episodes) == (ref.value, ref.since,
                                                               ref.episodes)
        assert fast.episodes > 3


def _loop() -> ObserverLoop:
    loop = ObserverLoop('kalman', V, {})
    loop.on_imu(0.9, 0.3, 0.9)
    loop.on_fix(np.array([20.0, -8.0]), 1.0)
    loop.on_imu(1.1, 0.3, 1.1)
    return loop


def test_estimate_views_are_the_published_slices():
    loop = _loop()
    e = loop.on_imu(1.2, 0.31, 1.2)[0]
    v = loop.estimator.published()
    for got, want in ((e.eta_w, v[0:3]), (e.eta, v[3:6]), (e.bias, v[6:9]), (e.nu, v[9:12]),
                      (e.P_eta, v[12:21].reshape(3, 3)), (e.P_nu, v[21:30].reshape(3, 3))):
        assert _same(got, want) and got.strides == want.strides
        assert got.flags.c_contiguous and got.dtype == np.float64


def test_on_tau_keeps_its_own_copy():
    loop = _loop()
    tau = np.array([1.0, 2.0, 3.0])
    loop.on_tau(CONTROL_TAU, tau, 1.1)
    tau[:] = 9.0
    stored = loop.taus[CONTROL_TAU][0]
    assert stored.tolist() == [1.0, 2.0, 3.0] and stored.dtype == np.float64
    loop.on_tau(CONTROL_TAU, [4, 5, 6], 1.15)           # not an array: converted
    assert loop.taus[CONTROL_TAU][0].dtype == np.float64
    assert loop.tau_first[CONTROL_TAU] == 1.1
