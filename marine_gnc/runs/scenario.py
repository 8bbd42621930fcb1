"""Scenarios: the YAML format, the evaluation of a run and its plot (no ROS here).

A scenario file (``config/scenarios/<name>.yaml``) names the nodes to start with their
parameters (each in its own process, or with ``composed: true`` all of them in one process on
one executor, as ``stack`` runs them), a timeline of setpoints and parameter changes in
simulated time, and pass criteria. With ``params: <use case>`` the nodes and their
parameters come from the use case's parameter file ``config/params/<use case>.yaml``, the
file its launch file starts the nodes with (:mod:`marine_gnc.runs.use_cases`); the
scenario's ``nodes`` then only add the run's own parameters (they win over the file). A
timeline entry publishes a DP ``setpoint``, an autopilot ``heading`` (rad), ``speed``
(m/s) or ``depth`` (m), or a ``route`` ([[N, E], ...], also given at the top level: sent
before time starts), and ``set``s node parameters. ``criteria.figures`` judges any figure of
the summary by its dotted path (``{cross_track.legs.2.rms: {max: 50.0}}``, ``min`` for a
lower bound; :func:`judge_figures`). :func:`evaluate` turns the recorded time series into
``summary.json`` figures; :mod:`marine_gnc.runs.analysis` calls it (and :func:`plot`) on the
series it reads from a run's bag, for the ``scenario`` runner and the ``analyze`` command
alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from marine_gnc.guidance.los import track_errors
from marine_gnc.metrics import dp as metrics
from marine_gnc.core.config import Section, load_yaml, resolve
from marine_gnc.core.kinematics import ssa
from marine_gnc.core.names import (ACTIVE_LEG, AUTOPILOT_DEPTH, AUTOPILOT_HEADING, AUTOPILOT_SPEED,
                                   GT_ODOM, WAYPOINTS)
from marine_gnc.runs import use_cases

KNOWN_NODES = ('simulator', 'kalman_observer', 'passive_observer', 'dp_controller', 'allocation',
               'autopilot', 'los_guidance', 'rrd_controller')
#: timeline values published to the autopilot (std_msgs/Float64): key -> topic
AUTOPILOT_SETPOINTS = {'heading': AUTOPILOT_HEADING, 'speed': AUTOPILOT_SPEED,
                       'depth': AUTOPILOT_DEPTH}


@dataclass
class Event:
    """One timeline entry: at ``t`` publish a DP setpoint and/or set node parameters."""

    t: float
    setpoint: np.ndarray | None = None
    set: dict = field(default_factory=dict)
    #: autopilot setpoints by key of AUTOPILOT_SETPOINTS (rad, m/s, m)
    autopilot: dict = field(default_factory=dict)
    #: a route [[N, E], ...] for guidance/waypoints
    route: list | None = None


@dataclass
class Scenario:
    """A parsed scenario file."""

    name: str
    path: Path
    description: str
    duration: float
    seed: int
    lockstep: bool
    real_time_factor: float
    vessel: str
    nodes: dict
    timeline: list
    criteria: dict
    #: run the nodes composed in one process (as ``stack``) instead of one process each
    composed: bool = False
    #: the use case whose parameter file the nodes get (``params:``), or ''
    use_case: str = ''
    #: its parameter file (None without a use case)
    params_file: Path | None = None
    #: the scenario's own parameters per node (``nodes`` holds them merged with the file's)
    own: dict = field(default_factory=dict)
    #: topic remaps per node ({node: {from: to}}, the use case's)
    remap: dict = field(default_factory=dict)
    #: the route sent before time starts ([[N, E], ...]) or None
    route: list | None = None
    #: criteria on summary figures by dotted path: {path: {'max': x} or {'min': x}}
    figure_criteria: dict = field(default_factory=dict)
    #: s on a leg of the route before its cross-track figures count
    settle: float = 60.0

    def setpoint_at(self, t: np.ndarray, initial: np.ndarray) -> np.ndarray:
        """The commanded DP setpoint at each time in ``t`` (rows [N, E, psi])."""
        out = np.tile(np.asarray(initial, dtype=float), (len(t), 1))
        for ev in sorted(self.timeline, key=lambda e: e.t):
            if ev.setpoint is not None:
                out[np.asarray(t) >= ev.t] = ev.setpoint
        return out


def _route(sec: Section, key: str) -> list:
    a = sec.raw(key)
    try:
        arr = np.array(a, dtype=float)
    except (TypeError, ValueError):
        raise sec.error(key, 'expected a list of [North, East] points') from None
    if arr.ndim != 2 or arr.shape[1] != 2 or not len(arr) or not np.all(np.isfinite(arr)):
        raise sec.error(key, 'expected a list of [North, East] points')
    return arr.tolist()


def load_scenario(name: str) -> Scenario:
    """Read and check a scenario file; errors name the file and key."""
    path = resolve('scenarios', name)
    root = Section(load_yaml(path), path)
    uc = params_file = None
    if root.has('params'):
        uc, params_file = use_cases.resolve_scenario_params(root.string('params'))
    nodes_sec = root.sub('nodes', {})
    own = {node: {} for node in (uc.nodes if uc else ())}
    for node in nodes_sec.data:
        if node not in KNOWN_NODES:
            raise nodes_sec.error(node, f'unknown node; known: {", ".join(KNOWN_NODES)}')
        if uc is not None and node not in uc.nodes:
            raise nodes_sec.error(node, f'not a node of use case {uc.name} '
                                        f'({", ".join(uc.nodes)})')
        params = nodes_sec.raw(node)
        if params is None:
            params = {}
        if not isinstance(params, dict):
            raise nodes_sec.error(node, 'expected a mapping of parameters')
        own[node] = params
    if 'simulator' not in own:
        raise nodes_sec.error('simulator', 'a scenario needs the simulator')
    if root.has('vessel'):      # the scenario's vessel: every node's, over the file's
        for p in own.values():
            p.setdefault('vessel', root.string('vessel'))
    nodes = {n: use_cases.merged(params_file, n, p) for n, p in own.items()}
    timeline = []
    raw_tl = root.raw('timeline', [])
    if not isinstance(raw_tl, list):
        raise root.error('timeline', 'expected a list')
    for i, _ in enumerate(raw_tl):
        s = Section(raw_tl[i], path, f'timeline[{i}].') if isinstance(raw_tl[i], dict) else None
        if s is None:
            raise root.error(f'timeline[{i}]', 'expected a mapping')
        sp = None
        if s.has('setpoint'):
            p = s.sub('setpoint')
            sp = np.array([p.number('north'), p.number('east'), ssa(p.number('heading'))])
        sets = s.raw('set', {})
        if not isinstance(sets, dict) or any(n not in nodes for n in sets):
            raise s.error('set', f'expected a mapping of started nodes {sorted(nodes)}')
        ap = {k: s.number(k) for k in AUTOPILOT_SETPOINTS if s.has(k)}
        route = _route(s, 'route') if s.has('route') else None
        timeline.append(Event(s.number('t', nonneg=True), sp, sets, ap, route))
    crit = root.sub('criteria', {})
    figures = {}
    fsec = crit.sub('figures', {})
    for key in fsec.data:
        b = fsec.sub(key)
        if set(b.data) - {'max', 'min'} or not b.data:
            raise b.error('', 'expected max and/or min')
        figures[key] = {k: b.number(k) for k in b.data}
    vessel_default = nodes['simulator'].get('vessel', 'supply_vessel')
    return Scenario(
        name=root.string('name', path.stem), path=path,
        description=root.string('description', ''),
        duration=root.number('duration', positive=True),
        seed=int(root.number('seed', 1, nonneg=True)),
        lockstep=root.boolean('lockstep', True),
        real_time_factor=root.number('real_time_factor', 50.0, positive=True),
        vessel=root.string('vessel', vessel_default), nodes=nodes, timeline=timeline,
        criteria={k: crit.number(k) if not isinstance(crit.raw(k), list)
                  else list(crit.array(k, (2,))) for k in crit.data if k != 'figures'},
        composed=root.boolean('composed', False),
        use_case=uc.name if uc else '', params_file=params_file, own=own,
        remap=dict(uc.remap) if uc else {},
        route=_route(root, 'route') if root.has('route') and 'los_guidance' in nodes
        else None,
        figure_criteria=figures, settle=root.number('settle', 60.0, nonneg=True))


def figure(summary: dict, key: str):
    """The figure of a summary at a dotted path (``cross_track.legs.2.rms``), or None."""
    v = summary
    for part in key.split('.'):
        if isinstance(v, dict):
            v = v.get(part, v.get(int(part)) if part.lstrip('-').isdigit() else None)
        else:
            return None
    return v


def judge_figures(summary: dict, figure_criteria: dict) -> dict:
    """Check ``criteria.figures`` against the summary: each a criterion (a missing figure
    fails); ``pass`` is then all criteria. Returns the summary."""
    for key, bounds in figure_criteria.items():
        v = figure(summary, key)
        value = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) \
            else math.nan
        ok = bool(math.isfinite(value))
        if 'max' in bounds:
            ok = ok and value <= bounds['max']
        if 'min' in bounds:
            ok = ok and value >= bounds['min']
        summary['criteria'][key] = {'value': value, 'limit': bounds.get('max', bounds.get('min')),
                                    'bounds': dict(bounds), 'pass': ok}
    if figure_criteria:
        summary['pass'] = bool(summary['criteria']) and \
            all(c['pass'] for c in summary['criteria'].values())
    return summary


def reached_in_order(legs: list[int], n_wp: int) -> int:
    """Waypoints reached in order from the sequence of active targets (repeats dropped):
    target k -> k + 1 (or -1 after the last) reaches waypoint k; a first target k0 > 0
    means the waypoints before it were passed at once or start the first leg. Counts up to
    the first break of the order."""
    if not legs:
        return 0
    n = legs[0]
    for a, b in zip(legs, legs[1:]):
        if a == -1 or (b != a + 1 and not (b == -1 and a == n_wp - 1)):
            break
        n = n_wp if b == -1 else b
    return n


def craft_figures(bag_path: Path | str, sc: Scenario) -> dict:
    """Route and depth figures of a craft run from its bag (ground truth, the guidance's
    active leg, the depth setpoints).

    ``route``: waypoints reached in order (``guidance/active_leg``) and, per leg (target
    waypoint k from k - 1), the RMS and max of the ground truth's cross-track error from
    ``sc.settle`` s after the leg became active until it ended. ``depth``: for the last depth
    setpoint z_d, the overshoot (fraction of the change) and the largest |z - z_d| over the
    last 10 s of the run.
    """
    # lazy: only a craft run's figures read its bag here (the in-process runs never do)
    from marine_gnc.bags import BagReader
    gt, legs, depth_sp, routes = [], [], [], []
    with BagReader(bag_path) as reader:
        for topic, t_ns, m in reader.messages([GT_ODOM, ACTIVE_LEG, AUTOPILOT_DEPTH, WAYPOINTS]):
            topic = reader.relative(topic)
            if topic == GT_ODOM:
                p = m.pose.pose.position
                gt.append((t_ns * 1e-9, p.x, p.y, p.z))
            elif topic == ACTIVE_LEG:
                legs.append((t_ns * 1e-9, int(m.data)))
            elif topic == AUTOPILOT_DEPTH:
                depth_sp.append((t_ns * 1e-9, float(m.data)))
            else:
                routes.append([[q.pose.position.x, q.pose.position.y] for q in m.poses])
    out: dict = {}
    gt_a = np.array(gt) if gt else np.zeros((0, 4))
    route = sc.route or (routes[-1] if routes else None)
    if route is not None and legs:
        # the target changes (repeats dropped): their sequence and the times they began
        changes = [(t, k) for i, (t, k) in enumerate(legs) if i == 0 or legs[i - 1][1] != k]
        seq = [k for _, k in changes]
        per_leg = {}
        ends = [t for t, _ in changes[1:]] + [gt_a[-1, 0] if len(gt_a) else math.inf]
        for (t0, k), t1 in zip(changes, ends):
            if k <= 0 or k >= len(route):
                continue
            a, b = np.asarray(route[k - 1], float), np.asarray(route[k], float)
            alpha = math.atan2(b[1] - a[1], b[0] - a[0])
            sel = (gt_a[:, 0] >= t0 + sc.settle) & (gt_a[:, 0] <= t1)
            if not sel.any():
                continue
            e = np.array([track_errors(q[1:3], a, alpha)[1] for q in gt_a[sel]])
            per_leg[int(k)] = {'rms': metrics.rms(e), 'max_abs': float(np.abs(e).max()),
                               'samples': int(sel.sum()), 'from': float(t0),
                               'to': float(t1)}
        out['route'] = {'waypoints': len(route), 'targets': seq,
                        'reached_in_order': reached_in_order(seq, len(route)),
                        'finished': bool(seq and seq[-1] == -1), 'legs': per_leg}
    if depth_sp and len(gt_a):
        t_d, z_d = depth_sp[-1]
        z0 = float(np.interp(t_d, gt_a[:, 0], gt_a[:, 3]))
        after = gt_a[:, 0] >= t_d
        sign = math.copysign(1.0, z_d - z0) if z_d != z0 else 1.0
        over = max(0.0, float(np.max(sign * (gt_a[after, 3] - z_d)))) if after.any() else 0.0
        last = gt_a[:, 0] >= gt_a[-1, 0] - 10.0
        out['depth'] = {'setpoint': z_d, 'start': z0, 't_step': t_d,
                        'overshoot_fraction': over / abs(z_d - z0) if z_d != z0 else 0.0,
                        'final_error_max': float(np.max(np.abs(gt_a[last, 3] - z_d))),
                        'final_depth': float(gt_a[-1, 3])}
    return out


@dataclass
class Record:
    """Time series collected from a run (each keyed by message stamp, seconds)."""

    gt_t: list = field(default_factory=list)
    gt_eta: list = field(default_factory=list)
    est_t: list = field(default_factory=list)
    est_eta: list = field(default_factory=list)
    gnss_t: list = field(default_factory=list)
    gnss_ne: list = field(default_factory=list)
    imu_t: list = field(default_factory=list)
    imu_psi: list = field(default_factory=list)
    cmd_t: list = field(default_factory=list)
    cmd_thrust: list = field(default_factory=list)
    cmd_angle: list = field(default_factory=list)

    def arrays(self) -> dict:
        """The series as numpy arrays."""
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


def _crit(summary: dict, name: str, value: float, limit: float, smaller: bool = True) -> None:
    ok = bool(np.isfinite(value) and (value < limit if smaller else value >= limit))
    summary['criteria'][name] = {'value': value, 'limit': limit, 'pass': ok}


def _dp_figures(out: dict, sc, a: dict, crit: dict) -> None:
    """Station-keeping figures: the ground truth's position and heading errors against the
    setpoint in the evaluation window (``out['dp']``), and their criteria.

    Parameters
    ----------
    out : dict
        The summary being built; gets ``dp`` and its ``criteria`` entries.
    sc : Scenario or RunInfo
        The run (``duration``, ``setpoint_at``).
    a : dict
        The run's series as arrays (:meth:`Record.arrays`), ground truth not empty.
    crit : dict
        The run's criteria (``window``, ``position_error_p95``, ``heading_error_p95``).
    """
    sp = sc.setpoint_at(a['gt_t'], np.zeros(3))
    win = crit.get('window', [sc.duration - 200.0, sc.duration])
    m = metrics.window_mask(a['gt_t'], *win)
    pe = metrics.position_error(a['gt_eta'], sp)
    he = metrics.heading_error(a['gt_eta'], sp)
    out['dp'] = {'window': [float(w) for w in win],
                 'position_error_p95': metrics.percentile(pe[m], 95),
                 'position_error_max': float(pe[m].max()) if m.any() else math.nan,
                 'heading_error_p95_deg': math.degrees(metrics.percentile(he[m], 95)),
                 'heading_error_max_deg': math.degrees(float(he[m].max())) if m.any()
                 else math.nan}
    if 'position_error_p95' in crit:
        _crit(out, 'position_error_p95', out['dp']['position_error_p95'],
              crit['position_error_p95'])
    if 'heading_error_p95' in crit:
        _crit(out, 'heading_error_p95', metrics.percentile(he[m], 95),
              crit['heading_error_p95'])


def _observer_figures(sc, a: dict, crit: dict, wave_period: float,
                      dropout: tuple[float, float] | None) -> dict:
    """The observer's estimate against ground truth at equal stamps: RMS errors after
    ``observer_start`` outside the GNSS dropout and its reconvergence, the errors in and
    after the dropout, and the wave-frequency power ratios (:func:`_wf_power_ratios`).

    Parameters
    ----------
    sc : Scenario or RunInfo
        The run (``duration``).
    a : dict
        The run's series as arrays, estimates not empty.
    crit : dict
        The run's criteria (``observer_start``, ``reconverge_time``).
    wave_period : float
        Peak period of the waves (s).
    dropout : tuple of float, optional
        The GNSS dropout (start, end) in s, or None.

    Returns
    -------
    dict
        ``summary['observer']``.
    """
    common, i_gt, i_est = np.intersect1d(np.round(a['gt_t'], 6), np.round(a['est_t'], 6),
                                         return_indices=True)
    gt, est = a['gt_eta'][i_gt], a['est_eta'][i_est]
    epos = metrics.position_error(est, gt)
    ehead = metrics.heading_error(est, gt)
    start = crit.get('observer_start', 60.0)
    ok = common >= start
    if dropout is not None:
        settle = dropout[1] + crit.get('reconverge_time', 60.0)
        ok &= ~_between(common, dropout[0], settle)
    obs = {'position_rms': metrics.rms(epos[ok]),
           'heading_rms_deg': math.degrees(metrics.rms(ehead[ok])),
           'samples': int(ok.sum())}
    if dropout is not None:
        d = _between(common, *dropout)
        after = _between(common, settle, settle + 60.0)
        obs['dropout'] = list(dropout)
        obs['dropout_max_error'] = float(epos[d].max()) if d.any() else math.nan
        obs['after_dropout_max_error'] = float(epos[after].max()) if after.any() \
            else math.nan
    obs['wf_power_ratio'] = _wf_power_ratios(sc, a, start, wave_period, dropout)
    return obs


def _between(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Mask of t0 <= t < t1 (half-open, unlike ``metrics.window_mask``)."""
    return (t >= t0) & (t < t1)


