"""DNV-ST-0111 Level 1 and Level 2 (issue 27).

1. Every load term of two directions of the default vessel equals a hand calculation of the
   standard's formulas [3.5]-[3.7], written out here in the standard's own frame (y to port)
   independently of marine_gnc.capability.dnv_st_0111, to 1e-6 relative; the same for the nominal
   thrust [3.9.2] and the ventilation loss [3.9.4].
2. Someone else's numbers: the worked Beaufort 6 loads and the nominal thrusts of the
   fictional 80 m OSV of a public DNV-ST-0111 Level 1 implementation
   (WilliamBoland1/Prosjektoppgave_Collab, HANDOVER.md, "Test vessel", checked there against
   the standard's PDF) are reproduced to their printed precision (doc/capability.md).
3. The default vessel (psv_mmc887) gets an intact Level 1 number of 4-10 in its worst
   direction, every failure case is no better than intact in any direction, the notation is
   DP capability-L1 (A, B, C, D) with C <= A and D <= B; Level 2 runs on the same file.
4. The tool writes its files and refuses bad input with one line naming the key: a craft that
   is not a DP vessel (container_ship, cybership2), a file without the main particulars (the
   key and the level).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from marine_gnc.capability import dnv as cd
from marine_gnc.capability import dnv_st_0111 as dnv
from marine_gnc.capability.level1 import INTACT, load_beaufort
from marine_gnc.nodes import capability as cli

REL = 1e-6


@pytest.fixture(scope='module')
def psv():
    return dnv.load_dp_vessel('psv_mmc887')


@pytest.fixture(scope='module')
def level1(psv):
    eng = cd.DNVCapability(psv, 1)
    return eng, eng.run(step_deg=20.0)


# --------------------------------------------------------------------------- hand calculation
def hand_loads(p: dict, beta_deg: float, V: float, hs: float, tp: float, vc: float):
    """The standard's formulas written out in its frame (x fwd, y port, moments CCW)."""
    b = math.radians(beta_deg)
    dir_ = b if b <= math.pi else 2 * math.pi - b
    qa = 0.5 * 1.226 * V * V
    wind = (qa * p['AF'] * -0.7 * math.cos(b), qa * p['AL'] * 0.9 * math.sin(b))
    wind += (wind[1] * (p['xL'] + 0.3 * (1 - 2 * dir_ / math.pi) * p['Lpp']),)
    qc = 0.5 * 1026.0 * vc * vc
    cur = (qc * p['B'] * p['T'] * -0.07 * math.cos(b), qc * p['ALc'] * 0.6 * math.sin(b))
    k = 0.4 * (1 - 2 * dir_ / math.pi)
    k = 0.25 if k > 0.25 else (-0.2 if k < -0.2 else k)
    cur += (cur[1] * (p['xLc'] + k * p['Lpp']),)
    qw = 0.5 * 1026.0 * 9.81 * hs * hs
    tz = tp / 1.4049
    cwl = p['AWL'] / (p['Lpp'] / 2 * p['B'])
    cwl = min(max(cwl, 0.85), 1.15)
    h1a = 0.8 * p['bow'] ** 0.45
    h1b = 0.7 * cwl * cwl
    h1 = h1a + dir_ / math.pi * (h1b - h1a)
    h2 = 0.05 + 0.95 * math.atan(1.45 * (dir_ - 1.75))

    def f(t):
        return 1.0 if t < 1 else t ** -3 * math.exp(1 - t ** -3)
    ts = tz / (0.9 * p['Lpp'] ** 0.33)
    tw = tz / (0.75 * math.sqrt(p['B']))
    wav = (qw * p['B'] * 0.09 * h1 * h2 * f(ts), qw * p['Los'] * 0.09 * math.sin(b) * f(tw))
    wav += (wav[1] * (p['xLos'] + (0.05 - 0.14 * dir_ / math.pi) * p['Los']),)
    return wind, cur, wav


