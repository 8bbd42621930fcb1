"""The heading, speed and depth autopilot loop (no rclpy).

Every decision of the ``autopilot`` node (:mod:`marine_gnc.nodes.autopilot`) is made here:
the heading, speed and depth setpoints (refusals, ranges, the third-order reference model
(13.210)), which input feeds what (``imu/data``: heading, yaw and pitch rate, one control
step each; ``state/odom``: surge, sway, depth and heave, fresh for ``state_timeout`` on the
node clock), the law step producing the rudder, stern-plane and shaft (or thrust) commands,
the ``state_timeout`` watchdog (rudder and planes amidships, shaft held, ERROR),
enable/disable, reset, the live law switch (validate -> build -> swap, bumpless) and the
``/diagnostics`` status. The heading laws come from
:data:`marine_gnc.control.heading.HEADING_LAWS`, the depth law from
:data:`marine_gnc.control.depth.DEPTH_LAWS`, both built on an
:class:`marine_gnc.control.heading.AutopilotDesign`. The node converts messages and
publishes what this loop returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable

import numpy as np

from marine_gnc.core.config import ConfigError, resolve
from marine_gnc.control.heading import HEADING_LAWS, AutopilotDesign, SpeedPI
from marine_gnc.control.depth import DEPTH_LAW, DEPTH_LAWS
from marine_gnc.control.reference import AutopilotReference
from marine_gnc.core.kinematics import ssa
from marine_gnc.loops.base import (OK, WARN, input_status, Loop, refused, Status,
                                   try_designs)
#: input topics (the names the refusal counters use)
from marine_gnc.core.names import (AUTOPILOT_DEPTH, AUTOPILOT_HEADING, AUTOPILOT_SPEED, IMU,
                                   STATE_ODOM)
from marine_gnc.core.params import ParamSpec, check_values, defaults
from marine_gnc.loops.craft_defaults import node_section, with_defaults
from marine_gnc.models.craft import load_craft

#: step assumed for the first IMU message (no previous stamp), s
FIRST_DT = 0.1
#: setpoints on one topic less than this apart (s, on the node clock or the wall clock)
#: start a stream (a guidance node publishing at its rate, 10 Hz): each is logged at DEBUG
STREAM_START = 0.5
#: a gap longer than this (s, on both clocks) ends the stream: a setpoint after it
#: (``ros2 topic pub``, once or at its 1 Hz) is logged at INFO when its value is new
STREAM_END = 5.0


class SetpointLog:
    """Which level a setpoint is logged at: INFO for a new value outside a stream (a change
    of state a user made), DEBUG for a repeated value and for each setpoint of a stream.

    A stream starts with two setpoints less than :data:`STREAM_START` apart and ends with a
    gap of more than :data:`STREAM_END`. A gap counts on the shorter of the node clock
    (simulated time runs slower than the wall clock at a real-time factor below 1) and the
    wall clock (a lockstep run far faster than real time receives a guidance's setpoints in
    bursts on the simulated clock).
    """

    def __init__(self):
        self.value: float | None = None
        self.times: tuple[float | None, float | None] | None = None
        self.stream = False

    def level(self, value: float, now: float | None, wall: float | None) -> str:
        """``info`` or ``debug`` for ``value`` received at node-clock ``now`` and wall-clock
        ``wall`` (s, monotonic; either None when unknown)."""
        gaps = [] if self.times is None else [
            t - t0 for t, t0 in zip((now, wall), self.times)
            if t is not None and t0 is not None and t - t0 >= 0.0]
        gap = min(gaps) if gaps else None
        if gap is not None:
            if self.stream and gap > STREAM_END:
                self.stream = False
            elif gap < STREAM_START:
                self.stream = True
        new = self.value is None or value != self.value
        self.value, self.times = value, (now, wall)
        return 'info' if new and not self.stream else 'debug'


# --------------------------------------------------------------------------- parameters
VESSEL = ParamSpec('vessel', 'container_ship', 'craft file in config/vessels/ (a '
                   'rudder/propeller Craft)', read_only=True)
LAW = ParamSpec('law', 'pid', 'heading law: ' + ', '.join(HEADING_LAWS.names()),
                choices=HEADING_LAWS.names())
ENABLED = ParamSpec('enabled', True, 'start enabled (autopilot/enable switches it at run time)',
                    read_only=True)
STATE_TIMEOUT = ParamSpec('state_timeout', 1.0, 'IMU older than this (s, node clock): rudder '
                          'amidships, ERROR', 's', lo=0.01, hi=1e4)
WATCHDOG_PERIOD = ParamSpec('watchdog_period', 0.1, 'watchdog tick (s)', 's', lo=0.01, hi=10.0,
                            read_only=True)
SPEED_CONTROL = ParamSpec('speed_control', True, 'control the shaft speed (false: hold the '
                          'trim shaft speed)')
SPEED_PARAMS = (
    ParamSpec('speed.kp', 4.0, 'speed PI: shaft speed per speed error ((rad/s)/(m/s))',
              '(rad/s)/(m/s)', lo=0.0, hi=1e4),
    ParamSpec('speed.ki', 0.05, 'speed PI: integral gain ((rad/s)/m)', '(rad/s)/m', lo=0.0,
              hi=1e4),
)
MAX_DEPTH = ParamSpec('max_depth', 100.0, 'largest accepted depth setpoint (m)', 'm', lo=0.0,
                      hi=1e4)

#: parameters the heading law is built from (a change rebuilds the running law)
LAW_KEYS = ('law',) + tuple(s.name for s in HEADING_LAWS.specs())
REF_KEYS = tuple(s.name for s in AutopilotReference.PARAMS)
SPEED_KEYS = tuple(s.name for s in SPEED_PARAMS)


def service_speed(craft) -> float:
    """The craft's service speed (m/s; 1 when it has none)."""
    return float(getattr(craft, 'service_speed', 1.0))


