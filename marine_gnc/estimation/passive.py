"""Nonlinear passive DP observer with wave filtering and bias (Fossen (2011) §11.4.1).

Fossen and Strand (1999), the observer of (11.128)-(11.132) for the DP model (13.447)-(13.450)
with the WF model of §11.3.6:

    xi_hat_dot  = A_w xi_hat + K_1(omega_0) y_tilde                         WF motion
    eta_hat_dot = R(y_psi) nu_hat + K_2 y_tilde                             LF pose, NED
    b_hat_dot   = -T_b^-1 b_hat + K_3 y_tilde                               bias, NED
    M nu_hat_dot = -D nu_hat + R^T(y_psi) b_hat + tau + R^T(y_psi) K_4 y_tilde
    y_hat = eta_hat + C_w xi_hat,  y_tilde = y - y_hat (heading wrapped)

The rotation uses the *measured* heading y_psi, which is what makes the error dynamics a
linear time-varying system with a passive, UGES-proof structure (no linearization). Gains from
the wave peak frequency omega_0, the notch damping zeta_n > lambda and the cut-off frequency
omega_c > omega_0 (Fossen (2011) (11.138)-(11.141)), per DOF i:

    K_1 = [diag(-2 (zeta_n - lambda) omega_c / omega_0); diag(2 omega_0 (zeta_n - lambda))]
    K_2 = diag(omega_c)
    1 / T_b << K_3 / K_4 < omega_0 < omega_c

K_3 and K_4 are given in acceleration units (per unit mass) here and scaled by the mass of the
vessel (the mean of M11 and M22 North and East, so that the gains are the same in every
horizontal direction, and M33 in yaw): the book's ranges then hold for any vessel size.

Discretization. With the measured heading frozen over a step (the heading update rate is high),
the observer is linear. In vessel-parallel coordinates (R^T applied to the North/East pairs of
xi, eta and b, R = R(y_psi) of (13.540)) the injection gains become R^T K_i R. K_1 and K_2 are
the same in North and East, so they are unchanged; K_3 and K_4 are unchanged when k4 is the
same North and East (the default):

- k4 North = East: the vessel-parallel model does not depend on psi, so the exact
  zero-order-hold transition for (tau, y) held over dt is one matrix exponential per step
  length and injection mask (cached) and a rotation per step.
- k4 North != East: R^T diag(k_N, k_E) R depends on psi (it is m I + d (cos 2psi J -
  sin 2psi K), :func:`marine_gnc.estimation.common.rot2_split`), and the exponential of the
  model does not split like the Kalman filter's noise integral does. The model is then
  discretized directly for the heading of the step: one scaled matrix exponential
  (:func:`marine_gnc.estimation.common.scaled_expm`, bias as an acceleration) of the
  vessel-parallel model with the rotated K_3, K_4, kept in a small cache keyed by the exact
  (dt, mask, psi), so a heading held over several steps costs one exponential (a new
  heading every step: about 250 us per predict against 50 us on the cached path).

Both are exact for the frozen-heading model (test/unit/test_discretization.py: 1e-9 against a
brute-force discretization of the NED model). Hand-written (no library has this observer);
the structure follows :mod:`marine_gnc.estimation.kalman` so that either observer runs behind
the same node shell.

Measurements come at their own rates: the last accepted position is injected while it is not
older than ``position_hold`` and the heading while not older than ``heading_hold``; after that
that measurement's injection is switched off (dead reckoning on the model, as the Kalman filter
does with no update). Outliers are refused by a gate on the innovation magnitude (the passive
observer has no covariance to build a chi-square gate from); after
``max_consecutive_rejections`` in a row the measurement is believed and that part of the state
is re-initialized, as in :class:`marine_gnc.estimation.kalman.DPKalmanFilter`.

State order as the Kalman filter: x = [xi (6), eta (3), b (3), nu (3)]. Pure numpy/scipy.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, fields
import math
from typing import Sequence

import numpy as np
from scipy.linalg import expm

from marine_gnc.estimation.common import (cached, MeasurementCounters, PositionWatch,
                                          scaled_expm)
from marine_gnc.estimation.kalman import BIAS, ETA, NU, NX, wave_model, XI2
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.core.validation import finite_array, finite_scalar, vec3


@dataclass
class PassiveParams:
    """Tuning of :class:`PassiveObserver`. Vectors are (North/surge, East/sway, yaw).

    Attributes
    ----------
    wave_period : float
        Peak period Tp of the WF motion (s); omega_0 = 2 pi / Tp in all DOF.
    wave_damping : float
        Relative damping lambda of the WF model (0.1 typical, Fossen §8.2.4).
    notch_damping : float
        zeta_n of the notch, > lambda (1.0 typical): the depth/width of the WF notch.
    cutoff_ratio : float
        omega_c / omega_0 (> 1; 1.2 gives omega_c about 1.1 omega_0 in Fossen's example).
    k4 : 3-vector
        K_4 per unit mass (1/s^2): velocity injection. North and East may differ (the
        discretization is exact either way; equal values take the cheaper cached path).
    k3_ratio : float
        K_3 / K_4 (1/s), must satisfy 1/T_b << K_3/K_4 < omega_0.
    bias_time_constant : float
        T_b (s), same in all DOF; ``math.inf``: random-walk (integral) bias.
    position_gate, heading_gate : float
        Innovation magnitude above which a measurement is refused as an outlier (m, rad).
    max_consecutive_rejections : int
        Rejections in a row after which that part of the state is re-initialized (0: never).
    position_hold, heading_hold : float
        A measurement is injected for at most this long after its stamp (s).
    dead_reckoning_after : float
        Position age (s) after which :attr:`PassiveObserver.dead_reckoning` is true.
    position_std, heading_std : float
        Nominal covariance reported with the estimate (the passive observer computes none):
        the measurement noise (m, rad).
    """

    wave_period: float = 9.0
    wave_damping: float = 0.1
    notch_damping: float = 1.0
    cutoff_ratio: float = 1.2
    k4: Sequence[float] = (0.05, 0.05, 0.05)
    k3_ratio: float = 0.05
    bias_time_constant: float = 1000.0
    position_gate: float = 10.0
    heading_gate: float = math.radians(10.0)
    max_consecutive_rejections: int = 10
    position_hold: float = 1.0
    heading_hold: float = 1.0
    dead_reckoning_after: float = 2.0
    position_std: float = 0.3
    heading_std: float = math.radians(0.1)

    def validated(self) -> 'PassiveParams':
        """A checked copy (vectors as arrays); ValueError names the field and the rule."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in ('wave_period', 'wave_damping', 'notch_damping', 'cutoff_ratio',
                     'k3_ratio', 'bias_time_constant', 'position_gate', 'heading_gate',
                     'position_hold', 'heading_hold', 'dead_reckoning_after',
                     'position_std', 'heading_std'):
            v = out[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) \
                    or not v > 0 or (math.isinf(v) and name != 'bias_time_constant'):
                raise ValueError(f'{name} must be a positive number, got {v!r}')
            out[name] = float(v)
        k4 = vec3('k4', out['k4'])
        if np.any(k4 <= 0):
            raise ValueError(f'k4 must be > 0, got {k4.tolist()}')
        out['k4'] = k4
        n = out['max_consecutive_rejections']
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f'max_consecutive_rejections must be an int >= 0, got {n!r}')
        p = PassiveParams(**out)
        w0 = 2.0 * math.pi / p.wave_period
        if not p.notch_damping > p.wave_damping:
            raise ValueError(f'notch_damping ({p.notch_damping}) must exceed wave_damping '
                             f'({p.wave_damping}): zeta_n > lambda')
        if not p.cutoff_ratio > 1.0:
            raise ValueError(f'cutoff_ratio must be > 1 (omega_c > omega_0), got '
                             f'{p.cutoff_ratio}')
        if not p.k3_ratio < w0:
            raise ValueError(f'k3_ratio ({p.k3_ratio} 1/s) must be < omega_0 ({w0:.3f} '
                             'rad/s): K3/K4 < omega_0 < omega_c')
        if not p.k3_ratio > 1.0 / p.bias_time_constant:
            raise ValueError(f'k3_ratio ({p.k3_ratio} 1/s) must be > 1/T_b '
                             f'({1.0 / p.bias_time_constant:.3g} 1/s)')
        return p


