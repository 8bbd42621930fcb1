"""The DP controller loop: every decision of the ``dp_controller`` node, without ROS.

:class:`DPControlLoop` takes the estimated state (eta in NED, nu in BODY), the bias estimate
(NED, (13.448)) and the setpoint with their stamps (s) and the node-clock time ``now``, and
returns the commanded tau = [X, Y, N] (BODY) to publish with its stamp. It owns

- the law (one of :data:`marine_gnc.control.dp.registry.REGISTRY`), built from the node
  parameters, re-designed live and switched bumpless (:meth:`DPLaw.continue_from`);
- the third-order reference model (Section 10.2.1) that turns setpoint steps into eta_d,
  eta_d_dot, eta_d_ddot; it starts at the first state and holds it until a setpoint arrives;
- setpoint scheduling: a setpoint stamped ahead of the latest state (same clock, up to
  :data:`MAX_SCHEDULE`) applies at the first state at its stamp;
- state/bias pairing by stamp (:class:`HoldOne`, the exact-time policy) and the bias
  feedforward gate (:meth:`bias_usable`);
- the step dt (:data:`FIRST_DT` for the first state, else ``min(t - t_prev, state_timeout)``);
- the stale-state watchdog (zero tau once per tick), enable/disable and reset;
- the restart after a state outage (the watchdog tripped, then a fresh state) and after a
  clock jump backwards (:meth:`time_jump`): the reference restarts at rest at the current
  estimate with the setpoint kept, so the way back is bounded by the reference model's
  ``v_max`` and ``a_max``; the integrator keeps its force (see :meth:`_resume`);
- the body velocity setpoint (``dp/velocity_setpoint``) of a velocity law (``fl_body``):
  shaped by a second reference model, with its own watchdog (see :meth:`on_velocity_setpoint`);
- what ``/diagnostics`` reports (:meth:`status`), with the running law's own key/values
  (``law.diagnostics()``, e.g. the parameter estimates of ``adaptive_fl``).

Log lines are queued in :attr:`DPControlLoop.log` as (level, text), level ``info``,
``error`` or ``refused`` (a refusal counted inside a control step: a throttled warning); the
shell drains them after each call (:meth:`DPControlLoop.drain_log`).

The node's parameters are :class:`marine_gnc.core.params.ParamSpec` rows: :data:`VESSEL`, then
:func:`parameter_specs` (the shared ones, every registered law's and the reference model's).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from marine_gnc.allocation.thrust_allocation import dof_capability
from marine_gnc.control.dp.base import DPLaw
from marine_gnc.control.dp.registry import REGISTRY
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.config import ConfigError
from marine_gnc.core.kinematics import ssa
from marine_gnc.loops.base import (ERROR, OK, WARN, HoldOne, input_status, Loop, refused,
                                   Status, try_designs)
#: input names (the node's topics), for refusal counters
from marine_gnc.core.names import DP_SETPOINT as SETPOINT, STATE_ODOM as STATE
from marine_gnc.core.names import DP_VELOCITY_SETPOINT as VELOCITY_SETPOINT
from marine_gnc.core.params import ParamSpec, n_values
from marine_gnc.loops.craft_defaults import node_section, with_defaults

#: step assumed for the first state message (no previous stamp), s
FIRST_DT = 0.1
#: a setpoint stamped up to this far (s) ahead of the latest state is scheduled, not applied
MAX_SCHEDULE = 600.0

#: on the way back after a state outage the reference waits for a vessel that lags it by
#: more than this (m): it restarts at rest where the vessel is (see DPControlLoop._govern)
RETURN_LAG = 2.0

#: a stopping velocity law holds position once |nu_d| is below this [m/s, m/s, rad/s]
STOP_TOLERANCE = np.array([0.01, 0.01, math.radians(0.05)])

#: the vessel file (read-only: the law, the capability and the defaults depend on it)
VESSEL = ParamSpec('vessel', 'supply_vessel', 'vessel file in config/vessels/', read_only=True)

#: physical ranges of the reference model's limits (a DP vessel: 20 m/s, 1 rad/s; 5 m/s^2,
#: 1 rad/s^2): a live 1e12 is refused
REFERENCE_V_MAX = (20.0, 20.0, 1.0)
REFERENCE_A_MAX = (5.0, 5.0, 1.0)
#: ``tau_max`` may be at most this multiple of the vessel's thruster capability per DOF
TAU_MAX_MULTIPLE = 10.0

#: the reference model (Section 10.2.1)
REFERENCE_PARAMS = (
    ParamSpec('reference.wn', [0.05, 0.05, 0.05], 'reference model natural frequency (rad/s)',
              validator=n_values((3,), positive=True)),
    ParamSpec('reference.zeta', [1.0, 1.0, 1.0], 'reference model relative damping',
              validator=n_values((3,), positive=True)),
    ParamSpec('reference.v_max', [1.0, 1.0, math.radians(3.0)],
              'reference velocity limit [m/s, m/s, rad/s] (at most '
              f'{list(REFERENCE_V_MAX)})',
              validator=n_values((3,), positive=True, hi=REFERENCE_V_MAX)),
    ParamSpec('reference.a_max', [0.05, 0.05, math.radians(0.3)],
              'reference acceleration limit [m/s^2, m/s^2, rad/s^2] (at most '
              f'{list(REFERENCE_A_MAX)})',
              validator=n_values((3,), positive=True, hi=REFERENCE_A_MAX)),
)
REF_KEYS = tuple(s.name for s in REFERENCE_PARAMS)

#: the body velocity setpoint of a velocity law (``fl_body``): its watchdog and the reference
#: model (Section 10.2.1, as 13.2.1 suggests) that turns it into nu_d, nu_d_dot
VELOCITY_PARAMS = (
    ParamSpec('velocity_timeout', 1.0,
              'dp/velocity_setpoint older than this (node clock): a velocity law ramps the '
              'command to zero, then holds the position where it stopped', unit='s',
              lo=0.01, hi=1e4),
    ParamSpec('velocity_reference.wn', [0.1, 0.1, 0.1],
              'velocity reference model natural frequency', unit='rad/s',
              validator=n_values((3,), positive=True)),
    ParamSpec('velocity_reference.zeta', [1.0, 1.0, 1.0],
              'velocity reference model relative damping',
              validator=n_values((3,), positive=True)),
    ParamSpec('velocity_reference.a_max', [0.05, 0.05, math.radians(0.3)],
              'velocity reference acceleration limit [m/s^2, m/s^2, rad/s^2]',
              validator=n_values((3,), positive=True)),
)
VREF_KEYS = tuple(s.name for s in VELOCITY_PARAMS[1:])


def law_spec() -> ParamSpec:
    """``law``: one of the registered DP laws (choices and description from the registry)."""
    laws = ', '.join(f'{n} ({cls.summary})' if cls.summary else n
                     for n, cls in REGISTRY.items())
    return ParamSpec('law', 'pid', f'control law: {laws}', choices=REGISTRY.names())


def shared_specs(vessel) -> list[ParamSpec]:
    """The node parameters every law shares (``tau_max`` defaults to the vessel's thruster
    capability per DOF)."""
    cap = dof_capability(vessel.layout)
    top = TAU_MAX_MULTIPLE * max(float(x) for x in cap)
    bound = [TAU_MAX_MULTIPLE * float(x) if x > 0 else top for x in cap]
    return [
        law_spec(),
        ParamSpec('state_timeout', 1.0,
                  'state older than this (s, node clock): zero tau and ERROR', lo=0.01, hi=1e4),
        ParamSpec('watchdog_period', 0.1, 'watchdog tick (s)', lo=0.01, hi=10.0,
                  read_only=True),
        ParamSpec('enabled', True, 'start enabled (dp/enable switches it at run time)',
                  read_only=True),
        ParamSpec('tau_max', [float(x) for x in cap],
                  'per-DOF saturation [X N, Y N, N N m] (default: thruster capability per DOF; '
                  f'at most {TAU_MAX_MULTIPLE:g} times it)',
                  validator=n_values((3,), positive=True, hi=bound, unit='(N, N, N m)')),
        ParamSpec('feedforward', True, 'reference feedforward M nu_d_dot + D nu_d'),
        ParamSpec('bias_feedforward', True,
                  'feed the estimated bias (state/bias) forward: -R^T b'),
        ParamSpec('max_setpoint_distance', 1000.0,
                  'a setpoint further than this from the vessel is refused (m; default '
                  'from defaults.dp_controller of the vessel YAML)', 'm', lo=1.0, hi=1e6),
        ParamSpec('position_warning', 3.0,
                  'position deviation from the reference above this: WARN (m)', 'm',
                  lo=0.01, hi=1e4),
        ParamSpec('position_alarm', 5.0,
                  'position deviation from the reference above this: ERROR (m)', 'm',
                  lo=0.01, hi=1e4),
        ParamSpec('heading_warning_deg', 3.0,
                  'heading deviation from the reference above this: WARN (deg)', 'deg',
                  lo=0.01, hi=180.0),
        ParamSpec('heading_alarm_deg', 5.0,
                  'heading deviation from the reference above this: ERROR (deg)', 'deg',
                  lo=0.01, hi=180.0),
    ]


def parameter_specs(vessel) -> list[ParamSpec]:
    """Every ``dp_controller`` parameter after :data:`VESSEL`, in declaration order: the
    shared ones, every registered law's (each name once), the velocity setpoint's, the
    reference model's."""
    specs = (shared_specs(vessel) + REGISTRY.specs() + list(VELOCITY_PARAMS)
             + list(REFERENCE_PARAMS))
    try:
        path, sec = node_section(vessel.name, 'dp_controller')
    except ConfigError:         # a vessel given by a path outside config/vessels
        return specs
    return with_defaults(specs, sec, path, 'defaults.dp_controller') if sec else specs


