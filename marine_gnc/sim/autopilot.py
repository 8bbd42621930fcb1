"""In-process closed-loop run of a heading law on the nonlinear craft (RK4, servo limits):
:func:`closed_loop` for a heading setpoint step, its samples :class:`ClosedLoopRun`. Used
by the autopilot tests and ``bench/autopilot_table.py``; pure numpy, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marine_gnc.control.heading.base import HeadingLaw
from marine_gnc.control.heading.design import craft_actuators
from marine_gnc.control.heading.speed import SpeedPI
from marine_gnc.control.reference import AutopilotReference
from marine_gnc.core.kinematics import ssa
from marine_gnc.models.craft import ActuatorServo, rk4


@dataclass
class ClosedLoopRun:
    """Samples of an in-process closed-loop run (SI, radians)."""

    t: np.ndarray
    psi: np.ndarray
    r: np.ndarray
    psi_d: np.ndarray
    delta: np.ndarray       # actual rudder (servo output)
    delta_c: np.ndarray     # commanded rudder
    u: np.ndarray           # surge speed
    n_c: np.ndarray         # shaft speed command


def closed_loop(craft, law: HeadingLaw, psi_ref: float, t_end: float, dt: float = 0.25,
                U0: float | None = None, reference: AutopilotReference | None = None,
                speed: SpeedPI | None = None, u_ref: float | None = None,
                tau_ext=None, v_c=None, switch: tuple[float, HeadingLaw] | None = None,
                psi0: float = 0.0, heading_noise: float = 0.0, rate_noise: float = 0.0,
                seed: int = 1) -> ClosedLoopRun:
    """Run ``law`` on the nonlinear ``craft`` (RK4, servo limits) for a heading setpoint step.

    The craft starts straight ahead at heading ``psi0`` and speed U0 (trim shaft speed). The
    reference model turns the setpoint ``psi_ref`` (given at t = 0) into psi_d, r_d,
    r_d_dot; ``speed`` (optional) holds ``u_ref``. ``tau_ext`` (6,) is a constant body load,
    ``v_c`` a constant NED current. ``switch = (t_s, law2)`` hands over to ``law2`` at t_s
    with :meth:`HeadingLaw.bumpless`. ``heading_noise``, ``rate_noise`` (rad, rad/s) add
    white measurement noise drawn from ``seed`` (the samples record the true heading).
    """
    U0 = float(craft.service_speed if U0 is None else U0)
    i_rud, i_shaft = craft_actuators(craft)
    x = craft.initial_state(np.array([0, 0, 0, 0, 0, psi0], dtype=float),
                            np.array([U0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    servo = ActuatorServo(craft.actuators)
    n0 = craft.trim_shaft_speed(U0) if i_shaft is not None else 0.0
    cmd = np.zeros(len(craft.actuators))
    if i_shaft is not None:
        cmd[i_shaft] = n0
        servo.u[i_shaft] = n0
    ref = reference or AutopilotReference()
    ref.reset(psi0)
    ref.set_setpoint(psi_ref)
    tau_ext = np.zeros(6) if tau_ext is None else np.asarray(tau_ext, dtype=float)
    v_c = np.zeros(3) if v_c is None else np.asarray(v_c, dtype=float)
    u_ref = U0 if u_ref is None else u_ref
    steps = int(round(t_end / dt))
    out = np.zeros((steps, 8))
    rng = np.random.default_rng(seed)
    for k in range(steps):
        t = k * dt
        if switch is not None and law is not switch[1] and t >= switch[0]:
            switch[1].bumpless(law.delta)
            law = switch[1]
        eta, nu = craft.eta(x), craft.nu(x)
        psi_d, r_d, r_d_dot = ref.update(dt)
        noise = rng.standard_normal(2) * (heading_noise, rate_noise)
        cmd[i_rud] = law.update(ssa(eta[5] + noise[0]), nu[5] + noise[1], psi_d, r_d, r_d_dot,
                                dt, v=nu[1])
        if speed is not None and i_shaft is not None:
            cmd[i_shaft] = speed.update(nu[0], u_ref, dt)
        out[k] = (t, eta[5], nu[5], psi_d, servo.u[i_rud], cmd[i_rud], nu[0],
                  cmd[i_shaft] if i_shaft is not None else 0.0)
        act = servo.step(cmd, dt)
        x = rk4(craft, x, act, v_c, tau_ext, dt)
    return ClosedLoopRun(*out.T)
