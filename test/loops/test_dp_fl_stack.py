"""The feedback linearization laws in the whole DP loop, in one process (``DPStack``).

The dp_demo scenario (current 0.5 m/s, waves Hs 2.5 m, slowly varying wind with gusts, a
30 s GNSS dropout, Kalman observer, QP allocation, thruster dynamics) run on the loop objects
as ``marine_gnc.runs.batch`` runs it, evaluated by the same analysis as the four-process
runner:

- issue 13 acceptance 2: ``fl_ned`` with integral action, with the law's M and D off by
  +-20 % (the law designed on a scaled vessel model, the plant unchanged), keeps the position
  error within 1 m p95 and the scenario passes its criteria; so do ``fl_body`` holding
  position through its outer loop and ``adaptive_fl`` (whose estimates stay in their box);
- acceptance 5: each law switches live (``DPStack.set_parameters``, the path of
  ``ros2 param set /dp_controller law ...``) during station keeping with no larger jump in
  tau than the bumpless laws that were there before (lqr, backstepping, fl_ned).
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from marine_gnc.runs import analysis, batch
from marine_gnc.runs.dp_stack import scenario_stack
from marine_gnc.runs.scenario import load_scenario

pytestmark = pytest.mark.slow

CORNERS = [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)]


def scaled(vessel, k_m: float, k_d: float):
    """M (rigid body and added) scaled by k_m, every damping term by k_d."""
    return dataclasses.replace(vessel, M_RB=k_m * vessel.M_RB, M_A=k_m * vessel.M_A,
                               D_lin=k_d * vessel.D_lin, crossflow_cd=k_d * vessel.crossflow_cd,
                               surge_cd=k_d * vessel.surge_cd)


def run_dp_demo(law: str, k_m: float = 1.0, k_d: float = 1.0):
    """dp_demo in one process with the law designed on the scaled model; (summary, stack)."""
    sc = load_scenario('dp_demo')
    overrides = {'dp_controller': {'law': law}}
    stack = scenario_stack(sc, overrides)
    # the controller's model only: every (re-)design of the loop uses it, the plant does not
    stack.dp.vessel = scaled(stack.vessel, k_m, k_d)
    stack.dp.law = stack.dp._build_law(stack.dp.values)
    stack.run(sc.duration)
    run = analysis.run_from_messages(batch.run_info(sc, overrides),
                                     stack.trace.messages(stack.alloc.names))
    return analysis.summarize(run), stack


@pytest.mark.parametrize('k_m,k_d', CORNERS)
@pytest.mark.parametrize('law', ['fl_ned', 'fl_body', 'adaptive_fl'])
def test_dp_demo_with_model_error(law, k_m, k_d):
    s, stack = run_dp_demo(law, k_m, k_d)
    dp = s['dp']
    print(f'\n{law}, law model M x{k_m}, D x{k_d}: position p95 '
          f'{dp["position_error_p95"]:.3f} m (max {dp["position_error_max"]:.3f}), heading '
          f'p95 {dp["heading_error_p95_deg"]:.3f} deg, pass {s["pass"]}')
    assert stack.dp.law.name == law and stack.refused == []
    assert dp['position_error_p95'] < 1.0 and dp['heading_error_p95_deg'] < 1.5
    assert s['pass'], {k: c for k, c in s['criteria'].items() if not c['pass']}
    if law == 'fl_ned':
        assert stack.dp.law.ki_ratio > 0                    # integral action on
        assert np.abs(stack.dp.law.integral_tau(0.5)).max() > 1e3
    if law == 'adaptive_fl':
        a = stack.dp.law
        assert np.all(a.theta >= a.theta_lower) and np.all(a.theta <= a.theta_upper)
        st = stack.dp.status(stack.t)
        print('  estimates: ' + ', '.join(f'{k.split(".")[1]} {v}' for k, v in
                                          st.values.items() if k.startswith('adaptive_fl.')))


# ----------------------------------------------------------------------------- bumpless


def _station(law: str):
    """dp_demo run to 400 s (station keeping at 10 m N, 10 m E, 30 deg) with ``law``."""
    stack = scenario_stack(load_scenario('dp_demo'), {'dp_controller': {'law': law}})
    stack.run(400.0)
    return stack


def _jump(stack, new: str) -> tuple[float, float]:
    """(the largest per-DOF step |tau_k - tau_k-1| / tau_max at the switch to ``new``, the
    largest in the second before it) on a copy of ``stack``."""
    st = copy.deepcopy(stack)
    k0 = len(st.trace.tau)
    st.run(st.t + 1.0)
    st.set_parameters('dp_controller', {'law': new})
    st.run(st.t + 0.5)
    assert st.dp.law.name == new
    tau = np.array(st.trace.tau)[k0:, [1, 2, 6]]
    d = np.abs(np.diff(tau, axis=0)) / np.asarray(st.dp.values['tau_max'])
    n = 10                         # the first tau of the new law is tau[n]
    return float(d[n - 1:n + 1].max()), float(d[:n - 1].max())


OLD = ('pid', 'lqr', 'backstepping', 'fl_ned')      # the bumpless laws before issue 13
NEW = ('fl_body', 'adaptive_fl')


@pytest.fixture(scope='module')
def stations():
    return {law: _station(law) for law in OLD + NEW}


@pytest.fixture(scope='module')
def bound(stations):
    """The bumpless bound: the largest switch jump between the bumpless laws that were there
    before (every ordered pair; backstepping_accel, whose acceleration filter starts from
    zero, and the non-integral pd_bias are left out: the bound is the stricter for it)."""
    jumps = {f'{a}->{b}': _jump(stations[a], b)[0] for a in OLD for b in OLD if a != b}
    print(f'\nswitch jumps between the earlier laws (max |d tau| / tau_max): '
          f'{ {k: round(v, 4) for k, v in jumps.items()} }')
    return max(jumps.values())


@pytest.mark.parametrize('src,new', [(a, b) for a in OLD + NEW for b in OLD + NEW
                                     if a != b and (a in NEW or b in NEW)])
def test_live_switch_is_bumpless(stations, bound, src, new):
    jump, before = _jump(stations[src], new)
    print(f'\n{src} -> {new}: jump {jump:.4f} of tau_max (step-to-step before {before:.4f}, '
          f'bound {bound:.4f})')
    assert jump <= bound
