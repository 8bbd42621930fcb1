"""LOS backstepping path-following controller for underactuated craft (Theorem 13.2).

Model (13.538)-(13.539): M nu_dot + N(nu) nu = [tau_1, Y_delta delta, tau_3]. With
z_1 = psi - psi_d, z_2 = [u - u_d, v - alpha_2, r - alpha_3]^T and rho = Y_delta / N_delta:

    alpha_3     = -c z_1 + r_d                                                   (13.561)
    alpha_3_dot = -c (r - r_d) + r_d_dot                                         (13.562)
    tau_1 = m11 u_d_dot + n11 u - k1 (u - u_d)                                   (13.555)
    tau_3 = m32 alpha_2_dot + m33 alpha_3_dot + n32 v + n33 r - k3 (r - alpha_3) - z_1
                                                                                 (13.556)
    (m22 - rho m32) alpha_2_dot = -(n22 - rho n32) alpha_2 + gamma               (13.559)
    gamma = -(m23 - rho m33)(c^2 z_1 - c z_23 + r_d_dot) - (n22 - rho n32) z_22
            - (n23 - rho n33)(-c z_1 + r_d + z_23) + k2 z_22 - rho (k3 z_23 + z_1)  (13.560)

allocated to thrust and rudder by T = tau_1 / (1 - t) (13.543), delta = tau_3 / N_delta
(13.544). alpha_2 is the controller's dynamic state; alpha_2 - v -> 0 (13.563).

Defaults are the CS2 experiment of Section 13.3.12: the controller model M, N(nu) printed
there, c = 0.75, k1 = 25, k2 = 10, k3 = 2.5; Y_delta, N_delta and t of
``config/vessels/cybership2.yaml`` (the book does not print them).

Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from marine_gnc.core.kinematics import ssa
from marine_gnc.core.validation import positive_finite

#: Controller model of the CS2 experiment, Section 13.3.12
M_CS2 = np.array([[25.8, 0.0, 0.0], [0.0, 33.8, 1.0115], [0.0, 1.0115, 2.76]])
N_CS2 = np.array([[2.0, 0.0, 0.0], [0.0, 7.0, 0.1], [0.0, 0.1, 0.5]])
#: rudder and propulsion coefficients of config/vessels/cybership2.yaml (linearized lift)
Y_DELTA_CS2 = -1.1579508
N_DELTA_CS2 = 0.6357149892
T_DEDUCTION_CS2 = 0.05


@dataclass
class PathFollowingOutput:
    """One control step: actuator commands, generalized forces and the error signals."""

    thrust: float      # T (N), (13.543), saturated
    rudder: float      # delta (rad), (13.544), saturated
    tau1: float        # surge force (N)
    tau3: float        # yaw moment (N m)
    z1: float          # psi - psi_d (rad)
    z2: np.ndarray     # [u - u_d, v - alpha_2, r - alpha_3]
    alpha2: float      # dynamic stabilizing function (m/s), value used in this step
    saturated: bool


class LosBackstepping:
    """Theorem 13.2 as an autopilot law ``los_backstepping``.

    Parameters
    ----------
    M, N : (3, 3) array_like
        Controller model (13.539); N constant (the N(nu) printed for CS2).
    Y_delta, N_delta : float
        Rudder force and moment coefficients (N/rad, N m/rad), N_delta != 0.
    thrust_deduction : float
        t in [0, 1).
    c, k1, k2, k3 : float
        Gains, > 0 (k2 enters only gamma, (13.560)).
    thrust_limits, rudder_limit : optional saturation of the commands (N, N) and (rad).

    Raises
    ------
    ValueError
        Bad shapes, non-finite or non-positive gains, or a model that violates the stability
        conditions m22 > rho m32 and n22 > rho n32 of (13.559).
    """

    name = 'los_backstepping'

    def __init__(self, M=M_CS2, N=N_CS2, Y_delta: float = Y_DELTA_CS2,
                 N_delta: float = N_DELTA_CS2, thrust_deduction: float = T_DEDUCTION_CS2,
                 c: float = 0.75, k1: float = 25.0, k2: float = 10.0, k3: float = 2.5,
                 thrust_limits: tuple[float, float] = (-math.inf, math.inf),
                 rudder_limit: float = math.inf):
        M = np.asarray(M, dtype=float)
        N = np.asarray(N, dtype=float)
        if M.shape != (3, 3) or N.shape != (3, 3) or not np.all(np.isfinite(M)) \
                or not np.all(np.isfinite(N)):
            raise ValueError('M and N must be finite 3x3 matrices')
        for k, v in (('c', c), ('k1', k1), ('k2', k2), ('k3', k3)):
            positive_finite(k, v)
        if not (math.isfinite(N_delta) and N_delta != 0.0 and math.isfinite(Y_delta)):
            raise ValueError('N_delta must be finite and non-zero, Y_delta finite')
        if not 0.0 <= thrust_deduction < 1.0:
            raise ValueError(f'thrust_deduction must be in [0, 1), got {thrust_deduction}')
        if not rudder_limit > 0.0 or not thrust_limits[0] < thrust_limits[1]:
            raise ValueError('rudder_limit must be > 0 and thrust_limits (lo < hi)')
        self.M, self.N = M, N
        self.Y_delta, self.N_delta = float(Y_delta), float(N_delta)
        self.t = float(thrust_deduction)
        self.c, self.k1, self.k2, self.k3 = float(c), float(k1), float(k2), float(k3)
        self.thrust_limits = (float(thrust_limits[0]), float(thrust_limits[1]))
        self.rudder_limit = float(rudder_limit)
        rho = self.Y_delta / self.N_delta
        self.rho = rho
        self.m_bar = M[1, 1] - rho * M[2, 1]                                    # (13.566)
        self.n_bar = N[1, 1] - rho * N[2, 1]
        if not (self.m_bar > 0.0 and self.n_bar > 0.0):
            raise ValueError(f'(13.559) unstable: m22 - rho m32 = {self.m_bar:.4g}, '
                             f'n22 - rho n32 = {self.n_bar:.4g} must be > 0')
        self.alpha2: float | None = None
        # the surface the autopilot node uses for every law (HeadingLaw-like)
        self.delta = 0.0           # last rudder command (rad)
        self.thrust = 0.0          # last thrust command (N)
        self.saturated = False

    def describe(self) -> dict[str, float]:
        """Gains and the sway-constraint coefficients, for logs and /diagnostics."""
        return {'c': self.c, 'k1': self.k1, 'k2': self.k2, 'k3': self.k3,
                'm_bar': self.m_bar, 'n_bar': self.n_bar, 'rho': self.rho}

    def bumpless(self, delta_now: float = 0.0) -> None:
        """Take over from another law: alpha_2 restarts at the next measured sway speed.

        Theorem 13.2 has no integral state to absorb a command difference; the z dynamics
        (13.564) are exponentially stable, so the transient decays with them.
        """
        self.reset()
        self.delta = float(delta_now)

    @classmethod
    def for_craft(cls, craft, **kwargs) -> 'LosBackstepping':
        """Rudder/thrust coefficients and limits from a craft with ``Y_delta``, ``N_delta``,
        ``t_ded`` and ``thrust`` / ``rudder`` actuators (e.g. :class:`CyberShip2`).

        Raises ValueError for a craft without them (a shaft-speed craft such as the container
        ship has no thrust input for (13.543)).
        """
        try:
            kw = dict(Y_delta=craft.Y_delta, N_delta=craft.N_delta,
                      thrust_deduction=craft.t_ded)
            th = craft.actuators[craft.actuator_index('thrust')]
            rd = craft.actuators[craft.actuator_index('rudder')]
        except (AttributeError, KeyError) as exc:
            raise ValueError(f'los_backstepping needs a craft with thrust and rudder inputs '
                             f'and Y_delta, N_delta, t_ded (13.539); {craft.name} has no '
                             f'{exc}') from None
        kw.update(thrust_limits=(th.min, th.max), rudder_limit=rd.max)
        kw.update(kwargs)
        return cls(**kw)

    def reset(self, delta: float = 0.0, v: float | None = None) -> None:
        """Restart the alpha_2 state (at sway velocity ``v``, or at the next update)."""
        self.alpha2 = None if v is None else float(v)
        self.delta = float(delta)

    def gamma(self, z1: float, z2: np.ndarray, r_d: float, r_d_dot: float) -> float:
        """gamma(z_1, z_2, r_d, r_d_dot) of (13.560)."""
        M, N, rho, c = self.M, self.N, self.rho, self.c
        return (-(M[1, 2] - rho * M[2, 2]) * (c * c * z1 - c * z2[2] + r_d_dot)
                - (N[1, 1] - rho * N[2, 1]) * z2[1]
                - (N[1, 2] - rho * N[2, 2]) * (-c * z1 + r_d + z2[2])
                + self.k2 * z2[1] - rho * (self.k3 * z2[2] + z1))

    def update(self, nu, psi: float, psi_d: float, r_d: float, r_d_dot: float,
               u_d: float, u_d_dot: float, dt: float) -> PathFollowingOutput:
        """One control step; integrates alpha_2 over ``dt`` (s) after computing the command.

        Parameters
        ----------
        nu : array_like (3,) or (6,)
            [u, v, r] (a 6-DOF nu is reduced to (u, v, r)).
        psi, psi_d : float
            Heading and desired heading (rad).
        r_d, r_d_dot : float
            Desired yaw rate and acceleration from the reference model (Remark 13.1).
        u_d, u_d_dot : float
            Speed assignment and its derivative.
        dt : float
            Step (s), >= 0.
        """
        nu = np.asarray(nu, dtype=float).reshape(-1)
        if nu.shape == (6,):
            nu = nu[[0, 1, 5]]
        vals = (psi, psi_d, r_d, r_d_dot, u_d, u_d_dot, dt)
        if nu.shape != (3,) or not np.all(np.isfinite(nu)) or \
                not all(math.isfinite(x) for x in vals) or dt < 0.0:
            raise ValueError('nu must be 3 finite numbers; references finite; dt >= 0')
        u, v, r = nu
        M, N, c = self.M, self.N, self.c
        if self.alpha2 is None:
            self.alpha2 = float(v)
        a2 = self.alpha2
        z1 = float(ssa(psi - psi_d))                                            # (13.545)
        alpha3 = -c * z1 + r_d                                                  # (13.561)
        z2 = np.array([u - u_d, v - a2, r - alpha3])                           # (13.546)
        alpha3_dot = -c * (r - r_d) + r_d_dot                                   # (13.562)
        a2_dot = (-self.n_bar * a2 + self.gamma(z1, z2, r_d, r_d_dot)) / self.m_bar
        tau1 = M[0, 0] * u_d_dot + N[0, 0] * u - self.k1 * (u - u_d)          # (13.555)
        tau3 = (M[2, 1] * a2_dot + M[2, 2] * alpha3_dot + N[2, 1] * v + N[2, 2] * r
                - self.k3 * z2[2] - z1)                                         # (13.556)
        T = tau1 / (1.0 - self.t)                                               # (13.543)
        delta = tau3 / self.N_delta                                             # (13.544)
        T_s = min(max(T, self.thrust_limits[0]), self.thrust_limits[1])
        d_s = min(max(delta, -self.rudder_limit), self.rudder_limit)
        # alpha_2 (13.559): exact step of the linear part with gamma held over dt
        if dt > 0.0:
            g = self.gamma(z1, z2, r_d, r_d_dot)
            e = math.exp(-self.n_bar / self.m_bar * dt)
            self.alpha2 = g / self.n_bar + (a2 - g / self.n_bar) * e
        self.delta, self.thrust = d_s, T_s
        self.saturated = T_s != T or d_s != delta
        return PathFollowingOutput(thrust=T_s, rudder=d_s, tau1=tau1, tau3=tau3, z1=z1,
                                   z2=z2, alpha2=a2, saturated=self.saturated)
