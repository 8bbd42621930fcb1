"""DNV-ST-0111 (Edition December 2021) DP capability: the standard's formulas and thrust balance.

Level 1 is prescriptive ([3.2.1]: the formulas "shall be strictly followed"): the environment
of Table 2-1 per Beaufort number (:class:`marine_gnc.capability.level1.BeaufortTable`), the wind,
current and wave-drift loads of [3.5]-[3.7] from the vessel's main particulars, summed and
multiplied by the dynamic factor 1.25 ([3.2.2]), against the effective thrust of [3.9]
(nominal thrust from power and propeller diameter, Tables 3-1 to 3-4; miscellaneous loss
0.9; ventilation loss) inside the forbidden sectors of [3.11.2]-[3.11.3] and, where the vessel
file gives them, the power of each switchboard less the 10 % of [3.12.3]. The DP capability
number of a direction is the last row of Table 2-1 that balances, counted up from the lowest
([2.2.2], [2.4.4]); the notation is DP capability-L1 (A, B, C, D) ([2.5]): A and B the intact
numbers within +-30 deg of the bow and over 360 deg, C and D the same for the worst-case single
failure (here: the per-direction worst of the failure groups of the vessel file).

Coordinates. The standard's frame ([2.8.2]) has x forward, y to port, z up from the base line,
origin at Lpp/2 on the centre line; environment directions are where the weather comes *from*,
clockwise from the bow (0 head-on, 90 deg from starboard). This module returns loads in the
package's BODY frame FRD (x forward, y to starboard, yaw moment positive bow to starboard), with
the origin at Lpp/2: X is the standard's FX, Y = -FY and N = -MZ. Thruster positions in the
vessel file are FRD (x from Lpp/2, y to starboard) and z above the base line. A thrust angle is
measured from ahead towards starboard (FRD), as the allocator's azimuth angle.

The formulas were checked against two independent public transcriptions of the standard (see
doc/capability.md, "Sources and what is not confirmed"); the PDF itself could not be opened
here. Pure numpy/scipy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import math
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linprog

from marine_gnc.core.config import Section, load_yaml, resolve

#: Air and sea water density (kg/m^3), [3.5] and [3.6].
RHO_AIR = 1.226
RHO_WATER = 1026.0
#: Gravity (m/s^2) in the wave-drift formula [3.7] (the standard fixes no value).
G = 9.81
#: Tp = 1.4049 Tz for the standard's wave spectrum, [3.3.3].
TP_OVER_TZ = 1.4049
#: Dynamic factor on the sum of wind, current and wave loads at Level 1, [3.2.2].
DYNAMIC_FACTOR = 1.25
#: Miscellaneous thrust loss factor, [3.9.3].
BETA_MISC = 0.9
#: Ventilation-loss constants k_V1..k_V5, [3.9.4].
K_V = (2.0, 1.5, 15.2, 0.85, 0.38)
#: A thruster may not flush a working one closer than this many of its diameters, [3.11.3].
FLUSHING_DISTANCE_D = 15.0
#: Share of each redundancy group's generated power kept for hotel loads, [3.12.3].
POWER_RESERVE = 0.10
#: Half-width of the sector around the bow of the numbers A and C (deg), [2.5].
BOW_SECTOR_DEG = 30.0

#: eta_1 of Table 3-1 (N / (m kW)^(2/3)).
ETA1 = {'open': 800.0, 'ducted': 1200.0, 'tunnel': 900.0, 'contra_rotating': 950.0}
#: eta_2 of tunnel thrusters by inlet shape, Table 3-2 (the same both ways).
ETA2_TUNNEL = {'broken': 1.0, 'rounded': 1.07, 'other': 0.93}
#: eta_2 of reversed thrust of propellers, Table 3-3, by (pitch, ducted); forward is 1.0.
ETA2_REVERSED = {('FPP', False): 0.9, ('FPP', True): 0.7, ('CPP', False): 0.65,
                 ('CPP', True): 0.5}
#: Mechanical efficiency eta_M, Table 3-4.
ETA_M = {'tunnel': 0.93, 'azimuth': 0.93, 'main': 0.97, 'pod': 0.98}

KINDS = ('tunnel', 'azimuth', 'main')


# --------------------------------------------------------------------------- vessel data
@dataclass(frozen=True)
class MainParticulars:
    """The hull data Level 1 needs (DNV-ST-0111 Table A-2), SI units, angles in rad.

    Attributes
    ----------
    lpp, breadth, draught : float
        Length between perpendiculars, breadth and draught at the water line (m).
    los, x_los : float
        Length of the submerged hull and the position of its midpoint forward of Lpp/2 (m).
    bow_angle : float
        Angle of the water line at the bow (rad), Figure 3-2.
    a_wl_aft : float
        Water plane area aft of Lpp/2 (m^2).
    af_wind, al_wind, xl_wind : float
        Frontal and lateral projected wind areas (m^2) and the lateral area's centre forward
        of Lpp/2 (m).
    al_current, xl_current : float
        Lateral submerged area (m^2) and its centre forward of Lpp/2 (m).
    """

    lpp: float
    breadth: float
    draught: float
    los: float
    x_los: float
    bow_angle: float
    a_wl_aft: float
    af_wind: float
    al_wind: float
    xl_wind: float
    al_current: float
    xl_current: float

    @property
    def c_wl_aft(self) -> float:
        """Water plane coefficient aft of Lpp/2, limited to [0.85, 1.15] ([3.7])."""
        return min(max(self.a_wl_aft / (0.5 * self.lpp * self.breadth), 0.85), 1.15)


@dataclass(frozen=True)
class DPThruster:
    """One actuator with the data [3.9]-[3.11] need (Table A-3).

    Attributes
    ----------
    name, kind : str
        Kind ``tunnel`` (force along y both ways), ``azimuth`` (any direction) or ``main``
        (shaft line, along x, forward and reversed).
    x, y, z : float
        FRD position from Lpp/2 (m) and height of the shaft above the base line (m).
    power_kw : float
        Brake power available in DP, P_B (kW).
    diameter : float
        Propeller diameter (m).
    ducted : bool
    pitch : str
        ``FPP`` or ``CPP``.
    inlet : str
        Tunnel inlet shape of Table 3-2: ``broken``, ``rounded`` or ``other``.
    group : str
        Redundancy group (switchboard) it is powered from.
    forbidden : tuple of (float, float)
        Forbidden thrust-direction sectors (deg, from, to, FRD clockwise from ahead), [3.11.2].
    max_thrust : float or None
        Nominal thrust (N) given instead of the [3.9.2] formula (e.g. a maker's figure).
    """

    name: str
    kind: str
    x: float
    y: float
    z: float
    power_kw: float
    diameter: float
    ducted: bool = False
    pitch: str = 'FPP'
    inlet: str = 'other'
    group: str = ''
    forbidden: tuple = ()
    max_thrust: float | None = None


@dataclass(frozen=True)
class RedundancyGroup:
    """A redundancy group: its thrusters fail together; ``power_kw`` its generated power
    (None: no power limit)."""

    name: str
    thrusters: tuple
    power_kw: float | None = None


@dataclass(frozen=True)
class DPVessel:
    """Main particulars, thrusters and redundancy groups of a vessel file's ``dp`` data."""

    name: str
    main: MainParticulars
    thrusters: tuple
    groups: tuple
    source: str = ''
    file: str = ''

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.thrusters]


