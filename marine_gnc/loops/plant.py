"""The plant loop: the simulator's decisions over the vessel or the craft plant.

Pure numpy (no rclpy). One interface for both plant kinds (:class:`PlantLoop`):
:class:`VesselPlantLoop` runs :class:`~marine_gnc.sim.vessel.Plant` (a DP vessel: thrusters,
current, wind, waves) and :class:`CraftPlantLoop` runs
:class:`~marine_gnc.sim.craft.CraftPlant` (a rudder/propeller craft: servos, current,
constant and wave roll loads). The loop admits actuator commands (JointState fields as plain
lists) and ideal forces, runs the ``command_timeout`` watchdog (thrust to zero; craft:
rudders, planes and fins amidships, shaft speed held), steps the plant ``steps_per_period``
inner steps per control period and samples the period's measurements, and says whether the
command of a period is still due (lockstep). Sensor and environment settings come from the
simulator's parameter values; a change of only the means of the environment keeps the random
processes' states.

The wall-clock pacing, the threads, ``/clock`` and the messages are the ``simulator`` node's.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Iterable, Sequence

import numpy as np

from marine_gnc.core.config import ConfigError, load_yaml, resolve
from marine_gnc.environment.wave_loads import SPECTRA, roll_restoring, WaveRollMoment
from marine_gnc.core.frames import finite as _finite
from marine_gnc.loops.base import OK, WARN, Loop, Status
from marine_gnc.loops.craft_defaults import node_section, with_defaults
# the datum parameters (degrees, the deprecated radians) and their rules, for the shells
from marine_gnc.loops.datum import (  # noqa: F401
    DATUM_DEG, DATUM_SPECS, datum_followers, datum_radians, resolve_datum)
from marine_gnc.models.craft import Craft, load_craft
from marine_gnc.models.vessel import load_vessel, VesselModel
#: input topics (refusals are counted under them)
from marine_gnc.core.names import ACTUATOR_COMMAND, TAU_IDEAL
from marine_gnc.core.params import ParamSpec, check_values, defaults, ordered_windows
from marine_gnc.sim.craft import ConstantLoad, CraftMeasurements, CraftPlant
from marine_gnc.sim.vessel import EnvironmentSettings, Measurements, Plant

_ENV_DEFAULTS = EnvironmentSettings()
#: environment parameters of a DP vessel: (description, lo, hi)
ENV_DOC = {
    'current_speed': ('mean current speed (m/s)', 0.0, 5.0),
    'current_direction_from': ('current comes from (rad, NED; 0.785 = 45 deg)', -7.0, 7.0),
    'current_speed_std': ('slow variation of current speed, std (m/s)', 0.0, 2.0),
    'current_direction_std': ('slow variation of current direction, std (rad)', 0.0, 3.2),
    'current_time_constant': ('correlation time of current variations (s)', 1.0, 1e6),
    'wind_speed': ('mean wind speed (m/s)', 0.0, 60.0),
    'wind_direction_from': ('wind comes from (rad, NED)', -7.0, 7.0),
    'wind_mean_std': ('slow variation of the mean wind speed, std (m/s)', 0.0, 20.0),
    'wind_direction_std': ('slow variation of the wind direction, std (rad)', 0.0, 3.2),
    'wind_time_constant': ('correlation time of the slow wind variation (s)', 1.0, 1e6),
    'wind_gust_std': ('gust standard deviation (m/s)', 0.0, 20.0),
    'wind_gust_time_constant': ('gust correlation time (s)', 0.1, 1e4),
    'wave_hs': ('significant wave height Hs (m)', 0.0, 20.0),
    'wave_tp': ('wave peak period Tp (s)', 2.0, 30.0),
    'wave_damping': ('relative damping of the WF response model', 0.01, 1.0),
    'wave_direction_from': ('waves come from (rad, NED)', -7.0, 7.0),
    'wave_drift_coefficient': ('mean wave drift force per Hs^2 (N/m^2)', 0.0, 1e6),
    'wave_drift_group_time': ('correlation time of the slowly varying wave drift (s; 0: '
                              'mean drift only)', 0.0, 1e4),
}
#: environment parameters a craft uses (current only; wind and waves act on DP vessels)
CRAFT_ENV = ('current_speed', 'current_direction_from', 'current_speed_std',
             'current_direction_std', 'current_time_constant')
#: vessel environment changes that only move means (the random states are kept)
_SLOW_ENV = {'current_speed', 'current_direction_from', 'wind_speed', 'wind_direction_from',
             'wave_hs', 'wave_tp', 'wave_direction_from', 'wave_drift_coefficient'}
_SLOW_CRAFT_ENV = {'current_speed', 'current_direction_from'}
#: the lockstep tolerance on the command stamp (s)
STAMP_TOL = 1e-6

#: the ``vessel`` parameter (declared first: the others depend on it)
VESSEL_SPEC = ParamSpec('vessel', 'supply_vessel', 'vessel file in config/vessels/',
                        read_only=True)
#: the parameter the node declares the datum (:data:`DATUM_SPECS`) before
DATUM_BEFORE = 'gnss_rate'


def is_craft_vessel(name: str) -> bool:
    """True when the vessel YAML selects a Craft class (``model: "<module>:<Class>"``).

    (A DP vessel YAML such as supply_vessel.yaml has a ``model`` *mapping*.)
    """
    data = load_yaml(resolve('vessels', name))
    return isinstance(data.get('model'), str)


def _time_specs() -> list[ParamSpec]:
    """Step, period and pacing parameters (both plant kinds)."""
    return [
        ParamSpec('step_size', 0.05, 'integration step (s, RK4)', 's', lo=0.001, hi=1.0,
                  read_only=True),
        ParamSpec('control_period', 0.1, 'period of IMU, ground truth and lockstep (s)', 's',
                  lo=0.01, hi=10.0, read_only=True),
        ParamSpec('real_time_factor', 1.0, 'simulated seconds per wall second', lo=0.01,
                  hi=10000.0),
        ParamSpec('publish_clock', True, 'publish /clock (other nodes then use use_sim_time)'),
        ParamSpec('lockstep', False, 'wait each control period for the command of that '
                  'period'),
        ParamSpec('paused', False, 'hold simulated time (nothing steps or is published but '
                  '/clock)'),
        ParamSpec('lockstep_timeout', 1.0, 'opt-in: wall seconds to wait in lockstep before a '
                  'counted miss, only when given (-p, params file, live); otherwise the '
                  'simulator waits while the loop is alive (doc/lockstep.md)', 's',
                  lo=0.001, hi=60.0),
    ]


def _sensor_specs() -> list[ParamSpec]:
    return [
        ParamSpec('gnss_rate', 2.0, 'GNSS fixes per second (Hz)', 'Hz', lo=0.01, hi=100.0),
        ParamSpec('gnss_noise_std', 0.3, 'GNSS horizontal noise per axis (m)', 'm', lo=0.0,
                  hi=100.0),
        ParamSpec('gnss_enabled', True, 'false: no fixes (a dropout)'),
        ParamSpec('gnss_dropout_windows', [0.0, 0.0],
                  'dropout intervals [start1, end1, start2, end2, ...] in simulated seconds',
                  's', validator=ordered_windows),
        ParamSpec('heading_noise_std', math.radians(0.1), 'gyrocompass noise (rad)', 'rad',
                  lo=0.0, hi=1.0),
        ParamSpec('rate_noise_std', 0.0005, 'rate gyro noise (rad/s)', 'rad/s', lo=0.0,
                  hi=1.0),
    ]


def vessel_specs() -> list[ParamSpec]:
    """The simulator's parameters after ``vessel`` for a DP vessel (declaration order)."""
    specs = _time_specs() + [
        ParamSpec('seed', 1, 'seed of environment and sensor noise', lo=0, hi=2**31 - 1,
                  read_only=True),
        ParamSpec('command_timeout', 2.0, 'no actuator command for this long (sim s): thrust '
                  'to zero', 's', lo=0.01, hi=1e6),
        ParamSpec('initial_state', [0.0] * 6, 'initial [N, E, psi, u, v, r] (m, rad, m/s, '
                  'rad/s)', validator=lambda v: None if len(v) == 6 else 'needs 6 values'),
    ] + _sensor_specs() + [
        ParamSpec('failed_actuators', [''], 'names of actuators that have failed (thrust '
                  'zero)'),
    ]
    for name, (doc, lo, hi) in ENV_DOC.items():
        specs.append(ParamSpec(name, float(getattr(_ENV_DEFAULTS, name)), doc, lo=lo, hi=hi))
    specs.append(ParamSpec(
        'wave_response', list(_ENV_DEFAULTS.wave_response),
        'WF motion std per metre Hs: [m/m North, m/m East, rad/m yaw]',
        validator=lambda v: None if len(v) == 3 and min(v) >= 0 else '3 values >= 0'))
    return specs


