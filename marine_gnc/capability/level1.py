"""DP capability: the weather table, the result and issue 12's model balance.

:class:`BeaufortTable` (Table 2-1 of DNV-ST-0111) and :class:`Level1Result` serve every level;
the DNV-ST-0111 Level 1 and 2 analyses themselves are :mod:`marine_gnc.capability.dnv` (the
standard's formulas in :mod:`marine_gnc.capability.dnv_st_0111`). :class:`Level1` below is
the model balance of issue 12, kept as a library class: the project's load models against the
thruster limits, without the standard's formulas or thrust losses (not a Level 1 number; see
doc/capability.md).

For an environment direction beta (wind, waves and current all coming *from* beta relative to
the bow, clockwise: 0 = head-on, 90 deg = from starboard, as in DNV-ST-0111 [2.8.2]) and a
weather severity, the thrusters must produce

    tau = -k_dyn (tau_wind + tau_wave_drift + tau_current)

within their limits, with k_dyn the standard's dynamic factor. The severity is a continuous
mean wind speed V; wave height, peak period and current speed follow from V by linear
interpolation of the Beaufort table (:class:`BeaufortTable`, ``config/capability/beaufort.yaml``,
DNV-ST-0111 Table 2-1). The limiting environment of a direction is the largest V such that
every weather up to V can be balanced (the standard asks the same of the integer rows).

The loads are the project's own models, as the plant applies them, for the vessel at rest at
heading 0:

* wind: :func:`marine_gnc.environment.wind_force` (Fossen (2021) Section 10.1.1);
* mean wave drift: :func:`marine_gnc.environment.wave_drift_force`, ``coefficient * Hs^2``
  along the wave direction, no yaw moment and no period dependence (Tp is reported only);
* current: what :meth:`marine_gnc.models.vessel.VesselModel.derivatives` gives at rest,
  ``-(C(nu_r) nu_r + D(nu_r) nu_r)`` with nu_r = -nu_c, i.e. linear plus cross-flow and surge
  drag on the relative velocity and the Munk moment of C_A.

The thrust side is the project's allocator (:class:`ThrustAllocator`, magnitude limits only:
azimuths inside the inscribed ``polygon_sides``-gon, tunnels |T| <= T_max) on a copy of the
layout whose max thrusts are scaled by the utilisation limit. A weather counts as held when
:meth:`ThrustAllocator.allocate` finds tau feasible with the case's thrusters failed.

Search per direction and case: feasibility is evaluated on a grid (the table's wind speeds
and every ``scan_step``), then bisected between the last feasible and the first infeasible
grid point down to ``tolerance``. The reported limit is the feasible end of the bracket.
Above the table's last row (Beaufort 11) nothing is extrapolated: such a limit is reported
as the last row's wind speed and flagged ``capped``.

Pure numpy/scipy (and the QP solver of the allocator).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from marine_gnc.allocation.thrust_allocation import ThrustAllocator
from marine_gnc.core.config import Section, load_yaml, resolve
from marine_gnc.environment import wave_drift_force, wind_force
from marine_gnc.models.thrusters import ThrusterLayout
from marine_gnc.models.vessel import VesselModel
from marine_gnc.sim.vessel import EnvironmentSettings

#: Mean wave drift force per Hs^2 (N/m^2): the plant's default (EnvironmentSettings).
DEFAULT_WAVE_DRIFT = EnvironmentSettings().wave_drift_coefficient
#: Half-width of the sector around the bow of the DP capability numbers A and C (deg).
BOW_SECTOR_DEG = 30.0
INTACT = 'intact'


# --------------------------------------------------------------------------- weather table
@dataclass(frozen=True)
class Weather:
    """One Level 1 environment: mean wind speed (m/s), Hs (m), Tp (s), current speed (m/s)."""

    wind_speed: float
    hs: float
    tp: float
    current_speed: float


@dataclass(frozen=True)
class BeaufortTable:
    """The Level 1 weather table, one row per Beaufort number 0..n.

    Attributes
    ----------
    number : numpy.ndarray
        Beaufort numbers 0, 1, ..., n (int).
    names : tuple of str
        Descriptions of the rows.
    wind_speed, hs, tp, current_speed : numpy.ndarray
        Per row: upper limit of the mean wind speed (m/s), significant wave height (m), peak
        period (s, NaN where the table has none) and current speed (m/s).
    dynamic_factor : float
        Factor on the sum of the environmental loads (1.25 in DNV-ST-0111).
    source : str
        Where the numbers come from.
    """

    number: np.ndarray
    names: tuple
    wind_speed: np.ndarray
    hs: np.ndarray
    tp: np.ndarray
    current_speed: np.ndarray
    dynamic_factor: float = 1.25
    source: str = ''

    def __post_init__(self):
        n = len(self.number)
        for k in ('names', 'wind_speed', 'hs', 'tp', 'current_speed'):
            if len(getattr(self, k)) != n:
                raise ValueError(f'Beaufort table: {k} must have {n} entries')
        if n < 2:
            raise ValueError('Beaufort table: at least two rows are needed')
        if list(np.asarray(self.number)) != list(range(n)):
            raise ValueError('Beaufort table: beaufort numbers must be 0, 1, 2, ... in order')
        w = np.asarray(self.wind_speed, dtype=float)
        if w[0] != 0.0 or np.any(np.diff(w) <= 0):
            raise ValueError('Beaufort table: wind_speed must start at 0 and increase')
        for k in ('hs', 'current_speed'):
            a = np.asarray(getattr(self, k), dtype=float)
            if np.any(~np.isfinite(a)) or np.any(a < 0) or np.any(np.diff(a) < 0):
                raise ValueError(f'Beaufort table: {k} must be finite, >= 0 and not decrease')
        if not (math.isfinite(self.dynamic_factor) and self.dynamic_factor > 0):
            raise ValueError(f'dynamic_factor must be > 0, got {self.dynamic_factor}')

    @property
    def max_wind_speed(self) -> float:
        """Wind speed of the last row (m/s): the search does not go above it."""
        return float(self.wind_speed[-1])

    def weather(self, wind_speed: float) -> Weather:
        """The environment at a wind speed, interpolated linearly between the rows.

        Tp is held at the first row that has one below it (Beaufort 0 has none; with Hs = 0
        it does not matter).
        """
        v = float(wind_speed)
        if not (math.isfinite(v) and 0.0 <= v <= self.max_wind_speed * (1 + 1e-12)):
            raise ValueError(f'wind speed must be in [0, {self.max_wind_speed}] m/s, got {v}')
        tp = np.asarray(self.tp, dtype=float)
        ok = np.isfinite(tp)
        return Weather(v, float(np.interp(v, self.wind_speed, self.hs)),
                       float(np.interp(v, self.wind_speed[ok], tp[ok])),
                       float(np.interp(v, self.wind_speed, self.current_speed)))

    def band(self, wind_speed: float) -> int:
        """Beaufort number of the band a wind speed falls in: w[n-1] < V <= w[n]."""
        v = float(wind_speed)
        k = int(np.searchsorted(self.wind_speed, v - 1e-9, side='left'))
        return min(k, len(self.number) - 1)

    def capability_number(self, wind_speed: float) -> int:
        """DP capability number of a limiting wind speed: the last row with w[n] <= V."""
        v = float(wind_speed)
        return int(np.searchsorted(self.wind_speed, v + 1e-9, side='right')) - 1

    def row(self, number: int) -> Weather:
        """The environment of the row of Beaufort ``number``."""
        if number not in range(len(self.number)):
            raise ValueError(f'Beaufort number must be 0..{len(self.number) - 1}, got {number}')
        return self.weather(self.wind_speed[number])


def load_beaufort(name: str = 'beaufort') -> BeaufortTable:
    """Read ``config/capability/<name>.yaml`` (or a path) into a :class:`BeaufortTable`.

    Raises
    ------
    ConfigError
        Naming the file and the key of any missing or invalid value.
    """
    path: Path = resolve('capability', name)
    root = Section(load_yaml(path), path)
    rows = root.items('rows')
    num, names, w, hs, tp, cur = [], [], [], [], [], []
    for i, r in enumerate(rows):
        b = r.number('beaufort', nonneg=True)
        if b != i:
            raise r.error('beaufort', f'rows must be Beaufort 0, 1, 2, ... in order; got {b}')
        num.append(i)
        names.append(r.string('name', ''))
        w.append(r.number('wind_speed', nonneg=True))
        hs.append(r.number('hs', nonneg=True))
        tp.append(math.nan if r.raw('tp', None) is None else r.number('tp', positive=True))
        cur.append(r.number('current', nonneg=True))
    try:
        return BeaufortTable(np.array(num), tuple(names), np.array(w), np.array(hs),
                             np.array(tp), np.array(cur),
                             dynamic_factor=root.number('dynamic_factor', 1.25, positive=True),
                             source=root.string('source', str(path)))
    except ValueError as exc:
        raise root.error('rows', str(exc)) from None


# --------------------------------------------------------------------------- loads
@dataclass(frozen=True)
class Loads:
    """Mean environmental loads [X, Y, N] in BODY (N, N, N m), unfactored."""

    wind: np.ndarray
    waves: np.ndarray
    current: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """Sum of the three."""
        return self.wind + self.waves + self.current


def beaufort_rose(fig, table: BeaufortTable):
    """A polar axes on ``fig`` for a capability rose: 0 deg (bow) up, clockwise, a dotted
    ring per Beaufort number at its wind speed (labelled from BF3). Returns the axes."""
    t = table
    ax = fig.add_subplot(111, projection='polar')
    ax.set_theta_zero_location('N')
    ax.set_theta_direction(-1)
    ring = np.linspace(0, 2 * math.pi, 361)
    for n, w in zip(t.number, t.wind_speed):
        if n == 0:
            continue
        ax.plot(ring, np.full_like(ring, w), color='0.6', lw=0.6, ls=':', zorder=1)
        if n >= 3:
            ax.text(math.radians(202), w, f'BF{n}', color='0.35', fontsize=7, ha='center',
                    va='center', zorder=7,
                    bbox={'boxstyle': 'round,pad=0.1', 'fc': 'white', 'ec': 'none'})
    return ax


def environmental_loads(vessel: VesselModel, direction: float, weather: Weather,
                        wave_drift_coefficient: float = DEFAULT_WAVE_DRIFT) -> Loads:
    """Mean wind, wave-drift and current loads on the vessel at rest, all from ``direction``.

    Parameters
    ----------
    vessel : VesselModel
        Hull, wind coefficients and damping.
    direction : float
        Where the weather comes from, relative to the bow, clockwise (rad).
    weather : Weather
        Wind speed, Hs and current speed (Tp is not used by these models).
    wave_drift_coefficient : float
        Mean drift force per Hs^2 (N/m^2), as ``EnvironmentSettings.wave_drift_coefficient``.

    Returns
    -------
    Loads
        BODY (FRD) forces on the vessel, unfactored.
    """
    to = direction + math.pi                  # the direction the air and the water move to
    e = np.array([math.cos(to), math.sin(to)])
    wind = wind_force(vessel.wind, vessel.L, weather.wind_speed * e, 0.0, np.zeros(3))
    waves = wave_drift_force(weather.hs, direction, 0.0, wave_drift_coefficient)
    # The plant's current load: M nu_dot of the model at rest with no other force.
    nu_dot = vessel.derivatives(np.zeros(6), np.zeros(3), weather.current_speed * e)[3:]
    current = vessel.M @ nu_dot
    return Loads(np.asarray(wind, float), np.asarray(waves, float), np.asarray(current, float))


def scaled_layout(layout: ThrusterLayout, utilisation: float) -> ThrusterLayout:
    """Copy of a layout with every max thrust (and rate limit) multiplied by ``utilisation``."""
    return ThrusterLayout([replace(t, max_thrust=t.max_thrust * utilisation,
                                   rate_limit=t.rate_limit * utilisation)
                           for t in layout.thrusters])


def check_utilisation(utilisation: float) -> float:
    """The utilisation limit as a float in (0, 1]; ValueError naming ``utilisation`` if not."""
    try:
        u = float(utilisation)
    except (TypeError, ValueError):
        raise ValueError(f'utilisation must be a number in (0, 1], got {utilisation!r}') from None
    if not (math.isfinite(u) and 0.0 < u <= 1.0):
        raise ValueError(f'utilisation must be in (0, 1] (fraction of max thrust), got {u}')
    return u


def check_groups(groups: Mapping[str, Iterable[str]] | None,
                 names: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Validate thruster groups: name -> thruster names, each known, non-empty.

    Raises
    ------
    ValueError
        Naming the group key and the unknown thruster.
    """
    out: dict[str, tuple[str, ...]] = {}
    if groups is None:
        return out
    if not isinstance(groups, Mapping):
        raise ValueError(f'groups must be a mapping name -> thruster names, got {groups!r}')
    for g, members in groups.items():
        if not isinstance(g, str) or not g:
            raise ValueError(f'groups: group names must be non-empty strings, got {g!r}')
        if g == INTACT or g in names:
            raise ValueError(f'groups.{g}: a group may not be called "{g}" '
                             f'(a thruster or the intact case has that name)')
        if isinstance(members, str) or not isinstance(members, Iterable):
            raise ValueError(f'groups.{g}: expected a list of thruster names, got {members!r}')
        ms = tuple(members)
        if not ms:
            raise ValueError(f'groups.{g}: empty group')
        for m in ms:
            if m not in names:
                raise ValueError(f'groups.{g}: unknown thruster "{m}"; known: {", ".join(names)}')
        if len(set(ms)) != len(ms):
            raise ValueError(f'groups.{g}: a thruster is listed twice')
        out[g] = ms
    return out