#: Keys of the ``dp`` section Level 1 needs ([3.5]-[3.7]) and what they are.
DP_MAIN_KEYS = {
    'Lpp': 'length between perpendiculars (m)', 'B': 'breadth at the water line (m)',
    'T': 'draught (m)', 'Los': 'submerged length (m)',
    'x_Los': 'midpoint of Los forward of Lpp/2 (m)', 'bow_angle_deg': 'bow angle (deg)',
    'A_WLaft': 'water plane area aft of Lpp/2 (m^2)', 'A_F_wind': 'frontal wind area (m^2)',
    'A_L_wind': 'lateral wind area (m^2)', 'x_L_wind': 'its centre forward of Lpp/2 (m)',
    'A_L_current': 'lateral submerged area (m^2)',
    'x_L_current': 'its centre forward of Lpp/2 (m)',
}


def load_dp_vessel(name: str = 'psv_mmc887', level: int = 1) -> DPVessel:
    """Read the DNV-ST-0111 data of ``config/vessels/<name>.yaml`` (or a path).

    The file needs a ``dp`` mapping with the main particulars of :data:`DP_MAIN_KEYS` and the
    redundancy groups, and a ``dnv`` mapping on each thruster (power, diameter, height,
    group).

    Raises
    ------
    ConfigError
        One line naming the file and the key; a craft with no ``dp`` data (a model ship, a
        ship without DP thrusters) is named as not a DP vessel, and a missing main particular
        names the level that needs it.
    """
    path = resolve('vessels', name)
    raw = load_yaml(path)
    root = Section(raw, path)
    _check_dp_vessel(root, raw, path, level)
    dp = root.sub('dp')
    main = _main_particulars(dp, level)
    thr = [_dp_thruster(s, level) for s in root.items('thrusters')]
    if not thr:
        raise root.error('thrusters', 'no thrusters')
    groups = _redundancy_groups(dp.sub('groups'), thr)
    return DPVessel(root.string('name', path.stem), main, tuple(thr), groups,
                    root.string('description', ''), str(path))