def craft_specs(craft: Craft, vessel_name: str | None = None) -> list[ParamSpec]:
    """The simulator's parameters after ``vessel`` for a craft (declaration order), with the
    ``defaults.simulator`` section of the vessel YAML ``vessel_name`` when given
    (:mod:`marine_gnc.loops.craft_defaults`, as the guidance and the autopilot take theirs)."""
    if vessel_name is not None:
        path, values = node_section(vessel_name, 'simulator')
        return with_defaults(craft_specs(craft), values, path, 'defaults.simulator')
    service = float(getattr(craft, 'service_speed', 1.0))
    specs = _time_specs() + [
        ParamSpec('seed', 1, 'seed of current variation and sensor noise', lo=0,
                  hi=2**31 - 1, read_only=True),
        ParamSpec('command_timeout', 2.0, 'no actuator command for this long (sim s): rudder '
                  'to zero', 's', lo=0.01, hi=1e6),
        ParamSpec('initial_speed', service, 'initial surge speed (m/s); the shaft starts at '
                  'the trim speed for it', 'm/s', lo=0.0, hi=30.0),
        ParamSpec('initial_heading', 0.0, 'initial heading psi (rad, from North, clockwise)',
                  'rad', lo=-7.0, hi=7.0),
        ParamSpec('initial_position', [0.0, 0.0], 'initial [North, East] in map_ned (m)', 'm',
                  validator=lambda v: None if len(v) == 2 else 'needs 2 values'),
        ParamSpec('external_load', [0.0] * 6, 'constant body load [X, Y, Z, K, M, N] (N, N '
                  'm), e.g. a mean wind moment in yaw',
                  validator=lambda v: None if len(v) == 6 else 'needs 6 values'),
    ] + _sensor_specs() + [
        ParamSpec('roll_pitch_noise_std', math.radians(0.05), 'roll/pitch (VRU) noise (rad)',
                  'rad', lo=0.0, hi=1.0),
    ]
    # a craft runs in calm water unless a current is asked for
    for name in CRAFT_ENV:
        doc, lo, hi = ENV_DOC[name]
        specs.append(ParamSpec(name, 0.0 if name in ('current_speed', 'current_speed_std',
                                                     'current_direction_std') else
                               float(getattr(_ENV_DEFAULTS, name)), doc, lo=lo, hi=hi))
    specs += [
        ParamSpec('wave_hs', 0.0, 'significant wave height Hs (m) of the wave roll moment on '
                  'the craft (0: none)', 'm', lo=0.0, hi=20.0, read_only=True),
        ParamSpec('wave_tp', 8.0, 'wave peak period Tp (s)', 's', lo=2.0, hi=30.0,
                  read_only=True),
        ParamSpec('wave_direction_from', float(_ENV_DEFAULTS.wave_direction_from),
                  'waves come from (rad, NED)', 'rad', lo=-7.0, hi=7.0, read_only=True),
        ParamSpec('wave_spectrum', 'jonswap', 'wave spectrum of the roll moment',
                  choices=tuple(sorted(SPECTRA)), read_only=True),
    ]
    return specs