def load_autopilot_craft(vessel: str):
    """The craft of ``vessel`` (ConfigError on the ``vessel`` parameter when it is not one)."""
    try:
        return load_craft(vessel)
    except (ConfigError, ValueError) as exc:
        raise ConfigError('<parameters>', 'vessel', f'not a craft: {exc}') from exc


def craft_section(vessel: str | None) -> tuple[str, dict]:
    """(vessel YAML path, ``defaults.autopilot`` of it): the craft's own defaults of the
    autopilot's parameters, e.g. the law and the reference model's rate and acceleration
    limits (each with its source in the file). Empty for a craft without a file or
    section: the defaults of the specs (the container ship's) hold."""
    if not vessel:
        return '', {}
    try:
        resolve('vessels', vessel)
    except ConfigError:
        return '', {}       # a craft built in code: no file
    return node_section(vessel, 'autopilot')


def _craft_defaults(specs_: list[ParamSpec], vessel: str | None) -> list[ParamSpec]:
    """``specs_`` with the defaults of ``defaults.autopilot`` of ``vessel`` that belong to
    them (the others are checked by :func:`specs`)."""
    path, sec = craft_section(vessel)
    names = {s.name for s in specs_}
    return with_defaults(specs_, {k: v for k, v in sec.items() if k in names}, path,
                         'defaults.autopilot')


def base_specs(craft, vessel: str | None = None) -> list[ParamSpec]:
    """The parameters declared before the control model is identified (in declaration
    order): ``law`` .. ``design_speed`` (the speed of the identification), with the
    defaults of craft file ``vessel`` (:func:`craft_section`)."""
    return _craft_defaults(
        [LAW, ENABLED, STATE_TIMEOUT, WATCHDOG_PERIOD,
         ParamSpec('design_speed', service_speed(craft), 'speed the control model is '
                   'identified at (m/s)', 'm/s', lo=0.1, hi=30.0, read_only=True)], vessel)