def _check_dp_vessel(root: Section, raw: dict, path, level: int) -> None:
    """ConfigError unless the vessel file has DP thrusters and a ``dp`` mapping.

    Parameters
    ----------
    root : Section
        The whole file.
    raw : dict
        Its YAML.
    path : pathlib.Path
        The file.
    level : int
        The DP capability level asking (named in the message).
    """
    what = raw.get('description') if isinstance(raw.get('description'), str) else path.stem
    thr_raw = raw.get('thrusters')
    if not (isinstance(thr_raw, list) and any(isinstance(t, dict) and t.get('type') in KINDS
                                              for t in thr_raw)):
        raise root.error('thrusters', f'not a DP vessel: {what} has no DP thrusters (tunnel, '
                                      'azimuth or main); DNV-ST-0111 capability is for DP '
                                      'vessels')
    if not root.has('dp'):
        raise root.error('dp', f'missing: the main particulars ({", ".join(DP_MAIN_KEYS)}) and '
                               f'redundancy groups DP capability Level {level} needs '
                               '(DNV-ST-0111 [3.5]-[3.7], Table A-2)')


def _main_particulars(dp: Section, level: int) -> MainParticulars:
    """The main particulars of the ``dp`` mapping ([3.5]-[3.7], Table A-2).

    Parameters
    ----------
    dp : Section
        The ``dp`` mapping of the vessel file.
    level : int
        The DP capability level asking (named in the message of a missing key).

    Returns
    -------
    MainParticulars
    """
    for k, what in DP_MAIN_KEYS.items():
        if not dp.has(k):
            raise dp.error(k, f'missing: {what}, needed by DP capability Level {level} '
                              '(DNV-ST-0111 [3.5]-[3.7])')
    return MainParticulars(
        lpp=dp.number('Lpp', positive=True), breadth=dp.number('B', positive=True),
        draught=dp.number('T', positive=True), los=dp.number('Los', positive=True),
        x_los=dp.number('x_Los'), bow_angle=math.radians(dp.number('bow_angle_deg',
                                                                   positive=True)),
        a_wl_aft=dp.number('A_WLaft', positive=True),
        af_wind=dp.number('A_F_wind', positive=True),
        al_wind=dp.number('A_L_wind', positive=True), xl_wind=dp.number('x_L_wind'),
        al_current=dp.number('A_L_current', positive=True),
        xl_current=dp.number('x_L_current'))