def passive_gains(params: PassiveParams, M) -> dict:
    """K_1 (6x3), K_2, K_3, K_4 (3x3) of the passive observer ((11.138)-(11.141)).

    K_3 = k3_ratio K_4 and K_4 = diag(k4) * diag(m_h, m_h, M33), m_h = (M11 + M22) / 2.
    """
    p = params.validated()
    M = np.asarray(M, dtype=float)
    w0 = 2.0 * math.pi / p.wave_period
    wc = p.cutoff_ratio * w0
    dz = p.notch_damping - p.wave_damping
    K1 = np.vstack((np.eye(3) * (-2.0 * dz * wc / w0), np.eye(3) * (2.0 * w0 * dz)))
    K2 = np.eye(3) * wc
    m_h = 0.5 * (M[0, 0] + M[1, 1])
    K4 = np.diag(p.k4 * np.array([m_h, m_h, M[2, 2]]))
    K3 = p.k3_ratio * K4
    return {'K1': K1, 'K2': K2, 'K3': K3, 'K4': K4, 'omega_0': w0, 'omega_c': wc}


@dataclass
class PassiveCounters(MeasurementCounters):
    """Measurement book-keeping of :class:`PassiveObserver`."""

    last_position_innovation: float = float('nan')
    last_heading_innovation: float = float('nan')


