"""Low-frequency vessel model in surge, sway and yaw (Fossen Ch. 7 and (13.151)-(13.152)).

    eta_dot = R(psi) nu
    M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + tau_wind,   nu_r = nu - nu_c

with M = M_RB + M_A, C = C_RB + C_A and D(nu_r) = D_lin + cross-flow and surge drag. An
irrotational current that is constant in NED gives nu_c_dot = [r v_c, -r u_c, 0]. The
matrices are ordered (surge, sway, yaw) so that a 4-DOF or 6-DOF model can implement the same
:class:`VesselModel` interface (``dof``, ``M``, ``D``, ``derivatives``, ``step``).

Pure numpy.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

from marine_gnc.core.config import Section, load_yaml, resolve
from marine_gnc.core.kinematics import Rz, Smtrx
from marine_gnc.models.thrusters import ThrusterLayout


def m2c(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Coriolis-centripetal matrix of a 3-DOF (surge, sway, yaw) mass matrix.

    Uses the symmetric part of M, so C(nu) = -C(nu)^T for every nu (Fossen (6.43) reduced to
    3 DOF, as MSS ``m2c``).
    """
    M = 0.5 * (M + M.T)
    u, v, r = nu
    a = M[1, 1] * v + M[1, 2] * r
    b = M[0, 0] * u
    return np.array([[0.0, 0.0, -a], [0.0, 0.0, b], [a, -b, 0.0]])


