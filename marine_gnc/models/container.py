"""Son & Nomoto (1982) container ship: nonlinear 4-DOF maneuvering model (surge, sway, roll, yaw).

Re-implementation of the model of MSS ``container.m`` (Fossen and Perez), with the rudder
servo moved out of the model (the simulator's :class:`~marine_gnc.models.craft.ActuatorServo`)
and SI at the interface. Internally the forces are computed in Son and Nomoto's prime system
(forces / (rho/2 L^2 U^2), moments / (rho/2 L^3 U^2), u' = u/U, v' = v/U, r' = r L/U,
p' = p L/U), normalized with the speed through the water U, as in the source.

State ``x = [u, v, r, N, E, psi, p, phi, n]`` (indices ``IU ... INS``): body velocities over
ground in the rolled body frame (m/s, rad/s), NED position (m), yaw and roll (rad), shaft speed
n (rad/s). Input ``u = [delta, n_c]``: actual rudder angle (rad; in this model a positive
delta gives a positive yaw rate, a turn to starboard, as in the source) and shaft speed set
point (rad/s). The shaft has the speed-
dependent lag of the source, Tm = 5.65/n s (n in rps), which is why n is a craft state.

Ocean current: the hydrodynamics use the velocity relative to an irrotational, constant NED
current (Fossen 2021, Section 10.3); the current's component along the rolled body z-axis is
dropped (no heave in the model).

Also here: :func:`linear_d13_model`, the linear nondimensional model of MSS ``exRRD2.m`` /
``Lcontainer.m`` (Fossen 2021, (D.13)) that gives (13.134) at U0 = 7.3 m/s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from marine_gnc.core.config import ConfigError, Section
from marine_gnc.core.kinematics import ssa
from marine_gnc.models.craft import ActuatorSpec, Craft
from marine_gnc.core.validation import finite_array

#: Indices into the state vector.
IU, IV, IR, IN, IE, IPSI, IP, IPHI, INS = range(9)
NX = 9
#: Indices into the input vector.
IDELTA, ISHAFT = 0, 1

_LIN = ('v', 'r', 'p', 'phi')
_NONLIN = ('vvv', 'rrr', 'vvr', 'vrr', 'vvphi', 'vphiphi', 'rrphi', 'rphiphi')
_X_KEYS = ('uu', 'vr', 'rr', 'phiphi', 'vv')
_PR_KEYS = ('kk', 'epsilon', 'xR', 'wp', 'tau', 'xp', 'cpv', 'cpr', 'ga', 'cRr', 'cRrrr',
            'cRrrv', 'cRX', 'aH', 'zR', 'xH')


class ContainerShip(Craft):
    """The Son & Nomoto container ship as a :class:`~marine_gnc.models.craft.Craft`.

    Build with :meth:`from_config` (or ``load_craft('container_ship')``).

    Attributes
    ----------
    L, rho, g : float
        Length (m), water density, gravity.
    service_speed, U0_rrd : float
        7.3 m/s both: the steady speed at 70 rpm is 7.33 m/s (MSS exRRD2/exRRD3), and
        U0 = 7.3 m/s is the operating point of (13.134).
    actuators : tuple of ActuatorSpec
        ``rudder`` (position, +-20 deg, 20 deg/s) and ``propeller`` (velocity, 0..160 rpm).
    """

    name = 'container_ship'

    def __init__(self, p: dict):
        self.p = p
        self.L = p['L']
        self.rho = p['rho']
        self.g = p['g']
        self.actuators = p['actuators']
        self.service_speed = p['service_speed']
        self.U0_rrd = p['U0_rrd']
        self.min_speed = p['min_speed']
        self.gnss_antenna = p['gnss_antenna']
        self.d13 = p['d13']
        i = p['inertia']
        # Mass matrix of sway, roll, yaw in prime units (symmetric, as in the source).
        self.m11 = i['m'] + i['mx']
        self.M3 = np.array([[i['m'] + i['my'], -i['my'] * i['ly'], i['my'] * i['alphay']],
                            [-i['my'] * i['ly'], i['Ix'] + i['Jx'], 0.0],
                            [i['my'] * i['alphay'], 0.0, i['Iz'] + i['Jz']]])
        self.M3inv = np.linalg.inv(self.M3)
        self.q = 0.5 * self.rho * self.L ** 2      # force scale / U^2
        # plain-float copies for the scalar right-hand side
        self._M3inv = self.M3inv.tolist()
        self._m = (i['m'], i['mx'], i['my'], i['lx'])
        self._KT = tuple(float(v) for v in p['KT'])
        keys = _LIN + _NONLIN
        self._cY = tuple(p['Y'][k] for k in keys)
        self._cK = tuple(p['K'][k] for k in keys)
        self._cN = tuple(p['N'][k] for k in keys)
        lam = p['rudder_aspect']
        k0, k1 = p['rudder_lift']
        self._lift = float(k0 * lam / (lam + k1) * p['A_R'] / self.L ** 2)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, path: Path, data: dict) -> 'ContainerShip':
        """Read ``config/vessels/container_ship.yaml`` (ConfigError names file and key)."""
        s = Section(data, path)
        main = s.sub('main')
        p: dict = {k: main.number(k, positive=True) for k in
                   ('L', 'B', 'd', 'rho', 'g', 'nabla', 'GM', 'D_prop', 'A_R', 'rudder_aspect')}
        p['t_deduction'] = main.number('t_deduction', lo=0.0, hi=1.0)
        inert = s.sub('inertia')
        p['inertia'] = {k: inert.number(k) for k in
                        ('m', 'mx', 'my', 'Ix', 'Jx', 'Iz', 'Jz', 'alphay', 'lx', 'ly')}
        for k in ('m', 'Ix', 'Iz'):
            if not p['inertia'][k] > 0:
                raise ConfigError(path, f'inertia.{k}', 'must be > 0')
        hyd = s.sub('hydrodynamics')
        hx = hyd.sub('X')
        p['X'] = {k: hx.number(k) for k in _X_KEYS}
        for dof in ('Y', 'K', 'N'):
            h = hyd.sub(dof)
            p[dof] = {k: h.number(k) for k in _LIN + _NONLIN}
        pr = s.sub('propeller_rudder')
        p['pr'] = {k: pr.number(k) for k in _PR_KEYS}
        p['KT'] = pr.array('KT', (2,))
        p['rudder_lift'] = pr.array('rudder_lift', (2,))
        sh = s.sub('shaft')
        p['Tm_k'] = sh.number('Tm_coefficient', positive=True)
        p['Tm_low'] = sh.number('Tm_low_speed', positive=True)
        p['n_low'] = sh.number('n_low_rps', nonneg=True)
        acts = []
        for a in s.items('actuators'):
            try:
                acts.append(ActuatorSpec(a.string('name'), a.string('field'),
                                         a.number('min'), a.number('max'),
                                         float(a.raw('rate_max', float('inf'))),
                                         a.number('time_constant', 0.0, nonneg=True)))
            except ValueError as exc:
                raise ConfigError(path, a.prefix.rstrip('.'), str(exc)) from exc
        names = [a.name for a in acts]
        if len(acts) != 2 or acts[0].field != 'position' or acts[1].field != 'velocity':
            raise ConfigError(path, 'actuators', 'needs [rudder (position), propeller '
                              f'(velocity)], got {names}')
        if acts[1].min < 0.0:
            raise ConfigError(path, 'actuators[1].min', 'shaft speed must be >= 0 (ahead only)')
        p['actuators'] = tuple(acts)
        op = s.sub('operating_point')
        p['service_speed'] = op.number('service_speed', positive=True)
        p['U0_rrd'] = op.number('U0_rrd', positive=True)
        p['min_speed'] = s.number('min_speed', positive=True)
        p['gnss_antenna'] = s.array('gnss_antenna', (3,), [0.0, 0.0, 0.0])
        lin = s.sub('linear_d13')
        p['d13'] = {k: lin.array(k, (3, 3)) for k in ('M', 'N', 'G')}
        p['d13']['b'] = lin.array('b', (3,))
        return cls(p)

    # ------------------------------------------------------------------ Craft API
    def initial_state(self, eta: np.ndarray, nu: np.ndarray, n: float | None = None) -> np.ndarray:
        """State from 6-DOF ``eta`` [N, E, D, phi, theta, psi] and ``nu`` [u, v, w, p, q, r].

        ``n`` is the initial shaft speed (rad/s); default: the trim speed for ``nu[0]``
        (straight ahead, calm water), so the ship starts in equilibrium.
        """
        eta = finite_array('eta', eta, (6,))
        nu = finite_array('nu', nu, (6,))
        x = np.zeros(NX)
        x[[IU, IV, IR, IP]] = nu[[0, 1, 5, 3]]
        x[[IN, IE, IPSI, IPHI]] = eta[[0, 1, 5, 3]]
        if n is None:
            n = self.trim_shaft_speed(nu[0]) if nu[0] > 0.0 else 0.0
        x[INS] = float(n)
        return x

    def eta(self, x: np.ndarray) -> np.ndarray:
        """[N, E, 0, phi, 0, psi] (psi wrapped)."""
        return np.array([x[IN], x[IE], 0.0, x[IPHI], 0.0, ssa(x[IPSI])])

    def nu(self, x: np.ndarray) -> np.ndarray:
        """[u, v, 0, p, 0, r]."""
        return np.array([x[IU], x[IV], 0.0, x[IP], 0.0, x[IR]])

    def current_body(self, x: np.ndarray, v_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body components (u_c, v_c) of the NED current and their time derivatives.

        u_c = cos(psi) V_N + sin(psi) V_E, v_c = cos(phi) (-sin(psi) V_N + cos(psi) V_E);
        the derivative follows from psi_dot = cos(phi) r, phi_dot = p (constant current).
        """
        c = self._current_body(float(v_c[0]), float(v_c[1]), x[IPSI], x[IPHI], x[IR], x[IP])
        return np.array(c[:2]), np.array(c[2:])

    @staticmethod
    def _current_body(vn, ve, psi, phi, r, p):
        if vn == 0.0 and ve == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        cpsi, spsi, cphi, sphi = math.cos(psi), math.sin(psi), math.cos(phi), math.sin(phi)
        along = cpsi * vn + spsi * ve
        across = -spsi * vn + cpsi * ve
        psi_dot = cphi * r
        return (along, cphi * across, across * psi_dot,
                -sphi * p * across - cphi * along * psi_dot)

    def forces_prime(self, ur: float, vr: float, r: float, p: float, phi: float,
                     delta: float, n: float, U: float) -> np.ndarray:
        """Hull, propeller and rudder forces [X', Y', K', N'] in prime units.

        ``ur``, ``vr`` relative to the water (m/s), ``r``, ``p`` (rad/s), ``n`` (rad/s),
        ``U`` the normalizing speed (m/s). Thrust and rudder inflow are written so that
        they stay finite for n -> 0 (the source divides by n).
        """
        return np.array(self._forces(ur, vr, r, p, phi, delta, n, U))

    def _forces(self, ur, vr, r, p, phi, delta, n, U):
        # scalar math on Python floats: ~10x faster than numpy on 4-vectors (the plant of
        # every autopilot test calls this 4 times per step)
        P = self.p
        L, pr = self.L, P['pr']
        u_, v_, r_, p_ = ur / U, vr / U, r * L / U, p * L / U
        n_rps = n / (2.0 * math.pi)
        # propeller: u_P' (prime), J = u_P U / (n D), K_T = c0 + c1 J, T = rho D^4 K_T n|n|
        uP = u_ * ((1.0 - pr['wp'])
                   + pr['tau'] * ((v_ + pr['xp'] * r_) ** 2 + pr['cpv'] * v_ + pr['cpr'] * r_))
        uPd = uP * U                      # dimensional (m/s)
        D = P['D_prop']
        c0, c1 = self._KT
        thrust = self.rho * D ** 4 * (c0 * n_rps * abs(n_rps) + c1 * uPd / D * abs(n_rps))
        T_ = thrust / (self.q * U * U)
        # rudder inflow: u_R = u_P eps sqrt(1 + 8 k K_T / (pi J^2)), multiplied out by J^2
        rad = uPd * uPd + 8.0 * pr['kk'] / math.pi * (c0 * (n_rps * D) ** 2
                                                      + c1 * uPd * n_rps * D)
        uR = pr['epsilon'] * math.sqrt(max(rad, 0.0)) / U
        vR = pr['ga'] * v_ + pr['cRr'] * r_ + pr['cRrrr'] * r_ ** 3 + pr['cRrrv'] * r_ ** 2 * v_
        alphaR = delta + math.atan2(vR, uR) if uR > 0.0 else delta
        FN = -self._lift * (uR * uR + vR * vR) * math.sin(alphaR)
        m, mx, my, lx = self._m
        X = P['X']
        Xp = (X['uu'] * u_ * u_ + (1.0 - P['t_deduction']) * T_ + X['vr'] * v_ * r_
              + X['vv'] * v_ * v_ + X['rr'] * r_ * r_ + X['phiphi'] * phi * phi
              + pr['cRX'] * FN * math.sin(delta) + (m + my) * v_ * r_)
        terms = (v_, r_, p_, phi, v_ ** 3, r_ ** 3, v_ * v_ * r_, v_ * r_ * r_,
                 v_ * v_ * phi, v_ * phi * phi, r_ * r_ * phi, r_ * phi * phi)
        Yp = Kp = Np = 0.0
        for t, cy, ck, cn in zip(terms, self._cY, self._cK, self._cN):
            Yp += cy * t
            Kp += ck * t
            Np += cn * t
        cd = math.cos(delta)
        W = self.rho * self.g * P['nabla'] / (self.q * U * U)
        Yp += (1.0 + pr['aH']) * FN * cd - (m + mx) * u_ * r_
        Kp += (-(1.0 + pr['aH']) * pr['zR'] * FN * cd + mx * lx * u_ * r_
               - W * (P['GM'] / L) * phi)
        Np += (pr['xR'] + pr['aH'] * pr['xH']) * FN * cd
        return Xp, Yp, Kp, Np

    def derivatives(self, x: np.ndarray, u: np.ndarray, v_c: np.ndarray = None,
                    tau_ext: np.ndarray = None) -> np.ndarray:
        """``x_dot`` for actual rudder angle and shaft set point ``u`` = [delta, n_c].

        ``v_c`` NED current (2 or 3 values, m/s; Down ignored), ``tau_ext`` body load (6,)
        [X, Y, Z, K, M, N] in N and N m (Z and M ignored: no heave/pitch).
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.shape != (NX,) or u.shape != (2,):
            raise ValueError(f'x must have shape ({NX},) and u (2,), got {x.shape}, {u.shape}')
        vn = ve = 0.0
        if v_c is not None:
            v_c = np.asarray(v_c, dtype=float)
            if v_c.shape not in ((2,), (3,)):
                raise ValueError('v_c must be 2 or 3 values (NED current)')
            vn, ve = float(v_c[0]), float(v_c[1])
        X_e = Y_e = K_e = N_e = 0.0
        if tau_ext is not None:
            tau_ext = np.asarray(tau_ext, dtype=float)
            if tau_ext.shape != (6,):
                raise ValueError('tau_ext must have shape (6,)')
            X_e, Y_e, K_e, N_e = (float(tau_ext[i]) for i in (0, 1, 3, 5))
        uu, vv, r, N_, E_, psi, p, phi, n = x.tolist()
        delta, n_c = u.tolist()
        if not math.isfinite(uu + vv + r + N_ + E_ + psi + p + phi + n + delta + n_c
                             + vn + ve + X_e + Y_e + K_e + N_e):
            raise ValueError('x, u, v_c and tau_ext must be finite')
        L = self.L
        uc, vc, uc_dot, vc_dot = self._current_body(vn, ve, psi, phi, r, p)
        ur, vr = uu - uc, vv - vc
        U = max(math.hypot(ur, vr), self.min_speed)
        Xp, Yp, Kp, Np = self._forces(ur, vr, r, p, phi, delta, n, U)
        qU = self.q * U * U
        Xp += X_e / qU
        Yp += Y_e / qU
        Kp += K_e / (qU * L)
        Np += N_e / (qU * L)
        Mi = self._M3inv                   # prime accelerations of (v, p, r)
        a_v = Mi[0][0] * Yp + Mi[0][1] * Kp + Mi[0][2] * Np
        a_p = Mi[1][0] * Yp + Mi[1][1] * Kp + Mi[1][2] * Np
        a_r = Mi[2][0] * Yp + Mi[2][1] * Kp + Mi[2][2] * Np
        cpsi, spsi, cphi = math.cos(psi), math.sin(psi), math.cos(phi)
        s2 = U * U / L
        # shaft: n_dot = (n_c - n)/Tm, Tm = 5.65/n(rps) above 0.3 rps [MSS]
        n_rps = n / (2.0 * math.pi)
        Tm = self.p['Tm_k'] / n_rps if n_rps > self.p['n_low'] else self.p['Tm_low']
        return np.array([
            Xp / self.m11 * s2 + uc_dot,
            a_v * s2 + vc_dot,
            a_r * s2 / L,
            cpsi * uu - spsi * cphi * vv,
            spsi * uu + cpsi * cphi * vv,
            cphi * r,
            a_p * s2 / L,
            p,
            (n_c - n) / Tm])

    # ------------------------------------------------------------------ helpers
    def surge_force(self, U0: float, n: float) -> float:
        """Net prime surge force X' straight ahead at speed U0 (m/s), shaft speed n (rad/s)."""
        return float(self.forces_prime(U0, 0.0, 0.0, 0.0, 0.0, 0.0, n, U0)[0])

    def trim_shaft_speed(self, U0: float) -> float:
        """Shaft speed n (rad/s) for straight-ahead steady speed U0, delta = 0, calm water."""
        from scipy.optimize import brentq  # lazy: scipy.optimize, 0.1 s at start-up
        if not (math.isfinite(U0) and U0 > 0.0):
            raise ValueError(f'U0 must be > 0, got {U0}')
        hi = self.actuators[ISHAFT].max
        if self.surge_force(U0, hi) < 0.0:
            raise ValueError(f'U0 = {U0} m/s is not reachable with the maximum shaft speed')
        return float(brentq(lambda n: self.surge_force(U0, n), 0.0, hi, xtol=1e-13,
                            rtol=1e-15))

    def steady_speed(self, n: float) -> float:
        """Steady straight-ahead speed (m/s) at shaft speed n (rad/s)."""
        from scipy.optimize import brentq  # lazy: scipy.optimize, 0.1 s at start-up
        return float(brentq(lambda U: self.surge_force(U, n), 0.05, 30.0, xtol=1e-13,
                            rtol=1e-15))


