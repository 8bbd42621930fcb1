"""Analysis of a recorded run from its bag: the figures of ``summary.json``, plots, a report.

No ROS here: the bag is read with rosbags (:mod:`marine_gnc.bags`). The ``scenario`` runner
computes its summary with :func:`summarize` from the bag it has just written, and the
``analyze`` command runs the same code on any bag, so both give the same numbers.

What a run needs beyond its messages (duration, pass criteria, setpoint timeline, wave
period, GNSS dropout, datum, vessel) is a :class:`RunInfo`, which the runner stores as JSON
in the bag's ``custom_data`` (key :data:`RUN_INFO_KEY`). A bag without it (recorded with
``bag_recorder``) is analysed with defaults: no pass criteria (figures only, see
:func:`has_criteria`), setpoints from ``dp/setpoint`` (or given explicitly; a missing one
is reported by :func:`setpoint_warnings`), the last 200 s of the bag as window, never
starting before the bag's first message (:func:`clip_window`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import importlib
import importlib.util
import json
import math
from pathlib import Path

import numpy as np

from marine_gnc.metrics import dp as metrics
from marine_gnc.bags import BagReader
from marine_gnc.core.frames import navsat_to_ned, odom_eta, stamp_to_sec
from marine_gnc.core.kinematics import Rz, quat_to_euler, ssa
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.names import (
    ACTUATOR_COMMAND, AUTOPILOT_HEADING, CROSS_TRACK_ERROR, DEFAULT_DATUM,
    DP_SETPOINT, GNSS, GT_ODOM, IMU, STATE_ODOM, WAYPOINTS)
from marine_gnc.runs.scenario import Record, evaluate, plot

RUN_INFO_KEY = 'marine_gnc.run_info'

#: Keys of a run's ``criteria`` that configure the evaluation rather than judge it.
CRITERIA_SETTINGS = ('window', 'observer_start', 'reconverge_time')
#: Length of the default evaluation window of a bag without run info (s), as the runner's.
DEFAULT_WINDOW = 200.0


@dataclass
class RunInfo:
    """What a run's evaluation needs besides its messages (duck-types a Scenario)."""

    name: str = 'bag'
    description: str = ''
    duration: float = 0.0
    criteria: dict = field(default_factory=dict)
    setpoints: list = field(default_factory=list)    # [(t, [N, E, psi])]
    wave_period: float = 9.0
    dropout: list | None = None                       # [start, end] or None
    datum: list = field(default_factory=lambda: list(DEFAULT_DATUM))
    vessel: str = 'supply_vessel'

    def setpoint_at(self, t: np.ndarray, initial: np.ndarray) -> np.ndarray:
        """The DP setpoint at each time in ``t`` (as Scenario.setpoint_at)."""
        out = np.tile(np.asarray(initial, dtype=float), (len(t), 1))
        for ts, sp in sorted(self.setpoints, key=lambda e: e[0]):
            out[np.asarray(t) >= ts] = np.asarray(sp, dtype=float)
        return out

    def to_json(self) -> str:
        """Exact JSON (floats round-trip through repr)."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> 'RunInfo':
        """Inverse of :meth:`to_json`."""
        d = json.loads(text)
        d['setpoints'] = [(float(t), list(sp)) for t, sp in d.get('setpoints', [])]
        return cls(**d)

    @classmethod
    def from_scenario(cls, sc, wave_period: float, dropout, datum, vessel: str) -> 'RunInfo':
        """The run info of a :class:`marine_gnc.runs.scenario.Scenario`."""
        return cls(name=sc.name, description=sc.description, duration=float(sc.duration),
                   criteria=dict(sc.criteria),
                   setpoints=[(float(ev.t), [float(x) for x in ev.setpoint])
                              for ev in sc.timeline if ev.setpoint is not None],
                   wave_period=float(wave_period),
                   dropout=list(dropout) if dropout is not None else None,
                   datum=[float(datum[0]), float(datum[1])], vessel=vessel)


# --------------------------------------------------------------------------- conversions
def _stamp(msg) -> float:
    return stamp_to_sec(msg.header.stamp)


def navsat_ne(msg, lat0: float, lon0: float) -> np.ndarray:
    """North, East of a NavSatFix (degrees) about a datum (radians); ValueError if no fix."""
    return navsat_to_ned(msg, lat0, lon0)[:2]


# --------------------------------------------------------------------------- reading
@dataclass
class BagRun:
    """Everything read from a bag: the Record of the DP evaluation and extra series."""

    info: RunInfo
    rec: Record
    counts: dict
    corrupt: dict
    topics: dict
    series: dict = field(default_factory=dict)   # topic -> (t array, values array)
    #: stamp (s) of the first message used (the bag's start in the figures' time)
    t_first: float = math.nan
    #: the bag had the run info of a scenario (False: recorded by hand, defaults used)
    from_run_info: bool = True
    #: how the setpoints of dp/setpoint were put on the run's time line ('' when none)
    setpoint_note: str = ''


def run_info(reader: BagReader, **overrides) -> RunInfo:
    """The bag's RunInfo (custom_data), else defaults from the bag; ``overrides`` win."""
    text = reader.custom_data.get(RUN_INFO_KEY)
    info = RunInfo.from_json(text) if text else None
    if info is None:
        info = RunInfo(name=reader.path.name)
        info.setpoints = [(stamp, sp) for stamp, _, sp in setpoint_messages(reader)]
        # set from the last message stamp when the run is read (bag time may be wall time
        # while the stamps are simulated time)
        info.duration = math.inf
    for k, v in overrides.items():
        if v is not None:
            setattr(info, k, v)
    return info


