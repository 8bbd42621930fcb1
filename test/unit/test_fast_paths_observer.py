"""The Kalman observer's fast paths against their matrix-form references (issue 29).

- The measurement updates (:func:`marine_gnc.estimation.kalman.joseph_update`,
  :func:`~marine_gnc.estimation.kalman.joseph_update_scalar`), the Joseph form written out as
  rank-m corrections, against the Joseph product form (I - K H) P (I - K H)^T + K R K^T with
  K = P H^T S^-1 (the book's equation, :func:`joseph_reference`), over a few thousand random
  covariances spread over ten orders of magnitude and with a round-off asymmetry, to 1e-12
  of the prior standard deviations.
- Whole runs: the dp_demo stack with the filter's updates replaced by the product form gives
  the same estimates to round-off, and P stays symmetric to round-off in both.
- The published vector (:meth:`DPKalmanFilter.published`) is the properties, bit for bit; the
  rotated discretization is S Phi_0 S^T, S Gamma_0, S Q_d0 S^T; the observer loop's finite
  check on the estimate keeps the entry check's outcome (overflowing but finite estimates
  are published, NaN and inf restart the filter); the observers' quick lever-arm removal is
  remove_lever_arm's, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import marine_gnc.estimation.kalman as kalman
from marine_gnc.estimation.kalman import (DPKalmanFilter, HEADING_ROWS, joseph_update,
                                          joseph_update_scalar, POSITION_ROWS)
from marine_gnc.core.kinematics import _lever_arm_quick, _remove_lever_arm_checked, ssa
from marine_gnc.loops.observer import ObserverLoop
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')
N_CASES = 3000
REL = 1e-12


def _H(rows) -> np.ndarray:
    """H = E_a + E_b of the row pair(s) (two slices, or two indices for one row)."""
    a, b = rows
    if isinstance(a, slice):
        idx_a, idx_b = range(15)[a], range(15)[b]
    else:
        idx_a, idx_b = [a], [b]
    H = np.zeros((len(idx_a), 15))
    for m, (i, j) in enumerate(zip(idx_a, idx_b)):
        H[m, i] = H[m, j] = 1.0
    return H


def joseph_reference(x, P, y, H, R):
    """The Joseph-form update as written in the book: K = P H^T S^-1,
    x+ = x + K y, P+ = (I - K H) P (I - K H)^T + K R K^T."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    IKH = np.eye(P.shape[0]) - K @ H
    return x + K @ y, IKH @ P @ IKH.T + K @ R @ K.T


def _random_case(rng):
    """A covariance with entries over ten orders of magnitude (the filter's mix of metres,
    radians and newtons), a round-off asymmetry, and a state."""
    A = rng.standard_normal((15, 15)) * 10 ** rng.uniform(-5.0, 5.0, 15)[:, None]
    P = A @ A.T + 1e-6 * np.diag(10 ** rng.uniform(-5.0, 5.0, 15))
    P = P + P * rng.uniform(-1e-15, 1e-15, P.shape)     # symmetric only to round-off
    return rng.standard_normal(15), P


@pytest.mark.parametrize('rows', [HEADING_ROWS, POSITION_ROWS], ids=['heading', 'position'])
def test_updates_equal_the_joseph_product_form(rows):
    rng = np.random.default_rng(29)
    H = _H(rows)
    m = H.shape[0]
    worst_x = worst_P = 0.0
    for _ in range(N_CASES):
        x, P = _random_case(rng)
        R = np.diag(10 ** rng.uniform(-7.0, 0.0, m))
        y = rng.standard_normal(m) * np.sqrt(np.diag(H @ P @ H.T + R))
        c = P @ H.T                                          # P H^T as the filter forms it
        if m == 1:
            s = float((H @ c)[0, 0] + R[0, 0])
            x1, P1 = joseph_update_scalar(x, P, float(y[0]), c[:, 0], s, rows)
        else:
            x1, P1 = joseph_update(x, P, y, c, H @ c + R, rows)
        x_ref, P_ref = joseph_reference(x, P, y, H, R)
        sd = np.sqrt(np.diag(P))
        worst_x = max(worst_x, float(np.max(np.abs(x1 - x_ref) / sd)))
        worst_P = max(worst_P, float(np.max(np.abs(P1 - P_ref) / np.outer(sd, sd))))
    print(f'\n{m}-row update against the product form, in prior standard deviations: '
          f'x {worst_x:.2g}, P {worst_P:.2g}')
    # x + K y is the filter's old step; its gain (S^-1 in closed form against LAPACK's
    # inverse) differs by a few cond(S) roundings, up to 1e-12 for these S
    assert worst_x < 1e-11 and worst_P < REL