def _wf_power_ratios(sc, a: dict, start: float, wave_period: float,
                     dropout: tuple[float, float] | None) -> dict:
    """WF filtering: the estimate's power near the wave peak against the measurement's,
    North and East from the GNSS fixes (outside the dropout), heading from the IMU, from
    ``start`` to the end of the run (each only with more than 64 samples).

    Parameters
    ----------
    sc : Scenario or RunInfo
        The run (``duration``).
    a : dict
        The run's series as arrays.
    start : float
        Start of the steady part (s): the criteria's ``observer_start``.
    wave_period : float
        Peak period of the waves (s).
    dropout : tuple of float, optional
        The GNSS dropout (start, end) in s, or None.

    Returns
    -------
    dict
        ``{'north': ratio, 'east': ratio, 'heading': ratio}``, those with enough samples.
    """
    w0 = 2.0 * math.pi / wave_period
    ratios = {}
    steady = metrics.window_mask(a['gnss_t'], start, sc.duration)
    if dropout is not None:
        steady &= ~_between(a['gnss_t'], *dropout)
    if steady.sum() > 64:
        tg = a['gnss_t'][steady]
        fs = 1.0 / float(np.median(np.diff(tg)))
        for k, axis in enumerate(('north', 'east')):
            est_k = np.interp(tg, a['est_t'], a['est_eta'][:, k])
            ratios[axis] = metrics.wf_power_ratio(est_k, a['gnss_ne'][steady][:, k], fs, w0)
    hs = metrics.window_mask(a['imu_t'], start, sc.duration)
    if hs.sum() > 64:
        ti = a['imu_t'][hs]
        fs = 1.0 / float(np.median(np.diff(ti)))
        meas = np.unwrap(a['imu_psi'][hs])
        est_h = np.interp(ti, a['est_t'], np.unwrap(a['est_eta'][:, 2]))
        ratios['heading'] = metrics.wf_power_ratio(est_h, meas, fs, w0)
    return ratios