def plant_specs(vessel_name: str, model: VesselModel | Craft | None = None) -> list[ParamSpec]:
    """The simulator's parameters after ``vessel`` for the vessel or craft ``vessel_name``
    (``model``: the loaded vessel/craft, to save loading it again)."""
    if is_craft_vessel(vessel_name):
        return craft_specs(model if model is not None else load_craft(vessel_name),
                           vessel_name)
    return vessel_specs()


@dataclass
class PeriodOutput:
    """What the simulator publishes at the end of one control period.

    Attributes
    ----------
    t : float
        Simulated time (s), the stamp of every message of the period.
    meas : Measurements or CraftMeasurements
        The sensor samples: ``gnss`` (antenna [N, E] or None), ``heading``, ``rates``,
        ``accel`` (and the vessel's ``wind_apparent``, ``eta_w``; the craft's ``roll_pitch``).
    eta, nu : numpy.ndarray
        Ground truth: vessel [N, E, psi], [u, v, r] (LF motion); craft 6-DOF.
    roll_pitch : tuple of float
        Measured roll and pitch for the IMU quaternion (rad; vessel: zero).
    gnss_altitude : float
        Altitude of the fix (m): minus the antenna's down offset.
    gnss_var, attitude_var, heading_var, rate_var : float
        Variances of the fix (per horizontal axis), roll/pitch, heading and rates.
    eta_w : numpy.ndarray or None
        Vessel: WF motion [N, E, psi] (``ground_truth/wave_motion``).
    wind : numpy.ndarray or None
        Vessel: apparent wind (x, y) in BODY (``wind/apparent``).
    actuators : list of (name, field) or None
        Craft: the actuators and their JointState fields (``actuators/state``).
    u_actual : numpy.ndarray or None
        Craft: the actual actuator values after the servos.
    """

    t: float
    meas: Measurements | CraftMeasurements
    eta: np.ndarray
    nu: np.ndarray
    roll_pitch: tuple[float, float]
    gnss_altitude: float
    gnss_var: float
    attitude_var: float
    heading_var: float
    rate_var: float
    eta_w: np.ndarray | None = None
    wind: np.ndarray | None = None
    actuators: list[tuple[str, str]] | None = None
    u_actual: np.ndarray | None = None