#: the topics a run is read from, relative to the bag's namespace (the reader finds them as
#: every bag now has them, absolute, and as older scenario bags had them, relative)
RUN_TOPICS = [GT_ODOM, STATE_ODOM, GNSS, IMU, ACTUATOR_COMMAND, CROSS_TRACK_ERROR, WAYPOINTS,
              AUTOPILOT_HEADING]


def setpoint_messages(reader: BagReader) -> list[tuple[float, float, list]]:
    """(stamp s, bag receive time s, [N, E, psi]) of every ``dp/setpoint`` in the bag."""
    out = []
    for _, t_ns, m in reader.messages([DP_SETPOINT]):
        q = m.pose.orientation
        psi = ssa(quat_to_euler(q.x, q.y, q.z, q.w)[2])
        out.append((_stamp(m), t_ns * 1e-9, [m.pose.position.x, m.pose.position.y, psi]))
    return out


#: how far outside the run's first and last stamp a setpoint's time still counts as on the
#: run's time line (s)
TIME_LINE_MARGIN = 1.0


def match_setpoints(messages: list, t0: float, t1: float,
                    margin: float = TIME_LINE_MARGIN) -> tuple[list, str]:
    """The setpoints [(t, sp)] of ``dp/setpoint`` messages on the run's time line
    [``t0``, ``t1``] (the stamps of its ground truth and estimates), and a note saying
    which time each got.

    A non-zero stamp on the time line (within ``margin``) is used. Otherwise (stamp 0, as
    ``ros2 topic pub`` and ``setpoint`` send; a wall-clock stamp on a run in simulated
    time) the bag's receive time is used when that is on the time line (a recorder with
    the run's clock); else the stamp, and :func:`setpoint_warnings` says what follows.

    Parameters
    ----------
    messages : list
        (stamp s, receive time s, setpoint) as :func:`setpoint_messages` gives them.
    t0, t1 : float
        The run's first and last stamp (s).
    margin : float
        Tolerance of "on the time line" (s).
    """
    def on_line(t: float) -> bool:
        return t0 - margin <= t <= t1 + margin

    out, by_stamp, by_receive, off = [], 0, [], []
    for stamp, receive, sp in messages:
        if stamp != 0.0 and on_line(stamp):
            out.append((stamp, sp))
            by_stamp += 1
        elif on_line(receive):
            out.append((receive, sp))
            by_receive.append((stamp, receive))
        else:
            out.append((stamp, sp))
            off.append((stamp, receive))
    if not messages:
        return out, ''
    line = f'the run\'s time line {t0:.3f}-{t1:.3f} s'
    parts = []
    if by_stamp:
        parts.append(f'{by_stamp} by their stamps')
    if by_receive:
        st, rt = by_receive[0]
        parts.append(f'{len(by_receive)} by the bag\'s receive time (stamp {st:.3f} s not '
                     f'on {line}; received at {rt:.3f} s)')
    if off:
        st, rt = off[0]
        parts.append(f'{len(off)} by their stamps although neither stamp ({st:.3f} s) nor '
                     f'receive time ({rt:.3f} s) is on {line}')
    return out, f'{DP_SETPOINT}: {len(messages)} setpoint(s) timed ' + '; '.join(parts)


