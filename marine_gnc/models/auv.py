"""NPS AUV II: a 6-DOF underwater vehicle with stern planes, rudder and propeller.

The model of Healey and Lienard (1993), "Multivariable sliding mode control for autonomous
diving and steering of unmanned underwater vehicles", IEEE J. Oceanic Eng. 18(3), with the
numbers of the MSS toolbox (``npsauv.m``); data and sources in ``config/vessels/auv.yaml``.
Its longitudinal part is the model (13.613) of the pitch and depth autopilot, §13.4.4.

Equations of motion, with the rigid-body Coriolis terms folded into the force as in the
source::

    M nu_r_dot = tau_hydro(nu_r) + tau_rigid(nu_r) + g(eta) + tau_ctrl(nu_r, delta, n)
                 + tau_crossflow(nu_r) + tau_ext
    eta_dot    = J(eta) nu

with M = M_RB + M_A built from the derivatives (the source hard-codes the numerical inverse)
and nu_r = nu - [R^T v_c; 0] for a current v_c constant in NED (so nu_dot = nu_r_dot -
S(omega) R^T v_c).

Departures from ``npsauv.m`` (say them wherever results are compared):

- Cross-flow drag: strip theory with the source's unit breadth and Cd (Cdy, Cdz), written so
  that it opposes the local cross-flow (the source's heave term has the sign of a thrust and its
  pitch integrand mixes ``w + x q``); trapezoidal rule over ``strips`` points.
- Propeller: X_prop = rho/2 L^2 Cd0 (k_n^2 |n| n - |u| u), equal to the source's
  rho/2 L^2 u^2 Cd0 (|eta| eta - 1), eta = k_n n / u, for u > 0 but finite at u = 0; the
  interaction factor epsilon uses max(u, u_min).
- Bow planes held at zero; shaft speed in rad/s (the source takes rpm).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from marine_gnc.core.config import ConfigError, Section
from marine_gnc.core.kinematics import Rzyx, Smtrx, ssa
from marine_gnc.models.craft import ActuatorSpec, Craft

#: Derivatives the model reads from ``hydrodynamics`` (all required).
DERIVATIVES = (
    'Xpp Xqq Xrr Xpr Xudot Xwq Xvp Xvr Xqds Xrdr Xvv Xww Xvdr Xwds Xdsds Xdrdr Xqdsn Xwdsn '
    'Xdsdsn Ypdot Yrdot Ypq Yqr Yvdot Yp Yr Yvq Ywp Ywr Yv Yvw Ydr Zqdot Zpp Zpr Zrr Zwdot Zq '
    'Zvp Zvr Zw Zvv Zds Zqn Zwn Zdsn Kpdot Krdot Kpq Kqr Kvdot Kp Kr Kvq Kwp Kwr Kv Kvw Kpn '
    'Mqdot Mpp Mpr Mrr Mwdot Muq Mvp Mvr Muw Mvv Mds Mqn Mwn Mdsn Npdot Nrdot Npq Nqr Nvdot Np '
    'Nr Nvq Nwp Nwr Nv Nvw Ndr').split()

#: Actuator names this model drives, in the order of ``u``.
ACTUATORS = ('stern_plane', 'rudder', 'propeller')


def _T_Theta(phi: float, theta: float) -> np.ndarray:
    """Euler-angle rate transformation T(Theta) of J(eta) (Fossen (2.41))."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    return np.array([[1.0, sphi * tth, cphi * tth],
                     [0.0, cphi, -sphi],
                     [0.0, sphi / cth, cphi / cth]])