def linear_d13_model(ship: ContainerShip, U0: float, book: bool = True
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Linear 4-DOF model (13.106) with x = [v, p, r, phi, psi], u = delta, in the form (13.134).

    From the nondimensional linear model (Fossen 2021, (D.13)) of MSS ``exRRD2.m``:
    T M' T^-1 nu_dot + (U/L) T N' T^-1 nu + (U/L)^2 T G' T^-1 eta = (U^2/L) T b' delta,
    T = diag(1, 1/L, 1/L), nu = [v, p, r]. With ``book=True`` the first rows of M' and N'
    are used as printed in exRRD2.m (in the column order [v, r, p]); this is the model that
    gives (13.134) and the G1, G2 of Example 13.3. ``book=False`` permutes them to [v, p, r].
    As in the nonlinear model, a positive delta gives r_dot > 0 (B[2] > 0).
    """
    if not (math.isfinite(U0) and U0 > 0.0):
        raise ValueError(f'U0 must be > 0, got {U0}')
    d = ship.d13
    M, N, G, b = d['M'].copy(), d['N'].copy(), d['G'], d['b']
    if not book:
        M[0, 1:] = M[0, [2, 1]]
        N[0, 1:] = N[0, [2, 1]]
    L = ship.L
    T = np.diag([1.0, 1.0 / L, 1.0 / L])
    Tinv = np.diag([1.0, L, L])
    Minv = np.linalg.inv(T @ M @ Tinv)
    A11 = -Minv @ ((U0 / L) * T @ N @ Tinv)
    A12 = -Minv @ ((U0 / L) ** 2 * T @ G @ Tinv)
    B1 = Minv @ ((U0 ** 2 / L) * T @ b)
    A = np.zeros((5, 5))
    A[:3, :3] = A11
    A[:3, 3:] = A12[:, 1:3]
    A[3, 1] = 1.0
    A[4, 2] = 1.0
    B = np.zeros((5, 1))
    B[:3, 0] = B1
    return A, B