def particulars(m: dnv.MainParticulars) -> dict:
    return {'Lpp': m.lpp, 'B': m.breadth, 'T': m.draught, 'Los': m.los, 'xLos': m.x_los,
            'bow': m.bow_angle, 'AWL': m.a_wl_aft, 'AF': m.af_wind, 'AL': m.al_wind,
            'xL': m.xl_wind, 'ALc': m.al_current, 'xLc': m.xl_current}


@pytest.mark.parametrize('beta,bf', [(90.0, 6), (30.0, 8), (250.0, 5)])
def test_every_load_term_equals_the_hand_calculation(psv, beta, bf):
    w = load_beaufort().row(bf)
    wind, cur, wav = hand_loads(particulars(psv.main), beta, w.wind_speed, w.hs, w.tp,
                                w.current_speed)
    b = math.radians(beta)
    got = {'wind': dnv.wind_load(psv.main, w.wind_speed, b),
           'current': dnv.current_load(psv.main, w.current_speed, b),
           'waves': dnv.wave_drift_load(psv.main, w.hs, w.tp, b)}
    for name, hand in (('wind', wind), ('current', cur), ('waves', wav)):
        frd = np.array([hand[0], -hand[1], -hand[2]])       # y to port -> FRD
        for k in range(3):
            assert got[name][k] == pytest.approx(frd[k], rel=REL, abs=1e-9), (name, k)
        assert np.all(np.abs(frd) > 0) or beta == 90.0, name     # every term is exercised
    eng = cd.DNVCapability(psv, 1)
    total = -1.25 * (np.array(wind) + np.array(cur) + np.array(wav))
    tau = eng.required(beta, w)
    assert tau == pytest.approx([total[0], -total[1], -total[2]], rel=REL)


def test_nominal_thrust_and_ventilation_by_hand(psv):
    az = next(t for t in psv.thrusters if t.name == 'azimuth_port')
    tun = next(t for t in psv.thrusters if t.name == 'bow_tunnel')
    # [3.9.2]: eta1 1200 (ducted) x (D P_B eta_M)^(2/3), eta_M 0.93; reversed eta2 0.7 (FPP)
    assert dnv.nominal_thrust(az) == pytest.approx(1200 * (2.8 * 2000 * 0.93) ** (2 / 3), REL)
    assert dnv.nominal_thrust(az, True) == pytest.approx(
        0.7 * 1200 * (2.8 * 2000 * 0.93) ** (2 / 3), REL)
    # tunnel: eta1 900, eta2 0.93 ("other" inlet) both ways
    t_tun = 900 * 0.93 * (2.0 * 910 * 0.93) ** (2 / 3)
    assert dnv.nominal_thrust(tun) == pytest.approx(t_tun, REL)
    assert dnv.nominal_thrust(tun, True) == pytest.approx(t_tun, REL)
    # [3.9.4] at Beaufort 8 from 60 deg, the aft azimuth (x < 0)
    w = load_beaufort().row(8)
    m = psv.main
    tz = w.tp / 1.4049
    B = 1 + 0.38 * (math.pi / 3) / math.pi
    C = 1 + 0.4 * az.x / m.lpp
    plf = math.sqrt(dnv.nominal_thrust(az) / az.diameter ** 3) / 15.2
    sigma = 0.25 * (0.85 * B * C * w.hs * min(0.64 * math.sqrt(m.lpp) / tz, 1.0)
                    + max(plf - 1, 0.0))
    x = 2.0 * 2 * (m.draught - az.z) / az.diameter - 1.5 * sigma
    phi = 0.5 * (1 + math.erf(x / math.sqrt(2)))
    assert dnv.ventilation_factor(az, m, w.hs, w.tp, math.radians(60)) == pytest.approx(phi, REL)
    assert 0.5 < phi < 1.0


