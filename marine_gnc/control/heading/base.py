"""The common part of the heading laws (Handbook Sections 13.1.4, 13.2.3-13.2.4, 13.3.11,
13.4.1-13.4.3): the control model :class:`HeadingModel`, the shared parameters (model
overrides, rudder limits) and :class:`HeadingLaw` (saturation, rate limit, anti-windup,
bumpless switch), plus the registry :data:`HEADING_LAWS` the law modules register with.

Pure numpy, no ROS. The laws themselves are in the sibling modules; see
:mod:`marine_gnc.control.heading` for the layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any

import numpy as np

from marine_gnc.core.kinematics import ssa
from marine_gnc.core.params import ParamSpec, Registry
from marine_gnc.core.validation import number

#: The heading laws by name, in the order of the README table (the node's ``law`` choices):
#: each law module registers its class with ``@HEADING_LAWS.register``;
#: :mod:`marine_gnc.control.heading.registry` imports them in that order.
HEADING_LAWS = Registry('heading')


# ----------------------------------------------------------------------------- model
@dataclass(frozen=True)
class HeadingModel:
    """Control model of the yaw dynamics.

    Attributes
    ----------
    K : float
        Nomoto gain (1/s); negative when a positive rudder turns the craft to port.
    T : float
        Nomoto time constant (s), positive (stable craft).
    n3 : float
        Cubic maneuvering coefficient of H_N(r) = n3 r^3 + n1 r (s^2), (13.573).
    n1 : float
        Linear coefficient (1 for a stable ship).
    U, L : float
        Speed (m/s) and length (m) the model holds for; K' = K L / U, T' = T U / L (13.91).
    A, b : (2, 2) and (2,) arrays or None
        Linear sway-yaw model [v_dot, r_dot] = A [v, r] + b delta (13.99); needed by
        ``lq`` (state_space) and ``sliding_mode_eigen``.
    """

    K: float
    T: float
    n3: float = 0.0
    n1: float = 1.0
    U: float = 1.0
    L: float = 1.0
    A: np.ndarray | None = field(default=None, compare=False)
    b: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        K = number('K', self.K)
        if K == 0.0:
            raise ValueError('K must be non-zero (the rudder must turn the craft)')
        number('T', self.T, 0.0, lo_open=True)
        number('n3', self.n3, 0.0)
        number('n1', self.n1)
        number('U', self.U, 0.0, lo_open=True)
        number('L', self.L, 0.0, lo_open=True)
        if (self.A is None) != (self.b is None):
            raise ValueError('give both A and b of the sway-yaw model, or neither')
        if self.A is not None:
            A = np.asarray(self.A, dtype=float)
            b = np.asarray(self.b, dtype=float).ravel()
            if A.shape != (2, 2) or b.shape != (2,):
                raise ValueError(f'A must be 2x2 and b 2 long, got {A.shape}, {b.shape}')
            if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
                raise ValueError('A or b contains NaN or Inf')
            object.__setattr__(self, 'A', A)
            object.__setattr__(self, 'b', b)

    @property
    def sign(self) -> float:
        """Sign of K: the rudder direction that turns the craft to starboard."""
        return 1.0 if self.K > 0 else -1.0

    @property
    def m(self) -> float:
        """m = T / |K| of (13.205)/(13.531) (s^2 per rad of rudder)."""
        return self.T / abs(self.K)

    def damping(self, r: float) -> float:
        """d(r) r = H_N(r) / |K| of (13.531) (rudder units)."""
        return (self.n3 * r ** 3 + self.n1 * r) / abs(self.K)

    def scaled(self, K_factor: float = 1.0, T_factor: float = 1.0) -> 'HeadingModel':
        """The model with K and T multiplied (robustness studies); A, b scaled alike."""
        A, b = self.A, self.b
        if A is not None:
            # [v, r] rows: scale the yaw row's time constant and gain consistently
            A = A.copy()
            b = b.copy()
            A[1] = A[1] / T_factor
            b[1] = b[1] * K_factor / T_factor
        return replace(self, K=self.K * K_factor, T=self.T * T_factor, A=A, b=b)

    @property
    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of (13.99): x = [v, r, psi], u = delta, y = [r, psi]."""
        if self.A is None:
            raise ValueError('this law needs the sway-yaw model (A, b) of (13.99)')
        A = np.zeros((3, 3))
        A[:2, :2] = self.A
        A[2, 1] = 1.0
        B = np.array([[self.b[0]], [self.b[1]], [0.0]])
        C = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        return A, B, C