def vessel_groups(name: str = 'supply_vessel') -> dict[str, list[str]]:
    """Thruster groups of a vessel YAML (optional top-level ``groups`` mapping), else {}.

    Raises
    ------
    ConfigError
        When ``groups`` is there but not a mapping of lists of strings.
    """
    path = resolve('vessels', name)
    root = Section(load_yaml(path), path)
    if not root.has('groups'):
        return {}
    raw = root.raw('groups')
    if not isinstance(raw, dict):
        raise root.error('groups', 'expected a mapping group name -> list of thruster names')
    for g, m in raw.items():
        if not isinstance(m, list) or not all(isinstance(x, str) for x in m):
            raise root.error(f'groups.{g}', 'expected a list of thruster names')
    return {str(g): list(m) for g, m in raw.items()}


def directions(directions_deg: Sequence[float] | None, step_deg: float = 10.0) -> np.ndarray:
    """The directions (deg) a capability analysis runs: those given, or 0..360 by
    ``step_deg`` (ValueError for a step outside (0, 180] or an empty or non-finite list)."""
    if directions_deg is None:
        if not (math.isfinite(step_deg) and 0 < step_deg <= 180):
            raise ValueError(f'step_deg must be in (0, 180], got {step_deg}')
        directions_deg = np.arange(0.0, 360.0 - 1e-9, step_deg)
    d = np.asarray(directions_deg, dtype=float)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d)):
        raise ValueError('directions_deg must be a non-empty list of finite numbers')
    return d