def design_specs(design: AutopilotDesign) -> list[ParamSpec]:
    """The parameters that follow (declaration order): speed range and control, every heading
    law's (craft defaults), reference, speed PI, and the depth mode's of a craft with stern
    planes."""
    craft = design.craft
    max_speed = service_speed(craft) * 1.5
    if design.i_shaft is not None and hasattr(craft, 'steady_speed'):
        try:
            max_speed = craft.steady_speed(craft.actuators[design.i_shaft].max)
        except ValueError:
            pass
    out = [ParamSpec('max_speed', float(max_speed), 'largest accepted speed setpoint (m/s)',
                     'm/s', lo=0.0, hi=50.0), SPEED_CONTROL]
    out += design.heading_specs()
    out += list(AutopilotReference.PARAMS) + list(SPEED_PARAMS)
    if design.i_plane is not None:
        out += list(DEPTH_LAWS[DEPTH_LAW].PARAMS) + [MAX_DEPTH]
    return _craft_defaults(out, design.vessel_name)


def specs(design: AutopilotDesign) -> list[ParamSpec]:
    """Every parameter of the autopilot of ``design`` (``vessel`` first), declaration order.

    Raises
    ------
    ConfigError
        A ``defaults.autopilot`` entry of the craft file that is no parameter of it.
    """
    out = [VESSEL] + base_specs(design.craft, design.vessel_name) + design_specs(design)
    path, sec = craft_section(design.vessel_name)
    with_defaults(out, sec, path, 'defaults.autopilot')     # refuses an unknown name
    return out


# --------------------------------------------------------------------------- output
@dataclass
class ActuatorCommand:
    """One ``actuators/command`` (sensor_msgs/JointState) to publish.

    Attributes
    ----------
    t : float
        Stamp (s): the IMU stamp of a control step, the node clock of a watchdog or
        disable command.
    name, position, velocity : list
        Rudder (angle in ``position``), stern plane if any, propeller (shaft speed in
        ``velocity``), then the thrust input of a thrust-and-rudder craft.
    effort : list
        Empty, or the thrust (N) in the thrust input's slot, zeros before it.
    """

    t: float
    name: list[str]
    position: list[float]
    velocity: list[float]
    effort: list[float] = field(default_factory=list)


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python floats, ints and lists (inside
    dicts, lists and tuples too), for a log line that reads ``35.64``, not
    ``np.float64(35.64)``."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def describe_text(gains: dict) -> str:
    """A law's ``describe()`` on one line: ``{'Kp': 35.64, 'Kd': 1.2e+03}`` (floats to 4
    significant digits, numpy values as plain Python ones)."""
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f'{v:.4g}'
        if isinstance(v, list):
            return '[' + ', '.join(fmt(x) for x in v) + ']'
        return repr(v)
    return '{' + ', '.join(f'{k!r}: {fmt(v)}' for k, v in plain(gains).items()) + '}'


def _quiet(level: str, text: str) -> None:
    pass


def _autopilot_design(craft_or_vessel: Any, values: dict) -> AutopilotDesign:
    """The design of :class:`AutopilotLoop` (its control model identified once).

    Parameters
    ----------
    craft_or_vessel : str, Craft or AutopilotDesign
        As :class:`AutopilotLoop`; a design is returned as it is.
    values : dict
        The parameter values; a craft file name is set as ``vessel`` unless given (changed in
        place), ``design_speed`` (default the service speed) and ``vessel`` (default the
        craft's name) are read.

    Returns
    -------
    AutopilotDesign

    Raises
    ------
    ConfigError
        A craft file that is not a craft (``vessel``).
    """
    if isinstance(craft_or_vessel, AutopilotDesign):
        return craft_or_vessel
    if isinstance(craft_or_vessel, str):
        values.setdefault('vessel', craft_or_vessel)
        craft = load_autopilot_craft(craft_or_vessel)
    else:
        craft = craft_or_vessel
    return AutopilotDesign(craft, values.get('design_speed', service_speed(craft)),
                           values.get('vessel', craft.name))


