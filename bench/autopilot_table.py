"""Comparison table of the heading laws on the container ship (issue 3, README table).

Every law runs the same seeded scenario in-process (pure numpy): the Son & Nomoto container
ship at 7.3 m/s, a 30 deg course change at t = 0, a constant yaw moment of 1.5e7 N m (about
2.5 deg of rudder) and gyrocompass/rate-gyro noise with the simulator's default standard
deviations (0.1 deg, 0.0005 rad/s), seed 1. Then the robustness runs of acceptance 3
(K and T of the control model off by +-20 %), noise-free, with the default reference in calm
water and with a fast reference under the yaw moment, and the bumpless-switch steps.

    .venv/bin/python bench/autopilot_table.py            # prints markdown tables
    .venv/bin/python bench/autopilot_table.py --quick    # fewer variants
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marine_gnc.control.heading import heading_model, make_heading_law  # noqa: E402
from marine_gnc.control.reference import AutopilotReference  # noqa: E402
from marine_gnc.metrics.autopilot import step_metrics  # noqa: E402
from marine_gnc.models.craft import load_craft  # noqa: E402
from marine_gnc.sim.autopilot import closed_loop  # noqa: E402

D = math.radians
U0, STEP, DT = 7.3, D(30.0), 0.5
MOMENT = [0, 0, 0, 0, 0, 1.5e7]
LAWS = [
    ('pid', {}),
    ('lq', {'criterion': 'koyama'}),
    ('lq', {'criterion': 'norrbin'}),
    ('lq', {'criterion': 'van_amerongen_tanker'}),
    ('lq', {'criterion': 'van_amerongen_cargo'}),
    ('lq', {'design': 'state_space'}),
    ('feedback_linearization', {}),
    ('backstepping', {'integral': 'augmentation'}),
    ('backstepping', {'integral': 'adaptation'}),
    ('backstepping', {'integral': 'none', 'kappa1': 2.0, 'kappa2': 2.0}),
    ('sliding_mode', {'boundary': 'tanh'}),
    ('sliding_mode', {'boundary': 'sat'}),
    ('sliding_mode_eigen', {}),
]


def label(name: str, kw: dict) -> str:
    extra = ', '.join(f'{k}={v}' for k, v in kw.items())
    return f'`{name}`' + (f' ({extra})' if extra else '')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args(argv)
    ship = load_craft('container_ship')
    model = heading_model(ship, U0)
    print(f'Control model at {U0} m/s: K = {model.K:.4f} 1/s, T = {model.T:.2f} s, '
          f'n3 = {model.n3:.0f} s^2\n')
    print('| law | integral | overshoot % | settling s (0.2 deg) | final error deg | '
          'IAE deg s | rudder RMS deg | rudder rate RMS deg/s | max rudder deg | '
          'Koyama % (13.81) |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    t0 = time.perf_counter()
    for name, kw in (LAWS[:1] + LAWS[5:7] if args.quick else LAWS):
        law = make_heading_law(name, model, D(20.0), D(20.0), **kw)
        run = closed_loop(ship, law, STEP, 900.0, dt=DT, U0=U0, reference=AutopilotReference(),
                          tau_ext=MOMENT, heading_noise=D(0.1), rate_noise=0.0005, seed=1)
        m = step_metrics(run.t, run.psi, run.delta, 0.0, STEP, psi_d=run.psi_d)
        print(f'| {label(name, kw)} | {"yes" if law.integral else "no"} | '
              f'{m.overshoot_pct:.2f} | {m.settling_time:.0f} | {m.final_error_deg:.3f} | '
              f'{m.iae_deg_s:.0f} | {m.rudder_rms_deg:.2f} | {m.rudder_rate_rms_deg_s:.2f} | '
              f'{m.rudder_max_deg:.1f} | {m.koyama_pct:.3f} |')
    scenarios = (('default reference, calm water', AutopilotReference, None),
                 ('fast reference (wn 0.1 rad/s, 1 deg/s, 0.2 deg/s^2), 1.5e7 N m moment',
                  lambda: AutopilotReference(wn=0.1, r_max=D(1.0), a_max=D(0.2)), MOMENT))
    for title, make_ref, load in scenarios:
        print(f'\nRobustness, {title}, no noise: control model K_hat = kK K, '
              'T_hat = kT T\n')
        print('| law | kK | kT | overshoot % | settling s (0.2 deg) | IAE deg s | '
              'max error after 350 s deg |')
        print('|---|---|---|---|---|---|---|')
        for name, kw in (('sliding_mode', {}), ('feedback_linearization', {}),
                         ('feedback_linearization', {'integral': False})):
            for kK, kT in ((1.0, 1.0), (0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)):
                law = make_heading_law(name, model.scaled(kK, kT), D(20.0), D(20.0), **kw)
                run = closed_loop(ship, law, STEP, 500.0, dt=DT, U0=U0, reference=make_ref(),
                                  tau_ext=load)
                m = step_metrics(run.t, run.psi, run.delta, 0.0, STEP, psi_d=run.psi_d)
                tail = run.t > 350.0
                print(f'| {label(name, kw)} | {kK} | {kT} | {m.overshoot_pct:.2f} | '
                      f'{m.settling_time:.0f} | {m.iae_deg_s:.0f} | '
                      f'{np.degrees(np.abs(run.psi[tail] - STEP).max()):.3f} |')
    print('\nBumpless switch at t = 100 s of the calm-water turn (largest command change '
          'per 0.5 s step from 2 s before to 20 s after):\n')
    print('| from | to | max step deg |')
    print('|---|---|---|')
    for a, b in (('pid', 'lq'), ('lq', 'sliding_mode'), ('sliding_mode', 'sliding_mode_eigen'),
                 ('backstepping', 'feedback_linearization'), ('sliding_mode_eigen', 'pid')):
        run = closed_loop(ship, make_heading_law(a, model, D(20), D(20)), STEP, 130.0, dt=DT,
                          U0=U0, reference=AutopilotReference(),
                          switch=(100.0, make_heading_law(b, model, D(20), D(20))))
        k = int(np.searchsorted(run.t, 100.0))
        jump = np.degrees(np.abs(np.diff(run.delta_c[k - 4:k + 40])).max())
        print(f'| {a} | {b} | {jump:.3f} |')
    print(f'\n(computed in {time.perf_counter() - t0:.0f} s)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
