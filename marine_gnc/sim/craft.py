"""The plant of a rudder/propeller craft (:class:`~marine_gnc.models.craft.Craft`) with sensors.

Pure numpy; the ``simulator`` node runs it when its ``vessel`` names a craft YAML. Like
:class:`marine_gnc.sim.vessel.Plant`: fixed-step RK4 (``craft.rk4``), actuator servos
(:class:`~marine_gnc.models.craft.ActuatorServo`), an irrotational NED current (slowly varying,
:class:`~marine_gnc.environment.Current`), external loads as :class:`Disturbance` callables
(wind moments, constant loads) and sensors with seeded noise. The environment and the sensor
noise draw from separate generators, so a sensor change does not change the sea, and a run is
bitwise repeatable from ``seed``.

Wind and waves of the DP plant are not applied to a craft (no wind coefficients or RAOs in
its data); a wind moment or a wave-induced roll moment enters as a disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

import numpy as np

from marine_gnc.environment import Current
from marine_gnc.core.kinematics import ssa
from marine_gnc.models.craft import ActuatorServo, Craft, Disturbance, rk4
from marine_gnc.sim.sensors import Gnss, Gyrocompass, RateGyro
from marine_gnc.sim.vessel import EnvironmentSettings


@dataclass
class ConstantLoad:
    """A constant body-frame load tau = [X, Y, Z, K, M, N] (N, N m), e.g. a mean wind moment.

    Parameters
    ----------
    tau : array_like (6,)
    start : float
        Simulated time (s) from which the load acts.
    """

    tau: np.ndarray
    start: float = 0.0

    def __post_init__(self) -> None:
        self.tau = np.asarray(self.tau, dtype=float).reshape(-1)
        if self.tau.shape != (6,) or not np.all(np.isfinite(self.tau)):
            raise ValueError('ConstantLoad.tau must be 6 finite values [X, Y, Z, K, M, N]')

    def __call__(self, t: float, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return self.tau if t >= self.start else np.zeros(6)


@dataclass
class AttitudeSensor:
    """Roll and pitch of a vertical reference unit with white noise (rad)."""

    noise_std: float = math.radians(0.05)

    def measure(self, phi: float, theta: float, rng: np.random.Generator) -> np.ndarray:
        return np.array([phi, theta]) + self.noise_std * rng.standard_normal(2)


@dataclass
class CraftMeasurements:
    """One sensor sample set at time t (sensor frames as in DESIGN.md)."""

    t: float
    gnss: np.ndarray | None        # antenna [N, E] or None (no fix now)
    heading: float                 # gyrocompass psi (rad, wrapped)
    roll_pitch: np.ndarray         # (phi, theta) (rad)
    rates: np.ndarray              # (p, q, r) FRD (rad/s)
    accel: np.ndarray              # specific force FRD (m/s^2)


@dataclass
class CraftPlant:
    """Craft + servos + current + disturbances + sensors, stepped with a fixed dt.

    Parameters
    ----------
    craft : Craft
    x0 : array_like
        Initial craft state (``craft.initial_state(...)``).
    dt : float
        Integration step (s), RK4 with actuators, current and loads held over the step.
    seed : int
        Seed of current variation and sensor noise.
    env : EnvironmentSettings, optional
        Only the current fields are used; default calm water (no current).
    disturbances : list of Disturbance
        Body loads (6,) summed into ``tau_ext``.
    u0 : array_like, optional
        Initial actual actuator values (default: clipped zeros; give the trim shaft speed).
    """

    craft: Craft
    x0: np.ndarray
    dt: float = 0.05
    seed: int = 1
    env: EnvironmentSettings | None = None
    disturbances: list[Disturbance] = field(default_factory=list)
    u0: Sequence[float] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f'dt must be > 0, got {self.dt}')
        self.x = np.asarray(self.x0, dtype=float).copy()
        if not np.all(np.isfinite(self.x)):
            raise ValueError('x0 must be finite')
        self.t = 0.0
        self.servo = ActuatorServo(self.craft.actuators)
        if self.u0 is not None:
            self.servo.u = np.clip(np.asarray(self.u0, dtype=float), self.servo.lo,
                                   self.servo.hi)
        self.cmd = self.servo.u.copy()
        env_seed, sensor_seed = np.random.SeedSequence(self.seed).spawn(2)
        self.rng_env = np.random.default_rng(env_seed)
        self.rng_sensor = np.random.default_rng(sensor_seed)
        self.configure(self.env or EnvironmentSettings(current_speed=0.0,
                                                       current_speed_std=0.0,
                                                       current_direction_std=0.0))
        antenna = getattr(self.craft, 'gnss_antenna', np.zeros(3))
        self.gnss = Gnss(antenna=np.asarray(antenna, dtype=float).copy())
        self.gyro = Gyrocompass()
        self.rate_gyro = RateGyro()
        self.vru = AttitudeSensor()
        self.tau_ext = np.zeros(6)
        self.x_dot = self.craft.derivatives(self.x, self.servo.u, self.v_c, self.tau_ext)

    def configure(self, env: EnvironmentSettings) -> None:
        """(Re)build the current from ``env``."""
        self.env = env
        self.current = Current(env.current_speed, env.current_direction_from,
                               env.current_speed_std, env.current_direction_std,
                               env.current_time_constant)

    @property
    def v_c(self) -> np.ndarray:
        """NED current (3,) now."""
        return np.array([*self.current.velocity_ned, 0.0])

    @property
    def u_actual(self) -> np.ndarray:
        """Actual actuator values (after the servos), ordered as ``craft.actuators``."""
        return self.servo.u.copy()

    @property
    def eta(self) -> np.ndarray:
        """6-DOF [N, E, D, phi, theta, psi]."""
        return self.craft.eta(self.x)

    @property
    def nu(self) -> np.ndarray:
        """6-DOF body velocity [u, v, w, p, q, r]."""
        return self.craft.nu(self.x)

    def command(self, cmd: Sequence[float]) -> None:
        """Set the actuator commands (servo inputs), ordered as ``craft.actuators``."""
        cmd = np.asarray(cmd, dtype=float)
        if cmd.shape != self.cmd.shape or not np.all(np.isfinite(cmd)):
            raise ValueError(f'command must be {self.cmd.size} finite values')
        self.cmd = cmd.copy()

    def step(self) -> None:
        """Advance by dt: loads and current at t, RK4 with the actual actuators, then servos."""
        dt = self.dt
        self.current.step(dt, self.rng_env)
        eta, nu = self.eta, self.nu
        tau = np.zeros(6)
        for d in self.disturbances:
            tau = tau + np.asarray(d(self.t, eta, nu), dtype=float)
        self.tau_ext = tau
        v_c = self.v_c
        u = self.servo.u.copy()
        x_new = rk4(self.craft, self.x, u, v_c, tau, dt)
        self.x_dot = (x_new - self.x) / dt
        self.x = x_new
        self.servo.step(self.cmd, dt)
        self.t += dt

    def run(self, T: float, cmd_fn=None) -> None:
        """Step for T seconds; ``cmd_fn(plant)`` (optional) sets the command before each step."""
        for _ in range(int(round(T / self.dt))):
            if cmd_fn is not None:
                self.command(cmd_fn(self))
            self.step()

    def measure(self, want_gnss: bool = True) -> CraftMeasurements:
        """Sample the sensors at the current time (GNSS only when due and available)."""
        eta, nu = self.eta, self.nu
        gnss = None
        if want_gnss and self.gnss.available(self.t):
            gnss = self.gnss.measure(eta[[0, 1, 5]], self.rng_sensor, self.t)
        heading = self.gyro.measure(eta[5], self.rng_sensor, self.t)
        rp = self.vru.measure(eta[3], eta[4], self.rng_sensor)
        rates = self.rate_gyro.measure(nu[3:], self.rng_sensor)
        # specific force in the rolled body frame: kinematic acceleration minus gravity
        nd = self.craft.nu(self.x_dot)      # nu rows of x_dot (u_dot, v_dot, p_dot, r_dot)
        u, v, r = nu[0], nu[1], nu[5]
        g = getattr(self.craft, 'g', 9.81)
        phi, theta = eta[3], eta[4]
        accel = np.array([nd[0] - r * v + g * math.sin(theta),
                          nd[1] + r * u - g * math.cos(theta) * math.sin(phi),
                          -g * math.cos(theta) * math.cos(phi)])
        return CraftMeasurements(self.t, gnss, ssa(heading), rp, rates, accel)