# --------------------------------------------------------------------------- analysis
@dataclass
class Level1Result:
    """Limiting environment per direction and case.

    Attributes
    ----------
    directions_deg : numpy.ndarray
        Environment directions (deg, from, relative to the bow, clockwise).
    wind_speed : dict
        Case name -> limiting mean wind speed per direction (m/s).
    capped : dict
        Case name -> bool per direction: held up to the table's last row (not searched above).
    failed : dict
        Case name -> tuple of failed thruster names (``()`` for intact).
    kinds : dict
        Case name -> ``intact``, ``thruster`` or ``group``.
    table : BeaufortTable
    settings : dict
        Utilisation, dynamic factor, wave drift coefficient, search parameters, vessel.
    numbers : dict, optional
        Case name -> DP capability number per direction counted on the table's rows (the
        DNV-ST-0111 analyses, :mod:`marine_gnc.capability.dnv`); None: from the limits.
    level : int
        The DNV-ST-0111 level of the analysis (1 or 2).
    """

    directions_deg: np.ndarray
    wind_speed: dict
    capped: dict
    failed: dict
    kinds: dict
    table: BeaufortTable
    settings: dict = field(default_factory=dict)
    numbers: dict | None = None
    level: int = 1

    @property
    def cases(self) -> list[str]:
        """Case names in run order (intact first)."""
        return list(self.wind_speed)

    @property
    def failure_cases(self) -> list[str]:
        """Every case but intact."""
        return [c for c in self.wind_speed if self.kinds[c] != INTACT]

    def beaufort(self, case: str) -> np.ndarray:
        """Beaufort band of the limiting wind speed per direction."""
        return np.array([self.table.band(v) for v in self.wind_speed[case]])

    def dp_number(self, case: str) -> np.ndarray:
        """DP capability number per direction (last table row held)."""
        if self.numbers is not None:
            return np.asarray(self.numbers[case], dtype=int)
        return np.array([self.table.capability_number(v) for v in self.wind_speed[case]])

    def failure_kinds(self) -> tuple[str, ...]:
        """The kinds of case the worst-case single failure is taken over: the redundancy
        groups where there are any (a group's loss includes each of its thrusters'), else
        single thrusters. The legacy model balance (:class:`Level1`) takes every failure."""
        if self.numbers is None:
            return ('thruster', 'group')
        return ('group',) if any(k == 'group' for k in self.kinds.values()) else \
            ('thruster', 'group')

    def worst_failure_envelope(self, kinds: Sequence[str] = ('thruster', 'group')) -> np.ndarray:
        """Per direction, the smallest limit over the failure cases of the given kinds."""
        cs = [c for c in self.failure_cases if self.kinds[c] in kinds]
        if not cs:
            return np.full(self.directions_deg.shape, np.nan)
        return np.min([self.wind_speed[c] for c in cs], axis=0)

    def case_summary(self, case: str) -> dict:
        """Min/max limiting wind speed, their Beaufort bands and directions, DP numbers."""
        v = self.wind_speed[case]
        i, j = int(np.argmin(v)), int(np.argmax(v))
        bow = np.abs(((self.directions_deg + 180.0) % 360.0) - 180.0) <= BOW_SECTOR_DEG + 1e-9
        dpn = self.dp_number(case)
        return {
            'failed': list(self.failed[case]), 'kind': self.kinds[case],
            'min_wind_speed': float(v[i]), 'min_beaufort': self.table.band(v[i]),
            'min_capped': bool(self.capped[case][i]),
            'worst_direction_deg': float(self.directions_deg[i]),
            'max_wind_speed': float(v[j]), 'max_beaufort': self.table.band(v[j]),
            'best_direction_deg': float(self.directions_deg[j]),
            'mean_wind_speed': float(np.mean(v)),
            'dp_number_all': int(dpn.min()),
            'dp_number_bow': int(dpn[bow].min()) if np.any(bow) else None,
            'capped_directions': int(np.sum(self.capped[case])),
        }

    def worst_single_failure(self) -> str | None:
        """The failure case with the lowest minimum limit (ties: lowest mean)."""
        cs = [c for c in self.failure_cases if self.kinds[c] in self.failure_kinds()]
        if not cs:
            return None
        return min(cs, key=lambda c: (int(np.min(self.dp_number(c))),
                                      float(np.min(self.wind_speed[c])),
                                      float(np.mean(self.wind_speed[c]))))

    def summary(self) -> dict:
        """Per case summaries, the worst single failure and the DNV numbers (A, B, C, D).

        A and B are the DP capability numbers of the intact vessel within +-30 deg of the bow
        and over all directions, C and D the same for the per-direction worst of the failure
        cases (DNV-ST-0111 [2.5], as transcribed; see doc/capability.md).
        """
        cases = {c: self.case_summary(c) for c in self.cases}
        worst = self.worst_single_failure()
        bow = np.abs(((self.directions_deg + 180.0) % 360.0) - 180.0) <= BOW_SECTOR_DEG + 1e-9
        num = {}
        if INTACT in self.wind_speed:
            d = self.dp_number(INTACT)
            num['A'] = int(d[bow].min()) if np.any(bow) else None
            num['B'] = int(d.min())
        cs = [c for c in self.failure_cases if self.kinds[c] in self.failure_kinds()]
        if cs:
            d = np.min([self.dp_number(c) for c in cs], axis=0)
            num['C'] = int(d[bow].min()) if np.any(bow) else None
            num['D'] = int(d.min())
        return {'cases': cases, 'worst_single_failure': worst, 'dp_capability_numbers': num}

    def rows(self) -> list[dict]:
        """One row per case and direction (the CSV table)."""
        out = []
        for c in self.cases:
            for k, d in enumerate(self.directions_deg):
                v = float(self.wind_speed[c][k])
                w = self.table.weather(v)
                out.append({'case': c, 'failed': '+'.join(self.failed[c]),
                            'direction_deg': float(d), 'wind_speed': round(v, 4),
                            'beaufort': self.table.band(v),
                            'dp_number': int(self.dp_number(c)[k]),
                            'hs': round(w.hs, 4), 'tp': round(w.tp, 4),
                            'current_speed': round(w.current_speed, 4),
                            'capped': bool(self.capped[c][k])})
        return out

    def to_dict(self) -> dict:
        """JSON-ready: settings, table, per case arrays and the summary."""
        t = self.table
        return {
            'standard': f'DNV-ST-0111 Level {self.level} (static balance of mean loads and '
                        'thrust)',
            'settings': self.settings,
            'table': {'source': t.source, 'dynamic_factor': t.dynamic_factor,
                      'beaufort': [int(x) for x in t.number],
                      'wind_speed': [float(x) for x in t.wind_speed],
                      'hs': [float(x) for x in t.hs],
                      'tp': [None if not math.isfinite(x) else float(x) for x in t.tp],
                      'current_speed': [float(x) for x in t.current_speed]},
            'directions_deg': [float(d) for d in self.directions_deg],
            'cases': {c: {'kind': self.kinds[c], 'failed': list(self.failed[c]),
                          'wind_speed': [round(float(v), 4) for v in self.wind_speed[c]],
                          'beaufort': [int(b) for b in self.beaufort(c)],
                          'dp_number': [int(b) for b in self.dp_number(c)],
                          'capped': [bool(x) for x in self.capped[c]]}
                      for c in self.cases},
            'summary': self.summary(),
        }


