"""The allocation loop: control/tau to per-actuator commands (Fossen Section 12.3).

Pure numpy (no rclpy): every decision of the ``allocation`` node. A tau is admitted (a zero
stamp takes the node clock, an older stamp than the last is refused), the actuators left out
are those failed on ``actuators/health`` or named in ``failed_actuators``, the rate and slew
limits act relative to the previous command over dt = the difference of tau stamps (clipped
to [0.1, 10] x ``period``), and the ``tau_timeout`` watchdog sends zero thrust once (angles
kept). The allocator is rebuilt, checked first, when one of its settings changes.

The :class:`~marine_gnc.allocation.thrust_allocation.ThrustAllocator` solves the constrained
problem (12.248)-(12.250) (``method`` qp) or applies the weighted generalized inverse (12.252)
with saturation (``method`` pinv).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Iterable, Sequence

import numpy as np

from marine_gnc.allocation import qp as qpmod
from marine_gnc.allocation.thrust_allocation import (
    ActuatorState, AllocationResult, ThrustAllocator, dof_capability)
from marine_gnc.loops.base import ERROR, OK, WARN, Loop, Status
from marine_gnc.models.thrusters import ThrusterLayout
from marine_gnc.models.vessel import VesselModel, load_vessel
#: topic of the tau input (refusals are counted under it)
from marine_gnc.core.names import CONTROL_TAU
from marine_gnc.core.params import ParamSpec, check_values, defaults, n_values

#: parameters that make up the allocator (a change rebuilds it)
ALLOC_KEYS = ('weights', 'dof_weights', 'slack_weight', 'polygon_sides', 'solver')
#: diagnostic levels of an ``actuators/health`` status that mean failed (ERROR, STALE)
FAILED_LEVELS = (2, 3)


def _names_of(layout: ThrusterLayout):
    """Validator: actuator names of ``layout`` (empty strings ignored)."""
    def check(names):
        unknown = sorted(set(x for x in names if x) - set(layout.names))
        return f'unknown actuators {unknown}; known: {layout.names}' if unknown else None
    return check


def allocation_specs(layout: ThrusterLayout) -> list[ParamSpec]:
    """The ``allocation`` node's parameters after ``vessel`` (in declaration order)."""
    n = layout.n
    return [
        ParamSpec('method', 'qp', 'qp (constrained, Section 12.3) or pinv (generalized '
                  'inverse, saturated)', choices=('qp', 'pinv')),
        ParamSpec('solver', 'daqp', 'QP solver (daqp is the fastest by '
                  'bench/bench_allocation.py)', choices=qpmod.SOLVERS),
        ParamSpec('period', 0.1, 'allocation period (s): dt of the rate limits for the first '
                  'tau, and always when dt_from_stamps is false', 's', lo=1e-3, hi=10.0),
        ParamSpec('dt_from_stamps', True, 'dt of the rate limits = difference of tau stamps, '
                  'clipped to [0.1, 10] x period'),
        ParamSpec('rate_limits', True, 'limit thrust rate and azimuth slew relative to the '
                  'previous command (qp)'),
        ParamSpec('weights', [1.0] * n, 'per-actuator cost weight on (thrust / max_thrust)^2',
                  validator=n_values((n,), positive=True)),
        ParamSpec('dof_weights', [1.0, 1.0, 1.0], 'weights of the X, Y, N residual when tau '
                  'is infeasible', validator=n_values((3,), positive=True)),
        ParamSpec('slack_weight', 1e8, 'slack weight Q relative to the thrust cost',
                  lo=1.0, hi=1e10),
        ParamSpec('polygon_sides', 16, 'sides of the polygon inscribed in an azimuth thrust '
                  'circle', lo=8, hi=128),
        ParamSpec('failed_actuators', [''], 'actuators to leave out in addition to '
                  'actuators/health', validator=_names_of(layout)),
        ParamSpec('capability_warn', 0.01, 'WARN when the weighted residual |tau_achieved - '
                  'tau| exceeds this fraction of the capability', lo=0.0, hi=10.0),
        ParamSpec('tau_timeout', 1.0, 'no tau for this long (s, node clock): zero thrust once '
                  'and ERROR', 's', lo=0.01, hi=1e4),
        ParamSpec('watchdog_period', 0.1, 'watchdog tick (s)', 's', lo=0.01, hi=10.0,
                  read_only=True),
        ParamSpec('publish_per_actuator', False, 'also publish thrusters/<name>/thrust and '
                  '/angle (std_msgs/Float64)'),
        ParamSpec('tau_bound_multiple', 10.0, 'a tau beyond this multiple of the thrusters\' '
                  'capability in any DOF is refused (not allocated)', lo=1.0, hi=1e3),
    ]