# --------------------------------------------------------------------------- published example
#: The fictional OSV of WilliamBoland1/Prosjektoppgave_Collab HANDOVER.md (y to port there).
BOLAND_HULL = dnv.MainParticulars(
    lpp=80.0, breadth=18.0, draught=6.0, los=86.0, x_los=-1.0, bow_angle=math.atan(4.5 / 10),
    a_wl_aft=648.0, af_wind=280.0, al_wind=700.0, xl_wind=12.0, al_current=490.0,
    xl_current=-1.5)
#: Their Beaufort 6 table (kN, kN m; FX, FY, MZ in their frame), 0.1 printed.
BOLAND_BF6 = {
    0.0: {'wind': (-22.9, 0, 0), 'current': (-2.2, 0, 0), 'waves': (-24.6, 0, 0),
          'total': (-62.1, 0, 0)},
    90.0: {'wind': (0, 73.5, 882.6), 'current': (0, 84.8, -127.3),
           'waves': (-4.4, 128.0, -348.1), 'total': (-5.5, 358.0, 509.0)},
    180.0: {'wind': (22.9, 0, 0), 'current': (2.2, 0, 0), 'waves': (26.1, 0, 0),
            'total': (64.0, 0, 0)},
}
#: Their nominal thrusts forward / reversed (kN): (kind, D, P_B, pitch, ducted, inlet).
BOLAND_THRUST = [
    ('azimuth', 3.0, 2000.0, 'FPP', True, 'other', 377.52, 264.26),
    ('tunnel', 2.0, 900.0, 'CPP', False, 'rounded', 135.77, 135.77),
    ('tunnel', 2.0, 900.0, 'CPP', False, 'broken', 126.89, 126.89),
    ('azimuth', 1.8, 800.0, 'FPP', False, 'other', 97.20, 87.48),
]


def test_reproduces_the_published_beaufort6_loads():
    w = load_beaufort().row(6)
    for beta, ref in BOLAND_BF6.items():
        b = math.radians(beta)
        parts = {'wind': dnv.wind_load(BOLAND_HULL, w.wind_speed, b),
                 'current': dnv.current_load(BOLAND_HULL, w.current_speed, b),
                 'waves': dnv.wave_drift_load(BOLAND_HULL, w.hs, w.tp, b)}
        parts['total'] = 1.25 * (parts['wind'] + parts['current'] + parts['waves'])
        for k, v in parts.items():
            theirs = np.array([v[0], -v[1], -v[2]]) * 1e-3      # FRD -> their y to port, kN
            assert theirs == pytest.approx(ref[k], abs=0.051), (beta, k)


def test_reproduces_the_published_nominal_thrusts():
    for kind, D, P, pitch, ducted, inlet, fwd, rev in BOLAND_THRUST:
        t = dnv.DPThruster('t', kind, 0.0, 0.0, 1.0, P, D, ducted, pitch, inlet, 'A')
        assert dnv.nominal_thrust(t) * 1e-3 == pytest.approx(fwd, abs=0.006)
        assert dnv.nominal_thrust(t, True) * 1e-3 == pytest.approx(rev, abs=0.006)


# --------------------------------------------------------------------------- the default vessel
def test_default_vessel_level1_range_and_failures(level1):
    eng, res = level1
    intact = res.dp_number(INTACT)
    assert 4 <= intact.min() <= 10, intact
    for c in res.failure_cases:
        assert np.all(res.dp_number(c) <= intact), c
        assert np.all(res.wind_speed[c] <= res.wind_speed[INTACT] + 1e-9), c
    for g in [c for c in res.failure_cases if res.kinds[c] == 'group']:
        for t in res.failed[g]:            # a group is no better than any of its thrusters
            assert np.all(res.dp_number(g) <= res.dp_number(t)), (g, t)
    num = res.summary()['dp_capability_numbers']
    assert num['C'] <= num['A'] and num['D'] <= num['B'] <= num['A']
    assert num['B'] == intact.min()
    # the rows are the number: row n balances, row n + 1 does not (a direction not capped)
    k = int(np.argmin(intact))
    d = float(res.directions_deg[k])
    n = int(intact[k])
    assert eng.feasible(d, eng.table.row(n)) and not eng.feasible(d, eng.table.row(n + 1))