class Level1:
    """DP capability Level 1 of one vessel.

    Parameters
    ----------
    vessel : VesselModel
        The vessel (loads and thrusters).
    table : BeaufortTable, optional
        Weather table (default ``config/capability/beaufort.yaml``).
    utilisation : float
        Fraction of each thruster's max thrust the balance may use, in (0, 1].
    dynamic_factor : float, optional
        Factor on the summed loads; default the table's (1.25 in DNV-ST-0111).
    wave_drift_coefficient : float
        Mean wave drift force per Hs^2 (N/m^2).
    groups : mapping, optional
        Thruster groups that fail together: name -> thruster names.
    polygon_sides : int
        Sides of the azimuth thrust polygon of the allocator.
    tolerance : float
        Width of the final bisection bracket (m/s).
    scan_step : float
        Grid step of the scan before the bisection (m/s); the table's rows are on the grid too.

    Raises
    ------
    ValueError
        Utilisation outside (0, 1], unknown thruster in a group, bad numbers.
    """

    def __init__(self, vessel: VesselModel, table: BeaufortTable | None = None, *,
                 utilisation: float = 1.0, dynamic_factor: float | None = None,
                 wave_drift_coefficient: float = DEFAULT_WAVE_DRIFT,
                 groups: Mapping[str, Iterable[str]] | None = None, polygon_sides: int = 16,
                 tolerance: float = 0.01, scan_step: float = 1.0):
        self.vessel = vessel
        self.table = load_beaufort() if table is None else table
        self.utilisation = check_utilisation(utilisation)
        k = self.table.dynamic_factor if dynamic_factor is None else dynamic_factor
        if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
            raise ValueError(f'dynamic_factor must be > 0, got {dynamic_factor!r}')
        self.dynamic_factor = float(k)
        c = wave_drift_coefficient
        if not (isinstance(c, (int, float)) and math.isfinite(c) and c >= 0):
            raise ValueError(f'wave_drift_coefficient must be >= 0, got {c!r}')
        self.wave_drift_coefficient = float(c)
        for key, val in (('tolerance', tolerance), ('scan_step', scan_step)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ValueError(f'{key} must be > 0, got {val!r}')
        self.tolerance = float(tolerance)
        self.scan_step = float(scan_step)
        self.layout = scaled_layout(vessel.layout, self.utilisation)
        self.allocator = ThrustAllocator(self.layout, polygon_sides=polygon_sides)
        names = self.layout.names
        self.groups = check_groups(groups, names)
        self.case_failed: dict[str, tuple[str, ...]] = {INTACT: ()}
        self.case_kind: dict[str, str] = {INTACT: INTACT}
        for n in names:
            self.case_failed[n] = (n,)
            self.case_kind[n] = 'thruster'
        for g, ms in self.groups.items():
            self.case_failed[g] = ms
            self.case_kind[g] = 'group'
        self._masks = {c: self.allocator.failed_mask(list(f)) for c, f in self.case_failed.items()}
        grid = np.concatenate((self.table.wind_speed,
                               np.arange(0.0, self.table.max_wind_speed, self.scan_step)))
        self._grid = np.unique(np.round(grid, 9))

    @property
    def cases(self) -> list[str]:
        """Case names: intact, each thruster, each group."""
        return list(self.case_failed)

    def _mask(self, case: str) -> np.ndarray:
        try:
            return self._masks[case]
        except KeyError:
            raise ValueError(f'unknown case "{case}"; known: {", ".join(self.cases)}') from None

    def loads(self, direction_deg: float, wind_speed: float) -> Loads:
        """Unfactored loads at a direction (deg) and wind speed (table-coupled weather)."""
        return environmental_loads(self.vessel, math.radians(direction_deg),
                                   self.table.weather(wind_speed), self.wave_drift_coefficient)

    def required_thrust(self, direction_deg: float, wind_speed: float) -> np.ndarray:
        """tau [X, Y, N] the thrusters must give: -dynamic_factor * total load."""
        return -self.dynamic_factor * self.loads(direction_deg, wind_speed).total

    def feasible(self, direction_deg: float, wind_speed: float, case: str = INTACT) -> bool:
        """Whether the allocator balances the loads within the (scaled) thrust limits."""
        tau = self.required_thrust(direction_deg, wind_speed)
        return bool(self.allocator.allocate(tau, failed=self._mask(case)).feasible)

    def limit(self, direction_deg: float, case: str = INTACT) -> tuple[float, bool]:
        """Limiting wind speed (m/s) of one direction and case, and whether it is capped."""
        self._mask(case)
        lo = 0.0
        hi = None
        for v in self._grid:
            if self.feasible(direction_deg, v, case):
                lo = float(v)
            else:
                hi = float(v)
                break
        if hi is None:
            return self.table.max_wind_speed, True
        if hi == 0.0:                      # not even calm water (cannot happen with zero loads)
            return 0.0, False
        while hi - lo > self.tolerance:
            mid = 0.5 * (lo + hi)
            if self.feasible(direction_deg, mid, case):
                lo = mid
            else:
                hi = mid
        return lo, False

    def run(self, directions_deg: Sequence[float] | None = None,
            cases: Sequence[str] | None = None, step_deg: float = 10.0) -> Level1Result:
        """Limits for every direction and case.

        Parameters
        ----------
        directions_deg : sequence of float, optional
            Directions (deg); default 0, step_deg, ..., < 360.
        cases : sequence of str, optional
            Case names (default all: intact, every thruster, every group).
        step_deg : float
            Direction step when ``directions_deg`` is not given (divides 360 or not).
        """
        d = directions(directions_deg, step_deg)
        cs = self.cases if cases is None else list(cases)
        for c in cs:
            self._mask(c)
        ws, cap = {}, {}
        for c in cs:
            lim = [self.limit(x, c) for x in d]
            ws[c] = np.array([v for v, _ in lim])
            cap[c] = np.array([k for _, k in lim])
        settings = {
            'vessel': self.vessel.name, 'utilisation': self.utilisation,
            'dynamic_factor': self.dynamic_factor,
            'wave_drift_coefficient': self.wave_drift_coefficient,
            'polygon_sides': self.allocator.polygon_sides, 'tolerance': self.tolerance,
            'scan_step': self.scan_step,
            'thrusters': {t.name: {'type': t.kind, 'x': t.x, 'y': t.y,
                                   'max_thrust': t.max_thrust / self.utilisation,
                                   'usable_thrust': t.max_thrust}
                          for t in self.layout.thrusters},
            'groups': {g: list(m) for g, m in self.groups.items()},
        }
        return Level1Result(d, ws, cap, {c: self.case_failed[c] for c in cs},
                            {c: self.case_kind[c] for c in cs}, self.table, settings)