@dataclass
class Step:
    """One inner step: the period's output at a period boundary, and the watchdog's log
    line when it fired before this step (``''`` otherwise)."""

    period: PeriodOutput | None
    warning: str = ''


class PlantLoop(Loop):
    """The simulator's decisions over one plant (base of the vessel and craft loops).

    Subclasses set ``plant`` and implement :meth:`command`, :meth:`timeout`,
    :meth:`_period`, :meth:`apply`, :meth:`reset`.

    Parameters
    ----------
    vessel_name : str
        Vessel or craft YAML in ``config/vessels/``.
    values : dict
        The simulator's parameter values by name (missing ones: the defaults of ``specs``).
    specs : list of ParamSpec
        The parameters (after ``vessel``).
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('cmd_stamp',)

    #: the watchdog's log line (and WARN message)
    TIMEOUT_TEXT = ''
    craft_mode = False
    plant: Plant | CraftPlant

    def __init__(self, vessel_name: str, values: dict, specs: list[ParamSpec]):
        super().__init__()
        self.vessel_name = vessel_name
        self.specs = specs
        v = defaults(self.specs)
        v.update(values)
        reason = check_values(self.specs, v)
        if reason:
            raise ConfigError('<parameters>', reason.split(':', 1)[0],
                              reason.split(': ', 1)[-1])
        self.values = v
        self.dt = v['step_size']
        self.period = v['control_period']
        self.steps_per_period = max(1, int(round(self.period / self.dt)))
        self.k = 0
        self.cmd_stamp = -math.inf
        self.cmd_time = 0.0
        self.cmd_timed_out = False
        self.lockstep_misses = 0
        self.mode = 'actuators'
        self.achieved_rtf = 0.0

    # ------------------------------------------------------------------ time and lockstep
    @property
    def t(self) -> float:
        """Simulated time (s)."""
        return self.plant.t

    def command_due(self, t: float) -> bool:
        """Lockstep: True while the command for the period ending at ``t`` has not come
        (no command stamped ``t`` or later, within :data:`STAMP_TOL`)."""
        return not self.cmd_stamp >= t - STAMP_TOL

    def missed(self) -> None:
        """Count a lockstep wait that timed out (the period went on without its command)."""
        self.lockstep_misses += 1

    def _actuator(self, topic: str, index: Callable[[str], int], name: str) -> int:
        """``index(name)``: the actuator's index, else refused on ``topic`` (counted)."""
        try:
            return index(name)
        except KeyError:
            raise self.refuse(topic, f'unknown actuator "{name}"') from None

    def _fresh_command(self, t: float) -> None:
        self.cmd_stamp = t
        self.cmd_time = self.plant.t
        self.cmd_timed_out = False

    def watchdog(self) -> str:
        """``command_timeout``: no command for that long (sim s) acts once (:meth:`timeout`);
        returns the log line when it fires, else ''."""
        if (not self.cmd_timed_out
                and self.plant.t - self.cmd_time > self.values['command_timeout']):
            self.cmd_timed_out = True
            return self.timeout()
        return ''

    def step(self) -> Step:
        """The watchdog, one plant step dt, and at a period boundary the period's output."""
        warning = self.watchdog()
        self.plant.step()
        self.k += 1
        return Step(self._period() if self.k % self.steps_per_period == 0 else None, warning)

    def step_period(self) -> PeriodOutput:
        """Step to the end of the current control period; its output."""
        while True:
            out = self.step().period
            if out is not None:
                return out

    def _apply_sensors(self) -> None:
        """GNSS rate, noise, enable and dropout windows, gyro and rate-gyro noise (both
        plant kinds have these sensors) from the parameter values."""
        v = self.values
        g = self.plant.gnss
        g.rate = v['gnss_rate']
        g.noise_std = v['gnss_noise_std']
        g.enabled = v['gnss_enabled']
        w = list(v['gnss_dropout_windows'])
        g.dropout_windows = [(w[i], w[i + 1]) for i in range(0, len(w), 2) if w[i + 1] > w[i]]
        self.plant.gyro.noise_std = v['heading_noise_std']
        self.plant.rate_gyro.noise_std = v['rate_noise_std']

    # ------------------------------------------------------------------ hooks
    def command(self, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float], t: float) -> None:
        """An ``actuators/command`` (JointState fields, stamp ``t``); Refused when bad."""
        raise NotImplementedError

    def tau_ideal(self, tau3: np.ndarray, t: float) -> None:
        """An ideal force [X, Y, N] stamped ``t`` (vessel only)."""
        raise self.refuse(TAU_IDEAL, 'a craft takes no ideal force')

    def timeout(self) -> str:
        """The watchdog's action (the safe command); its log line."""
        raise NotImplementedError

    def _period(self) -> PeriodOutput:
        raise NotImplementedError

    def validate(self, values: dict, changed: Iterable[str] | None = None) -> str | None:
        """Reason to refuse ``values`` (all parameters, pending changes merged), or None."""
        return check_values(self.specs, values)

    def apply(self, values: dict, changed: Iterable[str]) -> None:
        raise NotImplementedError

    def reset(self) -> str:
        raise NotImplementedError

    # ------------------------------------------------------------------ diagnostics
    def status(self, now: float | None = None) -> Status:
        """What ``/diagnostics`` reports (simulated time; ``now`` is not needed)."""
        age = self.plant.t - self.cmd_time
        values = {'sim_time': f'{self.plant.t:.2f}', 'mode': self.mode,
                  'achieved_real_time_factor': f'{self.achieved_rtf:.2f}',
                  'lockstep_misses': self.lockstep_misses,
                  'command_age': f'{age:.2f}'}
        if self.cmd_timed_out:
            return Status(WARN, self.TIMEOUT_TEXT, values)
        return Status(OK, 'running', values)


