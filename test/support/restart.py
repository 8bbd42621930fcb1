"""A simulator restart in the dp_demo loop in one process (moved from test_time_jump.py;
test_simulator_restart compares the run across processes with it)."""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.loops.plant import make_plant_loop
from marine_gnc.runs.dp_stack import scenario_stack
from marine_gnc.runs.scenario import load_scenario


class _NoObserver:
    def on_fix(self, *args):
        return []

    on_imu = on_tau = on_fix


def restart_simulator(jump: bool, outage: float = 0.0, t_restart: float = 300.0,
                      t_after: float = 200.0) -> dict:
    """dp_demo in one process; at ``t_restart`` the simulator restarts (a new plant at its
    initial state, clock at 0) and, with ``jump``, every other loop gets ``time_jump(0)``
    as the nodes' ROS time-jump callbacks give it; with ``outage`` the observer gives no
    state for that long after the restart. Returns the figures after the restart."""
    stack = scenario_stack(load_scenario('dp_demo'))
    stack.record = False
    stack.run(t_restart)
    stack.plant = make_plant_loop(stack.plant.vessel_name, dict(stack.plant.values),
                                  stack.vessel)
    if jump:
        for lp in (stack.observer, stack.dp, stack.alloc):
            lp.time_jump(0.0)
    sp = stack.dp.setpoint
    t, dist, recovered = [], [], None
    controls = stack.dp.events['reference_restarts']
    observer = stack.observer
    if outage > 0.0:
        stack.observer = _NoObserver()
    while stack.t < t_after - 1e-9:
        if stack.t >= outage - 1e-9:
            stack.observer = observer
        out = stack.period()
        t.append(out.t)
        dist.append(math.hypot(out.eta[0] - sp[0], out.eta[1] - sp[1]))
        if recovered is None and stack.dp.eta_d is not None and not stack.dp.stale \
                and stack.dp.events['reference_restarts'] > controls:
            recovered = out.t
    return {'t': np.array(t), 'dist': np.array(dist), 'recovered': recovered,
            'refused': len(stack.refused), 'stack': stack}
