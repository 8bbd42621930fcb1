"""The dp_demo loop in one process, with fault hooks, for the fault-injection suite.

The loop is :class:`marine_gnc.runs.dp_stack.DPStack`: the loop objects of the simulator,
kalman_observer, dp_controller and allocation nodes, wired as the four-process lockstep run
wires them (the same trajectory, bit for bit; ``test/loops/test_dp_stack.py``). No loop is re-wired
here: this module only records a trace per control period and gives the fault cases handles
on the loops (sensor fault windows of the plant, the observer's frozen-heading check and
counters, a thruster trip reported to the allocation as ``actuators/health`` reports it).
One control period is 0.1 s, the plant steps 0.05 s, GNSS 2 Hz. The cross-process behaviour
of the same faults is covered by test_node_faults.py.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import math

import numpy as np

from marine_gnc.core.kinematics import ssa
from marine_gnc.runs.dp_stack import DPStack, SETPOINT_LEAD

PERIOD = 0.1
SETPOINT = np.array([10.0, 10.0, math.radians(30.0)])


@dataclass
class Trace:
    """Time series of a run (one row per control period)."""

    t: list = field(default_factory=list)
    eta: list = field(default_factory=list)        # true LF pose
    eta_hat: list = field(default_factory=list)
    eta_d: list = field(default_factory=list)
    tau: list = field(default_factory=list)        # commanded
    tau_achieved: list = field(default_factory=list)
    heading_used: list = field(default_factory=list)

    def arrays(self) -> None:
        for k, v in vars(self).items():
            setattr(self, k, np.asarray(v))

    def window(self, a: float, b: float) -> np.ndarray:
        return (self.t >= a) & (self.t < b)

    def position_error(self, target=SETPOINT) -> np.ndarray:
        """Distance of the true LF position from the set point (m)."""
        return np.hypot(self.eta[:, 0] - target[0], self.eta[:, 1] - target[1])

    def heading_error(self, target=SETPOINT) -> np.ndarray:
        return np.abs(ssa(self.eta[:, 2] - target[2]))

    def observer_error(self) -> np.ndarray:
        return np.hypot(self.eta_hat[:, 0] - self.eta[:, 0], self.eta_hat[:, 1] - self.eta[:, 1])


class DPLoop:
    """The dp_demo loop (default environment, seed 1) with a setpoint step at 20 s."""

    def __init__(self, seed: int = 1, law: str = 'pid', setpoint_at: float = 20.0,
                 setpoint=SETPOINT):
        self.stack = DPStack({'simulator': {'seed': seed}, 'kalman_observer': {},
                              'dp_controller': {'law': law}, 'allocation': {}})
        self.stack.record = False
        self.setpoint_at = setpoint_at
        self.setpoint = np.asarray(setpoint, dtype=float)
        self._sp_sent = False
        self.trace = Trace()

    # ----- handles on the loops for the fault cases
    @property
    def v(self):
        """The vessel model."""
        return self.stack.vessel

    @property
    def plant(self):
        """The simulator's plant (sensor fault windows, thruster failures)."""
        return self.stack.plant.plant

    @property
    def kf(self):
        """The observer's Kalman filter."""
        return self.stack.observer.estimator

    @property
    def frozen(self):
        """The observer's frozen-heading check."""
        return self.stack.observer.heading_check

    @property
    def alloc(self):
        """The allocation's ThrustAllocator."""
        return self.stack.alloc.alloc

    def trip(self, name: str) -> None:
        """A thruster fails: the plant loses it, and its driver reports it on
        ``actuators/health`` (what the allocation reallocates on)."""
        i = self.v.layout.names.index(name)
        self.plant.thrusters.failed[i] = True
        self.stack.alloc.health_failed[i] = True

    def command_setpoint(self, eta_r) -> None:
        """A ``dp/setpoint`` now (stamped with the current time)."""
        self.stack.send_setpoint(eta_r, 0.0)

    def fork(self) -> 'DPLoop':
        """An independent copy of the loop at its current time (same RNG states), so
        that every fault case starts from the same steady station keeping."""
        twin = copy.deepcopy(self)
        twin.trace = Trace()
        return twin

    def run(self, t_end: float) -> Trace:
        """Run on from the current time to ``t_end``; return this leg's trace."""
        st = self.stack
        while int(round(st.t / PERIOD)) < int(round(t_end / PERIOD)):
            t_next = st.t + PERIOD
            if not self._sp_sent and t_next >= self.setpoint_at - SETPOINT_LEAD:
                st.send_setpoint(self.setpoint, self.setpoint_at)
                self._sp_sent = True
            st.period()
            obs, dp = st.observer, st.dp
            if not obs.estimator.initialized or dp.eta_d is None:
                continue
            tr = self.trace
            tr.t.append(st.t)
            tr.eta.append(st.last_period.eta.copy())
            tr.eta_hat.append(obs.estimator.eta.copy())
            tr.eta_d.append(dp.eta_d.copy())
            tr.tau.append(dp.tau.copy())
            tr.tau_achieved.append(np.asarray(st.alloc.result.tau_achieved, dtype=float))
            tr.heading_used.append(not obs.heading_frozen)
        trace, self.trace = self.trace, Trace()
        trace.arrays()
        return trace