class VesselPlantLoop(PlantLoop):
    """The plant loop of a DP vessel (:class:`~marine_gnc.sim.vessel.Plant`).

    Parameters
    ----------
    vessel_name : str
        Vessel YAML in ``config/vessels/``.
    values : dict
        The simulator's parameter values by name (:func:`vessel_specs`; defaults for the
        missing ones).
    vessel : VesselModel, optional
        The loaded vessel (default: loaded from ``vessel_name``).
    """

    TIMEOUT_TEXT = 'no actuator command: thrust set to zero'

    def __init__(self, vessel_name: str, values: dict, vessel: VesselModel | None = None):
        super().__init__(vessel_name, values, vessel_specs())
        self.vessel = load_vessel(vessel_name) if vessel is None else vessel
        self.layout = self.vessel.layout
        v = self.values
        self.plant = Plant(self.vessel, self._env(), self.dt, v['seed'], v['initial_state'])
        self._apply_sensors()
        self._apply_failures()

    # ------------------------------------------------------------------ parameters
    def _env(self) -> EnvironmentSettings:
        kw = {name: self.values[name] for name in ENV_DOC}
        kw['wave_response'] = tuple(self.values['wave_response'])
        return EnvironmentSettings(**kw)

    def _unknown(self, names) -> set:
        return set(n for n in names if n) - set(self.layout.names)

    def _apply_failures(self) -> None:
        failed = set(n for n in self.values['failed_actuators'] if n)
        unknown = failed - set(self.layout.names)
        if unknown:
            raise ConfigError('<parameters>', 'failed_actuators',
                              f'unknown actuators {sorted(unknown)}')
        self.plant.thrusters.failed[:] = [n in failed for n in self.layout.names]

    def validate(self, values: dict, changed: Iterable[str] | None = None) -> str | None:
        """Reason to refuse ``values``: a bad value, an unknown failed actuator."""
        reason = check_values(self.specs, values)
        if reason:
            return reason
        unknown = self._unknown(values.get('failed_actuators', ()))
        if unknown:
            return f'failed_actuators: unknown actuators {sorted(unknown)}'
        return None

    def apply(self, values: dict, changed: Iterable[str]) -> None:
        """Take accepted ``values`` (``changed``: the names set): environment (a change of
        only means keeps the random processes' states), sensors, failures."""
        changed = set(changed)
        self.values = dict(values)
        if any(k in ENV_DOC or k == 'wave_response' for k in changed):
            env = self._env()
            old = self.plant.env
            if changed <= _SLOW_ENV:
                # keep the random processes' states: only the means move
                self.plant.current.speed = env.current_speed
                self.plant.current.direction_from = env.current_direction_from
                self.plant.wind.speed = env.wind_speed
                self.plant.wind.direction_from = env.wind_direction_from
                if (env.wave_hs, env.wave_tp) != (old.wave_hs, old.wave_tp):
                    self.plant.waves.set_sea_state(env.wave_hs, env.wave_tp)
                self.plant.env = env
            else:
                self.plant.configure(env)
        self._apply_sensors()
        if 'failed_actuators' in changed:
            self._apply_failures()

    # ------------------------------------------------------------------ inputs
    def command(self, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float], t: float) -> None:
        """Actuator command: thrust from effort (or shaft speed from velocity), azimuth angle
        from position (empty: angles kept); a partial command keeps the others.

        Raises
        ------
        Refused
            No names, field lengths that do not match, NaN/Inf, an out-of-order stamp, an
            unknown actuator (counted; nothing changes).
        """
        topic = ACTUATOR_COMMAND
        n = len(names)
        if n == 0:
            raise self.refuse(topic, 'no joint names')
        use_effort = len(effort) == n
        if not use_effort and len(velocity) != n:
            raise self.refuse(topic, 'effort (thrust) or velocity (shaft speed) must have one '
                                     'entry per name')
        if position and len(position) != n:
            raise self.refuse(topic, 'position must be empty or have one entry per name')
        values = list(effort if use_effort else velocity) + list(position)
        if not _finite(values):
            raise self.refuse(topic, 'NaN or Inf in the command')
        reason = self.stamps.check(topic, t, allow_equal=True)
        if reason:
            raise self.refuse(topic, reason)
        # lists, not per-element numpy stores (a dozen of them cost more than the rest)
        thrust = self.plant.thrust_cmd.tolist()
        angle = self.plant.angle_cmd.tolist()
        index, lay = self.layout.index, self.layout.thrusters
        for k, name in enumerate(names):
            i = self._actuator(topic, index, name)
            thrust[i] = effort[k] if use_effort else lay[i].thrust_from_speed(velocity[k])
            if position:
                angle[i] = position[k]
        self.stamps.accept(topic, t)
        self.plant.thrust_cmd = np.array(thrust, dtype=float)
        self.plant.angle_cmd = np.array(angle, dtype=float)
        self.plant.tau_ideal = None
        self.mode = 'actuators'
        self._fresh_command(t)

    def tau_ideal(self, tau3: np.ndarray, t: float) -> None:
        """Ideal generalized force [X, Y, N], applied directly (no actuator lag or limits).

        Raises
        ------
        Refused
            A non-finite force, an out-of-order stamp (counted).
        """
        if not _finite(tau3):                   # (the node refuses it when converting)
            raise self.refuse(TAU_IDEAL, 'non-finite force or torque')
        self.admit_stamp(TAU_IDEAL, t, allow_equal=True)
        self.plant.tau_ideal = tau3
        self.mode = 'tau_ideal'
        self._fresh_command(t)

    def timeout(self) -> str:
        """Watchdog: every thrust command (or the ideal force) to zero."""
        self.plant.thrust_cmd[:] = 0.0
        self.plant.tau_ideal = None if self.plant.tau_ideal is None else np.zeros(3)
        return self.TIMEOUT_TEXT

    def reset(self) -> str:
        """Put the vessel back at ``initial_state`` with zero thrust; the service's text."""
        self.plant.x = np.asarray(self.values['initial_state'], dtype=float)
        self.plant.thrusters.thrust[:] = 0.0
        return 'plant reset to initial_state'

    def health(self) -> tuple[float, list[tuple[str, bool]]]:
        """Simulated time and (actuator, failed) of each actuator (``actuators/health``)."""
        return self.plant.t, list(zip(self.layout.names, self.plant.thrusters.failed))

    # ------------------------------------------------------------------ outputs
    def _period(self) -> PeriodOutput:
        p = self.plant
        m = p.measure()
        return PeriodOutput(
            m.t, m, p.eta.copy(), p.nu.copy(), (0.0, 0.0), -float(p.gnss.antenna[2]),
            p.gnss.noise_std ** 2, 1e-4, max(p.gyro.noise_std ** 2, 1e-12),
            max(p.rate_gyro.noise_std ** 2, 1e-12), eta_w=m.eta_w, wind=m.wind_apparent)