def read_run(path: Path | str, **overrides) -> BagRun:
    """Read a bag into a :class:`BagRun` (messages stamped after ``duration`` dropped).

    A bag without run info gets the window of the last :data:`DEFAULT_WINDOW` s of the bag,
    starting no earlier than its first message, and its ``dp/setpoint`` messages put on the
    run's time line by :func:`match_setpoints` (unless ``setpoints`` are given)."""
    with BagReader(path) as reader:
        had_info = bool(reader.custom_data.get(RUN_INFO_KEY))
        info = run_info(reader, **overrides)
        sps = setpoint_messages(reader) if not had_info and \
            overrides.get('setpoints') is None else None
        run = run_from_messages(info, ((reader.relative(t), t_ns, m) for t, t_ns, m in
                                       reader.messages(RUN_TOPICS)))
        run.corrupt, run.topics = dict(reader.corrupt), reader.topics()
    run.from_run_info = had_info
    if sps and math.isfinite(run.t_first):
        info.setpoints, run.setpoint_note = match_setpoints(sps, run.t_first, info.duration)
    if not had_info and 'window' not in info.criteria and math.isfinite(run.t_first):
        info.criteria['window'] = [max(run.t_first, info.duration - DEFAULT_WINDOW),
                                   info.duration]
    return run


def has_criteria(info: RunInfo) -> bool:
    """True when the run has pass criteria (not only evaluation settings such as the
    window): a scenario's run. A bag recorded by hand has none, and its analysis gives
    figures without a verdict."""
    return any(k not in CRITERIA_SETTINGS for k in info.criteria)


def clip_window(run: BagRun) -> str | None:
    """Move the evaluation window's start to the bag's first message when it lies before
    it (a default window of a short run, or a window given by hand); the note saying so,
    or None. The figures do not change (no sample lies before the bag); the window
    reported then says which samples they are over."""
    win = run.info.criteria.get('window')
    if win is None or not math.isfinite(run.t_first) or win[0] >= run.t_first:
        return None
    run.info.criteria['window'] = [run.t_first, max(run.t_first, float(win[1]))]
    return (f'window start {win[0]:.3f} s is before the bag\'s first message at '
            f'{run.t_first:.3f} s: window moved to {run.t_first:.3f}-'
            f'{run.info.criteria["window"][1]:.3f} s')


def setpoint_warnings(run: BagRun) -> list[str]:
    """Why the DP error figures of a run may be measured against the wrong setpoint.

    Without any setpoint (none on ``dp/setpoint`` in the bag, e.g. one published with
    ``--once`` before the recorder had discovered the topic, and none given) the errors
    are against the origin (0, 0, 0), as :func:`marine_gnc.runs.scenario.evaluate` takes
    it; likewise before the first setpoint when that comes after the window's start."""
    if not run.rec.gt_t:
        return []
    if not run.info.setpoints:
        return [f'no DP setpoint: none on {DP_SETPOINT} in the bag and none given '
                '(analyze --setpoint T N E PSI_DEG): the position and heading errors are '
                'measured against (0, 0, 0)']
    t0 = min(float(t) for t, _ in run.info.setpoints)
    start = run.info.criteria.get('window', [min(run.rec.gt_t)])[0]
    if t0 > max(start, min(run.rec.gt_t)):
        return [f'no DP setpoint before t = {t0:.3f} s (window from {start:.3f} s): the '
                'errors before it are measured against (0, 0, 0)']
    return []


def absent_reason(info: RunInfo, t_last: float | None = None):
    """``reason(path)`` for :func:`marine_gnc.core.jsonout.strict`: why a figure of the summary
    of a run with ``info`` is absent (NaN in memory, ``null`` in ``summary.json``)."""
    crit = info.criteria
    start = crit.get('observer_start', 60.0)
    win = crit.get('window', [info.duration - DEFAULT_WINDOW, info.duration])
    ends = f' (the run ends at {t_last:.1f} s)' if t_last is not None and \
        math.isfinite(t_last) else ''
    observer = (f'no state estimate at a ground-truth stamp at or after observer_start = '
                f'{start:g} s outside a GNSS dropout{ends}')
    by_key = {
        'dropout_max_error': 'no state estimate at a ground-truth stamp in the GNSS dropout',
        'after_dropout_max_error': 'no state estimate in the 60 s after the dropout\'s '
                                   'reconverge_time',
        'wf_power_ratio': 'no measurement power near the wave peak frequency'}

    def reason(path: tuple) -> str | None:
        keys = [k for k in path if isinstance(k, str)]
        if keys[:1] == ['criteria'] and len(keys) >= 2:
            keys = ['observer' if 'observer' in keys[1] or 'dropout' in keys[1] else 'dp',
                    keys[1]]
        for k in reversed(keys):
            if k in by_key:
                return by_key[k]
        if keys[:1] == ['observer']:
            return observer
        if keys[:1] == ['dp']:
            return (f'no ground-truth sample in the window {float(win[0]):.1f}-'
                    f'{float(win[1]):.1f} s{ends}')
        return None
    return reason


