"""The DP observer loop: one shell for the Kalman filter and the passive observer.

Pure numpy (no rclpy). :class:`ObserverLoop` is the whole decision logic of the
``kalman_observer`` and ``passive_observer`` nodes; which estimator it runs is a configuration
of :data:`REGISTRY` (robot_localization-style: one shell, the estimator by name):

- ``kalman``: :class:`marine_gnc.estimation.kalman.DPKalmanFilter`, the 15-state DP Kalman
  filter with wave filtering and bias (Fossen (2011) §11.3.6, model (13.447)-(13.450)),
- ``passive``: :class:`marine_gnc.estimation.passive.PassiveObserver`, the nonlinear passive
  observer (Fossen (2011) §11.4.1, gains (11.138)-(11.141)).

The time line (see :mod:`marine_gnc.nodes.kalman_observer` for the topics):

- GNSS fixes (``on_fix``) are applied in stamp order: a fix not older than the estimator is
  buffered and applied at the first IMU tick stamped after it (predict to the fix, update,
  predict on); a fix up to ``gnss_max_latency`` older than the estimator is moved to the
  estimator time with the estimated NED velocity (eta_dot = R(psi) nu, (2.26)) and applied at
  once; older ones, and fixes not newer than the previous fix, are refused.
- Every accepted IMU heading (``on_imu``) advances the estimator to its stamp (predict with
  the held tau, R(psi) frozen at the previous measured heading), updates the heading and
  gives an :class:`Estimate`. A heading that has not changed for ``frozen_heading_after``
  seconds is not used (dead reckoning of the heading on the model). With ``sync_tau`` a tick
  waits (:class:`marine_gnc.loops.base.HoldOne`, at most until the next IMU tick) for the tau
  computed from the previous estimate.
- The estimator input tau (``on_tau``): ``tau_source`` ``achieved`` takes
  ``allocation/achieved_tau`` while fresh (``tau_timeout``, stamp time) and ``control/tau``
  otherwise; ``commanded`` takes ``control/tau`` only; neither fresh: zero. A stream's first
  message is not used at its own stamp (the start of a run does not depend on arrival order).
- An estimate that is not finite is never returned: the estimator restarts instead.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from marine_gnc.estimation.kalman import DPKalmanFilter, KalmanParams
from marine_gnc.estimation.passive import PassiveObserver, PassiveParams
from marine_gnc.estimation.signal_checks import FrozenSignal
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.loops.base import HoldOne, Loop, OK, Refused, Status, WARN, Watchdog
#: input names (the node's topic names)
from marine_gnc.core.names import ACHIEVED_TAU, CONTROL_TAU, GNSS, IMU
from marine_gnc.core.params import check_values, defaults, ParamSpec, Registry

#: fixes buffered ahead of the IMU ticks at most (the oldest is dropped, counted)
GNSS_BUFFER = 10

#: the estimator configurations by name
REGISTRY = Registry('observer')


def three_positive(v) -> str | None:
    """Validator: three values, all > 0."""
    if len(v) != 3:
        return f'needs 3 values, got {len(v)}'
    if min(v) <= 0:
        return 'values must be > 0'
    return None


def _counts(s: dict) -> dict:
    """The /diagnostics values both estimators report from their ``state_dict``."""
    return {
        'initialized': s['initialized'],
        'position_age': f'{s["position_age"]:.2f}',
        'dead_reckoning': s['dead_reckoning'],
        'gnss_accepted': s['position_accepted'],
        'gnss_outliers': s['position_rejected'],
        'heading_accepted': s['heading_accepted'],
        'heading_outliers': s['heading_rejected'],
        'resets': s['resets'],
    }


#: what an estimate publishes, in the order of the one vector an estimator configuration's
#: ``published`` gives: eta_w, eta, bias, nu (3 each), then P_eta and P_nu (3x3, row by row)
PUBLISHED = ('eta_w', 'eta', 'bias', 'nu', 'P_eta', 'P_nu')


# --------------------------------------------------------------------------- estimators
_KF = KalmanParams()


@REGISTRY.register
class Kalman:
    """The DP Kalman filter (Fossen (2011) §11.3.6) as an observer configuration."""

    name = 'kalman'
    #: what the estimator is called in logs and parameter texts
    WORD = 'filter'
    PARAMS = (
        ParamSpec('wave_period', _KF.wave_period,
                  'peak period Tp of the WF model (s), w0 = 2 pi/Tp', 's', lo=1.0, hi=40.0),
        ParamSpec('wave_damping', _KF.wave_damping, 'relative damping lambda of the WF model',
                  lo=0.01, hi=1.0),
        ParamSpec('wave_std', [float(x) for x in _KF.wave_std],
                  'expected WF motion std [m North, m East, rad yaw]', 'm, m, rad',
                  validator=three_positive),
        ParamSpec('accel_noise', [float(x) for x in _KF.accel_noise],
                  'velocity process noise as acceleration density '
                  '[m/s^2, m/s^2, rad/s^2]/sqrt(s)', validator=three_positive),
        ParamSpec('bias_noise', [float(x) for x in _KF.bias_noise],
                  'bias random-walk density as acceleration [m/s^2, m/s^2, rad/s^2]/sqrt(s)',
                  validator=three_positive),
        ParamSpec('bias_time_constant', _KF.bias_time_constant,
                  'bias Markov time constant T_b (s); 0 = random walk', 's', lo=0.0, hi=1e9),
        ParamSpec('position_std', _KF.position_std, 'GNSS position noise per axis (m)', 'm',
                  lo=1e-4, hi=100.0),
        ParamSpec('heading_std', _KF.heading_std, 'heading noise (rad)', 'rad',
                  lo=1e-6, hi=1.0),
        ParamSpec('gate_probability', _KF.gate_probability,
                  'chi-square innovation gate probability (outliers beyond it are rejected)',
                  lo=0.5, hi=0.9999999),
        ParamSpec('max_consecutive_rejections', _KF.max_consecutive_rejections,
                  'rejections in a row after which the filter re-initializes to the '
                  'measurement (0: never)', lo=0, hi=100000),
        ParamSpec('dead_reckoning_after', _KF.dead_reckoning_after,
                  'no accepted fix for this long (s): dead reckoning, WARN', 's',
                  lo=0.01, hi=1e6),
    )

    @classmethod
    def build(cls, vessel, values: dict) -> DPKalmanFilter:
        """A filter from parameter values (ValueError with the reason if they are invalid)."""
        kw = {s.name: values[s.name] for s in cls.PARAMS}
        kw['bias_time_constant'] = kw['bias_time_constant'] or math.inf
        kw['wave_std'] = tuple(kw['wave_std'])
        kw['accel_noise'] = tuple(kw['accel_noise'])
        kw['bias_noise'] = tuple(kw['bias_noise'])
        return DPKalmanFilter(vessel.M, vessel.D, KalmanParams(**kw),
                              antenna=vessel.gnss_antenna)

    @staticmethod
    def continue_from(old: DPKalmanFilter, new: DPKalmanFilter) -> None:
        """Retuned live: the new filter continues from the old one's state and covariance."""
        new.kf.x, new.kf.P = old.kf.x.copy(), old.kf.P.copy()
        new.initialized, new.position_age = old.initialized, old.position_age
        new.counters = old.counters

    @staticmethod
    def published(estimator: DPKalmanFilter) -> np.ndarray:
        """The filter's estimate as one vector (:data:`PUBLISHED`)."""
        return estimator.published()

    @staticmethod
    def diagnostics(estimator: DPKalmanFilter) -> dict:
        """The filter's /diagnostics values (counters, ages, last NIS)."""
        s = estimator.state_dict()
        values = _counts(s)
        values['last_gnss_nis'] = f'{s["last_position_nis"]:.3g}'
        values['last_heading_nis'] = f'{s["last_heading_nis"]:.3g}'
        return values