class CraftPlantLoop(PlantLoop):
    """The plant loop of a rudder/propeller craft (:class:`~marine_gnc.sim.craft.
    CraftPlant`): commands by actuator name, each in the JointState field of its spec.

    Parameters
    ----------
    vessel_name : str
        Craft YAML in ``config/vessels/`` (``model: <module>:<Class>``).
    values : dict
        The simulator's parameter values by name (:func:`craft_specs`).
    craft : Craft, optional
        The loaded craft (default: loaded from ``vessel_name``).
    """

    TIMEOUT_TEXT = 'no actuator command: rudder amidships'
    craft_mode = True

    def __init__(self, vessel_name: str, values: dict, craft: Craft | None = None):
        self.craft = load_craft(vessel_name) if craft is None else craft
        super().__init__(vessel_name, values, craft_specs(self.craft, vessel_name))
        v = self.values
        seed = v['seed']
        self.load = ConstantLoad(np.array(v['external_load'], dtype=float))
        self.loads = [self.load]
        if v['wave_hs'] > 0.0:
            self.loads.append(self._wave_roll_moment(seed))
        x0, u0 = self._x0()
        self.plant = CraftPlant(self.craft, x0, self.dt, seed, self._env(), self.loads, u0)
        self._apply_sensors()

    # ------------------------------------------------------------------ set-up
    def _env(self) -> EnvironmentSettings:
        return EnvironmentSettings(**{name: self.values[name] for name in CRAFT_ENV})

    def _x0(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial state and actuator values: the trim shaft speed (or thrust) for the
        initial speed."""
        v = self.values
        eta = np.zeros(6)
        eta[:2] = v['initial_position']
        eta[5] = v['initial_heading']
        nu = np.zeros(6)
        nu[0] = v['initial_speed']
        x0 = self.craft.initial_state(eta, nu)
        u0 = np.zeros(len(self.craft.actuators))
        for i, a in enumerate(self.craft.actuators):
            if a.field == 'velocity' and hasattr(self.craft, 'trim_shaft_speed') \
                    and nu[0] > 0.0:
                u0[i] = self.craft.trim_shaft_speed(nu[0])
            elif a.field == 'effort' and hasattr(self.craft, 'trim_thrust') and nu[0] > 0.0:
                u0[i] = self.craft.trim_thrust(nu[0])     # thrust-and-rudder craft (CS2)
        return x0, u0

    def _wave_roll_moment(self, seed: int) -> WaveRollMoment:
        """Wave-induced roll moment from a spectrum (issue 4), as a craft disturbance."""
        P = getattr(self.craft, 'p', None)
        if not isinstance(P, dict) or not all(k in P for k in ('rho', 'nabla', 'GM')):
            raise ConfigError('<parameters>', 'wave_hs',
                              f'craft {self.craft.name} has no hydrostatic data (rho, nabla, '
                              'GM) for a wave roll moment')
        v = self.values
        return WaveRollMoment(Hs=v['wave_hs'], Tp=v['wave_tp'],
                              direction_to=v['wave_direction_from'] + math.pi,
                              restoring=roll_restoring(P['rho'], P['nabla'], P['GM']),
                              spectrum=v['wave_spectrum'], seed=seed,
                              beam=float(P.get('B', 0.0)))

    def _apply_sensors(self) -> None:
        super()._apply_sensors()
        self.plant.vru.noise_std = self.values['roll_pitch_noise_std']

    def apply(self, values: dict, changed: Iterable[str]) -> None:
        """Take accepted ``values``: current (a change of only its mean keeps the random
        process), external load, sensors."""
        changed = set(changed)
        self.values = dict(values)
        if any(k in CRAFT_ENV for k in changed):
            env = self._env()
            if changed <= _SLOW_CRAFT_ENV:
                # keep the slow random process: only the mean moves
                self.plant.current.speed = env.current_speed
                self.plant.current.direction_from = env.current_direction_from
                self.plant.env = env
            else:
                self.plant.configure(env)
        if 'external_load' in changed:
            self.load.tau = np.array(self.values['external_load'], dtype=float)
        self._apply_sensors()

    # ------------------------------------------------------------------ inputs
    def command(self, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float], t: float) -> None:
        """Actuator commands by name, each in the JointState field of its ActuatorSpec; a
        partial command keeps the others.

        Raises
        ------
        Refused
            No names, an unknown actuator, a field without one entry per name, NaN/Inf, an
            out-of-order stamp (counted; nothing changes).
        """
        topic = ACTUATOR_COMMAND
        fields = {'position': position, 'velocity': velocity, 'effort': effort}
        n = len(names)
        if n == 0:
            raise self.refuse(topic, 'no joint names')
        cmd = self.plant.cmd.copy()
        for k, name in enumerate(names):
            i = self._actuator(topic, self.craft.actuator_index, name)
            spec = self.craft.actuators[i]
            values = fields[spec.field]
            if len(values) != n:
                raise self.refuse(topic, f'{spec.field} must have one entry per name '
                                         f'(actuator "{name}")')
            if not _finite(values[k]):
                raise self.refuse(topic, f'NaN or Inf for actuator "{name}"')
            cmd[i] = values[k]
        self.admit_stamp(topic, t, allow_equal=True)
        self.plant.command(cmd)
        self._fresh_command(t)

    def timeout(self) -> str:
        """Watchdog: rudders, planes and fins to zero; shaft speed and thrust held."""
        cmd = self.plant.cmd.copy()
        for i, a in enumerate(self.craft.actuators):
            if a.field == 'position':
                cmd[i] = 0.0
        self.plant.command(cmd)
        return self.TIMEOUT_TEXT

    def reset(self) -> str:
        """Put the craft back at its initial state (speed, heading, position)."""
        x0, u0 = self._x0()
        self.plant.x = x0
        self.plant.servo.u = np.clip(u0, self.plant.servo.lo, self.plant.servo.hi)
        self.plant.cmd = self.plant.servo.u.copy()
        return 'craft reset to its initial state'

    # ------------------------------------------------------------------ outputs
    def _period(self) -> PeriodOutput:
        p = self.plant
        m = p.measure()
        return PeriodOutput(
            m.t, m, p.eta.copy(), p.nu.copy(), (float(m.roll_pitch[0]), float(m.roll_pitch[1])),
            -float(p.gnss.antenna[2]), p.gnss.noise_std ** 2,
            max(p.vru.noise_std ** 2, 1e-12), max(p.gyro.noise_std ** 2, 1e-12),
            max(p.rate_gyro.noise_std ** 2, 1e-12),
            actuators=[(a.name, a.field) for a in self.craft.actuators], u_actual=p.u_actual)


def make_plant_loop(vessel_name: str, values: dict,
                    model: VesselModel | Craft | None = None) -> PlantLoop:
    """The plant loop of ``vessel_name``: :class:`CraftPlantLoop` for a craft YAML, else
    :class:`VesselPlantLoop`.

    Parameters
    ----------
    vessel_name : str
        YAML in ``config/vessels/``.
    values : dict
        The simulator's parameter values by name (missing ones: the defaults).
    model : VesselModel or Craft, optional
        The loaded vessel or craft.

    Raises
    ------
    ConfigError
        A refused parameter value (unknown failed actuator, a wave moment on a craft without
        hydrostatic data, ...).
    """
    if is_craft_vessel(vessel_name):
        return CraftPlantLoop(vessel_name, dict(values), craft=model)
    return VesselPlantLoop(vessel_name, dict(values), vessel=model)
