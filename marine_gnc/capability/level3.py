"""DP capability Level 3 (time domain, DNV-ST-0111 [5]): bisection with the closed loop.

For an environment direction beta (wind, waves and current all coming *from* beta relative to
the bow, clockwise: 0 = head-on, 90 deg = from starboard, the convention of
:mod:`marine_gnc.capability.level1`) and a weather severity -- the mean wind speed V, with Hs,
Tp and current speed from the same Beaufort table interpolation as Levels 1 and 2
(:meth:`marine_gnc.capability.level1.BeaufortTable.weather`) -- one simulation runs the whole DP
loop in one process (:class:`marine_gnc.runs.dp_stack.DPStack` of the ``dp_demo`` scenario:
plant in waves, Kalman observer, DP law, thrust allocation) on the capability vessel (default
``psv_mmc887``, the vessel of Levels 1 and 2) with the timeline emptied and the setpoint held at
the initial pose at a fixed heading 0 (the environment is turned, not the vessel: the heading an
operator would choose is not searched). The GNSS dropout of ``dp_demo`` is switched off; the
slowly varying current and wind and the gusts keep the simulator's defaults.

Consistent with Levels 1 and 2 (:mod:`marine_gnc.capability.dnv`):

* thrust losses: every thruster's max thrust (plant and allocation) is scaled by the
  beta_T = beta_misc x beta_vent of [3.9] at the weather and direction (``losses``);
* failure groups: ``case`` is one of the cases of the static levels (intact, a thruster, a
  redundancy group of the vessel file), its actuators failed in the plant and left out by the
  allocation;
* wave drift: the plant's mean drift has the magnitude of the static levels' drift for the
  direction (the [3.7] formula, or the vessel's drift table), and it varies slowly with the
  wave groups (``drift_group_factor`` x Tp correlation time; the squared envelope of a
  narrow-banded sea, :class:`marine_gnc.sim.vessel.EnvironmentSettings`).

Criterion (parameters, defaults): after ``settle`` (300 s) of settling, over an evaluation
``window`` (300 s) the true (LF) position stays within ``max_position`` (5 m) of the setpoint
and the heading within ``max_heading_deg`` (3 deg) of it. Several ``seeds`` per condition; the
condition is held when the ``statistic`` of the seeds holds: ``all`` (every seed within the
limits, the default) or ``mean`` (the mean over seeds of the maximum excursions). With
``failure_at`` the case's actuators trip at that time of an intact run (the plant and the
allocation at once): the window then measures the transient after the failure against the same
5 m / 3 deg.

Search per direction: the table's top row is tried first (held: the limit is reported as the
top and flagged ``capped``, nothing is extrapolated); otherwise the wind speed is bisected in
[0, top] down to ``tolerance`` (1 m/s). Calm water (V = 0) is taken as held without
simulating it. All simulations of a search use the same seeds (common random numbers); a
time-domain criterion on a random sea need not be monotone in V, so a bisection finds *a*
boundary, not necessarily the lowest one.

Each simulation (one seed) is one Dask task; the steps of one direction are sequential, the
seeds and the directions run in parallel on an embedded ``LocalCluster`` (``workers``
processes, default 2) or on any running scheduler (``scheduler`` address).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
from pathlib import Path
import shutil
import tempfile
import time
from typing import Sequence

import numpy as np
import yaml

from marine_gnc.capability import report as rep
from marine_gnc.capability.level1 import BeaufortTable, INTACT, Level1Result, load_beaufort
from marine_gnc.core.config import load_yaml, resolve
from marine_gnc.core.kinematics import ssa
from marine_gnc.runs.cluster import connect

#: Defaults of the criterion and the search (stated in doc/capability.md).
DEFAULT_SETTLE = 300.0
DEFAULT_WINDOW = 300.0
DEFAULT_MAX_POSITION = 5.0
DEFAULT_MAX_HEADING_DEG = 3.0
DEFAULT_TOLERANCE = 1.0
DEFAULT_VESSEL = 'psv_mmc887'
DEFAULT_SEEDS = (1, 2, 3)
DEFAULT_DRIFT_GROUP_FACTOR = 3.0
STATISTICS = ('all', 'mean')


@dataclass(frozen=True)
class Level3Settings:
    """Parameters of a Level 3 analysis.

    Attributes
    ----------
    scenario : str
        Base scenario (its DP stack, nodes and parameters); the timeline is emptied.
    settle, window : float
        Settling time and evaluation window (simulated s).
    max_position : float
        Largest allowed horizontal distance of the true position from the setpoint (m).
    max_heading_deg : float
        Largest allowed heading deviation from the setpoint (deg).
    tolerance : float
        Width of the final bisection bracket (m/s).
    seed : int or None
        Simulator seed (None: the scenario's).
    overrides : dict
        Further node parameters, by node (as ``scenario --set``), applied before the weather.
    case : str
        The Level 1 case this analysis is of (``intact``, a thruster, a group of the vessel
        YAML); its actuators are ``failed``.
    failed : tuple of str
        Actuators out of service: failed in the plant and left out by the allocation from the
        start (the capability after the failure, once the system has reconfigured), or from
        ``failure_at``.
    vessel : str or None
        Vessel of the run (None: the scenario's); its DNV data give the thrust losses.
    seeds : tuple of int
        Seeds per condition (the simulator's ``seed``).
    statistic : str
        ``all`` or ``mean`` (see the module docstring).
    losses : bool
        Scale the max thrusts by beta_T of [3.9] at the weather and direction.
    drift_group_factor : float
        Correlation time of the slowly varying drift in units of Tp (0: mean drift only).
    failure_at : float or None
        Time (s) the case's actuators trip in an intact run (None: failed from the start).
    """

    scenario: str = 'dp_demo'
    settle: float = DEFAULT_SETTLE
    window: float = DEFAULT_WINDOW
    max_position: float = DEFAULT_MAX_POSITION
    max_heading_deg: float = DEFAULT_MAX_HEADING_DEG
    tolerance: float = DEFAULT_TOLERANCE
    seed: int | None = None
    overrides: dict = field(default_factory=dict)
    case: str = INTACT
    failed: tuple = ()
    vessel: str | None = DEFAULT_VESSEL
    seeds: tuple = DEFAULT_SEEDS
    statistic: str = 'all'
    losses: bool = True
    drift_group_factor: float = DEFAULT_DRIFT_GROUP_FACTOR
    failure_at: float | None = None

    def check(self) -> 'Level3Settings':
        """Self, or ValueError naming the bad parameter."""
        for k in ('settle', 'window', 'max_position', 'max_heading_deg', 'tolerance'):
            v = getattr(self, k)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and \
                (v >= 0 if k == 'settle' else v > 0)
            if not ok:
                raise ValueError(f'{k} must be a finite number {">=" if k == "settle" else ">"}'
                                 f' 0, got {v!r}')
        if self.seed is not None and (not isinstance(self.seed, int) or self.seed < 0):
            raise ValueError(f'seed must be a non-negative integer, got {self.seed!r}')
        if not isinstance(self.overrides, dict):
            raise ValueError('overrides must be a mapping node -> {parameter: value}')
        if not all(isinstance(n, str) and n for n in self.failed):
            raise ValueError(f'failed must be actuator names, got {self.failed!r}')
        if not self.seeds or not all(isinstance(x, int) and x >= 0 for x in self.seeds):
            raise ValueError(f'seeds must be non-negative integers, got {self.seeds!r}')
        if self.statistic not in STATISTICS:
            raise ValueError(f'statistic must be one of {", ".join(STATISTICS)}, got '
                             f'{self.statistic!r}')
        g = self.drift_group_factor
        if not (isinstance(g, (int, float)) and math.isfinite(g) and g >= 0):
            raise ValueError(f'drift_group_factor must be >= 0, got {g!r}')
        if self.failure_at is not None and not (
                isinstance(self.failure_at, (int, float)) and 0 <= self.failure_at
                < self.settle + self.window):
            raise ValueError(f'failure_at must be in [0, settle + window), got '
                             f'{self.failure_at!r}')
        return self


def environment_overrides(direction_deg: float, wind_speed: float,
                          table: BeaufortTable) -> dict:
    """Simulator parameters of one Level 3 weather: table-coupled, all from one direction.

    Parameters
    ----------
    direction_deg : float
        Where the weather comes from, relative to the bow (= NED at heading 0), clockwise.
    wind_speed : float
        Mean wind speed (m/s), in [0, table top].
    table : BeaufortTable
        The weather table.

    Returns
    -------
    dict
        ``{parameter: value}`` for the ``simulator`` node.
    """
    w = table.weather(wind_speed)
    b = math.radians(direction_deg)
    return {'wind_speed': w.wind_speed, 'wind_direction_from': b,
            'wave_hs': w.hs, 'wave_tp': w.tp, 'wave_direction_from': b,
            'current_speed': w.current_speed, 'current_direction_from': b}


def static_terms(vessel: str, direction_deg: float, wind_speed: float,
                 table: BeaufortTable) -> tuple[dict, float]:
    """The thrust loss factor per thruster ([3.9.5]) and the mean drift per Hs^2 (N/m^2) of
    the static levels for one weather and direction (the [3.7] formula, or the vessel's
    drift table when it has one)."""
    from marine_gnc.capability import dnv_st_0111 as dnv  # lazy: scipy.optimize, 0.1 s at start-up
    from marine_gnc.capability.dnv import DNVCapability, model_for_level2  # lazy: dnv_st_0111 too
    dpv = dnv.load_dp_vessel(vessel, 3)
    model, drift = model_for_level2(vessel)
    eng = DNVCapability(dpv, 2, table, model=model, drift=drift)
    w = table.weather(wind_speed)
    beta = eng.loss_factors(direction_deg, w)
    wav = eng.load_parts(direction_deg, w)['waves']
    coef = math.hypot(wav[0], wav[1]) / w.hs ** 2 if w.hs > 0 else 0.0
    return beta, coef


def scaled_vessel_file(vessel: str, beta: dict, folder: str) -> str:
    """A copy of the vessel YAML with each thruster's max thrust and rate limit times its
    beta_T (the losses of [3.9] in the plant and the allocation); returns its path."""
    raw = load_yaml(resolve('vessels', vessel))
    for t in raw.get('thrusters', []):
        k = float(beta.get(t.get('name'), 1.0))
        for key in ('max_thrust', 'rate_limit'):
            if key in t:
                t[key] = float(t[key]) * k
    path = Path(folder) / f'{raw.get("name", "vessel")}_losses.yaml'
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding='utf-8')
    return str(path)


def simulate(direction_deg: float, wind_speed: float, settings: Level3Settings,
             table: BeaufortTable | None = None, seed: int | None = None) -> dict:
    """One closed-loop simulation (a Dask task): does the DP hold this weather?

    Parameters
    ----------
    direction_deg, wind_speed : float
        The weather (deg from, relative to the bow; m/s).
    settings : Level3Settings
    table : BeaufortTable, optional
        Default ``config/capability/beaufort.yaml``.
    seed : int, optional
        The simulator seed (default the first of ``settings.seeds``, or ``settings.seed``).

    Returns
    -------
    dict
        direction_deg, wind_speed, seed, held, max_position (m), max_heading_deg (deg) over
        the part of the window run, t_end (s, earlier than settle + window when stopped at the
        first violation), wall_s, error ('' unless the run raised: then held is False).
    """
    t0 = time.perf_counter()
    if seed is None:
        seed = settings.seed if settings.seed is not None else settings.seeds[0]
    row = {'direction_deg': float(direction_deg), 'wind_speed': float(wind_speed),
           'seed': int(seed), 'held': False, 'max_position': math.nan,
           'max_heading_deg': math.nan, 't_end': 0.0, 'error': ''}
    tmp = tempfile.mkdtemp(prefix='capability_l3_')
    try:
        table = load_beaufort() if table is None else table
        stack, eta_sp = _stack_in_weather(direction_deg, wind_speed, settings, table, seed,
                                          tmp)
        row.update(_excursions(stack, eta_sp, settings))
    except Exception as exc:  # noqa: BLE001 - recorded; the search counts it as not held
        row['error'] = f'{type(exc).__name__}: {exc}'
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    row['wall_s'] = time.perf_counter() - t0
    return row


def _stack_in_weather(direction_deg: float, wind_speed: float, settings: Level3Settings,
                      table: BeaufortTable, seed: int, folder: str) -> tuple:
    """The DP stack of one simulation, its setpoint sent: the scenario with the timeline
    emptied, the GNSS dropout off, the weather, losses, drift and failures of the settings.

    Parameters
    ----------
    direction_deg, wind_speed : float
        The weather (deg from, relative to the bow; m/s).
    settings : Level3Settings
    table : BeaufortTable
    seed : int
        The simulator seed.
    folder : str
        Where the vessel file with the losses is written.

    Returns
    -------
    tuple
        ``(stack, eta_sp)``: the :class:`marine_gnc.runs.dp_stack.DPStack` and the setpoint
        (the initial pose).
    """
    from marine_gnc.runs.dp_stack import scenario_stack  # lazy: 0.5 s, needed only to simulate
    from marine_gnc.runs.scenario import load_scenario  # lazy: 0.5 s, needed only to simulate
    sc = load_scenario(settings.scenario)
    sc.timeline = []
    vessel = settings.vessel or sc.vessel
    ov = {n: dict(p) for n, p in (settings.overrides or {}).items()}
    sim = ov.setdefault('simulator', {})
    sim.setdefault('gnss_dropout_windows', [0.0, 0.0])
    sim['seed'] = int(seed)
    sim.update(environment_overrides(direction_deg, wind_speed, table))
    beta, coef = static_terms(vessel, direction_deg, wind_speed, table)
    sim['wave_drift_coefficient'] = coef
    if settings.drift_group_factor > 0:
        sim['wave_drift_group_time'] = settings.drift_group_factor * \
            table.weather(wind_speed).tp
    sc.vessel = scaled_vessel_file(vessel, beta if settings.losses else {}, folder)
    if settings.failed and settings.failure_at is None:
        sim['failed_actuators'] = list(settings.failed)
        ov.setdefault('allocation', {})['failed_actuators'] = list(settings.failed)
    stack = scenario_stack(sc, ov)
    stack.record = False
    x0 = np.asarray(stack.plant.values.get('initial_state', [0.0] * 6), dtype=float)
    eta_sp = x0[:3].copy()
    stack.send_setpoint(eta_sp, 0.0)
    if settings.failure_at is not None and settings.failed:
        stack.hooks.append(_failure_trip(settings))
    return stack, eta_sp


def _failure_trip(settings: Level3Settings):
    """A stack hook failing the case's actuators in the plant and the allocation at once,
    the first period at or after ``settings.failure_at``.

    Parameters
    ----------
    settings : Level3Settings
        ``failed`` and ``failure_at`` are read.

    Returns
    -------
    callable
        ``trip(stack, t)``, for ``DPStack.hooks``.
    """
    t_fail = float(settings.failure_at)

    fired: list = []

    def trip(st, t):
        if t >= t_fail and not fired:
            fired.append(t)
            st.set_parameters('simulator', {'failed_actuators': list(settings.failed)})
            st.set_parameters('allocation',
                              {'failed_actuators': list(settings.failed)})
    return trip


def _excursions(stack, eta_sp: np.ndarray, settings: Level3Settings) -> dict:
    """Run ``settle``, then the window until its end or the first violation of the limits.

    Parameters
    ----------
    stack : marine_gnc.runs.dp_stack.DPStack
    eta_sp : numpy.ndarray
        The setpoint (north, east, heading).
    settings : Level3Settings

    Returns
    -------
    dict
        held, max_position (m), max_heading_deg (deg) over the part of the window run,
        t_end (s).
    """
    stack.run(settings.settle)
    t_end = settings.settle + settings.window
    n_end = int(round(t_end / stack.plant.period))
    max_pos = 0.0
    max_psi = 0.0
    lim_psi = math.radians(settings.max_heading_deg)
    held = True
    while int(round(stack.plant.t / stack.plant.period)) < n_end:
        out = stack.period()
        e = out.eta
        max_pos = max(max_pos, math.hypot(e[0] - eta_sp[0], e[1] - eta_sp[1]))
        max_psi = max(max_psi, abs(ssa(float(e[2]) - float(eta_sp[2]))))
        if max_pos >= settings.max_position or max_psi >= lim_psi:
            held = False
            break
    return dict(held=held, max_position=max_pos, max_heading_deg=math.degrees(max_psi),
                t_end=float(stack.plant.t))


def combine(rows: Sequence[dict], settings: Level3Settings) -> dict:
    """One condition's result from its seeds' rows: held by ``settings.statistic``; the
    maximum excursions are the worst (``all``) or the mean (``mean``) over the seeds."""
    r0 = rows[0]
    ok = [r for r in rows if not r['error']]
    out = {'direction_deg': r0['direction_deg'], 'wind_speed': r0['wind_speed'],
           'seeds': [r['seed'] for r in rows],
           'error': '; '.join(r['error'] for r in rows if r['error']),
           'wall_s': sum(r['wall_s'] for r in rows), 't_end': min(r['t_end'] for r in rows)}
    if len(ok) < len(rows):
        out.update(held=False, max_position=math.nan, max_heading_deg=math.nan)
        return out
    pos = [r['max_position'] for r in rows]
    psi = [r['max_heading_deg'] for r in rows]
    if settings.statistic == 'all':
        out.update(held=all(r['held'] for r in rows), max_position=max(pos),
                   max_heading_deg=max(psi))
    else:
        mp, mh = float(np.mean(pos)), float(np.mean(psi))
        out.update(held=bool(mp < settings.max_position and mh < settings.max_heading_deg),
                   max_position=mp, max_heading_deg=mh)
    out['per_seed'] = [{k: r[k] for k in ('seed', 'held', 'max_position', 'max_heading_deg',
                                          't_end')} for r in rows]
    return out


class _Search:
    """The bisection state of one direction."""

    def __init__(self, direction: float, top: float, tolerance: float):
        self.direction = direction
        self.top = top
        self.tol = tolerance
        self.lo = 0.0
        self.hi = top
        self.capped = False
        self.done = False
        self.runs: list[dict] = []
        self.t_start = time.perf_counter()
        self.t_end = math.nan

    def first(self) -> float:
        return self.top

    def update(self, row: dict) -> float | None:
        """Record a result; the next wind speed to try or None when done."""
        self.runs.append(row)
        v = row['wind_speed']
        if len(self.runs) == 1 and row['held']:
            self.lo, self.capped = self.top, True
        elif row['held']:
            self.lo = v
        else:
            self.hi = v
        if self.capped or self.hi - self.lo <= self.tol:
            self.done = True
            self.t_end = time.perf_counter()
            return None
        return 0.5 * (self.lo + self.hi)


@dataclass
class Level3Result:
    """Limits per direction of the time-domain analysis.

    Attributes
    ----------
    directions_deg : numpy.ndarray
    wind_speed : numpy.ndarray
        Limiting (held) mean wind speed per direction (m/s).
    capped : numpy.ndarray
        Held the table's top row (not searched above).
    simulations : numpy.ndarray
        Simulations run per direction.
    wall_s : numpy.ndarray
        Wall time per direction, first submit to last result (s).
    runs : list of list of dict
        The simulations of each direction in order (:func:`simulate` rows).
    table : BeaufortTable
    settings : Level3Settings
    total_wall_s : float
        Wall time of the whole analysis, cluster start included (s).
    workers : int or None
        Embedded cluster size (None with an external scheduler).
    """

    directions_deg: np.ndarray
    wind_speed: np.ndarray
    capped: np.ndarray
    simulations: np.ndarray
    wall_s: np.ndarray
    runs: list
    table: BeaufortTable
    settings: Level3Settings
    total_wall_s: float = math.nan
    workers: int | None = None

    def beaufort(self) -> np.ndarray:
        """Beaufort band of each limit."""
        return np.array([self.table.band(v) for v in self.wind_speed])

    def dp_number(self) -> np.ndarray:
        """DP capability number of each limit (last table row held)."""
        return np.array([self.table.capability_number(v) for v in self.wind_speed])

    def to_dict(self, static: dict | None = None) -> dict:
        """JSON-ready; ``static``: optional {'level': n, 'wind_speed': [...], 'capped': [...]}
        per direction (the static Level 2 limits of the same directions and case)."""
        out = {
            'standard': 'DNV-ST-0111 Level 3 (time-domain simulation of the closed loop)',
            'statistic': self.settings.statistic,
            'settings': asdict(self.settings),
            'table_source': self.table.source,
            'workers': self.workers, 'total_wall_s': round(self.total_wall_s, 3),
            'total_simulations': int(np.sum(self.simulations)),
            'directions': [],
        }
        for k, d in enumerate(self.directions_deg):
            v = float(self.wind_speed[k])
            item = {'direction_deg': float(d), 'wind_speed': round(v, 4),
                    'beaufort': self.table.band(v),
                    'dp_number': self.table.capability_number(v),
                    'capped': bool(self.capped[k]), 'simulations': int(self.simulations[k]),
                    'wall_s': round(float(self.wall_s[k]), 3),
                    'runs': [{kk: (round(x, 4) if isinstance(x, float) else x)
                              for kk, x in r.items()} for r in self.runs[k]]}
            if static is not None:
                item['static_level'] = int(static.get('level', 2))
                item['static_wind_speed'] = round(float(static['wind_speed'][k]), 4)
                item['static_capped'] = bool(static['capped'][k])
            out['directions'].append(item)
        return out


def search_direction(direction_deg: float, settings: Level3Settings | None = None,
                     table: BeaufortTable | None = None) -> dict:
    """The bisection of one direction in this process, seeds in turn (no cluster): for tests
    and small runs. Returns {'wind_speed', 'capped', 'runs'} (``runs``: the combined rows)."""
    st = (settings or Level3Settings()).check()
    table = load_beaufort() if table is None else table
    seeds = [st.seed] if st.seed is not None else list(st.seeds)
    s = _Search(float(direction_deg), table.max_wind_speed, st.tolerance)
    v = s.first()
    while v is not None:
        rows = [simulate(direction_deg, v, st, table, sd) for sd in seeds]
        v = s.update(combine(rows, st))
    return {'wind_speed': s.lo, 'capped': s.capped, 'runs': s.runs}


def run_level3(directions_deg: Sequence[float] = (0.0, 90.0, 180.0, 270.0),
               settings: Level3Settings | None = None, table: BeaufortTable | None = None,
               workers: int = 2, scheduler: str | None = None,
               progress=None, dashboard: bool = False) -> Level3Result:
    """Level 3 limit per direction: parallel directions, sequential bisection steps.

    Parameters
    ----------
    directions_deg : sequence of float
        Environment directions (deg from, relative to the bow, clockwise).
    settings : Level3Settings, optional
        Criterion, durations, tolerance (defaults: 300 s + 300 s, 5 m, 3 deg, 1 m/s).
    table : BeaufortTable, optional
        Default ``config/capability/beaufort.yaml``.
    workers : int
        Processes of the embedded ``LocalCluster`` (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:8786``).
    progress : callable, optional
        Called with each finished simulation row.
    dashboard : bool
        Serve the embedded cluster's dashboard and print its address (and an external
        scheduler's, when it has one).

    Returns
    -------
    Level3Result

    Raises
    ------
    ValueError
        Bad directions, settings, worker count or scheduler, or a cluster without this
        marine_gnc (:class:`marine_gnc.runs.cluster.ClusterError`, one line).
    """
    st, table, d = _checked_run(directions_deg, settings, table, workers, scheduler)
    t0 = time.perf_counter()
    conn = connect(scheduler, workers, dashboard=dashboard)    # checked: ClusterError
    if conn.dashboard:
        print(f'[capability_l3] dashboard: {conn.dashboard}', flush=True)
    searches = [_Search(float(x), table.max_wind_speed, st.tolerance) for x in d]
    try:
        _bisect_on_cluster(conn.client, searches, st, table, progress)
    finally:
        conn.close()
    return Level3Result(
        d, np.array([s.lo for s in searches]), np.array([s.capped for s in searches]),
        np.array([len(s.runs) for s in searches]),
        np.array([s.t_end - s.t_start for s in searches]), [s.runs for s in searches],
        table, st, time.perf_counter() - t0, None if scheduler else workers)


def _checked_run(directions_deg: Sequence[float], settings: Level3Settings | None,
                 table: BeaufortTable | None, workers: int,
                 scheduler: str | None) -> tuple:
    """The checked settings, table and directions of :func:`run_level3`.

    Returns
    -------
    tuple
        ``(settings, table, directions)``: defaults filled in, the directions as a float
        array.

    Raises
    ------
    ValueError
        Bad settings, directions or worker count.
    """
    st = (settings or Level3Settings()).check()
    table = load_beaufort() if table is None else table
    d = np.asarray(list(directions_deg), dtype=float)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d)):
        raise ValueError('directions_deg must be a non-empty list of finite numbers')
    if scheduler is None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f'workers must be a positive integer, got {workers!r}')
    return st, table, d


def _bisect_on_cluster(client, searches: list[_Search], st: Level3Settings,
                       table: BeaufortTable, progress) -> None:
    """Run the searches to their end on ``client``: every direction's first step at once,
    each further step of a direction when all the seeds of its last one are in.

    Parameters
    ----------
    client : dask.distributed.Client
    searches : list of _Search
        One per direction; updated in place.
    st : Level3Settings
    table : BeaufortTable
        Scattered to the workers once.
    progress : callable or None
        Called with each finished simulation row.
    """
    from dask.distributed import as_completed  # lazy: dask only with a cluster
    table_f = client.scatter(table, broadcast=True)
    seeds = [st.seed] if st.seed is not None else list(st.seeds)
    owner = {}
    pending: dict[int, list] = {}
    ac = as_completed()

    def submit(k: int, v: float) -> None:
        pending[k] = []
        for sd in seeds:
            f = client.submit(simulate, searches[k].direction, v, st, table_f, sd,
                              pure=False)
            owner[f.key] = k
            ac.add(f)
    for k, s in enumerate(searches):
        s.t_start = time.perf_counter()
        submit(k, s.first())
    for f in ac:
        k = owner.pop(f.key)
        row = f.result()
        if progress is not None:
            progress(row)
        pending[k].append(row)
        if len(pending[k]) < len(seeds):
            continue
        rows = sorted(pending.pop(k), key=lambda r: seeds.index(r['seed']))
        nxt = searches[k].update(combine(rows, st))
        if nxt is not None:
            submit(k, nxt)


def static_limits(directions_deg: Sequence[float], vessel: str = DEFAULT_VESSEL,
                  table: BeaufortTable | None = None, case: str = INTACT, level: int = 2):
    """The Level 2 (or 1) limits of the same directions and case, the static reference of
    Level 3 (same losses, failure groups and drift).

    Returns
    -------
    marine_gnc.capability.level1.Level1Result
    """
    from marine_gnc.capability import dnv_st_0111 as dnv  # lazy: scipy.optimize, 0.1 s at start-up
    from marine_gnc.capability.dnv import DNVCapability, model_for_level2  # lazy: dnv_st_0111 too
    model, drift = model_for_level2(vessel) if level == 2 else (None, None)
    eng = DNVCapability(dnv.load_dp_vessel(vessel, level), level, table, model=model,
                        drift=drift)
    return eng.run(list(directions_deg), cases=[case])


def case_actuators(case: str, vessel: str = DEFAULT_VESSEL) -> tuple[str, ...]:
    """The actuators a case of the static levels takes out (intact: none; a thruster; a
    redundancy group of the vessel file).

    Raises
    ------
    ValueError
        Unknown case (the message lists the known ones); ConfigError for a vessel without
        DNV data.
    """
    from marine_gnc.capability import dnv_st_0111 as dnv  # lazy: scipy.optimize, 0.1 s at start-up
    from marine_gnc.capability.dnv import DNVCapability  # lazy: dnv_st_0111 too
    eng = DNVCapability(dnv.load_dp_vessel(vessel, 3), 1)
    if case not in eng.case_failed:
        raise ValueError(f'unknown case "{case}"; known: {", ".join(eng.cases)}')
    return tuple(eng.case_failed[case])


def plot(result: Level3Result, path: Path, static=None, title: str = '') -> None:
    """Polar plot: the Level 3 limits as points per direction (two directions are not a line
    through the centre) over the static Level 2 envelope of the same case.

    Parameters
    ----------
    result : Level3Result
    path : Path
        PNG file written.
    static : marine_gnc.capability.level1.Level1Result, optional
        The Level 2 (or 1) result of the case (any directions), drawn as the envelope.
    title : str
    """
    s = result.settings
    case = s.case
    trip = f', failure at {s.failure_at:g} s' if s.failure_at is not None else ''
    lab = (f'Level 3 {case}: closed loop, {len(s.seeds) if s.seed is None else 1} seed(s), '
           f'statistic {s.statistic}, {s.settle:g} s + {s.window:g} s, < {s.max_position:g} m'
           f', < {s.max_heading_deg:g} deg{trip}')
    extra = [(result.directions_deg, result.wind_speed, lab,
              {'color': 'tab:red', 'mfc': 'tab:red'})]
    cap_ = result.capped
    if np.any(cap_):
        extra.append((result.directions_deg[cap_], result.wind_speed[cap_],
                      'Level 3: holds the last table row (not searched above)',
                      {'marker': 's', 'mfc': 'none', 'mec': 'tab:red', 'ms': 12}))
    if static is None:
        d = np.asarray(result.directions_deg, float)
        kind = 'intact' if case == INTACT else 'group'
        static = Level1Result(d, {case: np.zeros(d.size)}, {case: np.zeros(d.size, bool)},
                              {case: tuple(s.failed)}, {case: kind}, result.table, {})
    nums = result.dp_number()
    rep.plot(static, path, title=title or (
        f'DP capability Level 3 (time domain) over Level {static.level}: '
        f'{s.vessel or s.scenario}, {case}'), cases=[case], extra=extra,
        subtitle=f'Level 3 DP numbers {int(nums.min())}..{int(nums.max())} over '
                 f'{len(nums)} directions; {int(np.sum(result.simulations))} conditions, '
                 f'{result.total_wall_s:.0f} s wall')