# ------------------------------------------------------------------ whole runs
def _product_form_scalar(x, P, y, c, s, rows):
    r = s - (c[rows[0]] + c[rows[1]])               # R back from S = H P H^T + R
    return joseph_reference(x, P, np.array([y]), _H(rows), np.array([[r]]))


def _product_form(x, P, y, c, S, rows):
    H = _H(rows)
    return joseph_reference(x, P, y, H, S - H @ c)


def _run_dp_demo(t_end: float):
    """dp_demo's stack for t_end s: the published estimates and P's largest relative
    asymmetry after each IMU tick."""
    from marine_gnc.runs.dp_stack import scenario_stack     # the whole stack: only here
    from marine_gnc.runs.scenario import load_scenario
    stack = scenario_stack(load_scenario('dp_demo'))
    asym = []
    stack.hooks.append(lambda st, t: asym.append(_asymmetry(st.observer.estimator.kf.P)))
    trace = stack.run(t_end)
    return np.asarray(trace.state, dtype=float), max(asym[10:])


def _asymmetry(P) -> float:
    return float(np.abs(P - P.T).max() / np.abs(P).max())


@pytest.fixture(scope='module')
def dp_demo_runs():
    """dp_demo for 60 s with the filter's updates and with the product form."""
    out = {}
    mp = pytest.MonkeyPatch()
    for name, (f1, f2) in {'fast': (None, None),
                           'product': (_product_form_scalar, _product_form)}.items():
        with mp.context() as m:
            if f1 is not None:
                m.setattr(kalman, 'joseph_update_scalar', f1)
                m.setattr(kalman, 'joseph_update', f2)
            out[name] = _run_dp_demo(60.0)
    return out


def test_dp_demo_estimates_equal_the_product_forms(dp_demo_runs):
    """The closed loop with the fast updates gives the product form's estimates to
    round-off (1e-10 in every column of the state trace over 60 s)."""
    fast, _ = dp_demo_runs['fast']
    ref, _ = dp_demo_runs['product']
    assert fast.shape == ref.shape and len(fast) > 500
    d = np.abs(fast[:, 1:] - ref[:, 1:]).max(axis=0)
    print('\nlargest difference per trace column:', d)
    assert np.all(fast[:, 0] == ref[:, 0])
    assert d.max() < 1e-10


def test_P_stays_symmetric(dp_demo_runs):
    """The written-out Joseph form keeps P symmetric to round-off over the run, as the
    product form does (dp_demo's P spans 19 orders of magnitude)."""
    _, fast = dp_demo_runs['fast']
    _, ref = dp_demo_runs['product']
    print(f'\nlargest relative asymmetry of P: {fast:.2g} (filter), {ref:.2g} (product form)')
    assert fast < 1e-13 and ref < 1e-13


# ------------------------------------------------------------------ estimate and model
def test_published_is_the_properties_bit_for_bit():
    rng = np.random.default_rng(3)
    f = DPKalmanFilter(V.M, V.D)
    f.update_position([1.0, 2.0], 0.3)
    for _ in range(200):
        x, P = _random_case(rng)
        x[8] = rng.uniform(-4.0, 4.0)                  # also outside [-pi, pi)
        f.kf.x, f.kf.P = x, P
        ref = np.concatenate((f.eta_w, f.eta, f.bias, f.nu, f.P_eta.ravel(),
                              f.P_nu.ravel()))
        got = f.published()
        assert got.tobytes() == ref.tobytes()
        assert got[5] == ssa(float(x[8]))