class PassiveObserver(PositionWatch):
    """The passive observer (Fossen & Strand 1999) with the API of ``DPKalmanFilter``.

    Parameters
    ----------
    M, D : array_like
        3x3 mass and linear damping matrices.
    params : PassiveParams, optional
    antenna : array_like, optional
        GNSS lever arm in base_link_frd (x, y used).

    Notes
    -----
    :meth:`predict` integrates the observer over dt with tau and the held measurements;
    :meth:`update_position` / :meth:`update_heading` gate and store a new measurement, which
    is injected from then on. The first position fix (with a heading) initializes the state.
    """

    def __init__(self, M, D, params: PassiveParams | None = None, antenna=(0.0, 0.0, 0.0)):
        self._take_model(M, D, antenna)
        self.params = (params or PassiveParams()).validated()
        self.gains = passive_gains(self.params, M)
        self._build_model()
        self._cache: OrderedDict = OrderedDict()
        self._S = np.eye(NX)
        self.x_ = np.zeros(NX)
        self.initialized = False
        self.counters = PassiveCounters()
        self.position_age = math.inf
        self.heading_age = math.inf
        self.time = 0.0
        self._y = np.zeros(3)           # held measurement [N, E, psi] (lever arm removed)

    # ------------------------------------------------------------------ model
    def _build_model(self) -> None:
        """Vessel-parallel A_0 and the input matrices for tau and y (before injection)."""
        p, g = self.params, self.gains
        w0 = g['omega_0']
        Minv = np.linalg.inv(self.M)
        A = np.zeros((NX, NX))
        A[0:6, 0:6] = wave_model(np.full(3, w0), np.full(3, p.wave_damping))
        A[ETA, NU] = np.eye(3)
        if math.isfinite(p.bias_time_constant):
            A[BIAS, BIAS] = -np.eye(3) / p.bias_time_constant
        A[NU, BIAS] = Minv
        A[NU, NU] = -Minv @ self.D
        # injection of y_tilde = y - (eta + eta_w)
        K = np.zeros((NX, 3))
        K[0:6, :] = g['K1']
        K[ETA, :] = g['K2']
        K[BIAS, :] = g['K3']
        K[NU, :] = Minv @ g['K4']
        C = np.zeros((3, NX))
        C[:, XI2] = np.eye(3)
        C[:, ETA] = np.eye(3)
        B = np.zeros((NX, 3))
        B[NU, :] = Minv
        self._A_open, self._K, self._C, self._B = A, K, C, B
        K4 = g['K4']
        self._isotropic = bool(K4[0, 0] == K4[1, 1])
        m_h = 0.5 * (self.M[0, 0] + self.M[1, 1])
        fs = np.array([m_h, m_h, self.M[2, 2]])
        self._tx = np.ones(NX)
        self._tx[BIAS] = fs                      # bias as an acceleration in the scaled model
        self._tu = np.concatenate((fs, np.ones(3)))     # tau likewise; y in m, rad
        self._Minv = Minv

    def _discrete(self, dt: float, inject: tuple[bool, bool]) -> tuple[np.ndarray, np.ndarray]:
        """Phi_0 and Gamma_0 = [Gamma_tau, Gamma_y] for step dt and injection mask (cached)."""
        def make():
            K, A = self._injected(self._K.copy(), inject)
            G = np.hstack((self._B, K))
            n, m = NX, G.shape[1]
            Z = np.zeros((n + m, n + m))
            Z[:n, :n] = A
            Z[:n, n:] = G
            E = expm(Z * dt)
            return E[:n, :n], E[:n, n:]
        return cached(self._cache, (round(dt * 1e9), inject), make)

    def _injected(self, K: np.ndarray, inject: tuple[bool, bool]
                  ) -> tuple[np.ndarray, np.ndarray]:
        """K with the columns of the measurements not injected zeroed (in place: position,
        heading), and A - K C."""
        if not inject[0]:
            K[:, 0:2] = 0.0
        if not inject[1]:
            K[:, 2] = 0.0
        return K, self._A_open - K @ self._C

    def _discrete_general(self, dt: float, inject: tuple[bool, bool],
                          psi: float) -> tuple[np.ndarray, np.ndarray]:
        """Phi_0, Gamma_0 of the vessel-parallel model at heading psi, for k4 North != East.

        The bias and velocity injections of the vessel-parallel model are R^T K_3 R and
        M^-1 R^T K_4 R (R = R(psi)); the diagonal injection mask commutes with R because it is
        the same North and East. One scaled exponential per (dt, mask, psi), LRU-cached.
        """
        def make():
            R = Rz(psi)
            g = self.gains
            K = self._K.copy()
            K[BIAS, :] = R.T @ g['K3'] @ R
            K[NU, :] = self._Minv @ (R.T @ g['K4'] @ R)
            K, A = self._injected(K, inject)
            return scaled_expm(A, np.hstack((self._B, K)), dt, self._tx, self._tu)
        return cached(self._cache, ('general', round(dt * 1e9), inject, psi), make)

    @property
    def error_dynamics(self) -> np.ndarray:
        """A - K C of the vessel-parallel model (all measurements injected)."""
        return self._A_open - self._K @ self._C

    # ------------------------------------------------------------------ steps
    def initialize(self, eta) -> None:
        """Start at eta (LF) with zero WF motion, velocity and bias; eta is also held as y."""
        eta = finite_array('eta', eta, (3,))
        self.x_ = np.zeros(NX)
        self.x_[ETA] = eta
        self.x_[8] = ssa(eta[2])
        self._y = self.x_[ETA].copy()
        self.initialized = True
        self.position_age = 0.0
        self.heading_age = 0.0

    def predict(self, tau, dt: float, psi_meas: float | None = None) -> None:
        """Integrate the observer over dt with tau and the held measurements (ZOH, exact).

        Parameters
        ----------
        tau : (3,) generalized control force in BODY.
        dt : float, >= 0 (0 does nothing).
        psi_meas : float, optional
            Heading for R(y_psi) over the step; default the held heading measurement.

        Raises
        ------
        ValueError
            Non-finite or wrong-size input (state unchanged).
        """
        step = self._step_inputs(tau, dt, psi_meas)
        if step is None:
            return
        tau, dt, psi_meas = step
        p = self.params
        inject = (self.position_age <= p.position_hold, self.heading_age <= p.heading_hold)
        psi = self._y[2] if psi_meas is None else psi_meas
        if self._isotropic:
            Phi0, Gam0 = self._discrete(dt, inject)
        else:
            Phi0, Gam0 = self._discrete_general(dt, inject, psi)
        c, s = math.cos(psi), math.sin(psi)
        S = self._S
        for i in (0, 3, 6, 9):          # N/E pairs of xi1, xi2, eta, b
            S[i, i] = S[i + 1, i + 1] = c
            S[i, i + 1] = -s
            S[i + 1, i] = s
        x = self.x_
        y = self._y.copy()
        # heading measured near the estimate: innovation wrapped (no 2 pi jumps)
        y[2] = x[5] + x[8] + ssa(y[2] - x[5] - x[8])
        y_p = np.array([c * y[0] + s * y[1], -s * y[0] + c * y[1], y[2]])
        xp = S.T @ x
        xp = Phi0 @ xp + Gam0 @ np.concatenate((tau, y_p))
        self.x_ = S @ xp
        if not -math.pi <= self.x_[8] < math.pi:
            shift = self.x_[8] - ssa(self.x_[8])
            self.x_[8] -= shift
        self.position_age += dt
        self.heading_age += dt

    def _gate(self, kind: str, innov: float, limit: float) -> bool:
        c = self.counters
        setattr(c, f'last_{kind}_innovation', innov)
        if innov > limit:
            setattr(c, f'{kind}_rejected', getattr(c, f'{kind}_rejected') + 1)
            c._consecutive[kind] += 1
            n = self.params.max_consecutive_rejections
            if n and c._consecutive[kind] >= n:
                return None       # believe the measurement: reset
            return False
        c._consecutive[kind] = 0
        setattr(c, f'{kind}_accepted', getattr(c, f'{kind}_accepted') + 1)
        return True

    def update_position(self, p_ant_ned, psi_meas: float) -> bool:
        """Store a GNSS antenna position (N, E[, D]) for injection (lever arm removed).

        Returns True when accepted (or used to initialize / reset), False when gated out.
        Raises ValueError on non-finite or wrong-size input (state unchanged).
        """
        z, psi_meas, first = self._position_fix(p_ant_ned, psi_meas)
        if first:
            return True
        x = self.x_
        innov = float(math.hypot(z[0] - x[6] - x[3], z[1] - x[7] - x[4]))
        ok = self._gate('position', innov, self.params.position_gate)
        if ok is None:
            self.counters.resets += 1
            self.counters._consecutive['position'] = 0
            x[[0, 1, 3, 4]] = 0.0
            x[6:8] = z
        elif not ok:
            return False
        self._y[:2] = z
        self.position_age = 0.0
        return True

    def update_heading(self, psi: float) -> bool:
        """Store a heading measurement (rad); False before initialization or when gated out."""
        psi = finite_scalar('psi', psi)
        if not self.initialized:
            return False
        x = self.x_
        innov = abs(ssa(psi - x[8] - x[5]))
        ok = self._gate('heading', innov, self.params.heading_gate)
        if ok is None:
            self.counters.resets += 1
            self.counters._consecutive['heading'] = 0
            x[[2, 5]] = 0.0
            x[8] = ssa(psi)
        elif not ok:
            return False
        self._y[2] = ssa(psi)
        self.heading_age = 0.0
        return True

    # -------------------------------------------------------------- estimates
    @property
    def x(self) -> np.ndarray:
        """Copy of the state [xi, eta, b, nu]."""
        return self.x_.copy()

    @property
    def eta(self) -> np.ndarray:
        """LF position and heading [N, E, psi] (psi wrapped)."""
        e = self.x_[ETA].copy()
        e[2] = ssa(e[2])
        return e

    @property
    def nu(self) -> np.ndarray:
        """Body velocity [u, v, r]."""
        return self.x_[NU].copy()

    @property
    def bias(self) -> np.ndarray:
        """Bias b in map_ned [N, N, Nm]."""
        return self.x_[BIAS].copy()

    @property
    def eta_w(self) -> np.ndarray:
        """WF motion [N_w, E_w, psi_w]."""
        return self.x_[XI2].copy()

    @property
    def P_eta(self) -> np.ndarray:
        """Nominal (not estimated) covariance of eta: the measurement noise."""
        p = self.params
        return np.diag([p.position_std ** 2, p.position_std ** 2, p.heading_std ** 2])

    @property
    def P_nu(self) -> np.ndarray:
        """Nominal covariance of nu: the position noise over the cut-off time."""
        p = self.params
        wc = self.gains['omega_c']
        return np.diag([(p.position_std * wc) ** 2] * 2 + [(p.heading_std * wc) ** 2])

    def state_dict(self) -> dict:
        """Diagnostics: counters, position age, dead-reckoning flag, last innovations."""
        c = self.counters
        return dict(self._watch_state(), last_position_innovation=c.last_position_innovation,
                    last_heading_innovation=c.last_heading_innovation)