_PO = PassiveParams()


@REGISTRY.register
class Passive:
    """The nonlinear passive DP observer (Fossen (2011) §11.4.1) as an observer
    configuration."""

    name = 'passive'
    WORD = 'observer'
    PARAMS = (
        ParamSpec('wave_period', _PO.wave_period,
                  'peak period Tp of the WF model (s), w0 = 2 pi/Tp', 's', lo=1.0, hi=40.0),
        ParamSpec('wave_damping', _PO.wave_damping, 'relative damping lambda of the WF model',
                  lo=0.01, hi=1.0),
        ParamSpec('notch_damping', _PO.notch_damping, 'notch damping zeta_n (> lambda)',
                  lo=0.02, hi=5.0),
        ParamSpec('cutoff_ratio', _PO.cutoff_ratio,
                  'cut-off frequency omega_c / omega_0 (> 1)', lo=1.0001, hi=10.0),
        ParamSpec('k4', [float(x) for x in _PO.k4],
                  'K4 per unit mass [N, E, yaw] (1/s^2): velocity injection', '1/s^2',
                  validator=three_positive),
        ParamSpec('k3_ratio', _PO.k3_ratio,
                  'K3/K4 (1/s): bias injection, 1/T_b << K3/K4 < omega_0', '1/s',
                  lo=1e-6, hi=10.0),
        ParamSpec('bias_time_constant', _PO.bias_time_constant,
                  'bias time constant T_b (s); 0 = integral (random-walk) bias', 's',
                  lo=0.0, hi=1e9),
        ParamSpec('position_gate', _PO.position_gate,
                  'position innovation above this (m) is an outlier', 'm', lo=0.01, hi=1e4),
        ParamSpec('heading_gate', _PO.heading_gate,
                  'heading innovation above this (rad) is an outlier', 'rad',
                  lo=1e-4, hi=math.pi),
        ParamSpec('max_consecutive_rejections', _PO.max_consecutive_rejections,
                  'rejections in a row after which the observer re-initializes to the '
                  'measurement (0: never)', lo=0, hi=100000),
        ParamSpec('position_hold', _PO.position_hold,
                  'a position fix is injected for at most this long (s)', 's',
                  lo=0.01, hi=60.0),
        ParamSpec('heading_hold', _PO.heading_hold,
                  'a heading is injected for at most this long (s)', 's', lo=0.01, hi=60.0),
        ParamSpec('dead_reckoning_after', _PO.dead_reckoning_after,
                  'no accepted fix for this long (s): dead reckoning, WARN', 's',
                  lo=0.01, hi=1e6),
        ParamSpec('position_std', _PO.position_std,
                  'nominal position std for the Odometry covariance (m)', 'm',
                  lo=1e-4, hi=100.0),
        ParamSpec('heading_std', _PO.heading_std,
                  'nominal heading std for the Odometry covariance (rad)', 'rad',
                  lo=1e-6, hi=1.0),
    )

    @classmethod
    def build(cls, vessel, values: dict) -> PassiveObserver:
        """An observer from parameter values (ValueError with the reason if invalid)."""
        kw = {s.name: values[s.name] for s in cls.PARAMS}
        kw['bias_time_constant'] = kw['bias_time_constant'] or math.inf
        kw['k4'] = tuple(kw['k4'])
        return PassiveObserver(vessel.M, vessel.D, PassiveParams(**kw),
                               antenna=vessel.gnss_antenna)

    @staticmethod
    def continue_from(old: PassiveObserver, new: PassiveObserver) -> None:
        """Retuned live: the new observer continues from the old one's state."""
        new.x_ = old.x_.copy()
        new._y = old._y.copy()
        new.initialized, new.position_age = old.initialized, old.position_age
        new.heading_age, new.counters = old.heading_age, old.counters

    @staticmethod
    def published(estimator: PassiveObserver) -> np.ndarray:
        """The observer's estimate as one vector (:data:`PUBLISHED`)."""
        e = estimator
        return np.concatenate((e.eta_w, e.eta, e.bias, e.nu, e.P_eta.ravel(), e.P_nu.ravel()))

    @staticmethod
    def diagnostics(estimator: PassiveObserver) -> dict:
        """The observer's /diagnostics values (counters, ages, last innovations)."""
        s = estimator.state_dict()
        values = {'observer': 'passive (Fossen & Strand 1999)'}
        values.update(_counts(s))
        values['last_gnss_innovation'] = f'{s["last_position_innovation"]:.3g}'
        values['last_heading_innovation'] = f'{s["last_heading_innovation"]:.3g}'
        return values


