"""First-order Gauss-Markov process, the building block of slowly varying disturbances."""

from __future__ import annotations

import math

import numpy as np


class GaussMarkov:
    """x_dot = -x / T + w, discretized exactly, with stationary standard deviation ``sigma``.

    x[k+1] = a x[k] + sigma sqrt(1 - a^2) n[k],  a = exp(-dt / T),  n ~ N(0, 1)
    (Fossen Section 8.3 for slowly varying currents; exact discretization as in Gelb 1974).
    """

    def __init__(self, sigma: float, time_constant: float, x0: float = 0.0):
        if sigma < 0 or not time_constant > 0:
            raise ValueError('GaussMarkov needs sigma >= 0 and time_constant > 0')
        self.sigma = sigma
        self.time_constant = time_constant
        self.x = x0
        self._key: tuple | None = None     # (dt, sigma, T) of the cached a and gain

    def step(self, dt: float, rng: np.random.Generator) -> float:
        """Advance by ``dt`` and return the new value."""
        return self.advance(dt, rng.standard_normal())

    def advance(self, dt: float, n: float) -> float:
        """:meth:`step` with its draw ``n`` ~ N(0, 1) given (drawn with others in one call)."""
        key = (dt, self.sigma, self.time_constant)
        if key != self._key:
            a = math.exp(-dt / self.time_constant)
            self._key, self._a, self._k = key, a, self.sigma * math.sqrt(1.0 - a * a)
        self.x = self._a * self.x + self._k * n
        return self.x