def _autopilot_values(design: AutopilotDesign, values: dict) -> dict:
    """Every parameter of the autopilot of ``design``: the defaults of :func:`specs`
    updated with ``values``, ``vessel`` and ``design_speed`` those of the design.

    Raises
    ------
    ConfigError
        A value out of its range (naming the parameter).
    """
    all_specs = specs(design)
    v = defaults(all_specs)
    v['vessel'] = design.vessel_name
    v.update(values)
    v['design_speed'] = design.design_speed
    reason = check_values(all_specs, v)
    if reason:
        raise ConfigError('<parameters>', *reason.split(': ', 1))
    return v


# --------------------------------------------------------------------------- loop
class AutopilotLoop(Loop):
    """Heading (13.210 reference, a law of ``HEADING_LAWS``), speed (:class:`SpeedPI`) and
    depth ((13.613)-(13.621)) autopilot of a rudder-steered craft, with its watchdog.

    Parameters
    ----------
    craft_or_vessel : str, Craft or AutopilotDesign
        The craft file name, the craft, or its design (which the node has built for the
        parameter defaults already: the identification of the control model is not
        repeated).
    values : dict
        Parameter values by name (:func:`specs`); missing ones take their defaults.
    log : callable, optional
        ``log(level, text)`` with level ``debug``, ``info``, ``warning`` or ``error``
        (the node's logger); also settable as the attribute ``log``.

    Raises
    ------
    ConfigError
        A craft that is not one (``vessel``), a failing depth design (``depth.poles``), a
        failing heading law or reference model (``law``), or a value out of its range.
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('imu_stamp',)
    CLOCK_ATTRS = ('imu_received', 'odom_received')

    def __init__(self, craft_or_vessel: Any, values: dict,
                 log: Callable[[str, str], None] | None = None):
        super().__init__()
        self.log: Callable[[str, str], None] = log or _quiet
        values = dict(values)
        design = self.design = _autopilot_design(craft_or_vessel, values)
        v = self.values = _autopilot_values(design, values)
        craft = self.craft = design.craft
        self.vessel_name = design.vessel_name
        self.design_speed = design.design_speed
        self.i_rud, self.i_shaft = design.i_rud, design.i_shaft
        self.i_thrust, self.i_plane = design.i_thrust, design.i_plane
        self.rudder_name = design.rudder_name
        self._design_laws(v)
        n_trim = 0.0
        if self.i_shaft is not None and hasattr(craft, 'trim_shaft_speed'):
            n_trim = float(craft.trim_shaft_speed(self.design_speed))
        self.n_trim = n_trim
        self.speed = self._speed_ctrl()
        self._initial_state()
        model = '' if self.model is None else (
            f'K = {self.model.K:.4g} 1/s, T = {self.model.T:.4g} s, '
            f'n3 = {self.model.n3:.4g} s^2; ')
        self.log('info', f'{self.vessel_name}: {model}law {self.law.name} '
                 f'{describe_text(self.law.describe())}')

    def _design_laws(self, v: dict) -> None:
        """The depth law of a craft with stern planes ((13.613)-(13.621)), the heading law
        and the reference model (13.210), from the checked parameter values ``v``.

        Raises
        ------
        ConfigError
            A failing depth design (``depth.poles``), heading law or reference model
            (``law``).
        """
        # depth mode (13.613)-(13.621): a craft with stern planes and a pitch-depth model
        self.depth_ctrl = None
        if self.i_plane is not None:
            try:
                self.depth_ctrl = DEPTH_LAWS[DEPTH_LAW].from_params(self.design, v)
            except ValueError as exc:
                raise ConfigError('<parameters>', 'depth.poles',
                                  f'depth design failed: {exc}') from exc
            self.plane_rate = self.craft.actuators[self.i_plane].rate_max
        try:
            self.law = self._build({k: v[k] for k in LAW_KEYS})
            self.model = getattr(self.law, 'model', None)
            self.ref = AutopilotReference.from_params({k: v[k] for k in REF_KEYS})
        except ValueError as exc:
            raise ConfigError('<parameters>', 'law', str(exc)) from exc

    def _initial_state(self) -> None:
        """The state before any input: no setpoint, no measurement, the rudder and planes
        amidships, the shaft at the trim speed (the thrust at the trim thrust) of the design
        speed, enabled as the ``enabled`` parameter says."""
        self.enabled = bool(self.values['enabled'])
        self.heading_sp: float | None = None
        self.speed_sp: float | None = None
        self.psi = None
        self.r = None
        self.imu_stamp = None
        self.imu_received = None
        self.u = None
        self.v = 0.0
        self.z = None              # depth (m, down) and heave speed of the last odometry
        self.w = 0.0
        self.depth_sp: float | None = None
        self.plane = 0.0
        self.odom_received = None
        self.started = False
        self.stale = False
        self.delta = 0.0
        self.n_cmd = self.n_trim
        self.thrust = 0.0
        if self.i_thrust is not None and hasattr(self.craft, 'trim_thrust'):
            self.thrust = float(self.craft.trim_thrust(self.design_speed))
        self.psi_d = None
        self.last_error = ''
        self._candidate = None
        self._setpoint_log = {t: SetpointLog()
                              for t in (AUTOPILOT_HEADING, AUTOPILOT_SPEED, AUTOPILOT_DEPTH)}

    # ------------------------------------------------------------------ design
    def _build(self, v: dict, name: str | None = None):
        """A heading law from parameter values (ValueError with the reason if the design
        fails)."""
        return HEADING_LAWS[name or v['law']].from_params(self.design, v)

    def _merged(self, keys, values: dict) -> dict:
        out = {k: self.values[k] for k in keys}
        out.update({k: values[k] for k in keys if k in values})
        return out

    def _speed_ctrl(self) -> SpeedPI | None:
        if self.i_shaft is None:
            return None
        spec = self.craft.actuators[self.i_shaft]
        return SpeedPI(self.n_trim / self.design_speed, self.values['speed.kp'],
                       self.values['speed.ki'], spec.min, spec.max, spec.rate_max)

    def validate(self, values: dict) -> str | None:
        """Reason to refuse the parameters being set ``values`` (merged with the current
        ones), or None. The selected law is built and kept for :meth:`apply`; another law
        whose gains change is built too, so that a later switch to it cannot fail."""
        reason = None
        if any(k in values for k in LAW_KEYS):
            v = self._merged(LAW_KEYS, values)
            others = [n for n, cls in HEADING_LAWS.items()
                      if n != v['law'] and any(s.name in values for s in cls.GAINS)]
            law, reason = try_designs([v['law']] + others, lambda name: self._build(v, name),
                                      self.law.name)
            if law is not None:
                self._candidate = law
        if reason is None and any(k in values for k in REF_KEYS):
            reason = refused('reference model', lambda: AutopilotReference.from_params(
                self._merged(REF_KEYS, values)))
        return reason

    def apply(self, values: dict) -> None:
        """Take accepted parameters: a law change swaps in the validated law (bumpless from
        the running rudder command), the reference model and speed PI are re-configured
        (states kept); every other value is read at its next use."""
        self.values.update(values)
        if any(k in values for k in LAW_KEYS):
            new = self._candidate or self._build({k: self.values[k] for k in LAW_KEYS})
            self._candidate = None
            old = self.law
            new.continue_from(old)
            self.law = new
            self.model = getattr(new, 'model', None)
            self.log('info', f'heading law {old.name} -> {new.name} (bumpless from '
                     f'{math.degrees(old.delta):.2f} deg) {describe_text(new.describe())}')
        if any(k in values for k in REF_KEYS):
            self.ref.configure(**AutopilotReference.params_kwargs(
                {k: self.values[k] for k in REF_KEYS}))
        if any(k in values for k in SPEED_KEYS) and self.speed is not None:
            self.speed.kp = float(self.values['speed.kp'])
            self.speed.ki = float(self.values['speed.ki'])

    # ------------------------------------------------------------------ setpoints
    def on_heading(self, psi_d: float, now: float | None = None,
                   wall: float | None = None) -> None:
        """Heading setpoint (rad), wrapped; the reference model smooths the step. ``now``
        (node clock) and ``wall`` (a monotonic clock, s) only choose the log level
        (:class:`SetpointLog`). Refused (counted): NaN/Inf."""
        v = psi_d
        if not math.isfinite(v):
            raise self.refuse(AUTOPILOT_HEADING, f'non-finite heading {v}; previous '
                              'setpoint kept')
        self.heading_sp = ssa(v)
        if self.started:
            self.ref.set_setpoint(self.heading_sp)
        self._note(AUTOPILOT_HEADING, self.heading_sp, now, wall,
                   f'heading setpoint {math.degrees(self.heading_sp):.1f} deg')

    def on_speed(self, u_d: float, now: float | None = None,
                 wall: float | None = None) -> None:
        """Surge speed setpoint (m/s) in [0, ``max_speed``]; else refused (counted).
        ``now``, ``wall``: as :meth:`on_heading`."""
        v = u_d
        self.speed_sp = self._in_range(AUTOPILOT_SPEED, v, 'max_speed', 'speed', '.2f', 'm/s')
        self._note(AUTOPILOT_SPEED, self.speed_sp, now, wall, f'speed setpoint {v:.2f} m/s')

    def on_depth(self, z_d: float, now: float | None = None,
                 wall: float | None = None) -> None:
        """Depth setpoint (m, positive down) in [0, ``max_depth``] for a craft with stern
        planes; else refused (counted). ``now``, ``wall``: as :meth:`on_heading`."""
        if self.depth_ctrl is None:
            raise self.refuse(AUTOPILOT_DEPTH, f'no depth mode for {self.vessel_name} '
                              '(no stern planes)')
        v = z_d
        self.depth_sp = self._in_range(AUTOPILOT_DEPTH, v, 'max_depth', 'depth', '.1f', 'm')
        self._note(AUTOPILOT_DEPTH, self.depth_sp, now, wall, f'depth setpoint {v:.2f} m')

    def _in_range(self, topic: str, v: float, limit: str, what: str, fmt: str,
                  unit: str) -> float:
        """``float(v)`` for a finite v in [0, values[limit]]; else refused on ``topic`` (the
        bound printed with ``fmt``), the previous setpoint kept."""
        vmax = float(self.values[limit])
        if not math.isfinite(v) or v < 0.0 or v > vmax:
            raise self.refuse(topic, f'{what} {v} outside [0, {vmax:{fmt}}] {unit}; '
                              'previous setpoint kept')
        return float(v)

    def _note(self, topic: str, value: float, now: float | None, wall: float | None,
              text: str) -> None:
        """Log a setpoint at the level :class:`SetpointLog` gives (INFO: a new value a user
        set; DEBUG: a repeat, or one setpoint of a guidance stream)."""
        self.log(self._setpoint_log[topic].level(value, now, wall), text)

    # ------------------------------------------------------------------ inputs
    def on_state(self, t: float, nu: np.ndarray, z: float, w: float,
                 now: float) -> ActuatorCommand | None:
        """Speed (u, v of nu = [u, v, r]), depth ``z`` (m, down) and heave ``w`` (m/s) of the
        state estimate (or ground truth) stamped ``t``; fresh for ``state_timeout`` from
        ``now`` (node clock). Equal stamps pass; older ones are refused (counted). No
        command: the next IMU step uses them."""
        self.admit_stamp(STATE_ODOM, t, allow_equal=True)
        self.u, self.v = float(nu[0]), float(nu[1])
        self.z = float(z)
        self.w = float(w)
        self.odom_received = now
        return None

    def on_imu(self, t: float, att: np.ndarray, rates: np.ndarray,
               now: float) -> ActuatorCommand | None:
        """One control step per accepted IMU sample: attitude ``att`` = (phi, theta, psi)
        (rad, NED) and body rates (p, q, r) (rad/s, FRD) stamped ``t`` (s); ``now`` is the
        node clock. Returns the command stamped ``t`` (None while disabled).

        Raises
        ------
        Refused
            An out-of-order stamp, or a law step that fails (``control law: ...``).
        """
        self.admit_stamp(IMU, t)
        _, theta, psi = att
        timeout = float(self.values['state_timeout'])
        dt = FIRST_DT if self.imu_stamp is None else min(t - self.imu_stamp, timeout)
        self.psi, self.r, self.imu_stamp = float(psi), float(rates[2]), t
        self.imu_received = now
        if self.stale:
            self.stale = False
            self.log('info', 'fresh IMU again: control resumed')
            self.law.bumpless(self.delta)
        if not self.started:
            self._start()
        if not self.enabled:
            return None
        psi_d, r_d, r_d_dot = self.ref.update(dt)
        speed_fresh = self._speed_fresh(now)
        try:
            if self.law.drives_thrust:
                delta, n = self._los_backstepping(psi_d, r_d, r_d_dot, dt, speed_fresh)
            else:
                delta = self.law.update(self.psi, self.r, psi_d, r_d, r_d_dot, dt,
                                        v=self.v if speed_fresh else 0.0)
                n = self._shaft(dt, speed_fresh)
            plane = self._plane(theta, float(rates[1]), dt, speed_fresh)
        except ValueError as exc:
            self.last_error = str(exc)
            raise self.refuse(IMU, f'control law: {exc}') from None
        self.delta, self.n_cmd, self.psi_d, self.plane = delta, n, psi_d, plane
        return self.command(t)

    def _los_backstepping(self, psi_d, r_d, r_d_dot, dt, fresh):
        """Theorem 13.2: thrust and rudder from (u, v, r); u_d = the speed setpoint."""
        if self.speed_sp is None:
            self.speed_sp = self.u if self.u is not None else 0.0
        # without a fresh state estimate: u = u_d and v = alpha_2 (z_21 = z_22 = 0)
        u = self.u if fresh else self.speed_sp
        v = self.v if fresh else (self.law.alpha2 or 0.0)
        out = self.law.update([u, v, self.r], self.psi, psi_d, r_d, r_d_dot, self.speed_sp,
                              0.0, dt)
        self.thrust = out.thrust
        return out.rudder, self.n_cmd

    def _speed_fresh(self, now: float) -> bool:
        return (self.odom_received is not None and
                now - self.odom_received <= float(self.values['state_timeout']))

    def _shaft(self, dt: float, fresh: bool) -> float:
        if self.speed is None:
            return 0.0
        if self.speed_sp is None:
            self.speed_sp = self.u if self.u is not None else self.design_speed
        if not self.values['speed_control']:
            return self.n_trim
        if not fresh:
            # no speed measurement: feedforward only (the integrator is kept)
            return float(np.clip(self.speed.n_per_speed * self.speed_sp,
                                 self.speed.n_min, self.speed.n_max))
        return self.speed.update(self.u, self.speed_sp, dt)

    def _plane(self, theta: float, q: float, dt: float, fresh: bool) -> float:
        """Stern-plane command of the depth sliding mode (0 without fresh odometry),
        rate-limited to the servo."""
        if self.depth_ctrl is None:
            return 0.0
        if not fresh or self.z is None:
            target = 0.0
        else:
            if self.depth_sp is None:
                self.depth_sp = max(self.z, 0.0)
            u = self.u if self.u is not None else self.design_speed
            target = self.depth_ctrl.update(self.z, theta, q, self.w, u, self.depth_sp, dt)
        step = self.plane_rate * dt
        return float(np.clip(target, self.plane - step, self.plane + step))

    def _start(self) -> None:
        """Start the reference at the current heading; hold it unless a setpoint is known."""
        self.ref.reset(self.psi, 0.0)
        if self.heading_sp is None:
            self.heading_sp = self.psi
            self.log('info', f'no heading setpoint yet: holding '
                     f'{math.degrees(self.psi):.1f} deg')
        self.ref.set_setpoint(self.heading_sp)
        if self.speed is not None:
            self.speed.reset(self.n_trim)
        if self.depth_ctrl is not None:
            self.depth_ctrl.reset()
        self.started = True

    def command(self, t: float) -> ActuatorCommand:
        """The current rudder, plane, shaft (and thrust) commands stamped ``t``."""
        names, pos, vel = [self.rudder_name], [float(self.delta)], [0.0]
        acts = self.craft.actuators
        if self.i_plane is not None:
            names.append(acts[self.i_plane].name)
            pos.append(float(self.plane))
            vel.append(0.0)
        if self.i_shaft is not None:
            names.append(acts[self.i_shaft].name)
            pos.append(0.0)
            vel.append(float(self.n_cmd))
        effort: list[float] = []
        if self.i_thrust is not None:
            effort = [0.0] * len(names) + [float(self.thrust)]
            names.append(acts[self.i_thrust].name)
            pos.append(0.0)
            vel.append(0.0)
        return ActuatorCommand(t, names, pos, vel, effort)

    # ------------------------------------------------------------------ watchdog, services
    def on_watchdog(self, now: float) -> ActuatorCommand | None:
        """Watchdog tick at node-clock ``now``: with the IMU older than ``state_timeout``
        the rudder and planes go amidships (shaft held), returned stamped ``now`` on every
        tick while stale."""
        if not self.enabled or not self.went_stale(
                self.imu_received, now, float(self.values['state_timeout']),
                lambda age: f'imu/data stale ({age:.2f} s): rudder amidships', self.log):
            return None
        self.delta = self.plane = 0.0
        self.law.reset(0.0)
        return self.command(now)

    def enable(self, on: bool, now: float) -> tuple[str, ActuatorCommand | None]:
        """``autopilot/enable``: (response message, command to publish or None). Disabling
        commands the rudder amidships once (stamped ``now``); enabling restarts the
        reference from the current heading, the law bumpless from the last command."""
        if on and not self.enabled:
            self.enabled = True
            self.law.bumpless(self.delta)
            if self.psi is not None:
                self._start()
            return 'autopilot enabled', None
        if not on and self.enabled:
            self.enabled = False
            self.delta = self.plane = 0.0
            self.law.reset(0.0)
            return 'autopilot disabled: rudder amidships sent once', self.command(now)
        return f'autopilot already {"enabled" if self.enabled else "disabled"}', None

    def reset(self) -> str:
        """``~/reset``: clear integral states, restart the reference from the current
        heading; the response message."""
        self.law.bumpless(self.delta)
        if self.psi is not None:
            self._start()
        return 'integral states cleared, reference restarted'

    # ------------------------------------------------------------------ status
    def status(self, now: float) -> Status:
        """OK running or disabled, WARN waiting for IMU / no fresh speed (shaft by
        feedforward), ERROR stale IMU (rudder amidships)."""
        values = {'law': self.law.name, 'enabled': self.enabled,
                  'rudder_deg': f'{math.degrees(self.delta):.2f}',
                  'shaft_rad_s': f'{self.n_cmd:.3f}', 'saturated': self.law.saturated}
        if self.i_thrust is not None:
            values['thrust_N'] = f'{self.thrust:.3f}'
        if self.heading_sp is not None:
            values['heading_setpoint_deg'] = f'{math.degrees(self.heading_sp):.1f}'
        if self.speed_sp is not None:
            values['speed_setpoint'] = f'{self.speed_sp:.2f}'
        if self.depth_ctrl is not None:
            values['plane_deg'] = f'{math.degrees(self.plane):.2f}'
            if self.depth_sp is not None:
                values['depth_setpoint'] = f'{self.depth_sp:.2f}'
            if self.z is not None:
                values['depth'] = f'{self.z:.2f}'
        if self.last_error:
            values['last_error'] = self.last_error
        status = input_status(values, IMU, self.imu_received, now, self.enabled,
                              self.stale, float(self.values['state_timeout']), 'imu_age',
                              'rudder amidships')
        if status is not None:
            return status
        if self.psi_d is not None:
            values['heading_error_deg'] = f'{math.degrees(ssa(self.psi - self.psi_d)):.2f}'
        if self.speed is not None and not self._speed_fresh(now):
            return Status(WARN, f'running ({self.law.name}); no fresh state/odom: shaft speed '
                          'by feedforward', values)
        return Status(OK, f'running ({self.law.name})', values)
