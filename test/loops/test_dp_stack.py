"""Issue 11, acceptance 2: the loop objects run the DP loop in one process without ROS.

Regression (issue 23): ``marine_gnc.runs.dp_stack.DPStack`` (simulator, observer,
dp_controller and allocation loops in one process) against the golden runs of
``test/support/golden.py`` (four node processes in lockstep, recorded on one machine), within the
stated tolerance of :func:`golden.tolerance`. That the one-process run equals the
four-process run *to the last bit* is a determinism check of two runs made here:
``test_golden.py::test_golden_run_matches_the_recording`` runs both.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from support import golden
from marine_gnc.core.config import ConfigError
from marine_gnc.runs.dp_stack import DPStack, scenario_stack
from marine_gnc.runs.scenario import load_scenario

pytestmark = pytest.mark.repro

DP_LOOPS = [n for n, lp in golden.LOOPS.items() if 'dp_controller' in lp['nodes']]


@pytest.mark.parametrize('name', list(golden.SCENARIOS) + DP_LOOPS)
def test_in_process_run_matches_the_recording(name):
    t0 = time.perf_counter()
    got = golden.run_in_process(name)
    wall = time.perf_counter() - t0
    bad = golden.compare(name, got)
    print(f'\n{name}: {len(got["ground_truth"])} periods in {wall:.2f} s: '
          f'{bad or "within tolerance"} (worst {golden.worst(name, got):.2g} of it)')
    assert bad == []


def test_the_tolerance_catches_a_gain_change_and_another_seed():
    """A 1e-3 relative change of the pid law's wn, or another seed, exceeds the regression
    tolerance at least 100 times (measured: 3.4e5 and 4.8e7 times)."""
    wn = [0.08 * (1 + 1e-3)] * 3
    gain = golden.run_in_process('dp_kalman_pid', {'dp_controller': {'pid.wn': wn}})
    seed = golden.run_in_process('dp_kalman_pid', {'simulator': {'seed': 8}})
    r_gain, r_seed = golden.worst('dp_kalman_pid', gain), golden.worst('dp_kalman_pid', seed)
    print(f'\ngain 1e-3: {r_gain:.3g} x the tolerance, seed 8: {r_seed:.3g} x')
    assert r_gain >= 100.0 and r_seed >= 100.0
    assert golden.compare('dp_kalman_pid', gain) and golden.compare('dp_kalman_pid', seed)


def test_in_process_runs_are_deterministic():
    """Two in-process runs of one seeded loop here: equal to the last bit."""
    a, b = golden.run_in_process('dp_kalman_lqr'), golden.run_in_process('dp_kalman_lqr')
    assert golden.bitwise(a, b) == []


def test_stack_refuses_unknown_nodes_and_parameters_by_name():
    with pytest.raises(ConfigError, match='kalman_filter'):
        DPStack({'kalman_filter': {}})
    with pytest.raises(ConfigError, match='dp_controller.gain'):
        DPStack({'dp_controller': {'gain': 1.0}})
    with pytest.raises(ConfigError, match='passive_observer'):
        DPStack({'kalman_observer': {}, 'passive_observer': {}})


def test_timeline_parameter_change_lands_at_its_time():
    """A timeline ``set`` is applied once the period stamped at its time is measured: the
    plant steps on from 3.0 s with the new current speed, and before it with the old."""
    sc = load_scenario('dp_demo')
    sc.timeline = [type(sc.timeline[0])(t=3.0, set={'simulator': {'current_speed': 1.5}})]
    stack = scenario_stack(sc)
    speeds = []
    for _ in range(50):
        stack.period()
        speeds.append((stack.t, stack.plant.plant.current.speed))
    before = [s for t, s in speeds if t < 3.0 - 1e-9]
    after = [s for t, s in speeds if t >= 3.0 - 1e-9]
    assert set(before) == {0.5} and set(after) == {1.5}
    assert math.isclose(min(t for t, s in speeds if s == 1.5), 3.0, abs_tol=1e-9)
    assert np.all(np.isfinite(stack.trace.arrays()['ground_truth']))