# ----------------------------------------------------------------------------- parameters
#: Control-model overrides shared by the laws on a :class:`HeadingModel` (a change rebuilds
#: the running law).
MODEL_PARAMS = (
    ParamSpec('model.K', 0.0, 'Nomoto gain K (1/s); 0: identified from the craft', '1/s',
              lo=-10.0, hi=10.0),
    ParamSpec('model.T', 0.0, 'Nomoto time constant T (s); 0: identified', 's', lo=0.0,
              hi=1e4),
    ParamSpec('model.n3', -1.0, 'cubic maneuvering coefficient n3 (s^2) of (13.573); '
              'negative: fitted from a steady turn', 's^2', lo=-1.0, hi=1e9),
)
#: Rudder command limit; default and upper bound are the craft's servo limit
#: (:meth:`marine_gnc.control.heading.design.AutopilotDesign.heading_specs` puts them in).
DELTA_MAX = ParamSpec('delta_max', math.radians(20.0), 'rudder command limit (rad), at most '
                      'the servo limit', 'rad', lo=1e-3, hi=math.radians(20.0))
#: Rudder command rate limit; default and upper bound min(servo rate, 10 rad/s) of the craft.
DELTA_RATE_MAX = ParamSpec('delta_rate_max', math.radians(20.0),
                           'rudder command rate limit (rad/s)', 'rad/s', lo=1e-4,
                           hi=math.radians(20.0))
BUMPLESS_TIME = ParamSpec('bumpless_time', 10.0, 'decay time of the switch offset (s, laws '
                          'without integral)', 's', lo=0.1, hi=1e4)
LIMIT_PARAMS = (DELTA_MAX, DELTA_RATE_MAX, BUMPLESS_TIME)

#: parameter name suffix -> keyword of the law class
_KW = {'lambda': 'lam', 'integral': 'integral'}