#: the ``vessel`` parameter (declared first: the others depend on its layout)
VESSEL_SPEC = ParamSpec('vessel', 'supply_vessel', 'vessel file in config/vessels/',
                        read_only=True)


def actuator_name(status_name: str) -> str:
    """Actuator of a DiagnosticStatus name: ``bow_tunnel_1`` or ``thrusters: bow_tunnel_1``."""
    return status_name.rsplit(': ', 1)[-1].strip()


@dataclass
class AllocationOutput:
    """One ``actuators/command`` and its ``allocation/achieved_tau``.

    Attributes
    ----------
    t : float
        Stamp to publish both with (s): the tau's stamp, or the node clock ``now`` when
        ``clock_stamped`` (a zero-stamped tau, the watchdog's zero command).
    names : list of str
        Actuators in layout order (JointState ``name``).
    thrust, angle, shaft_speed : numpy.ndarray
        Per actuator: thrust (N), azimuth angle (rad), shaft speed (rad/s).
    tau_achieved : numpy.ndarray
        [X, Y, N] = B f of the command.
    clock_stamped : bool
        True when ``t`` is the node clock (the shell then stamps with its clock reading).
    error : str
        Set when the allocation failed and the saturated pinv was used (log ERROR, throttled).
    notes : list of (level, text)
        Log lines (``info``, ``warning``, ``error``), not throttled.
    """

    t: float
    names: list[str]
    thrust: np.ndarray
    angle: np.ndarray
    shaft_speed: np.ndarray
    tau_achieved: np.ndarray
    clock_stamped: bool = False
    error: str = ''
    notes: list[tuple[str, str]] = field(default_factory=list)

    # tolist gives the floats that float() of each element gives, without iterating numpy
    # scalars
    @property
    def position(self) -> list[float]:
        """JointState ``position``: the angles (rad)."""
        return _floats(self.angle)

    @property
    def velocity(self) -> list[float]:
        """JointState ``velocity``: the shaft speeds (rad/s)."""
        return _floats(self.shaft_speed)

    @property
    def effort(self) -> list[float]:
        """JointState ``effort``: the thrusts (N)."""
        return _floats(self.thrust)


def _floats(a) -> list[float]:
    """``a`` as a list of floats; a float array (the allocator's) without asarray's 0.1 us."""
    if type(a) is np.ndarray and a.dtype == np.float64:
        return a.tolist()
    return np.asarray(a, dtype=float).tolist()


