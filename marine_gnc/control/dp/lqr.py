"""LQ optimal DP with integral action (:class:`LQLaw`, (13.153)-(13.177)).

Vessel-parallel coordinates, the controller's own model of the thruster lag (13.154), the
weights by Bryson's rule. Pure numpy/scipy, no ROS.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.dp.base import DPLaw, _vec3
from marine_gnc.control.lq import ctrb, dp_lq_model, lqr, rank
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.core.params import ParamSpec, n_values

#: ``lqr.*``: LQ by Bryson's rule
LQR_PARAMS = (
    ParamSpec('lqr.max_error', [1.0, 1.0, math.radians(1.0)],
              'LQ Bryson scale of the position/heading error [m, m, rad]',
              validator=n_values((3,), positive=True)),
    ParamSpec('lqr.max_velocity', [0.5, 0.5, math.radians(0.5)],
              'LQ Bryson scale of the velocity error [m/s, m/s, rad/s]',
              validator=n_values((3,), positive=True)),
    ParamSpec('lqr.max_thrust', [1e5, 1e5, 5e6], 'LQ Bryson scale of the thrust [N, N, N m]',
              validator=n_values((3,), positive=True)),
    ParamSpec('lqr.integral_time', [50.0, 50.0, 50.0], 'LQ integral time per DOF (s)',
              validator=n_values((3,), positive=True)),
)


class LQLaw(DPLaw):
    """LQ optimal DP with integral action and thruster dynamics ((13.153)-(13.177)).

    Controller model (13.155)-(13.156) with x = [eta_p, nu, tau], eta_p = R(psi)^T (eta -
    eta_d) (13.153), augmented with z = int eta_p (13.167)-(13.171). Weights by Bryson's rule:

        Q_I = diag(1 / (e_max T_i)^2), Q_1 = diag(1 / e_max^2), Q_2 = diag(1 / v_max^2),
        Q_3 = R = diag(1 / tau_scale^2)                                   (13.172)-(13.173)

    G_a = [G_I, G] = -K from the ARE (13.175)-(13.176) and

        tau_LQ  = G [eta_p, nu - nu_d, tau_hat] + G_I z                      (13.174)
        tau_com = tau_LQ - tau_wind_hat + feedforward                         (13.163)

    tau_hat is the controller's own model of the thruster lag (13.154), driven by the part of
    the (saturated) command that the LQ feedback produced. The integral is kept in NED and
    rotated to vessel-parallel coordinates, z = R(psi)^T int (eta - eta_d): identical to
    (13.167) at constant heading, and a heading change then does not misalign the integrated
    current force.

    Parameters
    ----------
    M, D : (3, 3) array_like
        Vessel model.
    T_thr : float or (3,)
        Thruster time constants per DOF (s), e.g. ``layout.time_constants_dof``.
    max_error : (3,)
        Bryson scale of the position/heading error (m, m, rad).
    max_velocity : (3,)
        Bryson scale of the velocity error (m/s, m/s, rad/s).
    max_thrust : (3,)
        Bryson scale of the thrust (N, N, N m); used in Q_3 and R. The default (1e5, 1e5,
        5e6) keeps the fastest controlled modes near 0.16 rad/s, well below the wave band
        (w0 = 0.7 rad/s at Tp = 9 s); with (2e5, 2e5, 1e7) the loop through the Kalman filter,
        the allocation's slew limits and the thruster lag oscillated in the dp_demo scenario.
    integral_time : (3,)
        Integral time T_i per DOF (s).
    tau_max : (3,) optional
        Per-DOF output limit.

    Raises
    ------
    ValueError
        Bad parameters or an uncontrollable augmented model (the message gives the ranks).
    """

    name = 'lqr'
    summary = 'LQ, 13.1.6'
    PARAMS = LQR_PARAMS

    def __init__(self, M, D, T_thr, max_error=(1.0, 1.0, math.radians(1.0)),
                 max_velocity=(0.5, 0.5, math.radians(0.5)), max_thrust=(1e5, 1e5, 5e6),
                 integral_time=(50.0, 50.0, 50.0), tau_max=None, feedforward: bool = True):
        super().__init__(M, D, tau_max, feedforward)
        self.T_thr = _vec3('T_thr', T_thr, positive=True)
        self.tau_hat = np.zeros(3)
        self._design = {}
        self.set_gains(max_error=max_error, max_velocity=max_velocity, max_thrust=max_thrust,
                       integral_time=integral_time)

    @classmethod
    def from_vessel(cls, vessel, **kw) -> 'LQLaw':
        """Build with M, D and the per-DOF thruster time constants of a vessel model."""
        return cls(vessel.M, vessel.D, vessel.layout.time_constants_dof, **kw)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'LQLaw':
        """``lqr.*`` (Bryson scales and integral times)."""
        v = values
        kw = cls.common_kwargs(v)
        kw.update(max_error=v['lqr.max_error'], max_velocity=v['lqr.max_velocity'],
                  max_thrust=v['lqr.max_thrust'], integral_time=v['lqr.integral_time'])
        return cls.from_vessel(vessel, **kw)

    def continue_from(self, old: DPLaw, psi: float) -> None:
        """Bumpless: the integral force and (from another LQ law) the thrust model tau_hat."""
        super().continue_from(old, psi)
        if hasattr(old, 'tau_hat'):
            self.tau_hat = old.tau_hat.copy()

    @staticmethod
    def design(M, D, T_thr, max_error, max_velocity, max_thrust, integral_time) -> dict:
        """LQ design (13.170)-(13.176); returns the model, weights, K, P and eigenvalues.

        Raises ValueError if (A, B) or (A_a, B_a) is not controllable or the ARE fails.
        """
        e = _vec3('max_error', max_error, positive=True)
        v = _vec3('max_velocity', max_velocity, positive=True)
        f = _vec3('max_thrust', max_thrust, positive=True)
        ti = _vec3('integral_time', integral_time, positive=True)
        mdl = dp_lq_model(M, D, T_thr)
        n_c, n_a = rank(ctrb(mdl.A, mdl.B)), rank(ctrb(mdl.Aa, mdl.Ba))
        if n_c < 9 or n_a < 12:
            raise ValueError(f'DP model not controllable: rank ctrb(A, B) = {n_c} (need 9), '
                             f'rank ctrb(A_a, B_a) = {n_a} (need 12)')
        Qa = np.diag(np.concatenate((1.0 / (e * ti) ** 2, 1.0 / e ** 2, 1.0 / v ** 2,
                                     1.0 / f ** 2)))
        R = np.diag(1.0 / f ** 2)
        K, P, E = lqr(mdl.Aa, mdl.Ba, Qa, R)
        return {'model': mdl, 'Qa': Qa, 'R': R, 'K': K, 'P': P, 'E': E,
                'rank_ctrb': n_c, 'rank_ctrb_aug': n_a,
                'params': {'max_error': e, 'max_velocity': v, 'max_thrust': f,
                           'integral_time': ti}}

    @property
    def G_I(self) -> np.ndarray:
        """Integral gain (3 x 3) of (13.174)."""
        return -self._design['K'][:, :3]

    @property
    def G(self) -> np.ndarray:
        """State gain (3 x 9) of (13.174) on x = [eta_p, nu, tau]."""
        return -self._design['K'][:, 3:]

    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A_a - B_a K."""
        return self._design['E'].copy()

    @property
    def design_data(self) -> dict:
        """The last accepted design (model, Qa, R, K, P, E, ranks, params)."""
        return self._design

    def params(self) -> dict:
        return {k: v.copy() for k, v in self._design['params'].items()}

    def set_gains(self, max_error=None, max_velocity=None, max_thrust=None,
                  integral_time=None) -> None:
        """Re-design with new Bryson scales; on failure ValueError and the old design stays."""
        old = self._design.get('params', {})
        new = {'max_error': max_error, 'max_velocity': max_velocity, 'max_thrust': max_thrust,
               'integral_time': integral_time}
        new = {k: (old[k] if v is None else v) for k, v in new.items()}
        self._design = self.design(self.M, self.D, self.T_thr, **new)

    configure = set_gains

    def reset(self) -> None:
        super().reset()
        self.tau_hat = np.zeros(3)

    def actuators_zeroed(self) -> None:
        self.tau_hat = np.zeros(3)

    def _integral_map(self, psi: float) -> np.ndarray:
        return self.G_I @ Rz(psi).T

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        R = Rz(eta[2])
        e = eta - eta_d
        e[2] = ssa(e[2])
        eta_p = R.T @ e                                  # (13.153)
        nu_d = R.T @ eta_d_dot
        z_p = R.T @ self.z
        x = np.concatenate((eta_p, nu - nu_d, self.tau_hat))
        tau_lq = self.G @ x + self.G_I @ z_p               # (13.174)
        ff = self._feedforward(R, eta_d_dot, eta_d_ddot, bias, tau_wind, tau_ff)
        tau_sat, excess = self._saturate(tau_lq + ff)    # (13.163)
        # The thrust model follows what was actually commanded (exact first-order step).
        u = tau_sat - ff
        a = np.exp(-dt / self.T_thr)
        tau_hat = u + (self.tau_hat - u) * a
        z_new = self._integrate(self.z, e, dt, self.G_I @ R.T, excess)
        z_new = self._clamp_integral(z_new, -self.G_I, self.tau_max)

        def commit():
            self.z = z_new
            self.tau_hat = tau_hat
            self.saturated = excess != 0.0
        return tau_sat, commit
