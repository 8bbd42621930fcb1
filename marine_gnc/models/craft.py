"""The interface of a craft steered by rudders, planes, fins and propellers (no DP thrusters).

The supply vessel of the DP issues is a :class:`~marine_gnc.models.vessel.VesselModel` with a
thruster layout. Ships and underwater vehicles with a rudder, stern planes, fins and a propeller
(the Son & Nomoto container ship, an AUV, CyberShip II) are a :class:`Craft` instead: a state
vector of their own, named actuators with servo limits, and 6-DOF ``eta``/``nu`` views of the
state for sensors and ground truth.

A vessel YAML selects its craft class with ``model: <module>:<Class>``, for example
``model: marine_gnc.models.container:ContainerShip``; :func:`load_craft` imports the class and
calls its ``from_config(path, data)``. The simulator integrates any craft with :func:`rk4`, the
actuators with :class:`ActuatorServo`, and adds external loads through :class:`Disturbance`
callables, so a new craft needs no change in the simulator.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
import importlib
from pathlib import Path
from typing import Protocol

import numpy as np

from marine_gnc.core.config import ConfigError, load_yaml, resolve

#: JointState field an actuator command is carried in (DESIGN.md, ``actuators/command``).
FIELDS = ('position', 'velocity', 'effort')


@dataclass(frozen=True)
class ActuatorSpec:
    """One actuator of a craft and its servo limits.

    Attributes
    ----------
    name : str
        Name on ``actuators/command`` (JointState ``name``).
    field : str
        ``position`` (rad: rudder, plane, fin), ``velocity`` (rad/s: shaft speed) or
        ``effort`` (N: thrust).
    min, max : float
        Magnitude limits in the unit of ``field``.
    rate_max : float
        Rate limit (unit/s); ``inf`` for none.
    time_constant : float
        First-order servo lag (s); 0 for none.
    """

    name: str
    field: str
    min: float
    max: float
    rate_max: float = float('inf')
    time_constant: float = 0.0

    def __post_init__(self) -> None:
        if self.field not in FIELDS:
            raise ValueError(f'actuator {self.name}: field must be one of {FIELDS}')
        if not self.min < self.max:
            raise ValueError(f'actuator {self.name}: min must be below max')
        if not self.rate_max > 0.0 or self.time_constant < 0.0:
            raise ValueError(f'actuator {self.name}: rate_max > 0 and time_constant >= 0')


class Disturbance(Protocol):
    """An external load: body-frame generalized force ``tau`` (6,) = [X, Y, Z, K, M, N]."""

    def __call__(self, t: float, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        ...


class Craft(ABC):
    """A craft the simulator integrates: ``x_dot = f(x, u, v_c, tau_ext)``.

    ``u`` holds the *actual* actuator values (after the servos), ordered as ``actuators``.
    """

    #: Name for logs and plots.
    name: str = 'craft'
    #: Actuators, in the order of ``u``.
    actuators: tuple[ActuatorSpec, ...] = ()
    #: Length between perpendiculars (m), for guidance defaults (acceptance radius).
    L: float = 1.0

    @classmethod
    @abstractmethod
    def from_config(cls, path: Path, data: dict) -> 'Craft':
        """Build from the vessel YAML ``data`` read from ``path`` (ConfigError on bad keys)."""

    @abstractmethod
    def initial_state(self, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """State vector from 6-DOF ``eta`` = [N, E, D, phi, theta, psi], ``nu`` = [u..r]."""

    @abstractmethod
    def derivatives(self, x: np.ndarray, u: np.ndarray, v_c: np.ndarray,
                    tau_ext: np.ndarray) -> np.ndarray:
        """``x_dot``; ``v_c`` current velocity in NED (3,), ``tau_ext`` body load (6,)."""

    @abstractmethod
    def eta(self, x: np.ndarray) -> np.ndarray:
        """6-DOF position/attitude [N, E, D, phi, theta, psi] (rad, wrapped psi)."""

    @abstractmethod
    def nu(self, x: np.ndarray) -> np.ndarray:
        """6-DOF body velocity [u, v, w, p, q, r]."""

    def actuator_index(self, name: str) -> int:
        """Index of actuator ``name`` in ``u`` (KeyError if unknown)."""
        for i, a in enumerate(self.actuators):
            if a.name == name:
                return i
        raise KeyError(name)


def rk4(craft: Craft, x: np.ndarray, u: np.ndarray, v_c: np.ndarray, tau_ext: np.ndarray,
        dt: float) -> np.ndarray:
    """One fixed-step 4th-order Runge-Kutta step with ``u``, ``v_c``, ``tau_ext`` held."""
    f = craft.derivatives
    k1 = f(x, u, v_c, tau_ext)
    k2 = f(x + 0.5 * dt * k1, u, v_c, tau_ext)
    k3 = f(x + 0.5 * dt * k2, u, v_c, tau_ext)
    k4 = f(x + dt * k3, u, v_c, tau_ext)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class ActuatorServo:
    """Servos of all actuators: first-order lag, then rate and magnitude saturation.

    With ``time_constant`` 0 the servo moves at its rate limit toward the (saturated)
    command, as the rudder servo of MSS ``container.m``.
    """

    def __init__(self, specs: tuple[ActuatorSpec, ...]):
        self.specs = specs
        self._set(np.array([s.min for s in specs]), np.array([s.max for s in specs]),
                  np.array([s.rate_max for s in specs]),
                  np.array([s.time_constant for s in specs]))

    def _set(self, lo: np.ndarray, hi: np.ndarray, rate: np.ndarray, T: np.ndarray) -> None:
        """The limits and lags, and the servo at rest at 0 clipped to the limits."""
        self.lo, self.hi, self.rate, self.T = lo, hi, rate, T
        self.u = np.clip(np.zeros(len(hi)), lo, hi)

    @classmethod
    def limits(cls, lo, hi, rate) -> 'ActuatorServo':
        """A servo built from limits instead of actuator specs (``specs`` empty): magnitude
        limits ``lo``, ``hi`` and rate limits ``rate`` (one or one per entry), no lag (T = 0),
        at rest at 0 clipped to the limits, as :meth:`__init__` builds them from specs."""
        servo = cls.__new__(cls)
        servo.specs = ()
        hi = np.atleast_1d(np.asarray(hi, dtype=float))
        servo._set(np.atleast_1d(np.asarray(lo, dtype=float)), hi,
                   np.array(np.broadcast_to(np.asarray(rate, dtype=float), hi.shape)),
                   np.zeros_like(hi))
        return servo

    def step(self, cmd: np.ndarray, dt: float) -> np.ndarray:
        """Advance the actual values ``u`` by ``dt`` toward ``cmd``; return them."""
        cmd = np.clip(np.asarray(cmd, dtype=float), self.lo, self.hi)
        lagged = self.T > 0.0
        u_dot = np.where(lagged, (cmd - self.u) / np.where(lagged, self.T, 1.0),
                         (cmd - self.u) / dt)
        u_dot = np.clip(u_dot, -self.rate, self.rate)
        self.u = np.clip(self.u + dt * u_dot, self.lo, self.hi)
        return self.u


#: The craft classes a vessel YAML's ``model: "<module>:<Class>"`` may name: the package's
#: own, resolved by this table only (a YAML file never makes the process import a module of
#: its choosing). A craft outside the package is registered on purpose through the entry
#: point group :data:`CRAFT_ENTRY_POINTS` (``<name> = "<module>:<Class>"`` in its package's
#: metadata), and the YAML names it by that value or by its name.
CRAFT_REGISTRY: dict[str, str] = {
    'marine_gnc.models.auv:NpsAuv': 'marine_gnc.models.auv',
    'marine_gnc.models.container:ContainerShip': 'marine_gnc.models.container',
    'marine_gnc.models.cybership2:CyberShip2': 'marine_gnc.models.cybership2',
}
CRAFT_ENTRY_POINTS = 'marine_gnc.crafts'


def _registered_entry_point(spec: str):
    """The entry point of :data:`CRAFT_ENTRY_POINTS` named ``spec`` (or whose value it is),
    or None. Listing entry points reads package metadata; nothing is imported."""
    from importlib.metadata import entry_points  # lazy: 40 ms at a node's start-up
    for ep in entry_points(group=CRAFT_ENTRY_POINTS):
        if spec in (ep.name, ep.value.replace(' ', '')):
            return ep
    return None


def resolve_craft_class(spec: str, path: str | Path = '<vessel>') -> type:
    """The Craft class ``spec`` names, from :data:`CRAFT_REGISTRY` or a registered entry
    point; ConfigError (naming the file and the registered ones) for anything else, before
    any import."""
    module = CRAFT_REGISTRY.get(spec)
    if module is not None:
        cls = getattr(importlib.import_module(module), spec.split(':', 1)[1], None)
    else:
        ep = _registered_entry_point(spec)
        if ep is None:
            known = ', '.join(sorted(CRAFT_REGISTRY))
            raise ConfigError(path, 'model', f'{spec!r} is not a registered craft (allowed: '
                              f'{known}, or one registered in the entry point group '
                              f'{CRAFT_ENTRY_POINTS!r}); nothing was imported')
        try:
            cls = ep.load()
        except (ImportError, AttributeError) as exc:
            raise ConfigError(path, 'model', f'cannot load entry point {ep.name}: {exc}') \
                from exc
    if not (isinstance(cls, type) and issubclass(cls, Craft)):
        raise ConfigError(path, 'model', f'{spec} is not a Craft')
    return cls


def load_craft(name_or_path: str) -> Craft:
    """Load ``config/vessels/<name>.yaml`` (or a path) whose ``model`` names a Craft class of
    :data:`CRAFT_REGISTRY` (or a registered entry point: :func:`resolve_craft_class`)."""
    path = resolve('vessels', name_or_path)
    data = load_yaml(path)
    spec = data.get('model') if isinstance(data, dict) else None
    if not isinstance(spec, str) or ':' not in spec:
        raise ConfigError(path, 'model', 'must be "<module>:<Class>" of a Craft')
    cls = resolve_craft_class(spec.strip(), path)
    return cls.from_config(path, data)


def is_craft_config(name_or_path: str) -> bool:
    """True when the vessel YAML's ``model`` names a Craft class (not a DP VesselModel, whose
    ``model`` is a mapping of matrices)."""
    data = load_yaml(resolve('vessels', name_or_path))
    return isinstance(data, dict) and isinstance(data.get('model'), str)
