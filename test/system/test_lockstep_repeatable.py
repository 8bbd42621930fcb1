"""Lockstep repeatability beyond the DP/PID loop (issue 8): two seeded lockstep runs of the
same loop across processes give bitwise identical ground truth, for the heading autopilot on
the container ship and for DP with the passive observer + pd_bias and the Kalman observer +
backstepping (the DP/PID and LQ loops: test_closed_loop_dp.py).

Each run starts the simulator paused, waits until this test's recorder and every node is on
the graph, sends the setpoint, then lets time run; the recorder subscribes reliably to
``ground_truth/odom`` and keeps every message stamped up to ``T_END``.
"""

from __future__ import annotations

import numpy as np
import pytest

from support.lockstep_runs import ground_truth_run, LOOPS, T_END

pytestmark = pytest.mark.slow


# the container-ship autopilot and passive_observer + pd_bias pairs run under a CPU hog in
# test_lockstep_load.py (the same loops, the stronger check); this one keeps the third
@pytest.mark.parametrize('name', ['kalman_observer_backstepping'])
def test_two_seeded_lockstep_runs_are_identical(name, domain_id, tmp_path):
    """Two runs, same seed: every ground-truth sample up to 40 s equal, bit for bit."""
    a = ground_truth_run(LOOPS[name], domain_id, tmp_path / 'a')
    b = ground_truth_run(LOOPS[name], domain_id, tmp_path / 'b')
    n = int(round(T_END / 0.1))
    assert len(a) >= n and len(b) >= n, (len(a), len(b))
    assert a.shape == b.shape
    moved = np.ptp(a[:, 1:4], axis=0).max()
    print(f'{name}: {len(a)} samples, largest position change {moved:.2f} m, '
          f'largest difference between the runs {np.abs(a - b).max():.3g}')
    assert moved > 0.5             # the loop did something
    assert np.array_equal(a, b)