# --------------------------------------------------------------------------- loop parameters
def loop_params(estimator_word: str = 'filter') -> tuple[ParamSpec, ...]:
    """The six parameters of the observer loop itself, their texts naming the estimator
    (``filter`` for the Kalman filter, ``observer`` for the passive observer)."""
    est = estimator_word
    return (
        ParamSpec('frozen_heading_after', 2.0,
                  'a heading that has not changed at all for this long (s) is frozen: not '
                  'used (heading from the model), WARN; 0 disables', 's', lo=0.0, hi=3600.0),
        ParamSpec('gnss_max_latency', 0.5,
                  f'a fix up to this much older than the {est} (s) is applied, moved by the '
                  'estimated velocity', 's', lo=0.0, hi=10.0),
        ParamSpec('sync_tau', True,
                  'before stepping to the next IMU stamp, wait (up to that next IMU message) '
                  'for the tau computed from the last estimate: repeatable lockstep runs'),
        ParamSpec('tau_source', 'achieved',
                  f'{est} input: achieved (allocation/achieved_tau, control/tau as fallback) '
                  'or commanded (control/tau only)', choices=('achieved', 'commanded')),
        ParamSpec('tau_timeout', 2.0,
                  'a tau older than this (s, stamp time) is not used (zero when neither is '
                  'fresh)', 's', lo=0.01, hi=1e6),
        ParamSpec('imu_timeout', 1.0, 'no imu/data for this long (s, node clock): WARN', 's',
                  lo=0.01, hi=1e6),
    )