def verdict(run: BagRun, summary: dict) -> str:
    """PASS or FAIL of a run with criteria; for one without, that it has none."""
    if not has_criteria(run.info):
        return 'no pass criteria (figures only)'
    return 'PASS' if summary.get('pass') else 'FAIL'


def _vessel_layout(name: str) -> tuple:
    """The thruster layout and GNSS antenna position of vessel ``name``.

    Parameters
    ----------
    name : str
        The run's vessel (a vessel or craft file name).

    Returns
    -------
    layout : ThrusterLayout or None
        None for a craft file (rudder ship, AUV): not a thruster vessel.
    antenna : numpy.ndarray
        The antenna's position in BODY (m); zeros for a craft.
    """
    try:
        vessel = load_vessel(name)
        layout, antenna = vessel.layout, vessel.gnss_antenna
    except Exception:   # a craft file (rudder ship, AUV) is not a thruster vessel
        layout, antenna = None, np.zeros(3)
    return layout, antenna


class _RunSeries:
    """The series :func:`run_from_messages` collects, one message at a time (:meth:`add`),
    and the :class:`BagRun` made of them (:meth:`bag_run`).

    Parameters
    ----------
    info : RunInfo
        The run (``duration``: later messages are left out; ``datum`` of the fixes).
    layout : ThrusterLayout or None
        The vessel's thrusters (None: a craft, no thrust commands recorded).
    """

    def __init__(self, info: RunInfo, layout):
        self.info, self.layout = info, layout
        self.actuators: dict = {}
        self.roll: list = []
        self.rec = Record()
        self.counts: dict = {}
        self.series: dict = {}
        self.gnss: list = []
        self.t_last = 0.0
        self.t_first = math.inf

    def add(self, topic: str, t_ns: int, m) -> None:
        """Take one message (stamped after the duration: left out; one whose fields do not
        convert: counted, not used).

        Parameters
        ----------
        topic : str
            Its topic (a leading ``/`` dropped).
        t_ns : int
            Its bag time (ns), the time of a message without a header.
        m : object
            The message, or any object with its fields.
        """
        topic = topic.lstrip('/')
        t = _stamp(m) if hasattr(m, 'header') else t_ns * 1e-9
        if t > self.info.duration + 1e-6:
            return
        self.t_last = max(self.t_last, t)
        self.t_first = min(self.t_first, t)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        try:
            self._file(topic, t, m)
        except (ValueError, AttributeError):
            return

    def _file(self, topic: str, t: float, m) -> None:
        """Put message ``m`` of time ``t`` (s) into the series of its topic."""
        rec = self.rec
        if topic == GT_ODOM:
            eta = odom_eta(m)
            rec.gt_t.append(t)
            rec.gt_eta.append(eta)
        elif topic == STATE_ODOM:
            eta = odom_eta(m)
            rec.est_t.append(t)
            rec.est_eta.append(eta)
        elif topic == GNSS:
            self.gnss.append((t, navsat_ne(m, *self.info.datum)))
        elif topic == IMU:
            q = m.orientation
            phi, _, psi = quat_to_euler(q.x, q.y, q.z, q.w)
            rec.imu_t.append(t)
            rec.imu_psi.append(psi)
            self.roll.append((t, phi, m.angular_velocity.x, m.linear_acceleration.z))
        elif topic == ACTUATOR_COMMAND:
            self._file_command(t, m)
        elif topic == WAYPOINTS:
            self.series[WAYPOINTS] = np.array([[p.pose.position.x, p.pose.position.y]
                                               for p in m.poses])
        else:
            self.series.setdefault(topic, ([], []))
            self.series[topic][0].append(t)
            self.series[topic][1].append(float(m.data))

    def _file_command(self, t: float, m) -> None:
        """An ``actuators/command``: every actuator's angle (position) by name, and the
        thrust and angle per thruster of the vessel (when it names one of them)."""
        layout, rec, actuators = self.layout, self.rec, self.actuators
        for k, name in enumerate(m.name):
            if len(m.position) == len(m.name):
                actuators.setdefault(name, ([], []))
                actuators[name][0].append(t)
                actuators[name][1].append(m.position[k])
        if layout is None or not set(m.name) & set(layout.names):
            return      # not this vessel's thrusters (a rudder ship, say)
        th = np.zeros(layout.n)
        an = np.zeros(layout.n)
        for k, name in enumerate(m.name):
            try:
                i = layout.index(name)
            except KeyError:
                continue
            th[i] = m.effort[k] if len(m.effort) == len(m.name) else 0.0
            an[i] = m.position[k] if len(m.position) == len(m.name) else 0.0
        rec.cmd_t.append(t)
        rec.cmd_thrust.append(th)
        rec.cmd_angle.append(an)

    def _gnss_at_co(self, antenna: np.ndarray) -> None:
        """The GNSS fixes into the record, the antenna moved to the CO.

        Parameters
        ----------
        antenna : numpy.ndarray
            The antenna's position in BODY (m).
        """
        rec = self.rec
        # The GNSS antenna moved to the CO with the last measured heading at or before the
        # fix, so measurement and estimate describe the same point (y = eta + eta_w + noise).
        # Keyed by stamp, not arrival, so the figure does not depend on message order.
        order = np.argsort(rec.imu_t, kind='stable')
        imu_t = np.asarray(rec.imu_t)[order]
        for t, ne in self.gnss:
            k = int(np.searchsorted(imu_t, t, side='right')) - 1
            psi = rec.imu_psi[order[k]] if k >= 0 else 0.0
            rec.gnss_t.append(t)
            rec.gnss_ne.append(ne - Rz(psi)[:2, :2] @ antenna[:2])

    def bag_run(self, antenna: np.ndarray) -> BagRun:
        """The run of the messages taken (an unknown duration becomes the last stamp).

        Parameters
        ----------
        antenna : numpy.ndarray
            The antenna's position in BODY (m), for the fixes.

        Returns
        -------
        BagRun
            Its ``layout`` set; the extra series as arrays.
        """
        self._gnss_at_co(antenna)
        info, series = self.info, self.series
        if not math.isfinite(info.duration):
            info.duration = self.t_last
        series['actuator_angles'] = {k: (np.asarray(v[0]), np.asarray(v[1]))
                                     for k, v in self.actuators.items()}
        if self.roll:
            series['roll'] = np.asarray(self.roll)      # rows t, phi, p, a_z
        for k, v in list(series.items()):
            if isinstance(v, tuple):
                series[k] = (np.asarray(v[0]), np.asarray(v[1]))
        run = BagRun(info, self.rec, self.counts, {}, {}, series,
                     t_first=self.t_first if math.isfinite(self.t_first) else math.nan)
        run.layout = self.layout
        return run


