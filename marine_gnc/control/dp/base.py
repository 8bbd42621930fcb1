"""What the DP laws share: the :class:`DPLaw` interface, input checks and gain helpers.

Pure numpy, no ROS. Every law of :mod:`marine_gnc.control.dp` is a :class:`DPLaw`: it takes
the estimated state (eta in NED, nu in BODY), the reference (eta_d and its derivatives from
:class:`marine_gnc.control.reference.ReferenceModel3`) and returns the commanded generalized
force tau = [X, Y, N] in BODY, saturated per DOF if ``tau_max`` is set. Anti-windup: the
integrator is frozen while the command is saturated and integrating would push it further
into the limit, and the integral force is clamped to ``tau_max``.

Every law declares its parameters (``PARAMS``, :class:`marine_gnc.core.params.ParamSpec` rows of
the ``dp_controller`` node) and builds itself from their values (:meth:`DPLaw.from_params`).
This module imports no law; the registry of all DP laws is
:mod:`marine_gnc.control.dp.registry`.

The input checks here (:func:`_vec3`, :func:`_positive`) are not those of
:mod:`marine_gnc.core.validation`: their refusal texts (``eta must have 3 elements (surge, sway,
yaw)``, ``reference_wn must be positive and finite``) are what the laws' callers and tests
see.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.core.params import ParamSpec
from marine_gnc.core.validation import as_number


# ----------------------------------------------------------------------------- validation


def _vec3(name: str, x, positive: bool = False, nonneg: bool = False) -> np.ndarray:
    """``x`` as a new finite float 3-vector (a scalar is repeated), else ValueError naming
    ``name``; ``positive``/``nonneg``: every entry > 0 / >= 0."""
    if (type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (3,)
            and not (positive or nonneg)):
        # the common case (a state or reference vector), checked in floats: a fifth of the
        # cost of the numpy checks below
        a0, a1, a2 = x.tolist()
        if math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2):
            return np.array((a0, a1, a2))
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be numeric') from exc
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,):
        raise ValueError(f'{name} must have 3 elements (surge, sway, yaw), got shape {a.shape}')
    if not np.isfinite(a).all():
        raise ValueError(f'{name} contains NaN or Inf')
    if positive and np.any(a <= 0):
        raise ValueError(f'{name} must be positive, got {a.tolist()}')
    if nonneg and np.any(a < 0):
        raise ValueError(f'{name} must be non-negative, got {a.tolist()}')
    return a.copy()


#: the dtype of the vectors :func:`_input_floats` passes on its quick path
_F64 = np.dtype(np.float64)


def _input_floats(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind,
                  tau_ff) -> list | None:
    """The inputs of :meth:`DPLaw.update` in their order, the vectors as lists of 3 floats
    (None for an optional one given as None) and dt as a float, in the common case; None
    otherwise.

    The common case: every vector given is a float64 numpy array of shape (3,), the sum of
    all their entries is finite (then so is every entry: an Inf or NaN makes every later
    partial sum non-finite), and dt is a positive finite number. Anything else (None for
    eta, nu or eta_d, a list, a scalar, a wrong shape, a NaN, a sum that overflows) gives
    None: :meth:`DPLaw._inputs` then checks each input with :func:`_vec3` and raises its
    texts. One pass over eight vectors costs a third of eight :func:`_vec3` calls.
    """
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        return None
    vecs = [eta, nu, eta_d, eta_d_dot, eta_d_ddot, bias, tau_wind, tau_ff]
    total = 0.0
    for k in range(8):
        x = vecs[k]
        if x is None:
            if k < 3:                   # eta, nu, eta_d are required
                return None
        elif type(x) is np.ndarray and x.dtype is _F64 and x.shape == (3,):
            vecs[k] = v = x.tolist()
            total += v[0] + v[1] + v[2]
        else:
            return None
    if not math.isfinite(total):
        return None
    vecs.insert(5, float(dt))
    return vecs


def gain_param(v) -> np.ndarray | None:
    """A gain parameter value: all zeros means "from pole placement" (None)."""
    a = np.asarray(v, dtype=float)
    return None if not np.any(a) else a


def gain_matrix(name: str, K, semidefinite: bool = False) -> np.ndarray:
    """A 3x3 gain from a scalar, a diagonal (3,) or a (3, 3) matrix, checked.

    The symmetric part must be positive definite (positive semi-definite when
    ``semidefinite``), so that x^T K x > 0: the property the Lyapunov argument needs.

    Raises
    ------
    ValueError
        Wrong size, NaN/Inf, or not (semi-)definite.
    """
    a = pid_gain(name, K)
    lam = np.linalg.eigvalsh(0.5 * (a + a.T)).min()
    scale = max(np.abs(a).max(), 1e-300)
    if semidefinite:
        if lam < -1e-12 * scale:
            raise ValueError(f'{name} must be positive semi-definite (min eigenvalue of its '
                             f'symmetric part {lam:.3g})')
    elif lam <= 1e-12 * scale:
        raise ValueError(f'{name} must be positive definite (min eigenvalue of its symmetric '
                         f'part {lam:.3g})')
    return a


def pid_gain(name: str, K) -> np.ndarray:
    """A 3x3 PID gain from a scalar, 3 diagonal values, 9 row-major values or a 3x3 matrix.

    Only the size and finiteness are checked here; whether the gains are acceptable is the
    stability of the closed loop (:func:`marine_gnc.control.dp.pid.check_pid_design`).

    Raises
    ------
    ValueError
        Wrong size, non-numeric, NaN or Inf.
    """
    try:
        a = np.asarray(K, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be numeric') from exc
    if a.ndim == 0 or a.shape == (3,):
        a = np.diag(np.broadcast_to(a, (3,)))
    elif a.shape == (9,):
        a = a.reshape(3, 3)
    if a.shape != (3, 3):
        raise ValueError(f'{name} must be a scalar, 3 diagonal values or a 3x3 matrix, '
                         f'got shape {a.shape}')
    if not np.isfinite(a).all():
        raise ValueError(f'{name} contains NaN or Inf')
    return a.copy()


def _positive(name: str, v) -> float:
    """``v`` as a finite float > 0 (a bool is refused), else ValueError naming ``name``."""
    f = as_number(name, v, ' must be')
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f'{name} must be positive and finite, got {v!r}')
    return f


def _S(r: float) -> np.ndarray:
    """S(r) with R_dot(psi) = R(psi) S(r) for the yaw rotation (3x3)."""
    return np.array([[0.0, -r, 0.0], [r, 0.0, 0.0], [0.0, 0.0, 0.0]])


# ----------------------------------------------------------------------------- laws


class DPLaw:
    """Common interface of the DP laws.

    Attributes
    ----------
    name : str
        The law's name in the registry (``pid``, ``lqr``, ...).
    tau_max : numpy.ndarray or None
        Per-DOF saturation of the output (N, N, N m).
    saturated : numpy.ndarray
        Which DOF saturated in the last update.
    """

    name = ''
    #: one line for the node's ``law`` description: ``<name> (<summary>)``
    summary = ''
    #: True for a law that chooses the heading itself (wopc, wohc): the reference model's
    #: heading restarts at the vessel's when another law takes over
    owns_heading = False
    #: the node parameters the law is built from (:meth:`from_params`)
    PARAMS: tuple[ParamSpec, ...] = ()

    def __init__(self, M, D, tau_max=None, feedforward: bool = True):
        self.M = gain_matrix('M', M)
        self.D = np.asarray(D, dtype=float)
        if self.D.shape != (3, 3) or not np.all(np.isfinite(self.D)):
            raise ValueError('D must be a finite 3x3 matrix')
        self.feedforward = bool(feedforward)
        self.tau_max = None
        self.set_tau_max(tau_max)
        self.saturated = np.zeros(3, dtype=bool)
        self.z = np.zeros(3)     # integral of e = eta - eta_d, kept in NED

    @classmethod
    def from_vessel(cls, vessel, **kw) -> 'DPLaw':
        """Build with the model of a :class:`marine_gnc.models.vessel.VesselModel`."""
        raise NotImplementedError

    @staticmethod
    def common_kwargs(values: dict) -> dict:
        """The arguments every law takes from the node parameters (``tau_max``,
        ``feedforward``)."""
        return {'tau_max': values['tau_max'], 'feedforward': values['feedforward']}

    @classmethod
    def from_params(cls, vessel, values: dict) -> 'DPLaw':
        """Build from node parameter values (names of :attr:`PARAMS`, ``tau_max`` and
        ``feedforward``); ValueError with the reason when the design fails."""
        raise NotImplementedError

    def continue_from(self, old: 'DPLaw', psi: float) -> None:
        """Take over from the running law ``old`` at heading psi (bumpless transfer).

        The integral action keeps its force: ``set_integral_tau(psi, old.integral_tau(psi))``.
        """
        self.set_integral_tau(psi, old.integral_tau(psi))

    def _ned_tracking(self, eta, nu, eta_d, eta_d_dot, eta_d_ddot
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """R(psi), the NED error e = eta - eta_d (heading through ssa), its rate
        e_dot = R nu - eta_d_dot and the acceleration feedforward (eta_d_ddot, or zeros
        without ``feedforward``): the error terms of (13.194) and (13.218)."""
        R = Rz(eta[2])
        e = eta - eta_d
        e[2] = ssa(e[2])
        e_dot = R @ nu - eta_d_dot
        acc = eta_d_ddot if self.feedforward else np.zeros(3)
        return R, e, e_dot, acc

    def set_tau_max(self, tau_max) -> None:
        """Per-DOF output limit (3 positive values), or None for no saturation."""
        self.tau_max = None if tau_max is None else _vec3('tau_max', tau_max, positive=True)

    def reset(self) -> None:
        """Clear the integrator and internal states."""
        self.z = np.zeros(3)
        self.saturated = np.zeros(3, dtype=bool)

    def params(self) -> dict:
        """The tunable parameters of the law (the ones :meth:`set_gains` takes)."""
        raise NotImplementedError

    def _integral_map(self, psi: float) -> np.ndarray:
        """Matrix from the NED integral z to the BODY integral force at heading psi."""
        raise NotImplementedError

    def integral_tau(self, psi: float) -> np.ndarray:
        """The integral action's share of tau (BODY) at heading psi."""
        return self._integral_map(psi) @ self.z

    def set_integral_tau(self, psi: float, tau_i) -> None:
        """Set the integrator so that its share of tau is ``tau_i`` (BODY) at heading psi.

        Used for bumpless transfer when gains or the law change (least squares if the
        integral gain is singular, e.g. PD control).
        """
        tau_i = _vec3('tau_i', tau_i)
        self.z = np.linalg.lstsq(self._integral_map(psi), tau_i, rcond=None)[0]

    def actuators_zeroed(self) -> None:
        """Tell the law that zero thrust was commanded outside it (e.g. by a watchdog)."""

    def set_gains(self, **kw) -> None:
        """Change gains/design parameters live; all or nothing, ValueError on bad values."""
        raise NotImplementedError

    # -- shared pieces ---------------------------------------------------------------

    @staticmethod
    def _inputs(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff):
        fl = _input_floats(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff)
        if fl is not None:
            # the common case checked in one go (_input_floats): the same new arrays as
            # _vec3 gives, at a third of the cost of eight _vec3 calls
            eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff = fl
            return (np.array(eta), np.array(nu), np.array(eta_d),
                    np.zeros(3) if eta_d_dot is None else np.array(eta_d_dot),
                    np.zeros(3) if eta_d_ddot is None else np.array(eta_d_ddot), dt,
                    None if bias is None else np.array(bias),
                    None if tau_wind is None else np.array(tau_wind),
                    None if tau_ff is None else np.array(tau_ff))
        eta = _vec3('eta', eta)
        nu = _vec3('nu', nu)
        eta_d = _vec3('eta_d', eta_d)
        eta_d_dot = np.zeros(3) if eta_d_dot is None else _vec3('eta_d_dot', eta_d_dot)
        eta_d_ddot = np.zeros(3) if eta_d_ddot is None else _vec3('eta_d_ddot', eta_d_ddot)
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be positive and finite, got {dt}')
        bias = None if bias is None else _vec3('bias', bias)
        tau_wind = None if tau_wind is None else _vec3('tau_wind', tau_wind)
        tau_ff = None if tau_ff is None else _vec3('tau_ff', tau_ff)
        return eta, nu, eta_d, eta_d_dot, eta_d_ddot, float(dt), bias, tau_wind, tau_ff

    def _feedforward(self, R: np.ndarray, eta_d_dot, eta_d_ddot, bias, tau_wind, tau_ff):
        """Model, bias (13.451), wind (13.163) and external feedforward, in BODY."""
        out = np.zeros(3)
        if self.feedforward:
            # M nu_d_dot + D nu_d with nu_d = R^T eta_d_dot (the r S(r) term is neglected at
            # DP speeds), so the error dynamics are the designed ones.
            out += self.M @ (R.T @ eta_d_ddot) + self.D @ (R.T @ eta_d_dot)
        if bias is not None:
            out -= R.T @ bias
        if tau_wind is not None:
            out -= tau_wind
        if tau_ff is not None:
            out += tau_ff
        return out

    def _saturate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Saturated tau and the signed excess (tau - sat(tau)) per DOF."""
        if self.tau_max is None:
            return tau, np.zeros(3)
        # maximum/minimum: np.clip's dispatch costs twice their two calls on a 3-vector
        sat = np.minimum(np.maximum(tau, -self.tau_max), self.tau_max)
        return sat, tau - sat

    def _integrate(self, z: np.ndarray, e: np.ndarray, dt: float, dtau_dz, excess) -> np.ndarray:
        """Integrator step with conditional integration (anti-windup).

        ``dtau_dz`` maps an increment of z (NED) to the change of the BODY command; the step
        is skipped when it would drive a saturated DOF further beyond its limit.
        """
        dz = e * dt
        if not excess.any():
            return z + dz
        dtau = dtau_dz @ dz
        if np.any((excess != 0.0) & (np.sign(dtau) == np.sign(excess))):
            return z
        return z + dz

    @staticmethod
    def _clamp_integral(z: np.ndarray, Kz: np.ndarray, tau_max) -> np.ndarray:
        """Clamp the integral force Kz z (NED) to the force and moment limits."""
        if tau_max is None:
            return z
        f = Kz @ z
        fh = math.hypot(f[0], f[1])
        lim_h = max(tau_max[0], tau_max[1])
        g = f.copy()
        if fh > lim_h:
            g[:2] *= lim_h / fh
        g[2] = min(max(g[2], -tau_max[2]), tau_max[2])
        if (g == f).all():                  # np.array_equal's checks cost 2 us here
            return z
        return np.linalg.lstsq(Kz, g, rcond=None)[0]

    def update(self, eta, nu, eta_d, eta_d_dot=None, eta_d_ddot=None, dt: float = 0.1,
               bias=None, tau_wind=None, tau_ff=None) -> np.ndarray:
        """One control step; returns the commanded tau = [X, Y, N] (BODY).

        Parameters
        ----------
        eta : (3,) [N, E, psi] in NED; nu : (3,) [u, v, r] in BODY.
        eta_d, eta_d_dot, eta_d_ddot : (3,) desired pose and its NED derivatives.
        dt : float
            Time since the previous update (s); integrator and internal states advance by it.
        bias : (3,) optional
            Estimated bias b in NED (13.448); compensated by -R(psi)^T b.
        tau_wind : (3,) optional
            Estimated wind force in BODY; compensated by -tau_wind (13.163).
        tau_ff : (3,) optional
            Any further feedforward added to the command (BODY).

        Raises
        ------
        ValueError
            Wrong size or non-finite input, or a non-finite result (internal state then
            unchanged).
        """
        args = self._inputs(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias, tau_wind, tau_ff)
        tau, commit = self._law(*args)
        if not all(math.isfinite(a) for a in np.asarray(tau, dtype=float).tolist()):
            raise ValueError('control law produced a non-finite tau; state kept')
        commit()
        return tau

    def _law(self, *args):
        raise NotImplementedError