def test_power_limit_and_flushing_only_cost_capability(psv):
    d = [60.0, 90.0, 120.0]
    base = cd.DNVCapability(psv, 1).run(d, cases=[INTACT])
    free = cd.DNVCapability(psv, 1, power=False, flushing=False,
                            ventilation=False).run(d, cases=[INTACT])
    assert np.all(base.wind_speed[INTACT] <= free.wind_speed[INTACT] + 1e-9)
    weak = [dnv.RedundancyGroup(g.name, g.thrusters, 1500.0) for g in psv.groups]
    v2 = dnv.DPVessel(psv.name, psv.main, psv.thrusters, tuple(weak))
    low = cd.DNVCapability(v2, 1).run(d, cases=[INTACT])
    assert np.all(low.wind_speed[INTACT] < base.wind_speed[INTACT] - 0.5)


def test_flushing_sectors_and_pieces():
    a = dnv.DPThruster('a', 'azimuth', -37.5, -5.0, 1.9, 2000.0, 2.8, True)
    b = dnv.DPThruster('b', 'azimuth', -37.5, 5.0, 1.9, 2000.0, 2.8, True)
    tun = dnv.DPThruster('t', 'tunnel', 33.0, 0.0, 2.6, 900.0, 2.0)
    sec = dnv.flushing_sectors([a, b, tun])
    h = math.degrees(math.atan(0.1 + 2.8 / 10.0))
    assert sec['a'] == [pytest.approx((-90 - h, -90 + h))]      # a pushes to port: race at b
    assert sec['b'] == [pytest.approx((90 - h, 90 + h))] and sec['t'] == []
    pieces = dnv.allowed_pieces(sec['b'])
    assert sum(p1 - p0 for p0, p1 in pieces) == pytest.approx(360 - 2 * h)
    assert all(p1 - p0 <= 180 + 1e-9 for p0, p1 in pieces)
    assert dnv.allowed_pieces([]) is None and dnv.allowed_pieces([(0, 360)]) == []


def test_level2_runs_on_the_same_file(psv):
    model, drift = cd.model_for_level2('psv_mmc887')
    eng = cd.DNVCapability(psv, 2, model=model, drift=drift)
    res = eng.run([0.0, 90.0, 180.0], cases=[INTACT, 'A'])
    assert drift is None and 'Level 1 formula' in res.settings['loads']
    assert np.all(res.dp_number('A') <= res.dp_number(INTACT))
    assert 3 <= res.dp_number(INTACT).min() <= 10
    w = eng.table.row(6)
    p = eng.load_parts(90.0, w)
    assert p['waves'] == pytest.approx(dnv.wave_drift_load(psv.main, w.hs, w.tp,
                                                           math.pi / 2))
    assert p['wind'][1] < 0 and p['current'][1] < 0       # from starboard: pushed to port


# --------------------------------------------------------------------------- tool and errors
def test_cli_writes_report_plot_tables(tmp_path, capsys):
    out = tmp_path / 'cap'
    assert cli.main(['--output', str(out), '--step', '45']) == 0, capsys.readouterr().err
    data = json.loads((out / 'capability.json').read_text())
    assert data['notation'].startswith('DP capability-L1 (')
    assert set(data['cases']) == {'intact', 'azimuth_port', 'azimuth_stbd', 'bow_tunnel',
                                  'dropdown_azimuth', 'A', 'B'}
    md = (out / 'capability_report.md').read_text()
    assert data['notation'] in md and 'Assumptions' in md and '| direction deg |' in md
    assert '<table>' in (out / 'capability_report.html').read_text()
    assert (out / 'capability.png').read_bytes()[:4] == b'\x89PNG'
    assert len((out / 'capability_loads.csv').read_text().splitlines()) == 1 + 8
    assert 'worst single failure' in capsys.readouterr().out