def run_from_messages(info: RunInfo, messages) -> BagRun:
    """A :class:`BagRun` from (topic, t_ns, message) triples in bag order: a bag's, or the
    message views of an in-process run (:meth:`marine_gnc.runs.dp_stack.Trace.messages`);
    any object with the messages' fields will do."""
    layout, antenna = _vessel_layout(info.vessel)
    series = _RunSeries(info, layout)
    for topic, t_ns, m in messages:
        series.add(topic, t_ns, m)
    return series.bag_run(antenna)


# --------------------------------------------------------------------------- figures
def actuator_figures(rec: Record, layout) -> dict:
    """Thrust and power per actuator from ``actuators/command``.

    Power is given as a fraction of the actuator's rated power with the propeller law
    P ~ n^3, T ~ n|n| (so P/P_max = (|T|/T_max)^1.5): no open-water data (K_Q) is in the
    vessel file, and the fraction is what a power-management comparison needs.
    """
    a = rec.arrays()
    out: dict = {}
    if a['cmd_t'].size == 0:
        return out
    dt = np.diff(a['cmd_t'], append=a['cmd_t'][-1])
    span = float(a['cmd_t'][-1] - a['cmd_t'][0]) or 1.0
    for i, name in enumerate(layout.names):
        T = np.abs(a['cmd_thrust'][:, i])
        tmax = layout.thrusters[i].max_thrust
        p = (T / tmax) ** 1.5
        out[name] = {'thrust_mean_kN': float(T.mean() / 1e3),
                     'thrust_max_kN': float(T.max() / 1e3),
                     'thrust_rms_kN': float(math.sqrt(np.mean(T ** 2)) / 1e3),
                     'power_mean_fraction': float(np.sum(p * dt) / span),
                     'power_max_fraction': float(p.max())}
    return out


