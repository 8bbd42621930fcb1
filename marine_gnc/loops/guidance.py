"""The LOS guidance loop: route, state, steering law, switching, watchdog (no rclpy).

Every decision of the ``los_guidance`` node (:mod:`marine_gnc.nodes.los_guidance`) is made
here: which route is followed (replacement, ``approach_first``, waiting for the first state,
refusals), one guidance step per accepted state with the lookahead (10.57)-(10.58),
enclosure (13.536) or integral LOS law and waypoint switching by circle of acceptance and
along-track distance (:class:`marine_gnc.guidance.los.LosGuidance`), the ``state_timeout``
watchdog (re-publish the last heading and speed, ERROR), which route message is a copy of
one already handled (:meth:`GuidanceLoop.route_copy`) and the ``/diagnostics`` status. The
defaults of the parameters come from the craft (:func:`guidance_specs`). The node converts
messages and publishes what this loop returns.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from marine_gnc.core.config import ConfigError
from marine_gnc.guidance.los import METHODS, SWITCHING, LosGuidance, LosOutput, clean_route
from marine_gnc.loops.base import ERROR, OK, WARN, Loop, Refused, refused, Status
from marine_gnc.loops.craft_defaults import (SHIP_LENGTHS, craft_length, node_section,
                                             with_defaults)
from marine_gnc.models.craft import is_craft_config, load_craft
#: input topics (the names the refusal counters use)
from marine_gnc.core.names import STATE_ODOM, WAYPOINTS
from marine_gnc.core.params import ParamSpec

#: parameters of the steering law (a change re-configures it)
GUIDANCE_KEYS = ('method', 'lookahead', 'enclosure_radius', 'acceptance_radius', 'switching',
                 'along_track_margin', 'ilos_sigma')


def _positive(v) -> str | None:
    return None if v > 0.0 else f'must be > 0, got {v}'


def flat_route(v) -> str | None:
    """Validator of the ``waypoints`` parameter: a flat [N1, E1, N2, E2, ...] number array."""
    if v is None:
        return None
    if isinstance(v, (str, bytes, bool)) or not hasattr(v, '__len__') or \
            any(isinstance(x, (str, bool)) for x in v):
        return 'must be a number array [N1, E1, N2, E2, ...]'
    if len(v) % 2:
        return f'needs pairs [N1, E1, N2, E2, ...], got {len(v)} values'
    return None


def waypoints_param(v) -> np.ndarray | None:
    """The ``waypoints`` parameter as (n, 2) floats, None when unset or empty."""
    if v is None or len(v) == 0:
        return None
    return np.asarray([float(x) for x in v]).reshape(-1, 2)


#: The node's parameters except ``vessel`` and ``waypoints`` (declared with dynamic typing
#: by the node), defaults for the container ship of issue 3 (L = 175 m), in declaration
#: order; :func:`guidance_specs` gives them with the defaults of another craft.
PARAMS = (
    ParamSpec('method', 'lookahead', 'steering law: lookahead, enclosure (13.536) or ilos',
              choices=METHODS),
    ParamSpec('lookahead', 525.0, 'lookahead distance Delta (m) of lookahead and ILOS, > 0',
              'm', lo=0.0, hi=1e7, validator=_positive),
    ParamSpec('enclosure_radius', 525.0,
              'enclosing circle radius R (m) of enclosure LOS, > 0', 'm', lo=0.0, hi=1e7,
              validator=_positive),
    ParamSpec('acceptance_radius', 350.0, 'circle of acceptance (m), > 0', 'm', lo=0.0,
              hi=1e7, validator=_positive),
    ParamSpec('switching', 'both', 'waypoint switching: circle, along_track or both',
              choices=SWITCHING),
    ParamSpec('along_track_margin', 0.0, 'along-track switching when the distance left is '
              'below this (m)', 'm', lo=0.0, hi=1e7),
    ParamSpec('ilos_sigma', 1.75, 'ILOS integral gain sigma (m/s), >= 0', 'm/s', lo=0.0,
              hi=1e3),
    ParamSpec('speed', 7.0, 'speed assignment on autopilot/speed (m/s); 0: not published',
              'm/s', lo=0.0, hi=100.0),
    ParamSpec('approach_first', False,
              'first leg from the craft position to the first waypoint'),
    ParamSpec('state_timeout', 2.0,
              'state older than this (s, node clock): hold heading, ERROR', 's', lo=0.01,
              hi=1e4),
    ParamSpec('watchdog_period', 0.5, 'watchdog tick (s)', 's', lo=0.01, hi=10.0,
              read_only=True),
)


VESSEL = ParamSpec('vessel', 'container_ship', 'craft file in config/vessels/ whose length, '
                   'service speed and defaults section give the defaults of the other '
                   'parameters', read_only=True)

#: Rule for a craft whose YAML gives no ``defaults.los_guidance.ship_lengths`` entry: the
#: length parameters in ship lengths L. The lookahead Delta = 3 L and the circle of
#: acceptance 2 L are those of the container-ship route (issue 3,
#: config/scenarios/container_route.yaml); two ship lengths is the usual circle of
#: acceptance (Fossen Section 10.3.2). The enclosing circle R takes the lookahead.
LENGTH_RULE = {'lookahead': 3.0, 'enclosure_radius': 3.0, 'acceptance_radius': 2.0}
#: ILOS gain sigma = U / 4 (critically damped ILOS error dynamics, as in the scenarios)
SIGMA_PER_SPEED = 0.25


def craft_guidance_defaults(vessel: str) -> tuple[str, dict]:
    """(vessel YAML path, {parameter: default}) of ``vessel``: its ``defaults.los_guidance``
    section, the length rule :data:`LENGTH_RULE` times its length ``main.L`` for every
    length it does not give in ``ship_lengths``, ``speed`` = its service speed (1 m/s when
    it has none) and ``ilos_sigma`` = speed / 4 unless given."""
    path, sec = node_section(vessel, 'los_guidance')
    sec = dict(sec)
    L = craft_length(vessel)
    lengths = dict(LENGTH_RULE)
    given = sec.pop(SHIP_LENGTHS, None) or {}
    if not isinstance(given, dict):
        raise ConfigError(path, f'defaults.los_guidance.{SHIP_LENGTHS}',
                          'must map length parameters to ship lengths')
    for name, n in given.items():
        if name not in LENGTH_RULE:
            raise ConfigError(path, f'defaults.los_guidance.{SHIP_LENGTHS}.{name}',
                              f'not a length parameter ({", ".join(LENGTH_RULE)})')
        if isinstance(n, bool) or not isinstance(n, (int, float)) or not n > 0:
            raise ConfigError(path, f'defaults.los_guidance.{SHIP_LENGTHS}.{name}',
                              f'must be a number of ship lengths > 0, got {n!r}')
        lengths[name] = float(n)
    out = {name: n * L for name, n in lengths.items()}
    if 'speed' not in sec:
        sec['speed'] = _service_speed(vessel)
    out.update(sec)
    speed = out['speed']
    if 'ilos_sigma' not in out and isinstance(speed, (int, float)) and speed >= 0:
        out['ilos_sigma'] = SIGMA_PER_SPEED * float(speed)   # (a bad speed: refused below)
    return path, out


def _service_speed(vessel: str) -> float:
    """The craft's service speed (m/s): 1 m/s for a craft without one, as the simulator
    and the autopilot assume."""
    if not is_craft_config(vessel):
        return 1.0
    return float(getattr(load_craft(vessel), 'service_speed', 1.0))


def guidance_specs(vessel: str) -> list[ParamSpec]:
    """:data:`PARAMS` with the defaults of craft ``vessel`` (:func:`craft_guidance_defaults`).

    Raises
    ------
    ConfigError
        No such vessel, or a bad ``defaults.los_guidance`` entry (file and key named).
    """
    path, values = craft_guidance_defaults(vessel)
    return with_defaults(PARAMS, values, path, 'defaults.los_guidance')


def build_guidance(v: dict) -> LosGuidance:
    """The steering law of parameter values ``v`` (ValueError names a bad value)."""
    return LosGuidance(method=v['method'], lookahead=v['lookahead'],
                       radius=v['enclosure_radius'],
                       acceptance_radius=v['acceptance_radius'],
                       switching=v['switching'],
                       along_track_margin=v['along_track_margin'], sigma=v['ilos_sigma'])


def _cfg(v: dict) -> dict:
    return dict(method=v['method'], lookahead=v['lookahead'], radius=v['enclosure_radius'],
                acceptance_radius=v['acceptance_radius'], switching=v['switching'],
                along_track_margin=v['along_track_margin'], sigma=v['ilos_sigma'])


@dataclass
class GuidanceOutput:
    """What the node publishes after one step (None: that topic is not published).

    Attributes
    ----------
    heading : float
        ``autopilot/heading``: the LOS course chi_d (rad), or the held heading.
    speed : float or None
        ``autopilot/speed`` (m/s); None when the ``speed`` parameter is 0.
    cross_track : float or None
        ``guidance/cross_track_error``: e of (10.55) (m); None for a watchdog re-publish.
    along_track : float or None
        ``guidance/along_track_error``: along-track distance left to the target (m).
    active_leg : int or None
        ``guidance/active_leg``: target waypoint index, -1 once the route is finished.
    los : LosOutput or None
        The guidance step itself (None for a watchdog re-publish).
    """

    heading: float
    speed: float | None = None
    cross_track: float | None = None
    along_track: float | None = None
    active_leg: int | None = None
    los: LosOutput | None = None


def _quiet(level: str, text: str) -> None:
    pass


#: a route equal to any route received less than this (s, shell's wall clock) before it
#: is a copy: a transient-local publisher's message arrives on both subscriptions of the
#: node (one equal to the last new route is a copy at any time: :meth:`route_copy`)
PAIR_WINDOW = 1.0


class GuidanceLoop(Loop):
    """LOS guidance along a route (Fossen Section 10.3.2, (13.536)) with its watchdog.

    Parameters
    ----------
    values : dict
        Parameter values by name (:data:`PARAMS` and ``waypoints``; the ``waypoints``
        route is offered by the node through :meth:`on_route` once it can publish).

    Attributes
    ----------
    log : callable
        ``log(level, text)`` with level ``debug``, ``info``, ``warning`` or ``error``;
        the node sets its logger here.
    guidance : LosGuidance
        The steering law with the active route.

    Raises
    ------
    ValueError
        A steering-law parameter out of its range.
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('t_state',)
    CLOCK_ATTRS = ('state_received',)

    def __init__(self, values: dict):
        super().__init__()
        self.values = dict(values)
        self.log: Callable[[str, str], None] = _quiet
        self.guidance = build_guidance({k: self.values[k] for k in GUIDANCE_KEYS})
        self.pending = None         # route waiting for the first state (approach_first)
        self.route_source = ''
        self.last_error = ''
        self.p_now = None           # last accepted position [N, E]
        self.t_state = None         # its stamp (s)
        self.state_received = None  # node-clock time (s)
        self.stale = False
        self.out: LosOutput | None = None
        self.heading = None         # last published heading (rad)
        self._received: list = []   # (content, wall time) of recent topic routes
        self._last_route = None     # content of the last new route from the topic
        self.copies = 0             # topic routes ignored as copies

    # ------------------------------------------------------------------ parameters
    def validate(self, values: dict) -> str | None:
        """Reason to refuse the changed parameters ``values`` (merged with the current
        ones), or None. Changes take effect in :meth:`apply`."""
        if any(k in values for k in GUIDANCE_KEYS):
            v = {k: self.values[k] for k in GUIDANCE_KEYS}
            v.update({k: values[k] for k in GUIDANCE_KEYS if k in values})
            reason = refused('guidance', lambda: build_guidance(v))
            if reason is not None:
                return reason
        wp = waypoints_param(values.get('waypoints'))
        if wp is not None:
            start = [0.0, 0.0] if self.values['approach_first'] else None
            return refused('route', lambda: clean_route(wp, start=start))
        return None

    def apply(self, values: dict, now: float | None = None) -> GuidanceOutput | None:
        """Take accepted changes: re-configure the law (route and leg kept), offer a new
        ``waypoints`` route (its first step's output, if any, is returned)."""
        self.values.update(values)
        if any(k in values for k in GUIDANCE_KEYS):
            self.guidance.configure(**_cfg({k: self.values[k] for k in GUIDANCE_KEYS}))
        wp = waypoints_param(values.get('waypoints'))
        if wp is not None:
            self.forget_routes()
            return self.on_route(wp, now, 'parameter waypoints')
        return None

    # ------------------------------------------------------------------ route
    def route_copy(self, content, t_wall: float) -> bool:
        """True when a route from the topic with ``content`` (any comparable value: frames
        and coordinates as the message had them, NaN included) received at ``t_wall``
        (s, a monotonic clock) is a copy of one already handled, to be ignored: equal to
        the last new route from the topic (however long ago: an identical route is never
        a new one; a publisher repeating it, ``ros2 topic pub`` at 1 Hz), or to any
        received less than :data:`PAIR_WINDOW` before it (the other subscription's copy of
        a route sent before the last). A route from the ``waypoints`` parameter in
        between makes the topic's next route new (:meth:`forget_routes`). Counts and logs
        (DEBUG) copies.
        """
        recent = [(c, t) for c, t in self._received if t_wall - t < PAIR_WINDOW]
        copy = (self._last_route is not None and self._last_route == content) or \
            any(c == content for c, _ in recent)
        recent.append((content, t_wall))
        if copy:
            self.copies += 1
            self.log('debug', f'{WAYPOINTS}: the same route again (copy {self.copies}): '
                     'ignored')
        else:
            self._last_route = content
        self._received = recent
        return copy

    def forget_routes(self) -> None:
        """The topic's routes seen so far no longer count for :meth:`route_copy` (another
        route, from the ``waypoints`` parameter, is followed)."""
        self._received = []
        self._last_route = None

    def refuse_route(self, reason: str) -> Refused:
        """Count a refused route (kept: the current one) and return the exception."""
        self.last_error = f'route refused: {reason}'
        if self.guidance.route is not None:
            what = 'keeping the current route'
        else:
            what = 'no route: nothing published, the autopilot holds its last setpoint'
        return self.refuse(WAYPOINTS, f'{reason}; {what}')

    def on_route(self, waypoints: np.ndarray, now: float | None = None,
                 source: str = WAYPOINTS) -> GuidanceOutput | None:
        """A new route ([North, East] per waypoint, m): replaces the current one atomically.

        With ``approach_first`` and no state yet it waits for the first state (checked
        now). Returns the first step on the new route when a state is known. ``now`` (node
        clock, s) is not needed by the decision; ``source`` names the route in the log.

        Raises
        ------
        Refused
            A route that :func:`clean_route` refuses (the current route stays), or a failed
            first step.
        """
        wp = waypoints
        if self.values['approach_first'] and self.p_now is None:
            # the first leg starts at the craft: wait for a state (checked now, applied then)
            try:
                clean_route(wp, start=[0.0, 0.0])
            except ValueError as exc:
                raise self.refuse_route(str(exc)) from None
            self.pending = (wp, source)
            self.log('info', f'route from {source} ({len(wp)} waypoints) waits for the '
                     'first state (approach_first)')
            return None
        start = self.p_now if self.values['approach_first'] else None
        try:
            notes = self.guidance.set_route(wp, start=start)     # atomic; old kept on error
        except ValueError as exc:
            raise self.refuse_route(str(exc)) from None
        self.pending = None
        self.route_source = source
        self.last_error = ''
        for n in notes:
            self.log('warning', f'route from {source}: {n}')
        self.log('info', f'new route from {source}: {len(wp)} waypoints, '
                 f'{self.guidance.route.n_legs} legs')
        if self.p_now is not None and self.t_state is not None:
            return self._step(0.0)       # publish the new heading now, not at the next state
        return None

    # ------------------------------------------------------------------ state
    def on_state(self, eta: np.ndarray, nu: np.ndarray, t: float,
                 now: float) -> GuidanceOutput | None:
        """One guidance step per accepted state eta = [N, E, psi] stamped ``t`` (s).

        ``now`` is the node clock (s) for the watchdog. Raises :class:`Refused` for an
        out-of-order stamp or a failed step.
        """
        self.admit_stamp(STATE_ODOM, t)
        timeout = float(self.values['state_timeout'])
        dt = 0.0 if self.t_state is None else min(t - self.t_state, timeout)
        self.p_now, self.t_state = eta[:2].copy(), t
        self.state_received = now
        if self.stale:
            self.stale = False
            self.log('info', 'fresh state again: guidance resumed')
        if self.pending is not None:
            wp, source = self.pending
            return self.on_route(wp, now, source)
        return self._step(dt)

    def _step(self, dt: float) -> GuidanceOutput | None:
        if self.guidance.route is None:
            return None
        try:
            out = self.guidance.update(self.p_now, dt)
        except ValueError as exc:
            self.last_error = str(exc)
            raise self.refuse(STATE_ODOM, f'guidance: {exc}') from None
        if out.switched:
            self.log('info', 'last waypoint reached: holding the course of the last leg'
                     if out.finished else
                     f'waypoint reached; now heading for waypoint {out.target}')
        self.out = out
        res = self._hold(out.chi_d)
        res.cross_track = float(out.cross_track)
        res.along_track = float(out.remaining)
        res.active_leg = -1 if out.finished else int(out.target)
        res.los = out
        return res

    def _hold(self, heading: float) -> GuidanceOutput:
        self.heading = float(heading)
        speed = float(self.values['speed'])
        return GuidanceOutput(heading=self.heading, speed=speed if speed > 0.0 else None)

    # ------------------------------------------------------------------ watchdog
    def on_watchdog(self, now: float) -> GuidanceOutput | None:
        """Watchdog tick at node-clock ``now``: with the state older than ``state_timeout``
        the last heading (and speed) is returned for re-publishing, so the autopilot
        holds it."""
        if self.went_stale(self.state_received, now, float(self.values['state_timeout']),
                           lambda age: f'state/odom lost ({age:.1f} s): holding the last '
                           'heading', self.log) and self.heading is not None:
            return self._hold(self.heading)
        return None

    # ------------------------------------------------------------------ status
    def status(self, now: float) -> Status:
        """OK following / finished, WARN no route or waiting for state, ERROR state lost."""
        g = self.guidance
        values = {'method': g.method, 'route_source': self.route_source or '-'}
        if g.route is not None:
            values['legs'] = g.route.n_legs
        if self.out is not None:
            o = self.out
            values.update({'target_waypoint': o.target,
                           'cross_track_error': f'{o.cross_track:.3f}',
                           'distance_to_go': f'{o.remaining:.2f}',
                           'heading_deg': f'{math.degrees(o.chi_d):.2f}'})
        if self.last_error:
            values['last_error'] = self.last_error
        if self.state_received is None:
            return Status(WARN, 'waiting for state/odom', values)
        age = now - self.state_received
        values['state_age'] = f'{age:.2f}'
        if self.stale or age > float(self.values['state_timeout']):
            return Status(ERROR, f'state/odom lost ({age:.1f} s): holding the last heading',
                          values)
        if g.route is None:
            return Status(WARN, 'no route: nothing published', values)
        if g.finished:
            return Status(OK, 'route finished: holding the course of the last leg', values)
        return Status(OK, f'following ({g.method})', values)