def _dp_thruster(s: Section, level: int) -> DPThruster:
    """One thruster of the vessel file with its ``dnv`` data ([3.9]).

    Parameters
    ----------
    s : Section
        The thruster's mapping.
    level : int
        The DP capability level asking (named in the message of missing ``dnv`` data).

    Returns
    -------
    DPThruster
    """
    tname = s.string('name')
    if not s.has('dnv'):
        raise s.error('dnv', f'missing: DNV-ST-0111 data of thruster "{tname}" (power_kw, '
                             f'diameter, z, group), needed by Level {level} ([3.9])')
    d = s.sub('dnv')
    kind = s.string('type', choices=KINDS)
    zones = []
    for i, z in enumerate(d.raw('forbidden_deg', []) or []):
        if not (isinstance(z, list) and len(z) == 2
                and all(isinstance(a, (int, float)) for a in z)):
            raise d.error(f'forbidden_deg[{i}]', 'expected [from_deg, to_deg]')
        zones.append((float(z[0]), float(z[1])))
    return DPThruster(
        name=tname, kind=kind, x=s.number('x'), y=s.number('y'),
        z=d.number('z', nonneg=True), power_kw=d.number('power_kw', positive=True),
        diameter=d.number('diameter', positive=True), ducted=d.boolean('ducted', False),
        pitch=d.string('pitch', 'FPP', choices=('FPP', 'CPP')),
        inlet=d.string('inlet', 'other', choices=tuple(ETA2_TUNNEL)),
        group=d.string('group'), forbidden=tuple(zones),
        max_thrust=(d.number('nominal_thrust', positive=True)
                    if d.has('nominal_thrust') else None))


def _redundancy_groups(gsec: Section, thr: list[DPThruster]) -> tuple:
    """The redundancy groups of ``dp.groups``, one per group the thrusters name (sorted).

    Parameters
    ----------
    gsec : Section
        The ``dp.groups`` mapping.
    thr : list of DPThruster

    Returns
    -------
    tuple of RedundancyGroup

    Raises
    ------
    ConfigError
        A group of a thruster missing, or a group no thruster is in.
    """
    groups = []
    known = {t.group for t in thr}
    for g in sorted(known):
        gs = gsec.sub(g, {}) if gsec.has(g) else None
        if gs is None:
            raise gsec.error(g, f'missing: redundancy group "{g}" of thruster(s) '
                                f'{", ".join(t.name for t in thr if t.group == g)}')
        pw = gs.number('power_kw', positive=True) if gs.has('power_kw') else None
        groups.append(RedundancyGroup(g, tuple(t.name for t in thr if t.group == g), pw))
    for g in gsec.data:
        if g not in known:
            raise gsec.error(str(g), 'no thruster is in this group')
    return tuple(groups)


# --------------------------------------------------------------------------- loads
def fold(direction: float) -> float:
    """The ``dir`` of [3.5]-[3.7]: the direction (rad, in [0, 2 pi)) folded onto [0, pi]."""
    d = direction % (2.0 * math.pi)
    return d if d <= math.pi else 2.0 * math.pi - d


def _frd(fx: float, fy_dnv: float, mz_dnv: float) -> np.ndarray:
    """The standard's (y to port, z up) forces as FRD [X, Y, N]."""
    return np.array([fx, -fy_dnv, -mz_dnv])