class NpsAuv(Craft):
    """NPS AUV II, state x = [u, v, w, p, q, r, N, E, D, phi, theta, psi] (12,).

    Actuators ``u`` = [stern_plane (rad), rudder (rad), propeller shaft speed (rad/s)].
    Signs of the source: Zds, Mds < 0, so a positive stern-plane angle lifts the stern and
    pitches the bow down (theta < 0): the vehicle dives. Ndr < 0: a positive rudder angle
    turns to port (r < 0).
    """

    name = 'auv'

    def __init__(self, main: dict, hydro: dict, crossflow: dict, propeller: dict,
                 actuators: tuple[ActuatorSpec, ...], nominal_shaft_speed: float):
        self.L = L = float(main['L'])
        self.rho = rho = float(main['rho'])
        self.g = float(main['g'])
        self.m = float(main['mass'])
        self.W = float(main['W'])
        self.B = float(main['B'])
        self.r_g = np.asarray(main['r_g'], dtype=float)
        self.r_b = np.asarray(main['r_b'], dtype=float)
        self._rg, self._rb = tuple(self.r_g.tolist()), tuple(self.r_b.tolist())
        self.Ix, self.Iy, self.Iz = float(main['Ix']), float(main['Iy']), float(main['Iz'])
        self.Ixy, self.Iyz, self.Ixz = float(main['Ixy']), float(main['Iyz']), float(main['Ixz'])
        self.h = {k: float(hydro[k]) for k in DERIVATIVES}
        self.cdy = float(crossflow['Cdy'])
        self.cdz = float(crossflow['Cdz'])
        self.breadth = float(crossflow['breadth'])
        self.strip_x = np.linspace(-L / 2, L / 2, int(crossflow['strips']))
        self._trap = np.full(self.strip_x.size, self.strip_x[1] - self.strip_x[0])
        self._trap[[0, -1]] *= 0.5
        self.Cd0 = float(propeller['Cd0'])
        self.k_n = float(propeller['k_n'])
        self.Ct_coeff = float(propeller['Ct_coeff'])
        self.u_min = float(propeller['u_min'])
        self.actuators = tuple(actuators)
        self.nominal_shaft_speed = float(nominal_shaft_speed)
        # rho/2 L^k, the scaling of the nondimensional derivatives [HL93]
        self.r2, self.r3, self.r4, self.r5 = (rho / 2 * L ** k for k in (2, 3, 4, 5))
        self.M_RB = self._rigid_body_mass()
        self.M_A = self._added_mass()
        self.M = self.M_RB + self.M_A
        self.Minv = np.linalg.inv(self.M)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, path: Path, data: dict) -> 'NpsAuv':
        """Build from ``config/vessels/auv.yaml`` (ConfigError naming file and key)."""
        s = Section(data, path)
        ms = s.sub('main')
        positive = ('L', 'rho', 'g', 'mass', 'W', 'B', 'Ix', 'Iy', 'Iz')
        main = {k: ms.number(k, positive=True) for k in positive}
        main.update({k: ms.number(k) for k in ('Ixy', 'Iyz', 'Ixz')})
        main['r_g'] = ms.array('r_g', (3,))
        main['r_b'] = ms.array('r_b', (3,))
        hs = s.sub('hydrodynamics')
        hydro = {k: hs.number(k) for k in DERIVATIVES}
        cs = s.sub('crossflow')
        cross = {'Cdy': cs.number('Cdy', nonneg=True), 'Cdz': cs.number('Cdz', nonneg=True),
                 'breadth': cs.number('breadth', positive=True),
                 'strips': cs.number('strips', lo=3)}
        ps = s.sub('propeller')
        prop = {'Cd0': ps.number('Cd0', positive=True), 'k_n': ps.number('k_n', positive=True),
                'Ct_coeff': ps.number('Ct_coeff', positive=True),
                'u_min': ps.number('u_min', positive=True)}
        specs = []
        for a in s.items('actuators'):
            try:
                specs.append(ActuatorSpec(
                    name=a.string('name'), field=a.string('field'), min=a.number('min'),
                    max=a.number('max'), rate_max=a.number('rate_max', float('inf')),
                    time_constant=a.number('time_constant', 0.0)))
            except ValueError as exc:
                if isinstance(exc, ConfigError):
                    raise
                raise a.error('name', str(exc)) from None
        names = tuple(sp.name for sp in specs)
        if names != ACTUATORS:
            raise s.error('actuators', f'expected {list(ACTUATORS)} in this order, got '
                          f'{list(names)}')
        n0 = s.sub('nominal').number('shaft_speed', positive=True)
        return cls(main, hydro, cross, prop, tuple(specs), n0)

    def _rigid_body_mass(self) -> np.ndarray:
        """M_RB about the CO (Fossen (3.44)) with the source's products of inertia."""
        m = self.m
        I_o = np.array([[self.Ix, -self.Ixy, -self.Ixz],
                        [-self.Ixy, self.Iy, -self.Iyz],
                        [-self.Ixz, -self.Iyz, self.Iz]])
        S = Smtrx(self.r_g)
        return np.block([[m * np.eye(3), -m * S], [m * S, I_o]])

    def _added_mass(self) -> np.ndarray:
        """M_A = -[acceleration derivatives] made dimensional with rho/2 L^k [HL93]."""
        h, r3, r4, r5 = self.h, self.r3, self.r4, self.r5
        A = np.zeros((6, 6))
        A[0, 0] = h['Xudot'] * r3
        A[1, 1], A[1, 3], A[1, 5] = h['Yvdot'] * r3, h['Ypdot'] * r4, h['Yrdot'] * r4
        A[2, 2], A[2, 4] = h['Zwdot'] * r3, h['Zqdot'] * r4
        A[3, 1], A[3, 3], A[3, 5] = h['Kvdot'] * r4, h['Kpdot'] * r5, h['Krdot'] * r5
        A[4, 2], A[4, 4] = h['Mwdot'] * r4, h['Mqdot'] * r5
        A[5, 1], A[5, 3], A[5, 5] = h['Nvdot'] * r4, h['Npdot'] * r5, h['Nrdot'] * r5
        return -A

    # ------------------------------------------------------------------ Craft interface
    def initial_state(self, eta: np.ndarray, nu: np.ndarray, n: float | None = None) -> np.ndarray:
        """x = [nu, eta] from 6-DOF ``eta`` = [N, E, D, phi, theta, psi] and ``nu``.

        ``n`` (shaft speed) is accepted for the signature of ``linearize.trim`` and ignored:
        the propeller has no state here (its speed is the servo output).
        """
        eta = np.asarray(eta, dtype=float)
        nu = np.asarray(nu, dtype=float)
        if eta.shape != (6,) or nu.shape != (6,):
            raise ValueError('eta and nu must have shape (6,)')
        if not (np.all(np.isfinite(eta)) and np.all(np.isfinite(nu))):
            raise ValueError('eta and nu must be finite')
        if abs(eta[4]) >= np.pi / 2 - 1e-3:
            raise ValueError('pitch must be inside (-pi/2, pi/2) (Euler singularity)')
        return np.concatenate([nu, eta])

    def eta(self, x: np.ndarray) -> np.ndarray:
        """[N, E, D, phi, theta, psi] with psi wrapped."""
        e = np.array(x[6:12], dtype=float)
        e[5] = ssa(e[5])
        return e

    def nu(self, x: np.ndarray) -> np.ndarray:
        """[u, v, w, p, q, r]."""
        return np.array(x[0:6], dtype=float)

    @property
    def service_speed(self) -> float:
        """Steady speed (m/s) at the nominal shaft speed of the YAML."""
        return self.steady_speed(self.nominal_shaft_speed)

    def trim_shaft_speed(self, U0: float) -> float:
        """Shaft speed (rad/s) of steady straight flight at ``U0``: n = U0 / k_n.

        Straight and level with planes at zero, every surge term but X_prop vanishes, and
        X_prop = 0 at k_n n = u [HL93].
        """
        U0 = float(U0)
        if not (np.isfinite(U0) and U0 > 0.0):
            raise ValueError(f'U0 must be a finite positive speed, got {U0}')
        n = U0 / self.k_n
        n_max = self.actuators[ACTUATORS.index('propeller')].max
        if n > n_max * (1 + 1e-12):
            raise ValueError(f'U0 = {U0} m/s needs n = {n:.1f} rad/s > max {n_max:.1f}')
        return n

    def steady_speed(self, n: float) -> float:
        """Steady straight-flight speed (m/s) at shaft speed ``n`` (rad/s): u = k_n n."""
        n = float(n)
        if not (np.isfinite(n) and n >= 0.0):
            raise ValueError(f'n must be finite and >= 0, got {n}')
        return self.k_n * n

    def derivatives(self, x: np.ndarray, u: np.ndarray, v_c: np.ndarray,
                    tau_ext: np.ndarray) -> np.ndarray:
        """x_dot (12,) for actual actuators ``u`` (3,), NED current ``v_c`` (3,), load (6,)."""
        nu = x[0:6]
        phi, theta, psi = x[9], x[10], x[11]
        R = Rzyx(phi, theta, psi)
        vc_b = R.T @ np.asarray(v_c, dtype=float)
        nu_r = nu.copy()
        nu_r[0:3] -= vc_b
        tau = self.forces(nu_r, phi, theta, u) + np.asarray(tau_ext, dtype=float)
        nu_r_dot = self.Minv @ tau
        out = np.empty(12)
        out[0:6] = nu_r_dot
        # constant NED current seen in the rotating body frame: d/dt(R^T v_c) = -S(w) R^T v_c
        if vc_b.any():
            p, q, r = nu[3:6]
            cx, cy, cz = vc_b
            out[0:3] -= (q * cz - r * cy, r * cx - p * cz, p * cy - q * cx)
        out[6:9] = R @ nu[0:3]
        out[9:12] = _T_Theta(phi, theta) @ nu[3:6]
        return out

    # ------------------------------------------------------------------ forces
    def forces(self, nu_r: np.ndarray, phi: float, theta: float,
               act: np.ndarray) -> np.ndarray:
        """Right-hand side tau (6,) of M nu_r_dot = tau: hydrodynamic, rigid-body Coriolis,
        restoring, control and cross-flow terms [HL93] (source form, see module notes)."""
        h = self.h
        r2, r3, r4, r5 = self.r2, self.r3, self.r4, self.r5
        u, v, w, p, q, r = (float(c) for c in nu_r)
        ds, dr, n = float(act[0]), float(act[1]), float(act[2])
        m, W, B = self.m, self.W, self.B
        xG, yG, zG = self._rg
        xB, yB, zB = self._rb
        mn = m / r3                                   # nondimensional mass of the source
        Ix, Iy, Iz, Ixy, Iyz, Ixz = self.Ix, self.Iy, self.Iz, self.Ixy, self.Iyz, self.Ixz
        c1, s1, c2, s2 = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)

        # propeller [HL93]: thrust minus drag and the interaction factor epsilon(n, u)
        X_prop = r2 * self.Cd0 * (self.k_n ** 2 * abs(n) * n - abs(u) * u)
        ua = max(u, self.u_min)
        eta_p = self.k_n * n / ua
        Ct = self.Ct_coeff * self.L ** 2 * abs(eta_p) * eta_p / 2
        Ct1 = self.Ct_coeff * self.L ** 2 / 2
        eps = -1.0 + (math.sqrt(Ct + 1.0) - 1.0) / (math.sqrt(Ct1 + 1.0) - 1.0)

        tau1 = (r3 * (h['Xrdr'] * u * r * dr + h['Xqds'] * u * q * ds)
                + r2 * (h['Xvdr'] * u * v * dr + h['Xwds'] * u * w * ds
                        + (h['Xdsds'] * ds ** 2 + h['Xdrdr'] * dr ** 2) * u ** 2)
                + r3 * h['Xqdsn'] * u * q * ds * eps
                + r2 * (h['Xwdsn'] * u * w * ds + h['Xdsdsn'] * u ** 2 * ds ** 2) * eps
                + X_prop)
        tau2 = r2 * h['Ydr'] * u ** 2 * dr
        tau3 = (r2 * u ** 2 * h['Zds'] * ds + r3 * h['Zqn'] * u * q * eps
                + r2 * (h['Zwn'] * u * w + h['Zdsn'] * u ** 2 * ds) * eps)
        tau4 = r4 * h['Kpn'] * u * p * eps
        tau5 = (r4 * h['Mqn'] * u * q * eps
                + r3 * (h['Mwn'] * w * u + h['Mdsn'] * u ** 2 * ds) * eps
                + r3 * u ** 2 * h['Mds'] * ds)
        tau6 = r3 * u ** 2 * h['Ndr'] * dr

        Yc, Zc, Mc, Nc = self._crossflow(v, w, q, r)

        L = self.L
        X = (r3 * ((mn + h['Xvr']) * v * r + (h['Xwq'] - mn) * w * q + h['Xvp'] * v * p)
             + r4 * ((mn * xG / L + h['Xqq']) * q ** 2 + (mn * xG / L + h['Xrr']) * r ** 2
                     - mn * yG / L * p * q + (h['Xpr'] - mn * zG / L) * p * r
                     + h['Xpp'] * p ** 2)
             + r2 * (h['Xvv'] * v ** 2 + h['Xww'] * w ** 2) - (W - B) * s2 + tau1)
        Y = (r2 * (h['Yv'] * u * v + h['Yvw'] * v * w)
             + r3 * (h['Yp'] * u * p + h['Yr'] * u * r + h['Yvq'] * v * q + h['Ywp'] * w * p
                     + h['Ywr'] * w * r)
             + r4 * (h['Ypq'] * p * q + h['Yqr'] * q * r) + (W - B) * c2 * s1
             - m * (u * r - w * p + xG * p * q - yG * (p ** 2 + r ** 2) + zG * q * r)
             + tau2 + Yc)
        Z = (r2 * (h['Zw'] * w * u + h['Zvv'] * v ** 2)
             + r3 * (h['Zq'] * u * q + h['Zvp'] * v * p + h['Zvr'] * v * r)
             + r4 * (h['Zpp'] * p ** 2 + h['Zpr'] * p * r + h['Zrr'] * r ** 2)
             + (W - B) * c2 * c1
             - m * (v * p - u * q + xG * p * r + yG * q * r - zG * (p ** 2 + q ** 2))
             + tau3 + Zc)
        K = (r3 * (h['Kv'] * u * v + h['Kvw'] * v * w)
             + r4 * (h['Kp'] * u * p + h['Kr'] * u * r + h['Kvq'] * v * q + h['Kwp'] * w * p
                     + h['Kwr'] * w * r)
             + r5 * (h['Kpq'] * p * q + h['Kqr'] * q * r)
             + (Iy - Iz) * q * r - Ixy * p * r - (r ** 2 - q ** 2) * Iyz + Ixz * p * q
             - m * (yG * (v * p - u * q) - zG * (u * r - w * p))
             + (yG * W - yB * B) * c1 * c2 - (zG * W - zB * B) * c2 * s1 + tau4)
        M = (r3 * (h['Muw'] * u * w + h['Mvv'] * v ** 2)
             + r4 * (h['Muq'] * u * q + h['Mvp'] * v * p + h['Mvr'] * v * r)
             + r5 * (h['Mpp'] * p ** 2 + h['Mpr'] * p * r + h['Mrr'] * r ** 2)
             - (xG * W - xB * B) * c1 * c2 - (zG * W - zB * B) * s2
             + (Iz - Ix) * p * r + Ixy * q * r - Iyz * p * q - (p ** 2 - r ** 2) * Ixz
             + m * (xG * (v * p - u * q) - zG * (w * q - v * r)) + tau5 + Mc)
        N = (r3 * (h['Nv'] * u * v + h['Nvw'] * v * w)
             + r4 * (h['Np'] * u * p + h['Nr'] * u * r + h['Nvq'] * v * q + h['Nwp'] * w * p
                     + h['Nwr'] * w * r)
             + r5 * (h['Npq'] * p * q + h['Nqr'] * q * r)
             + (xG * W - xB * B) * s1 * c2 + (yG * W - yB * B) * s2
             + (Ix - Iy) * p * q + (p ** 2 - q ** 2) * Ixy + Iyz * p * r - Ixz * q * r
             - m * (xG * (u * r - w * p) - yG * (w * q - v * r)) + tau6 + Nc)
        return np.array([X, Y, Z, K, M, N])

    def _crossflow(self, v: float, w: float, q: float, r: float) -> tuple:
        """Cross-flow drag by strip theory (Fossen §6.5): force per strip
        -rho/2 Cd b U_cf [v + x r, w - x q] opposes the local cross-flow (trapezoidal rule)."""
        x = self.strip_x
        vx = v + x * r
        wx = w - x * q
        Ucf = np.sqrt(vx * vx + wx * wx)
        wy = self._trap * Ucf * vx               # trapezoid weights times integrand
        wz = self._trap * Ucf * wx
        k = 0.5 * self.rho * self.breadth
        Y = -k * self.cdy * wy.sum()
        Z = -k * self.cdz * wz.sum()
        M = k * self.cdz * (x @ wz)               # moment of a heave force at x: -x dZ
        N = -k * self.cdy * (x @ wy)              # of a sway force at x: x dY
        return Y, Z, M, N

    # ------------------------------------------------------------------ linearization
    def trim_state(self, U0: float, depth: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Straight level flight at ``U0``: state x0 and actuators u0 (planes zero)."""
        if not (np.isfinite(U0) and U0 > 0.0):
            raise ValueError('U0 must be a finite positive speed')
        x0 = self.initial_state(np.array([0.0, 0.0, depth, 0.0, 0.0, 0.0]),
                                np.array([U0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        return x0, np.array([0.0, 0.0, self.trim_shaft_speed(U0)])

    def jacobian(self, U0: float, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """Central-difference Jacobians A = df/dx (12x12), B = df/du (12x3) at the trim point."""
        x0, u0 = self.trim_state(U0)
        z3, z6 = np.zeros(3), np.zeros(6)
        A = np.zeros((12, 12))
        B = np.zeros((12, 3))
        for i in range(12):
            d = np.zeros(12)
            d[i] = eps
            A[:, i] = (self.derivatives(x0 + d, u0, z3, z6)
                       - self.derivatives(x0 - d, u0, z3, z6)) / (2 * eps)
        for j in range(3):
            d = np.zeros(3)
            d[j] = eps
            B[:, j] = (self.derivatives(x0, u0 + d, z3, z6)
                       - self.derivatives(x0, u0 - d, z3, z6)) / (2 * eps)
        return A, B

    def steering_model(self, U0: float) -> tuple[np.ndarray, np.ndarray]:
        """Linear sway-yaw model [v_dot, r_dot] = A [v, r] + b delta_r (13.605) at ``U0``.

        The [v, r] rows and columns of the numerical Jacobian (roll frozen at zero: the
        metacentric restoring zG W keeps it small), rudder column. For the heading laws of
        §13.4.3 and Nomoto's K, T (``marine_gnc.models.nomoto.second_order(A, b)``).
        """
        Af, Bf = self.jacobian(U0)
        idx = [1, 5]
        return Af[np.ix_(idx, idx)], Bf[idx, 1]

    def pitch_depth_model(self, U0: float) -> tuple[np.ndarray, np.ndarray]:
        """Linear pitch-and-diving model (13.615)-(13.616) at forward speed ``U0``.

        x = [w, q, theta, d] (d = depth), input delta_s (stern plane), u = U0 held by the
        speed controller (13.614). The rows of w and q are the numerical Jacobian of the
        nonlinear model at straight level flight (central differences); the kinematic rows are
        the approximations (13.617) theta_dot = q and (13.618) d_dot = w - U0 theta.

        Returns
        -------
        A : (4, 4) ndarray
        b : (4,) ndarray
        """
        Af, Bf = self.jacobian(U0)
        idx = [2, 4]                 # w, q in the 12-state; theta = 10, depth = 8
        cols = [2, 4, 10, 8]
        A = np.zeros((4, 4))
        A[0:2, :] = Af[np.ix_(idx, cols)]
        A[2, 1] = 1.0
        A[3, 0], A[3, 2] = 1.0, -U0
        b = np.zeros(4)
        b[0:2] = Bf[idx, 0]
        return A, b
