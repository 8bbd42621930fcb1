"""``adaptive_fl``: MIMO adaptive feedback linearization, Fossen §13.2.5.

The law of :mod:`marine_gnc.control.dp.fl_ned` with the model replaced by estimates,

    tau = M^ a^b + n^(nu)                                                   (13.213)
    a^b = R^T(psi) a^n - S(r) nu                                            (13.193)
    a^n = eta_d_ddot - K_d eta~_dot - K_p eta~,   eta~ = eta - eta_d        (13.218)

so that M* (eta~'' + K_d eta~' + K_p eta~) = J^-T Phi(a^b, nu, eta) theta~ (13.219), with the
model linear in the parameter vector theta (13.215): Phi theta = M(theta) a^b + n(theta, nu).
The estimates follow the update law (13.224)-(13.226)

    theta^_dot = -Gamma Phi^T(a^b, nu, eta) J^-1(eta) y,   y = c_0 eta~ + c_1 eta~_dot

(c_1 = 1 s here: only the ratio c_0 / c_1 and Gamma matter), which makes
V = x^T P x + theta~^T Gamma^-1 theta~ (13.222) non-increasing under the book's conditions
(i) (c_0 K_d + c_1 K_p) c_1 > c_0^2 and (iii) 2 (c_1 K_d - c_0) > beta > 0 (a design that
violates them is refused); (ii) 2 c_0 K_p > beta holds for any beta small enough.

theta (:data:`THETA_NAMES`), for the 3-DOF model of :mod:`marine_gnc.models.vessel`:

- mass M11, M22, M23 (= M32), M33, which also give C(nu) = C_RB + C_A = m2c(M) (Fossen
  (6.43) in 3 DOF, linear in M);
- linear damping D11, D22, D23, D32, D33;
- k_nl, a factor on the nominal nonlinear damping d_nl(nu) = D(nu) nu - D nu (nominal 1);
- a constant environmental force w in NED (w_north, w_east, w_yaw), entering as
  M nu_dot + n(nu) = tau + R^T w, so n^ contains -R^T w^: parameter adaptation gives the
  law its integral action (as §13.3.4 for backstepping). w^ is the law's integral state
  ``z`` (bumpless take-over keeps its force).

Projection: every estimate is kept in a box, the model parameters within [lo, hi] times
their nominal value (the law's vessel model), w within +-``tau_max``. Gamma is diagonal, so
the Gamma^-1-weighted projection onto the box is the clipping of each estimate to its
interval, and V stays non-increasing when the true parameters are inside the box (the
projection only removes parameter error). Bounds whose worst corner would let M^ or the
symmetric part of D^ lose positive definiteness are refused. The adaptation is frozen in a
step whose command saturated: the error dynamics (13.219) hold for the applied tau only.

Gamma = diag(gamma_g q_i^2 / m_i) with the group gains ``gamma`` (mass, linear damping,
nonlinear damping, disturbance), q_i the nominal value of parameter i (0.1 m/s^2 times m_i
for w) and m_i the nominal mass (inertia) of the DOF the parameter acts in: the estimates
then adapt in relative terms at a rate that does not depend on the vessel's size.

The estimated bias b (NED, (13.448)) is fed forward as -R^T b like the other laws (w^ then
only takes what the observer's bias misses); ``feedforward`` false drops eta_d_ddot from
(13.218).
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.dp.base import DPLaw, _positive, _S, _vec3
from marine_gnc.core.kinematics import Rz
from marine_gnc.core.params import ParamSpec, n_values

#: the model parameters theta of (13.215), in the order of :func:`regressor`
THETA_NAMES = ('M11', 'M22', 'M23', 'M33', 'D11', 'D22', 'D23', 'D32', 'D33', 'k_nl')
#: the environmental force estimate w^ (NED), the integral state of the law
DISTURBANCE_NAMES = ('w_north', 'w_east', 'w_yaw')
#: adaptation group of each model parameter (index into ``gamma``): mass, damping, k_nl
_GROUP = (0, 0, 0, 0, 1, 1, 1, 1, 1, 2)
#: the DOF whose nominal mass scales each parameter's adaptation gain
_ROW = (0, 1, 1, 2, 0, 1, 1, 2, 2, 1)
#: entries of M and D that the model parameters are (the symmetric part for M23)
_M_IDX = ((0, 0), (1, 1), (1, 2), (2, 2))
_D_IDX = ((0, 0), (1, 1), (1, 2), (2, 1), (2, 2))
#: the disturbance scale q of Gamma: this acceleration times the DOF's mass (m/s^2, rad/s^2)
W_SCALE_ACCEL = 0.1

#: ``adaptive_fl.*``
ADAPTIVE_FL_PARAMS = (
    ParamSpec('adaptive_fl.wn', [0.08, 0.08, 0.08],
              'adaptive FL natural frequency per DOF: Kp = wn^2, Kd = 2 zeta wn (13.218)',
              unit='rad/s', validator=n_values((3,), positive=True)),
    ParamSpec('adaptive_fl.zeta', [1.0, 1.0, 1.0], 'adaptive FL relative damping per DOF',
              validator=n_values((3,), positive=True)),
    ParamSpec('adaptive_fl.c0', 0.04,
              'y = c0 eta~ + eta~_dot of the update law (13.225)-(13.226), c1 = 1 s; '
              'must meet (i) and (iii) of 13.2.5 (c0 < Kd)', unit='1/s', lo=1e-6, hi=10.0),
    ParamSpec('adaptive_fl.gamma', [10.0, 100.0, 40.0, 0.2],
              'adaptation gains of the mass, linear damping, nonlinear damping and '
              'disturbance estimates (13.224), normalized; 0 freezes a group',
              validator=n_values((4,), nonneg=True)),
    ParamSpec('adaptive_fl.bounds', [0.4, 2.5],
              'projection box [lo, hi] of the model estimates, times their nominal value',
              validator=n_values((2,), positive=True)),
)


def model_parameters(M, D) -> np.ndarray:
    """theta of a model: M11, M22, M23 (symmetric part), M33, D11, D22, D23, D32, D33, k_nl
    = 1 (:data:`THETA_NAMES`)."""
    M = np.asarray(M, dtype=float)
    D = np.asarray(D, dtype=float)
    return np.array([M[0, 0], M[1, 1], 0.5 * (M[1, 2] + M[2, 1]), M[2, 2],
                     D[0, 0], D[1, 1], D[1, 2], D[2, 1], D[2, 2], 1.0])


def regressor(a_b, nu, d_nl=None) -> np.ndarray:
    """Regressor Phi(a^b, nu) (3 x 10) of (13.215): Phi theta = M a^b + C(nu) nu + D nu
    + k_nl d_nl(nu) for theta of :func:`model_parameters`.

    C(nu) = m2c(M) of :mod:`marine_gnc.models.vessel`: C(nu) nu = [-(M22 v + M23 r) r,
    M11 u r, (M22 v + M23 r) u - M11 u v].

    Parameters
    ----------
    a_b : (3,) commanded acceleration (BODY).
    nu : (3,) [u, v, r] (BODY).
    d_nl : (3,) optional
        Nominal nonlinear damping force at nu (BODY); none: k_nl has no effect.
    """
    a0, a1, a2 = (float(x) for x in a_b)
    u, v, r = (float(x) for x in nu)
    P = np.zeros((3, 10))
    P[0, 0] = a0                       # M11: M a^b, then C(nu) nu
    P[1, 0] = u * r
    P[2, 0] = -u * v
    P[1, 1] = a1                       # M22
    P[0, 1] = -v * r
    P[2, 1] = u * v
    P[1, 2] = a2                       # M23 = M32
    P[2, 2] = a1 + u * r
    P[0, 2] = -r * r
    P[2, 3] = a2                       # M33
    P[0, 4] = u                        # D nu
    P[1, 5] = v
    P[1, 6] = r
    P[2, 7] = v
    P[2, 8] = r
    if d_nl is not None:
        P[:, 9] = d_nl
    return P


def adaptive_fl_gains(wn=0.08, zeta=1.0, c0=0.04) -> tuple[np.ndarray, np.ndarray, float]:
    """(K_p, K_d, c_0) of (13.218) and (13.226), with c_1 = 1 s.

    K_p = diag(wn^2), K_d = diag(2 zeta wn): the error dynamics (13.219) with theta~ = 0
    have natural frequency wn and damping zeta per DOF.

    Raises
    ------
    ValueError
        wn, zeta not 3 positive values, c0 not positive, or c0 violating condition (iii)
        K_d > c0 of §13.2.5 (V_dot <= 0 not shown; (i) follows from (iii)).
    """
    w = _vec3('wn', wn, positive=True)
    z = _vec3('zeta', zeta, positive=True)
    c = _positive('c0', c0)
    kp, kd = w * w, 2.0 * z * w
    # (iii) with beta -> 0; (i) c0 Kd + Kp > c0^2 follows from it (c0 < Kd, Kp > 0)
    if np.any(kd <= c):
        raise ValueError(f'c0 {c} violates condition (iii) of 13.2.5, 2 (c1 Kd - c0) > beta '
                         f'> 0: it needs c0 < Kd = 2 zeta wn = {kd.tolist()}')
    return np.diag(kp), np.diag(kd), c


def _box(M, D, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of theta: [lo, hi] times the nominal value (ordered for a negative one);
    ValueError when a corner of the box makes M^ or sym(D^) indefinite."""
    p = model_parameters(M, D)
    a, b = lo * p, hi * p
    lower, upper = np.minimum(a, b), np.maximum(a, b)
    # M^ = [[M11, 0, 0], [0, M22, M23], [0, M23, M33]]: positive definite over the box iff
    # the smallest M11, M22, M33 are positive and min M22 min M33 > max M23^2
    m23 = max(abs(lower[2]), abs(upper[2]))
    if lower[0] <= 0 or lower[1] <= 0 or lower[3] <= 0 or lower[1] * lower[3] <= m23 ** 2:
        raise ValueError(f'bounds [{lo}, {hi}] let the mass estimate lose positive '
                         'definiteness (M22 M33 > M23^2 fails at a corner of the box)')
    # sym(D^) positive semi-definite: D11, D22, D33 >= 0, D22 D33 >= ((D23 + D32) / 2)^2
    # at the worst corner
    d_off = max(abs(lower[6] + lower[7]), abs(upper[6] + upper[7]),
                abs(lower[6] + upper[7]), abs(upper[6] + lower[7])) / 2.0
    if lower[4] < 0 or lower[5] < 0 or lower[8] < 0 or lower[5] * lower[8] < d_off ** 2:
        raise ValueError(f'bounds [{lo}, {hi}] let the damping estimate lose positive '
                         'semi-definiteness (D22 D33 >= ((D23 + D32) / 2)^2 fails at a '
                         'corner of the box)')
    return lower, upper


