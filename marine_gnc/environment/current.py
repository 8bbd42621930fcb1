"""Ocean current: constant plus slowly varying speed and direction (Gauss-Markov)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from marine_gnc.environment.markov import GaussMarkov


class Current:
    """Irrotational current in NED.

    Parameters
    ----------
    speed : float
        Mean speed V_c (m/s).
    direction_from : float
        Where the current comes from (rad, NED, 0 = from North). Fossen's beta_c (direction
        of travel) is direction_from + pi.
    speed_std, direction_std : float
        Stationary standard deviations of the slow variations (m/s, rad).
    time_constant : float
        Correlation time of the variations (s).
    """

    def __init__(self, speed: float = 0.5, direction_from: float = math.radians(45.0),
                 speed_std: float = 0.02, direction_std: float = math.radians(3.0),
                 time_constant: float = 600.0):
        self.speed = speed
        self.direction_from = direction_from
        self._dv = GaussMarkov(speed_std, time_constant)
        self._dbeta = GaussMarkov(direction_std, time_constant)

    #: standard normal draws a step takes (speed, direction)
    DRAWS = 2

    def step(self, dt: float, rng: np.random.Generator) -> None:
        """Advance the slow variations."""
        self.advance(dt, rng.standard_normal(self.DRAWS).tolist())

    def advance(self, dt: float, n: Sequence[float]) -> None:
        """:meth:`step` with its :attr:`DRAWS` standard normal draws given, in the order
        ``step`` takes them from the generator (one call for many draws is the same stream
        of numbers as one call each)."""
        self._dv.advance(dt, n[0])
        self._dbeta.advance(dt, n[1])

    @property
    def velocity_ned(self) -> np.ndarray:
        """Water velocity [V_N, V_E] (m/s, the direction the water moves to)."""
        return np.array(self.velocity())

    def velocity(self) -> tuple[float, float]:
        """:attr:`velocity_ned` as two floats."""
        v = max(self.speed + self._dv.x, 0.0)
        beta_c = self.direction_from + self._dbeta.x + math.pi
        return v * math.cos(beta_c), v * math.sin(beta_c)
