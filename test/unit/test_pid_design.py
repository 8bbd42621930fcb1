"""PID design check (issue 17): every stable design is accepted, an unstable one refused.

The check is the stability of the linear closed-loop error dynamics of the DP model
(13.447)-(13.448) under the PID (13.451) with integral action, at every heading (5 deg grid):
M e'' + (D + Kd) e' + Kp e + Ki int e = 0 in vessel-parallel coordinates. A slow loop on a
well-damped vessel has Kd = 2 M Z W - D negative in some DOF (yaw below about 0.044 rad/s for
the supply vessel); it used to be refused for not being positive definite although it is
stable. The accepted slow designs hold the dp_demo setpoint in the in-process DP stack
(simulator, Kalman filter, PID, allocation), with the scenario's current, wind and waves.
"""

import math

import numpy as np
import pytest

from marine_gnc.core import frames
from marine_gnc.control.dp.nonlinear import PDBiasLaw
from marine_gnc.control.dp.pid import (PIDLaw, check_pid_design, pid_closed_loop_eigenvalues,
                                       pole_placement_gains)
from marine_gnc.core.kinematics import Rz
from marine_gnc.models.vessel import load_vessel
from marine_gnc.runs.dp_stack import scenario_stack
from marine_gnc.runs.scenario import load_scenario

V = load_vessel('supply_vessel')
SLOW = ([0.08, 0.08, 0.03], [0.02, 0.02, 0.02])
SETPOINT = (10.0, 10.0, math.radians(30.0))


def _ned_eigenvalues(Kp, Kd, Ki, psi):
    """The same closed loop written in NED, state [int e, e, nu]: an independent oracle."""
    R = Rz(psi)
    Minv = np.linalg.inv(V.M)
    Z, eye = np.zeros((3, 3)), np.eye(3)
    A = np.block([[Z, eye, Z], [Z, Z, R],
                  [-Minv @ R.T @ Ki, -Minv @ R.T @ Kp, -Minv @ (V.D + Kd)]])
    return np.linalg.eigvals(A)


