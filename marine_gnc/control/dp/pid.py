"""Nonlinear MIMO PID for DP (:class:`PIDLaw`, Handbook Section 12.2.10) and its design.

tau = -R(psi)^T (Kp e + Ki int e) - Kd (nu - nu_d) + feedforward, with the bias feedforward
-R(psi)^T b of (13.451)-(13.452); the gains by pole placement (:func:`pole_placement_gains`)
or given, every design checked for a stable linear closed loop (:func:`check_pid_design`).
Pure numpy, no ROS.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.control.dp.base import DPLaw, _input_floats, _vec3, gain_param, pid_gain
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.core.params import ParamSpec, n_values


def pole_placement_gains(M, D, wn=0.08, zeta=1.0, ki_ratio=0.1):
    """PID gains that place the poles of M e'' + (D + Kd) e' + Kp e = 0.

    With W = diag(wn) and Z = diag(zeta): Kp = M W^2, Kd = 2 M Z W - D, so
    M^-1 Kp = W^2 and M^-1 (D + Kd) = 2 Z W (natural frequency wn, damping zeta per DOF);
    Ki = ki_ratio Kp W (Ki = Kp wn / 10 by default: the integral pole a decade below wn).

    A slow loop (2 zeta wn M_ii < D_ii, e.g. wn below about 0.044 rad/s in yaw for the supply
    vessel) gives a negative Kd entry: the vessel's own damping is more than the design needs
    and the controller takes some of it away. The total damping D + Kd = 2 M Z W stays positive
    and the loop is stable; what decides is :func:`check_pid_design`, not the sign of Kd.

    Returns
    -------
    (Kp, Kd, Ki) : three (3, 3) numpy.ndarray
    """
    M = np.asarray(M, dtype=float)
    D = np.asarray(D, dtype=float)
    W = np.diag(_vec3('wn', wn, positive=True))
    Z = np.diag(_vec3('zeta', zeta, positive=True))
    if not (math.isfinite(ki_ratio) and ki_ratio >= 0):
        raise ValueError(f'ki_ratio must be finite and >= 0, got {ki_ratio}')
    Kp = M @ W @ W
    Kd = 2.0 * M @ Z @ W - D
    Ki = ki_ratio * Kp @ W
    return Kp, Kd, Ki


#: headings at which :func:`check_pid_design` checks the closed loop (every 5 deg)
DESIGN_HEADINGS = np.radians(np.arange(0.0, 360.0, 5.0))


def pid_closed_loop_eigenvalues(M, D, Kp, Kd, Ki, psi: float = 0.0) -> np.ndarray:
    """Eigenvalues of the linear closed-loop error dynamics of :class:`PIDLaw` at heading psi.

    The DP model (13.447)-(13.448) under the PID (13.451) with integral action, the bias
    compensated and a constant setpoint, linearized about a constant heading psi (r small, so
    R(psi) constant): in the vessel-parallel error eps = R^T e (13.153), zeta = R^T int e,

        M eps'' + (D + Kd) eps' + R^T Kp R eps + R^T Ki R zeta = 0,    zeta' = eps,

    which is M e'' + (D + Kd) e' + Kp e + Ki int e = 0 at psi = 0. The eigenvalues are those
    of the companion matrix [[0, I, 0], [0, 0, I], [-M^-1 Ki_psi, -M^-1 Kp_psi,
    -M^-1 (D + Kd)]]. Where Ki is singular (PD control, or no integral action in some
    direction) the integral of e along the null space of Ki never reaches tau; those
    3 - rank(Ki) integrator states are left out (they are a zero eigenvalue each that does
    not concern the closed loop), so the result has 6 + rank(Ki) values.

    Parameters
    ----------
    M, D : (3, 3) array_like
        Mass (with added mass) and linear damping of the vessel.
    Kp, Kd, Ki : (3, 3) array_like
        Gains of :class:`PIDLaw`.
    psi : float
        Heading (rad) to linearize about.

    Returns
    -------
    numpy.ndarray
        Complex eigenvalues (1/s).
    """
    M, D, Kp, Kd, Ki = (np.asarray(a, dtype=float) for a in (M, D, Kp, Kd, Ki))
    Minv = np.linalg.inv(M)
    R = Rz(psi)
    U, sv, Vt = np.linalg.svd(Ki)
    r = int(np.sum(sv > 1e-12 * max(sv.max(), 1e-300))) if sv.max() > 0 else 0
    n = 6 + r
    A = np.zeros((n, n))
    # integral states w = V_r^T R zeta (so Ki_psi zeta = R^T U_r S_r w), then eps, eps'
    A[:r, r:r + 3] = Vt[:r] @ R
    A[r:r + 3, r + 3:] = np.eye(3)
    A[r + 3:, :r] = -Minv @ (R.T @ U[:, :r] * sv[:r])
    A[r + 3:, r:r + 3] = -Minv @ (R.T @ Kp @ R)
    A[r + 3:, r + 3:] = -Minv @ (D + Kd)
    return np.linalg.eigvals(A)


def check_pid_design(M, D, Kp, Kd, Ki, headings=None) -> complex:
    """Refuse a PID design whose linear closed loop is not asymptotically stable.

    Checks :func:`pid_closed_loop_eigenvalues` at every heading of ``headings`` (default
    :data:`DESIGN_HEADINGS`, every 5 deg: the loop depends on the heading when Kp or Ki is
    not the same in every horizontal direction, e.g. Kp = M W^2 with M11 != M22). Stable
    means every real part below -1e-9 times the largest eigenvalue magnitude (a marginal
    design, e.g. no stiffness in one DOF, is refused).

    Returns
    -------
    complex
        The eigenvalue with the largest real part over the headings (the slowest mode).

    Raises
    ------
    ValueError
        Unstable: names the eigenvalue and the heading, and which of Kp, D + Kd, Ki is not
        (semi-)definite, if any (the usual reason).
    """
    worst, worst_psi, mag = None, 0.0, 0.0
    for psi in (DESIGN_HEADINGS if headings is None else headings):
        lam = pid_closed_loop_eigenvalues(M, D, Kp, Kd, Ki, psi)
        mag = max(mag, float(np.abs(lam).max()))
        k = int(np.argmax(lam.real))
        if worst is None or lam[k].real > worst.real:
            worst, worst_psi = complex(lam[k]), float(psi)
    if worst.real < -1e-9 * mag:
        return worst
    why = []
    for name, K, semi in (('Kp', Kp, False), ('D + Kd', np.asarray(D) + Kd, False),
                          ('Ki', Ki, True)):
        K = np.asarray(K, dtype=float)
        lo = float(np.linalg.eigvalsh(0.5 * (K + K.T)).min())
        tol = 1e-12 * max(np.abs(K).max(), 1e-300)
        if (lo < -tol) if semi else (lo <= tol):
            why.append(f'{name} is not positive {"semi-" if semi else ""}definite (min '
                       f'eigenvalue of its symmetric part {lo:.3g})')
    raise ValueError(
        f'unstable closed loop: eigenvalue {worst.real:.3g}{worst.imag:+.3g}j 1/s of '
        f"M e'' + (D + Kd) e' + Kp e + Ki int e = 0 at heading {math.degrees(worst_psi):.0f} "
        'deg has a real part >= 0' + ('; ' + '; '.join(why) if why else ''))


#: ``pid.*``: PID (pole placement Kp = M wn^2, Kd = 2 zeta wn M - D, Ki = ki_ratio Kp wn);
#: ``pd_bias`` is built from the same group (no Ki)
PID_PARAMS = (
    ParamSpec('pid.wn', [0.08, 0.08, 0.08], 'PID closed-loop natural frequency per DOF (rad/s)',
              validator=n_values((3,), positive=True)),
    ParamSpec('pid.zeta', [1.0, 1.0, 1.0], 'PID relative damping per DOF',
              validator=n_values((3,), positive=True)),
    ParamSpec('pid.ki_ratio', 0.1, 'Ki = ki_ratio Kp wn (0: PD)', lo=0.0, hi=10.0),
) + tuple(
    ParamSpec(f'pid.{k}', [0.0, 0.0, 0.0],
              f'explicit {what}: 3 diagonal or 9 row-major values; all zeros = pole placement',
              validator=n_values((3, 9)))
    for k, what in (('kp', 'Kp'), ('kd', 'Kd'), ('ki', 'Ki')))


class PIDLaw(DPLaw):
    """Nonlinear MIMO PID for DP (Handbook Section 12.2.10, (13.451) with integral action).

        e   = eta - eta_d (heading error through ssa)
        tau = -R(psi)^T (Kp e + Ki int e dt) - Kd (nu - R(psi)^T eta_d_dot) + tau_ff

    with tau_ff = M R^T eta_d_ddot + D R^T eta_d_dot (reference feedforward, if enabled),
    -R^T b (bias), -tau_wind (wind). The integral is taken in NED, where the current and the
    mean environmental forces are constant, and rotated to BODY with the rest.

    Parameters
    ----------
    M, D : (3, 3) array_like
        Vessel model for the default gains and the feedforward.
    Kp, Kd, Ki : optional
        Gains (scalar, 3 diagonal values or 3x3); default from :func:`pole_placement_gains`.
    wn, zeta, ki_ratio : pole-placement parameters for the defaults.
    tau_max : (3,) optional
        Per-DOF output limit.

    Raises
    ------
    ValueError
        A gain of the wrong size or not finite, or a design whose linear closed loop is not
        asymptotically stable (:func:`check_pid_design`, the message gives the eigenvalue).
        Any stable design is accepted, also one with a Kd that is not positive definite
        (a slow loop on a well-damped vessel).

    Attributes
    ----------
    slowest_eigenvalue : complex
        The closed-loop eigenvalue with the largest real part over the headings checked.
    """

    name = 'pid'
    summary = 'nonlinear PID, 12.2.10'
    PARAMS = PID_PARAMS

    def __init__(self, M, D, Kp=None, Kd=None, Ki=None, wn=0.08, zeta=1.0, ki_ratio=0.1,
                 tau_max=None, feedforward: bool = True):
        super().__init__(M, D, tau_max, feedforward)
        self.wn, self.zeta, self.ki_ratio = wn, zeta, ki_ratio
        Kp0, Kd0, Ki0 = pole_placement_gains(self.M, self.D, wn, zeta, ki_ratio)
        self.Kp = Kp0 if Kp is None else pid_gain('Kp', Kp)
        self.Kd = Kd0 if Kd is None else pid_gain('Kd', Kd)
        self.Ki = Ki0 if Ki is None else pid_gain('Ki', Ki)
        self.slowest_eigenvalue = check_pid_design(self.M, self.D, self.Kp, self.Kd, self.Ki)

    @classmethod
    def from_vessel(cls, vessel, **kw) -> 'PIDLaw':
        """Build with M, D of a :class:`marine_gnc.models.vessel.VesselModel`."""
        return cls(vessel.M, vessel.D, **kw)

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'PIDLaw':
        """``pid.*`` (zeros of ``pid.kp``/``kd``/``ki`` = pole placement)."""
        v = values
        kw = cls.common_kwargs(v)
        kw.update(wn=v['pid.wn'], zeta=v['pid.zeta'], ki_ratio=v['pid.ki_ratio'],
                  Kp=gain_param(v['pid.kp']), Kd=gain_param(v['pid.kd']),
                  Ki=gain_param(v['pid.ki']))
        return cls.from_vessel(vessel, **kw)

    def params(self) -> dict:
        return {'Kp': self.Kp.copy(), 'Kd': self.Kd.copy(), 'Ki': self.Ki.copy(),
                'wn': self.wn, 'zeta': self.zeta, 'ki_ratio': self.ki_ratio}

    def set_gains(self, Kp=None, Kd=None, Ki=None, wn=None, zeta=None, ki_ratio=None) -> None:
        """Set gains directly and/or re-place the poles; all checked before any is applied.

        ``wn``/``zeta``/``ki_ratio`` recompute all three gains by pole placement first;
        explicit ``Kp``/``Kd``/``Ki`` then override. Raises ValueError (gains unchanged) on a
        gain of the wrong size or not finite, or when the closed loop of the new gains is
        not stable (:func:`check_pid_design`).
        """
        Kp_n, Kd_n, Ki_n = self.Kp, self.Kd, self.Ki
        wn_n, zeta_n, kr_n = self.wn, self.zeta, self.ki_ratio
        if wn is not None or zeta is not None or ki_ratio is not None:
            wn_n = self.wn if wn is None else wn
            zeta_n = self.zeta if zeta is None else zeta
            kr_n = self.ki_ratio if ki_ratio is None else float(ki_ratio)
            Kp_n, Kd_n, Ki_n = pole_placement_gains(self.M, self.D, wn_n, zeta_n, kr_n)
        if Kp is not None:
            Kp_n = pid_gain('Kp', Kp)
        if Kd is not None:
            Kd_n = pid_gain('Kd', Kd)
        if Ki is not None:
            Ki_n = pid_gain('Ki', Ki)
        slowest = check_pid_design(self.M, self.D, Kp_n, Kd_n, Ki_n)
        self.Kp, self.Kd, self.Ki = Kp_n, Kd_n, Ki_n
        self.slowest_eigenvalue = slowest
        self.wn, self.zeta, self.ki_ratio = wn_n, zeta_n, kr_n

    def _integral_map(self, psi: float) -> np.ndarray:
        return -Rz(psi).T @ self.Ki

    # -- the gains and the model as cached floats --------------------------------------
    # Kp, Kd, Ki, M and D are read-only arrays behind properties: assigning one (in
    # __init__, set_gains or from outside) drops the float rows _law reads, so they cannot
    # go stale, and an in-place change of an array raises instead of leaving the rows behind.

    def _set_matrix(self, name: str, K) -> None:
        a = np.array(K, dtype=float)
        a.flags.writeable = False
        self.__dict__[name] = a
        self.__dict__['_rows'] = None

    Kp = property(lambda self: self.__dict__['_Kp'],
                  lambda self, K: self._set_matrix('_Kp', K), doc='Proportional gain (3, 3).')
    Kd = property(lambda self: self.__dict__['_Kd'],
                  lambda self, K: self._set_matrix('_Kd', K), doc='Derivative gain (3, 3).')
    Ki = property(lambda self: self.__dict__['_Ki'],
                  lambda self, K: self._set_matrix('_Ki', K), doc='Integral gain (3, 3).')
    M = property(lambda self: self.__dict__['_M'],
                 lambda self, K: self._set_matrix('_M', K), doc='Mass matrix (3, 3).')
    D = property(lambda self: self.__dict__['_D'],
                 lambda self, K: self._set_matrix('_D', K), doc='Linear damping (3, 3).')

    def __setstate__(self, state: dict) -> None:
        # a copy (copy.deepcopy, pickle) gets writeable arrays: read-only again, as built
        self.__dict__.update(state)
        for k in ('_Kp', '_Kd', '_Ki', '_M', '_D'):
            if k in state:
                state[k].flags.writeable = False

    def _float_rows(self) -> tuple:
        """(Kp, Kd, Ki, M, D), each its 9 entries row-major as a tuple of floats (cached
        until one of them is assigned)."""
        rows = self.__dict__.get('_rows')
        if rows is None:
            rows = tuple(tuple(K.ravel().tolist()) for K in
                         (self._Kp, self._Kd, self._Ki, self._M, self._D))
            self.__dict__['_rows'] = rows
        return rows

    # -- the law -------------------------------------------------------------------------

    def update(self, eta, nu, eta_d, eta_d_dot=None, eta_d_ddot=None, dt: float = 0.1,
               bias=None, tau_wind=None, tau_ff=None) -> np.ndarray:
        """One control step (:meth:`DPLaw.update`): the law on Python floats.

        Floats: numpy's fixed cost per call on a 3-vector exceeds its arithmetic; the
        inputs are checked in one go (:func:`marine_gnc.control.dp.base._input_floats`),
        anything but the common case goes through :meth:`DPLaw.update`'s checks.
        """
        fl = None
        if type(self)._law is PIDLaw._law:       # a subclass's own _law (wohc) goes below
            fl = _input_floats(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind,
                               tau_ff)
        if fl is None:
            return super().update(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind,
                                  tau_ff)
        tau, commit = self._law_floats(*fl)
        # a finite sum has finite terms; a sum that overflows takes the check per entry
        if not (math.isfinite(tau[0] + tau[1] + tau[2]) or all(map(math.isfinite, tau))):
            raise ValueError('control law produced a non-finite tau; state kept')
        commit()
        return np.array(tau)

    def _law(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        # the checked arrays of DPLaw._inputs (or of a subclass, wohc) as floats
        tau, commit = self._law_floats(
            eta.tolist(), nu.tolist(), eta_d.tolist(), eta_d_dot.tolist(), eta_d_ddot.tolist(),
            dt, None if bias is None else bias.tolist(),
            None if tau_wind is None else tau_wind.tolist(),
            None if tau_ff is None else tau_ff.tolist())
        return np.array(tau), commit

    def _law_floats(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        """:meth:`_law_reference` written out on floats (3-sequences; the optional vectors
        may be None, eta_d_dot and eta_d_ddot too: zeros). Returns (tau as a list, commit).

        R(psi) is (c, s); R^T v = (c v0 + s v1, c v1 - s v0, v2). The same sums as the
        matrix form in the same order, to round-off (numpy's products may use FMA).
        """
        kp, kd, ki, m, d = self.__dict__['_rows'] or self._float_rows()
        psi = eta[2]
        c, s = math.cos(psi), math.sin(psi)
        # e = eta - eta_d, the heading error through ssa
        e0, e1 = eta[0] - eta_d[0], eta[1] - eta_d[1]
        e2 = ssa(psi - eta_d[2])
        z0, z1, z2 = self.z.tolist()
        # u = Kp e + Ki z (NED), to BODY below
        u0, u1, u2 = _mv(kp, e0, e1, e2)
        i0, i1, i2 = _mv(ki, z0, z1, z2)
        u0, u1, u2 = u0 + i0, u1 + i1, u2 + i2
        dd0, dd1, dd2 = (0.0, 0.0, 0.0) if eta_d_dot is None else eta_d_dot
        n0, n1, n2 = c * dd0 + s * dd1, c * dd1 - s * dd0, dd2          # nu_d = R^T eta_d_dot
        w0, w1, w2 = _mv(kd, nu[0] - n0, nu[1] - n1, nu[2] - n2)
        t0, t1, t2 = -(c * u0 + s * u1) - w0, -(c * u1 - s * u0) - w1, -u2 - w2
        # the feedforward of DPLaw._feedforward: model, bias, wind, external
        ff = None
        if self.feedforward:
            a0, a1, a2 = (0.0, 0.0, 0.0) if eta_d_ddot is None else eta_d_ddot
            f0, f1, f2 = _mv(m, c * a0 + s * a1, c * a1 - s * a0, a2)
            g0, g1, g2 = _mv(d, n0, n1, n2)
            ff = [f0 + g0, f1 + g1, f2 + g2]
        if bias is not None:
            b0, b1, b2 = bias
            rb = (c * b0 + s * b1, c * b1 - s * b0, b2)
            ff = [-x for x in rb] if ff is None else [ff[0] - rb[0], ff[1] - rb[1], ff[2] - rb[2]]
        for v, sign in ((tau_wind, -1.0), (tau_ff, 1.0)):
            if v is not None:
                ff = [sign * x for x in v] if ff is None else [
                    ff[0] + sign * v[0], ff[1] + sign * v[1], ff[2] + sign * v[2]]
        if ff is not None:
            t0, t1, t2 = t0 + ff[0], t1 + ff[1], t2 + ff[2]
        tm = self.tau_max
        z_new = (z0 + e0 * dt, z1 + e1 * dt, z2 + e2 * dt)
        if tm is None:
            excess = None
        else:
            # saturation, conditional integration (anti-windup) and the integral clamp
            l0, l1, l2 = lim = tm.tolist()
            s0 = l0 if t0 > l0 else (-l0 if t0 < -l0 else t0)      # min(max()): a NaN kept
            s1 = l1 if t1 > l1 else (-l1 if t1 < -l1 else t1)
            s2 = l2 if t2 > l2 else (-l2 if t2 < -l2 else t2)
            excess = (t0 - s0, t1 - s1, t2 - s2)
            t0, t1, t2 = s0, s1, s2
            if excess != (0.0, 0.0, 0.0) and _drives_out(
                    ki, c, s, (e0 * dt, e1 * dt, e2 * dt), excess):
                z_new = None                                        # z kept
            z_new = self._clamp_integral_floats(z_new or (z0, z1, z2), ki, lim) or z_new

        def commit():
            if z_new is not None:
                self.z = np.array(z_new)
            self.saturated = (np.zeros(3, dtype=bool) if excess is None
                              or excess == (0.0, 0.0, 0.0)
                              else np.array([x != 0.0 for x in excess]))
        return [t0, t1, t2], commit

    def _clamp_integral_floats(self, z, ki: tuple, lim: list):
        """:meth:`DPLaw._clamp_integral` on floats: None when Ki z is within the limits (z
        kept), else the least-squares z of the clamped force (numpy, a rare branch)."""
        f0, f1, f2 = _mv(ki, *z)
        g0, g1 = f0, f1
        fh = math.hypot(f0, f1)
        lim_h = max(lim[0], lim[1])
        if fh > lim_h:
            q = lim_h / fh
            g0, g1 = f0 * q, f1 * q
        g2 = min(max(f2, -lim[2]), lim[2])
        if g0 == f0 and g1 == f1 and g2 == f2:
            return None
        return tuple(np.linalg.lstsq(self.Ki, np.array((g0, g1, g2)), rcond=None)[0].tolist())

    def _law_reference(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind,
                       tau_ff):
        """The class docstring's law in matrix form (checked arrays, as :meth:`_law`): the
        oracle of the float path :meth:`_law_floats` (test_fast_paths_control.py).

        The float path costs a third of this one (issue 29); issue 23 had taken an earlier
        unrolled version back to this form for readability, when the speed was not needed.
        """
        R = Rz(eta[2])
        e = eta - eta_d
        e[2] = ssa(e[2])
        tau = (-R.T @ (self.Kp @ e + self.Ki @ self.z) - self.Kd @ (nu - R.T @ eta_d_dot)
               + self._feedforward(R, eta_d_dot, eta_d_ddot, bias, tau_wind, tau_ff))
        tau_sat, excess = self._saturate(tau)
        z_new = self._integrate(self.z, e, dt, -R.T @ self.Ki, excess)
        z_new = self._clamp_integral(z_new, self.Ki, self.tau_max)

        def commit():
            self.z = z_new
            self.saturated = excess != 0.0
        return tau_sat, commit


def _mv(K: tuple, x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """K x for K given as its 9 entries row-major (floats)."""
    return (K[0] * x0 + K[1] * x1 + K[2] * x2, K[3] * x0 + K[4] * x1 + K[5] * x2,
            K[6] * x0 + K[7] * x1 + K[8] * x2)


def _drives_out(ki: tuple, c: float, s: float, dz: tuple, excess: tuple) -> bool:
    """True when the integrator step dz would drive a saturated DOF further beyond its
    limit (:meth:`DPLaw._integrate`): sign(dtau) = sign(excess) where excess != 0, with
    dtau = -R^T Ki dz."""
    k0, k1, k2 = _mv(ki, *dz)
    dtau = (-(c * k0 + s * k1), -(c * k1 - s * k0), -k2)
    return any(x != 0.0 and (y > 0.0) - (y < 0.0) == (x > 0.0) - (x < 0.0)
               for x, y in zip(excess, dtau))