def cross_track_figures(series: dict, rec: Record) -> dict | None:
    """Cross-track error statistics, overall and per leg.

    A sample belongs to leg k (waypoint k to k+1 of the last ``guidance/waypoints``) from
    the moment the vessel's along-track distance on leg k-1 exceeds that leg's length
    (the switching of a LOS guidance without circle of acceptance); without waypoints,
    one leg.
    """
    if CROSS_TRACK_ERROR not in series:
        return None
    t, e = series[CROSS_TRACK_ERROR]
    leg = np.zeros(t.size, dtype=int)
    wp = series.get(WAYPOINTS)
    a = rec.arrays()
    pos_t, pos = (a['est_t'], a['est_eta']) if a['est_t'].size else (a['gt_t'], a['gt_eta'])
    if wp is not None and len(wp) >= 2 and pos_t.size:
        k = 0
        for j, tj in enumerate(t):
            p = np.array([np.interp(tj, pos_t, pos[:, 0]), np.interp(tj, pos_t, pos[:, 1])])
            while k < len(wp) - 2:
                d = wp[k + 1] - wp[k]
                length = float(np.hypot(*d))
                if length > 0 and float((p - wp[k]) @ d) / length < length:
                    break
                k += 1
            leg[j] = k
    legs = {}
    for k in np.unique(leg):
        ek = e[leg == k]
        legs[int(k)] = {'rms': metrics.rms(ek), 'max_abs': float(np.abs(ek).max()),
                        'p95_abs': metrics.percentile(np.abs(ek), 95), 'samples': int(ek.size)}
    return {'rms': metrics.rms(e), 'max_abs': float(np.abs(e).max()), 'legs': legs}


def _optional(module: str, func: str):
    """A function of a module another issue provides, or None when it is not there yet."""
    try:
        return getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError):
        return None


def _heading(run: BagRun) -> tuple[np.ndarray, np.ndarray]:
    a = run.rec.arrays()
    if a['est_t'].size:
        return a['est_t'], a['est_eta'][:, 2]
    if a['gt_t'].size:
        return a['gt_t'], a['gt_eta'][:, 2]
    return a['imu_t'], a['imu_psi']


def autopilot_figures(run: BagRun, notes: list) -> dict | None:
    """Figures of the last heading step on ``autopilot/heading`` (Fossen 13.2 criteria via
    :func:`marine_gnc.metrics.autopilot.step_metrics`: overshoot, settling, IAE, rudder RMS
    and rate, Koyama (13.81)), with the rudder angle of the first actuator named ``*rudder*``
    (zero without one)."""
    fn = _optional('marine_gnc.metrics.autopilot', 'step_metrics')
    if fn is None:
        notes.append('autopilot topics present; marine_gnc.metrics.autopilot not available: '
                     'skipped')
        return None
    ts, sp = run.series[AUTOPILOT_HEADING]
    t, psi = _heading(run)
    if t.size < 2 or ts.size == 0:
        notes.append('autopilot: no heading samples: skipped')
        return None
    change = [i for i in range(len(sp)) if i == 0 or ssa(sp[i] - sp[i - 1]) != 0.0]
    i = change[-1]
    t_step, psi_final = float(ts[i]), float(sp[i])
    psi0 = float(sp[i - 1]) if i > 0 else float(np.interp(t_step, t, np.unwrap(psi)))
    keep = t >= t_step
    rud = next((v for k, v in run.series.get('actuator_angles', {}).items()
                if 'rudder' in k), None)
    delta = np.interp(t[keep], *rud) if rud is not None else np.zeros(int(keep.sum()))
    try:
        m = fn(t[keep], psi[keep], delta, psi0, psi_final, t_step=t_step)
    except ValueError as exc:
        notes.append(f'autopilot: {exc}: skipped')
        return None
    out = m.as_dict()
    out.update({'t_step': t_step, 'psi0_deg': math.degrees(psi0),
                'psi_final_deg': math.degrees(psi_final),
                'rudder': 'none (zero)' if rud is None else
                next(k for k in run.series['actuator_angles'] if 'rudder' in k)})
    return out