@pytest.mark.parametrize('wn', SLOW)
def test_slow_designs_accepted_and_stable(wn):
    """Kd is not positive definite in yaw, the loop is stable: accepted."""
    Kp, Kd, Ki = pole_placement_gains(V.M, V.D, wn)
    assert Kd[2, 2] < 0                      # what the old positive-definite check refused
    law = PIDLaw(V.M, V.D, wn=wn)
    assert law.slowest_eigenvalue.real < 0
    print(f'wn {wn}: accepted, slowest closed-loop eigenvalue {law.slowest_eigenvalue:.4g}')
    # at heading 0 the loop decouples into s^3 + 2 wn s^2 + wn^2 s + 0.1 wn^3 per DOF
    lam = np.sort_complex(pid_closed_loop_eigenvalues(V.M, V.D, Kp, Kd, Ki, 0.0))
    ref = np.sort_complex(np.concatenate([np.roots([1.0, 2 * w, w * w, 0.1 * w ** 3])
                                          for w in wn]))
    np.testing.assert_allclose(lam, ref, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize('psi', np.radians([0.0, 30.0, 95.0, 200.0, 315.0]))
def test_eigenvalues_match_the_ned_formulation(psi):
    Kp, Kd, Ki = pole_placement_gains(V.M, V.D, [0.05, 0.07, 0.03], zeta=0.8, ki_ratio=0.2)
    lam = np.sort_complex(pid_closed_loop_eigenvalues(V.M, V.D, Kp, Kd, Ki, psi))
    ref = np.sort_complex(_ned_eigenvalues(Kp, Kd, Ki, psi))
    np.testing.assert_allclose(lam, ref, rtol=1e-7, atol=1e-10)


def test_pd_design_leaves_out_the_unused_integrators():
    """Ki = 0: 6 eigenvalues (the integrator never reaches tau), the slow PD accepted."""
    Kp, Kd, _ = pole_placement_gains(V.M, V.D, 0.02)
    lam = pid_closed_loop_eigenvalues(V.M, V.D, Kp, Kd, np.zeros((3, 3)))
    assert lam.shape == (6,) and np.all(lam.real < 0)
    PDBiasLaw(V.M, V.D, wn=[0.08, 0.08, 0.02])


def _hold(wn, t_end, window):
    """Run dp_demo with pid.wn; max position and heading error in the last ``window`` s."""
    stack = scenario_stack(load_scenario('dp_demo'), {'dp_controller': {'pid.wn': wn}})
    stack.run(t_end)
    gt = stack.trace.arrays()['ground_truth']
    last = gt[gt[:, 0] >= t_end - window]
    pos = np.hypot(last[:, 1] - SETPOINT[0], last[:, 2] - SETPOINT[1])
    psi = np.array([frames.attitude_xyzw(*q)[2] for q in last[:, 4:8]])
    hdg = np.abs(np.angle(np.exp(1j * (psi - SETPOINT[2]))))
    assert not stack.refused
    return float(pos.max()), math.degrees(float(hdg.max()))


# (wn, run length, window, position bound m, heading bound deg). dp_demo steps the setpoint
# at 20 s through a 0.05 rad/s reference model; measured on this code: [0.08, 0.08, 0.03]
# 0.40 m / 0.95 deg over 400-600 s; 0.02 rad/s 0.86 m / 0.83 deg over 700-1000 s (1.0 m
# over 400-600 s: the slow loop is still settling there). Bounds: the dp_demo criteria's
# 1.5 deg heading, 0.6 m and 1.2 m position.
HOLD = [([0.08, 0.08, 0.03], 600.0, 200.0, 0.6, 1.5),
        ([0.02, 0.02, 0.02], 1000.0, 300.0, 1.2, 1.5)]


@pytest.mark.parametrize('wn, t_end, window, pos_max, hdg_max', HOLD)
def test_slow_design_holds_the_dp_demo_setpoint(wn, t_end, window, pos_max, hdg_max):
    pos, hdg = _hold(wn, t_end, window)
    print(f'wn {wn}: last {window:.0f} s of {t_end:.0f} s: position error max {pos:.2f} m, '
          f'heading error max {hdg:.2f} deg')
    assert pos < pos_max and hdg < hdg_max


def test_unstable_design_refused_with_the_eigenvalue():
    """Kd = -(pole-placed Kd): negative total damping, refused, the reason given."""
    _, Kd, _ = pole_placement_gains(V.M, V.D, 0.08)
    with pytest.raises(ValueError, match=r'unstable closed loop: eigenvalue [0-9.e+-]+') as e:
        PIDLaw(V.M, V.D, Kd=-Kd)
    assert 'D + Kd is not positive definite' in str(e.value)
    # too much integral action for the damping: every gain definite, the loop unstable
    Kp, Kd, Ki = pole_placement_gains(V.M, V.D, 0.08)
    with pytest.raises(ValueError, match='unstable closed loop') as e:
        PIDLaw(V.M, V.D, Ki=30 * Ki)
    assert 'definite' not in str(e.value)
    # marginal: no stiffness and no integral action in yaw
    with pytest.raises(ValueError, match='unstable closed loop'):
        PIDLaw(V.M, V.D, Kp=np.diag([Kp[0, 0], Kp[1, 1], 0.0]),
               Ki=np.diag([Ki[0, 0], Ki[1, 1], 0.0]))


def test_unstable_design_refused_by_the_stack():
    with pytest.raises(ValueError, match='unstable closed loop'):
        scenario_stack(load_scenario('dp_demo'),
                       {'dp_controller': {'pid.kd': [-1e6, -1.5e6, -3e8]}})


def test_live_gain_change_all_or_nothing():
    law = PIDLaw(V.M, V.D)
    Kd0 = law.Kd.copy()
    _, Kd, _ = pole_placement_gains(V.M, V.D, 0.08)
    with pytest.raises(ValueError, match='unstable closed loop'):
        law.set_gains(Kd=-Kd)
    np.testing.assert_array_equal(law.Kd, Kd0)
    law.set_gains(wn=[0.08, 0.08, 0.03])
    assert law.Kd[2, 2] < 0 and law.slowest_eigenvalue.real < 0


@pytest.mark.parametrize('kw', [dict(Kp=[1e5, np.nan, 1e8]), dict(Kd=[1.0, 2.0]),
                                dict(Ki=[1.0, 2.0, 3.0, 4.0]), dict(Kp='stiff'),
                                dict(Kd=np.ones((3, 2)))])
def test_non_finite_or_wrong_size_gains_refused(kw):
    with pytest.raises(ValueError, match='NaN or Inf|must be|numeric'):
        PIDLaw(V.M, V.D, **kw)


def test_check_returns_the_slowest_eigenvalue_over_headings():
    Kp, Kd, Ki = pole_placement_gains(V.M, V.D, 0.08)
    worst = check_pid_design(V.M, V.D, Kp, Kd, Ki)
    grid = np.radians(np.arange(0.0, 360.0, 5.0))
    ref = max(pid_closed_loop_eigenvalues(V.M, V.D, Kp, Kd, Ki, p).real.max() for p in grid)
    assert worst.real == pytest.approx(ref, rel=1e-12)