#: the loop parameters with the Kalman filter's texts
LOOP_PARAMS = loop_params('filter')


def observer_params(estimator: str) -> tuple[ParamSpec, ...]:
    """Every parameter of an observer running ``estimator``: its own, then the loop's, in
    the order the node declares them."""
    cfg = REGISTRY[estimator]
    return tuple(cfg.PARAMS) + loop_params(cfg.WORD)


# --------------------------------------------------------------------------- the loop
@dataclass
class Estimate:
    """One estimate, to be published stamped ``t`` (the IMU tick's stamp).

    Attributes
    ----------
    t : float
        Stamp (s).
    eta, nu : numpy.ndarray
        LF position and heading [N, E, psi] in map_ned; body velocity [u, v, r].
    bias : numpy.ndarray
        Bias b in map_ned [N, N, Nm] ((13.448)).
    eta_w : numpy.ndarray
        WF motion [N_w, E_w, psi_w].
    P_eta, P_nu : numpy.ndarray
        3x3 covariances of eta and nu (nominal for the passive observer).
    stamp : Any
        The IMU message's own stamp object when the shell passed one (published untouched:
        a wall-clock stamp does not survive the trip through float seconds), else None.
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    bias: np.ndarray
    eta_w: np.ndarray
    P_eta: np.ndarray
    P_nu: np.ndarray
    stamp: Any = None


class ObserverLoop(Loop):
    """The DP observer's decision logic (see the module docstring).

    Parameters
    ----------
    estimator : str
        Name in :data:`REGISTRY` (``kalman`` or ``passive``).
    vessel : marine_gnc.models.vessel.VesselModel
        M, D and the GNSS antenna lever arm of the design model.
    values : dict
        Parameter values by node parameter name: the estimator's ``PARAMS`` and
        :func:`loop_params`; missing ones take their defaults.

    Raises
    ------
    ValueError
        When a value is refused or the estimator cannot be built from them.

    Notes
    -----
    Log lines the node prints (heading frozen / live again, non-finite restart, a refusal
    inside a tick) are queued; the shell takes them with :meth:`take_log`.
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('t_filter', 'last_gnss_stamp')

    def __init__(self, estimator: str, vessel, values: dict):
        super().__init__()
        self.config = REGISTRY[estimator]
        self.name = estimator
        self.word: str = self.config.WORD
        self.vessel = vessel
        self.specs = observer_params(estimator)
        self.keys = tuple(s.name for s in self.config.PARAMS)
        v = self._complete(values)
        reason = check_values(self.specs, v)
        if reason:
            raise ValueError(reason)
        self.values = v
        self._log: list[tuple[str, str]] = []
        self._candidate: tuple[dict, Any] | None = None
        self._est = self.config.build(vessel, v)
        self._clear()
        self.imu_watch = Watchdog(v['imu_timeout'])

    def _complete(self, values: dict) -> dict:
        out = defaults(self.specs)
        out.update(values)
        return out

    def _clear(self) -> None:
        """Forget the estimator's time line (after a reset)."""
        self.t_filter: float | None = None     # stamp of the estimator state (s)
        self.psi_meas: float | None = None     # last measured heading (rad)
        self.gnss_buffer: list[tuple[float, np.ndarray]] = []
        # latest tau [X, Y, N] and its stamp per input
        self.taus: dict[str, tuple[np.ndarray, float]] = {
            CONTROL_TAU: (np.zeros(3), -math.inf), ACHIEVED_TAU: (np.zeros(3), -math.inf)}
        self.tau_first = {CONTROL_TAU: math.inf, ACHIEVED_TAU: math.inf}
        self._tau_used = 'none'
        self.last_gnss_stamp = -math.inf
        self.hold = HoldOne(self._tick)        # an IMU tick waiting for its tau
        self.heading_check = FrozenSignal(float(self.values['frozen_heading_after']),
                                          angle=True)
        self.heading_frozen = False

    # ------------------------------------------------------------------ read-only views
    @property
    def estimator(self):
        """The running estimator (DPKalmanFilter or PassiveObserver)."""
        return self._est

    @property
    def tau_used(self) -> str:
        """The input the last prediction used (a topic name, or 'none (zero)')."""
        return self._tau_used

    @property
    def tau(self) -> np.ndarray:
        """The latest commanded tau [X, Y, N] (control/tau)."""
        return self.taus[CONTROL_TAU][0]

    @property
    def pending(self) -> tuple | None:
        """The IMU tick waiting for its tau, if any."""
        return self.hold.item

    def take_log(self) -> list[tuple[str, str]]:
        """Queued log lines (level 'info', 'warning', 'error', or 'refused' for a throttled
        refusal warning) since the last call."""
        out, self._log = self._log, []
        return out

    # ------------------------------------------------------------------ parameters
    def validate(self, values: dict, changed: set | None = None) -> str | None:
        """Reason to refuse a set of parameter values (merged: current plus changes), or
        None; a new estimator is built (and kept for :meth:`apply`) when its parameters are
        among ``changed`` (default: when they differ from the current ones)."""
        v = self._complete(values)
        reason = check_values(self.specs, v)
        if reason:
            return reason
        if changed is None:
            rebuild = any(v[k] != self.values[k] for k in self.keys)
        else:
            rebuild = any(k in changed for k in self.keys)
        if rebuild:
            try:
                new = self.config.build(self.vessel, v)
            except ValueError as exc:
                return f'{self.word} refused: {exc}'
            self._candidate = ({k: v[k] for k in self.keys}, new)
        return None

    def apply(self, values: dict, changed: set) -> None:
        """Take accepted values: a retuned estimator continues from the running one's state
        (bumpless), timeouts take effect at once."""
        v = self._complete(values)
        self.values = v
        if any(k in changed for k in self.keys):
            cand, self._candidate = self._candidate, None
            if cand is not None and cand[0] == {k: v[k] for k in self.keys}:
                new = cand[1]
            else:
                new = self.config.build(self.vessel, v)
            self.config.continue_from(self._est, new)
            self._est = new
        if 'imu_timeout' in changed:
            self.imu_watch.timeout = v['imu_timeout']
        if 'frozen_heading_after' in changed:
            self.heading_check.after = float(v['frozen_heading_after'])

    def reset(self) -> None:
        """Restart the estimator (it re-initializes from the next GNSS fix)."""
        self._est = self.config.build(self.vessel, self.values)
        self._clear()

    # ------------------------------------------------------------------ inputs
    def on_tau(self, topic: str, tau3: np.ndarray, t: float) -> list[Estimate]:
        """Commanded (``control/tau``) or achieved (``allocation/achieved_tau``) force
        [X, Y, N] stamped ``t``: the estimator input (zero-order hold). Releases a held tick
        whose tau this is."""
        if topic not in self.taus:
            raise ValueError(f'unknown tau input {topic!r}')
        self.admit_stamp(topic, t, allow_equal=True)
        self.taus[topic] = (np.array(tau3, dtype=float), t)
        self.tau_first[topic] = min(self.tau_first[topic], t)
        # no tick held (the usual case: the tau of a tick comes after it ran): nothing to
        # release, so the due check is skipped, not the tick
        if self.hold.item is not None and not self._tau_due():
            return self._estimates(self.hold.release())
        return []

    def on_fix(self, p_ne: np.ndarray, t: float) -> list[Estimate]:
        """A GNSS antenna position [N, E] in map_ned stamped ``t``: refuse, apply (late fix)
        or buffer in stamp order. Returns no estimates (they come with the IMU ticks)."""
        topic = GNSS
        p = p_ne
        if t <= 0.0:
            raise self.refuse(topic, 'zero stamp')
        if t <= self.last_gnss_stamp or any(t <= tb for tb, _ in self.gnss_buffer):
            raise self.refuse(topic, f'out-of-order stamp {t:.3f} s')
        if self.t_filter is not None and t < self.t_filter:
            lag = self.t_filter - t
            if lag > self.values['gnss_max_latency']:
                raise self.refuse(topic, f'fix {lag:.3f} s older than the filter '
                                         f'(gnss_max_latency {self.values["gnss_max_latency"]}'
                                         ' s)')
            if lag > 0.0 and self._est.initialized:
                # move the late fix to the estimator time with the estimated NED velocity
                p = p + (Rz(self._est.eta[2]) @ self._est.nu)[:2] * lag
            self.last_gnss_stamp = t
            refused = self._apply_fix(p)
            if refused is not None:
                raise refused
            return []
        self.gnss_buffer.append((t, p))
        if len(self.gnss_buffer) > GNSS_BUFFER:
            self.gnss_buffer.pop(0)
            self.events['gnss_buffer_overflow'] += 1
        return []

    def on_imu(self, t: float, psi: float, now: float, stamp: Any = None) -> list[Estimate]:
        """A heading ``psi`` (rad, NED) stamped ``t``, received at node-clock time ``now``:
        predict to ``t``, apply due fixes, update, estimate (or hold the tick for its tau).

        ``stamp``: the message's own stamp object, handed back in :attr:`Estimate.stamp`.
        """
        self.admit_stamp(IMU, t)
        self.imu_watch.feed(now)
        # a tick still held when the next one comes is released: its tau is late
        late = self.hold.late
        out = self.hold.offer(self._tau_due, t, psi, stamp)
        if self.hold.late > late:
            self.events['tau_sync_timeouts'] += 1
        return self._estimates(out)

    @staticmethod
    def _estimates(out: list) -> list[Estimate]:
        return [e for e in out if e is not None]

    # ------------------------------------------------------------------ decisions
    def _apply_fix(self, p: np.ndarray) -> Refused | None:
        """Position update (the first one initializes the estimator); the counted refusal
        when there is no heading yet to remove the lever arm."""
        if self.psi_meas is None:
            return self.refuse(GNSS, 'no heading yet (imu/data) to remove the lever arm')
        self._est.update_position(p, self.psi_meas)
        return None

    def _predict_to(self, t: float) -> None:
        """Advance the estimator to stamp t with the held tau (zero if stale)."""
        if self.t_filter is not None and self._est.initialized and t > self.t_filter:
            self._est.predict(self.tau_input(t), t - self.t_filter, self.psi_meas)
        self.t_filter = t

    def _tau_order(self) -> tuple:
        return ((ACHIEVED_TAU, CONTROL_TAU) if self.values['tau_source'] == 'achieved'
                else (CONTROL_TAU,))

    def tau_input(self, t: float) -> np.ndarray:
        """The tau to hold over a step ending at t (see ``tau_source``); zero if none.
        Records the choice in :attr:`tau_used`."""
        topic = self._tau_topic(t if self.t_filter is None else self.t_filter, t)
        self._tau_used = topic or 'none (zero)'
        return np.zeros(3) if topic is None else self.taus[topic][0]

    def _tau_due(self) -> bool:
        """True while the tau computed from the last estimate has not arrived.

        With ``sync_tau`` the step to the next IMU stamp waits for it, so the estimator's
        input does not depend on which of two messages crossed the network first (a
        repeatable lockstep run); it never waits when the tau stream is stale or absent.
        """
        if not self.values['sync_tau'] or self.t_filter is None \
                or not self._est.initialized:
            return False
        topic = self._tau_topic(self.t_filter, self.t_filter)
        return topic is not None and self.taus[topic][1] < self.t_filter - 1e-9

    def _tau_topic(self, t0: float, t: float) -> str | None:
        """The tau input for a step from t0 to t: the preferred input whose stream is fresh
        at t and began before t0 (a stream's first message is not used at its own stamp, so
        the start of a run does not depend on arrival order)."""
        timeout = self.values['tau_timeout']
        for topic in self._tau_order():
            if t - self.taus[topic][1] <= timeout and self.tau_first[topic] < t0 - 1e-9:
                return topic
        return None

    def _tick(self, t: float, psi: float, stamp: Any) -> Estimate | None:
        """Predict to t, apply the fixes stamped before t, update heading, estimate."""
        est = self._est
        if not est.initialized:
            if not any(tb < t for tb, _ in self.gnss_buffer):
                return None     # nothing to start from: a tick before the first fix
            # start at the first fix with this tick's heading, so the start does not depend
            # on whether earlier IMU messages (best effort) were received
            self.t_filter = None
            self.psi_meas = psi
        # fixes stamped before this tick, in stamp order (a fix stamped t is applied at the
        # next tick whichever of the two arrived first)
        while self.gnss_buffer and self.gnss_buffer[0][0] < t:
            tg, p = self.gnss_buffer.pop(0)
            self._predict_to(tg)
            self.last_gnss_stamp = tg
            refused = self._apply_fix(p)
            if refused is not None:
                self._log.append(('refused', f'refused message on {refused.topic}: '
                                             f'{refused.reason}'))
        if self.heading_check.check(t, psi):
            # a frozen gyrocompass: dead-reckon the heading on the model (R(psi) and the
            # lever arm from the estimate) instead of pulling the estimator to a stale value
            if not self.heading_frozen:
                self.heading_frozen = True
                self.events['heading_frozen'] += 1
                self._log.append(('warning', f'imu/data heading frozen for '
                                             f'{self.heading_check.after:.1f} s: not used'))
            self.psi_meas = float(ssa(self._est.eta[2] + self._est.eta_w[2]))
            self._predict_to(t)
            return self._estimate(t, stamp)
        if self.heading_frozen:
            self.heading_frozen = False
            self._log.append(('info', 'imu/data heading live again: used'))
        self._predict_to(t)
        self.psi_meas = psi
        self._est.update_heading(psi)
        return self._estimate(t, stamp)

    def _estimate(self, t: float, stamp: Any) -> Estimate | None:
        """The estimate at t; None before the first fix, and after a non-finite estimate
        (never returned: the estimator restarts instead)."""
        f = self._est
        if not f.initialized:
            return None
        v = self.config.published(f)
        # one vector, one check on Python floats: the sum is finite when every entry is (NaN
        # and inf propagate, no warning on overflow); only when it is not are the entries
        # checked. 0.4 us against 0.6 us for the entry check alone, 9 us for numpy's per array
        vals = v.tolist()
        if not math.isfinite(sum(vals)) and not all(map(math.isfinite, vals)):
            # cannot happen with validated inputs; never publish it, start again instead
            self._log.append(('error', f'non-finite estimate: {self.word} restarted'))
            self.events['non_finite_restart'] += 1
            self._est = self.config.build(self.vessel, self.values)
            self._clear()
            return None
        # the same views of v as v[3:6], ..., v[12:21].reshape(3, 3), from one reshape to
        # rows of 3 (0.2 us less than six slices and two reshapes)
        r = v.reshape(10, 3)
        return Estimate(t, r[1], r[3], r[2], r[0], r[4:7], r[7:10], stamp)

    # ------------------------------------------------------------------ status
    def status(self, now: float) -> Status:
        """OK 'running'; WARN with every reason: heading frozen, waiting for the first fix,
        dead reckoning (with the position age), no imu/data (``imu_timeout``)."""
        f = self._est
        values = self.config.diagnostics(f)
        values['imu_age'] = f'{self.imu_watch.age(now):.2f}'
        values['tau_input'] = self._tau_used
        values.update(self.events)
        warn = []
        if self.heading_frozen:
            warn.append('heading frozen: not used, heading from the model')
        if not f.initialized:
            warn.append('waiting for the first GNSS fix')
        elif f.dead_reckoning:
            warn.append(f'dead reckoning: no GNSS position for {f.position_age:.1f} s')
        if self.imu_watch.stale(now):
            warn.append('no imu/data: estimates not updated')
        if warn:
            return Status(WARN, '; '.join(warn), values)
        return Status(OK, 'running', values)