def seakeeping_figures(run: BagRun, notes: list, baseline: BagRun | None) -> dict | None:
    """Roll and heave figures from ``imu/data`` (Section 13.1.5).

    Roll RMS and roll-rate standard deviation, the kinds of work of Table 13.2 the roll
    permits, the roll reduction (13.135) against a ``baseline`` run, and the
    O'Hanlon-McCauley MSI (13.148) from the RMS of the heave acceleration (IMU z, mean
    removed) at its spectral peak as encounter frequency (when that lies in 0.1-0.63 Hz).
    """
    sk = importlib.util.find_spec('marine_gnc.metrics.seakeeping')
    if sk is None:
        notes.append('roll reduction / MSI: marine_gnc.metrics.seakeeping not available: skipped')
        return None
    sk = importlib.import_module('marine_gnc.metrics.seakeeping')
    r = run.series.get('roll')
    if r is None or len(r) < 16 or float(np.std(r[:, 1])) == 0.0:
        notes.append('roll reduction / MSI: no roll motion in imu/data: skipped')
        return None
    out = {'roll_rms_deg': math.degrees(sk.rms(r[:, 1])),
           'roll_rate_std_deg_s': math.degrees(float(np.std(r[:, 2])))}
    out['operability'] = sk.operability(roll_rms=sk.rms(r[:, 1]))
    if baseline is not None and baseline.series.get('roll') is not None:
        s_ap, s_rrd, red = sk.roll_reduction_from_series(baseline.series['roll'][:, 2],
                                                         r[:, 2])
        out['roll_reduction_pct'] = red
        out['baseline_roll_rate_std_deg_s'] = math.degrees(s_ap)
    az = r[:, 3] - np.mean(r[:, 3])
    a_rms = float(np.sqrt(np.mean(az ** 2)))
    if a_rms > 0:
        fs = 1.0 / float(np.median(np.diff(r[:, 0])))
        spec = np.abs(np.fft.rfft(az)) ** 2
        freq = np.fft.rfftfreq(az.size, 1.0 / fs)
        w_e = 2.0 * math.pi * float(freq[1:][np.argmax(spec[1:])])
        out['heave_acc_rms'] = a_rms
        out['encounter_frequency'] = w_e
        if 0.1 < w_e / (2 * math.pi) <= 0.63:
            out['msi_pct'] = float(sk.hm_msi(a_rms, w_e))
        else:
            notes.append(f'MSI: heave peak {w_e:.2f} rad/s outside 0.63-3.96 rad/s: skipped')
    return out


def summarize(run: BagRun, baseline: BagRun | None = None) -> dict:
    """The run's figures (the fields ``scenario`` writes to ``summary.json``) plus extras
    when their topics are in the bag; ``baseline`` (a run without roll damping) gives the
    roll reduction."""
    info = run.info
    out = evaluate(info, run.rec, run.layout, info.wave_period,
                   tuple(info.dropout) if info.dropout else None)
    out['actuator_power'] = actuator_figures(run.rec, run.layout)
    ct = cross_track_figures(run.series, run.rec)
    if ct is not None:
        out['cross_track'] = ct
    notes: list = []
    if AUTOPILOT_HEADING in run.series:
        ap = autopilot_figures(run, notes)
        if ap is not None:
            out['autopilot'] = ap
    sk = seakeeping_figures(run, notes, baseline)
    if sk is not None:
        out['seakeeping'] = sk
    if run.corrupt:
        out['corrupt_messages'] = run.corrupt
    out['notes'] = notes
    return out


