"""``fl_body``: MIMO feedback linearization in BODY (velocity control), Fossen §13.2.1.

With M nu_dot + n(nu) = tau, n(nu) = C(nu) nu + D(nu) nu (13.179)-(13.180) (g(eta) = 0 at
the surface), the control law

    tau = M a^b + n(nu)                                                     (13.181)
    a^b = nu_d_dot - K_p nu~ - K_i int nu~ dt,   nu~ = nu - nu_d           (13.182)

gives nu_dot = a^b (13.178), i.e. the linear, decoupled error dynamics per DOF

    nu~' + K_p nu~ + K_i int nu~ dt = 0.

Pole placement per DOF with the bandwidth lambda: with integral action K_p = 2 zeta lambda,
K_i = lambda^2, so (s^2 + 2 zeta lambda s + lambda^2) int nu~ = 0; zeta = 1 is the book's
double pole (s + lambda)^2 (13.183)-(13.184). Without integral action K_p = lambda, K_i = 0:
the first-order error dynamics nu~' + lambda nu~ = 0.

The velocity command nu_d, nu_d_dot (BODY: surge u, sway v, yaw rate r) comes from the
``dp_controller`` loop (``dp/velocity_setpoint`` through the reference model of
Section 10.2.1, as §13.2.1 suggests). Without one (none received yet, or the command went
stale and the vessel stopped) the law holds position: a kinematic outer loop on the position
reference eta_d of the loop,

    nu_d = R^T(psi) (eta_d_dot - K_eta eta~),   eta~ = eta - eta_d
    nu_d_dot = -S(r) nu_d + R^T(psi) (eta_d_ddot - K_eta (R(psi) nu - eta_d_dot)),

(the exact derivative, R^T' = -S(r) R^T), so that with exact linearization
eta~' = -K_eta eta~ + R nu~: a cascade of two stable linear systems, the position loop
K_eta slower than the velocity loop (refused otherwise). The inner integral then removes a
constant disturbance in position hold as well (nu~ -> 0 at rest implies eta~ -> 0).

The estimated bias b (NED, (13.448)) is fed forward as -R^T b like the other laws;
``feedforward`` false drops nu_d_dot from (13.182). The integral z = int nu~ dt is kept in
BODY (13.182), frozen while saturated when integrating would push further into the limit,
and its force -M K_i z clamped to ``tau_max``.
"""

from __future__ import annotations

import numpy as np

from marine_gnc.control.dp.base import _S, _vec3
from marine_gnc.control.dp.fl_ned import ModelFeedbackLaw
from marine_gnc.core.kinematics import Rz
from marine_gnc.core.params import ParamSpec, n_values

#: ``fl_body.*``
FL_BODY_PARAMS = (
    ParamSpec('fl_body.bandwidth', [0.1, 0.1, 0.1],
              'velocity loop bandwidth lambda per DOF of (13.182)-(13.184)', unit='rad/s',
              validator=n_values((3,), positive=True)),
    ParamSpec('fl_body.zeta', [1.0, 1.0, 1.0],
              'damping of the error dynamics with integral action: Kp = 2 zeta lambda, '
              'Ki = lambda^2 (1: the double pole of 13.184)',
              validator=n_values((3,), positive=True)),
    ParamSpec('fl_body.integral', True,
              'integral action Ki = lambda^2 (false: first order, Kp = lambda, Ki = 0)'),
    ParamSpec('fl_body.position_gain', [0.04, 0.04, 0.04],
              'position hold without a velocity setpoint: nu_d = R^T (eta_d_dot - K_eta '
              'eta~), K_eta per DOF; below the bandwidth', unit='1/s',
              validator=n_values((3,), positive=True)),
)