@pytest.mark.parametrize('vessel,words', [
    ('container_ship', ['key "thrusters"', 'not a DP vessel', 'container ship']),
    ('cybership2', ['key "thrusters"', 'not a DP vessel', 'CyberShip II']),
    ('supply_vessel', ['key "dp"', 'missing', 'Level 1']),
])
def test_non_dp_craft_and_missing_particulars(vessel, words, tmp_path, capsys):
    assert cli.main(['--vessel', vessel, '-o', str(tmp_path / 'x')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not (tmp_path / 'x').exists()


def test_missing_particular_names_key_and_level(tmp_path, capsys):
    from marine_gnc.core.config import config_dir
    text = (config_dir() / 'vessels' / 'psv_mmc887.yaml').read_text()
    p = tmp_path / 'v.yaml'
    p.write_text(text.replace('  Los: 84.0', '  # Los removed'))
    assert cli.main(['--vessel', str(p), '--level', '2', '-o', str(tmp_path / 'x')]) == 2
    err = capsys.readouterr().err
    assert 'key "dp.Los": missing' in err and 'Level 2' in err
    assert cli.main(['--vessel', 'psv_mmc887', '--group', 'fwd=bow_tunnel,nope',
                     '-o', str(tmp_path / 'x')]) == 2
    assert 'nope' in capsys.readouterr().err


def test_level2_drift_table_and_site_table(tmp_path, capsys):
    from marine_gnc.core.config import config_dir
    text = (config_dir() / 'vessels' / 'psv_mmc887.yaml').read_text()
    table = ('  wave_drift:\n'
             '    tp: [6.0, 12.0]\n'
             '    directions_deg: [0.0, 90.0, 180.0]\n'
             '    X: [[-3000.0, 0.0, 2000.0], [-1000.0, 0.0, 1000.0]]\n'
             '    Y: [[0.0, -20000.0, 0.0], [0.0, -10000.0, 0.0]]\n'
             '    N: [[0.0, 50000.0, 0.0], [0.0, 30000.0, 0.0]]\n')
    p = tmp_path / 'v.yaml'
    p.write_text(text.replace('  groups:\n', table + '  groups:\n'))
    model, drift = cd.model_for_level2(str(p))
    assert drift is not None
    # between the rows and columns, bilinear; port side mirrored (Y and N change sign)
    f = drift.load(2.0, 9.0, math.radians(45.0))
    assert f == pytest.approx(4.0 * np.array([0.5 * (-1500 - 500), 0.5 * (-10000 - 5000),
                                              0.5 * (25000 + 15000)]))
    g = drift.load(2.0, 9.0, math.radians(315.0))
    assert g == pytest.approx(f * np.array([1, -1, -1]))
    eng = cd.DNVCapability(dnv.load_dp_vessel(str(p)), 2, model=model, drift=drift)
    assert 'dp.wave_drift' in eng.settings()['loads']
    # Level 2-site: a site's own weather relation (here: no current) through --table
    site = tmp_path / 'site.yaml'
    rows = load_beaufort()
    lines = [f'  - {{beaufort: {n}, wind_speed: {w}, hs: {h}, '
             f'tp: {"null" if n == 0 else t}, current: 0.0}}\n'
             for n, w, h, t in zip(rows.number, rows.wind_speed, rows.hs, rows.tp)]
    site.write_text('source: "test site"\nrows:\n' + ''.join(lines))
    out = tmp_path / 'site'
    assert cli.main(['--level', '2', '--table', str(site), '--step', '90', '-o', str(out),
                     '--quiet']) == 0, capsys.readouterr().err
    data = json.loads((out / 'capability.json').read_text())
    ref = json.loads(json.dumps(cd.DNVCapability(
        dnv.load_dp_vessel(), 2, model=cd.model_for_level2('psv_mmc887')[0]).run(
        [0.0, 90.0, 180.0, 270.0], cases=[INTACT]).wind_speed[INTACT].tolist()))
    assert data['table']['source'] == 'test site'
    assert all(a >= b - 1e-9 for a, b in zip(data['cases'][INTACT]['wind_speed'], ref))