def write_report(run: BagRun, summary: dict, out: Path) -> list[Path]:
    """PNG plots and ``report.md`` into ``out``; returns the files written."""
    import matplotlib  # lazy: matplotlib only for the plots
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen

    out.mkdir(parents=True, exist_ok=True)
    files = [out / 'dp.png', out / 'power.png']
    plot(run.info, run.rec, run.layout, files[0], f'{run.info.name}: {run.info.description}')
    a = run.rec.arrays()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    if a['cmd_t'].size and run.layout is not None:
        for i, name in enumerate(run.layout.names):
            T = np.abs(a['cmd_thrust'][:, i])
            ax[0].plot(a['cmd_t'], T / 1e3, label=name)
            ax[1].plot(a['cmd_t'], 100 * (T / run.layout.thrusters[i].max_thrust) ** 1.5,
                       label=name)
    ax[0].set_title('|thrust| per actuator (kN)')
    ax[1].set_title('power per actuator (% of rated, P ~ T^1.5)')
    for x in ax:
        x.set_xlabel('t (s)')
        x.grid(True)
        if a['cmd_t'].size:
            x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(files[1], dpi=90)
    plt.close(fig)
    if 'cross_track' in summary:
        t, e = run.series[CROSS_TRACK_ERROR]
        fig, axc = plt.subplots(figsize=(8, 3.5))
        axc.plot(t, e)
        axc.set_title('cross-track error (m)')
        axc.set_xlabel('t (s)')
        axc.grid(True)
        fig.tight_layout()
        files.append(out / 'cross_track.png')
        fig.savefig(files[-1], dpi=90)
        plt.close(fig)
    files.append(out / 'report.md')
    files[-1].write_text(report_markdown(run, summary, [f.name for f in files[:-1]]),
                         encoding='utf-8')
    return files


def report_markdown(run: BagRun, s: dict, figures: list[str]) -> str:
    """The Markdown report of a run."""
    L = [f'# Run report: {run.info.name}', '', run.info.description, '',
         f'Duration {run.info.duration:.1f} s; verdict **{verdict(run, s)}**',
         '', '## Messages', '', '| topic | type | in bag | used |', '|---|---|---|---|']
    for topic, (typ, n) in sorted(run.topics.items()):
        L.append(f'| {topic} | {typ} | {n} | {run.counts.get(topic.lstrip("/"), 0)} |')
    if run.corrupt:
        L += ['', f'Corrupt messages skipped: {run.corrupt}']
    dp = s.get('dp')
    if dp:
        L += ['', f'## Station keeping (window {dp["window"][0]:.0f}-{dp["window"][1]:.0f} s)',
              '', '| figure | value |', '|---|---|']
        L += [f'| {k} | {v:.4g} |' for k, v in dp.items() if k != 'window']
    obs = s.get('observer')
    if obs:
        L += ['', '## Observer', '', '| figure | value |', '|---|---|']
        for k, v in obs.items():
            L.append(f'| {k} | {v:.4g} |' if isinstance(v, float) else f'| {k} | {v} |')
    if s.get('actuator_power'):
        L += ['', '## Thrust and power per actuator', '',
              '| actuator | mean kN | max kN | RMS kN | mean power % | max power % |',
              '|---|---|---|---|---|---|']
        for name, f in s['actuator_power'].items():
            L.append(f'| {name} | {f["thrust_mean_kN"]:.1f} | {f["thrust_max_kN"]:.1f} | '
                     f'{f["thrust_rms_kN"]:.1f} | {100 * f["power_mean_fraction"]:.1f} | '
                     f'{100 * f["power_max_fraction"]:.1f} |')
        if 'actuators' in s:
            L.append(f'\nLimit violations: {s["actuators"]}')
    if 'cross_track' in s:
        ct = s['cross_track']
        L += ['', '## Cross-track error', '', f'RMS {ct["rms"]:.3f} m, max {ct["max_abs"]:.3f} m',
              '', '| leg | RMS m | p95 m | max m | samples |', '|---|---|---|---|---|']
        for k, f in ct['legs'].items():
            L.append(f'| {k} | {f["rms"]:.3f} | {f["p95_abs"]:.3f} | {f["max_abs"]:.3f} | '
                     f'{f["samples"]} |')
    for key, title in (('autopilot', 'Heading autopilot (last heading step)'),
                       ('seakeeping', 'Seakeeping (Section 13.1.5)')):
        if key in s:
            L += ['', f'## {title}', '', '| figure | value |', '|---|---|']
            for k, v in s[key].items():
                L.append(f'| {k} | {v:.4g} |' if isinstance(v, float) else f'| {k} | {v} |')
    if s.get('criteria'):
        L += ['', '## Criteria', '', '| criterion | value | limit | pass |', '|---|---|---|---|']
        for k, c in s['criteria'].items():
            L.append(f'| {k} | {c["value"]:.4g} | {c["limit"]:.4g} | '
                     f'{"yes" if c["pass"] else "**no**"} |')
    for n in s.get('notes', []):
        L.append(f'\nNote: {n}')
    L += [''] + [f'![{f}]({f})' for f in figures] + ['']
    return '\n'.join(L)
