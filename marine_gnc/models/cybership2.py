"""CyberShip II: 3-DOF nonlinear manoeuvring model with thrust and rudder (Section 13.3.12).

    eta_dot = R(psi) nu                                                         (13.538)
    M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau,   nu_r = nu - nu_c
    tau = [(1 - t) T, Y_delta delta, N_delta delta]^T                            (13.539)

M = M_RB + M_A and the nonlinear damping D(nu_r) are those identified by Skjetne, Smogeli &
Fossen (2004) (data and sources in ``config/vessels/cybership2.yaml``):

    d11 = -X_u - X_|u|u |u| - X_uuu u^2
    d22 = -Y_v - Y_|v|v |v| - Y_|r|v |r|,   d23 = -Y_r - Y_|v|r |v| - Y_|r|r |r|
    d32 = -N_v - N_|v|v |v| - N_|r|v |r|,   d33 = -N_r - N_|v|r |v| - N_|r|r |r|

C = C_RB + C_A from M (the skew-symmetric 3-DOF form, as ``vessel.m2c``). An irrotational
current constant in NED enters through nu_r with nu_c_dot = [r v_c, -r u_c, 0], as in
:mod:`marine_gnc.models.vessel`.

Actuators (``actuators/command``): ``thrust`` (effort, N, total of both propellers) and
``rudder`` (position, rad; positive turns the craft to starboard).

A second hull, ``hull: nominal`` (``config/vessels/cybership2_nominal.yaml``), is the
controller model printed in Section 13.3.12, M nu_r_dot + N nu_r = tau with constant M and N
(N(nu) includes the Coriolis terms): the nominal plant Theorem 13.2 is proved for. The
identified hull of Skjetne et al. (2004) couples yaw rate strongly into sway at 0.1 m/s
(d23 + m11 u = 9.8 against d22 = 0.9), so every turn makes the craft skid (drift angles of
40 deg at r = 0.04 rad/s); the README and the tests report both.

State x = [N, E, psi, u, v, r] (psi unwrapped). Pure numpy.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from marine_gnc.core.config import Section
from marine_gnc.core.kinematics import ssa
from marine_gnc.models.craft import ActuatorSpec, Craft
from marine_gnc.models.vessel import m2c


class CyberShip2(Craft):
    """CyberShip II (Skjetne et al. 2004) as a :class:`~marine_gnc.models.craft.Craft`."""

    name = 'cybership2'

    def __init__(self, m: float, I_z: float, x_g: float, added: dict, damping: dict,
                 Y_delta: float, N_delta: float, thrust_deduction: float,
                 actuators: tuple[ActuatorSpec, ...], L: float = 1.255,
                 nominal: tuple[np.ndarray, np.ndarray] | None = None):
        self.m, self.I_z, self.x_g, self.L = float(m), float(I_z), float(x_g), float(L)
        self.M_RB = np.array([[m, 0.0, 0.0], [0.0, m, m * x_g], [0.0, m * x_g, I_z]])
        self.M_A = -np.array([[added['X_udot'], 0.0, 0.0],
                              [0.0, added['Y_vdot'], added['Y_rdot']],
                              [0.0, added['N_vdot'], added['N_rdot']]])
        self.M = self.M_RB + self.M_A
        #: (M, N) of the nominal hull, or None for the identified nonlinear hull
        self.nominal = nominal
        if nominal is not None:
            self.M = np.asarray(nominal[0], dtype=float)
        self.Minv = np.linalg.inv(self.M)
        self.d = {k: float(v) for k, v in damping.items()}
        self.Y_delta, self.N_delta = float(Y_delta), float(N_delta)
        self.t_ded = float(thrust_deduction)
        self.actuators = actuators

    @classmethod
    def from_config(cls, path: Path, data: dict) -> 'CyberShip2':
        """Build from ``config/vessels/cybership2.yaml`` (ConfigError names file and key)."""
        root = Section(data, path)
        main = root.sub('main')
        am = root.sub('added_mass')
        added = {k: am.number(k) for k in ('X_udot', 'Y_vdot', 'Y_rdot', 'N_vdot', 'N_rdot')}
        dm = root.sub('damping')
        damping = {k: dm.number(k) for k in (
            'X_u', 'X_uu', 'X_uuu', 'Y_v', 'Y_vv', 'Y_rv', 'Y_r', 'Y_vr', 'Y_rr',
            'N_v', 'N_vv', 'N_rv', 'N_r', 'N_vr', 'N_rr')}
        rd = root.sub('rudder')
        n = rd.number('count', positive=True)
        x_R = rd.number('x_R', hi=0.0)
        u_rud0 = rd.number('u_rud0', positive=True)
        Y_delta = -n * rd.number('L_delta', positive=True) * u_rud0 ** 2
        N_delta = x_R * Y_delta
        pr = root.sub('propulsion')
        t = pr.number('thrust_deduction', nonneg=True, hi=0.9)
        acts = (
            ActuatorSpec('thrust', 'effort', pr.number('min_thrust'), pr.number('max_thrust'),
                         pr.number('max_rate', positive=True),
                         pr.number('time_constant', nonneg=True)),
            ActuatorSpec('rudder', 'position', -rd.number('max_angle', positive=True),
                         rd.number('max_angle', positive=True),
                         rd.number('max_rate', positive=True),
                         rd.number('time_constant', nonneg=True)),
        )
        hull = root.string('hull', 'skjetne2004', choices=('skjetne2004', 'nominal'))
        nominal = None
        if hull == 'nominal':
            nm = root.sub('nominal')
            M_n, N_n = nm.array('M', (3, 3)), nm.array('N', (3, 3))
            if not np.all(np.linalg.eigvalsh(0.5 * (M_n + M_n.T)) > 0):
                raise nm.error('M', 'must be positive definite')
            nominal = (M_n, N_n)
        craft = cls(main.number('m', positive=True), main.number('I_z', positive=True),
                    main.number('x_g'), added, damping, Y_delta, N_delta, t, acts,
                    L=main.number('L', positive=True), nominal=nominal)
        craft.name = root.string('name', 'cybership2')
        return craft

    # ------------------------------------------------------------------ model
    def D_matrix(self, nu_r: np.ndarray) -> np.ndarray:
        """Nonlinear damping matrix D(nu_r) of Skjetne et al. (2004)."""
        d = self.d
        u, v, r = nu_r
        au, av, ar = abs(u), abs(v), abs(r)
        return np.array([
            [-d['X_u'] - d['X_uu'] * au - d['X_uuu'] * u * u, 0.0, 0.0],
            [0.0, -d['Y_v'] - d['Y_vv'] * av - d['Y_rv'] * ar,
             -d['Y_r'] - d['Y_vr'] * av - d['Y_rr'] * ar],
            [0.0, -d['N_v'] - d['N_vv'] * av - d['N_rv'] * ar,
             -d['N_r'] - d['N_vr'] * av - d['N_rr'] * ar]])

    def C(self, nu_r: np.ndarray) -> np.ndarray:
        """C(nu_r) = C_RB(nu_r) + C_A(nu_r)."""
        return m2c(self.M_RB, nu_r) + m2c(self.M_A, nu_r)

    def tau_actuators(self, u: np.ndarray) -> np.ndarray:
        """[X, Y, N] of actual thrust T (N) and rudder angle delta (rad), (13.539)."""
        T, delta = float(u[0]), float(u[1])
        return np.array([(1.0 - self.t_ded) * T, self.Y_delta * delta, self.N_delta * delta])

    def trim_thrust(self, U0: float) -> float:
        """Propeller thrust T (N) that holds surge speed U0 (m/s) straight ahead in calm water."""
        nu = np.array([float(U0), 0.0, 0.0])
        if self.nominal is None:
            X = (self.C(nu) @ nu + self.D_matrix(nu) @ nu)[0]
        else:
            X = (self.nominal[1] @ nu)[0]
        return float(X / (1.0 - self.t_ded))

    def initial_state(self, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        eta = np.asarray(eta, dtype=float)
        nu = np.asarray(nu, dtype=float)
        if eta.shape != (6,) or nu.shape != (6,) or not np.all(np.isfinite(eta)) \
                or not np.all(np.isfinite(nu)):
            raise ValueError('eta and nu must be finite 6-vectors')
        return np.array([eta[0], eta[1], eta[5], nu[0], nu[1], nu[5]])

    def derivatives(self, x: np.ndarray, u: np.ndarray, v_c: np.ndarray,
                    tau_ext: np.ndarray) -> np.ndarray:
        psi = x[2]
        nu = x[3:6]
        c, s = math.cos(psi), math.sin(psi)
        u_c = c * v_c[0] + s * v_c[1]
        v_cb = -s * v_c[0] + c * v_c[1]
        nu_r = nu - np.array([u_c, v_cb, 0.0])
        tau = self.tau_actuators(u)
        te = np.asarray(tau_ext, dtype=float)
        tau = tau + (te[[0, 1, 5]] if te.shape == (6,) else te[:3])
        if self.nominal is None:
            nu_r_dot = self.Minv @ (tau - self.C(nu_r) @ nu_r - self.D_matrix(nu_r) @ nu_r)
        else:
            nu_r_dot = self.Minv @ (tau - self.nominal[1] @ nu_r)
        r = nu[2]
        nu_dot = nu_r_dot + np.array([r * v_cb, -r * u_c, 0.0])
        eta_dot = np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], r])
        return np.concatenate((eta_dot, nu_dot))

    def eta(self, x: np.ndarray) -> np.ndarray:
        return np.array([x[0], x[1], 0.0, 0.0, 0.0, float(ssa(x[2]))])

    def nu(self, x: np.ndarray) -> np.ndarray:
        return np.array([x[3], x[4], 0.0, 0.0, 0.0, x[5]])