def _bounds(bounds) -> tuple[float, float]:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'bounds must be two numbers, got {bounds!r}') from None
    if b.shape != (2,) or not np.all(np.isfinite(b)):
        raise ValueError(f'bounds must be two finite numbers [lo, hi], got {bounds!r}')
    lo, hi = float(b[0]), float(b[1])
    if not (0.0 < lo <= 1.0 <= hi) or lo == hi:
        raise ValueError(f'bounds [{lo}, {hi}] must satisfy 0 < lo <= 1 <= hi, lo < hi '
                         '(the nominal model inside the box)')
    return lo, hi


def _gamma(gamma) -> np.ndarray:
    try:
        g = np.asarray(gamma, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'gamma must be 4 numbers, got {gamma!r}') from None
    if g.shape != (4,) or not np.all(np.isfinite(g)) or np.any(g < 0):
        raise ValueError('gamma must be 4 finite non-negative gains (mass, linear damping, '
                         f'nonlinear damping, disturbance), got {gamma!r}')
    return g


class AdaptiveFLLaw(DPLaw):
    """MIMO adaptive feedback linearization, (13.213)-(13.226); see the module docstring.

    Parameters
    ----------
    M, D : (3, 3) array_like
        Nominal vessel model: the initial estimates and the centre of the projection box.
    wn, zeta : float or (3,)
        Natural frequency (rad/s) and damping per DOF of (13.219) with exact parameters.
    c0 : float
        c_0 of (13.226) (1/s), c_1 = 1 s.
    gamma : (4,)
        Group adaptation gains (mass, linear damping, nonlinear damping, disturbance).
    bounds : (2,)
        [lo, hi]: the model estimates stay within lo..hi times their nominal value.
    damping : callable nu -> D(nu) nu, optional
        Nominal damping (e.g. ``vessel.damping``); its nonlinear part is the k_nl column.
    tau_max : (3,) optional
        Per-DOF saturation; it also bounds w^ (horizontal: the larger of X and Y).
    feedforward : bool
        Acceleration feedforward eta_d_ddot in (13.218).

    Attributes
    ----------
    theta : numpy.ndarray
        The model estimates (:data:`THETA_NAMES`); ``z`` is w^ (:data:`DISTURBANCE_NAMES`).
    theta_lower, theta_upper : numpy.ndarray
        The projection box.
    """

    name = 'adaptive_fl'
    summary = 'adaptive feedback linearization, 13.213-13.224'
    PARAMS = ADAPTIVE_FL_PARAMS

    def __init__(self, M, D, wn=0.08, zeta=1.0, c0=0.04, gamma=(10.0, 100.0, 40.0, 0.2),
                 bounds=(0.4, 2.5), damping=None, tau_max=None, feedforward: bool = True):
        super().__init__(M, D, tau_max, feedforward)
        self.damping = damping
        self.nominal = model_parameters(self.M, self.D)
        self._design(wn, zeta, c0, gamma, bounds)
        self.theta = self.nominal.copy()

    def _design(self, wn, zeta, c0, gamma, bounds) -> None:
        """Gains, Gamma and the box, all checked before any is set."""
        Kp, Kd, c = adaptive_fl_gains(wn, zeta, c0)
        g = _gamma(gamma)
        lo, hi = _bounds(bounds)
        lower, upper = _box(self.M, self.D, lo, hi)
        m_row = np.diag(self.M)
        q = np.abs(self.nominal)
        G = np.array([g[_GROUP[i]] * q[i] ** 2 / m_row[_ROW[i]] for i in range(10)])
        G_w = g[3] * (W_SCALE_ACCEL * m_row) ** 2 / m_row
        self.Kp, self.Kd, self.c0 = Kp, Kd, c
        self.Gamma, self.Gamma_w = G, G_w
        self.theta_lower, self.theta_upper = lower, upper
        self.wn, self.zeta, self.gamma, self.bounds = wn, zeta, g, (lo, hi)

    @property
    def w_max(self) -> np.ndarray:
        """Bound of |w^| per component (N, N, N m): ``tau_max`` (inf without)."""
        if self.tau_max is None:
            return np.full(3, math.inf)
        h = max(self.tau_max[0], self.tau_max[1])
        return np.array([h, h, self.tau_max[2]])

    @classmethod
    def from_vessel(cls, vessel, **kw) -> 'AdaptiveFLLaw':
        """Nominal M, D and damping D(nu) nu of a vessel model."""
        kw.setdefault('damping', vessel.damping)
        return cls(vessel.M, vessel.D, **kw)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'AdaptiveFLLaw':
        """``adaptive_fl.wn``, ``.zeta``, ``.c0``, ``.gamma``, ``.bounds``."""
        kw = cls.common_kwargs(values)
        kw.update(wn=values['adaptive_fl.wn'], zeta=values['adaptive_fl.zeta'],
                  c0=values['adaptive_fl.c0'], gamma=values['adaptive_fl.gamma'],
                  bounds=values['adaptive_fl.bounds'])
        return cls.from_vessel(vessel, **kw)

    def params(self) -> dict:
        return {'Kp': self.Kp.copy(), 'Kd': self.Kd.copy(), 'c0': self.c0,
                'Gamma': self.Gamma.copy(), 'Gamma_w': self.Gamma_w.copy(), 'wn': self.wn,
                'zeta': self.zeta, 'gamma': self.gamma.copy(), 'bounds': self.bounds}

    def set_gains(self, wn=None, zeta=None, c0=None, gamma=None, bounds=None) -> None:
        """Re-design (all checked first; ValueError keeps the old design); the estimates
        are kept, clipped into a new box."""
        self._design(self.wn if wn is None else wn, self.zeta if zeta is None else zeta,
                     self.c0 if c0 is None else c0, self.gamma if gamma is None else gamma,
                     self.bounds if bounds is None else bounds)
        self.theta = np.clip(self.theta, self.theta_lower, self.theta_upper)

    def continue_from(self, old: DPLaw, psi: float) -> None:
        """Keep the integral force (w^) and, from an adaptive_fl, the model estimates."""
        super().continue_from(old, psi)
        self.z = np.clip(self.z, -self.w_max, self.w_max)
        if isinstance(old, AdaptiveFLLaw):
            self.theta = np.clip(old.theta, self.theta_lower, self.theta_upper)

    def reset(self) -> None:
        """Clear w^ and restart the model estimates from the nominal model."""
        super().reset()
        self.theta = self.nominal.copy()

    def _integral_map(self, psi: float) -> np.ndarray:
        # n^ contains -R^T w^: the integral force in BODY
        return -Rz(psi).T

    def estimates(self) -> dict[str, float]:
        """The estimates by name (:data:`THETA_NAMES`, then :data:`DISTURBANCE_NAMES`)."""
        out = {n: float(v) for n, v in zip(THETA_NAMES, self.theta)}
        out.update({n: float(v) for n, v in zip(DISTURBANCE_NAMES, self.z)})
        return out

    def at_bound(self) -> list[str]:
        """Names of the estimates on their projection bound."""
        names = [n for n, v, a, b in zip(THETA_NAMES, self.theta, self.theta_lower,
                                         self.theta_upper) if a != b and v in (a, b)]
        return names + [n for n, v, m in zip(DISTURBANCE_NAMES, self.z, self.w_max)
                        if abs(v) >= m]

    def diagnostics(self) -> dict[str, str]:
        """Key/values for ``/diagnostics``: each estimate, and which sit on their bound."""
        out = {}
        for n, v, p in zip(THETA_NAMES, self.theta, self.nominal):
            ratio = f' ({v / p:.3f} x nominal)' if p != 0.0 else ''
            out[f'{self.name}.{n}'] = f'{v:.5g}{ratio}'
        for n, v in zip(DISTURBANCE_NAMES, self.z):
            out[f'{self.name}.{n}'] = f'{v:.4g}'
        out[f'{self.name}.at_bound'] = ', '.join(self.at_bound()) or 'none'
        return out

    def _d_nl(self, nu: np.ndarray) -> np.ndarray | None:
        """Nominal nonlinear damping D(nu) nu - D nu, or None."""
        return None if self.damping is None else self.damping(nu) - self.D @ nu

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        R, e, e_dot, acc = self._ned_tracking(eta, nu, eta_d, eta_d_dot, eta_d_ddot)
        a_n = acc - self.Kd @ e_dot - self.Kp @ e                        # (13.218)
        a_b = R.T @ a_n - _S(nu[2]) @ nu                                 # (13.193)
        Phi = regressor(a_b, nu, self._d_nl(nu))
        W = -R.T                                    # the columns of w in Phi (NED force)
        tau = Phi @ self.theta + W @ self.z                              # (13.213)
        tau += self._feedforward(R, np.zeros(3), np.zeros(3), bias, tau_wind, tau_ff)
        tau_sat, excess = self._saturate(tau)
        theta_new, z_new = self.theta, self.z
        if not np.any(excess != 0.0):
            Jy = R.T @ (self.c0 * e + e_dot)          # J^-1 y, (13.224)-(13.226), c1 = 1 s
            theta_new = np.clip(self.theta - dt * self.Gamma * (Phi.T @ Jy),
                                self.theta_lower, self.theta_upper)
            z_new = np.clip(self.z - dt * self.Gamma_w * (W.T @ Jy), -self.w_max,
                            self.w_max)

        def commit():
            self.theta, self.z = theta_new, z_new
            self.saturated = excess != 0.0
        return tau_sat, commit
