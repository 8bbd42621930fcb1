"""Sensor signal-quality checks an observer runs before it uses a measurement (pure numpy).

A DP system rejects, besides outliers (the chi-square gate of the Kalman filter), sensors that
stop updating: a gyrocompass or position reference whose output *freezes* (a hung serial
line, a repeater that re-sends its last sentence) still passes every range and innovation
check while the vessel turns. A live sensor always shows noise and wave motion, so a value
that stays bit-for-bit (within ``tol``) the same for ``after`` seconds is declared frozen.
"""

from __future__ import annotations

import math


class FrozenSignal:
    """Declares a scalar signal frozen when it has not changed for ``after`` seconds.

    Parameters
    ----------
    after : float
        Time (s) without change after which the signal is frozen; 0 disables the check.
    tol : float
        Largest change still counted as "no change" (signal units). For an angle the change
        is wrapped to [-pi, pi).
    angle : bool
        Compare as an angle.
    """

    def __init__(self, after: float = 2.0, tol: float = 1e-9, angle: bool = False):
        if not (after >= 0.0 and math.isfinite(after)):
            raise ValueError(f'after: must be a finite number >= 0, got {after!r}')
        if not (tol >= 0.0 and math.isfinite(tol)):
            raise ValueError(f'tol: must be a finite number >= 0, got {tol!r}')
        self.after = float(after)
        self.tol = float(tol)
        self.angle = angle
        self.value: float | None = None
        self.since: float | None = None
        self.frozen = False
        self.episodes = 0

    def _changed(self, value: float) -> bool:
        d = value - self.value
        if self.angle:
            d = (d + math.pi) % (2.0 * math.pi) - math.pi
        return abs(d) > self.tol

    def check(self, t: float, value: float) -> bool:
        """Feed a sample at time ``t``; return True while the signal is frozen."""
        if self.after == 0.0:
            return False
        if self.value is None or self._changed(value):
            if self.frozen:
                self.frozen = False
            self.value, self.since = float(value), float(t)
            return False
        if not self.frozen and t - self.since >= self.after:
            self.frozen = True
            self.episodes += 1
        return self.frozen

    def reset(self) -> None:
        """Forget the history (a new sensor, a restart)."""
        self.value = self.since = None
        self.frozen = False
