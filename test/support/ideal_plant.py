"""The supply vessel plant behind an ideal allocation with a first-order thrust lag and the
per-DOF thrust capability, step ``DT`` (moved from test_passive_dp.py; test_dp_adaptive_fl
runs its closed loops on it too)."""

import math

import numpy as np

from marine_gnc.allocation.thrust_allocation import dof_capability
from marine_gnc.models.vessel import load_vessel
from marine_gnc.sim.vessel import EnvironmentSettings, Plant

DT = 0.2
V = load_vessel('supply_vessel')
CAP = dof_capability(V.layout)


def calm(**kw) -> EnvironmentSettings:
    """No current, wind or waves unless given; no random variation."""
    d = dict(current_speed=0.0, current_speed_std=0.0, current_direction_std=0.0,
             wind_speed=0.0, wind_mean_std=0.0, wind_direction_std=0.0, wind_gust_std=0.0,
             wave_hs=0.0)
    d.update(kw)
    return EnvironmentSettings(**d)


class Loop:
    """Plant + ideal allocation with a first-order thrust lag and the capability limit."""

    def __init__(self, env, x0, seed=1, lag=2.0):
        self.p = Plant(V, env, dt=DT, seed=seed, x0=x0)
        self.p.tau_ideal = np.zeros(3)
        self.tau_act = np.zeros(3)
        self.a = 1.0 - math.exp(-DT / lag)

    def step(self, tau_cmd, extra=None):
        self.tau_act = self.tau_act + (np.clip(tau_cmd, -CAP, CAP) - self.tau_act) * self.a
        self.p.tau_ideal = self.tau_act if extra is None else self.tau_act + extra
        self.p.step()
