"""What the autopilot's laws are designed from: the craft's rudder and shaft
(:func:`craft_actuators`), its control model (:func:`heading_model`: Nomoto K, T by
:func:`marine_gnc.models.nomoto.identify`, the cubic n3 of (13.573) by :func:`fit_n3`) and
the design context :class:`AutopilotDesign` of ``from_params(design, values)``.
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np

from marine_gnc.control.heading.base import HEADING_LAWS, MODEL_PARAMS, HeadingModel
from marine_gnc.models.craft import rk4
from marine_gnc.models.nomoto import identify, second_order
from marine_gnc.core.params import ParamSpec


def craft_actuators(craft) -> tuple[int, int | None]:
    """Indices of the rudder (``position`` field) and the shaft (``velocity``) in craft.actuators.

    The rudder is the actuator named ``rudder`` (else the first ``position`` actuator).
    """
    acts = list(craft.actuators)
    pos = [i for i, a in enumerate(acts) if a.field == 'position']
    vel = [i for i, a in enumerate(acts) if a.field == 'velocity']
    named = [i for i, a in enumerate(acts) if a.name == 'rudder']
    if not (named or pos):
        raise ValueError(f'{craft.name} has no rudder (position actuator)')
    return (named or pos)[0], (vel[0] if vel else None)


def fit_n3(craft, U0: float, K: float, delta: float = math.radians(5.0), n_shaft=None,
           t_end: float = 1200.0, dt: float = 1.0) -> float:
    """Cubic coefficient n3 of (13.573) from a steady turn of the nonlinear craft.

    The craft turns with rudder ``delta`` (shaft held at ``n_shaft``) until steady; with the
    steady rate r_ss, K delta = n3 r_ss^3 + r_ss gives n3. A small rudder angle fits the
    course-keeping and course-changing range (the speed loss of a hard turn is not in the
    model).
    """
    i_rud, i_shaft = craft_actuators(craft)
    x = craft.initial_state(np.zeros(6), np.array([U0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    u = np.zeros(len(craft.actuators))
    u[i_rud] = delta
    if i_shaft is not None:
        u[i_shaft] = n_shaft if n_shaft is not None else craft.trim_shaft_speed(U0)
    zero3, zero6 = np.zeros(3), np.zeros(6)
    for _ in range(int(t_end / dt)):
        x = rk4(craft, x, u, zero3, zero6, dt)
    r = float(craft.nu(x)[5])
    if abs(r) < 1e-9 or abs(K * delta) <= abs(r) or np.sign(r) != np.sign(K * delta):
        return 0.0
    return float((K * delta - r) / r ** 3)


def heading_model(craft, U0: float, n3: float | None = None) -> HeadingModel:
    """Control model of ``craft`` at speed U0: Nomoto K, T and the sway-yaw A, b.

    A craft with ``steering_model(U0)`` (an underwater vehicle: (13.605)) gives A, b itself
    and n3 defaults to 0; otherwise :func:`marine_gnc.models.nomoto.identify` (4-DOF ship,
    roll residualized) and n3 by :func:`fit_n3` unless given.
    """
    if hasattr(craft, 'steering_model'):
        A, b = craft.steering_model(U0)
        K, T1, T2, T3 = second_order(A, b)
        return HeadingModel(K=K, T=T1 + T2 - T3, n3=0.0 if n3 is None else n3, U=U0,
                            L=float(craft.L), A=A, b=b)
    nm = identify(craft, U0)
    if n3 is None:
        n3 = fit_n3(craft, U0, nm.K)
    return HeadingModel(K=nm.K, T=nm.T, n3=n3, U=U0, L=float(craft.L), A=nm.A, b=nm.b)


# ----------------------------------------------------------------------------- design context
class AutopilotDesign:
    """What the autopilot's laws are built from: the craft, its design speed and the control
    model identified there (the ``context`` of ``from_params(context, values)`` of
    :data:`marine_gnc.control.heading.base.HEADING_LAWS` and
    :data:`marine_gnc.control.depth.DEPTH_LAWS`).

    Parameters
    ----------
    craft : Craft
        A rudder-steered craft (:func:`marine_gnc.models.craft.load_craft`).
    design_speed : float
        Speed (m/s) the control model is identified at.
    vessel_name : str, optional
        Name of the craft file, for messages (default ``craft.name``).

    Attributes
    ----------
    i_rud, i_shaft, i_thrust, i_plane : int or None
        Indices in ``craft.actuators`` of the rudder, the shaft (``velocity``), the thrust
        input (``effort``, Theorem 13.2) and the stern plane (a second ``position``
        actuator of a craft with a pitch-depth model: the depth mode).
    rudder_limit, rudder_rate_limit : float
        Servo magnitude (rad) and rate (rad/s, at most 10) limits of the rudder.
    wn0 : float
        Default bandwidth max(0.05, 1/T) (rad/s) of the laws' :attr:`HeadingLaw.BANDWIDTH`
        gains; 0.05 for a craft without a Nomoto model (thrust and rudder, CS2).
    identified : HeadingModel or None
        The control model of :func:`heading_model` at ``design_speed``.
    """

    def __init__(self, craft, design_speed: float, vessel_name: str | None = None):
        self.craft = craft
        self.vessel_name = craft.name if vessel_name is None else vessel_name
        self.design_speed = design_speed
        self.i_rud, self.i_shaft = craft_actuators(craft)
        # thrust input (effort) of a thrust-and-rudder craft: los_backstepping (13.543)
        self.i_thrust = next((i for i, a in enumerate(craft.actuators)
                              if a.field == 'effort'), None)
        rud = craft.actuators[self.i_rud]
        self.rudder_name = rud.name
        self.rudder_limit = min(abs(rud.min), abs(rud.max))
        self.rudder_rate_limit = float(min(rud.rate_max, 10.0))
        planes = [i for i, a in enumerate(craft.actuators)
                  if a.field == 'position' and i != self.i_rud]
        self.i_plane = planes[0] if planes and hasattr(craft, 'pitch_depth_model') else None
        self._model_cache: dict = {}
        try:
            self._model_cache['identified'] = heading_model(craft, design_speed)
            self.wn0 = max(0.05, round(1.0 / self._model_cache['identified'].T, 3))
        except AttributeError:      # no shaft to trim: a thrust-and-rudder craft (CS2)
            self.wn0 = 0.05

    @property
    def identified(self) -> HeadingModel | None:
        return self._model_cache.get('identified')

    def model(self, values: dict) -> HeadingModel:
        """Control model: identified values, overridden by non-default ``model.*`` values."""
        key = tuple(values[s.name] for s in MODEL_PARAMS)
        if key in self._model_cache:
            return self._model_cache[key]
        base = self._model_cache.get('identified')
        if base is None:
            raise ValueError(f'no Nomoto model for {self.vessel_name} (a thrust-and-rudder '
                             'craft): use law los_backstepping')
        K = values['model.K'] if values['model.K'] != 0.0 else base.K
        T = values['model.T'] if values['model.T'] > 0.0 else base.T
        n3 = values['model.n3'] if values['model.n3'] >= 0.0 else base.n3
        model = HeadingModel(K=K, T=T, n3=n3, U=base.U, L=base.L, A=base.A, b=base.b)
        self._model_cache[key] = model
        return model

    def heading_specs(self) -> list[ParamSpec]:
        """Every heading law's parameters (:meth:`Registry.specs` order) with this craft's
        defaults: the servo limits for ``delta_max``/``delta_rate_max`` and :attr:`wn0` for
        the bandwidth gains."""
        wn0_names = {n for _, cls in HEADING_LAWS.items() for n in getattr(cls, 'BANDWIDTH', ())}
        lim, rate = float(self.rudder_limit), self.rudder_rate_limit
        out = []
        for s in HEADING_LAWS.specs():
            if s.name in wn0_names:
                s = replace(s, default=self.wn0)
            elif s.name == 'delta_max':
                s = replace(s, default=lim, hi=lim)
            elif s.name == 'delta_rate_max':
                s = replace(s, default=rate, hi=rate)
            out.append(s)
        return out
