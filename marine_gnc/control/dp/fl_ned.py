"""``fl_ned``: MIMO feedback linearization in NED (position and attitude), Fossen §13.2.2.

With eta = [N, E, psi], eta_dot = J(eta) nu = R(psi) nu (13.186) and
M nu_dot + n(nu) = tau, n(nu) = C(nu) nu + D(nu) nu (13.187) (g(eta) = 0 at the surface),
the control law

    tau = M a^b + n(nu)                                                        (13.189)
    a^b = J^-1 (a^n - J_dot nu) = R^T(psi) a^n - S(r) nu                       (13.193)
    a^n = eta_d_ddot - K_d (eta_dot - eta_d_dot) - K_p eta~ - K_i int eta~ dt  (13.194)

(J_dot = R(psi) S(r), S(r) the skew matrix of the yaw rate, eta~ = eta - eta_d with the
heading error through ssa) gives eta_ddot = a^n (13.192), i.e. the linear, decoupled error
dynamics per DOF

    eta~'' + K_d eta~' + K_p eta~ + K_i int eta~ dt = 0                            (13.195)

Pole placement per DOF: K_p = w_n^2, K_d = 2 zeta w_n (the second-order response with
natural frequency w_n and damping zeta) and K_i = ki_ratio K_p w_n (integral action as the
``pid`` law). s^3 + 2 zeta w_n s^2 + w_n^2 s + ki_ratio w_n^3 is Hurwitz iff
ki_ratio < 2 zeta (Routh-Hurwitz K_d K_p > K_i); a design outside is refused.

The estimated bias b (NED, (13.448)) is fed forward as -R^T(psi) b like the other laws;
``feedforward`` false drops the acceleration feedforward eta_d_ddot of (13.194). The integral
is kept in NED (the constant disturbances are constant there), frozen while saturated when
integrating would push further into the limit, and its force clamped to ``tau_max``.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.dp.base import DPLaw, _S, _vec3
from marine_gnc.core.kinematics import Rz
from marine_gnc.core.params import ParamSpec, n_values

#: ``fl_ned.*``
FL_NED_PARAMS = (
    ParamSpec('fl_ned.wn', [0.08, 0.08, 0.08],
              'feedback linearization closed-loop natural frequency per DOF (rad/s)',
              validator=n_values((3,), positive=True)),
    ParamSpec('fl_ned.zeta', [1.0, 1.0, 1.0], 'feedback linearization relative damping per DOF',
              validator=n_values((3,), positive=True)),
    ParamSpec('fl_ned.ki_ratio', 0.1,
              'feedback linearization Ki = ki_ratio wn^3 (0: PD); must be < 2 zeta',
              lo=0.0, hi=10.0),
)


def fl_ned_gains(wn=0.08, zeta=1.0, ki_ratio=0.1):
    """(Kp, Kd, Ki) of (13.194) by pole placement of the error dynamics (13.195).

    Kp = diag(wn^2), Kd = diag(2 zeta wn), Ki = ki_ratio diag(wn^3).

    Raises
    ------
    ValueError
        wn or zeta not 3 positive values, ki_ratio negative or not finite, or
        ki_ratio >= 2 zeta in a DOF (the error dynamics would be unstable).
    """
    w = _vec3('wn', wn, positive=True)
    z = _vec3('zeta', zeta, positive=True)
    try:
        r = float(ki_ratio)
    except (TypeError, ValueError):
        raise ValueError(f'ki_ratio must be a number, got {ki_ratio!r}') from None
    if not (math.isfinite(r) and r >= 0):
        raise ValueError(f'ki_ratio must be finite and >= 0, got {ki_ratio}')
    if r > 0 and np.any(r >= 2.0 * z):
        raise ValueError(f'ki_ratio {r} makes the error dynamics (13.195) unstable: '
                         f'Routh-Hurwitz (Kd Kp > Ki) needs ki_ratio < 2 zeta = '
                         f'{(2.0 * z).tolist()}')
    return np.diag(w * w), np.diag(2.0 * z * w), np.diag(r * w ** 3)


class ModelFeedbackLaw(DPLaw):
    """Base of the feedback-linearizing laws tau = M a^b + n(nu) (``fl_ned``, ``fl_body``):
    the model's n(nu) = C(nu) nu + D(nu) nu of (13.180), (13.187) and the vessel it comes
    from.

    Parameters
    ----------
    coriolis : callable nu -> C(nu) (3x3), optional
        e.g. ``vessel.C``; default none.
    damping : callable nu -> D(nu) nu, optional
        e.g. ``vessel.damping`` (linear plus quadratic drag); default D nu.
    """

    def __init__(self, M, D, coriolis=None, damping=None, tau_max=None,
                 feedforward: bool = True):
        super().__init__(M, D, tau_max, feedforward)
        self.coriolis = coriolis
        self.damping = damping

    @classmethod
    def from_vessel(cls, vessel, **kw) -> 'ModelFeedbackLaw':
        """Build with M, D, C(nu) and the damping D(nu) nu of a vessel model."""
        kw.setdefault('coriolis', vessel.C)
        kw.setdefault('damping', vessel.damping)
        return cls(vessel.M, vessel.D, **kw)

    def _n(self, nu: np.ndarray) -> np.ndarray:
        """n(nu) = C(nu) nu + D(nu) nu of (13.180), (13.187)."""
        C = self.coriolis(nu) if self.coriolis is not None else np.zeros((3, 3))
        d = self.D @ nu if self.damping is None else self.damping(nu)
        return C @ nu + d


class FLNedLaw(ModelFeedbackLaw):
    """MIMO feedback linearization in NED, (13.189)-(13.194); see the module docstring.

    Parameters
    ----------
    M, D : (3, 3) array_like
        Vessel model (M = M_RB + M_A; D the linear damping, used when ``damping`` is None).
    wn, zeta : float or (3,)
        Designed natural frequency (rad/s) and damping per DOF of (13.195).
    ki_ratio : float
        Ki = ki_ratio wn^3 (0: no integral action); < 2 zeta.
    coriolis : callable nu -> C(nu) (3x3), optional
        e.g. ``vessel.C``; default none.
    damping : callable nu -> D(nu) nu, optional
        e.g. ``vessel.damping`` (linear plus quadratic drag); default D nu.
    tau_max : (3,) optional
        Per-DOF saturation.
    feedforward : bool
        Acceleration feedforward eta_d_ddot in (13.194).
    """

    name = 'fl_ned'
    summary = 'feedback linearization in NED, 13.189-13.194'
    PARAMS = FL_NED_PARAMS

    def __init__(self, M, D, wn=0.08, zeta=1.0, ki_ratio=0.1, coriolis=None, damping=None,
                 tau_max=None, feedforward: bool = True):
        super().__init__(M, D, coriolis, damping, tau_max, feedforward)
        self.Kp, self.Kd, self.Ki = fl_ned_gains(wn, zeta, ki_ratio)
        self.wn, self.zeta, self.ki_ratio = wn, zeta, float(ki_ratio)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'FLNedLaw':
        """``fl_ned.wn``, ``fl_ned.zeta``, ``fl_ned.ki_ratio``."""
        kw = cls.common_kwargs(values)
        kw.update(wn=values['fl_ned.wn'], zeta=values['fl_ned.zeta'],
                  ki_ratio=values['fl_ned.ki_ratio'])
        return cls.from_vessel(vessel, **kw)

    def params(self) -> dict:
        return {'Kp': self.Kp.copy(), 'Kd': self.Kd.copy(), 'Ki': self.Ki.copy(),
                'wn': self.wn, 'zeta': self.zeta, 'ki_ratio': self.ki_ratio}

    def set_gains(self, wn=None, zeta=None, ki_ratio=None) -> None:
        """Re-place the poles; ValueError keeps the old gains."""
        wn = self.wn if wn is None else wn
        zeta = self.zeta if zeta is None else zeta
        ki_ratio = self.ki_ratio if ki_ratio is None else ki_ratio
        self.Kp, self.Kd, self.Ki = fl_ned_gains(wn, zeta, ki_ratio)
        self.wn, self.zeta, self.ki_ratio = wn, zeta, float(ki_ratio)

    def _integral_map(self, psi: float) -> np.ndarray:
        # tau_i = M a^b_i, a^b_i = R^T (-K_i z)
        return -self.M @ Rz(psi).T @ self.Ki

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        R, e, e_dot, acc = self._ned_tracking(eta, nu, eta_d, eta_d_dot, eta_d_ddot)
        a_n = acc - self.Kd @ e_dot - self.Kp @ e - self.Ki @ self.z      # (13.194)
        a_b = R.T @ a_n - _S(nu[2]) @ nu                                  # (13.193)
        tau = self.M @ a_b + self._n(nu)                                  # (13.189)
        # bias (13.451), wind and external feedforward; the reference is inside a^n
        tau += self._feedforward(R, np.zeros(3), np.zeros(3), bias, tau_wind, tau_ff)
        tau_sat, excess = self._saturate(tau)
        z_new = self._integrate(self.z, e, dt, -self.M @ R.T @ self.Ki, excess)
        # the integral force in NED is R M R^T K_i z
        z_new = self._clamp_integral(z_new, R @ self.M @ R.T @ self.Ki, self.tau_max)

        def commit():
            self.z = z_new
            self.saturated = excess != 0.0
        return tau_sat, commit