def rk4(f, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of x_dot = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass
class WindCoefficients:
    """Projected areas and coefficients of the wind model (Fossen (2021) Section 10.1)."""

    A_F: float
    A_L: float
    c_x: float
    c_y: float
    c_n: float
    rho_air: float


@dataclass
class VesselModel:
    """3-DOF low-frequency model of a surface vessel with its thrusters.

    Attributes
    ----------
    M_RB, M_A, D_lin : numpy.ndarray
        3x3 rigid-body and added mass, linear damping (order surge, sway, yaw).
    layout : ThrusterLayout
        The actuators.
    """

    name: str
    L: float
    B: float
    T: float
    m: float
    rho: float
    g: float
    M_RB: np.ndarray
    M_A: np.ndarray
    D_lin: np.ndarray
    crossflow_cd: float
    surge_cd: float
    layout: ThrusterLayout
    wind: WindCoefficients
    gnss_antenna: np.ndarray
    source: str = ''
    dof: int = 3

    def __post_init__(self):
        self.M = self.M_RB + self.M_A
        self.Minv = np.linalg.inv(self.M)
        n = 20
        self._strip_x = (np.arange(n) + 0.5) * self.L / n - self.L / 2
        self._strip_dx = self.L / n
        # The right-hand side below runs in Python floats: on 3-vectors every numpy call
        # costs more than its arithmetic (4x faster per RK4 step, bench/bench_plant.py).
        # C(nu_r) = C_RB + C_A of m2c's symmetrized matrices: only M11, M22, M23 enter.
        Ms = 0.5 * (self.M_RB + self.M_RB.T) + 0.5 * (self.M_A + self.M_A.T)
        self._c_m = (float(Ms[0, 0]), float(Ms[1, 1]), float(Ms[1, 2]))
        self._minv = tuple(float(a) for a in self.Minv.ravel())
        self._d_lin = tuple(float(a) for a in self.D_lin.ravel())
        S = self.L * (self.B + 2.0 * self.T)
        self._k_surge = 0.5 * self.rho * S * self.surge_cd
        self._k_cross = 0.5 * self.rho * self.T * self.crossflow_cd * self._strip_dx
        self._xs = tuple(float(a) for a in self._strip_x)
        # Power sums of the strip positions below / from strip k (k = 0..n), for the closed
        # form of the strip sum in _damping.
        xp = [np.concatenate(([0.0], np.cumsum(self._strip_x ** p))).tolist()
              for p in (1, 2, 3)]
        xq = [np.concatenate((np.cumsum((self._strip_x ** p)[::-1])[::-1], [0.0])).tolist()
              for p in (1, 2, 3)]
        self._below = [(float(k), xp[0][k], xp[1][k], xp[2][k]) for k in range(n + 1)]
        self._above = [(float(n - k), xq[0][k], xq[1][k], xq[2][k]) for k in range(n + 1)]

    @property
    def D(self) -> np.ndarray:
        """Linear damping matrix D (the one the linear designs (13.152) use)."""
        return self.D_lin

    def C(self, nu_r: np.ndarray) -> np.ndarray:
        """C(nu_r) = C_RB(nu_r) + C_A(nu_r), skew-symmetric."""
        return m2c(self.M_RB, nu_r) + m2c(self.M_A, nu_r)

    def damping(self, nu_r: np.ndarray) -> np.ndarray:
        """Damping force D(nu_r) nu_r: linear plus surge resistance and cross-flow drag."""
        u, v, r = (float(a) for a in nu_r)
        return np.array(self._damping(u, v, r))

    def _damping(self, u: float, v: float, r: float) -> tuple[float, float, float]:
        # Cross-flow drag by strip theory over 20 strips (Fossen (6.118)), then linear D.
        Y, N = self._crossflow(v, r)
        d = self._d_lin
        return (d[0] * u + d[1] * v + d[2] * r + self._k_surge * abs(u) * u,
                d[3] * u + d[4] * v + d[5] * r + self._k_cross * Y,
                d[6] * u + d[7] * v + d[8] * r + self._k_cross * N)

    def _crossflow(self, v: float, r: float) -> tuple[float, float]:
        """sum_i |w_i| w_i and sum_i x_i |w_i| w_i over the strips, w_i = v + x_i r.

        The same strip sum in closed form: w_i has one sign on each side of x* = -v / r, so
        each side is +-(k v^2 + 2 v r S1 + r^2 S2) (and with S1, S2, S3 for the moment) of the
        power sums S_p of its strips' positions. O(1) instead of a loop over the strips (a
        fifth of the cost; equal to the loop to round-off, ``test_core_models.py``).
        """
        if r == 0.0:
            f = abs(v) * v
            n, s1 = self._above[0][:2]
            return n * f, s1 * f
        k = bisect.bisect_left(self._xs, -v / r)
        vv, vr2, rr = v * v, 2.0 * v * r, r * r
        n0, a1, a2, a3 = self._below[k]
        n1, b1, b2, b3 = self._above[k]
        lo_y = n0 * vv + vr2 * a1 + rr * a2
        lo_n = a1 * vv + vr2 * a2 + rr * a3
        hi_y = n1 * vv + vr2 * b1 + rr * b2
        hi_n = b1 * vv + vr2 * b2 + rr * b3
        if r > 0.0:           # w >= 0 from x* on
            return hi_y - lo_y, hi_n - lo_n
        return lo_y - hi_y, lo_n - hi_n

    def _rhs(self, psi: float, u: float, v: float, r: float, tau: tuple,
             v_c: tuple) -> tuple:
        """eta_dot and nu_dot of x = [N, E, psi, u, v, r] in floats (see derivatives)."""
        c, s = math.cos(psi), math.sin(psi)
        u_c = c * v_c[0] + s * v_c[1]
        v_cb = -s * v_c[0] + c * v_c[1]
        ur, vr = u - u_c, v - v_cb
        m11, m22, m23 = self._c_m
        a = m22 * vr + m23 * r            # C(nu_r) nu_r = [-a r, b r, a ur - b vr]
        b = m11 * ur
        dX, dY, dN = self._damping(ur, vr, r)
        fX = tau[0] + a * r - dX
        fY = tau[1] - b * r - dY
        fN = tau[2] - (a * ur - b * vr) - dN
        mi = self._minv
        return (c * u - s * v, s * u + c * v, r,
                mi[0] * fX + mi[1] * fY + mi[2] * fN + r * v_cb,
                mi[3] * fX + mi[4] * fY + mi[5] * fN - r * u_c,
                mi[6] * fX + mi[7] * fY + mi[8] * fN)

    def derivatives(self, x: np.ndarray, tau: np.ndarray, v_c: np.ndarray) -> np.ndarray:
        """State derivative of x = [N, E, psi, u, v, r].

        eta_dot = R(psi) nu and M nu_r_dot = tau - C(nu_r) nu_r - D(nu_r) nu_r with
        nu_r = nu - nu_c, nu_dot = nu_r_dot + [r v_c, -r u_c, 0] (irrotational current
        constant in NED).

        Parameters
        ----------
        x : numpy.ndarray
            eta (3) and nu (3).
        tau : numpy.ndarray
            Total external force [X, Y, N] in BODY except current (thrust, wind, ...).
        v_c : numpy.ndarray
            Current velocity in NED [V_N, V_E] (m/s, the direction the water moves to).
        """
        x = [float(a) for a in x]
        return np.array(self._rhs(x[2], x[3], x[4], x[5], tuple(float(a) for a in tau),
                                  (float(v_c[0]), float(v_c[1]))))

    def derivatives_reference(self, x: np.ndarray, tau: np.ndarray,
                              v_c: np.ndarray) -> np.ndarray:
        """:meth:`derivatives` in matrix form, the oracle of the float path (issue 23).

        eta_dot = R(psi) nu (2.26); nu_c = R(psi)^T [V_N, V_E, 0]; nu_r = nu - nu_c;
        M nu_r_dot = tau - C(nu_r) nu_r - d(nu_r) (6.99, 3 DOF), d = D nu_r plus the surge
        resistance and the strip sum of the cross-flow drag (6.118) over the model's strips;
        nu_dot = nu_r_dot - S(r) nu_c (an irrotational current constant in NED).
        """
        x = np.asarray(x, dtype=float)
        R = Rz(x[2])
        nu_c = R.T @ np.array([v_c[0], v_c[1], 0.0])
        nu_r = x[3:] - nu_c
        w = nu_r[1] + self._strip_x * nu_r[2]                     # sway of each strip
        cross = self._k_cross * np.array([(np.abs(w) * w).sum(),
                                          (self._strip_x * np.abs(w) * w).sum()])
        d = self.D_lin @ nu_r + np.array([self._k_surge * abs(nu_r[0]) * nu_r[0], *cross])
        nu_r_dot = np.linalg.solve(self.M, np.asarray(tau, float) - self.C(nu_r) @ nu_r - d)
        nu_dot = nu_r_dot - Smtrx([0.0, 0.0, x[5]]) @ nu_c
        return np.concatenate((R @ x[3:], nu_dot))

    def step(self, x: np.ndarray, tau: np.ndarray, v_c: np.ndarray, dt: float) -> np.ndarray:
        """Fixed-step RK4 with tau and current held over the step (classical, as :func:`rk4`,
        here on floats)."""
        return np.array(self.step_floats(np.asarray(x, dtype=float).tolist(),
                                         tuple(np.asarray(tau, dtype=float).tolist()),
                                         (float(v_c[0]), float(v_c[1])), dt))

    def step_floats(self, x: list, tau: tuple, v_c: tuple, dt: float) -> list:
        """:meth:`step` on Python floats: x (6), tau (3) and v_c (2) in, x (6) out."""
        n, e, p, u, v, r = x
        f, h = self._rhs, 0.5 * dt
        k1 = f(p, u, v, r, tau, v_c)
        k2 = f(p + h * k1[2], u + h * k1[3], v + h * k1[4], r + h * k1[5], tau, v_c)
        k3 = f(p + h * k2[2], u + h * k2[3], v + h * k2[4], r + h * k2[5], tau, v_c)
        k4 = f(p + dt * k3[2], u + dt * k3[3], v + dt * k3[4], r + dt * k3[5], tau, v_c)
        d6 = dt / 6.0
        return [x0 + d6 * (a + 2.0 * b + 2.0 * c + d)
                for x0, a, b, c, d in zip((n, e, p, u, v, r), k1, k2, k3, k4)]


def supply_matrices(M_bis: np.ndarray, D_bis: np.ndarray, m: float, L: float,
                    g: float = 9.81) -> tuple[np.ndarray, np.ndarray]:
    """Dimensional M and D from the bis system (13.160)-(13.161).

    M = m T M'' T and D = m sqrt(g/L) T D'' T with T = diag(1, 1, L). (13.161) as printed
    (m T^-2 T M'' T^-1) gives M33 of about 132 kg m^2; the form here, used by the MSS
    toolbox, gives M33 = 0.1278 m L^2 = 4.45e9 kg m^2.
    """
    T = np.diag([1.0, 1.0, L])
    return m * T @ M_bis @ T, m * math.sqrt(g / L) * T @ D_bis @ T


def load_vessel(name: str = 'supply_vessel') -> VesselModel:
    """Read ``config/vessels/<name>.yaml`` (or a path) into a :class:`VesselModel`.

    Raises
    ------
    ConfigError
        Naming the file and the key of any missing or invalid value.
    """
    path: Path = resolve('vessels', name)
    root = Section(load_yaml(path), path)
    dof = int(root.number('dof', 3))
    if dof != 3:
        raise root.error('dof', f'only 3-DOF surface vessels are supported here, got {dof}')
    main = root.sub('main')
    L = main.number('L', positive=True)
    m = main.number('m', positive=True)
    g = main.number('g', 9.81, positive=True)
    model = root.sub('model')
    M, D = supply_matrices(model.array('M_bis', (3, 3)), model.array('D_bis', (3, 3)), m, L, g)
    if np.any(np.linalg.eigvalsh(0.5 * (M + M.T)) <= 0):
        raise model.error('M_bis', 'mass matrix must be positive definite')
    x_g = model.number('x_g', 0.0)
    r_z = model.number('yaw_gyration_radius', 0.25 * L, positive=True)
    M_RB = np.array([[m, 0.0, 0.0], [0.0, m, m * x_g], [0.0, m * x_g, m * r_z ** 2]])
    wind = root.sub('wind')
    ant = root.array('gnss_antenna', (3,), [0.0, 0.0, 0.0])
    layout = ThrusterLayout.from_section(root)
    return VesselModel(
        name=root.string('name', path.stem), L=L, B=main.number('B', positive=True),
        T=main.number('T', positive=True), m=m, rho=main.number('rho', 1025.0, positive=True),
        g=g, M_RB=M_RB, M_A=M - M_RB, D_lin=D,
        crossflow_cd=model.number('crossflow_cd', 0.0, nonneg=True),
        surge_cd=model.number('surge_cd', 0.0, nonneg=True), layout=layout,
        wind=WindCoefficients(
            A_F=wind.number('A_F', positive=True), A_L=wind.number('A_L', positive=True),
            c_x=wind.number('c_x', nonneg=True), c_y=wind.number('c_y', nonneg=True),
            c_n=wind.number('c_n', nonneg=True),
            rho_air=wind.number('rho_air', 1.226, positive=True)),
        gnss_antenna=ant, source=root.string('description', ''))