def fl_body_gains(bandwidth=0.1, zeta=1.0, integral: bool = True
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(K_p, K_i) of (13.182) by pole placement of the velocity error dynamics.

    With integral action K_p = diag(2 zeta lambda), K_i = diag(lambda^2) (poles of
    s^2 + 2 zeta lambda s + lambda^2; zeta = 1: (s + lambda)^2, (13.184)); without it
    K_p = diag(lambda), K_i = 0 (the pole s = -lambda).

    Raises
    ------
    ValueError
        bandwidth or zeta not 3 positive finite values.
    """
    lam = _vec3('bandwidth', bandwidth, positive=True)
    z = _vec3('zeta', zeta, positive=True)
    if integral:
        return np.diag(2.0 * z * lam), np.diag(lam * lam)
    return np.diag(lam), np.zeros((3, 3))


def _position_gain(k, bandwidth) -> np.ndarray:
    """K_eta (3 positive values below the velocity bandwidth), else ValueError."""
    k = _vec3('position_gain', k, positive=True)
    lam = _vec3('bandwidth', bandwidth, positive=True)
    if np.any(k >= lam):
        raise ValueError(f'position_gain {k.tolist()} must be below the velocity bandwidth '
                         f'{lam.tolist()} in every DOF: the position loop of the cascade '
                         'must be slower than the velocity loop it commands')
    return np.diag(k)


class FLBodyLaw(ModelFeedbackLaw):
    """MIMO feedback linearization in BODY, (13.181)-(13.182); see the module docstring.

    Parameters
    ----------
    M, D : (3, 3) array_like
        Vessel model (M = M_RB + M_A; D the linear damping, used when ``damping`` is None).
    bandwidth, zeta : float or (3,)
        Velocity loop bandwidth lambda (rad/s) and damping per DOF.
    integral : bool
        Integral action (second-order error dynamics) or not (first order).
    position_gain : float or (3,)
        K_eta (1/s) of the position hold, below ``bandwidth``.
    coriolis : callable nu -> C(nu) (3x3), optional
        e.g. ``vessel.C``; default none.
    damping : callable nu -> D(nu) nu, optional
        e.g. ``vessel.damping`` (linear plus quadratic drag); default D nu.
    tau_max : (3,) optional
        Per-DOF saturation.
    feedforward : bool
        Acceleration feedforward nu_d_dot in (13.182).

    Attributes
    ----------
    nu_d, nu_d_dot : numpy.ndarray or None
        The velocity command of the last update (from the loop, or the position hold's).
    holding : bool
        The last update held position (no velocity command was given).
    """

    name = 'fl_body'
    summary = 'feedback linearization in BODY, velocity control, 13.181-13.182'
    PARAMS = FL_BODY_PARAMS
    #: takes a body velocity command (``nu_d``/``nu_d_dot`` of :meth:`update`)
    velocity_command = True

    def __init__(self, M, D, bandwidth=0.1, zeta=1.0, integral: bool = True,
                 position_gain=0.04, coriolis=None, damping=None, tau_max=None,
                 feedforward: bool = True):
        super().__init__(M, D, coriolis, damping, tau_max, feedforward)
        self.Kp, self.Ki = fl_body_gains(bandwidth, zeta, integral)
        self.K_eta = _position_gain(position_gain, bandwidth)
        self.bandwidth, self.zeta, self.integral = bandwidth, zeta, bool(integral)
        self.position_gain = position_gain
        self.nu_d: np.ndarray | None = None
        self.nu_d_dot: np.ndarray | None = None
        self.holding = True
        self._command: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'FLBodyLaw':
        """``fl_body.bandwidth``, ``fl_body.zeta``, ``fl_body.integral``,
        ``fl_body.position_gain``."""
        kw = cls.common_kwargs(values)
        kw.update(bandwidth=values['fl_body.bandwidth'], zeta=values['fl_body.zeta'],
                  integral=values['fl_body.integral'],
                  position_gain=values['fl_body.position_gain'])
        return cls.from_vessel(vessel, **kw)

    def params(self) -> dict:
        return {'Kp': self.Kp.copy(), 'Ki': self.Ki.copy(), 'K_eta': self.K_eta.copy(),
                'bandwidth': self.bandwidth, 'zeta': self.zeta, 'integral': self.integral,
                'position_gain': self.position_gain}

    def set_gains(self, bandwidth=None, zeta=None, integral=None, position_gain=None) -> None:
        """Re-place the poles; ValueError keeps the old gains."""
        bandwidth = self.bandwidth if bandwidth is None else bandwidth
        zeta = self.zeta if zeta is None else zeta
        integral = self.integral if integral is None else bool(integral)
        position_gain = self.position_gain if position_gain is None else position_gain
        Kp, Ki = fl_body_gains(bandwidth, zeta, integral)
        K_eta = _position_gain(position_gain, bandwidth)
        self.Kp, self.Ki, self.K_eta = Kp, Ki, K_eta
        self.bandwidth, self.zeta, self.integral = bandwidth, zeta, integral
        self.position_gain = position_gain

    def reset(self) -> None:
        super().reset()
        self.nu_d = self.nu_d_dot = None
        self.holding = True

    def _integral_map(self, psi: float) -> np.ndarray:
        # tau_i = M a^b_i, a^b_i = -K_i z (BODY, independent of the heading)
        return -self.M @ self.Ki

    def update(self, eta, nu, eta_d, eta_d_dot=None, eta_d_ddot=None, dt: float = 0.1,
               bias=None, tau_wind=None, tau_ff=None, nu_d=None, nu_d_dot=None) -> np.ndarray:
        """One step (see :meth:`DPLaw.update`).

        Parameters
        ----------
        nu_d, nu_d_dot : (3,) optional
            Body velocity command [u, v, r] (m/s, m/s, rad/s) and its derivative (default
            zero). None: hold position on eta_d (the module docstring's outer loop).
        """
        if nu_d is None:
            command = None
        else:
            command = (_vec3('nu_d', nu_d),
                       np.zeros(3) if nu_d_dot is None else _vec3('nu_d_dot', nu_d_dot))
        self._command = command
        return super().update(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind,
                              tau_ff)

    def _hold(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot):
        """R(psi), nu_d, nu_d_dot of the position hold (module docstring)."""
        R, e, e_dot, acc = self._ned_tracking(eta, nu, eta_d, eta_d_dot, eta_d_ddot)
        nu_d = R.T @ (eta_d_dot - self.K_eta @ e)
        nu_d_dot = -_S(nu[2]) @ nu_d + R.T @ (acc - self.K_eta @ e_dot)
        return R, nu_d, nu_d_dot

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        command = self._command
        if command is None:
            R, nu_d, nu_d_dot = self._hold(eta, nu, eta_d, eta_d_dot, eta_d_ddot)
        else:
            R = Rz(eta[2])
            nu_d, nu_d_dot = command
        nu_t = nu - nu_d
        acc = nu_d_dot if self.feedforward else np.zeros(3)
        a_b = acc - self.Kp @ nu_t - self.Ki @ self.z                  # (13.182)
        tau = self.M @ a_b + self._n(nu)                               # (13.181)
        # bias (13.451), wind and external feedforward; the reference is inside a^b
        tau += self._feedforward(R, np.zeros(3), np.zeros(3), bias, tau_wind, tau_ff)
        tau_sat, excess = self._saturate(tau)
        z_new = self.z
        if self.integral:
            Kz = -self.M @ self.Ki
            z_new = self._integrate(self.z, nu_t, dt, Kz, excess)
            z_new = self._clamp_integral(z_new, Kz, self.tau_max)

        def commit():
            self.z = z_new
            self.saturated = excess != 0.0
            self.nu_d, self.nu_d_dot = nu_d, nu_d_dot
            self.holding = command is None
        return tau_sat, commit
