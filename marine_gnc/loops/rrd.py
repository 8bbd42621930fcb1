"""The RRD loop: heading keeping with rudder(-fin) roll damping (Fossen Section 13.1.5), no rclpy.

Every decision of the ``rrd_controller`` node (:mod:`marine_gnc.nodes.rrd_controller`) is made
here: the design (a law of :data:`marine_gnc.control.rrd.REGISTRY` chosen by ``mode`` and
``law``, checked with the frequency-separation filters (13.122)-(13.127) and the yaw integral,
re-designed live and swapped in bumplessly), one command per accepted IMU sample, the heading
setpoint (the first measured heading until ``autopilot/heading`` arrives), dead reckoning of
a missing heading, the roll-feedback switch ``rrd/enable`` and its suspension on bad roll data
(NaN/Inf, beyond ``roll_limit``, stale on the node clock) or low speed while heading control
goes on, and the ``/diagnostics`` status. The node converts messages and publishes what this
loop returns.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from marine_gnc.control import rrd
from marine_gnc.core.kinematics import ssa
from marine_gnc.loops.base import OK, WARN, Loop, Refused, Status
#: input topics (the names the refusal counters use)
from marine_gnc.core.names import AUTOPILOT_HEADING, IMU
from marine_gnc.core.params import ParamSpec

#: parameters of the design (a change re-designs the controller)
DESIGN_KEYS = ('law', 'mode', 'design_model', 'U0', 'Q', 'R', 'pole.omega_roll',
               'pole.zeta_roll', 'pole.yaw_poles', 'fin.Q', 'fin.R', 'T_l', 'T_h', 'Ki',
               'rudder_max', 'fin_max', 'ramp_time')
#: step assumed for the first IMU message (no previous stamp), s
FIRST_DT = 0.1

#: The loop's own parameters (after the design's, :func:`marine_gnc.control.rrd.design_specs`).
PARAMS = (
    ParamSpec('enabled', True, 'roll feedback at start (rrd/enable switches it live)',
              read_only=True),
    ParamSpec('roll_limit', math.radians(60.0),
              'a roll angle beyond +-roll_limit (rad) is taken as bad roll data', 'rad',
              lo=0.01, hi=math.pi),
    ParamSpec('roll_timeout', 1.0,
              'an IMU stamp older than this on the node clock (s) is stale', 's', lo=0.01,
              hi=1e4),
    ParamSpec('roll_recovery', 5.0, 'seconds of good roll data before roll feedback resumes',
              's', lo=0.0, hi=1e4),
    ParamSpec('min_speed', 2.0, 'below this speed (m/s) roll feedback is suspended (RRD '
              'needs speed)', 'm/s', lo=0.0, hi=30.0),
)


def node_specs(ship) -> tuple[ParamSpec, ...]:
    """Every parameter of ``rrd_controller`` for ``ship``, in the order it declares them: the
    design's (:func:`marine_gnc.control.rrd.design_specs`), then the loop's."""
    return (*rrd.design_specs(ship), *PARAMS)


def build(ship, v: dict) -> tuple[rrd.RollDampingController, tuple]:
    """(controller, design (A, Bu, G1, G2)) from parameter values; ValueError with the reason.

    The law is ``REGISTRY[law_name(mode, law)]``; every design is checked with the
    filters and the integrator, roll feedback on and off (:func:`rrd.check_stable`).
    """
    if not v['R'] > 0 or not v['fin.R'] > 0:
        raise ValueError('R must be positive definite (R > 0 and fin.R > 0)')
    law = rrd.REGISTRY[rrd.law_name(v['mode'], v['law'])].from_params(ship, v)
    rrd.check_stable(law.A, law.Bu, law.G1, v['T_l'], v['T_h'], law.Ki)
    ctl = rrd.RollDampingController(law.G1, law.G2, law.u_max, v['T_l'], v['T_h'], law.Ki,
                                    ramp_time=v['ramp_time'])
    return ctl, (law.A, law.Bu, law.G1, law.G2)


@dataclass
class RRDCommand:
    """One ``actuators/command``: the angles (rad, rudder first, then the fins) and the
    stamp ``t`` (s) of the IMU sample it answers.

    ``refused`` is set when the sample was refused (no usable heading or yaw rate) and
    ``u`` repeats the last command, so the lockstep goes on.
    """

    u: np.ndarray
    t: float
    refused: Refused | None = None


def _quiet(level: str, text: str) -> None:
    pass


class RRDLoop(Loop):
    """Heading keeping with roll damping on the container ship (Section 13.1.5).

    Parameters
    ----------
    ship : ContainerShip
        The craft the design models are made for.
    values : dict
        Parameter values by name (:func:`rrd.design_specs` and :data:`PARAMS`).

    Attributes
    ----------
    log : callable
        ``log(level, text)`` with level ``info``, ``warning`` or ``error``; the node sets
        its logger here.
    ctl : RollDampingController
        The running controller; ``design`` its (A, Bu, G1, G2).

    Raises
    ------
    ValueError
        A design that cannot be made or is unstable.
    """

    #: time-jump resets (:meth:`Loop.clear_time`)
    TIME_ATTRS = ('stamp_prev', 'good_since')
    CLOCK_ATTRS = ('imu_received',)

    def __init__(self, ship, values: dict):
        super().__init__()
        self.ship = ship
        self.values = dict(values)
        self.log: Callable[[str, str], None] = _quiet
        self.ctl, self.design = build(ship, {k: self.values[k] for k in DESIGN_KEYS})
        self._candidate = None
        self.rrd_enabled = bool(self.values['enabled'])
        self.psi_d: float | None = None
        self.psi: float | None = None
        self.v = 0.0
        self.speed: float | None = None
        self.stamp_prev: float | None = None
        self.fault = ''            # reason roll feedback is suspended ('' = none)
        self.fault_count = 0
        self.good_since: float | None = None
        self.last_cmd: np.ndarray | None = None
        self.imu_received: float | None = None

    # ------------------------------------------------------------------ design
    def validate(self, values: dict) -> str | None:
        """Reason to refuse the changed parameters ``values`` (merged with the current ones),
        or None; a new design is built and kept for :meth:`apply`."""
        if any(k in values for k in DESIGN_KEYS):
            v = {k: self.values[k] for k in DESIGN_KEYS}
            v.update({k: values[k] for k in DESIGN_KEYS if k in values})
            try:
                self._candidate = build(self.ship, v)
            except ValueError as exc:
                self._candidate = None
                return f'design refused: {exc}; running design kept'
        return None

    def apply(self, values: dict) -> None:
        """Take accepted changes; swap in the validated design bumplessly (the integrator
        and the course filter state carry over, the high pass restarts)."""
        self.values.update(values)
        if any(k in values for k in DESIGN_KEYS) and self._candidate is not None:
            old = self.ctl
            self.ctl, self.design = self._candidate
            self._candidate = None
            # bumpless: keep the integrator and the course filter state
            self.ctl.z = old.z
            if old.started and old.m == self.ctl.m:
                self.ctl.low = old.low.copy()
                self.ctl.started = True
                self.ctl._restart_high = True
            self.log('info', 'RRD design updated')

    # ------------------------------------------------------------------ inputs
    def on_heading(self, psi_d: float) -> None:
        """Heading setpoint (rad); a non-finite one is refused and the previous kept."""
        if not math.isfinite(psi_d):
            raise self.refuse(AUTOPILOT_HEADING, 'non-finite heading; previous kept')
        self.psi_d = float(ssa(psi_d))

    def on_odom(self, nu: np.ndarray) -> None:
        """Body velocity nu = [u, v, r] of a state: sway velocity v and speed U."""
        self.v = float(nu[1])
        self.speed = float(math.hypot(nu[0], nu[1]))

    def _roll_fault(self, phi: float, p: float, stamp_t: float, now: float) -> str:
        """Reason the roll data cannot be used now ('' when it can)."""
        if not (math.isfinite(phi) and math.isfinite(p)):
            return 'roll or roll rate is NaN/Inf'
        if abs(phi) > float(self.values['roll_limit']):
            return (f'|phi| = {math.degrees(abs(phi)):.1f} deg beyond roll_limit '
                    f'{math.degrees(self.values["roll_limit"]):.0f} deg')
        if now > 0.0 and now - stamp_t > float(self.values['roll_timeout']):
            return f'roll data stale ({now - stamp_t:.2f} s old)'
        return ''

    def on_imu(self, phi: float, p: float, psi: float, r: float, t: float,
               now: float) -> RRDCommand | None:
        """One control step per IMU sample (phi, p, psi, r; NaN where the sample has none)
        stamped ``t`` (s), at node-clock time ``now``.

        Returns the command stamped ``t`` (None only if the law gave a non-finite one).
        A sample without heading and yaw rate repeats the last command (``refused`` set).

        Raises
        ------
        Refused
            A zero or out-of-order stamp.
        """
        reason = self.stamps.check(IMU, t)
        if reason:
            raise self.refuse(IMU, reason)
        dt = FIRST_DT if self.stamp_prev is None else t - self.stamp_prev
        if not math.isfinite(psi):
            if self.psi is not None and math.isfinite(r):
                psi = float(ssa(self.psi + r * dt))      # dead-reckoned heading
            else:
                refused = self.refuse(IMU, 'no usable heading or yaw rate')
                self.stamps.accept(IMU, t)
                return self._repeat(t, refused)
        if not math.isfinite(r):
            r = 0.0 if self.psi is None or dt <= 0 else float(ssa(psi - self.psi)) / dt
        self.stamps.accept(IMU, t)
        self.imu_received = now
        self.stamp_prev = t
        self.psi = psi
        if self.psi_d is None:
            self.psi_d = psi
            self.log('info', f'no autopilot/heading yet: holding {math.degrees(psi):.1f} deg')
        self._update_fault(self._roll_fault(phi, p, t, now), t)
        roll_on = (self.rrd_enabled and not self.fault and self.speed is not None
                   and self.speed >= float(self.values['min_speed']))
        self.ctl.set_roll_enabled(roll_on)
        if not roll_on or not math.isfinite(phi + p):
            phi, p = 0.0, 0.0            # the roll part is off; keep NaN out of the state
        x = np.array([self.v, p, r, phi, psi])
        u = self.ctl.update(x, self.psi_d, max(dt, 0.0))
        return self._command(u, t)

    def _update_fault(self, reason: str, t: float) -> None:
        if reason:
            if not self.fault:
                self.fault_count += 1
                self.log('warning', f'roll feedback suspended: {reason}; heading control '
                         'continues')
            self.fault = reason
            self.good_since = None
        elif self.fault:
            if self.good_since is None:
                self.good_since = t
            if t - self.good_since >= float(self.values['roll_recovery']):
                self.log('info', 'roll data good again: roll feedback resumes')
                self.fault = ''
                self.good_since = None

    def _command(self, u: np.ndarray, t: float) -> RRDCommand | None:
        if not np.all(np.isfinite(u)):   # cannot happen with finite inputs; never publish NaN
            return None
        self.last_cmd = u.copy()
        return RRDCommand(u=u, t=t)

    def _repeat(self, t: float, refused: Refused) -> RRDCommand:
        """Repeat the last command with this stamp (lockstep goes on), or amidships."""
        u = self.last_cmd if self.last_cmd is not None else np.zeros(self.ctl.m)
        out = self._command(u, t)
        out.refused = refused
        return out

    # ------------------------------------------------------------------ switches
    def on_enable(self, on: bool) -> str:
        """``rrd/enable``: roll feedback (13.129) on or off (course keeping continues);
        the answer's message."""
        on = bool(on)
        changed = on != self.rrd_enabled
        self.rrd_enabled = on
        message = (f'roll feedback {"enabled" if on else "disabled"}'
                   + ('' if changed else ' (unchanged)'))
        if changed:
            self.log('info', message)
        return message

    def reset(self) -> str:
        """``~/reset``: clear the yaw integrator and the filters; the answer's message."""
        self.ctl.reset()
        return 'yaw integrator and filters cleared'

    # ------------------------------------------------------------------ status
    @property
    def roll_feedback_active(self) -> bool:
        """True when the last step used roll feedback."""
        return bool(self.ctl.roll_enabled)

    def status(self, now: float) -> Status:
        """OK running (roll feedback on/off); WARN roll feedback suspended, low speed or
        waiting for inputs."""
        u = self.last_cmd if self.last_cmd is not None else np.zeros(self.ctl.m)
        p = self.values
        values = {'mode': p['mode'], 'law': p['law'],
                  'design_model': p['design_model'], 'rrd_enabled': self.rrd_enabled,
                  'roll_feedback_active': self.roll_feedback_active,
                  'rudder_deg': f'{math.degrees(u[0]):.2f}',
                  'roll_faults': self.fault_count}
        if self.psi_d is not None:
            values['heading_setpoint_deg'] = f'{math.degrees(self.psi_d):.2f}'
        if self.psi is not None and self.psi_d is not None:
            values['heading_error_deg'] = f'{math.degrees(ssa(self.psi - self.psi_d)):.2f}'
        if self.speed is not None:
            values['speed'] = f'{self.speed:.2f}'
        if self.imu_received is None:
            return Status(WARN, 'waiting for imu/data', values)
        if self.fault:
            values['roll_fault'] = self.fault
            return Status(WARN, f'roll feedback suspended: {self.fault}; heading control only',
                          values)
        if self.rrd_enabled and self.speed is None:
            return Status(WARN, 'waiting for state/odom: roll feedback off', values)
        if self.rrd_enabled and self.speed < float(p['min_speed']):
            return Status(WARN, f'speed {self.speed:.1f} m/s below min_speed: roll feedback '
                          'off', values)
        state = 'on' if self.roll_feedback_active else 'off'
        return Status(OK, f'running ({p["mode"]}, roll feedback {state})', values)