def _observer_criteria(out: dict, crit: dict, dropout: tuple[float, float] | None) -> None:
    """Judge the observer figures (``out['observer']``) against the criteria given.

    Parameters
    ----------
    out : dict
        The summary being built; gets the ``criteria`` entries.
    crit : dict
        The run's criteria.
    dropout : tuple of float, optional
        The GNSS dropout (start, end) in s, or None (no dropout criteria then).
    """
    obs = out['observer']
    ratios = obs['wf_power_ratio']
    if 'observer_position_rms' in crit:
        _crit(out, 'observer_position_rms', obs['position_rms'],
              crit['observer_position_rms'])
    if 'observer_heading_rms' in crit:
        _crit(out, 'observer_heading_rms', math.radians(obs['heading_rms_deg']),
              crit['observer_heading_rms'])
    if 'wf_power_ratio' in crit and ratios:
        _crit(out, 'wf_power_ratio', max(ratios.values()), crit['wf_power_ratio'])
    if dropout is not None and 'dropout_max_error' in crit:
        _crit(out, 'dropout_max_error', obs['dropout_max_error'], crit['dropout_max_error'])
        _crit(out, 'after_dropout_max_error', obs['after_dropout_max_error'], 1.0)


def _actuator_figures(out: dict, a: dict, layout, crit: dict) -> None:
    """Actuator limit violations of the commands (``out['actuators']``) and their criterion.

    Parameters
    ----------
    out : dict
        The summary being built.
    a : dict
        The run's series as arrays, commands not empty.
    layout : ThrusterLayout
        The vessel's thrusters (limits).
    crit : dict
        The run's criteria (``actuator_limit_violations``).
    """
    lim = metrics.limits_violations(a['cmd_thrust'], a['cmd_angle'], a['cmd_t'], layout)
    out['actuators'] = lim
    if 'actuator_limit_violations' in crit:
        total = lim['magnitude'] + lim['rate'] + lim['slew']
        _crit(out, 'actuator_limit_violations', float(total),
              crit['actuator_limit_violations'] + 0.5)