def wind_load(main: MainParticulars, wind_speed: float, direction: float) -> np.ndarray:
    """Level 1 wind load, DNV-ST-0111 [3.5], FRD [X, Y, N] (N, N, N m).

        FX = 1/2 rho_air V^2 A_F (-0.7 cos beta)
        FY = 1/2 rho_air V^2 A_L ( 0.9 sin beta)
        MZ = FY (x_L + 0.3 (1 - 2 dir/pi) Lpp)

    Parameters
    ----------
    main : MainParticulars
    wind_speed : float
        Mean wind speed 10 m above the sea (m/s).
    direction : float
        Where the wind comes from, clockwise from the bow (rad).
    """
    q = 0.5 * RHO_AIR * wind_speed ** 2
    fx = q * main.af_wind * (-0.7 * math.cos(direction))
    fy = q * main.al_wind * (0.9 * math.sin(direction))
    mz = fy * (main.xl_wind + 0.3 * (1.0 - 2.0 * fold(direction) / math.pi) * main.lpp)
    return _frd(fx, fy, mz)


def current_load(main: MainParticulars, current_speed: float, direction: float) -> np.ndarray:
    """Level 1 current load, DNV-ST-0111 [3.6], FRD [X, Y, N].

        FX = 1/2 rho_w Vc^2 B T (-0.07 cos beta)
        FY = 1/2 rho_w Vc^2 A_Lc (0.6 sin beta)
        MZ = FY (x_Lc + max(-0.2, min(0.25, 0.4 (1 - 2 dir/pi))) Lpp)
    """
    q = 0.5 * RHO_WATER * current_speed ** 2
    fx = q * main.breadth * main.draught * (-0.07 * math.cos(direction))
    fy = q * main.al_current * (0.6 * math.sin(direction))
    shift = min(max(0.4 * (1.0 - 2.0 * fold(direction) / math.pi), -0.2), 0.25)
    return _frd(fx, fy, fy * (main.xl_current + shift * main.lpp))


def period_factor(t: float) -> float:
    """f(T') of [3.7]: 1 below T' = 1, T'^-3 exp(1 - T'^-3) above."""
    return 1.0 if t < 1.0 else t ** -3 * math.exp(1.0 - t ** -3)


def wave_drift_load(main: MainParticulars, hs: float, tp: float, direction: float) -> np.ndarray:
    """Level 1 mean wave-drift load, DNV-ST-0111 [3.7], FRD [X, Y, N].

        FX = 1/2 rho_w g Hs^2 B 0.09 h1 h2 f(T_surge)
        FY = 1/2 rho_w g Hs^2 Los 0.09 sin beta f(T_sway)
        MZ = FY (x_Los + (0.05 - 0.14 dir/pi) Los)
        h1 = h1a + dir/pi (h1b - h1a), h1a = 0.8 alpha_bow^0.45, h1b = 0.7 C_WLaft^2
        h2 = 0.05 + 0.95 atan(1.45 (dir - 1.75))
        T_surge = Tz / (0.9 Lpp^0.33), T_sway = Tz / (0.75 B^0.5), Tz = Tp / 1.4049

    Hs = 0 gives zero load whatever Tp (Beaufort 0 has no period).
    """
    if hs <= 0.0:
        return np.zeros(3)
    q = 0.5 * RHO_WATER * G * hs ** 2
    tz = tp / TP_OVER_TZ
    d = fold(direction)
    h1a = 0.8 * main.bow_angle ** 0.45
    h1b = 0.7 * main.c_wl_aft ** 2
    h1 = h1a + d / math.pi * (h1b - h1a)
    h2 = 0.05 + 0.95 * math.atan(1.45 * (d - 1.75))
    fx = q * main.breadth * 0.09 * h1 * h2 * period_factor(tz / (0.9 * main.lpp ** 0.33))
    fy = q * main.los * 0.09 * math.sin(direction) * \
        period_factor(tz / (0.75 * main.breadth ** 0.5))
    return _frd(fx, fy, fy * (main.x_los + (0.05 - 0.14 * d / math.pi) * main.los))