def test_rotated_discretization_is_the_rotation_of_the_vessel_parallel_one():
    """Phi = S Phi_0 S^T, Gamma = S Gamma_0, Q_d = S Q_d0 S^T to 1e-12 of each matrix's
    largest entry, Phi and Q_d contiguous (the predict's products want them so)."""
    rng = np.random.default_rng(5)
    f = DPKalmanFilter(V.M, V.D)
    worst = 0.0
    for _ in range(300):
        dt, psi = float(rng.choice([0.02, 0.05, 0.1])), rng.uniform(-4.0, 4.0)
        Phi0, Qd0 = kalman.van_loan(f._A0, f._Qc, dt)
        Gam0 = kalman.zoh_input(f._A0, f._B, dt)
        c, s = math.cos(psi), math.sin(psi)
        S = np.eye(15)
        for i, j in ((6, 7), (9, 10)):
            S[i, i] = S[j, j] = c
            S[i, j], S[j, i] = -s, s
        Phi, Gam, Qd = f.discretize(dt, psi)
        assert Phi.flags.c_contiguous and Qd.flags.c_contiguous
        for got, ref in ((Phi, S @ Phi0 @ S.T), (Gam, S @ Gam0), (Qd, S @ Qd0 @ S.T)):
            worst = max(worst, float(np.abs(got - ref).max() / np.abs(ref).max()))
    assert worst < REL


@pytest.mark.parametrize('value, restarted',
                         [(1e200, False), (math.nan, True), (math.inf, True)])
def test_estimate_check_keeps_the_entry_checks_outcome(value, restarted):
    """An estimate whose v.v overflows but whose entries are finite is published; a NaN or
    inf entry restarts the filter, as the entry-by-entry check decided."""
    loop = ObserverLoop('kalman', V, {})
    loop.on_imu(0.1, 0.2, 0.1)
    loop.on_fix(np.array([1.0, 2.0]), 0.15)
    assert loop.on_imu(0.2, 0.2, 0.2)
    loop.estimator.kf.x[13] = value                    # the sway velocity
    out = loop._estimate(0.2, None)
    assert (out is None) == restarted
    assert loop.events['non_finite_restart'] == int(restarted)
    if not restarted:
        assert out.nu[1] == value


def test_lever_arm_quick_path_is_remove_lever_arm_bit_for_bit():
    """remove_lever_arm's quick path gives its checked path's bits for float64 2-vectors and
    float headings, and leaves everything else (other types, sizes, NaN, an overflowing
    sum) to it, with its refusals."""
    rng = np.random.default_rng(7)
    for _ in range(N_CASES):
        p = rng.normal(0.0, 10 ** rng.uniform(-1.0, 6.0), 2)
        psi = float(rng.uniform(-10.0, 10.0))
        ant = rng.normal(0.0, 30.0, 2)
        got = _lever_arm_quick(p, psi, ant)
        assert got.tobytes() == _remove_lever_arm_checked(p, psi, ant).tobytes()
    ant = np.array([10.0, -2.0])
    for p, psi in (([1.0, 2.0], 0.1), (np.zeros(3), 0.1), (np.zeros(2, np.float32), 0.1),
                   (np.array([np.nan, 0.0]), 0.1), (np.array([1e308, 1e308]), 0.1),
                   (np.zeros(2), np.float64(0.1)), (np.zeros(2), math.inf)):
        assert _lever_arm_quick(p, psi, ant) is None
    f = DPKalmanFilter(V.M, V.D)
    for p, psi in ((np.array([np.nan, 0.0]), 0.1), (np.zeros(2), math.nan)):
        with pytest.raises(ValueError, match='must be finite'):
            f.update_position(p, psi)
        assert not f.initialized
