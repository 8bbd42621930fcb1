"""Thrusters: layout, configuration matrix, thrust curve and first-order dynamics.

Pure numpy. Forces in N, moments in N m, angles in rad, shaft speeds in rad/s, body frame FRD.

The allocation problem is posed in the *extended thrust* formulation (Handbook Section 12.3,
Sordalen 1997): every fixed-direction thruster contributes one force component and every
azimuth two (Fx, Fy), so that tau = B_ext @ f is linear and constant. Angles and thrust
magnitudes are recovered afterwards with :meth:`ThrusterLayout.thrust_angle`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from marine_gnc.core.config import Section
from marine_gnc.core.kinematics import ssa

TYPES = ('tunnel', 'azimuth', 'main')


@dataclass
class Thruster:
    """One actuator of the layout.

    Attributes
    ----------
    name : str
        Joint name used on ``actuators/command`` and ``actuators/health``.
    kind : str
        ``tunnel`` (force along body y), ``main`` (along body x) or ``azimuth``.
    x, y : float
        Position in ``base_link_frd`` (m).
    max_thrust : float
        Largest thrust magnitude (N); tunnel and main thrusters reach -max_thrust too.
    max_shaft_speed : float
        Shaft speed at max thrust (rad/s); defines k in T = k n|n|.
    time_constant : float
        First-order thrust time constant (s), (13.154).
    rate_limit : float
        Largest rate of change of thrust (N/s).
    max_angle_rate : float
        Azimuth slew rate (rad/s); 0 for fixed thrusters.
    """

    name: str
    kind: str
    x: float
    y: float
    max_thrust: float
    max_shaft_speed: float
    time_constant: float
    rate_limit: float
    max_angle_rate: float = 0.0

    @property
    def k_thrust(self) -> float:
        """Thrust coefficient k (N s^2/rad^2) of T = k n|n|."""
        return self.max_thrust / self.max_shaft_speed ** 2

    @property
    def min_thrust(self) -> float:
        """Smallest signed thrust: 0 for an azimuth (thrust along its angle only)."""
        return 0.0 if self.kind == 'azimuth' else -self.max_thrust

    def shaft_speed(self, thrust: float) -> float:
        """Shaft speed n (rad/s) for thrust T: n = sign(T) sqrt(|T| / k)."""
        return math.copysign(math.sqrt(abs(thrust) / self.k_thrust), thrust)

    def thrust_from_speed(self, n: float) -> float:
        """Thrust T = k n|n| for shaft speed n (rad/s)."""
        return self.k_thrust * n * abs(n)


@dataclass
class ThrusterLayout:
    """The vessel's actuators and the linear map from extended thrust f to tau (3 DOF)."""

    thrusters: list[Thruster]
    columns: list[tuple[int, str]] = field(init=False)

    def __post_init__(self):
        self.columns = []
        for i, t in enumerate(self.thrusters):
            if t.kind == 'azimuth':
                self.columns += [(i, 'x'), (i, 'y')]
            elif t.kind == 'tunnel':
                self.columns.append((i, 'y'))
            else:
                self.columns.append((i, 'x'))
        B = np.zeros((3, len(self.columns)))
        for j, (i, axis) in enumerate(self.columns):
            t = self.thrusters[i]
            if axis == 'x':
                B[:, j] = (1.0, 0.0, -t.y)   # N = x Fy - y Fx
            else:
                B[:, j] = (0.0, 1.0, t.x)
        # Built once (the layout does not change); the property hands out copies.
        self._B_ext = B
        # thrust_angle's columns: (actuator, Fx column, Fy column, zero-thrust threshold) of
        # each azimuth, (actuator, column) of each tunnel or main thruster
        col = {c: j for j, c in enumerate(self.columns)}
        self._azimuth_cols = [(i, col[(i, 'x')], col[(i, 'y')], 1e-6 * t.max_thrust)
                              for i, t in enumerate(self.thrusters) if t.kind == 'azimuth']
        self._single_cols = [(i, col[(i, 'y' if t.kind == 'tunnel' else 'x')])
                             for i, t in enumerate(self.thrusters) if t.kind != 'azimuth']
        # index()'s table (the first actuator of a name, as a search in order would find)
        self._index: dict[str, int] = {}
        for i, t in enumerate(self.thrusters):
            self._index.setdefault(t.name, i)
        # shaft_speeds' thrust coefficients: Thruster.k_thrust once, not per call
        self._k_thrust = [t.k_thrust for t in self.thrusters]
        self._B_ext.setflags(write=False)
        # per column of B_ext: (actuator, 0 = along its axis / 1 = cos / 2 = sin of an
        # azimuth's angle, True for an X column (else Y), N arm: -y for X, x for Y)
        self._ext_cols = [(i, 0 if self.thrusters[i].kind != 'azimuth' else
                           (1 if axis == 'x' else 2), axis == 'x',
                           -self.thrusters[i].y if axis == 'x' else self.thrusters[i].x)
                          for i, axis in self.columns]

    @property
    def names(self) -> list[str]:
        """Actuator names in layout order."""
        return [t.name for t in self.thrusters]

    @property
    def n(self) -> int:
        """Number of actuators."""
        return len(self.thrusters)

    @property
    def n_ext(self) -> int:
        """Number of extended-thrust components (columns of :attr:`B_ext`)."""
        return len(self.columns)

    @property
    def B_ext(self) -> np.ndarray:
        """3 x n_ext configuration matrix: tau = [X, Y, N] = B_ext f (Section 12.3)."""
        return self._B_ext.copy()

    def ext_from_thrust_angle(self, thrust: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Extended thrust f of per-actuator thrusts (N) and angles (rad)."""
        return np.array(self._ext(np.asarray(thrust, dtype=float).tolist(),
                                  np.asarray(angle, dtype=float).tolist()))

    def _ext(self, T: list, a: list) -> list:
        """:meth:`ext_from_thrust_angle` on lists of floats."""
        return [T[i] if c == 0 else T[i] * (math.cos(a[i]) if c == 1 else math.sin(a[i]))
                for i, c, _, _ in self._ext_cols]

    def thrust_angle(self, f: np.ndarray, previous_angle: np.ndarray | None = None):
        """Per-actuator thrust (N) and angle (rad) of an extended thrust vector.

        An azimuth with (near) zero force keeps its previous angle, since its direction is
        then undefined and turning it would only cost slew time.
        """
        angle = None if previous_angle is None else np.array(previous_angle, float).tolist()
        thrust, angle = self.thrust_angle_floats(np.asarray(f, dtype=float).tolist(), angle)
        return np.array(thrust), np.array(angle)

    def thrust_angle_floats(self, f: list, previous_angle: list | None = None
                            ) -> tuple[list, list]:
        """:meth:`thrust_angle` on lists of floats (the allocator's per-call path: element
        access on numpy arrays costs more than the hypot and atan2); ``previous_angle`` is
        copied, not modified."""
        thrust = [0.0] * self.n
        angle = [0.0] * self.n if previous_angle is None else list(previous_angle)
        for i, jx, jy, tiny in self._azimuth_cols:
            a, b = f[jx], f[jy]
            T = thrust[i] = math.hypot(a, b)
            if T > tiny:
                angle[i] = math.atan2(b, a)
        for i, j in self._single_cols:
            thrust[i] = f[j]
            angle[i] = 0.0
        return thrust, angle

    def shaft_speeds(self, thrust: list) -> list:
        """:meth:`Thruster.shaft_speed` of each actuator for a list of thrusts (N), in floats:
        the same operations, with each k computed once."""
        return [math.copysign(math.sqrt(abs(T) / k), T) for T, k in zip(thrust, self._k_thrust)]

    def tau(self, thrust: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Generalized force [X, Y, N] = B_ext f of per-actuator thrusts and angles."""
        return np.array(self.tau_floats(np.asarray(thrust, dtype=float).tolist(),
                                        np.asarray(angle, dtype=float).tolist()))

    def tau_floats(self, thrust: list, angle: list) -> tuple[float, float, float]:
        """:meth:`tau` on lists of floats, summed actuator by actuator in Python floats (the
        plant calls it every step: a 3 x n matrix product in numpy costs more)."""
        X = Y = N = 0.0
        cos, sin = math.cos, math.sin
        for i, c, on_x, arm in self._ext_cols:
            # f of _ext, column by column (no list of them)
            f = thrust[i] if c == 0 else thrust[i] * (cos(angle[i]) if c == 1 else sin(angle[i]))
            if on_x:            # B column (1, 0, -y)
                X += f
            else:               # (0, 1, x)
                Y += f
            N += arm * f
        return X, Y, N

    def tau_reference(self, thrust: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """:meth:`tau` in matrix form, the oracle of the float path (issue 23).

        tau = T(alpha) f (12.224, 3 DOF): each actuator's force in BODY, (T cos a, T sin a)
        for an azimuth, (T, 0) for a main propeller, (0, T) for a tunnel, and its moment
        N = x Fy - y Fx.
        """
        tau = np.zeros(3)
        for t, T, a in zip(self.thrusters, np.asarray(thrust, float), np.asarray(angle, float)):
            c, s = {'azimuth': (math.cos(a), math.sin(a)), 'tunnel': (0.0, 1.0)}.get(
                t.kind, (1.0, 0.0))
            F = np.array([T * c, T * s])
            tau += np.array([F[0], F[1], t.x * F[1] - t.y * F[0]])
        return tau

    def index(self, name: str) -> int:
        """Index of the actuator called ``name`` (KeyError if none)."""
        return self._index[name]

    @property
    def time_constants_dof(self) -> np.ndarray:
        """Per-DOF time constants (surge, sway, yaw) for A_thr of (13.154).

        Taken as the largest time constant among the actuators that act in that DOF.
        """
        B = np.abs(self.B_ext) > 0
        out = np.zeros(3)
        for dof in range(3):
            ts = [self.thrusters[self.columns[j][0]].time_constant
                  for j in range(self.n_ext) if B[dof, j]]
            out[dof] = max(ts) if ts else 1.0
        return out

    @classmethod
    def from_section(cls, sec: Section) -> 'ThrusterLayout':
        """Build from the ``thrusters`` list of a vessel YAML (errors name file and key)."""
        out = []
        names = set()
        for s in sec.items('thrusters'):
            kind = s.string('type', choices=TYPES)
            name = s.string('name')
            if name in names:
                raise s.error('name', f'duplicate actuator name "{name}"')
            names.add(name)
            out.append(Thruster(
                name=name, kind=kind, x=s.number('x'), y=s.number('y'),
                max_thrust=s.number('max_thrust', positive=True),
                max_shaft_speed=s.number('max_shaft_speed', positive=True),
                time_constant=s.number('time_constant', positive=True),
                rate_limit=s.number('rate_limit', positive=True),
                max_angle_rate=(s.number('max_angle_rate', positive=True)
                                if kind == 'azimuth' else 0.0)))
        return cls(out)


class ThrusterDynamics:
    """Actuator states of the plant: thrust and azimuth angle with limits and lag.

    Per actuator: the command is saturated to [min_thrust, max_thrust]; the thrust follows it
    through a first-order lag T dT/dt = T_cmd - T (13.154) whose rate is clipped to the rate
    limit; an azimuth turns towards its commanded angle at most at its slew rate. A failed
    actuator produces no thrust.
    """

    def __init__(self, layout: ThrusterLayout):
        self.layout = layout
        self.thrust = np.zeros(layout.n)
        self.angle = np.zeros(layout.n)
        self.failed = np.zeros(layout.n, dtype=bool)
        self._per_dt: dict[float, list[tuple]] = {}

    def step(self, thrust_cmd: np.ndarray, angle_cmd: np.ndarray, dt: float) -> None:
        """Advance the actuator states by ``dt`` seconds towards the commands."""
        per = self._per_dt.get(dt)
        if per is None:
            if len(self._per_dt) > 8:
                self._per_dt.clear()
            # (min, max, decay exp(-dt/T), rate step, slew step or None) per actuator
            per = self._per_dt[dt] = [
                (t.min_thrust, t.max_thrust, math.exp(-dt / t.time_constant),
                 t.rate_limit * dt, t.max_angle_rate * dt if t.kind == 'azimuth' else None)
                for t in self.layout.thrusters]
        # Python floats in the loop: per-element numpy indexing costs more than the arithmetic.
        cmds = np.asarray(thrust_cmd, dtype=float).tolist()
        angle_cmds = np.asarray(angle_cmd, dtype=float).tolist()
        thrust, angle = self.thrust.tolist(), self.angle.tolist()
        failed = self.failed.tolist()
        pi, two_pi = math.pi, 2.0 * math.pi
        # The clamps as conditional expressions: min(max(x, lo), hi) to the bit (also for
        # NaN and signed zeros), without two built-in calls per clamp.
        for i, (lo, hi, decay, lim, lim_a) in enumerate(per):
            if failed[i]:
                thrust[i] = 0.0
                continue
            cmd = cmds[i]
            cmd = lo if cmd < lo else (hi if cmd > hi else cmd)
            # Exact first-order response over dt, then the rate limit.
            T = thrust[i]
            d = cmd + (T - cmd) * decay - T
            thrust[i] = T + (-lim if d < -lim else (lim if d > lim else d))
            if lim_a is not None:
                # ssa (kinematics) written out: the same float operations
                da = (angle_cmds[i] - angle[i] + pi) % two_pi - pi
                da = -lim_a if da < -lim_a else (lim_a if da > lim_a else da)
                angle[i] = (angle[i] + da + pi) % two_pi - pi
        self.thrust[:] = thrust
        self.angle[:] = angle

    def step_reference(self, thrust_cmd: np.ndarray, angle_cmd: np.ndarray,
                       dt: float) -> None:
        """:meth:`step` on arrays, the oracle of the float loop (issue 23): the command
        clipped to the thrust range, the exact first-order step of (13.154) with its rate
        clipped to rate_limit, azimuths turned towards the command at most max_angle_rate."""
        lay = self.layout.thrusters
        lo = np.array([t.min_thrust for t in lay])
        hi = np.array([t.max_thrust for t in lay])
        decay = np.exp(-dt / np.array([t.time_constant for t in lay]))
        lim = np.array([t.rate_limit for t in lay]) * dt
        azi = np.array([t.kind == 'azimuth' for t in lay])
        lim_a = np.array([t.max_angle_rate for t in lay]) * dt
        cmd = np.clip(np.asarray(thrust_cmd, float), lo, hi)
        target = cmd + (self.thrust - cmd) * decay
        thrust = self.thrust + np.clip(target - self.thrust, -lim, lim)
        turn = np.clip(ssa(np.asarray(angle_cmd, float) - self.angle), -lim_a, lim_a)
        self.angle = np.where(azi & ~self.failed, ssa(self.angle + turn), self.angle)
        self.thrust = np.where(self.failed, 0.0, thrust)

    def tau(self) -> np.ndarray:
        """Generalized force [X, Y, N] produced now."""
        return self.layout.tau(self.thrust, self.angle)

    def tau_floats(self) -> tuple[float, float, float]:
        """:meth:`tau` as three floats."""
        return self.layout.tau_floats(self.thrust.tolist(), self.angle.tolist())