# --------------------------------------------------------------------------- thrust
def nominal_thrust(t: DPThruster, reverse: bool = False) -> float:
    """Nominal thrust (N), DNV-ST-0111 [3.9.2]: T = eta_1 eta_2 (D P)^(2/3), P = P_B eta_M.

    D in m and P in kW; eta_1 from Table 3-1, eta_2 from Table 3-2 (tunnels, by inlet) or
    Table 3-3 (1.0 forward, reversed by pitch and duct), eta_M from Table 3-4. A nominal thrust
    given in the vessel file (``nominal_thrust``) is used as it is (both ways for a tunnel;
    reversed x eta_2 of Table 3-3 for a shaft line).
    """
    if t.kind == 'tunnel':
        eta1, eta2 = ETA1['tunnel'], ETA2_TUNNEL[t.inlet]
    else:
        eta1 = ETA1['ducted' if t.ducted else 'open']
        eta2 = ETA2_REVERSED[(t.pitch, t.ducted)] if reverse else 1.0
    if t.max_thrust is not None:
        return t.max_thrust * (eta2 if (reverse and t.kind != 'tunnel') else 1.0)
    p = t.power_kw * ETA_M[t.kind]
    return eta1 * eta2 * (t.diameter * p) ** (2.0 / 3.0)


def ventilation_factor(t: DPThruster, main: MainParticulars, hs: float, tp: float,
                       direction: float) -> float:
    """Ventilation loss factor beta_vent, DNV-ST-0111 [3.9.4].

        beta_vent = Phi(k_V1 2 xi / D - k_V2 sigma),   xi = T - z
        sigma = 0.25 (A Hs min(T0, 1) + max(PLF - 1, 0)),   T0 = 0.64 sqrt(Lpp) / Tz
        A = k_V4 B C,  B = 1 + k_V5 dir/pi (dir <= pi/2), (1 + k_V5) - k_V5 dir/pi (else)
        C = 1 (x >= 0), 1 + 0.4 x / Lpp (x < 0),   PLF = sqrt(T_nominal / D^3) / k_V3

    with Phi the standard normal distribution function and T_nominal in N.
    """
    k1, k2, k3, k4, k5 = K_V
    d = fold(direction)
    b = 1.0 + k5 * d / math.pi if d <= math.pi / 2 else (1.0 + k5) - k5 * d / math.pi
    c = 1.0 if t.x >= 0 else 1.0 + 0.4 * t.x / main.lpp
    plf = math.sqrt(nominal_thrust(t) / t.diameter ** 3) / k3
    waves = 0.0
    if hs > 0.0:
        t0 = 0.64 * math.sqrt(main.lpp) / (tp / TP_OVER_TZ)
        waves = k4 * b * c * hs * min(t0, 1.0)
    sigma = 0.25 * (waves + max(plf - 1.0, 0.0))
    xi = main.draught - t.z
    arg = k1 * 2.0 * xi / t.diameter - k2 * sigma
    return 0.5 * (1.0 + math.erf(arg / math.sqrt(2.0)))


def flushing_sectors(thrusters: Sequence[DPThruster]) -> dict[str, list[tuple[float, float]]]:
    """Forbidden thrust sectors of azimuths that would flush a working thruster, [3.11.3].

    Thruster i may not push within +-atan(0.1 + D_i / s) of the direction from j to i (its
    race would hit j) when j is a working thruster other than a tunnel closer than 15 D_i.
    Returns per azimuth the sectors (deg, FRD thrust angle from, to).
    """
    out: dict[str, list[tuple[float, float]]] = {t.name: [] for t in thrusters}
    for i in thrusters:
        if i.kind != 'azimuth':
            continue
        for j in thrusters:
            if j is i or j.kind == 'tunnel':
                continue
            dx, dy = i.x - j.x, i.y - j.y
            s = math.hypot(dx, dy)
            if s <= 0.0 or s >= FLUSHING_DISTANCE_D * i.diameter:
                continue
            c = math.degrees(math.atan2(dy, dx))
            h = math.degrees(math.atan(0.1 + i.diameter / s))
            out[i.name].append((c - h, c + h))
    return out


