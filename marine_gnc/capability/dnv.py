"""DP capability Level 1 and Level 2 by DNV-ST-0111 (Edition December 2021).

:class:`DNVCapability` runs, for every environment direction and every case (intact, each
thruster, each redundancy group of the vessel file), the static balance of the factored loads
against the effective thrust (:mod:`marine_gnc.capability.dnv_st_0111`):

* Level 1 ([3]): the standard's load formulas [3.5]-[3.7] from the main particulars, the
  environment of Table 2-1 row by row; the DP capability number of a direction is the last row
  that balances, counted up from Beaufort 1 ([2.4.4]).
* Level 2 ([4]): the same balance with the vessel's own load models -- the project's wind
  coefficients (Fossen 2021, Section 10.1) and the hull's current loads
  (:func:`marine_gnc.capability.level1.environmental_loads`), the mean wave drift from the vessel
  file's drift coefficients (``dp.wave_drift``: per Hs^2, by Tp and direction) or, where the
  file has none, the Level 1 formula [3.7] (stated in the result's settings).

Both use the same thrust: nominal thrust [3.9.2], beta_misc [3.9.3] times beta_vent [3.9.4] at
the weather and direction, forbidden sectors [3.11.2] and flushing sectors [3.11.3] of the
working thrusters, and the usable power of each working redundancy group [3.12.3]. Between the
rows of the weather table the weather is interpolated in the wind speed
(:meth:`marine_gnc.capability.level1.BeaufortTable.weather`) to report a continuous limiting wind
speed (this package's choice, for the polar plot and for comparing the levels); the numbers
come from the rows only.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Sequence

import numpy as np

from marine_gnc.capability import dnv_st_0111 as dnv
from marine_gnc.capability.level1 import (BeaufortTable, directions, INTACT, Level1Result, Weather,
                                          environmental_loads, load_beaufort)
from marine_gnc.core.config import Section, load_yaml, resolve
from marine_gnc.models.vessel import load_vessel

LEVELS = (1, 2)


class DriftTable:
    """Mean wave-drift coefficients per Hs^2 (N/m^2, N m/m^2) by Tp and direction (Level 2).

    Read from ``dp.wave_drift`` of a vessel file: ``tp`` (s), ``directions_deg`` (from,
    clockwise, 0..180; port side mirrored) and ``X``, ``Y``, ``N`` tables (rows tp, columns
    direction) in FRD for waves from starboard. Interpolated bilinearly, held at the ends.
    """

    def __init__(self, sec: Section):
        self.tp = np.asarray(sec.array('tp'), float).ravel()
        self.dirs = np.asarray(sec.array('directions_deg'), float).ravel()
        shape = (self.tp.size, self.dirs.size)
        self.tabs = [np.asarray(sec.array(k, shape), float) for k in ('X', 'Y', 'N')]
        if np.any(np.diff(self.tp) <= 0) or np.any(np.diff(self.dirs) <= 0) or \
                self.dirs[0] < 0 or self.dirs[-1] > 180:
            raise sec.error('directions_deg', 'tp and directions_deg must increase; '
                                              'directions within 0..180 deg')

    def load(self, hs: float, tp: float, direction: float) -> np.ndarray:
        d = math.degrees(direction) % 360.0
        port = d > 180.0
        d = 360.0 - d if port else d
        out = []
        for k, t in enumerate(self.tabs):
            col = np.array([np.interp(d, self.dirs, row) for row in t])
            v = float(np.interp(tp, self.tp, col)) * hs ** 2
            out.append(-v if (port and k > 0) else v)
        return np.array(out)


class DNVCapability:
    """DNV-ST-0111 Level 1 or Level 2 capability of one vessel.

    Parameters
    ----------
    dp_vessel : DPVessel
        Main particulars, thrusters, redundancy groups (:func:`load_dp_vessel`).
    level : int
        1 (the standard's formulas) or 2 (the vessel's own load models).
    table : BeaufortTable, optional
        Weather (default Table 2-1, ``config/capability/beaufort.yaml``; a site table for
        Level 2-site).
    model : VesselModel, optional
        The vessel's load models; required for Level 2.
    drift : DriftTable, optional
        Level 2 drift coefficients; None: the Level 1 formula [3.7].
    dynamic_factor : float
        Factor on the summed loads (1.25, [3.2.2]).
    tolerance : float
        Bisection bracket of the continuous limit between two rows (m/s).
    ventilation, flushing, power : bool
        Switch the [3.9.4] ventilation loss, the [3.11.3] flushing sectors and the [3.12]
        power limits on (the standard) or off (for comparisons).
    """

    def __init__(self, dp_vessel: dnv.DPVessel, level: int = 1, table: BeaufortTable | None = None,
                 *, model=None, drift: DriftTable | None = None,
                 dynamic_factor: float = dnv.DYNAMIC_FACTOR, tolerance: float = 0.05,
                 ventilation: bool = True, flushing: bool = True, power: bool = True):
        if level not in LEVELS:
            raise ValueError(f'level must be 1 or 2, got {level!r}')
        if level == 2 and model is None:
            raise ValueError('Level 2 needs the vessel\'s load models (model)')
        if not (math.isfinite(dynamic_factor) and dynamic_factor > 0):
            raise ValueError(f'dynamic_factor must be > 0, got {dynamic_factor!r}')
        self.vessel = dp_vessel
        self.level = level
        self.table = load_beaufort() if table is None else table
        self.model = model
        self.drift = drift
        self.dynamic_factor = float(dynamic_factor)
        self.tolerance = float(tolerance)
        self.ventilation = ventilation
        self.flushing = flushing
        self.power = power
        names = dp_vessel.names
        self.case_failed: dict[str, tuple[str, ...]] = {INTACT: ()}
        self.case_kind: dict[str, str] = {INTACT: INTACT}
        for n in names:
            self.case_failed[n] = (n,)
            self.case_kind[n] = 'thruster'
        for g in dp_vessel.groups:
            key = g.name if g.name not in self.case_failed else f'group_{g.name}'
            self.case_failed[key] = tuple(g.thrusters)
            self.case_kind[key] = 'group'
        self._group_of_case = {k: g.name for k, g in zip(
            [c for c in self.case_failed if self.case_kind[c] == 'group'], dp_vessel.groups)}
        self._nominal = {t.name: (dnv.nominal_thrust(t), dnv.nominal_thrust(t, reverse=True))
                         for t in dp_vessel.thrusters}

    @property
    def cases(self) -> list[str]:
        return list(self.case_failed)

    # ------------------------------------------------------------------ loads
    def load_parts(self, direction_deg: float, w: Weather) -> dict[str, np.ndarray]:
        """Unfactored FRD loads {'wind', 'current', 'waves'} of one weather and direction."""
        b = math.radians(direction_deg)
        m = self.vessel.main
        if self.level == 1:
            wind = dnv.wind_load(m, w.wind_speed, b)
            cur = dnv.current_load(m, w.current_speed, b)
        else:
            lo = environmental_loads(self.model, b, w, 0.0)
            wind, cur = lo.wind, lo.current
        if self.level == 2 and self.drift is not None:
            waves = self.drift.load(w.hs, w.tp, b)
        else:
            waves = dnv.wave_drift_load(m, w.hs, w.tp, b)
        return {'wind': wind, 'current': cur, 'waves': waves}

    def required(self, direction_deg: float, w: Weather) -> np.ndarray:
        """The FRD force the thrusters must give: -dynamic factor x the summed loads."""
        p = self.load_parts(direction_deg, w)
        return -self.dynamic_factor * (p['wind'] + p['current'] + p['waves'])

    # ------------------------------------------------------------------ thrust
    def loss_factors(self, direction_deg: float, w: Weather) -> dict[str, float]:
        """beta_T = beta_misc x beta_vent per thruster ([3.9.5])."""
        b = math.radians(direction_deg)
        out = {}
        for t in self.vessel.thrusters:
            v = dnv.ventilation_factor(t, self.vessel.main, w.hs, w.tp, b) \
                if self.ventilation else 1.0
            out[t.name] = dnv.BETA_MISC * v
        return out

    def balance(self, case: str, direction_deg: float, w: Weather) -> dnv.Balance:
        """The thrust side of one case at one weather and direction."""
        failed = set(self.case_failed[case])
        work = [t for t in self.vessel.thrusters if t.name not in failed]
        beta = self.loss_factors(direction_deg, w)
        cap = [(self._nominal[t.name][0] * beta[t.name],
                self._nominal[t.name][1] * beta[t.name]) for t in work]
        zones = {t.name: list(t.forbidden) for t in work}
        if self.flushing:
            for k, v in dnv.flushing_sectors(work).items():
                zones[k] += v
        power = None
        if self.power:
            lost = {self._group_of_case[case]} if case in self._group_of_case else set()
            power = dnv.usable_power(self.vessel.groups,
                                     [g.name for g in self.vessel.groups if g.name not in lost])
        return dnv.Balance(work, cap, zones, power)

    def feasible(self, direction_deg: float, w: Weather, case: str = INTACT) -> bool:
        """Whether the case balances the factored loads of one weather and direction."""
        ok, _ = self.balance(case, direction_deg, w).solve(self.required(direction_deg, w))
        return ok

    # ------------------------------------------------------------------ search
    def limit(self, direction_deg: float, case: str = INTACT) -> tuple[int, float, bool]:
        """DP capability number (rows counted up from Beaufort 1), the continuous limiting
        wind speed (m/s) and whether the table's top row holds (capped)."""
        t = self.table
        n = 0
        for k in range(1, len(t.number)):
            if not self.feasible(direction_deg, t.row(k), case):
                break
            n = k
        if n == len(t.number) - 1:
            return n, t.max_wind_speed, True
        lo, hi = float(t.wind_speed[n]), float(t.wind_speed[n + 1])
        while hi - lo > self.tolerance:
            mid = 0.5 * (lo + hi)
            if self.feasible(direction_deg, t.weather(mid), case):
                lo = mid
            else:
                hi = mid
        return n, lo, False

    def run(self, directions_deg: Sequence[float] | None = None,
            cases: Sequence[str] | None = None, step_deg: float = 10.0) -> Level1Result:
        """Numbers and limits for every direction and case (default 0..350 deg step 10,
        [2.4.6]; all cases)."""
        d = directions(directions_deg, step_deg)
        cs = self.cases if cases is None else list(cases)
        for c in cs:
            if c not in self.case_failed:
                raise ValueError(f'unknown case "{c}"; known: {", ".join(self.cases)}')
        ws, cap, num = {}, {}, {}
        for c in cs:
            lim = [self.limit(x, c) for x in d]
            num[c] = np.array([n for n, _, _ in lim], dtype=int)
            ws[c] = np.array([v for _, v, _ in lim])
            cap[c] = np.array([k for _, _, k in lim])
        res = Level1Result(d, ws, cap, {c: self.case_failed[c] for c in cs},
                           {c: self.case_kind[c] for c in cs}, self.table, self.settings())
        res.numbers = num
        res.level = self.level
        return res

    def settings(self) -> dict:
        """The inputs and assumptions, for the JSON and the report."""
        m = self.vessel.main
        calm = self.table.row(0)
        beta0 = self.loss_factors(0.0, calm)
        return {
            'vessel': self.vessel.name, 'vessel_file': self.vessel.file,
            'vessel_source': self.vessel.source, 'level': self.level,
            'dynamic_factor': self.dynamic_factor, 'utilisation': 1.0,
            'wave_drift_coefficient': None,
            'loads': ('DNV-ST-0111 [3.5]-[3.7] from the main particulars' if self.level == 1
                      else 'vessel models: wind (Fossen 2021 Sec. 10.1), current (hull '
                      'cross-flow and surge drag, Munk moment),'
                      + (' wave drift from dp.wave_drift' if self.drift is not None
                         else ' wave drift by the Level 1 formula [3.7] (no drift table)')),
            'ventilation': self.ventilation, 'flushing': self.flushing, 'power': self.power,
            'tolerance': self.tolerance,
            'main': {'Lpp': m.lpp, 'B': m.breadth, 'T': m.draught, 'Los': m.los,
                     'x_Los': m.x_los, 'bow_angle_deg': round(math.degrees(m.bow_angle), 4),
                     'A_WLaft': m.a_wl_aft, 'C_WLaft': round(m.c_wl_aft, 4),
                     'A_F_wind': m.af_wind, 'A_L_wind': m.al_wind, 'x_L_wind': m.xl_wind,
                     'A_L_current': m.al_current, 'x_L_current': m.xl_current},
            'thrusters': {t.name: {
                'type': t.kind, 'x': t.x, 'y': t.y, 'z': t.z, 'power_kw': t.power_kw,
                'diameter': t.diameter, 'ducted': t.ducted, 'pitch': t.pitch,
                'inlet': t.inlet if t.kind == 'tunnel' else None, 'group': t.group,
                'nominal_thrust': round(self._nominal[t.name][0], 1),
                'nominal_thrust_reversed': round(self._nominal[t.name][1], 1),
                'effective_thrust_calm': round(self._nominal[t.name][0] * beta0[t.name], 1),
                'forbidden_deg': [list(z) for z in t.forbidden]}
                for t in self.vessel.thrusters},
            'groups': {g.name: {'thrusters': list(g.thrusters), 'power_kw': g.power_kw}
                       for g in self.vessel.groups},
        }

    def load_rows(self, result: Level1Result, case: str = INTACT) -> list[dict]:
        """Per direction: the loads of the first row the case does not hold (or the top row):
        wind, current, waves, the factored total the thrusters must give (kN, kN m); and each
        thruster's utilisation at the last row held."""
        out = []
        t = self.table
        for k, d in enumerate(result.directions_deg):
            n = int(result.numbers[case][k])
            row = min(n + 1, len(t.number) - 1)
            w = t.row(row)
            p = self.load_parts(float(d), w)
            tau = self.required(float(d), w)
            ok, r = self.balance(case, float(d), w).solve(tau)
            item = {'direction_deg': float(d), 'beaufort': row, 'held': bool(ok)}
            for key in ('wind', 'current', 'waves'):
                item.update({f'{key}_{a}': round(float(v) * 1e-3, 3)
                             for a, v in zip('XYN', p[key])})
            item.update({f'required_{a}': round(float(v) * 1e-3, 3) for a, v in zip('XYN', tau)})
            # thrust utilisation ([2.4.6]) at the last row held: |f| / effective thrust of one
            # allocation (the least total utilisation), 0 for a failed thruster
            util = {x.name: 0.0 for x in self.vessel.thrusters}
            if n >= 1:
                wh = t.row(n)
                bal = self.balance(case, float(d), wh)
                ok_h, r_h = bal.solve(self.required(float(d), wh), best=True)
                if ok_h and r_h is not None:
                    util.update({x.name: round(max(float(u), 0.0), 3)
                                 for x, u in zip(bal.thrusters, r_h)})
            item['utilisation_beaufort'] = n
            item.update({f'util_{k}': v for k, v in util.items()})
            out.append(item)
        return out


def model_for_level2(name: str):
    """The vessel's load models and its drift table (or None), for Level 2.

    The model is :func:`marine_gnc.models.vessel.load_vessel` with the linear damping taken
    out: the current load is the hull's quadratic cross-flow and surge drag and the Munk
    moment of its added mass, -(C_A(nu_r) nu_r + D_nl(nu_r) nu_r) at rest in the current. The
    linear damping D is identified for the low-frequency motion about the setpoint; as a
    current load it gives 3.7 times the standard's beam load at 0.75 m/s (issue 27).
    """
    model = load_vessel(name)
    model = replace(model, D_lin=np.zeros((3, 3)))
    path = resolve('vessels', name)
    root = Section(load_yaml(path), path)
    dp = root.sub('dp')
    drift = DriftTable(dp.sub('wave_drift')) if dp.has('wave_drift') else None
    return model, drift
