"""Sensor models: GNSS position, gyrocompass heading, IMU rates (pure numpy).

Measurements carry the total motion y = eta + eta_w + noise (the measurement equation of the
DP model, Fossen Section 11.3.6): the plant state is the LF motion, the WF motion is
superposed here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

import numpy as np

from marine_gnc.core.kinematics import Rz, ssa


@dataclass
class Gnss:
    """GNSS antenna position in NED with white noise, a fixed rate and dropouts.

    Attributes
    ----------
    rate : float
        Fixes per second (Hz).
    noise_std : float
        Horizontal noise standard deviation per axis (m).
    antenna : numpy.ndarray
        Lever arm of the antenna in BODY (m); the antenna moves with the total heading.
    dropout_windows : list of (start, end)
        Simulated-time intervals (s) without fixes.
    jump_windows : list of (start, end, dN, dE)
        Fault injection: intervals (s) in which the fixes are offset by (dN, dE) metres (a
        position reference jumping, e.g. a wrong differential correction).
    enabled : bool
        False stops all fixes (a live switch for tests and scenarios).
    """

    rate: float = 2.0
    noise_std: float = 0.3
    antenna: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dropout_windows: list = field(default_factory=list)
    jump_windows: list = field(default_factory=list)
    enabled: bool = True
    _next_t: float = 0.0
    _t0: float | None = None

    def available(self, t: float) -> bool:
        """True when a fix is due at time ``t`` (and advances the schedule).

        The fixes are due at t0 + k / rate (k = 0, 1, ...; t0 the first sample time),
        whatever the sampling: sampled every 0.3 s, a 2 Hz receiver delivers 2 fixes per
        second (one per grid time passed), not one per 0.5 s after each sample.
        """
        if self._t0 is None or t < self._t0:
            self._t0 = t
        if t + 1e-9 < self._next_t:
            return False
        k = math.floor((t - self._t0) * self.rate + 1e-9) + 1.0
        self._next_t = self._t0 + k / self.rate
        if not self.enabled:
            return False
        return not any(a <= t < b for a, b in self.dropout_windows)

    def measure(self, eta_total: np.ndarray, rng: np.random.Generator,
                t: float | None = None) -> np.ndarray:
        """Antenna position [N, E] of the total pose eta + eta_w, with noise (and the jump
        of a ``jump_windows`` entry active at time ``t``)."""
        p = eta_total[:2] + (Rz(eta_total[2]) @ np.array([*self.antenna[:2], 0.0]))[:2]
        p = p + self.noise_std * rng.standard_normal(2)
        if t is not None:
            for a, b, dn, de in self.jump_windows:
                if a <= t < b:
                    p = p + np.array([dn, de])
        return p


@dataclass
class Gyrocompass:
    """Heading with white noise (rad).

    ``frozen_windows`` (list of (start, end), s) inject a fault: inside a window the output
    repeats the last value before it (a hung gyrocompass).
    """

    noise_std: float = math.radians(0.1)
    frozen_windows: list = field(default_factory=list)
    _last: float | None = None

    def measure(self, psi_total: float, rng: np.random.Generator,
                t: float | None = None) -> float:
        """Measured heading in [-pi, pi)."""
        return self.reading(psi_total, rng.standard_normal(), t)

    def reading(self, psi_total: float, n: float, t: float | None = None) -> float:
        """:meth:`measure` with its draw ``n`` ~ N(0, 1) given (drawn with the rate gyro's
        in one call: the same numbers in the same order)."""
        value = ssa(psi_total + self.noise_std * n)
        if (t is not None and self._last is not None
                and any(a <= t < b for a, b in self.frozen_windows)):
            return self._last
        self._last = value
        return value


@dataclass
class RateGyro:
    """Body angular rates (p, q, r) with white noise (rad/s)."""

    noise_std: float = 0.0005

    #: standard normal draws a measurement takes (p, q, r)
    DRAWS = 3

    def measure(self, rates: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Measured rates."""
        p, q, r = np.asarray(rates, dtype=float).tolist()
        return self.reading(p, q, r, rng.standard_normal(self.DRAWS).tolist())

    def reading(self, p: float, q: float, r: float, n: Sequence[float]) -> np.ndarray:
        """:meth:`measure` of the rates (p, q, r) with its :attr:`DRAWS` draws given; in
        floats, the operations of the array form (rates + noise_std n), the same bits."""
        s = self.noise_std
        return np.array([p + s * n[0], q + s * n[1], r + s * n[2]])
