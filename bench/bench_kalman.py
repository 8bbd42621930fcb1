"""Per-call cost of one DP Kalman filter step against filterpy's textbook KalmanFilter.

Run: ``.venv/bin/python bench/bench_kalman.py``. All figures come from the same run:

- ``dp``: :class:`marine_gnc.estimation.kalman.DPKalmanFilter`, one full 10 Hz step:
  predict (rotate the cached vessel-parallel discretization to the measured heading) +
  heading update + GNSS position update (lever arm, chi-square gates, wrapped innovation).
- ``baseline``: filterpy ``KalmanFilter`` with fixed F, B, Q, H, R of the same size
  (15 states, 3 inputs, 3 measurements): ``predict(u)`` + ``update(z)``.
- ``same work``: the same filterpy filter doing what ``dp`` does with fixed matrices, predict
  plus a 1-row (heading) and a 2-row (position) update. ``dp`` does more (the heading
  rotation, the gates, the input checks) and is still cheaper: its updates are the Joseph
  form written out for H = E_a + E_b (:func:`marine_gnc.estimation.kalman.joseph_update`),
  not filterpy's general one.
- ``expm``: what the frozen-heading model would cost if discretized the direct way, two
  matrix exponentials (Van Loan for Q_d, augmented for Gamma) of the 15-state model per step,
  not counting the filter itself, against ``rotate``: the cached vessel-parallel
  discretization rotated to the heading, which ``dp`` uses. This is why the filter caches and
  rotates.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys
import time

from filterpy.kalman import KalmanFilter
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marine_gnc.estimation.kalman import DPKalmanFilter, van_loan, zoh_input  # noqa: E402
from marine_gnc.models.vessel import load_vessel  # noqa: E402


def per_call_us(fns: dict, repeat: int = 15) -> dict:
    """Best-of-``repeat`` mean time per call of each ``fn(i)`` (m calls), in microseconds.

    The candidates take turns within each round, so a busy machine slows all of them alike
    and the ratios stay meaningful.
    """
    best = {k: math.inf for k in fns}
    for _ in range(repeat):
        for k, (fn, m) in fns.items():
            t0 = time.perf_counter()
            for i in range(m):
                fn(i)
            best[k] = min(best[k], (time.perf_counter() - t0) / m)
    return {k: v * 1e6 for k, v in best.items()}


def main() -> None:
    v = load_vessel('supply_vessel')
    rng = np.random.default_rng(0)
    n = 400
    psi = 0.3 + math.radians(0.1) * rng.standard_normal(n)
    pos = 0.3 * rng.standard_normal((n, 2))
    tau = 1e4 * rng.standard_normal((n, 3))

    f = DPKalmanFilter(v.M, v.D, antenna=v.gnss_antenna)
    f.update_position(pos[0], psi[0])

    def dp_step(i):
        f.predict(tau[i], 0.1, psi[i])
        f.update_heading(psi[i])
        f.update_position(pos[i], psi[i])

    Phi, Gam, Qd = f.discretize(0.1, 0.3)
    kf = KalmanFilter(dim_x=15, dim_z=3, dim_u=3)
    kf.F, kf.B, kf.Q = Phi, Gam, Qd
    kf.H = np.zeros((3, 15))
    kf.H[0, 3] = kf.H[0, 6] = kf.H[1, 4] = kf.H[1, 7] = kf.H[2, 5] = kf.H[2, 8] = 1.0
    kf.R = np.diag([0.09, 0.09, 3e-6])
    kf.P = f.P0.copy()
    kf.x = np.zeros(15)
    z = np.column_stack((pos, psi))

    def baseline_step(i):
        kf.predict(u=tau[i])
        kf.update(z[i])

    # the same work as dp_step with fixed matrices: predict + a 1-row and a 2-row update
    kf2 = KalmanFilter(dim_x=15, dim_z=3, dim_u=3)
    kf2.F, kf2.B, kf2.Q, kf2.P, kf2.x = Phi, Gam, Qd, f.P0.copy(), np.zeros(15)
    H1, H2 = kf.H[2:3], kf.H[0:2]
    R1, R2 = kf.R[2:3, 2:3], kf.R[0:2, 0:2]

    def same_work_step(i):
        kf2.predict(u=tau[i])
        kf2.update(z[i, 2:3], R=R1, H=H1)
        kf2.update(z[i, 0:2], R=R2, H=H2)

    A = f._A0

    def expm_step(i):
        van_loan(A, f._Qc, 0.1 + 1e-9 * i)
        zoh_input(A, f._B, 0.1 + 1e-9 * i)

    def rotate_step(i):
        f.discretize(0.1, psi[i])

    t = per_call_us({'dp': (dp_step, n), 'base': (baseline_step, n),
                     'same': (same_work_step, n), 'expm': (expm_step, n // 4),
                     'rot': (rotate_step, n)})
    t_dp, t_base, t_same, t_expm, t_rot = t['dp'], t['base'], t['same'], t['expm'], t['rot']
    print('DP Kalman filter, 15 states, one 10 Hz step '
          '(per call, best of 15 rounds, interleaved)')
    print(f'  dp (predict + heading + position update): {t_dp:8.1f} us')
    print(f'  baseline filterpy predict + update      : {t_base:8.1f} us')
    print(f'  filterpy predict + 1-row + 2-row update : {t_same:8.1f} us (fixed matrices)')
    print(f'  discretization: cached + rotated        : {t_rot:8.1f} us (used, part of dp)')
    print(f'  discretization: direct expm per step    : {t_expm:8.1f} us (not used)')
    print(f'  ratio dp / baseline                     : {t_dp / t_base:8.2f}')
    print(f'  ratio dp / same-work filterpy           : {t_dp / t_same:8.2f}')
    print(f'  ratio direct expm / cached + rotated    : {t_expm / t_rot:8.2f}')
    print(f'  counters: {f.state_dict()}')


if __name__ == '__main__':
    main()