def deviation_level(position: float, heading_deg: float, v: dict) -> tuple[int, str]:
    """(level, text) of the position (m) and heading (deg) deviation from the reference
    against the warning and alarm limits (``position_warning``/``position_alarm``,
    ``heading_warning_deg``/``heading_alarm_deg``), as DP class rules have them: ERROR
    above an alarm limit, WARN above a warning limit, else OK."""
    out = []
    level = OK
    for what, x, unit, warn, alarm in (
            ('position', position, 'm', v.get('position_warning', math.inf),
             v.get('position_alarm', math.inf)),
            ('heading', heading_deg, 'deg', v.get('heading_warning_deg', math.inf),
             v.get('heading_alarm_deg', math.inf))):
        if x > alarm:
            level = ERROR
            out.append(f'{what} deviation {x:.2f} {unit} above the alarm limit {alarm:g}')
        elif x > warn:
            level = max(level, WARN)
            out.append(f'{what} deviation {x:.2f} {unit} above the warning limit {warn:g}')
    return level, '; '.join(out)


def law_keys() -> tuple[str, ...]:
    """The parameters a law is built from: a change re-designs the law."""
    return ('law', 'tau_max', 'feedforward') + tuple(s.name for s in REGISTRY.specs())


def ref_kwargs(v: dict) -> dict:
    """ReferenceModel3 arguments from parameter values."""
    return {'wn': v['reference.wn'], 'zeta': v['reference.zeta'],
            'v_max': v['reference.v_max'], 'a_max': v['reference.a_max']}


