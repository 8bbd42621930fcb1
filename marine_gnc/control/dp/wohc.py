"""``wohc``: weather-optimal heading control (Fossen §13.3.10, Definition 13.3), no circle.

The weather-optimal heading psi_opt is the heading at which the mean environmental force
acts along the bow, w(psi_opt) = [-F_e, 0, 0]^T in BODY (Definition 13.3, (13.481)-(13.482)):
the sway force w_2 and (for a port/starboard-symmetric hull) the yaw moment w_3 vanish and
the thrusters only push ahead. WOPC (:class:`marine_gnc.control.dp.nonlinear.WOPCLaw`)
reaches it by letting the vessel swing like a pendulum on a circle arc about a moving circle
centre (13.484), (13.523). The book's experiment 1 (WOHC) turns the circle-centre update
(13.523) off, so the vessel drifts along the arc until the bow points into the weather.

This law gives the same weather-optimal heading without the circle: the position is held by
the Cartesian nonlinear PID of :class:`marine_gnc.control.dp.pid.PIDLaw` (12.2.10, (13.451) with
integral action) at the setpoint's (N, E), and the heading reference is the direction the
mean environmental force comes from,

    w_hat^n = b_hat + K_i int e dt      (NED; the force the loop holds against, see below)
    psi_w   = atan2(-w_hat_E, -w_hat_N)                                      (13.482)
    psi_d   : follows psi_w slowly (rate-limited, smoothed; see :class:`WOHCLaw`)

so that at the equilibrium R^T(psi) w_hat^n = [-F_e_hat, 0, 0]^T, F_e_hat = |w_hat^n|.
The heading in the setpoint is not used (as with ``wopc``).

Which estimate of the environmental force, and why: not WOPC's adaptive F_e_hat (13.505),
which is a magnitude only; the direction in WOPC comes from the pendulum geometry of the
circle, which is what this law leaves out. In the Cartesian loop the steady state of the
closed loop is tau = -R^T(psi) w (13.448) with w the environmental force in NED, and the law
knows the two terms that supply it: the observer's bias estimate b_hat (NED, (13.448)),
which it feeds forward as -R^T b_hat, and its own integral action -R^T K_i int e (the part
the bias does not explain: model errors, or all of it when ``bias_feedforward`` is off). Their
sum is the loop's own estimate of the mean force, from the position measurements only (no
wind sensor, no thrust measurement); the proportional and derivative terms are left out so
that position noise and waves do not turn the bow. The force vector is low-pass filtered in
NED (time constant ``force_time_constant``; filtering the vector, not the angle, has no wrap
at +-pi), and below ``min_force`` (calm: no meaningful direction) the heading reference is
held, with a linear fade-in of the turn rate between ``min_force`` and twice it.

Why a slow heading reference: the force direction depends on the heading itself (a hull has
more lateral than longitudinal drag, c_y A_L > c_x A_F), so off psi_opt by delta the
estimate points (c - 1) delta beyond psi_opt, c = d(force angle)/d(psi) about 3.5 for the
supply vessel in the dp_demo weather. Tracking psi_w quickly through the observer's lag
would overshoot; the target follows it at the rate ssa(psi_w - psi_t) / T_psi, i.e. about
c / T_psi near psi_opt (T_psi = 200 s by default; with 100-150 s a 30 deg weather change
in dp_demo is overshot by about 3 deg). Where the slowly varying weather moves
psi_opt (dp_demo: wind direction 5 deg std over 300 s) the heading lags it by 1-3 deg.
Setpoint moves: the integral then holds the move's error, not the weather's force, so the
target is held while the position error exceeds ``hold_radius``.

Bumpless transfer: at the first step after a take-over psi_d starts on the reference model's
heading, rate and acceleration (what the previous law was regulating to) and the integral
force is carried (:meth:`DPLaw.continue_from`); with the default gains (those of ``pid``) the
first tau equals what ``pid`` would have commanded. From ``wohc`` to another law the heading
goes back to the setpoint's heading: send the current heading as the setpoint first.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.dp.base import DPLaw, _positive, _vec3
from marine_gnc.control.dp.pid import PIDLaw
from marine_gnc.core.kinematics import ssa
from marine_gnc.core.params import ParamSpec, n_values

#: ``wohc.*``
WOHC_PARAMS = (
    ParamSpec('wohc.wn', [0.08, 0.08, 0.08],
              'WOHC position/heading PID natural frequency per DOF (rad/s)',
              validator=n_values((3,), positive=True)),
    ParamSpec('wohc.zeta', [1.0, 1.0, 1.0], 'WOHC PID relative damping per DOF',
              validator=n_values((3,), positive=True)),
    ParamSpec('wohc.ki_ratio', 0.1, 'WOHC Ki = ki_ratio Kp wn (> 0: the integral is part of '
              'the force estimate)', lo=0.0, hi=10.0),
    ParamSpec('wohc.time_constant', 200.0,
              'WOHC heading reference time constant towards the weather heading (s)',
              lo=1.0, hi=1e5),
    ParamSpec('wohc.rate_max', math.radians(0.5),
              'WOHC largest turn rate of the heading reference (rad/s)', lo=1e-4, hi=0.1),
    ParamSpec('wohc.reference_wn', 0.15,
              'WOHC natural frequency of the heading reference smoothing (rad/s)',
              lo=1e-3, hi=1.0),
    ParamSpec('wohc.force_time_constant', 5.0,
              'WOHC low-pass time constant of the environmental force estimate (s)',
              lo=0.1, hi=1e4),
    ParamSpec('wohc.hold_radius', 2.0,
              'WOHC position error (m) below which the heading moves at full rate (held above '
              'twice it)',
              lo=0.01, hi=1e4),
    ParamSpec('wohc.min_force', 1e4,
              'WOHC force estimate (N) below which the heading is held (full rate at twice)',
              lo=0.0, hi=1e7),
)


def weather_heading(w_ned) -> float:
    """The heading (rad) that puts the bow into a horizontal force w^n = [N, E, ...] (NED):
    atan2(-w_E, -w_N), so that R^T(psi) w^n = [-|w|, 0] (Definition 13.3)."""
    w = np.asarray(w_ned, dtype=float)
    return math.atan2(-w[1], -w[0])


class WOHCLaw(PIDLaw):
    """Weather-optimal heading with a Cartesian PID position loop; see the module docstring.

    Heading reference in two stages, started on the reference model's heading, rate and
    acceleration:

        psi_t_dot   = g sat_r(ssa(psi_w - psi_t) / T_psi)             (target, rate-limited)
        psi_d_ddot  = w_r^2 ssa(psi_t - psi_d) - 2 w_r psi_d_dot      (smooth, for the PID)

    g = clip(F / F_min - 1, 0, 1) clip(2 - |p - p_d| / e_max, 0, 1) holds the target in calm
    weather and while the position is not held (in a setpoint move the integral holds the
    move's error, not the weather's force). psi_d, psi_d_dot and psi_d_ddot replace the
    setpoint heading and its derivatives in the PID (13.451).

    Parameters
    ----------
    M, D : (3, 3) array_like
        Vessel model (PID pole placement and reference feedforward).
    wn, zeta, ki_ratio : PID pole placement
        (:func:`marine_gnc.control.dp.pid.pole_placement_gains`).
    time_constant : float
        T_psi (s) of the target heading towards psi_w.
    rate_max : float
        Turn-rate limit of the target heading (rad/s).
    reference_wn : float
        w_r (rad/s) of the critically damped smoothing of the heading reference.
    force_time_constant : float
        Low-pass time constant (s) of the force estimate w_hat^n.
    hold_radius : float
        e_max: the heading target moves at full rate while the position error is below
        e_max, not at all above 2 e_max (m).
    min_force : float
        F_min: horizontal force (N) below which the heading target is held (>= 0).
    tau_max, feedforward : as :class:`PIDLaw`.

    Attributes
    ----------
    psi_ref, r_ref : float or None, float
        The heading reference psi_d (rad) and its rate; psi_ref None until the first update.
    psi_target : float or None
        psi_t (rad).
    force_ned : numpy.ndarray or None
        The filtered force estimate w_hat^n [N, E] (N).

    Raises
    ------
    ValueError
        A parameter out of its domain, or an unstable PID design (:func:`check_pid_design`).
    """

    name = 'wohc'
    #: steers the heading itself (into the weather); see DPControlLoop.apply
    owns_heading = True
    summary = 'weather-optimal heading, 13.3.10'
    PARAMS = WOHC_PARAMS
    requires_bias = True       # b_hat is fed forward and is part of the force estimate
    #: the weather-heading parameters (:meth:`configure`)
    WEATHER_KEYS = ('time_constant', 'rate_max', 'reference_wn', 'force_time_constant',
                    'hold_radius', 'min_force')

    def __init__(self, M, D, wn=0.08, zeta=1.0, ki_ratio=0.1, time_constant=200.0,
                 rate_max=math.radians(0.5), reference_wn=0.15, force_time_constant=5.0,
                 hold_radius=2.0, min_force=1e4, tau_max=None, feedforward: bool = True):
        super().__init__(M, D, wn=wn, zeta=zeta, ki_ratio=ki_ratio, tau_max=tau_max,
                         feedforward=feedforward)
        self._weather: dict = {}
        self.configure(time_constant=time_constant, rate_max=rate_max,
                       reference_wn=reference_wn, force_time_constant=force_time_constant,
                       hold_radius=hold_radius, min_force=min_force)
        self.reset()

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'WOHCLaw':
        """``wohc.*``."""
        v = values
        kw = cls.common_kwargs(v)
        kw.update(wn=v['wohc.wn'], zeta=v['wohc.zeta'], ki_ratio=v['wohc.ki_ratio'])
        kw.update({k: v[f'wohc.{k}'] for k in cls.WEATHER_KEYS})
        return cls.from_vessel(vessel, **kw)

    def configure(self, time_constant=None, rate_max=None, reference_wn=None,
                  force_time_constant=None, hold_radius=None, min_force=None) -> None:
        """Set the weather-heading parameters (all checked first; ValueError keeps them)."""
        new = dict(self._weather)
        given = (time_constant, rate_max, reference_wn, force_time_constant, hold_radius,
                 min_force)
        for k, v in zip(self.WEATHER_KEYS, given):
            if v is not None or k not in new:
                new[k] = v
        for k in self.WEATHER_KEYS[:5]:
            new[k] = _positive(k, new[k])
        f = new['min_force']
        if isinstance(f, bool) or not isinstance(f, (int, float, np.floating)) \
                or not math.isfinite(f) or f < 0:
            raise ValueError(f'min_force must be a finite force >= 0 (N), got {f!r}')
        new['min_force'] = float(f)
        self._weather = new

    def set_gains(self, Kp=None, Kd=None, Ki=None, wn=None, zeta=None, ki_ratio=None,
                  **weather) -> None:
        """PID gains (:meth:`PIDLaw.set_gains`) and the weather-heading parameters
        (:meth:`configure`); all or nothing."""
        old = dict(self._weather)
        self.configure(**weather)
        try:
            super().set_gains(Kp=Kp, Kd=Kd, Ki=Ki, wn=wn, zeta=zeta, ki_ratio=ki_ratio)
        except ValueError:
            self._weather = old
            raise

    def params(self) -> dict:
        return dict(super().params(), **self._weather)

    def reset(self) -> None:
        super().reset()
        self.psi_target: float | None = None
        self.psi_ref: float | None = None
        self.r_ref = 0.0
        self.force_ned: np.ndarray | None = None

    def continue_from(self, old: DPLaw, psi: float) -> None:
        """Bumpless: the integral force; from another ``wohc`` also the heading reference and
        the force estimate (otherwise psi_d starts at the reference model's heading)."""
        super().continue_from(old, psi)
        if isinstance(old, WOHCLaw):
            self.psi_target, self.psi_ref, self.r_ref = old.psi_target, old.psi_ref, old.r_ref
            self.force_ned = None if old.force_ned is None else old.force_ned.copy()

    @property
    def weather_heading(self) -> float | None:
        """psi_w from the filtered force estimate (rad), None before the first update."""
        return None if self.force_ned is None else weather_heading(self.force_ned)

    @property
    def F_e_hat(self) -> float:
        """|w_hat^n| (N), the estimated mean environmental force."""
        return 0.0 if self.force_ned is None else float(np.hypot(*self.force_ned))

    def diagnostics(self) -> dict[str, str]:
        """Key/values for ``/diagnostics``: the estimated weather heading and force, the
        heading reference."""
        out = {'wohc.weather_force_kN': f'{self.F_e_hat / 1e3:.1f}'}
        if self.force_ned is not None:
            out['wohc.weather_heading_deg'] = f'{math.degrees(self.weather_heading):.1f}'
        if self.psi_ref is not None:
            out['wohc.heading_reference_deg'] = f'{math.degrees(self.psi_ref):.1f}'
        return out

    def force_estimate(self, bias=None) -> np.ndarray:
        """Unfiltered w_hat^n = b_hat + K_i int e (NED, [N, E]) from the present state."""
        w = self.Ki @ self.z
        if bias is not None:
            w = w + _vec3('bias', bias)
        return w[:2].copy()

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        cfg = self._weather
        wr = cfg['reference_wn']
        if self.psi_ref is None:
            # take-over: start on the reference model's heading, rate and acceleration (the
            # target placed so that the smoothing's acceleration is eta_d_ddot), so the
            # first tau is the one the previous law's reference gave
            psi_r, r_r = float(eta_d[2]), float(eta_d_dot[2])
            psi_t = ssa(psi_r + (float(eta_d_ddot[2]) + 2.0 * wr * r_r) / (wr * wr))
        else:
            psi_t, psi_r, r_r = self.psi_target, self.psi_ref, self.r_ref
        w_raw = self.force_estimate(bias)
        if self.force_ned is None:
            w_f = w_raw
        else:
            a = math.exp(-dt / cfg['force_time_constant'])        # exact first-order step
            w_f = w_raw + (self.force_ned - w_raw) * a
        F = float(np.hypot(*w_f))
        fm = cfg['min_force']
        gain = 1.0 if fm == 0.0 else min(max((F - fm) / fm, 0.0), 1.0)
        # only while the position is held: in a move the integral is not the weather's force
        e_p = math.hypot(eta[0] - eta_d[0], eta[1] - eta_d[1])
        gain *= min(max(2.0 - e_p / cfg['hold_radius'], 0.0), 1.0)
        rt = 0.0
        if gain > 0.0:
            rt = ssa(weather_heading(w_f) - psi_t) / cfg['time_constant']
            rt = gain * min(max(rt, -cfg['rate_max']), cfg['rate_max'])
        acc = wr * wr * ssa(psi_t - psi_r) - 2.0 * wr * r_r     # critically damped smoothing
        d = np.array([eta_d[0], eta_d[1], psi_r])
        d_dot = np.array([eta_d_dot[0], eta_d_dot[1], r_r])
        d_ddot = np.array([eta_d_ddot[0], eta_d_ddot[1], acc])
        tau, pid_commit = super()._law(eta, nu, d, d_dot, d_ddot, dt, bias, tau_wind, tau_ff)
        # the reference states advance by one step (semi-implicit Euler: rate first)
        r_next = r_r + acc * dt
        nxt = (ssa(psi_t + rt * dt), ssa(psi_r + r_next * dt), r_next)

        def commit():
            pid_commit()
            self.psi_target, self.psi_ref, self.r_ref = nxt
            self.force_ned = w_f
        return tau, commit
