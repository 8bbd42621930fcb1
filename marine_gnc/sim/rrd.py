"""Closed-loop RRD simulations with servo limits (Fossen Section 13.1.5), for the acceptance
runs and the figures.

- :func:`simulate_linear`: the linear model (13.134) x_dot = A x + B u + E w with exact ZOH
  steps,
- :func:`simulate_craft`: the nonlinear container ship (RK4), fins through their roll moment,
- :func:`Servo`: the craft's servo model (rate and magnitude limits, no lag) for the linear
  model and the fins, which are no actuator of the craft; :class:`RollRecord`: the time series
  of a run.

The controller is :class:`marine_gnc.control.rrd.RollDampingController`. Pure numpy/scipy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.linalg import expm

from marine_gnc.control.rrd import FinPair, RollDampingController
from marine_gnc.core.kinematics import ssa
from marine_gnc.models import container as cs
from marine_gnc.models.craft import ActuatorServo, rk4
from marine_gnc.models.linearize import trim
from marine_gnc.core.validation import shaped_array


def Servo(u_max, rate_max) -> ActuatorServo:
    """Rate- and magnitude-limited servo without lag, limits +-``u_max``: the craft's servo
    model (:class:`~marine_gnc.models.craft.ActuatorServo`, which moves at most
    rate_max * dt toward the clipped command) built from limits instead of actuator specs
    (:meth:`~marine_gnc.models.craft.ActuatorServo.limits`), for the linear model and the
    fins, which are no actuator of the craft."""
    hi = np.atleast_1d(np.asarray(u_max, dtype=float))
    return ActuatorServo.limits(-hi, hi, rate_max)


@dataclass
class RollRecord:
    """Time series of a closed-loop run (rad, rad/s)."""

    t: np.ndarray
    x: np.ndarray            #: (N, 5) [v, p, r, phi, psi]
    u: np.ndarray            #: (N, m) actual actuator values
    psi_d: np.ndarray

    @property
    def p(self) -> np.ndarray:
        """Roll rate."""
        return self.x[:, 1]

    @property
    def phi(self) -> np.ndarray:
        """Roll angle."""
        return self.x[:, 3]

    @property
    def psi_err(self) -> np.ndarray:
        """Heading error ssa(psi - psi_d)."""
        return ssa(self.x[:, 4] - self.psi_d)

    def window(self, t0: float, t1: float = math.inf) -> 'RollRecord':
        """The samples with t0 <= t <= t1."""
        k = (self.t >= t0) & (self.t <= t1)
        return RollRecord(self.t[k], self.x[k], self.u[k], self.psi_d[k])


def _psi_d_of(psi_d):
    return psi_d if callable(psi_d) else (lambda t, v=float(psi_d): v)


def simulate_linear(A, B, E, controller: RollDampingController, load, T_end: float,
                    dt: float = 0.1, psi_d=0.0, u_rate=math.radians(20.0),
                    roll_on=None, x0=None) -> RollRecord:
    """Closed loop x_dot = A x + B u + E w(t) with servos, exact ZOH discretization.

    ``load`` is w sampled at the step times (array of length >= T_end/dt + 1, or a callable
    of t); the servos limit magnitude to ``controller.u_max`` and rate to ``u_rate``.
    ``roll_on(t)`` (optional) switches the roll feedback during the run.
    """
    A = shaped_array('A', A, (5, 5))
    B = shaped_array('B', B, (5, None))
    m = B.shape[1]
    E = np.asarray(E, dtype=float).reshape(5, -1)
    nw = E.shape[1]
    Mx = np.zeros((5 + m + nw, 5 + m + nw))
    Mx[:5, :5] = A
    Mx[:5, 5:5 + m] = B
    Mx[:5, 5 + m:] = E
    Phi = expm(Mx * dt)
    Ad, Bd, Ed = Phi[:5, :5], Phi[:5, 5:5 + m], Phi[:5, 5 + m:]
    n = int(round(T_end / dt)) + 1
    t = np.arange(n) * dt
    w = np.array([load(tk) for tk in t]) if callable(load) else np.asarray(load, float)[:n]
    w = w.reshape(n, nw)
    servo = Servo(controller.u_max, u_rate)
    psi_fn = _psi_d_of(psi_d)
    x = np.zeros(5) if x0 is None else np.asarray(x0, dtype=float).copy()
    X = np.empty((n, 5))
    U = np.empty((n, m))
    Pd = np.empty(n)
    for k in range(n):
        if roll_on is not None:
            controller.set_roll_enabled(roll_on(t[k]))
        Pd[k] = psi_fn(t[k])
        cmd = controller.update(x, Pd[k], dt)
        u = servo.step(cmd, dt)
        X[k], U[k] = x, u
        x = Ad @ x + Bd @ u + Ed @ w[k]
    return RollRecord(t, X, U, Pd)


def simulate_craft(craft, controller: RollDampingController, disturbance, T_end: float,
                   U0: float, dt: float = 0.1, psi_d=0.0, fins: FinPair | None = None,
                   roll_on=None) -> RollRecord:
    """Closed loop on a nonlinear craft with a rudder (the container ship), RK4 at ``dt``.

    The craft's own ActuatorServo models the rudder; the shaft is held at the trim speed for
    U0. ``disturbance(t, eta, nu)`` is a body load (6,) (e.g. :class:`WaveRollMoment`).
    With ``fins`` the controller's second input is the fin angle; its moment is added to
    the load (fins are no actuator of the craft model), through a :func:`Servo`.
    """
    x, u0 = trim(craft, U0)
    servo = ActuatorServo(craft.actuators)
    servo.u = u0.copy()
    fin_servo = Servo(fins.alpha_max, fins.rate_max) if fins is not None else None
    n = int(round(T_end / dt)) + 1
    t = np.arange(n) * dt
    psi_fn = _psi_d_of(psi_d)
    X = np.empty((n, 5))
    U = np.empty((n, controller.m))
    Pd = np.empty(n)
    idx = [cs.IV, cs.IP, cs.IR, cs.IPHI, cs.IPSI]
    v_c = np.zeros(3)
    for k in range(n):
        if roll_on is not None:
            controller.set_roll_enabled(roll_on(t[k]))
        xs = x[idx]
        Pd[k] = psi_fn(t[k])
        cmd = controller.update(xs, Pd[k], dt)
        ua = servo.step(np.array([cmd[0], u0[1]]), dt)
        tau = np.asarray(disturbance(t[k], craft.eta(x), craft.nu(x)), dtype=float).copy()
        a = [ua[0]]
        if fin_servo is not None:
            alpha = fin_servo.step(cmd[1:2], dt)[0]
            tau[3] += fins.moment(alpha, math.hypot(x[cs.IU], x[cs.IV]))
            a.append(alpha)
        X[k], U[k] = xs, a
        x = rk4(craft, x, ua, v_c, tau, dt)
    return RollRecord(t, X, U, Pd)