def vref_kwargs(v: dict) -> dict:
    """ReferenceModel3 arguments of the velocity reference: the filter's "velocity" is the
    acceleration nu_d_dot, so ``velocity_reference.a_max`` is its ``v_max``; no angle."""
    return {'wn': v['velocity_reference.wn'], 'zeta': v['velocity_reference.zeta'],
            'v_max': v['velocity_reference.a_max'], 'heading_index': None}


def _is_velocity_law(law: DPLaw) -> bool:
    """True for a law that takes a body velocity command (``velocity_command``)."""
    return bool(getattr(law, 'velocity_command', False))


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple, np.ndarray)) or isinstance(b, (list, tuple, np.ndarray)):
        return not np.array_equal(np.asarray(a), np.asarray(b))
    return a != b


class DPControlLoop(Loop):
    """The DP controller's decision logic (see the module docstring).

    Parameters
    ----------
    vessel : VesselModel
        The vessel model the laws are designed on.
    values : dict
        Every ``dp_controller`` parameter by name (:func:`parameter_specs`).

    Raises
    ------
    ValueError
        The selected law or the reference model cannot be designed from ``values``.

    Attributes
    ----------
    law : DPLaw
        The running law.
    setpoint : numpy.ndarray or None
        eta_r (None until a setpoint or the first state).
    log : list of (str, str)
        Queued log lines (level, text).
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('state_stamp', 'bias_stamp', 'bias_first_stamp')
    CLOCK_ATTRS = ('state_received', 'bias_received', 'velocity_received')

    def __init__(self, vessel, values: dict):
        super().__init__()
        self.vessel = vessel
        self.values = dict(values)
        self.law_keys = law_keys()
        self.law: DPLaw = self._build_law(self.values)
        self.ref = ReferenceModel3(**ref_kwargs(self.values))
        self.enabled = bool(self.values['enabled'])
        self.eta: np.ndarray | None = None       # last accepted state
        self.nu: np.ndarray | None = None
        self.state_stamp: float | None = None    # its stamp (s)
        self.state_received: float | None = None  # node-clock time it arrived (s)
        self.setpoint: np.ndarray | None = None  # eta_r (None: hold the first state)
        self.bias: np.ndarray | None = None
        self.bias_received: float | None = None
        self.bias_stamp = -math.inf
        self.bias_first_stamp = math.inf   # stamp of the first bias: the stream is known after
        self.hold = HoldOne(self._control)   # a state waiting for its bias (same stamp)
        self.scheduled: tuple[float, np.ndarray] | None = None   # a setpoint stamped ahead
        self.stale = False
        self.started = False       # reference initialized from a state
        self.resume_pending = False  # restart the reference at the next state (time jump)
        self.returning = False     # on the way back after an outage (the reference waits)
        self.tau = np.zeros(3)
        self.eta_d: np.ndarray | None = None
        self.last_error = ''
        self.log: list[tuple[str, str]] = []
        self._candidate: DPLaw | None = None
        self._now = 0.0
        # body velocity setpoint (velocity laws): nu_r, when it arrived, the reference model
        # and the mode: 'position' (hold / track eta_d), 'velocity', 'stopping' (stale)
        self.vref = ReferenceModel3(**vref_kwargs(self.values))
        self.velocity_setpoint: np.ndarray | None = None
        self.velocity_received: float | None = None
        self.velocity_mode = 'position'

    # ------------------------------------------------------------------ parameters
    def _build_law(self, v: dict) -> DPLaw:
        """A law from parameter values (ValueError with the reason if the design fails)."""
        return REGISTRY[v['law']].from_params(self.vessel, v)

    @property
    def state_timeout(self) -> float:
        """``state_timeout`` (s)."""
        return float(self.values['state_timeout'])

    def changed_keys(self, values: dict) -> set:
        """The names whose value in ``values`` differs from the running parameters."""
        return {k for k, v in values.items()
                if k not in self.values or _differs(v, self.values[k])}

    def validate(self, values: dict, changed: set | None = None) -> str | None:
        """Reason to refuse new parameter values, or None (then :meth:`apply` them).

        The selected law is built (and kept for :meth:`apply`); every other law whose
        parameters are among ``changed`` is built too, so a later switch cannot fail.

        Parameters
        ----------
        values : dict
            Every parameter with the pending changes applied.
        changed : set, optional
            The names being set (default: those that differ from the running values).
        """
        if changed is None:
            changed = self.changed_keys(values)
        reason = None
        if any(k in changed for k in self.law_keys):
            v = {k: values[k] for k in self.law_keys}
            others = [n for n in REGISTRY.names()
                      if n != v['law'] and any(k in changed for k in REGISTRY.keys_of(n))]
            law, reason = try_designs([v['law']] + others,
                                      lambda name: self._build_law(dict(v, law=name)),
                                      self.law.name)
            if law is not None:
                self._candidate = law
        if reason is None and any(k in changed for k in REF_KEYS):
            reason = refused('reference model', lambda: ReferenceModel3(
                **ref_kwargs({k: values[k] for k in REF_KEYS})))
        if reason is None and any(k in changed for k in VREF_KEYS):
            reason = refused('velocity reference model', lambda: ReferenceModel3(
                **vref_kwargs({k: values[k] for k in VREF_KEYS})))
        return reason

    def apply(self, values: dict, changed: set) -> None:
        """Run with accepted values: swap in the new law (bumpless) and re-configure the
        reference model when their parameters are among ``changed``."""
        self.values = dict(values)
        if any(k in changed for k in self.law_keys):
            new = self._candidate or self._build_law(self.values)
            self._candidate = None
            old = self.law
            psi = 0.0 if self.eta is None else float(self.eta[2])
            # Bumpless: keep the integral action's force and (LQ) the thrust model.
            new.continue_from(old, psi)
            self.law = new
            if new.name != old.name:
                self.log.append(('info', f'control law switched from {old.name} to {new.name}'))
            if (getattr(old, 'owns_heading', False) and not getattr(new, 'owns_heading', False)
                    and self.eta is not None):
                # wopc and wohc steer the heading themselves: the reference turns back to
                # the setpoint heading from where the vessel points, within its limits
                self.ref.restart_dof(2, float(self.eta[2]))
            if _is_velocity_law(new) and _is_velocity_law(old):
                # the new design continues the velocity command where the old one was
                new.nu_d, new.nu_d_dot = old.nu_d, old.nu_d_dot
            elif self.velocity_mode != 'position':
                # a position law takes over a moving vessel: it holds where it is
                self.velocity_mode = 'position'
                if self.eta is not None:
                    self._hold_here(self.eta, 'position law took over')
        if any(k in changed for k in REF_KEYS):
            self.ref.configure(**ref_kwargs(self.values))
        if any(k in changed for k in VREF_KEYS):
            kw = vref_kwargs(self.values)
            kw.pop('heading_index')
            self.vref.configure(**kw)

    # ------------------------------------------------------------------ inputs
    def on_setpoint(self, eta_r: np.ndarray, t_sp: float) -> None:
        """New setpoint eta_r stamped t_sp (the reference model smooths the step).

        Raises
        ------
        Refused
            A setpoint further than ``max_setpoint_distance`` from the vessel (counted; the
            previous setpoint is kept). Before the first state there is nothing to measure
            from: the setpoint is taken.
        """
        bound = float(self.values.get('max_setpoint_distance', math.inf))
        if self.eta is not None:
            d = math.hypot(float(eta_r[0] - self.eta[0]), float(eta_r[1] - self.eta[1]))
            if not d <= bound:
                raise self.refuse(SETPOINT, f'setpoint N {eta_r[0]:.6g} m, E {eta_r[1]:.6g} m '
                                            f'is {d:.6g} m from the vessel, beyond '
                                            f'max_setpoint_distance {bound:g} m; previous '
                                            'setpoint kept')
        if self.state_stamp is not None and 0.0 < t_sp - self.state_stamp <= MAX_SCHEDULE:
            # stamped ahead of the state (same clock): apply at the first state at its stamp,
            # which makes a scripted setpoint step land on the same control step every run
            self.scheduled = (t_sp, eta_r)
            self.log.append(('note', f'setpoint scheduled for t = {t_sp:.2f} s'))
            return
        self._set_setpoint(eta_r)

    def _set_setpoint(self, eta_r: np.ndarray) -> None:
        if self.setpoint is not None and np.array_equal(eta_r, self.setpoint):
            # the same setpoint again (a planner or `ros2 topic pub -r` republishing it) is
            # no new step: restarting the reference's low-pass stage at every copy would
            # hold the reference where it is
            return
        self.setpoint = eta_r
        self.returning = False     # a new setpoint is a step of its own
        if self.started:
            # from where the reference is: its low-pass stage restarts at the reference's
            # position, so a corrected setpoint is not chased after the old one (at rest on
            # the old setpoint the two are equal: nothing changes)
            self.ref.retarget(eta_r)
        self.log.append(('note', f'setpoint N {eta_r[0]:.2f} m, E {eta_r[1]:.2f} m, '
                                 f'heading {math.degrees(eta_r[2]):.1f} deg'))

    def on_velocity_setpoint(self, nu_r, t: float, now: float) -> None:
        """Body velocity setpoint nu_r = [u, v, r] (BODY, m/s, m/s, rad/s) stamped t, arrived
        at node-clock time ``now``.

        A velocity law (``fl_body``) follows it through the velocity reference model while
        it is fresh (not older than ``velocity_timeout`` on the node clock at a control
        step). When it goes stale the command ramps to zero through the same reference
        model and, once |nu_d| is below :data:`STOP_TOLERANCE`, the position where the
        vessel stopped becomes the setpoint and is held (the earlier ``dp/setpoint`` is
        dropped); a fresh velocity setpoint takes over again. Position laws ignore it.

        Raises
        ------
        Refused
            Not 3 finite values, or a zero or out-of-order stamp (counted; the previous
            velocity setpoint is kept).
        """
        try:
            a = np.asarray(nu_r, dtype=float)
        except (TypeError, ValueError):
            raise self.refuse(VELOCITY_SETPOINT, 'velocity setpoint must be numeric; '
                                                 'previous kept') from None
        if a.shape != (3,):
            raise self.refuse(VELOCITY_SETPOINT, f'velocity setpoint needs 3 values [u, v, r], '
                                                 f'got shape {a.shape}; previous kept')
        if not np.all(np.isfinite(a)):
            raise self.refuse(VELOCITY_SETPOINT, 'non-finite velocity setpoint; previous kept')
        self.admit_stamp(VELOCITY_SETPOINT, t)
        self.velocity_setpoint = a.copy()
        self.velocity_received = now

    def velocity_fresh(self) -> bool:
        """The velocity setpoint arrived within ``velocity_timeout`` (node clock)."""
        return (self.velocity_received is not None
                and self._now - self.velocity_received <= float(self.values['velocity_timeout']))

    def _velocity_step(self, eta: np.ndarray, nu: np.ndarray, dt: float) -> dict:
        """The velocity command of a velocity law at this control step: {} to hold
        position (mode ``position``), else {'nu_d': ..., 'nu_d_dot': ...} from the velocity
        reference (the policy of :meth:`on_velocity_setpoint`)."""
        fresh = self.velocity_fresh()
        if fresh and self.velocity_mode != 'velocity':
            if self.velocity_mode == 'position':
                # bumpless: start the reference at the command the law ran with (its
                # position hold's), or at the measured velocity
                nu0 = getattr(self.law, 'nu_d', None)
                nd0 = getattr(self.law, 'nu_d_dot', None)
                self.vref.reset(nu if nu0 is None else nu0, None if nd0 is None else nd0)
            self.velocity_mode = 'velocity'
            u, v, r = self.velocity_setpoint
            self.log.append(('info', f'velocity control: u {u:.2f} m/s, v {v:.2f} m/s, '
                                     f'r {math.degrees(r):.2f} deg/s (dp/velocity_setpoint)'))
        elif not fresh and self.velocity_mode == 'velocity':
            self.velocity_mode = 'stopping'
            age = self._now - self.velocity_received
            self.log.append(('error', f'{VELOCITY_SETPOINT} stale ({age:.2f} s): velocity '
                                      'command ramps to zero, then the position is held'))
        if self.velocity_mode == 'position':
            return {}
        target = self.velocity_setpoint if self.velocity_mode == 'velocity' else np.zeros(3)
        nu_d, nu_d_dot, _ = self.vref.update(target, dt=dt)
        if self.velocity_mode == 'stopping' and np.all(np.abs(nu_d) <= STOP_TOLERANCE):
            self.velocity_mode = 'position'
            self._hold_here(eta, 'velocity command at zero')
            return {}
        return {'nu_d': nu_d, 'nu_d_dot': nu_d_dot}

    def _hold_here(self, eta: np.ndarray, why: str) -> None:
        """Make the current position the setpoint and restart the reference there."""
        self.setpoint = np.array(eta, dtype=float)
        self.scheduled = None
        self.returning = False
        self.ref.reset(self.setpoint)
        self.ref.set_setpoint(self.setpoint)
        self.log.append(('info', f'{why}: holding position N {eta[0]:.2f} m, E {eta[1]:.2f} m, '
                                 f'heading {math.degrees(eta[2]):.1f} deg'))

    def on_bias(self, b: np.ndarray, t: float, now: float) -> list[tuple[Any, np.ndarray]]:
        """Bias estimate b (NED) stamped t; releases a state held for it.

        Returns the (stamp, tau) of the released control step, if any (see
        :meth:`on_state` for the stamp).
        """
        self._now = now
        self.bias = b
        self.bias_received = now
        self.bias_stamp = t
        self.bias_first_stamp = min(self.bias_first_stamp, self.bias_stamp)
        if self.hold.item is not None and self.bias_stamp >= self.hold.item[2]:
            return [o for o in self.hold.release() if o is not None]
        return []

    def on_state(self, eta: np.ndarray, nu: np.ndarray, t: float, now: float,
                 stamp: Any = None) -> list[tuple[Any, np.ndarray]]:
        """An estimated state stamped t: one control step per accepted state.

        The step waits while the bias of the same stamp is due (:meth:`bias_due`); a state
        still held when the next one comes runs first (its bias is late).

        Parameters
        ----------
        eta, nu : (3,) numpy.ndarray
            [N, E, psi] in NED and [u, v, r] in BODY.
        t : float
            Stamp (s).
        now : float
            Node clock (s).
        stamp : optional
            The shell's own stamp object, handed back instead of t in the outputs.

        Returns
        -------
        list of (stamp, tau)
            tau = [X, Y, N] (BODY) to publish with ``stamp`` (t when none was given).

        Raises
        ------
        Refused
            A zero or out-of-order stamp (counted).
        """
        self.admit_stamp(STATE, t)
        self._now = now
        # a state still held when the next one comes is released: its bias is late
        out = self.hold.offer(lambda: self.bias_due(t), eta, nu, t,
                              t if stamp is None else stamp)
        return [o for o in out if o is not None]

    def bias_due(self, t: float) -> bool:
        """True while the bias estimated with the state at t (same stamp) has not arrived.

        The observer publishes state/odom and state/bias with equal stamps; pairing them
        by stamp (as message_filters' exact-time policy does) keeps the control step
        independent of which arrived first. Never waits when no bias stream is fresh.
        """
        return self.bias_usable(t) and self.bias_stamp < t

    def bias_usable(self, t: float) -> bool:
        """Bias feedforward at state t: on, fresh, and the stream began before t (so the
        first state never depends on whether its bias happened to arrive first)."""
        return (bool(self.values['bias_feedforward']) and self.bias_received is not None
                and self._now - self.bias_received <= self.state_timeout
                and self.bias_first_stamp < t)

    def _control(self, eta: np.ndarray, nu: np.ndarray, t: float,
                 stamp: Any) -> tuple[Any, np.ndarray] | None:
        """One control step on an accepted state; (stamp, tau) or None (disabled, refused)."""
        if self.scheduled is not None and t >= self.scheduled[0] - 1e-9:
            self._set_setpoint(self.scheduled[1])
            self.scheduled = None
        timeout = self.state_timeout
        dt = FIRST_DT if self.state_stamp is None else min(t - self.state_stamp, timeout)
        self.eta, self.nu, self.state_stamp = eta, nu, t
        self.state_received = self._now
        resume = self.stale or self.resume_pending
        self.resume_pending = False
        if self.stale:
            self.stale = False
            self.log.append(('info', 'fresh state again: control resumed'))
        if not self.started:
            self._start_reference()
        elif resume:
            self._resume(nu)
        elif self.returning:
            self._govern(eta)
        if not self.enabled:
            return None
        # a velocity law's command (may switch it to position hold, restarting the reference)
        command = self._velocity_step(eta, nu, dt) if _is_velocity_law(self.law) else {}
        eta_d, eta_d_dot, eta_d_ddot = self.ref.update(dt=dt)
        # wopc needs no environmental estimate: a bias feedforward would cancel the weather
        # force that turns the bow (requires_bias False)
        bias = self.bias if (self.bias_usable(t)
                             and getattr(self.law, 'requires_bias', True)) else None
        try:
            tau = self.law.update(eta, nu, eta_d, eta_d_dot, eta_d_ddot, dt, bias=bias,
                                  **command)
        except ValueError as exc:
            self.last_error = str(exc)
            self.refused[STATE] += 1
            self.log.append(('refused', f'refused message on {STATE}: control law: {exc}'))
            return None
        self.tau, self.eta_d = tau, eta_d
        return stamp, tau

    def _resume(self, nu: np.ndarray) -> None:
        """Continue after a state outage or a clock jump, from the state just accepted.

        The reference restarts at rest at the estimate (position and heading), the setpoint
        kept: the way back to it is shaped by the reference model, on a straight line with
        ``v_max`` and ``a_max`` as speed and acceleration over ground
        (:meth:`ReferenceModel3.restart`), and waits for a vessel that lags it
        (:meth:`_govern`). The old reference, which went on to the setpoint while the
        vessel drifted, would put the whole drift into the position error at once. A
        velocity law's velocity reference restarts at the measured velocity.

        The integrator is kept: its force, held in NED, balances the slowly varying
        environment (current, mean wind and wave drift), which an outage of minutes does not
        change, and the law clamps it to the force limits (so it is always a force the
        thrusters can give); it was not updated during the outage (no state, no steps).
        Zeroing it would let the environment push the vessel off again until the
        integrator had wound up anew, over several integral times.
        """
        self.ref.restart(self.eta)
        self.returning = True
        if _is_velocity_law(self.law) and self.velocity_mode != 'position':
            self.vref.reset(nu)
        self.events['reference_restarts'] += 1

    def _govern(self, eta: np.ndarray) -> None:
        """On the way back after an outage: the reference waits for the vessel.

        A vessel that lags the reference by more than :data:`RETURN_LAG` (it was still
        drifting away when the state came back, its new estimate had not yet caught its
        velocity, or it cannot follow against the weather) would be pulled after it by the
        whole lag, faster than the reference moves; the reference restarts at rest where the
        vessel is instead (North and East, the heading goes on). The return ends once the
        vessel is within :data:`RETURN_LAG` of the setpoint.
        """
        sp = self.setpoint
        if math.hypot(eta[0] - sp[0], eta[1] - sp[1]) <= RETURN_LAG:
            self.returning = False
            return
        eta_d = self.ref.output()[0]
        if math.hypot(eta[0] - eta_d[0], eta[1] - eta_d[1]) > RETURN_LAG:
            self.ref.restart(eta, dofs=(0, 1))
            self.events['reference_waits'] += 1

    def _start_reference(self) -> None:
        """Start the reference at the current state; hold it unless a setpoint is known."""
        self.returning = False
        self.ref.reset(self.eta)
        if self.setpoint is None:
            self.setpoint = self.eta.copy()
            self.log.append(('info', 'no setpoint yet: holding the first received position '
                                     f'N {self.eta[0]:.2f} m, E {self.eta[1]:.2f} m, heading '
                                     f'{math.degrees(self.eta[2]):.1f} deg'))
        self.ref.set_setpoint(self.setpoint)
        self.started = True

    # ------------------------------------------------------------------ watchdog, services
    def on_watchdog(self, now: float) -> np.ndarray | None:
        """One watchdog tick: zero tau (to publish with the node-clock stamp) while the
        state is stale after a first state and enabled, else None."""
        if not self.enabled or not self.went_stale(
                self.state_received, now, self.state_timeout,
                lambda age: f'state/odom stale ({age:.2f} s): zero tau',
                lambda level, text: self.log.append((level, text))):
            return None
        self.law.actuators_zeroed()
        self.tau = np.zeros(3)
        return self.tau

    def enable(self, flag: bool) -> tuple[str, np.ndarray | None]:
        """``dp/enable``: (reply, tau to publish once or None). Disabling gives zero tau
        once; enabling restarts the law and the reference from the current state."""
        if flag and not self.enabled:
            self.enabled = True
            self.law.reset()
            self.velocity_mode = 'position'
            if self.eta is not None:
                self._start_reference()
            return 'DP enabled', None
        if not flag and self.enabled:
            self.enabled = False
            self.law.actuators_zeroed()
            self.tau = np.zeros(3)
            return 'DP disabled: zero tau sent once', self.tau
        return f'DP already {"enabled" if self.enabled else "disabled"}', None

    def on_time_jump(self, now: float) -> str:
        """After the clock jumped backwards to ``now`` (:meth:`Loop.time_jump`, which has
        cleared the stamps, the step dt and the watchdog timers): the reference restarts
        at the next state as after an outage (:meth:`_resume`: the vessel may be anywhere
        after a simulator restart), the integrator keeps its force, and a setpoint
        scheduled for a stamp of the old time line is dropped."""
        self._now = now
        self.resume_pending = self.started
        if self.scheduled is not None:
            self.log.append(('info', f'setpoint scheduled for t = {self.scheduled[0]:.2f} s '
                                     'dropped: the clock jumped back'))
            self.scheduled = None
        self.log.append(('info', f'clock jumped back to {now:.2f} s: stamps cleared, '
                                 'reference restarts from the next state'))
        return 'stamps cleared, reference restarts from the next state, integrator kept'

    def reset(self) -> str:
        """``~/reset``: clear the integrator and internal states, restart the reference."""
        self.law.reset()
        self.velocity_mode = 'position'
        if self.eta is not None:
            self._start_reference()
        return 'integrator cleared, reference restarted from the current state'

    def drain_log(self) -> list[tuple[str, str]]:
        """The queued log lines, oldest first; the queue is emptied."""
        out, self.log = self.log, []
        return out

    # ------------------------------------------------------------------ diagnostics
    def status(self, now: float) -> Status:
        """OK running or disabled, WARN waiting for the first state, ERROR stale (enabled)."""
        values: dict[str, Any] = {
            'law': self.law.name, 'enabled': self.enabled,
            'tau': ', '.join(f'{x:.4g}' for x in self.tau),
            'saturated': ', '.join(str(bool(s)) for s in self.law.saturated)}
        if self.setpoint is not None:
            values['setpoint'] = (f'{self.setpoint[0]:.2f}, {self.setpoint[1]:.2f}, '
                                  f'{math.degrees(self.setpoint[2]):.1f} deg')
        if self.last_error:
            values['last_error'] = self.last_error
        velocity_law = _is_velocity_law(self.law)
        if self.velocity_setpoint is not None:
            u, v, r = self.velocity_setpoint
            values['velocity_setpoint'] = (f'{u:.3f}, {v:.3f}, {math.degrees(r):.2f} deg/s'
                                           + ('' if velocity_law else
                                              f' (ignored by {self.law.name})'))
        if velocity_law:
            values['mode'] = self.velocity_mode
        diagnostics = getattr(self.law, 'diagnostics', None)
        if diagnostics is not None:
            values.update(diagnostics())
        status = input_status(values, STATE, self.state_received, now, self.enabled,
                              self.stale, self.state_timeout, 'state_age', 'zero tau')
        if status is not None:
            return status
        if velocity_law and self.velocity_mode != 'position':
            nu_d = getattr(self.law, 'nu_d', None)
            if nu_d is not None:
                e = self.nu - nu_d
                values['velocity_error'] = (f'{e[0]:.3f}, {e[1]:.3f}, '
                                            f'{math.degrees(e[2]):.3f} deg/s')
            if self.velocity_mode == 'stopping':
                return Status(WARN, f'running ({self.law.name}): {VELOCITY_SETPOINT} stale, '
                                    'stopping to hold position', values)
        elif self.eta_d is not None:
            e = self.eta - self.eta_d
            dp_, dh = math.hypot(e[0], e[1]), abs(math.degrees(ssa(e[2])))
            values['position_error'] = f'{dp_:.3f}'
            values['heading_error_deg'] = f'{math.degrees(ssa(e[2])):.2f}'
            level, text = deviation_level(dp_, dh, self.values)
            if level != OK:
                return Status(level, f'running ({self.law.name}): {text}', values)
        return Status(OK, f'running ({self.law.name})', values)