# ----------------------------------------------------------------------------- base law
class HeadingLaw:
    """Common part of the heading laws: saturation, rate limit, anti-windup, bumpless switch.

    Subclasses implement :meth:`_raw` (the unsaturated command with the current integral
    state) and, with integral action, :meth:`_integrand` and set ``self.xi`` (the
    integral/adaptation state, a float).

    Parameters
    ----------
    model : HeadingModel
    delta_max : float
        Rudder limit (rad), > 0.
    delta_rate_max : float
        Command rate limit (rad/s), > 0 (inf: none).
    bumpless_time : float
        Decay time (s) of the switch offset of laws without integral action.
    """

    name = ''
    #: True when the law removes a constant disturbance (integral action on).
    integral = False
    #: False: the law commands the rudder only (the loop's speed PI runs the shaft)
    drives_thrust = False
    #: the law's own gains (``<name>.<gain>``); a change is checked even when not running
    GAINS: tuple[ParamSpec, ...] = ()
    #: every parameter the law is built from (shared model and limits, then its gains)
    PARAMS: tuple[ParamSpec, ...] = MODEL_PARAMS + LIMIT_PARAMS
    #: gains whose default is the craft's bandwidth max(0.05, 1/T) (an AUV gets a design)
    BANDWIDTH: tuple[str, ...] = ()

    def __init__(self, model: HeadingModel, delta_max: float, delta_rate_max: float = math.inf,
                 bumpless_time: float = 10.0):
        if not isinstance(model, HeadingModel):
            raise ValueError('model must be a HeadingModel')
        self.model = model
        self.delta_max = number('delta_max', delta_max, 0.0, lo_open=True)
        self.delta_rate_max = number('delta_rate_max', delta_rate_max, 0.0, lo_open=True,
                                     allow_inf=True)
        self.bumpless_time = number('bumpless_time', bumpless_time, 0.0, lo_open=True)
        self.xi = 0.0
        self.offset = 0.0
        self.delta = 0.0            # last command (rad)
        self.saturated = False
        self._prime: float | None = None

    # --- subclass hooks
    def _raw(self, e: float, r: float, r_d: float, r_d_dot: float, v: float) -> float:
        """Unsaturated command in the model's rudder sense (K > 0)."""
        raise NotImplementedError

    def _integrand(self, e: float, r: float, r_d: float, v: float) -> float:
        """Time derivative of ``xi`` (integral laws)."""
        return 0.0

    # --- interface
    def reset(self, delta: float = 0.0) -> None:
        """Clear integral state and offset; the command starts from ``delta``."""
        self.xi = 0.0
        self.offset = 0.0
        self.delta = float(np.clip(delta, -self.delta_max, self.delta_max))
        self._prime = None

    def bumpless(self, delta_now: float) -> None:
        """Take over from a running command: the next update returns ``delta_now``."""
        self.reset(delta_now)
        self._prime = self.delta

    def update(self, psi: float, r: float, psi_d: float, r_d: float, r_d_dot: float,
               dt: float, v: float = 0.0) -> float:
        """One control step; returns the rudder command (rad) within the servo limits.

        Parameters
        ----------
        psi, r : heading (rad) and yaw rate (rad/s) of the craft.
        psi_d, r_d, r_d_dot : desired heading, rate and acceleration (reference model).
        dt : step (s), positive.
        v : sway velocity (m/s), used by the state-space laws.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be positive and finite, got {dt}')
        if not all(math.isfinite(x) for x in (psi, r, psi_d, r_d, r_d_dot, v)):
            raise ValueError('non-finite input to the heading law')
        sgn = self.model.sign
        e = ssa(psi - psi_d)
        raw = sgn * self._raw(e, r, r_d, r_d_dot, v)
        if self._prime is not None:
            # bumpless: absorb the difference into the integral state if it acts on the
            # command, else into a decaying offset
            self._absorb(self._prime - raw, e, r, r_d, r_d_dot, v)
            raw = sgn * self._raw(e, r, r_d, r_d_dot, v)
            self.offset = self._prime - raw
            self._prime = None
            raw += self.offset
        else:
            self.offset *= math.exp(-dt / self.bumpless_time)
            raw += self.offset
        cmd = float(np.clip(raw, -self.delta_max, self.delta_max))
        step = self.delta_rate_max * dt
        cmd = float(np.clip(cmd, self.delta - step, self.delta + step))
        self.saturated = abs(cmd - raw) > 1e-12
        if self.integral:
            xi_dot = self._integrand(e, r, r_d, v)
            # anti-windup: integrate unless saturated and integrating pushes further out
            d_cmd = sgn * self._dxi(e, r, r_d, r_d_dot, v) * xi_dot
            if not (self.saturated and d_cmd * (raw - cmd) > 0.0):
                self.xi += dt * xi_dot
        self.delta = cmd
        return cmd

    def _dxi(self, e, r, r_d, r_d_dot, v) -> float:
        """d raw / d xi (numerically; the laws are affine or smooth in xi)."""
        h = 1e-6 * max(1.0, abs(self.xi))
        xi = self.xi
        self.xi = xi + h
        up = self._raw(e, r, r_d, r_d_dot, v)
        self.xi = xi
        return (up - self._raw(e, r, r_d, r_d_dot, v)) / h

    def _absorb(self, diff: float, e, r, r_d, r_d_dot, v) -> None:
        if not self.integral:
            return
        g = self.model.sign * self._dxi(e, r, r_d, r_d_dot, v)
        if abs(g) > 1e-9:
            self.xi += diff / g

    def describe(self) -> dict[str, float]:
        """Gains and design values for logs and the README."""
        return {}

    # --- registry interface
    @classmethod
    def gain_kwargs(cls, values: dict) -> dict:
        """Keyword arguments of the class from parameter values (``<name>.<gain>``)."""
        kw = {}
        for s in cls.GAINS:
            short = s.name.split('.', 1)[1]
            kw[_KW.get(short, short)] = values[s.name]
        return kw

    @classmethod
    def from_params(cls, context: Any, values: dict) -> 'HeadingLaw':
        """The law of parameter ``values`` on the control model of ``context`` (an
        :class:`marine_gnc.control.heading.design.AutopilotDesign`, overridden by
        ``model.*``); ValueError with the reason when the design fails."""
        model = context.model(values)
        return _build_law(cls, model, values['delta_max'], values['delta_rate_max'],
                          bumpless_time=values['bumpless_time'], **cls.gain_kwargs(values))

    def continue_from(self, previous) -> None:
        """Take over from the running law ``previous`` bumplessly (a live law switch): the
        next command is ``previous.delta``."""
        self.bumpless(previous.delta)


def _build_law(cls: type, model: HeadingModel, delta_max: float,
               delta_rate_max: float = math.inf, **params) -> HeadingLaw:
    """Heading law class ``cls`` on ``model`` from its design parameters (what
    :func:`marine_gnc.control.heading.registry.make_heading_law` and
    :meth:`HeadingLaw.from_params` build with).

    Raises
    ------
    ValueError
        Bad parameter or a design that fails (the reason is in the message); an unknown
        keyword as ``<name>: <TypeError text>``.
    """
    try:
        return cls(model, delta_max, delta_rate_max, **params)
    except TypeError as exc:
        raise ValueError(f'{cls.name}: {exc}') from exc
