"""The autopilot's surge-speed controllers: :class:`SpeedPI` (shaft-speed feedforward plus
PI, what the autopilot loop runs) and :class:`SpeedFeedbackLinearization` (13.197)-(13.203).

Here rather than in a module of their own because they share the heading laws' checks
(:func:`marine_gnc.core.validation.number`) and run beside them in the autopilot.
"""

from __future__ import annotations

import math

from marine_gnc.core.validation import number


class SpeedPI:
    """Surge-speed controller on the shaft speed: n = n_ff(u_d) + PI on the speed error.

    n_ff = n_per_speed u_d is the steady-state map of a propeller-driven hull (thrust and
    resistance both quadratic, so the steady speed is proportional to the shaft speed).
    Anti-windup: the integrator is frozen while the command saturates; the command is
    limited to [n_min, n_max] and to ``n_rate_max``.
    """

    def __init__(self, n_per_speed: float, kp: float, ki: float, n_min: float, n_max: float,
                 n_rate_max: float = math.inf):
        self.n_per_speed = number('n_per_speed', n_per_speed)
        self.kp = number('kp', kp, 0.0)
        self.ki = number('ki', ki, 0.0)
        self.n_min = number('n_min', n_min)
        self.n_max = number('n_max', n_max)
        if not self.n_min < self.n_max:
            raise ValueError('n_min must be below n_max')
        self.n_rate_max = number('n_rate_max', n_rate_max, 0.0, True, True)
        self.integ = 0.0
        self.n = None

    def reset(self, n: float | None = None) -> None:
        self.integ = 0.0
        self.n = n

    def update(self, u: float, u_d: float, dt: float) -> float:
        """Shaft speed command (rad/s) for speed ``u`` and desired speed ``u_d`` (m/s)."""
        if not (math.isfinite(u) and math.isfinite(u_d) and math.isfinite(dt) and dt > 0):
            raise ValueError('non-finite speed input or bad dt')
        e = u_d - u
        raw = self.n_per_speed * u_d + self.kp * e + self.ki * self.integ
        cmd = min(max(raw, self.n_min), self.n_max)
        if self.n is not None:
            step = self.n_rate_max * dt
            cmd = min(max(cmd, self.n - step), self.n + step)
        if not (abs(cmd - raw) > 1e-12 and e * (raw - cmd) > 0):
            self.integ += dt * e
        self.n = cmd
        return cmd


class SpeedFeedbackLinearization:
    """Feedback-linearizing speed controller (13.197)-(13.203).

    tau = m [u_d_dot - Kp (u - u_d) - Ki int (u - u_d)] + d1 u + d2 |u| u, Kp = 2 lambda,
    Ki = lambda^2 (13.201)-(13.202), with the reference model (13.203) for u_d; the thrust
    tau is turned into a shaft speed by tau = k_thrust |n| n.
    """

    def __init__(self, m: float, d1: float, d2: float, lam: float, k_thrust: float,
                 n_max: float, omega: float = 0.05, xi: float = 1.0):
        self.m = number('m', m, 0.0, lo_open=True)
        self.d1 = number('d1', d1, 0.0)
        self.d2 = number('d2', d2, 0.0)
        lam = number('lambda', lam, 0.0, lo_open=True)
        self.Kp, self.Ki = 2.0 * lam, lam * lam
        self.k_thrust = number('k_thrust', k_thrust, 0.0, lo_open=True)
        self.n_max = number('n_max', n_max, 0.0, lo_open=True)
        self.omega = number('omega', omega, 0.0, lo_open=True)
        self.xi = number('xi', xi, 0.0, lo_open=True)
        self.u_d = None
        self.u_d_dot = 0.0
        self.integ = 0.0

    def reset(self, u: float) -> None:
        self.u_d, self.u_d_dot, self.integ = float(u), 0.0, 0.0

    def update(self, u: float, r_b: float, dt: float) -> float:
        """Shaft speed command for speed ``u`` and setpoint ``r_b`` (m/s)."""
        if self.u_d is None:
            self.reset(u)
        # (13.203), explicit Euler is enough at the control rate (omega dt << 1)
        u_d_ddot = self.omega ** 2 * (r_b - self.u_d) - 2 * self.xi * self.omega * self.u_d_dot
        self.u_d += dt * self.u_d_dot
        self.u_d_dot += dt * u_d_ddot
        e = u - self.u_d
        tau = (self.m * (self.u_d_dot - self.Kp * e - self.Ki * self.integ)
               + self.d1 * u + self.d2 * abs(u) * u)
        n = math.copysign(math.sqrt(abs(tau) / self.k_thrust), tau)
        n_sat = min(max(n, -self.n_max), self.n_max)
        if n == n_sat or e * (n - n_sat) > 0:
            self.integ += dt * e
        return n_sat