class AllocationLoop(Loop):
    """Every decision of the ``allocation`` node (see the module docstring).

    Parameters
    ----------
    vessel : VesselModel or str
        The vessel (its thruster layout), or the name of its YAML in ``config/vessels/``.
    values : dict
        Parameter values by name (:func:`allocation_specs`); missing ones take the defaults.
    now : float
        Node-clock time (s) of the start: the watchdog's reference before the first tau.

    Raises
    ------
    ValueError
        A parameter value or allocator setting is refused.
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('last_stamp',)
    CLOCK_ATTRS = ('last_received', 'started')

    def __init__(self, vessel: VesselModel | str, values: dict | None = None,
                 now: float = 0.0):
        super().__init__()
        if isinstance(vessel, str):
            vessel = load_vessel(vessel)
        self.layout: ThrusterLayout = vessel.layout
        self.names = list(self.layout.names)
        self.specs = allocation_specs(self.layout)
        v = defaults(self.specs)
        v.update(values or {})
        reason = check_values(self.specs, v)
        if reason:
            raise ValueError(reason)
        self.values: dict[str, Any] = v
        self.alloc = self._make_allocator(v)
        self._candidate: ThrustAllocator | None = None
        n = self.layout.n
        self.health_failed = np.zeros(n, dtype=bool)
        self.last: AllocationResult | ActuatorState | None = None
        self.last_stamp: float | None = None      # stamp of the last tau (s)
        self.last_received: float | None = None   # node-clock time it arrived (s)
        self.started = now
        self.stale = False
        self.commands = 0
        self.infeasible = 0
        self.beyond = False
        self.result: AllocationResult | None = None
        self.last_error = ''
        #: per-DOF capability |X|, |Y|, |N| of the healthy layout (the tau bound's unit)
        self.capability = np.asarray(dof_capability(self.layout), dtype=float)
        self._capability = self.capability.tolist()

    # ------------------------------------------------------------------ parameters
    def _make_allocator(self, v: dict) -> ThrustAllocator:
        return ThrustAllocator(self.layout, weights=v['weights'], dof_weights=v['dof_weights'],
                               slack_weight=float(v['slack_weight']),
                               polygon_sides=int(v['polygon_sides']), solver=v['solver'])

    def _changed(self, values: dict, changed: Iterable[str] | None) -> set[str]:
        if changed is not None:
            return set(changed)
        return {k for k, x in values.items() if self.values.get(k) != x}

    def validate(self, values: dict, changed: Iterable[str] | None = None) -> str | None:
        """Reason to refuse ``values`` (all parameters, pending changes merged), or None.

        A change of an allocator setting (:data:`ALLOC_KEYS`) builds the new allocator here
        (kept for :meth:`apply`). ``changed``: the names being set (default: those that
        differ from the current values).
        """
        reason = check_values(self.specs, values)
        if reason:
            return reason
        if self._changed(values, changed) & set(ALLOC_KEYS):
            try:
                self._candidate = self._make_allocator(values)
            except ValueError as exc:
                return f'allocation settings refused: {exc}'
        return None

    def apply(self, values: dict, changed: Iterable[str] | None = None) -> None:
        """Take accepted ``values``; an allocator setting change swaps the allocator in."""
        keys = self._changed(values, changed)
        self.values = dict(values)
        if keys & set(ALLOC_KEYS):
            self.alloc = self._candidate or self._make_allocator(
                {k: values[k] for k in ALLOC_KEYS})
            self._candidate = None

    def failed(self) -> np.ndarray:
        """Actuators left out now: failed on actuators/health or named in failed_actuators."""
        mask = self.health_failed.copy()
        for name in self.values['failed_actuators']:
            if name:
                mask[self.layout.index(name)] = True
        return mask

    # ------------------------------------------------------------------ inputs
    def on_health(self, reports: np.ndarray | Sequence) -> list[tuple[str, str]]:
        """Per-actuator health; a change takes effect with the next tau.

        Parameters
        ----------
        reports : bool mask (n), list of failed names, or list of (name, level, message)
            A mask or a (non-empty) name list gives every actuator's state; (name, level,
            message) triples are ``actuators/health`` statuses (name ``<actuator>`` or
            ``<prefix>: <actuator>``, level ERROR or STALE = failed, statuses about other
            things ignored); an empty list changes nothing.

        Returns
        -------
        list of (level, text)
            The log lines of the changes.
        """
        if isinstance(reports, np.ndarray):
            reports = [(name, FAILED_LEVELS[0] if f else 0, '')
                       for name, f in zip(self.names, reports)]
        elif len(reports) and isinstance(reports[0], str):
            failed = set(reports)
            reports = [(name, FAILED_LEVELS[0] if name in failed else 0, '')
                       for name in self.names]
        notes = []
        for status_name, level, message in reports:
            try:
                i = self.layout.index(actuator_name(status_name))
            except KeyError:
                continue        # a status about something else
            failed = level in FAILED_LEVELS
            if failed != self.health_failed[i]:
                self.health_failed[i] = failed
                name = self.layout.names[i]
                if failed:
                    notes.append(('warning', f'actuator {name} failed ({message}): '
                                             'reallocating without it'))
                else:
                    notes.append(('info', f'actuator {name} healthy again'))
        return notes

    def on_tau(self, tau: np.ndarray, t: float, now: float,
               t_clock: float | None = None) -> AllocationOutput | None:
        """Allocate one tau; the command is stamped with the tau's stamp.

        Parameters
        ----------
        tau : numpy.ndarray
            6-DOF [X, Y, Z, K, M, N] in FRD (X, Y, N are allocated) or 3-DOF [X, Y, N].
        t : float
            The tau's stamp (s); zero or less: the node clock is taken.
        now : float
            Node-clock time (s).
        t_clock : float, optional
            The node clock as the stamp the shell would publish (s); default ``now``.

        Raises
        ------
        Refused
            A non-finite tau, an out-of-order stamp (counted).
        """
        tau = np.asarray(tau, dtype=float)
        # (the node refuses it when converting); a vector in floats: numpy's isfinite and all
        # on six elements cost more than the test (its floats serve the bound test too)
        floats = tau.tolist() if tau.ndim == 1 else None
        finite = (all(map(math.isfinite, floats)) if floats is not None
                  else np.isfinite(tau).all())
        if not finite:
            raise self.refuse(CONTROL_TAU, 'non-finite force or torque; nothing published')
        clock_stamped = t <= 0.0
        if clock_stamped:
            t = now if t_clock is None else t_clock
        if tau.shape == (6,):
            fx, fy, _, _, _, mz = floats
            floats = [fx, fy, mz]
            tau = np.array(floats)
        v = self.values
        if self._beyond_bound(tau, float(v['tau_bound_multiple']), floats):
            raise self.refuse(CONTROL_TAU, 'tau [' + ', '.join(f'{x:.4g}' for x in tau) +
                              '] beyond tau_bound_multiple '
                              f'{float(v["tau_bound_multiple"]):g} x the capability [' +
                              ', '.join(f'{x:.4g}' for x in self.capability) + ']; nothing '
                              'published')
        self.admit_stamp(CONTROL_TAU, t, allow_equal=True)
        period = float(v['period'])
        dt = period
        if v['dt_from_stamps'] and self.last_stamp is not None:
            dt = min(max(t - self.last_stamp, 0.1 * period), 10.0 * period)
        previous = self.last if v['rate_limits'] else None
        # the allocator copies the mask (and does not keep or write the one passed)
        failed = self.failed() if any(v['failed_actuators']) else self.health_failed
        error = ''
        try:
            if v['method'] == 'pinv':
                res = self.alloc.pinv(tau, failed=failed, previous=self.last, saturate=True)
            else:
                res = self.alloc.allocate(tau, previous, dt if previous is not None else None,
                                          failed=failed)
        except (ValueError, qpmod.QPError) as exc:
            # Should not happen (the QP is feasible by construction); stay safe and saturate
            # toward the demanded direction: the generalized inverse scaled as a whole until
            # the most loaded actuator is at its limit (never every actuator at its limit)
            self.last_error = error = (f'allocation failed: {exc}; generalized inverse scaled '
                                       'toward the demanded tau used')
            res = self.alloc.pinv(tau, failed=failed, previous=self.last, uniform=True)
        self.last, self.last_stamp, self.result = res, t, res
        self.last_received = now
        self.commands += 1
        self.beyond = res.residual_norm > float(v['capability_warn'])
        if self.beyond:
            self.infeasible += 1
        notes = []
        if self.stale:
            self.stale = False
            notes.append(('info', 'control/tau fresh again: allocating'))
        return AllocationOutput(t, self.names, res.thrust, res.angle, res.shaft_speed,
                                res.tau_achieved, clock_stamped, error, notes)

    def _beyond_bound(self, tau: np.ndarray, multiple: float, floats: list | None = None
                      ) -> bool:
        """Any |tau_i| > multiple x capability_i. For [X, Y, N] in floats (``floats``: tau's,
        when the caller has them), the comparisons of the array form without its numpy calls
        on three elements."""
        if tau.shape != (3,):
            return bool(np.any(np.abs(tau) > multiple * self.capability))
        (x, y, n), (cx, cy, cn) = tau.tolist() if floats is None else floats, self._capability
        return abs(x) > multiple * cx or abs(y) > multiple * cy or abs(n) > multiple * cn

    # ------------------------------------------------------------------ watchdog
    def on_watchdog(self, now: float) -> AllocationOutput | None:
        """No tau for tau_timeout: zero thrust once (angles kept) and ERROR until tau returns.

        Returns the zero command when the watchdog fires, else None: stamped with the last
        tau's stamp (the inputs' time line), ``now`` (``clock_stamped``) before any tau.
        """
        if self.stale:
            return None
        ref = self.started if self.last_received is None else self.last_received
        age = now - ref
        if age <= float(self.values['tau_timeout']):
            return None
        self.stale = True
        n = self.layout.n
        angle = np.zeros(n) if self.last is None else np.array(self.last.angle)
        zero = np.zeros(n)
        self.last = ActuatorState(zero.copy(), angle)
        if self.last_received is None:
            note = ('warning', f'no control/tau in {age:.2f} s since start: zero thrust sent')
        else:
            note = ('error', f'no control/tau for {age:.2f} s: zero thrust sent')
        if self.last_stamp is None:
            return AllocationOutput(now, self.names, zero, angle, zero, np.zeros(3), True, '',
                                    [note])
        return AllocationOutput(self.last_stamp, self.names, zero, angle, zero, np.zeros(3),
                                False, '', [note])

    # ------------------------------------------------------------------ diagnostics
    def status(self, now: float) -> Status:
        """What ``/diagnostics`` reports at node-clock time ``now``."""
        failed = [n for n, f in zip(self.layout.names, self.failed()) if f]
        method = self.values['method']
        values = {'method': method, 'solver': self.alloc.solver,
                  'commands': self.commands, 'infeasible': self.infeasible,
                  'failed_actuators': ', '.join(failed) or 'none'}
        if self.last_error:
            values['last_error'] = self.last_error
        r = self.result
        if r is not None:
            values['tau_requested'] = ', '.join(f'{x:.4g}' for x in r.tau_requested)
            values['tau_achieved'] = ', '.join(f'{x:.4g}' for x in r.tau_achieved)
            values['residual_norm'] = f'{r.residual_norm:.3g}'
            values['thrust'] = ', '.join(f'{x:.4g}' for x in r.thrust)
        if r is None:
            return Status(WARN, 'waiting for control/tau'
                          + ('; zero thrust sent' if self.stale else ''), values)
        if self.stale:
            age = now - self.last_received
            return Status(ERROR, f'no control/tau for {age:.1f} s: zero thrust sent', values)
        if self.beyond:
            pct = 100.0 * (1.0 - min(1.0, r.residual_norm /
                                     max(self.alloc.weighted_residual(r.tau_requested),
                                         1e-300)))
            return Status(WARN, f'tau beyond capability: achieved [{values["tau_achieved"]}] '
                          f'of requested [{values["tau_requested"]}] ({pct:.0f} %)', values)
        if failed:
            return Status(WARN, f'allocating without {", ".join(failed)}', values)
        return Status(OK, f'allocating ({method})', values)
