"""Nonlinear DP laws of Fossen (2011) §13.3.7-13.3.10 with the interface of :class:`DPLaw`.

- :class:`PDBiasLaw` ``pd_bias``: PD with observer bias compensation (13.451)-(13.452), no
  integral term; the nonlinear separation principle of §13.3.9 with the passive observer.
- :class:`BacksteppingLaw` ``backstepping``: 3-DOF vectorial backstepping (13.391)-(13.410)
  for trajectory tracking; optional integral action by constant parameter adaptation (§13.3.4).
- :class:`BacksteppingAccelLaw` ``backstepping_accel``: the same with acceleration feedback
  (13.414)-(13.439), H = M + K_m made symmetric by the choice (13.422) of K_m.
- :class:`WOPCLaw` ``wopc``: weather-optimal position control (13.466)-(13.529): polar
  coordinates about a moving circle centre, adaptive F_e (13.505), circle-centre update
  (13.523), control law (13.525), with a guard on rho_min.

Gains default to pole placement of the error dynamics per DOF: with e = eta - eta_d and
s = e_dot + Lambda e, backstepping gives m (e'' + lambda e') + (d + k_d) s + k_p e = 0, i.e.
m e'' + (m lambda + d + k_d) e' + ((d + k_d) lambda + k_p) e = 0, so

    k_d = m (2 zeta w_n - lambda) - d,    k_p = m (w_n^2 - 2 zeta w_n lambda + lambda^2)

places both poles at natural frequency w_n and damping zeta (m the horizontal mass
max(M11, M22) in North and East, so that the NED gains do not depend on the heading, and M33
in yaw; lambda = lambda_ratio w_n). Pure numpy, no ROS. The laws declare their node
parameters (``backstepping.*``, ``wopc.*``; ``pd_bias`` shares ``pid.*``) and are registered
in :mod:`marine_gnc.control.dp.registry`.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.dp.base import DPLaw, _positive, _S, _vec3, gain_matrix, gain_param
from marine_gnc.control.dp.pid import PIDLaw
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.core.params import ParamSpec, n_values

#: ``backstepping.*``: backstepping (13.406) and acceleration feedback (13.439)
BACKSTEPPING_PARAMS = (
    ParamSpec('backstepping.wn', [0.08, 0.08, 0.08],
              'backstepping closed-loop natural frequency per DOF (rad/s)',
              validator=n_values((3,), positive=True)),
    ParamSpec('backstepping.zeta', [1.0, 1.0, 1.0], 'backstepping relative damping per DOF',
              validator=n_values((3,), positive=True)),
    ParamSpec('backstepping.lambda_ratio', 0.5, 'Lambda = lambda_ratio wn (13.391)',
              lo=0.01, hi=0.99),
    ParamSpec('backstepping.adaptive', False,
              'integral action by constant parameter adaptation (13.3.4)'),
    ParamSpec('backstepping.adaptation_ratio', 0.1,
              'adaptation gain Gamma = ratio Kp wn / lambda', lo=0.0, hi=10.0),
    ParamSpec('backstepping.delta_k', [0.0, 0.0],
              'backstepping_accel dK11, dK22 (kg) of (13.422); zeros = M22 each',
              validator=n_values((2,), nonneg=True)),
    ParamSpec('backstepping.accel_filter', 1.0,
              'backstepping_accel: time constant (s) of the derivative of nu used as nu_dot',
              lo=0.01, hi=100.0),
)

#: ``wopc.*``: weather-optimal position control (13.466)-(13.529)
WOPC_PARAMS = (
    ParamSpec('wopc.radius', 20.0, 'WOPC circle radius rho_d (m), > rho_min', lo=0.1, hi=1e4),
    ParamSpec('wopc.rho_min', 2.0, 'WOPC smallest radius (m): centre re-placed below it',
              lo=0.01, hi=1e4),
    ParamSpec('wopc.wn', [0.08, 0.08, 0.08],
              'WOPC natural frequency [radius, -, heading] (rad/s)',
              validator=n_values((3,), positive=True)),
    ParamSpec('wopc.tangential_damping', 0.06, 'WOPC damping along the arc (1/s)',
              lo=1e-4, hi=10.0),
    ParamSpec('wopc.k0', 0.1, 'WOPC circle-centre gain k0 (1/s) of (13.523)', lo=1e-4, hi=10.0),
    ParamSpec('wopc.kp0', 0.0, 'WOPC position-error weight (N/m); 0 = 0.002 M22',
              lo=0.0, hi=1e12),
    ParamSpec('wopc.sigma_ratio', 0.1, 'WOPC F_e adaptation gain ratio (13.505)',
              lo=0.0, hi=10.0),
)


def backstepping_gains(M, D, wn=0.08, zeta=1.0, lambda_ratio=0.5):
    """(Kp, Kd, Lambda) placing the backstepping error poles (see the module docstring).

    Raises ValueError when lambda_ratio is not in (0, 1) or a gain would not be positive
    (k_d <= 0 when the damping d exceeds m (2 zeta w_n - lambda)).
    """
    M = np.asarray(M, dtype=float)
    D = np.asarray(D, dtype=float)
    wn = _vec3('wn', wn, positive=True)
    zeta = _vec3('zeta', zeta, positive=True)
    lr = _positive('lambda_ratio', lambda_ratio)
    if lr >= 1.0:
        raise ValueError(f'lambda_ratio must be < 1, got {lr}')
    m_h = max(M[0, 0], M[1, 1])
    d_h = min(D[0, 0], D[1, 1])
    m = np.array([m_h, m_h, M[2, 2]])
    d = np.array([d_h, d_h, D[2, 2]])
    lam = lr * wn
    kd = m * (2.0 * zeta * wn - lam) - d
    kp = m * (wn * wn - 2.0 * zeta * wn * lam + lam * lam)
    if np.any(kd <= 0) or np.any(kp <= 0):
        raise ValueError(f'backstepping pole placement gives non-positive gains '
                         f'(kp {kp.tolist()}, kd {kd.tolist()}): raise wn or zeta')
    return np.diag(kp), np.diag(kd), np.diag(lam)


class PDBiasLaw(PIDLaw):
    """PD with bias compensation, (13.451)-(13.452): no integral action.

        tau = -R^T(psi) K_p (eta_hat - eta_d) - K_d (nu_hat - nu_d) - R^T(psi) b_hat

    plus the reference feedforward of :class:`PIDLaw` when ``feedforward``. The bias must
    come from an observer (``bias``); without it the law is a plain PD with an offset.
    Default gains: pole placement (Kp = M wn^2, Kd = 2 zeta wn M - D).
    """

    name = 'pd_bias'
    summary = 'PD + bias, 13.451'
    requires_bias = True

    def __init__(self, M, D, Kp=None, Kd=None, wn=0.08, zeta=1.0, tau_max=None,
                 feedforward: bool = True):
        super().__init__(M, D, Kp=Kp, Kd=Kd, Ki=np.zeros((3, 3)), wn=wn, zeta=zeta,
                         ki_ratio=0.0, tau_max=tau_max, feedforward=feedforward)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'PDBiasLaw':
        """``pid.wn``, ``pid.zeta``, ``pid.kp``, ``pid.kd`` (the PID group, no Ki)."""
        v = values
        kw = cls.common_kwargs(v)
        kw.update(wn=v['pid.wn'], zeta=v['pid.zeta'], Kp=gain_param(v['pid.kp']),
                  Kd=gain_param(v['pid.kd']))
        return cls.from_vessel(vessel, **kw)

    def set_gains(self, Kp=None, Kd=None, Ki=None, wn=None, zeta=None, ki_ratio=None) -> None:
        """As :meth:`PIDLaw.set_gains` with Ki kept zero."""
        if Ki is not None and np.any(np.asarray(Ki, dtype=float)):
            raise ValueError('pd_bias has no integral action (Ki must be zero); use pid')
        super().set_gains(Kp=Kp, Kd=Kd, Ki=np.zeros((3, 3)), wn=wn, zeta=zeta, ki_ratio=0.0)


class BacksteppingLaw(DPLaw):
    """3-DOF vectorial backstepping for trajectory tracking, (13.391)-(13.410).

        eta_tilde = eta - eta_d,  eta_r_dot = eta_d_dot - Lambda eta_tilde     (13.391)
        nu_r = R^T eta_r_dot,  s = eta_dot - eta_r_dot                         (13.392)-(13.393)
        tau = M nu_r_dot + C(nu) nu_r + D nu_r - R^T K_p eta_tilde - R^T K_d s  (13.406)

    with nu_r_dot = -S(r) R^T eta_r_dot + R^T (eta_d_ddot - Lambda (R nu - eta_d_dot)).
    The reference must be smooth: eta_d_dot and eta_d_ddot are required (ValueError without).

    Integral action (``adaptive``) by constant parameter adaptation (§13.3.4, (13.317)-
    (13.319) in vector form): a constant NED disturbance w enters as R^T w; with
    tau += -R^T w_hat and w_hat_dot = Gamma s the Lyapunov function V_2 + 1/2 w~^T Gamma^-1 w~
    has V_dot = -s^T (D* + K_d) s - eta~^T K_p Lambda eta~ (UGAS). w_hat is the integral
    state ``z`` (NED), frozen while saturated (anti-windup).

    Parameters
    ----------
    M, D : (3, 3)
    Kp, Kd, Lambda : gains (scalar, 3 diagonal or 3x3; positive definite); defaults by
        :func:`backstepping_gains` from ``wn``, ``zeta``, ``lambda_ratio``.
    adaptive : bool
        Integral action by adaptation (default False: PD backstepping).
    Gamma : adaptation gain (positive definite); default
        ``adaptation_ratio`` * Kp * wn / lambda (the integral pole a decade below wn).
    coriolis : callable nu -> C(nu) (3x3), optional (e.g. ``vessel.C``); default none.
    damping : callable nu -> damping force, optional (e.g. ``vessel.damping``, linear plus
        quadratic drag); D(nu) nu_r is taken as damping(nu_r) (equal when nu = nu_r, the
        difference is absorbed by the s feedback); default D nu_r.
    tau_max : (3,) optional per-DOF saturation.
    """

    name = 'backstepping'
    summary = '13.406'
    PARAMS = BACKSTEPPING_PARAMS

    def __init__(self, M, D, Kp=None, Kd=None, Lambda=None, wn=0.08, zeta=1.0,
                 lambda_ratio=0.5, adaptive: bool = False, Gamma=None,
                 adaptation_ratio: float = 0.1, coriolis=None, damping=None, tau_max=None,
                 feedforward: bool = True):
        super().__init__(M, D, tau_max, feedforward)
        self.coriolis = coriolis
        self.damping = damping
        self.adaptive = bool(adaptive)
        self._design(self._inertia(), Kp, Kd, Lambda, wn, zeta, lambda_ratio, Gamma,
                     adaptation_ratio)

    def _inertia(self) -> np.ndarray:
        return self.M

    def _design(self, Hm, Kp, Kd, Lambda, wn, zeta, lambda_ratio, Gamma, adaptation_ratio):
        Kp0, Kd0, L0 = backstepping_gains(Hm, self.D, wn, zeta, lambda_ratio)
        Kp = Kp0 if Kp is None else gain_matrix('Kp', Kp)
        Kd = Kd0 if Kd is None else gain_matrix('Kd', Kd)
        Lam = L0 if Lambda is None else gain_matrix('Lambda', Lambda)
        if not np.allclose(Lam, np.diag(np.diag(Lam))):
            raise ValueError('Lambda must be diagonal (13.391)')
        ar = float(adaptation_ratio)
        if not (math.isfinite(ar) and ar >= 0):
            raise ValueError(f'adaptation_ratio must be finite and >= 0, got {adaptation_ratio}')
        wn_v = _vec3('wn', wn, positive=True)
        G = (ar * Kp @ np.diag(wn_v) @ np.linalg.inv(Lam)) if Gamma is None \
            else gain_matrix('Gamma', Gamma)
        if self.adaptive:
            gain_matrix('Gamma', G)
        self.Kp, self.Kd, self.Lambda, self.Gamma = Kp, Kd, Lam, G
        self.wn, self.zeta, self.lambda_ratio = wn, zeta, lambda_ratio
        self.adaptation_ratio = ar

    @classmethod
    def from_vessel(cls, vessel, **kw):
        """Build with M, D, C(nu) and the damping of a vessel model."""
        kw.setdefault('coriolis', vessel.C)
        kw.setdefault('damping', vessel.damping)
        return cls(vessel.M, vessel.D, **kw)

    @classmethod
    def _backstepping_kwargs(cls, v: dict) -> dict:
        kw = cls.common_kwargs(v)
        kw.update(wn=v['backstepping.wn'], zeta=v['backstepping.zeta'],
                  lambda_ratio=v['backstepping.lambda_ratio'],
                  adaptive=v['backstepping.adaptive'],
                  adaptation_ratio=v['backstepping.adaptation_ratio'])
        return kw

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'BacksteppingLaw':
        """``backstepping.wn``/``zeta``/``lambda_ratio``/``adaptive``/``adaptation_ratio``."""
        return cls.from_vessel(vessel, **cls._backstepping_kwargs(values))

    def params(self) -> dict:
        return {'Kp': self.Kp.copy(), 'Kd': self.Kd.copy(), 'Lambda': self.Lambda.copy(),
                'Gamma': self.Gamma.copy(), 'adaptive': self.adaptive, 'wn': self.wn,
                'zeta': self.zeta, 'lambda_ratio': self.lambda_ratio}

    def set_gains(self, Kp=None, Kd=None, Lambda=None, wn=None, zeta=None, lambda_ratio=None,
                  Gamma=None, adaptation_ratio=None, adaptive=None) -> None:
        """Re-design (all checked first; ValueError keeps the old gains)."""
        old = (self.Kp, self.Kd, self.Lambda, self.Gamma, self.wn, self.zeta,
               self.lambda_ratio, self.adaptation_ratio, self.adaptive)
        try:
            if adaptive is not None:
                self.adaptive = bool(adaptive)
            repl = wn is not None or zeta is not None or lambda_ratio is not None
            self._design(self._inertia(),
                         Kp if Kp is not None else (None if repl else self.Kp),
                         Kd if Kd is not None else (None if repl else self.Kd),
                         Lambda if Lambda is not None else (None if repl else self.Lambda),
                         self.wn if wn is None else wn, self.zeta if zeta is None else zeta,
                         self.lambda_ratio if lambda_ratio is None else lambda_ratio,
                         Gamma, self.adaptation_ratio if adaptation_ratio is None
                         else adaptation_ratio)
        except ValueError:
            (self.Kp, self.Kd, self.Lambda, self.Gamma, self.wn, self.zeta,
             self.lambda_ratio, self.adaptation_ratio, self.adaptive) = old
            raise

    def _integral_map(self, psi: float) -> np.ndarray:
        return -Rz(psi).T

    def update(self, eta, nu, eta_d, eta_d_dot=None, eta_d_ddot=None, dt: float = 0.1,
               bias=None, tau_wind=None, tau_ff=None, nu_dot=None) -> np.ndarray:
        """One step (see :meth:`DPLaw.update`); eta_d_dot and eta_d_ddot are required."""
        if eta_d_dot is None or eta_d_ddot is None:
            raise ValueError(f'{self.name} tracks a smooth trajectory: eta_d_dot and '
                             'eta_d_ddot are required (e.g. from ReferenceModel3)')
        self._nu_dot = nu_dot
        return super().update(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind,
                              tau_ff)

    def _reference(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot):
        """eta_tilde, R, nu_r, nu_r_dot and s of (13.391)-(13.393)."""
        R = Rz(eta[2])
        e = eta - eta_d
        e[2] = ssa(e[2])
        eta_dot = R @ nu
        eta_r_dot = eta_d_dot - self.Lambda @ e
        eta_r_ddot = eta_d_ddot - self.Lambda @ (eta_dot - eta_d_dot)
        nu_r = R.T @ eta_r_dot
        nu_r_dot = -_S(nu[2]) @ nu_r + R.T @ eta_r_ddot
        s = eta_dot - eta_r_dot
        return e, R, nu_r, nu_r_dot, s

    def _damp(self, nu_r) -> np.ndarray:
        return self.D @ nu_r if self.damping is None else self.damping(nu_r)

    def _model_terms(self, nu, nu_r, nu_r_dot) -> np.ndarray:
        C = self.coriolis(nu) if self.coriolis is not None else np.zeros((3, 3))
        return self.M @ nu_r_dot + C @ nu_r + self._damp(nu_r)

    def _extra(self, nu, dt) -> tuple[np.ndarray, object]:
        """Further terms of the law (acceleration feedback) and their commit; none here."""
        return np.zeros(3), None

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        e, R, nu_r, nu_r_dot, s = self._reference(eta, nu, eta_d, eta_d_dot, eta_d_ddot)
        tau = self._model_terms(nu, nu_r, nu_r_dot) - R.T @ (self.Kp @ e + self.Kd @ s)
        if self.adaptive:
            tau -= R.T @ self.z
        # the reference feedforward is inside nu_r_dot already: bias/wind/external only
        tau += self._feedforward(R, np.zeros(3), np.zeros(3), bias, tau_wind, tau_ff)
        extra, commit_extra = self._extra(nu, dt)
        tau, excess = self._saturate(tau + extra)
        z_new = self.z
        if self.adaptive:
            # w_hat_dot = Gamma s (integrated like the PID integrator, conditional)
            z_new = self._integrate(self.z, self.Gamma @ s, dt, -R.T, excess)
            z_new = self._clamp_integral(z_new, np.eye(3), self.tau_max)

        def commit():
            self.z = z_new
            self.saturated = excess != 0.0
            if commit_extra is not None:
                commit_extra()
        return tau, commit


class BacksteppingAccelLaw(BacksteppingLaw):
    """Backstepping with acceleration feedback, (13.414)-(13.439).

        tau    = tau_PD - K_m nu_dot - C_m(nu) nu                                  (13.414)
        tau_PD = H nu_r_dot + C_H(nu) nu_r + D nu_r - R^T (K_p eta~ + K_d s)        (13.439)
        H = M + K_m,  C_H = C + C_m                                    (13.417)-(13.418)

    K_m by (13.422): K_11 = X_udot + dK_11, K_22 = Y_vdot + dK_22, K_32 = N_vdot - Y_rdot, so
    that H = [[m + dK_11, 0, 0], [0, m + dK_22, m x_g - Y_rdot], [0, m x_g - Y_rdot,
    I_z - N_rdot]] (13.423) is symmetric: here K_m = H - M with M = M_RB + M_A. C_m(nu) is
    (13.416). The default gains are placed on H, so the closed loop has the same poles as the
    plain law while a force disturbance meets the inertia H instead of M (its effect is
    reduced by about M/H).

    Parameters
    ----------
    M_RB : (3, 3)
        Rigid-body inertia (m = M_RB[0, 0]).
    delta_k : (2,)
        dK_11, dK_22 (kg); default both equal to M22 so that H11 = H22 (heading-independent
        tuning, §13.3.8).
    accel_filter : float
        Time constant (s) of the filtered derivative of nu used when no acceleration
        measurement ``nu_dot`` is given to :meth:`update`.
    Other parameters as :class:`BacksteppingLaw`.
    """

    name = 'backstepping_accel'
    summary = '13.414-13.439'

    def __init__(self, M, D, M_RB, delta_k=None, accel_filter: float = 1.0, **kw):
        M = np.asarray(M, dtype=float)
        M_RB = np.asarray(M_RB, dtype=float)
        if M_RB.shape != (3, 3) or not np.all(np.isfinite(M_RB)):
            raise ValueError('M_RB must be a finite 3x3 matrix')
        dk = np.full(2, M[1, 1]) if delta_k is None else np.asarray(delta_k, dtype=float)
        if dk.shape != (2,) or not np.all(np.isfinite(dk)):
            raise ValueError(f'delta_k must be 2 finite values (dK11, dK22), got {delta_k!r}')
        m = M_RB[0, 0]
        H = np.array([[m + dk[0], 0.0, 0.0],
                      [0.0, m + dk[1], M[1, 2]],
                      [0.0, M[1, 2], M[2, 2]]])                       # (13.423)
        if np.linalg.eigvalsh(H).min() <= 0:
            raise ValueError(f'H = M + K_m must be positive definite; delta_k {dk.tolist()} '
                             'too negative')
        self.H = H
        self.K_m = H - M                                                # (13.422)
        self.delta_k = dk
        self.accel_filter = _positive('accel_filter', accel_filter)
        self._nu_prev = None
        self._nu_dot_f = np.zeros(3)
        super().__init__(M, D, **kw)

    def _inertia(self) -> np.ndarray:
        return self.H

    @classmethod
    def from_vessel(cls, vessel, **kw):
        kw.setdefault('coriolis', vessel.C)
        kw.setdefault('damping', vessel.damping)
        return cls(vessel.M, vessel.D, vessel.M_RB, **kw)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'BacksteppingAccelLaw':
        """The backstepping group plus ``delta_k`` (zeros = M22 each) and ``accel_filter``."""
        v = values
        kw = cls._backstepping_kwargs(v)
        kw.update(delta_k=gain_param(v['backstepping.delta_k']),
                  accel_filter=v['backstepping.accel_filter'])
        return cls.from_vessel(vessel, **kw)

    def params(self) -> dict:
        out = super().params()
        out.update({'delta_k': self.delta_k.copy(), 'H': self.H.copy(),
                    'K_m': self.K_m.copy(), 'accel_filter': self.accel_filter})
        return out

    def reset(self) -> None:
        super().reset()
        self._nu_prev = None
        self._nu_dot_f = np.zeros(3)

    def C_m(self, nu) -> np.ndarray:
        """(13.416) from the entries of K_m."""
        K = self.K_m
        u, v = nu[0], nu[1]
        a = K[1, 0] * u + K[1, 1] * v
        b = K[0, 0] * u + K[0, 1] * v
        return np.array([[0.0, 0.0, -a], [0.0, 0.0, b], [a, -b, 0.0]])

    def _model_terms(self, nu, nu_r, nu_r_dot) -> np.ndarray:
        C = self.coriolis(nu) if self.coriolis is not None else np.zeros((3, 3))
        return self.H @ nu_r_dot + (C + self.C_m(nu)) @ nu_r + self._damp(nu_r)

    def _extra(self, nu, dt):
        """-K_m nu_dot - C_m(nu) nu of (13.414); nu_dot measured or a filtered derivative."""
        nd = getattr(self, '_nu_dot', None)
        if nd is None:
            if self._nu_prev is None:
                f = np.zeros(3)
            else:
                a = math.exp(-dt / self.accel_filter)
                f = a * self._nu_dot_f + (1.0 - a) * (nu - self._nu_prev) / dt
        else:
            f = _vec3('nu_dot', nd)

        def commit():
            self._nu_prev = nu.copy()
            self._nu_dot_f = f
        return -self.K_m @ f - self.C_m(nu) @ nu, commit


class WOPCLaw(DPLaw):
    """Weather-optimal position control (Fossen & Strand 2001), (13.466)-(13.529).

    Polar coordinates about a circle centre p_0: rho, gamma (13.469), x = [rho, gamma, psi],
    x_dot = T(x) nu - T R^T(psi) L p0_dot (13.475), T = H^-1(rho) R^T(gamma - psi) (13.476).
    Objectives rho_d constant, gamma_d_dot = 0, psi_d = gamma + pi (13.484): the bow points to
    the centre, the vessel is free on the arc (k_p2 = lambda_2 = 0, (13.510)) and swings like
    a pendulum until the mean environmental force acts along the bow (psi -> beta_e).

        z_1 = x - x_d (z_12 = 0), x_r_dot = -Lambda z_1, z_2 = x_dot - x_r_dot  (13.485)-(13.486)
        tau = T^T (M_x x_r_ddot + C_x x_r_dot + D_x x_r_dot - K_p z_1 - K_d z_2) - q
              - phi F_e_hat - k_p0 T^T H^T R^T(gamma) L p_tilde                     (13.525)
        F_e_hat_dot = sigma phi^T T^-1 z_2,  phi = [-1, 0, 0]^T                      (13.505)
        p0_dot = p_d_dot - L^T R(gamma) H(rho) x_r_dot - k_0 p_tilde                (13.523)

    Implemented with the identity T^T (M_x x_r_ddot + C_x x_r_dot + D_x x_r_dot) - q =
    M nu_r_dot + (C + D) nu_r for nu_r = T^-1 x_r_dot + R^T L p0_dot (the body velocity of
    the reference including the moving centre), which needs no T_dot; T^T H^T R^T(gamma) =
    R^T(psi) so the cross-term cancellation is the body-frame spring k_p0 R^T p_tilde. k_p0
    (N/m) weights V_p = k_p0/2 p~^T p~ against V_3r (the book uses a unit weight in normalized
    units). p0_ddot is (13.529).

    The estimated bias is deliberately not fed forward: the law needs no environmental
    sensor or estimate, the weather force itself turns the bow (a bias feedforward would
    cancel the pendulum). Guard: when rho falls below ``rho_min`` (the polar transformation is
    singular at rho = 0) the centre is put back ahead of the bow at rho_d (counted in
    ``guard_resets``).

    Parameters
    ----------
    M, D : (3, 3)
    radius : float
        rho_d (m), > rho_min.
    rho_min : float
        Smallest admissible radius (m), > 0.
    wn, zeta : radial and heading pole placement (index 0 radial/surge, 2 heading; 1 unused).
    tangential_damping : float
        k_d2 / (rho_d^2 M22) (1/s): damping of the motion along the arc.
    k0 : float
        Circle-centre gain (1/s) of (13.523).
    kp0 : float
        Weight of the position error (N/m); default 0.002 M22: with tangential_damping
        0.06 the position spring sqrt(kp0 / M22) = 0.045 rad/s is damped about 0.7 (0.01 M22
        with 0.03 oscillated with the real allocation: azimuth slew limits).
    sigma_ratio : float
        sigma = sigma_ratio kp1 wn / lambda (adaptation gain of (13.505), N/m).
    F_e0 : float
        Initial F_e_hat (N).
    """

    name = 'wopc'
    #: steers the heading itself (into the weather); see DPControlLoop.apply
    owns_heading = True
    summary = 'weather-optimal, 13.525'
    PARAMS = WOPC_PARAMS
    requires_bias = False

    def __init__(self, M, D, radius=20.0, rho_min=2.0, wn=(0.08, 0.08, 0.08), zeta=1.0,
                 lambda_ratio=0.5, tangential_damping=0.06, k0=0.1, kp0=None,
                 sigma_ratio=0.1, F_e0=0.0, coriolis=None, tau_max=None,
                 feedforward: bool = True):
        super().__init__(M, D, tau_max, feedforward)
        self.coriolis = coriolis
        self.guard_resets = 0
        self.configure(radius=radius, rho_min=rho_min, wn=wn, zeta=zeta,
                       lambda_ratio=lambda_ratio, tangential_damping=tangential_damping,
                       k0=k0, kp0=kp0, sigma_ratio=sigma_ratio, F_e0=F_e0)
        self.reset()

    @classmethod
    def from_vessel(cls, vessel, **kw):
        kw.setdefault('coriolis', vessel.C)
        return cls(vessel.M, vessel.D, **kw)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'WOPCLaw':
        """``wopc.*`` (``wopc.kp0`` 0 = 0.002 M22)."""
        v = values
        kw = cls.common_kwargs(v)
        kw.update(radius=v['wopc.radius'], rho_min=v['wopc.rho_min'], wn=v['wopc.wn'],
                  tangential_damping=v['wopc.tangential_damping'], k0=v['wopc.k0'],
                  kp0=v['wopc.kp0'] or None, sigma_ratio=v['wopc.sigma_ratio'])
        return cls.from_vessel(vessel, **kw)

    def configure(self, radius=None, rho_min=None, wn=None, zeta=None, lambda_ratio=None,
                  tangential_damping=None, k0=None, kp0=None, sigma_ratio=None,
                  F_e0=None) -> None:
        """Design (all checked first); ValueError with the reason keeps the old design."""
        old = getattr(self, '_cfg', {})
        new = dict(old)
        for k, v in (('radius', radius), ('rho_min', rho_min), ('wn', wn), ('zeta', zeta),
                     ('lambda_ratio', lambda_ratio), ('tangential_damping', tangential_damping),
                     ('k0', k0), ('kp0', kp0), ('sigma_ratio', sigma_ratio), ('F_e0', F_e0)):
            if v is not None or k not in new:
                new[k] = v
        rho_d = _positive('radius', new['radius'])
        rho_min_ = _positive('rho_min', new['rho_min'])
        if rho_d <= rho_min_:
            raise ValueError(f'WOPC radius {rho_d} m must exceed rho_min {rho_min_} m (the '
                             'polar coordinates are singular at rho = 0)')
        wn_v = _vec3('wn', new['wn'], positive=True)
        z_v = _vec3('zeta', new['zeta'], positive=True)
        lr = _positive('lambda_ratio', new['lambda_ratio'])
        if lr >= 1.0:
            raise ValueError(f'lambda_ratio must be < 1, got {lr}')
        td = _positive('tangential_damping', new['tangential_damping'])
        k0_ = _positive('k0', new['k0'])
        M, D = self.M, self.D
        kp0_ = 0.002 * M[1, 1] if new['kp0'] is None else _positive('kp0', new['kp0'])
        sr = float(new['sigma_ratio'])
        if not (math.isfinite(sr) and sr >= 0):
            raise ValueError(f'sigma_ratio must be finite and >= 0, got {sr}')
        F0 = float(new['F_e0'] if new['F_e0'] is not None else 0.0)
        if not math.isfinite(F0):
            raise ValueError('F_e0 must be finite')
        m = np.array([M[0, 0], M[1, 1], M[2, 2]])
        d = np.array([D[0, 0], D[1, 1], D[2, 2]])
        lam = lr * wn_v
        kd = m * (2.0 * z_v * wn_v - lam) - d
        kp = m * (wn_v ** 2 - 2.0 * z_v * wn_v * lam + lam ** 2)
        kd[1] = td * rho_d ** 2 * M[1, 1]
        if kd[0] <= 0 or kd[2] <= 0 or kp[0] <= 0 or kp[2] <= 0:
            raise ValueError(f'WOPC gains not positive (kp {kp.tolist()}, kd {kd.tolist()}): '
                             'raise wn or zeta')
        Kp = np.diag([kp[0], 0.0, kp[2]])                # (13.510): k_p2 = 0
        Kd = np.diag(kd)
        Lam = np.diag([lam[0], 0.0, lam[2]])             # lambda_2 = 0
        gain_matrix('Kp', Kp, semidefinite=True)
        gain_matrix('Kd', Kd)
        self.rho_d, self.rho_min, self.k0, self.kp0 = rho_d, rho_min_, k0_, kp0_
        self.Kp, self.Kd, self.Lambda = Kp, Kd, Lam
        self.sigma = sr * kp[0] * wn_v[0] / lam[0]
        self.F_e0 = F0
        self._cfg = new

    set_gains = configure

    def params(self) -> dict:
        return dict(self._cfg, Kp=self.Kp.copy(), Kd=self.Kd.copy(),
                    Lambda=self.Lambda.copy(), sigma=self.sigma)

    def reset(self) -> None:
        super().reset()
        self.p0 = None                 # circle centre (N0, E0)
        self.p0_dot = np.zeros(2)
        self.z = np.array([getattr(self, 'F_e0', 0.0), 0.0, 0.0])   # [F_e_hat, 0, 0]
        self.last: dict = {}

    @property
    def F_e_hat(self) -> float:
        """The adaptive estimate of the mean environmental force (N)."""
        return float(self.z[0])

    def _integral_map(self, psi: float) -> np.ndarray:
        # -phi F_e_hat = [F_e_hat, 0, 0] in BODY
        return np.diag([1.0, 0.0, 0.0])

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        p, psi = eta[:2], eta[2]
        p_d, pd_dot, pd_ddot = eta_d[:2], eta_d_dot[:2], eta_d_ddot[:2]
        p0 = self.p0
        guard = 0
        if p0 is None or math.hypot(*(p - p0)) < self.rho_min:
            # start (or guard): centre ahead of the bow at rho_d, so that psi = gamma + pi
            p0 = p + self.rho_d * np.array([math.cos(psi), math.sin(psi)])
            guard = 0 if self.p0 is None else 1
        dp = p - p0
        rho = math.hypot(dp[0], dp[1])
        gamma = math.atan2(dp[1], dp[0])
        R_psi = Rz(psi)
        Rg = Rz(gamma)
        Hr = np.diag([1.0, rho, 1.0])
        T_inv = Rz(gamma - psi) @ Hr                      # T^-1 = R(gamma - psi) H(rho)
        T_T = Rz(gamma - psi) @ np.diag([1.0, 1.0 / rho, 1.0])   # T^T
        z1 = np.array([rho - self.rho_d, 0.0, ssa(psi - gamma - math.pi)])
        x_r_dot = -self.Lambda @ z1
        p_tilde = p - p_d
        # circle centre (13.523)
        p0_dot = pd_dot - (Rg @ Hr @ x_r_dot)[:2] - self.k0 * p_tilde
        Lp0 = np.array([p0_dot[0], p0_dot[1], 0.0])
        x_dot = np.linalg.solve(T_inv, nu - R_psi.T @ Lp0)          # (13.475)
        rho_dot, gamma_dot = x_dot[0], x_dot[1]
        z1_dot = np.array([rho_dot, 0.0, x_dot[2] - gamma_dot])
        x_r_ddot = -self.Lambda @ z1_dot
        z2 = x_dot - x_r_dot
        Hdot = np.diag([0.0, rho_dot, 0.0])
        p_dot = (R_psi @ nu)[:2]
        p0_ddot = (pd_ddot - self.k0 * (p_dot - pd_dot)
                   - (Rg @ Hr @ x_r_ddot + Rg @ _S(gamma_dot) @ Hr @ x_r_dot
                      + Rg @ Hdot @ x_r_dot)[:2])                    # (13.529)
        Lp0dd = np.array([p0_ddot[0], p0_ddot[1], 0.0])
        # nu_r and its derivative (reference body velocity incl. the moving centre)
        dT_inv = Rz(gamma - psi) @ (_S(gamma_dot - nu[2]) @ Hr + Hdot)
        nu_r = T_inv @ x_r_dot + R_psi.T @ Lp0
        nu_r_dot = (dT_inv @ x_r_dot + T_inv @ x_r_ddot + R_psi.T @ Lp0dd
                    - _S(nu[2]) @ R_psi.T @ Lp0)
        C = self.coriolis(nu) if self.coriolis is not None else np.zeros((3, 3))
        tau = (self.M @ nu_r_dot + (C + self.D) @ nu_r
               - T_T @ (self.Kp @ z1 + self.Kd @ z2)
               + np.array([self.z[0], 0.0, 0.0])                       # -phi F_e_hat
               - self.kp0 * (R_psi.T @ np.array([p_tilde[0], p_tilde[1], 0.0])))  # (13.525)
        if tau_wind is not None:
            tau = tau - tau_wind
        if tau_ff is not None:
            tau = tau + tau_ff
        tau, excess = self._saturate(tau)
        Fdot = -self.sigma * (T_inv @ z2)[0]                            # (13.505)
        F_new = self.z[0] + Fdot * dt
        if excess[0] != 0.0 and np.sign(Fdot) == np.sign(excess[0]):
            F_new = self.z[0]                                          # anti-windup
        if self.tau_max is not None:
            F_new = min(max(F_new, -self.tau_max[0]), self.tau_max[0])
        p0_new = p0 + p0_dot * dt
        info = {'rho': rho, 'gamma': gamma, 'p0': p0.copy(), 'z1': z1, 'z2': z2}

        def commit():
            self.p0 = p0_new
            self.p0_dot = p0_dot
            self.z = np.array([F_new, 0.0, 0.0])
            self.saturated = excess != 0.0
            self.guard_resets += guard
            self.last = info
        return tau, commit
