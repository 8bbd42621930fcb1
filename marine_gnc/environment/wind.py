"""Wind: slowly varying mean plus gusts, and the wind force on the hull.

Force model of Fossen (2021, Section 10.1.1), the simple form for ships with projected areas
A_F (frontal) and A_L (lateral):

    X = -c_x cos(gamma_rw) q A_F,  Y = c_y sin(gamma_rw) q A_L,  N = c_n sin(2 gamma_rw) q A_L L

with q = rho_a V_rw^2 / 2 and gamma_rw = -atan2(v_rw, u_rw) the angle of attack of the
relative wind (0 = on the bow).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from marine_gnc.environment.markov import GaussMarkov


class Wind:
    """Wind over the sea surface in NED.

    Parameters
    ----------
    speed : float
        Mean wind speed (m/s) at 10 m.
    direction_from : float
        Where the wind comes from (rad, NED).
    mean_std, direction_std : float
        Slow variation of the mean speed (m/s) and direction (rad), time constant ``T_mean``.
    gust_std, T_gust : float
        Gusts: a faster first-order process (m/s, s), a stand-in for a gust spectrum.
    """

    def __init__(self, speed: float = 10.0, direction_from: float = math.radians(60.0),
                 mean_std: float = 1.0, direction_std: float = math.radians(5.0),
                 T_mean: float = 300.0, gust_std: float = 1.5, T_gust: float = 20.0):
        self.speed = speed
        self.direction_from = direction_from
        self._dmean = GaussMarkov(mean_std, T_mean)
        self._ddir = GaussMarkov(direction_std, T_mean)
        self._gust = GaussMarkov(gust_std, T_gust)

    #: standard normal draws a step takes (mean, direction, gust)
    DRAWS = 3

    def step(self, dt: float, rng: np.random.Generator) -> None:
        """Advance the slowly varying mean and the gusts."""
        self.advance(dt, rng.standard_normal(self.DRAWS).tolist())

    def advance(self, dt: float, n: Sequence[float]) -> None:
        """:meth:`step` with its :attr:`DRAWS` standard normal draws given, in ``step``'s
        order (see :meth:`Current.advance <marine_gnc.environment.current.Current.advance>`)."""
        self._dmean.advance(dt, n[0])
        self._ddir.advance(dt, n[1])
        self._gust.advance(dt, n[2])

    @property
    def velocity_ned(self) -> np.ndarray:
        """Air velocity [V_N, V_E] (m/s, the direction the air moves to)."""
        return np.array(self.velocity())

    def velocity(self) -> tuple[float, float]:
        """:attr:`velocity_ned` as two floats."""
        v = max(self.speed + self._dmean.x + self._gust.x, 0.0)
        beta = self.direction_from + self._ddir.x + math.pi
        return v * math.cos(beta), v * math.sin(beta)


def relative_wind_body(v_w_ned: np.ndarray, psi: float, nu: np.ndarray) -> np.ndarray:
    """Velocity of the vessel relative to the air, (u_rw, v_rw) = (u - u_w, v - v_w) in BODY."""
    return np.array(relative_wind_floats(v_w_ned, psi, nu))


def relative_wind_floats(v_w_ned, psi: float, nu) -> tuple[float, float]:
    """:func:`relative_wind_body` as two floats (the same operations as on numpy scalars,
    cheaper); ``nu`` needs only (u, v)."""
    c, s = math.cos(psi), math.sin(psi)
    wn, we = float(v_w_ned[0]), float(v_w_ned[1])
    u_w = c * wn + s * we
    v_w = -s * wn + c * we
    return float(nu[0]) - u_w, float(nu[1]) - v_w


def wind_force(coef, L: float, v_w_ned: np.ndarray, psi: float, nu: np.ndarray) -> np.ndarray:
    """Wind force [X, Y, N] in BODY (Fossen (2021) Section 10.1.1).

    Parameters
    ----------
    coef : WindCoefficients
        A_F, A_L, c_x, c_y, c_n, rho_air of the vessel.
    L : float
        Length (m).
    v_w_ned : numpy.ndarray
        Air velocity in NED (moving to).
    psi : float
        Heading (rad).
    nu : numpy.ndarray
        Body velocity [u, v, r].
    """
    return np.array(wind_force_floats(coef, L, v_w_ned, psi, nu))


def wind_force_floats(coef, L: float, v_w_ned, psi: float, nu) -> tuple[float, float, float]:
    """:func:`wind_force` as three floats."""
    u_rw, v_rw = relative_wind_floats(v_w_ned, psi, nu)
    V2 = u_rw * u_rw + v_rw * v_rw
    if V2 == 0.0:
        return 0.0, 0.0, 0.0
    gamma = -math.atan2(v_rw, u_rw)
    q = 0.5 * coef.rho_air * V2
    return (-coef.c_x * math.cos(gamma) * q * coef.A_F,
            coef.c_y * math.sin(gamma) * q * coef.A_L,
            coef.c_n * math.sin(2.0 * gamma) * q * coef.A_L * L)
