"""The vessel plant: LF vessel model, thrusters, environment and sensors in one step function.

Pure numpy; the ``simulator`` node is its ROS shell. A run is reproducible from ``seed``: the
environment and the sensor noise draw from separate generators, so changing a sensor setting
does not change the sea.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from marine_gnc.environment import Current, WaveMotion, Wind
from marine_gnc.environment.waves import wave_drift_force_floats
from marine_gnc.environment.wind import relative_wind_floats, wind_force_floats
from marine_gnc.core.kinematics import Rz
from marine_gnc.models.thrusters import ThrusterDynamics
from marine_gnc.models.vessel import VesselModel
from marine_gnc.sim.sensors import Gnss, Gyrocompass, RateGyro


@dataclass
class EnvironmentSettings:
    """The sea state of a run (the simulator's defaults are those of issue 2's DP test).

    Directions are *from* directions (rad, NED).
    """

    current_speed: float = 0.5
    current_direction_from: float = math.radians(45.0)
    current_speed_std: float = 0.02
    current_direction_std: float = math.radians(3.0)
    current_time_constant: float = 600.0
    wind_speed: float = 10.0
    wind_direction_from: float = math.radians(60.0)
    wind_mean_std: float = 1.0
    wind_direction_std: float = math.radians(5.0)
    wind_time_constant: float = 300.0
    wind_gust_std: float = 1.5
    wind_gust_time_constant: float = 20.0
    wave_hs: float = 2.5
    wave_tp: float = 9.0
    wave_damping: float = 0.1
    wave_direction_from: float = math.radians(60.0)
    wave_response: tuple = (0.2, 0.2, math.radians(0.24))
    wave_drift_coefficient: float = 2000.0
    #: Correlation time (s) of the slowly varying wave drift; 0: the mean drift only. With
    #: tau > 0 the drift is the mean times g(t) = (a^2 + b^2) / 2, a and b independent
    #: unit first-order Gauss-Markov processes of time constant tau: the squared envelope of
    #: a narrow-banded sea (Newman's approximation: drift follows the wave groups), g >= 0,
    #: mean 1, std 1 (exponentially distributed), Faltinsen (1990) Sec. 5.5.
    wave_drift_group_time: float = 0.0


@dataclass
class Measurements:
    """One sensor sample set at time t."""

    t: float
    gnss: np.ndarray | None          # antenna [N, E] or None (no fix now)
    heading: float
    rates: np.ndarray                # (p, q, r) in FRD
    accel: np.ndarray                # specific force in FRD
    wind_apparent: np.ndarray        # air velocity relative to the hull, BODY (x, y)
    eta_w: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Plant:
    """Vessel + thrusters + environment + sensors.

    Parameters
    ----------
    vessel : VesselModel
    env : EnvironmentSettings
    dt : float
        Integration step (s), RK4.
    seed : int
        Seed of the environment and sensor noise.
    x0 : array_like, optional
        Initial LF state [N, E, psi, u, v, r].
    """

    def __init__(self, vessel: VesselModel, env: EnvironmentSettings | None = None,
                 dt: float = 0.05, seed: int = 1, x0=None):
        self.vessel = vessel
        self.dt = dt
        self.t = 0.0
        self.x = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float).copy()
        self._nu_dot = (0.0, 0.0, 0.0)
        self.thrusters = ThrusterDynamics(vessel.layout)
        self.thrust_cmd = np.zeros(vessel.layout.n)
        self.angle_cmd = np.zeros(vessel.layout.n)
        self.tau_ideal: np.ndarray | None = None
        env_seed, sensor_seed = np.random.SeedSequence(seed).spawn(2)
        self.rng_env = np.random.default_rng(env_seed)
        self.rng_sensor = np.random.default_rng(sensor_seed)
        self.gnss = Gnss(antenna=vessel.gnss_antenna.copy())
        self.gyro = Gyrocompass()
        self.rate_gyro = RateGyro()
        self.configure(env or EnvironmentSettings())
        self._tau_env = (0.0, 0.0, 0.0)

    def configure(self, env: EnvironmentSettings) -> None:
        """(Re)build the environment; live changes keep the WF state continuous."""
        self.env = env
        self.current = Current(env.current_speed, env.current_direction_from,
                               env.current_speed_std, env.current_direction_std,
                               env.current_time_constant)
        self.wind = Wind(env.wind_speed, env.wind_direction_from, env.wind_mean_std,
                         env.wind_direction_std, env.wind_time_constant, env.wind_gust_std,
                         env.wind_gust_time_constant)
        old = getattr(self, 'waves', None)
        self.waves = WaveMotion(env.wave_hs, env.wave_tp, env.wave_damping, env.wave_response,
                                self.dt)
        if old is not None:
            self.waves.x = old.x
        self._drift_ab = getattr(self, '_drift_ab', None)

    @property
    def eta(self) -> np.ndarray:
        """LF pose [N, E, psi]."""
        return self.x[:3]

    @property
    def nu(self) -> np.ndarray:
        """LF body velocity [u, v, r]."""
        return self.x[3:]

    @property
    def tau_actuators(self) -> np.ndarray:
        """Force the actuators (or the ideal input) give now, BODY."""
        if self.tau_ideal is not None:
            return self.tau_ideal
        return self.thrusters.tau()

    @property
    def bias_ned(self) -> np.ndarray:
        """True environmental force of wind and wave drift rotated to NED (cf. b of (13.152))."""
        return Rz(self.x[2]) @ self.tau_env

    def step(self) -> None:
        """Advance the plant by one step dt."""
        # In Python floats from the environment to the state: on 2- and 3-vectors every numpy
        # call costs more than its arithmetic (bench/bench_pvs.py).
        dt = self.dt
        # the environment's draws in one call: the same numbers, in the same order, as each
        # model's own step took them (bench/bench_pvs.py: six calls cost 2.7x one)
        c, w = self.current.DRAWS, self.wind.DRAWS
        n = c + w + self.waves.DRAWS
        z = self.rng_env.standard_normal(n).tolist()
        self.current.advance(dt, z[:c])
        self.wind.advance(dt, z[c:c + w])
        self.waves.advance(z[c + w:n])
        x = self.x.tolist()
        psi = x[2]
        wX, wY, wN = wind_force_floats(self.vessel.wind, self.vessel.L, self.wind.velocity(),
                                       psi, x[3:])
        dX, dY, dN = wave_drift_force_floats(self.env.wave_hs, self.env.wave_direction_from,
                                             psi, self.env.wave_drift_coefficient)
        tg = self.env.wave_drift_group_time
        if tg > 0.0:                  # slowly varying drift (off by default: no draws)
            if self._drift_ab is None:
                self._drift_ab = self.rng_env.standard_normal(2).tolist()
            phi = math.exp(-dt / tg)
            n = self.rng_env.standard_normal(2).tolist()
            k = math.sqrt(1.0 - phi * phi)
            a, b = phi * self._drift_ab[0] + k * n[0], phi * self._drift_ab[1] + k * n[1]
            self._drift_ab = [a, b]
            g = 0.5 * (a * a + b * b)
            dX, dY, dN = g * dX, g * dY, g * dN
        te = (wX + dX, wY + dY, wN + dN)
        self._tau_env = te
        ta = (self.thrusters.tau_floats() if self.tau_ideal is None
              else np.asarray(self.tau_ideal, dtype=float).tolist())
        tau = (ta[0] + te[0], ta[1] + te[1], ta[2] + te[2])
        x_new = self.vessel.step_floats(x, tau, self.current.velocity(), dt)
        self._nu_dot = ((x_new[3] - x[3]) / dt, (x_new[4] - x[4]) / dt, (x_new[5] - x[5]) / dt)
        self.x = np.array(x_new)
        if self.tau_ideal is None:
            self.thrusters.step(self.thrust_cmd, self.angle_cmd, dt)
        self.t += dt

    @property
    def nu_dot(self) -> np.ndarray:
        """LF body acceleration [u_dot, v_dot, r_dot] over the last step."""
        return np.array(self._nu_dot)

    @property
    def tau_env(self) -> np.ndarray:
        """Force of wind and wave drift on the hull over the last step, BODY."""
        return np.array(self._tau_env)

    def measure(self, want_gnss: bool = True) -> Measurements:
        """Sample the sensors at the current time (GNSS only when due and available)."""
        # In Python floats where the operands are scalars: the same operations, in the same
        # order, as on the arrays.
        waves = self.waves
        eta_w = waves.eta_w
        n, e, psi, u, v, r = self.x.tolist()
        gnss = None
        if want_gnss and self.gnss.available(self.t):
            gnss = self.gnss.measure(self.x[:3] + eta_w, self.rng_sensor, self.t)
        # the gyrocompass's draw and the rate gyro's in one call (as in step)
        z = self.rng_sensor.standard_normal(1 + self.rate_gyro.DRAWS).tolist()
        heading = self.gyro.reading(psi + eta_w.item(2), z[0], self.t)
        r_tot = r + waves.eta_w_dot_floats()[2]
        rates = self.rate_gyro.reading(0.0, 0.0, r_tot, z[1:])
        u_dot, v_dot, _ = self._nu_dot
        accel = np.array([u_dot - r * v, v_dot + r * u, -self.vessel.g])
        u_rw, v_rw = relative_wind_floats(self.wind.velocity(), psi, (u, v))
        return Measurements(self.t, gnss, heading, rates, accel, np.array([-u_rw, -v_rw]),
                            eta_w)
