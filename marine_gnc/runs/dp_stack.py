"""The DP loop in one process: simulator, observer, DP controller and allocation loops.

:class:`DPStack` runs the four loop objects the ``simulator``, ``kalman_observer`` (or
``passive_observer``), ``dp_controller`` and ``allocation`` nodes run, wired as the
four-process lockstep run wires them, and passes every value through what the ROS interface
does to it (:mod:`marine_gnc.core.frames`: stamps rounded to the nanosecond, the GNSS fix through
latitude/longitude in degrees, headings through quaternions). A seeded run therefore gives the
same trajectory as the four-process lockstep run, bit for bit (``test/loops/test_dp_stack.py``
against the golden runs), at a fraction of the cost: no DDS, no processes.

One control period, in the order of the lockstep run: the plant steps to the period's end and
measures; timeline setpoints due at that time go to the controller (the scenario runner
publishes them on the period's ground truth); the fix and the IMU tick go to the observer;
each estimate (state, then bias, same stamp) goes to the controller; each tau goes to the
allocation, and its command to the plant, its commanded and achieved tau to the observer.

The loops are reached as attributes (``plant``, ``observer``, ``dp``, ``alloc``) so that a
fault harness can reach into them: trip a thruster, freeze a sensor, jump a fix.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable

import numpy as np

from marine_gnc.core import frames
from marine_gnc.core.config import ConfigError
from marine_gnc.loops import dp as dp_loop
from marine_gnc.loops.allocation import AllocationLoop
from marine_gnc.loops.base import Refused
from marine_gnc.loops.dp import DPControlLoop
from marine_gnc.loops.observer import ObserverLoop
from marine_gnc.loops.plant import make_plant_loop, PeriodOutput
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.names import (ACHIEVED_TAU, ACTUATOR_COMMAND, CONTROL_TAU, DEFAULT_DATUM,
                                   GNSS, GT_ODOM, IMU, STATE_ODOM)
from marine_gnc.core.params import defaults

#: observer node -> estimator of the observer registry
OBSERVERS = {'kalman_observer': 'kalman', 'passive_observer': 'passive'}


@dataclass
class Trace:
    """What a run published, one row per message (the columns of ``test/support/golden.py``).

    ``ground_truth``: t, x, y, z, quaternion x y z w, u, v, w, p, q, r (``ground_truth/odom``);
    ``command``: t, position..., velocity..., effort... (``actuators/command``); ``tau``:
    t, X, Y, Z, K, M, N (``control/tau``); ``state``: as ``ground_truth`` for ``state/odom``.
    The ``eta`` ... columns are the same run in the core's terms (true LF pose, estimate,
    reference, commanded and achieved tau, whether the heading was used).
    """

    ground_truth: list = field(default_factory=list)
    command: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    state: list = field(default_factory=list)
    gnss: list = field(default_factory=list)      # t, latitude deg, longitude deg, altitude
    imu: list = field(default_factory=list)       # t, quaternion x y z w, rates, accel

    def arrays(self) -> dict[str, np.ndarray]:
        """The message rows as arrays, keyed as the golden runs."""
        return {k: np.array(v) for k, v in vars(self).items()}

    def messages(self, names: list[str]):
        """(topic, t_ns, message view) of the run in stamp order, for
        :func:`marine_gnc.runs.analysis.run_from_messages`: objects with the fields of the
        ROS messages the nodes would have published (``names``: the actuators)."""
        out = []
        for row in self.ground_truth:
            out.append((_ns(row[0]), 0, GT_ODOM, _odom_view(row)))
        for row in self.state:
            out.append((_ns(row[0]), 1, STATE_ODOM, _odom_view(row)))
        for row in self.gnss:
            out.append((_ns(row[0]), 2, GNSS, SimpleNamespace(
                header=_header(row[0], frames.GNSS_LINK), status=SimpleNamespace(status=2),
                latitude=row[1], longitude=row[2], altitude=row[3])))
        for row in self.imu:
            out.append((_ns(row[0]), 3, IMU, SimpleNamespace(
                header=_header(row[0], frames.IMU_FRD), orientation=_xyzw(*row[1:5]),
                angular_velocity=_xyz(*row[5:8]), linear_acceleration=_xyz(*row[8:11]))))
        n = len(names)
        for row in self.command:
            out.append((_ns(row[0]), 4, ACTUATOR_COMMAND, SimpleNamespace(
                header=_header(row[0], ''), name=list(names), position=list(row[1:1 + n]),
                velocity=list(row[1 + n:1 + 2 * n]), effort=list(row[1 + 2 * n:1 + 3 * n]))))
        out.sort(key=lambda m: (m[0], m[1]))
        return [(topic, t_ns, msg) for t_ns, _, topic, msg in out]


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _header(t: float, frame_id: str):
    ns = _ns(t)
    return SimpleNamespace(stamp=SimpleNamespace(sec=ns // 1_000_000_000,
                                                 nanosec=ns % 1_000_000_000),
                           frame_id=frame_id)


def _xyz(x, y, z):
    return SimpleNamespace(x=x, y=y, z=z)


def _xyzw(x, y, z, w):
    return SimpleNamespace(x=x, y=y, z=z, w=w)


def _odom_view(row):
    return SimpleNamespace(
        header=_header(row[0], frames.MAP_NED), child_frame_id=frames.BASE_FRD,
        pose=SimpleNamespace(pose=SimpleNamespace(position=_xyz(*row[1:4]),
                                                  orientation=_xyzw(*row[4:8]))),
        twist=SimpleNamespace(twist=SimpleNamespace(linear=_xyz(*row[8:11]),
                                                    angular=_xyz(*row[11:14]))))


def _odom_row(t: float, eta: np.ndarray, nu: np.ndarray) -> tuple:
    n, e, psi = eta.tolist()            # (arrays of 3: one conversion, not six)
    u, v, r = nu.tolist()
    qx, qy, qz, qw = frames.quat_xyzw(0.0, 0.0, psi)
    return (t, n, e, 0.0, qx, qy, qz, qw, u, v, 0.0, 0.0, 0.0, r)


class DPStack:
    """simulator + observer + dp_controller + allocation as loop objects in one process.

    Parameters
    ----------
    nodes : dict
        Parameters per node, as the ``nodes`` section of a scenario: keys ``simulator``, one of
        ``kalman_observer`` / ``passive_observer``, ``dp_controller``, ``allocation``; values
        {parameter: value}. Missing parameters take the nodes' defaults.
    seed : int, optional
        The simulator's ``seed`` (overrides ``nodes['simulator']['seed']``).
    vessel : str
        Vessel YAML of every node.

    Raises
    ------
    ConfigError
        A refused parameter value or an unknown node (named).
    """

    def __init__(self, nodes: dict, seed: int | None = None, vessel: str = 'supply_vessel'):
        known = {'simulator', 'dp_controller', 'allocation', *OBSERVERS}
        unknown = set(nodes) - known
        if unknown:
            raise ConfigError('<nodes>', sorted(unknown)[0],
                              f'not a node of the DP stack; known: {sorted(known)}')
        observers = [n for n in OBSERVERS if n in nodes] or ['kalman_observer']
        if len(observers) > 1:
            raise ConfigError('<nodes>', observers[1], 'one observer only')
        self.observer_node = observers[0]
        self.vessel = load_vessel(vessel)
        sim = dict(nodes.get('simulator') or {})
        if seed is not None:
            sim['seed'] = int(seed)
        sim.pop('vessel', None)
        self.plant = make_plant_loop(vessel, sim, model=self.vessel)
        obs = dict(nodes.get(self.observer_node) or {})
        self.datum_obs = (obs.pop('datum_lat', DEFAULT_DATUM[0]),
                          obs.pop('datum_lon', DEFAULT_DATUM[1]))
        self.datum_sim = (self.plant.values.get('datum_lat', DEFAULT_DATUM[0]),
                          self.plant.values.get('datum_lon', DEFAULT_DATUM[1]))
        for k in ('vessel', 'use_sim_time'):
            obs.pop(k, None)
        try:
            self.observer = ObserverLoop(OBSERVERS[self.observer_node], self.vessel, obs)
        except ValueError as exc:
            raise ConfigError('<parameters>', self.observer_node, str(exc)) from exc
        self.dp = DPControlLoop(self.vessel, self._values(
            dp_loop.parameter_specs(self.vessel), nodes.get('dp_controller'),
            'dp_controller'))
        alloc = dict(nodes.get('allocation') or {})
        for k in ('vessel', 'use_sim_time'):
            alloc.pop(k, None)
        self.alloc = AllocationLoop(self.vessel, alloc, now=0.0)
        self.trace = Trace()
        self.record = True
        #: callables run at the end of each period's plant steps with (stack, t): timeline
        #: events (t: the period's stamp as the ROS runner reads it, ns * 1e-9)
        self.hooks: list[Callable[['DPStack', float], None]] = []
        self.setpoints: list[tuple[float, np.ndarray]] = []   # (stamp, eta_r), not yet sent
        self.refused: list[Refused] = []
        self.last_period: PeriodOutput | None = None

    @staticmethod
    def _values(specs, given: dict | None, node: str) -> dict:
        v = defaults(specs)
        for k, x in (given or {}).items():
            if k == 'use_sim_time':
                continue
            if k not in v:
                raise ConfigError('<parameters>', f'{node}.{k}', 'no such parameter')
            v[k] = x
        return v

    @property
    def t(self) -> float:
        """Simulated time (s)."""
        return self.plant.t

    def send_setpoint(self, eta_r, t: float) -> None:
        """A ``dp/setpoint`` stamped ``t`` (the controller schedules one stamped ahead)."""
        eta_r = np.asarray(eta_r, dtype=float)
        self.setpoints.append((t, eta_r))

    def set_parameters(self, node: str, params: dict) -> None:
        """Change parameters of one loop as ``ros2 param set`` changes them on its node
        (validated first; ConfigError naming the parameter when refused)."""
        loop = {'simulator': self.plant, self.observer_node: self.observer,
                'dp_controller': self.dp, 'allocation': self.alloc}.get(node)
        if loop is None:
            raise ConfigError('<timeline>', node, 'not a node of this stack')
        values = dict(loop.values)
        values.update(params)
        reason = loop.validate(values, set(params))
        if reason:
            raise ConfigError('<timeline>', node, reason)
        loop.apply(values, set(params))

    # ------------------------------------------------------------------ one period
    def period(self) -> PeriodOutput:
        """Run one control period (the plant's inner steps and every loop once)."""
        out = self.plant.step_period()
        self.last_period = out
        t_plant = out.t
        t = frames.stamp_wire(t_plant)
        t_msg = frames.sec_to_ns(t_plant) * 1e-9     # what the ROS runner reads off a stamp
        for hook in list(self.hooks):
            hook(self, t_msg)
        if self.record:
            self.trace.ground_truth.append(_odom_row(t, out.eta, out.nu))
        # setpoints published on this period's ground truth reach the controller before
        # the period's state (the runner sends them ahead of their stamp)
        for t_sp, eta_r in self.setpoints:
            x, y, z, w = frames.quat_xyzw(0.0, 0.0, float(eta_r[2]))
            eta_w = np.array([eta_r[0], eta_r[1], frames.attitude_xyzw(x, y, z, w)[2]])
            self.dp.on_setpoint(eta_w, frames.stamp_wire(t_sp))
        self.setpoints.clear()
        m = out.meas
        if self.record:
            self._record_sensors(t, out)
        estimates = []
        if m.gnss is not None:
            p = frames.fix_wire(m.gnss, out.gnss_altitude, *self.datum_sim) if \
                self.datum_sim == self.datum_obs else self._fix_other_datum(m.gnss, out)
            estimates += self._observe(self.observer.on_fix, p[:2], t)
        psi = frames.heading_wire(m.heading, *out.roll_pitch)
        estimates += self._observe(self.observer.on_imu, t, psi, t)
        for e in estimates:
            self._control(e, t)
        self._watchdogs(t)
        return out

    def _watchdogs(self, now: float) -> None:
        """The controller's and the allocation's watchdog timers (nothing in a healthy loop)."""
        zero = self.dp.on_watchdog(now)
        if zero is not None:
            self._allocate(now, np.asarray(zero, dtype=float), now)
        res = self.alloc.on_watchdog(now)
        if res is not None:
            self._command(res)

    def _record_sensors(self, t: float, out: PeriodOutput) -> None:
        m = out.meas
        if m.gnss is not None:
            lat, lon, alt = frames.ned_to_fix(m.gnss[0], m.gnss[1], out.gnss_altitude,
                                              *self.datum_sim)
            self.trace.gnss.append((t, lat, lon, alt))
        q = frames.quat_xyzw(out.roll_pitch[0], out.roll_pitch[1], float(m.heading))
        self.trace.imu.append((t,) + q + tuple(m.rates.tolist()) + tuple(m.accel.tolist()))

    def _fix_other_datum(self, ne, out) -> np.ndarray:
        lat, lon, alt = frames.ned_to_fix(ne[0], ne[1], out.gnss_altitude, *self.datum_sim)
        return frames.fix_to_ned(lat, lon, alt, *self.datum_obs)

    def _observe(self, fn, *args) -> list:
        try:
            return fn(*args)
        except Refused as exc:
            self.refused.append(exc)
            return []

    def _control(self, e, now: float) -> None:
        """One estimate through the controller and the allocation to the plant."""
        n, east, psi = e.eta.tolist()
        eta = np.array([n, east, frames.heading_wire(psi)])
        nu = np.array(e.nu, dtype=float)
        if self.record:
            self.trace.state.append(_odom_row(e.t, e.eta, nu))
        bias = np.array(e.bias, dtype=float)
        taus = self.dp.on_state(eta, nu, e.t, now) + self.dp.on_bias(bias, e.t, now)
        for t_tau, tau in taus:
            self._allocate(float(t_tau), np.asarray(tau, dtype=float), now)

    def _allocate(self, t_tau: float, tau: np.ndarray, now: float) -> None:
        X, Y, N = tau.tolist()
        row = (X, Y, 0.0, 0.0, 0.0, N)
        tau6 = np.array(row)
        if self.record:
            self.trace.tau.append((t_tau,) + row)
        try:
            res = self.alloc.on_tau(tau6, t_tau, now)
        except Refused as exc:
            self.refused.append(exc)
            res = None
        for e in self._observe(self.observer.on_tau, CONTROL_TAU, tau, t_tau):
            self._control(e, now)
        if res is not None:
            self._command(res)

    def _command(self, res) -> None:
        """An allocation output: the command to the plant, the achieved tau to the observer."""
        achieved = np.array(res.tau_achieved[:3], dtype=float)
        pos, vel, eff = res.position, res.velocity, res.effort
        if self.record:
            self.trace.command.append((res.t,) + tuple(pos) + tuple(vel) + tuple(eff))
        try:
            self.plant.command(res.names, pos, vel, eff, res.t)
        except Refused as exc:
            self.refused.append(exc)
        for e in self._observe(self.observer.on_tau, ACHIEVED_TAU, achieved, res.t):
            self._control(e, res.t)

    def run(self, t_end: float) -> Trace:
        """Run on to simulated time ``t_end`` (s); the trace so far."""
        n_end = int(round(t_end / self.plant.period))
        while int(round(self.plant.t / self.plant.period)) < n_end:
            self.period()
        return self.trace


#: Setpoints of a timeline are sent this long (simulated s) before their time, stamped with
#: their time, as the ROS ``scenario`` runner does.
SETPOINT_LEAD = 2.0


def scenario_stack(sc, overrides: dict | None = None) -> DPStack:
    """A :class:`DPStack` for a scenario (``marine_gnc.runs.scenario.Scenario``) with its timeline.

    ``overrides`` maps a node to parameter values (as the ROS runner's ``--set``). The
    timeline's setpoints go out :data:`SETPOINT_LEAD` early stamped with their time; its
    parameter changes are applied once the period stamped at their time has been measured,
    so the plant steps on from there with them (the ROS runner sends them through the
    parameter service at that moment, where they land a little later).
    """
    nodes = {}
    for node, p in sc.nodes.items():
        q = {k: v for k, v in p.items() if k != 'vessel'}
        if node == 'simulator':
            q.setdefault('lockstep', sc.lockstep)
            q.setdefault('real_time_factor', sc.real_time_factor)
            q.setdefault('seed', sc.seed)
        q.update((overrides or {}).get(node, {}))
        nodes[node] = q
    stack = DPStack(nodes, vessel=sc.vessel)
    events = sorted(sc.timeline, key=lambda e: e.t)
    fired: set = set()

    def timeline(st: DPStack, t: float) -> None:
        for i, ev in enumerate(events):
            if ev.setpoint is not None and t >= ev.t - SETPOINT_LEAD and (i, 'sp') not in fired:
                fired.add((i, 'sp'))
                st.send_setpoint(ev.setpoint, max(ev.t, t))
            if t >= ev.t and (i, 'set') not in fired:
                fired.add((i, 'set'))
                for node, params in ev.set.items():
                    st.set_parameters(node, params)
    stack.hooks.append(timeline)
    return stack