def evaluate(sc: Scenario, rec: Record, layout, wave_period: float,
             dropout: tuple[float, float] | None) -> dict:
    """Compute the run's figures and check them against the scenario's criteria.

    Position figures use the ground-truth LF motion against the commanded setpoint, observer
    figures the estimate against ground truth at equal stamps. ``sc`` is a Scenario or
    anything with its ``name``, ``duration``, ``criteria`` and ``setpoint_at`` (the
    :class:`marine_gnc.runs.analysis.RunInfo` stored in a bag).
    """
    a = rec.arrays()
    out: dict = {'scenario': sc.name, 'duration': sc.duration, 'criteria': {}}
    crit = sc.criteria
    if a['gt_t'].size == 0:
        out['pass'] = False
        out['error'] = 'no ground truth received'
        return out
    _dp_figures(out, sc, a, crit)
    # Observer against ground truth at equal stamps.
    if a['est_t'].size:
        out['observer'] = _observer_figures(sc, a, crit, wave_period, dropout)
        _observer_criteria(out, crit, dropout)
    if a['cmd_t'].size:
        _actuator_figures(out, a, layout, crit)
    out['pass'] = bool(out['criteria']) and all(c['pass'] for c in out['criteria'].values())
    return out


def plot(sc: Scenario, rec: Record, layout, path: Path, title: str = '') -> None:
    """Write the run's PNG: track, N/E/psi errors, observer error, thrust per actuator."""
    import matplotlib  # lazy: matplotlib only for the plot
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen

    a = rec.arrays()
    fig, ax = plt.subplots(3, 2, figsize=(13, 11))
    fig.suptitle(title or f'{sc.name}: {sc.description}', fontsize=11)
    t = a['gt_t']
    sp = sc.setpoint_at(t, np.zeros(3)) if t.size else np.zeros((0, 3))
    if t.size:
        ax[0, 0].plot(a['gt_eta'][:, 1], a['gt_eta'][:, 0], label='ground truth (LF)')
        if a['est_t'].size:
            ax[0, 0].plot(a['est_eta'][:, 1], a['est_eta'][:, 0], lw=0.7, label='estimate')
        if a['gnss_t'].size:
            ax[0, 0].plot(a['gnss_ne'][:, 1], a['gnss_ne'][:, 0], '.', ms=1.5, alpha=0.4,
                          label='GNSS (moved to the CO)')
        ax[0, 0].plot(sp[-1, 1], sp[-1, 0], 'r+', ms=14, mew=2, label='setpoint')
        ax[0, 0].set_xlabel('East (m)')
        ax[0, 0].set_ylabel('North (m)')
        ax[0, 0].axis('equal')
        ax[0, 0].legend(fontsize=8)
        ax[0, 0].set_title('Track in map_ned')
        for k, lbl in enumerate(('North', 'East')):
            ax[0, 1].plot(t, a['gt_eta'][:, k] - sp[:, k], label=f'{lbl} error (m)')
        ax[0, 1].set_title('Position error (ground truth - setpoint)')
        ax[0, 1].set_xlabel('t (s)')
        ax[0, 1].legend(fontsize=8)
        ax[0, 1].grid(True)
        ax[1, 0].plot(t, np.degrees(ssa(a['gt_eta'][:, 2] - sp[:, 2])))
        ax[1, 0].set_title('Heading error (deg)')
        ax[1, 0].set_xlabel('t (s)')
        ax[1, 0].grid(True)
    if a['est_t'].size and t.size:
        common, i_gt, i_est = np.intersect1d(np.round(t, 6), np.round(a['est_t'], 6),
                                             return_indices=True)
        e = metrics.position_error(a['est_eta'][i_est], a['gt_eta'][i_gt])
        ax[1, 1].plot(common, e, label='|p_hat - p| (m)')
        ax[1, 1].plot(common, np.degrees(metrics.heading_error(a['est_eta'][i_est],
                                                               a['gt_eta'][i_gt])),
                      label='|psi_hat - psi| (deg)')
        ax[1, 1].set_title('Observer error against ground truth')
        ax[1, 1].set_xlabel('t (s)')
        ax[1, 1].legend(fontsize=8)
        ax[1, 1].grid(True)
    if a['cmd_t'].size:
        for i, name in enumerate(layout.names):
            ax[2, 0].plot(a['cmd_t'], a['cmd_thrust'][:, i] / 1e3, label=name)
            if layout.thrusters[i].kind == 'azimuth':
                ax[2, 1].plot(a['cmd_t'], np.degrees(np.unwrap(a['cmd_angle'][:, i])),
                              label=name)
        ax[2, 0].set_title('Thrust command per actuator (kN)')
        ax[2, 0].legend(fontsize=8)
        ax[2, 0].grid(True)
        ax[2, 0].set_xlabel('t (s)')
        ax[2, 1].set_title('Azimuth angle command (deg)')
        ax[2, 1].legend(fontsize=8)
        ax[2, 1].grid(True)
        ax[2, 1].set_xlabel('t (s)')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
