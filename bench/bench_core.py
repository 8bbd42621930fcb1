"""Benchmark: per-step cost of each core algorithm (not a test).

    .venv/bin/python bench/bench_core.py [--n 2000]

Times one step of every estimator, control law, guidance law and allocation in the pure
numpy core, as the nodes call them once per message. Baseline, measured in the same run: one
RK4 step of the supply vessel's 3-DOF model (``VesselModel.step``), the unit of work of the
simulator; the ratio says how many plant steps one algorithm step costs. The 0.1 s control
period is 100 000 us, so every figure here is far below it: what holds a node back is the
message handling, not the algorithm (see bench_closed_loop.py and bench_latency.py).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from marine_gnc.models.vessel import load_vessel  # noqa: E402


def per_call(fn, n: int) -> float:
    """Best-of-three mean time of ``fn()`` in microseconds."""
    fn()
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def cases(v):
    """(name, callable) pairs; each callable does one step as a node does."""
    from marine_gnc.allocation.thrust_allocation import ThrustAllocator
    from marine_gnc.control.dp.registry import make_law
    from marine_gnc.control.reference import ReferenceModel3
    from marine_gnc.estimation.kalman import DPKalmanFilter
    from marine_gnc.estimation.passive import PassiveObserver

    out = []
    eta = np.array([1.0, 2.0, 0.3])
    nu = np.array([0.1, 0.05, 0.001])
    tau = np.array([1e5, 5e4, 1e6])
    psi = 0.3

    for name, cls in (('DPKalmanFilter predict + heading + position', DPKalmanFilter),
                      ('PassiveObserver predict + heading + position', PassiveObserver)):
        f = cls(v.M, v.D, antenna=v.gnss_antenna)
        f.update_position(eta[:2], psi)

        def step(f=f):
            f.predict(tau, 0.1, psi)
            f.update_heading(psi)
            f.update_position(eta[:2] + 0.01, psi)
        out.append((name, step))

    ref = ReferenceModel3(wn=0.05, v_max=[1.0, 1.0, 0.05], a_max=[0.05, 0.05, 0.005])
    ref.reset(eta)
    ref.set_setpoint(eta + 1.0)
    out.append(('ReferenceModel3.update', lambda: ref.update(dt=0.1)))
    d = ref.update(dt=0.1)
    for law in ('pid', 'lqr', 'pd_bias', 'backstepping', 'backstepping_accel', 'wopc'):
        try:
            lw = make_law(law, v)
        except Exception as exc:  # noqa: BLE001 - a law that needs more is reported
            print(f'({law}: skipped, {exc})')
            continue
        out.append((f'DP law {law}', lambda lw=lw: lw.update(eta, nu, d[0], d[1], d[2], 0.1,
                                                             bias=np.zeros(3))))
    alloc = ThrustAllocator(v.layout)
    prev = alloc.allocate(tau)
    out.append(('ThrustAllocator.allocate (QP, rate limits)',
                lambda: alloc.allocate(tau, previous=prev, dt=0.1)))

    from marine_gnc.control.heading import heading_model, make_heading_law
    from marine_gnc.models.craft import load_craft
    ship = load_craft('container_ship')
    model = heading_model(ship, 7.3)
    for law in ('pid', 'lq', 'feedback_linearization', 'backstepping', 'sliding_mode',
                'sliding_mode_eigen'):
        hl = make_heading_law(law, model, math.radians(20.0), math.radians(20.0))
        out.append((f'heading law {law}',
                    lambda hl=hl: hl.update(0.1, 0.001, 0.2, 0.0, 0.0, 0.1)))

    from marine_gnc.control.depth import DepthSlidingMode
    auv = load_craft('auv')
    smc = DepthSlidingMode.from_craft(auv, U0=auv.service_speed)
    out.append(('DepthSlidingMode.update',
                lambda: smc.update(5.0, 0.01, 0.0, 0.0, 1.8, 10.0, 0.1)))

    from marine_gnc.control.rrd import RollDampingController, container_design_model, lq_rrd
    A, B, _ = container_design_model(ship, 7.3)
    des = lq_rrd(A, B)
    rrd = RollDampingController(des.G1, des.G2, math.radians(20.0), T_l=10.0, T_h=20.0)
    x5 = np.array([0.01, 0.001, 0.0005, 0.01, 0.1])
    out.append(('RollDampingController.update', lambda: rrd.update(x5, 0.1, 0.1)))

    from marine_gnc.guidance.los import LosGuidance
    g = LosGuidance(method='ilos', lookahead=525.0, acceptance_radius=350.0)
    g.set_route(np.array([[0.0, 0.0], [6000.0, 0.0], [9000.0, 4000.0]]))
    p = np.array([100.0, 20.0])
    out.append(('LosGuidance.update (ILOS)', lambda: g.update(p, 0.1)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--n', type=int, default=2000)
    args = ap.parse_args()
    v = load_vessel()
    x = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    tau = np.array([1e5, 5e4, 1e6])
    v_c = np.array([0.35, 0.35, 0.0])
    base = per_call(lambda: v.step(x, tau, v_c, 0.05), args.n)
    print(f'per-step cost of the core, best of 3 x {args.n} calls')
    print(f'  {"algorithm":48s} {"us/step":>9s} {"x plant step":>13s}')
    print(f'  {"VesselModel.step RK4 (baseline)":48s} {base:9.1f} {1.0:13.2f}')
    for name, fn in cases(v):
        t = per_call(fn, args.n)
        print(f'  {name:48s} {t:9.1f} {t / base:13.2f}')


if __name__ == '__main__':
    main()