def allowed_pieces(zones: Sequence[tuple[float, float]], max_span: float = 180.0
                   ) -> list[tuple[float, float]] | None:
    """Convex pieces (arcs of at most ``max_span`` deg) of the thrust directions outside the
    forbidden ``zones``; None when nothing is forbidden (the whole disc)."""
    if not zones:
        return None
    spans = sorted(((a % 360.0), (a % 360.0) + ((b - a) % 360.0 or 360.0 * (b != a)))
                   for a, b in zones)
    merged: list[list[float]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    while len(merged) > 1 and merged[-1][1] - 360.0 >= merged[0][0]:
        first = merged.pop(0)
        merged[-1][1] = max(merged[-1][1], first[1] + 360.0)
    if merged[0][1] - merged[0][0] >= 360.0:
        return []
    arcs = []
    for k, (_, end) in enumerate(merged):
        nxt = merged[(k + 1) % len(merged)][0] + (360.0 if k + 1 == len(merged) else 0.0)
        if nxt > end:
            arcs.append((end, nxt))
    pieces = []
    for a, b in arcs:
        n = max(1, math.ceil((b - a) / max_span - 1e-9))
        w = (b - a) / n
        pieces += [(a + k * w, a + (k + 1) * w) for k in range(n)]
    return pieces


# --------------------------------------------------------------------------- balance
@dataclass
class Balance:
    """Feasibility of a force demand with the working thrusters of one case.

    Parameters
    ----------
    thrusters : sequence of DPThruster
        The working thrusters.
    capacity : sequence of (float, float)
        Per thruster its effective thrust (N) forward / reversed (an azimuth uses the first).
    zones : mapping
        Thruster name -> forbidden sectors (deg) for this case.
    power : mapping, optional
        Group name -> usable power (kW) of the groups that work; thrusters of a group not in
        it have no power limit.
    vertex_step_deg : float
        Spacing of the vertices of an azimuth's thrust region (inscribed polygon).
    """

    thrusters: Sequence[DPThruster]
    capacity: Sequence[tuple[float, float]]
    zones: Mapping[str, Sequence[tuple[float, float]]] = field(default_factory=dict)
    power: Mapping[str, float] | None = None
    vertex_step_deg: float = 5.0

    def _columns(self, pieces: Sequence[tuple[float, float] | None]):
        """Columns of B (3 rows, MN and MN m) and the owner of each column."""
        cols, owner = [], []
        k_az = 0
        for i, (t, (cf, cr)) in enumerate(zip(self.thrusters, self.capacity)):
            if t.kind == 'tunnel':
                vecs = [(0.0, cf), (0.0, -cr)]
            elif t.kind == 'main':
                vecs = [(cf, 0.0), (-cr, 0.0)]
            else:
                arc = pieces[k_az]
                k_az += 1
                if arc is None:
                    a0, a1, closed = 0.0, 360.0, True
                else:
                    (a0, a1), closed = arc, False
                n = max(2, math.ceil((a1 - a0) / self.vertex_step_deg))
                angs = np.radians(np.linspace(a0, a1, n + (0 if closed else 1),
                                              endpoint=not closed))
                vecs = [(cf * math.cos(a), cf * math.sin(a)) for a in angs]
            for fx, fy in vecs:
                cols.append((fx * 1e-6, fy * 1e-6, (t.x * fy - t.y * fx) * 1e-6))
                owner.append(i)
        return np.array(cols).T, np.array(owner)

    def _piece_sets(self):
        sets = []
        for t in self.thrusters:
            if t.kind != 'azimuth':
                continue
            p = allowed_pieces(list(self.zones.get(t.name, ())))
            sets.append([None] if p is None else (p or [(0.0, 0.0)]))
        return sets

    def solve(self, tau: np.ndarray, best: bool = False) -> tuple[bool, np.ndarray | None]:
        """Whether tau (FRD, N and N m) can be produced; and the thrust fraction per thruster
        (sum of the convex weights, an upper bound of |f| / capacity) of the solution with the
        least largest fraction (of the first feasible combination of sector pieces, or of all
        with ``best``)."""
        tau = np.asarray(tau, dtype=float) * 1e-6
        n = len(self.thrusters)
        if n == 0:
            return bool(np.all(np.abs(tau) < 1e-9)), None
        sets = self._piece_sets()
        combos = list(itertools.product(*sets)) if sets else [()]
        if len(combos) > 1:              # the relaxation without zones: infeasible -> no combo
            ok, _ = self._lp(tau, [None] * len(sets))
            if not ok:
                return False, None
        found = None
        for pieces in combos:
            ok, r = self._lp(tau, pieces)
            if ok and not best:
                return True, r
            if ok and (found is None or np.max(r) < np.max(found)):
                found = r
        return found is not None, found

    def _lp(self, tau, pieces):
        B, owner = self._columns(pieces)
        n = len(self.thrusters)
        m = B.shape[1]
        # variables: lambda (m), r (n), q (n, only with power)
        groups = []
        if self.power:
            groups = [(g, [i for i, t in enumerate(self.thrusters) if t.group == g], p)
                      for g, p in self.power.items()]
            groups = [x for x in groups if x[1]]
        npow = n if groups else 0
        nv = m + n + npow + 1                     # the last: the largest utilisation U
        a_eq = np.zeros((3 + n, nv))
        a_eq[:3, :m] = B
        for i in range(n):                        # r_i = sum of the weights of thruster i
            a_eq[3 + i, :m] = (owner == i)
            a_eq[3 + i, m + i] = -1.0
        b_eq = np.concatenate([tau, np.zeros(n)])
        rows, rhs = [], []
        if groups:
            # q_i >= P_B (r_k^1.5 + s_k (r - r_k)): chords of r^1.5 (above the curve)
            rk = np.linspace(0.0, 1.0, 11)
            for i, t in enumerate(self.thrusters):
                pb = t.power_kw * 1e-3
                for a, b in zip(rk[:-1], rk[1:]):
                    s = (b ** 1.5 - a ** 1.5) / (b - a)
                    row = np.zeros(nv)
                    row[m + i] = pb * s
                    row[m + n + i] = -1.0
                    rows.append(row)
                    rhs.append(-pb * (a ** 1.5 - s * a))
            for _, members, p in groups:
                row = np.zeros(nv)
                row[[m + n + i for i in members]] = 1.0
                rows.append(row)
                rhs.append(p * 1e-3)
        for i in range(n):                        # r_i <= U
            row = np.zeros(nv)
            row[m + i] = 1.0
            row[-1] = -1.0
            rows.append(row)
            rhs.append(0.0)
        bounds = [(0.0, None)] * m + [(0.0, 1.0)] * n + [(0.0, None)] * npow + [(0.0, 1.0)]
        c = np.zeros(nv)                          # min U, then a little of the total
        c[m:m + n] = 1e-3
        c[-1] = 1.0
        res = linprog(c, A_ub=np.array(rows) if rows else None,
                      b_ub=np.array(rhs) if rhs else None, A_eq=a_eq, b_eq=b_eq,
                      bounds=bounds, method='highs')
        if res.status != 0:
            return False, None
        return True, np.asarray(res.x[m:m + n])


def usable_power(groups: Sequence[RedundancyGroup], working: Sequence[str]
                 ) -> dict[str, float] | None:
    """Usable power (kW) of the working groups that give one: 90 % of it, [3.12.3]."""
    out = {g.name: (1.0 - POWER_RESERVE) * g.power_kw for g in groups
           if g.name in working and g.power_kw is not None}
    return out or None
