"""The reference models of the package (Fossen Section 10.2.1, (13.210), Remark 13.1).

- :class:`ReferenceModel3`: third-order model for position and heading setpoints (DP).
- :class:`AutopilotReference`: its heading channel with rate and acceleration limits, the
  heading autopilot's reference (:mod:`marine_gnc.control.heading`).
- :class:`HeadingReference`, :class:`SpeedReference`: the filters of the LOS guidance
  output (see the section below).

**ReferenceModel3.** Per DOF the filter is

    eta_d''' + (2 zeta + 1) wn eta_d'' + (2 zeta + 1) wn^2 eta_d' + wn^3 eta_d = wn^3 r  (13.210)

realized as the equivalent cascade of a first-order low-pass filter and a mass-damper-spring,
(s + wn)(s^2 + 2 zeta wn s + wn^2):

    r_f'   = wn (r - r_f)
    eta_d'' = wn^2 (r_f - eta_d) - 2 zeta wn eta_d'

because the cascade gives direct access to the velocity and acceleration, where the optional
saturation elements act (Fossen (2021) Section 10.2.1, reference models with saturation).

Without saturation a step is integrated exactly (zero-order hold of r, matrix exponential);
with saturation limits it is integrated with RK4 of the saturated vector field. Heading is kept
unwrapped internally, so the reference turns the short way and stays continuous through +-pi;
the output heading is wrapped with ssa.

The limits act per DOF: a diagonal step may move at sqrt(2) v_max over ground. A restart
(:meth:`ReferenceModel3.restart`, after a state outage) makes North and East run a straight
line to the setpoint instead, with ``v_max`` and ``a_max`` as the speed and the acceleration
over ground (the limits shared out by the direction cosines), until the next setpoint.

**HeadingReference, SpeedReference** (Remark 13.1). The LOS angle jumps at every waypoint
switch; the path-following controller of Theorem 13.2 needs psi_d twice differentiable (r_d,
r_d_dot) and u_d once (u_d_dot). Two linear filters give them:

* ``cascade`` -- three first-order low-pass filters in cascade (as in the CS2 experiment of
  Section 13.3.12), each 1 / (1 + T s):

      x1' = (psi_los - x1) / T,   x2' = (x1 - x2) / T,   psi_d' = (x2 - psi_d) / T

  so r_d = (x2 - psi_d) / T and r_d_dot = ((x1 - x2) / T - r_d) / T.
* ``third_order`` -- the mass-damper-spring with a first-order prefilter (13.210):

      psi_d''' + (2 zeta + 1) wn psi_d'' + (2 zeta + 1) wn^2 psi_d' + wn^3 psi_d = wn^3 psi_los

Both are integrated exactly for a zero-order-hold input (matrix exponential, cached per step
length) -- hand-written rather than scipy.signal because the state must be re-anchored when the
heading input wraps through +-pi: the filter runs on an unwrapped angle, the input is unwrapped
next to the filter's input state (shortest turn), and psi_d is output wrapped with ssa.

Pure numpy/scipy.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from marine_gnc.core.kinematics import ssa
from marine_gnc.core.params import ParamSpec
from marine_gnc.core.validation import number, positive_finite

FORMS = ('cascade', 'third_order')


def _vec3(name: str, x, positive: bool = False, allow_inf: bool = False) -> np.ndarray:
    x = np.broadcast_to(np.asarray(x, dtype=float), (3,)).copy()
    if np.any(np.isnan(x)) or (not allow_inf and not np.all(np.isfinite(x))):
        raise ValueError(f'{name} must be finite, got {x}')
    if positive and np.any(x <= 0):
        raise ValueError(f'{name} must be positive, got {x}')
    return x


class ReferenceModel3:
    """Third-order reference model in (North, East, heading).

    Parameters
    ----------
    wn : float or (3,) array_like
        Natural frequency per DOF (rad/s).
    zeta : float or (3,) array_like
        Relative damping ratio per DOF (1 gives a step response without overshoot).
    v_max, a_max : float or (3,) array_like, optional
        Velocity and acceleration saturation per DOF (m/s, rad/s; m/s^2, rad/s^2); inf = none.
    heading_index : int or None
        Index of the angle in the vector (2), handled with ssa; None for no angle.

    Examples
    --------
    >>> ref = ReferenceModel3(wn=0.05)
    >>> ref.reset([0.0, 0.0, 0.0])
    >>> eta_d, eta_d_dot, eta_d_ddot = ref.update([10.0, 10.0, 0.5], dt=0.1)
    """

    def __init__(self, wn=0.05, zeta=1.0, v_max=math.inf, a_max=math.inf,
                 heading_index: int | None = 2):
        self.heading_index = heading_index
        self.configure(wn, zeta, v_max, a_max)
        self.reset(np.zeros(3))

    def configure(self, wn=None, zeta=None, v_max=None, a_max=None) -> None:
        """Change the filter parameters (all checked first), keeping its state."""
        new = (_vec3('wn', self.wn if wn is None else wn, positive=True),
               _vec3('zeta', self.zeta if zeta is None else zeta, positive=True),
               _vec3('v_max', self.v_max if v_max is None else v_max, positive=True,
                     allow_inf=True),
               _vec3('a_max', self.a_max if a_max is None else a_max, positive=True,
                     allow_inf=True))
        for a in new:
            # read-only: the per-DOF float parameters of update (_dof_params) are built from
            # them, an in-place change would leave those behind
            a.flags.writeable = False
        self.wn, self.zeta, self.v_max, self.a_max = new
        self._saturated = bool(np.any(np.isfinite(self.v_max)) or np.any(np.isfinite(self.a_max)))
        self._Phi: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._per_dof_limits()

    def __setstate__(self, state: dict) -> None:
        # a copy (copy.deepcopy, pickle) gets writeable arrays: read-only again, as built
        self.__dict__.update(state)
        for k in ('wn', 'zeta', 'v_max', 'a_max', '_v_lim', '_a_lim'):
            if k in state:
                state[k].flags.writeable = False

    def _per_dof_limits(self) -> None:
        """The limits the field uses are v_max and a_max per DOF (the normal case)."""
        self._set_limits(self.v_max, self.a_max)

    def _set_limits(self, v_lim: np.ndarray, a_lim: np.ndarray) -> None:
        """The limits the field uses (read-only), and the per-DOF parameters of the float
        RK4 of :meth:`update` from them: (wn, wn^2, 2 zeta wn, v_lim, a_lim) per DOF. The
        only writer of the limits, called by every change of them or of wn and zeta
        (:meth:`configure` through :meth:`_per_dof_limits`)."""
        v_lim.flags.writeable = False
        a_lim.flags.writeable = False
        self._v_lim, self._a_lim = v_lim, a_lim
        self._dof_params = tuple(
            (w, w * w, 2.0 * z * w, vm, am) for w, z, vm, am in
            zip(self.wn.tolist(), self.zeta.tolist(), v_lim.tolist(), a_lim.tolist()))

    @property
    def saturated(self) -> bool:
        """True when any velocity or acceleration limit is finite."""
        return self._saturated

    def reset(self, eta, eta_dot=None) -> None:
        """Start at rest (or with velocity ``eta_dot``) at ``eta`` with setpoint ``eta``."""
        eta = _vec3('eta', eta)
        self._rf = eta.copy()                # first-order filter state, unwrapped
        self._x = eta.copy()                 # eta_d, unwrapped
        self._v = np.zeros(3) if eta_dot is None else _vec3('eta_dot', eta_dot)
        self._a = np.zeros(3)
        self._r = eta.copy()                 # setpoint, unwrapped
        self._per_dof_limits()

    def restart(self, eta, dofs: tuple[int, ...] = (0, 1, 2),
                pair: tuple[int, int] | None = (0, 1)) -> None:
        """Restart the DOF ``dofs`` at rest at ``eta`` (the others and the setpoint kept):
        the reference then moves from there to the setpoint within its limits.

        With ``pair`` (North and East), those two DOF run a straight line to the setpoint
        with the smaller of their ``v_max`` as the speed and of their ``a_max`` as the
        acceleration along it (each DOF's limit times its direction cosine, so the speed
        over ground stays within the limit, where per-DOF limits allow sqrt(2) times it on
        a diagonal), until the next :meth:`set_setpoint`, :meth:`reset` or
        :meth:`configure`. For a state outage: the reference restarts where the vessel
        drifted to, and the way back keeps the limits as speeds.
        """
        eta = _vec3('eta', eta)
        for i in dofs:
            self.restart_dof(i, float(eta[i]))
        if pair is None:
            self._per_dof_limits()
            return
        i, j = pair
        d = self._r[[i, j]] - self._x[[i, j]]
        n = math.hypot(float(d[0]), float(d[1]))
        if n == 0.0:
            self._per_dof_limits()
            return
        cos = np.abs(d) / n
        v_lim, a_lim = self.v_max.copy(), self.a_max.copy()
        v_lim[[i, j]] = min(self.v_max[i], self.v_max[j]) * cos
        a_lim[[i, j]] = min(self.a_max[i], self.a_max[j]) * cos
        self._set_limits(v_lim, a_lim)

    def restart_dof(self, i: int, value: float) -> None:
        """Restart DOF ``i`` at rest at ``value`` (the setpoint kept): the reference then
        moves from there to the setpoint within its limits (a law that steered this DOF
        itself hands it back)."""
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f'restart value must be finite, got {value}')
        self._rf[i] = self._x[i] = value
        self._v[i] = self._a[i] = 0.0
        if i == self.heading_index:
            self._r[i] = value + ssa(self._r[i] - value)

    def set_setpoint(self, r) -> None:
        """New setpoint r (heading in any wrap; the reference takes the shortest turn)."""
        r = _vec3('setpoint', r)
        h = self.heading_index
        if h is not None:
            r[h] = self._x[h] + ssa(r[h] - self._x[h])
        self._r = r
        self._per_dof_limits()

    def retarget(self, r) -> None:
        """New setpoint r followed from where the reference is: the first-order stage
        restarts at the reference position (its memory of the old setpoint dropped), the
        position, velocity and acceleration states are kept. At rest on the old setpoint
        this is :meth:`set_setpoint`."""
        self._rf = self._x.copy()
        self.set_setpoint(r)

    @property
    def setpoint(self) -> np.ndarray:
        """Current setpoint (heading wrapped)."""
        return self._wrap(self._r.copy())

    def _wrap(self, x: np.ndarray) -> np.ndarray:
        if self.heading_index is not None:
            x[self.heading_index] = ssa(x[self.heading_index])
        return x

    def _exact(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-DOF discrete (Phi, Gamma) of the linear cascade for step dt (cached)."""
        if dt not in self._Phi:
            Phi = np.zeros((3, 3, 3))
            Gam = np.zeros((3, 3))
            for i in range(3):
                w, z = self.wn[i], self.zeta[i]
                # state s = [r_f, x, v]; s' = A s + b r
                A = np.array([[-w, 0.0, 0.0], [0.0, 0.0, 1.0], [w * w, -w * w, -2 * z * w]])
                b = np.array([w, 0.0, 0.0])
                Md = scipy.linalg.expm(np.block([[A, b[:, None]], [np.zeros((1, 4))]]) * dt)
                Phi[i], Gam[i] = Md[:3, :3], Md[:3, 3]
            if len(self._Phi) > 8:
                self._Phi.clear()
            self._Phi[dt] = (Phi, Gam)
        return self._Phi[dt]

    def field_reference(self, s: np.ndarray) -> np.ndarray:
        """The saturated vector field of the cascade on arrays, the oracle of the per-DOF
        float RK4 in :meth:`update` (issue 23).

        ``s`` = [r_f, eta_d, eta_d_dot] (3 x 3, one column per DOF); returns its derivative:
        r_f' = wn (r - r_f), eta_d' = sat(v), eta_d'' = sat(wn^2 (r_f - eta_d) - 2 zeta wn
        sat(v)), zero where v sits on its limit and the acceleration points outwards
        (Fossen (2021) Section 10.2.1, (13.210) as a cascade).
        """
        rf, x, v = s
        w, z = self.wn, self.zeta
        v_s = np.clip(v, -self._v_lim, self._v_lim)
        a = np.clip(w * w * (rf - x) - 2.0 * z * w * v_s, -self._a_lim, self._a_lim)
        a = np.where((np.abs(v) >= self._v_lim) & (np.sign(a) == np.sign(v)), 0.0, a)
        return np.array([w * (self._r - rf), v_s, a])

    def update_reference(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`update` of a saturated model (no new setpoint) in matrix form: classical
        RK4 of :meth:`field_reference`, v clipped to its limit, a from the field."""
        s = np.array([self._rf, self._x, self._v])
        f = self.field_reference
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s[2] = np.clip(s[2], -self._v_lim, self._v_lim)
        self._rf, self._x, self._v = s[0].copy(), s[1].copy(), s[2].copy()
        self._a = f(s)[2]
        return self.output()

    def update(self, r=None, dt: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt`` and return (eta_d, eta_d_dot, eta_d_ddot).

        Parameters
        ----------
        r : (3,) array_like, optional
            New setpoint (same as :meth:`set_setpoint`); None keeps the current one.
        dt : float
            Step (s), positive and finite.
        """
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be positive and finite, got {dt}')
        if r is not None:
            self.set_setpoint(r)
        if not self.saturated:
            Phi, Gam = self._exact(float(dt))
            s = np.array([self._rf, self._x, self._v])     # (3 states, 3 DOF)
            s = np.einsum('ijk,ki->ji', Phi, s) + Gam.T * self._r
            self._rf, self._x, self._v = s
            w, z = self.wn, self.zeta
            self._a = w * w * (self._rf - self._x) - 2.0 * z * w * self._v
        else:
            self._update_saturated(float(dt))
        h = self.heading_index
        if h is not None and abs(self._x[h]) > 2.0 * math.pi:
            self._recentre(h)
        return self.output()

    def _recentre(self, h: int) -> None:
        """Re-centre the unwrapped heading states by whole turns (keeps them bounded)."""
        shift = 2.0 * math.pi * round(self._x[h] / (2.0 * math.pi))
        self._x[h] -= shift
        self._rf[h] -= shift
        self._r[h] -= shift

    def _update_saturated(self, dt: float) -> None:
        """The step of :meth:`update` of a saturated model: per DOF a classical RK4 of
        :func:`_field` on Python floats (the DOF are decoupled, and a dozen numpy calls on
        3-vectors cost more than the arithmetic), v clipped to its limit, a from the field;
        the matrix form is :meth:`update_reference`."""
        h, d6 = 0.5 * dt, dt / 6.0
        rfs, xs, vs = self._rf.tolist(), self._x.tolist(), self._v.tolist()
        acc = [0.0, 0.0, 0.0]
        for i, (r, p) in enumerate(zip(self._r.tolist(), self._dof_params)):
            rfs[i], xs[i], vs[i], acc[i] = _rk4_dof(rfs[i], xs[i], vs[i], r, p, dt, h, d6)
        self._rf[:], self._x[:], self._v[:], self._a[:] = rfs, xs, vs, acc

    def output(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Current (eta_d, eta_d_dot, eta_d_ddot), heading of eta_d wrapped to [-pi, pi)."""
        return self._wrap(self._x.copy()), self._v.copy(), self._a.copy()


def _field(rf: float, x: float, v: float, w: float, ww: float, zw2: float, r: float,
           vm: float, am: float) -> tuple[float, float, float]:
    """The saturated vector field of the cascade of one DOF at (r_f, x, v) on Python floats:
    (r_f', eta_d', eta_d''), :meth:`ReferenceModel3.field_reference` for one DOF.

    ``ww`` = wn^2, ``zw2`` = 2 zeta wn. The same IEEE operations in the same order as the
    array form (bit for bit); the clips as comparisons, not min(max()) (the same value, a
    NaN passed on as by min/max, at half the cost of the builtin calls). At the velocity
    limit the acceleration outwards is zeroed (no wind-up of v): |v| >= vm with sign(a) =
    sign(v) is v >= vm and a > 0, or v <= -vm and a < 0.
    """
    v_s = vm if v > vm else (-vm if v < -vm else v)
    a = ww * (rf - x) - zw2 * v_s
    a = am if a > am else (-am if a < -am else a)
    if (v >= vm and a > 0.0) or (v <= -vm and a < 0.0):
        a = 0.0
    return w * (r - rf), v_s, a


def _rk4_dof(rf0: float, x0: float, v0: float, r: float, p: tuple, dt: float, h: float,
             d6: float) -> tuple[float, float, float, float]:
    """One classical RK4 step of :func:`_field` for one DOF, ``p`` = (wn, wn^2, 2 zeta wn,
    v_lim, a_lim), h = dt / 2, d6 = dt / 6: (r_f, eta_d, eta_d' clipped to v_lim, eta_d''
    of the field there)."""
    w, ww, zw2, vm, am = p
    a1, b1, c1 = _field(rf0, x0, v0, w, ww, zw2, r, vm, am)
    a2, b2, c2 = _field(rf0 + h * a1, x0 + h * b1, v0 + h * c1, w, ww, zw2, r, vm, am)
    a3, b3, c3 = _field(rf0 + h * a2, x0 + h * b2, v0 + h * c2, w, ww, zw2, r, vm, am)
    a4, b4, c4 = _field(rf0 + dt * a3, x0 + dt * b3, v0 + dt * c3, w, ww, zw2, r, vm, am)
    rf = rf0 + d6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    x = x0 + d6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    v = v0 + d6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    v = vm if v > vm else (-vm if v < -vm else v)
    return rf, x, v, _field(rf, x, v, w, ww, zw2, r, vm, am)[2]


class AutopilotReference:
    """Third-order heading reference model (13.210) with rate and acceleration limits.

    Wraps :class:`marine_gnc.control.reference.ReferenceModel3` (the cascade of a low-pass
    filter and a mass-damper-spring, saturated), heading only; turns the short way. (The LOS
    guidance's filter is :class:`HeadingReference`.)
    """

    #: the autopilot's ``reference.*`` parameters
    PARAMS = (
        ParamSpec('reference.wn', 0.03, 'heading reference natural frequency (rad/s)',
                  'rad/s', lo=1e-4, hi=10.0),
        ParamSpec('reference.zeta', 1.0, 'heading reference damping', lo=0.1, hi=10.0),
        ParamSpec('reference.r_max', math.radians(0.5), 'reference yaw-rate limit (rad/s)',
                  'rad/s', lo=1e-5, hi=10.0),
        ParamSpec('reference.a_max', math.radians(0.05),
                  'reference yaw-acceleration limit (rad/s^2)', 'rad/s^2', lo=1e-6,
                  hi=10.0),
    )

    @staticmethod
    def params_kwargs(values: dict) -> dict:
        """Keyword arguments of the constructor / :meth:`configure` from ``reference.*``."""
        return {'wn': values['reference.wn'], 'zeta': values['reference.zeta'],
                'r_max': values['reference.r_max'], 'a_max': values['reference.a_max']}

    @classmethod
    def from_params(cls, values: dict) -> 'AutopilotReference':
        """The reference model of parameter ``values`` (ValueError names a bad value)."""
        return cls(**cls.params_kwargs(values))

    def __init__(self, wn: float = 0.03, zeta: float = 1.0, r_max: float = math.radians(0.5),
                 a_max: float = math.radians(0.05)):
        self._ref = ReferenceModel3(**self._kwargs(wn, zeta, r_max, a_max))

    @staticmethod
    def _kwargs(wn, zeta, r_max, a_max) -> dict:
        return dict(wn=[1.0, 1.0, number('wn', wn, 0.0, lo_open=True)],
                    zeta=[1.0, 1.0, number('zeta', zeta, 0.0, lo_open=True)],
                    v_max=[math.inf, math.inf, number('r_max', r_max, 0.0, True, True)],
                    a_max=[math.inf, math.inf, number('a_max', a_max, 0.0, True, True)])

    def configure(self, wn: float, zeta: float, r_max: float, a_max: float) -> None:
        """New filter parameters (all checked first), keeping the state."""
        self._ref.configure(**self._kwargs(wn, zeta, r_max, a_max))

    def reset(self, psi: float, r: float = 0.0) -> None:
        """Start at heading ``psi`` (and rate ``r``) with setpoint ``psi``."""
        self._ref.reset([0.0, 0.0, psi], [0.0, 0.0, r])

    def set_setpoint(self, psi_ref: float) -> None:
        """New heading setpoint (any wrap)."""
        self._ref.set_setpoint([0.0, 0.0, psi_ref])

    @property
    def setpoint(self) -> float:
        return float(self._ref.setpoint[2])

    def update(self, dt: float) -> tuple[float, float, float]:
        """Advance by ``dt``; returns (psi_d, r_d, r_d_dot)."""
        x, v, a = self._ref.update(dt=dt)
        return float(x[2]), float(v[2]), float(a[2])


def third_order(wn: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the third-order reference wn^3 / ((s + wn)(s^2 + 2 zeta wn s + wn^2)) in
    companion form, state [x_d, x_d_dot, x_d_ddot] (the depth reference (13.210) and the
    heading reference's ``'third_order'`` form)."""
    w, z = wn, zeta
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                  [-w ** 3, -(2 * z + 1) * w ** 2, -(2 * z + 1) * w]])
    return A, np.array([0.0, 0.0, w ** 3])


class HeadingReference:
    """psi_d, r_d, r_d_dot from a (jumping) LOS heading command (Remark 13.1).

    Parameters
    ----------
    form : str
        ``cascade`` (three first-order filters, time constant ``T``) or ``third_order``
        (``wn``, ``zeta``), see the module docstring.
    T : float
        Time constant of each first-order filter (s), > 0.
    wn, zeta : float
        Natural frequency (rad/s) and relative damping of the third-order model, > 0.
    r_max : float
        Optional limit on |r_d| (rad/s, applied to the output only, inf = none).

    Examples
    --------
    >>> ref = HeadingReference(T=1.0)
    >>> ref.reset(0.0)
    >>> psi_d, r_d, r_d_dot = ref.update(1.0, dt=0.1)
    """

    def __init__(self, form: str = 'cascade', T: float = 1.0, wn: float = 1.0,
                 zeta: float = 1.0, r_max: float = math.inf):
        if form not in FORMS:
            raise ValueError(f'form must be one of {FORMS}, got {form!r}')
        self.form = form
        self.T = positive_finite('T', T)
        self.wn = positive_finite('wn', wn)
        self.zeta = positive_finite('zeta', zeta)
        if not r_max > 0.0:
            raise ValueError(f'r_max must be > 0, got {r_max}')
        self.r_max = float(r_max)
        if form == 'cascade':
            a = 1.0 / self.T
            self.A = np.array([[-a, 0.0, 0.0], [a, -a, 0.0], [0.0, a, -a]])
            self.b = np.array([a, 0.0, 0.0])
        else:
            self.A, self.b = third_order(self.wn, self.zeta)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.x = np.zeros(3)
        self.started = False

    def reset(self, psi: float, r: float = 0.0) -> None:
        """Start at rest at heading ``psi`` (rad) with turn rate ``r`` (cascade: at rest)."""
        if not (math.isfinite(psi) and math.isfinite(r)):
            raise ValueError('reset heading and rate must be finite')
        if self.form == 'cascade':
            self.x = np.array([psi, psi, psi], dtype=float)
        else:
            self.x = np.array([psi, r, 0.0], dtype=float)
        self.started = True

    def _input_anchor(self) -> float:
        """Unwrapped angle the next input is unwrapped next to."""
        return self.x[0]

    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        if dt not in self._cache:
            n = 3
            Mx = np.zeros((n + 1, n + 1))
            Mx[:n, :n] = self.A * dt
            Mx[:n, n] = self.b * dt
            E = scipy.linalg.expm(Mx)
            self._cache[dt] = (E[:n, :n], E[:n, n])
            if len(self._cache) > 64:
                self._cache.pop(next(iter(self._cache)))
        return self._cache[dt]

    def outputs(self) -> tuple[float, float, float]:
        """(psi_d wrapped, r_d, r_d_dot) of the current filter state."""
        x = self.x
        if self.form == 'cascade':
            a = 1.0 / self.T
            r_d = a * (x[1] - x[2])
            r_d_dot = a * (a * (x[0] - x[1]) - r_d)
            psi_d = x[2]
        else:
            psi_d, r_d, r_d_dot = x
        r_d = max(-self.r_max, min(self.r_max, r_d))
        return float(ssa(psi_d)), float(r_d), float(r_d_dot)

    def update(self, psi_los: float, dt: float) -> tuple[float, float, float]:
        """Advance by ``dt`` (s) with input ``psi_los`` (rad) held; return (psi_d, r_d, r_d_dot).

        The first call without :meth:`reset` starts the filter at ``psi_los``.
        """
        if not math.isfinite(psi_los):
            raise ValueError(f'heading input must be finite, got {psi_los}')
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f'dt must be >= 0 and finite, got {dt}')
        if not self.started:
            self.reset(psi_los)
        u = self._input_anchor() + ssa(psi_los - self._input_anchor())
        if dt > 0.0:
            Phi, gam = self._discrete(dt)
            self.x = Phi @ self.x + gam * u
        # keep the unwrapped state bounded: shift all angle states by whole turns
        if self.form == 'cascade':
            k = round(self.x[2] / (2 * math.pi))
            if k:
                self.x = self.x - 2 * math.pi * k
        else:
            k = round(self.x[0] / (2 * math.pi))
            if k:
                self.x[0] -= 2 * math.pi * k
        return self.outputs()


class SpeedReference:
    """u_d and u_d_dot from a speed command through a first-order low-pass filter, time
    constant ``T`` (s); integrated exactly for a zero-order-hold input."""

    def __init__(self, T: float = 5.0):
        self.T = positive_finite('T', T)
        self.u_d = None
        self.u_cmd = 0.0

    def reset(self, u: float) -> None:
        """Start at speed ``u`` (m/s)."""
        if not math.isfinite(u):
            raise ValueError('speed must be finite')
        self.u_d = float(u)

    def update(self, u_cmd: float, dt: float) -> tuple[float, float]:
        """Advance by ``dt`` toward ``u_cmd``; return (u_d, u_d_dot)."""
        if not (math.isfinite(u_cmd) and math.isfinite(dt) and dt >= 0.0):
            raise ValueError('speed command and dt must be finite (dt >= 0)')
        if self.u_d is None:
            self.u_d = float(u_cmd)
        self.u_cmd = float(u_cmd)
        self.u_d = u_cmd + (self.u_d - u_cmd) * math.exp(-dt / self.T)
        return self.u_d, (u_cmd - self.u_d) / self.T
