"""DP capability Level 3, time domain (issues 12 and 27).

Fast (in-process, short windows, one or two seeds; about 20 s together):

1. Level 3 lies at or below Level 2 in the beam direction of the default vessel, for the
   intact vessel and for a redundancy group lost (bisection in this process).
2. Consistency with the static levels: the plant's max thrusts are the vessel file's times the
   beta_T of [3.9] at the weather and direction, its mean wave drift has the static drift's
   magnitude, the cases are the static levels' (intact, thrusters, redundancy groups).
3. The post-failure transient: a group tripping during the run moves the vessel further than
   the intact vessel in the same weather and seed.
4. The seed statistic: ``all`` holds only when every seed holds, ``mean`` on the mean
   excursions.
5. Bad settings are refused with exit code 2 before any cluster starts.

Slow (``-m slow``): the command-line tool on an embedded Dask LocalCluster (2 directions x 2
seeds, 150 s + 150 s, tolerance 2 m/s, 2 workers): JSON and plot, Level 3 <= Level 2 per
direction, a consistent bisection.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from marine_gnc.capability import level3 as l3
from marine_gnc.capability import dnv_st_0111 as dnv
from marine_gnc.capability.level1 import load_beaufort
from marine_gnc.core.config import load_yaml, resolve
from marine_gnc.nodes import capability_l3 as cli

DIRECTIONS = [0.0, 90.0]
TOL = 2.0
SHORT = dict(settle=150.0, window=150.0)


@pytest.mark.parametrize('case', ['intact', 'A'])
def test_level3_at_most_level2_beam(case):
    st = l3.Level3Settings(tolerance=4.0, seeds=(1,), case=case,
                           failed=l3.case_actuators(case), **SHORT)
    r = l3.search_direction(90.0, st)
    v2 = float(l3.static_limits([90.0], case=case).wind_speed[case][0])
    print(f'\nbeam, {case}: Level 3 {r["wind_speed"]:.2f} m/s, Level 2 {v2:.2f} m/s, '
          f'{len(r["runs"])} simulations')
    assert not r['capped'] and r['wind_speed'] <= v2 + 1e-9
    assert any(x['held'] for x in r['runs']) and any(not x['held'] for x in r['runs'])


def test_same_losses_drift_and_cases_as_the_static_levels(tmp_path):
    tb = load_beaufort()
    beta, coef = l3.static_terms('psv_mmc887', 60.0, 17.1, tb)
    from marine_gnc.capability.dnv import DNVCapability, model_for_level2
    model, drift = model_for_level2('psv_mmc887')
    eng = DNVCapability(dnv.load_dp_vessel('psv_mmc887'), 2, tb, model=model, drift=drift)
    w = tb.weather(17.1)
    assert beta == pytest.approx(eng.loss_factors(60.0, w))
    wav = eng.load_parts(60.0, w)['waves']
    assert coef * w.hs ** 2 == pytest.approx(math.hypot(wav[0], wav[1]), rel=1e-12)
    assert all(0.5 < b <= 0.9 for b in beta.values())
    path = l3.scaled_vessel_file('psv_mmc887', beta, str(tmp_path))
    raw = {t['name']: t for t in load_yaml(path)['thrusters']}
    orig = {t['name']: t for t in load_yaml(resolve('vessels', 'psv_mmc887'))['thrusters']}
    for n, b in beta.items():
        assert raw[n]['max_thrust'] == pytest.approx(orig[n]['max_thrust'] * b)
    assert l3.case_actuators('A') == ('azimuth_port', 'bow_tunnel')
    with pytest.raises(ValueError, match='known: intact, azimuth_port'):
        l3.case_actuators('nope')


def test_failure_transient_costs_excursion():
    # Group A (port azimuth and bow tunnel) trips at 150 s in a beam sea of 6 m/s, same seed.
    rows = {}
    for case, fa in (('intact', None), ('A', 150.0)):
        st = l3.Level3Settings(settle=150.0, window=60.0, case=case, seeds=(1,),
                               failed=l3.case_actuators(case), failure_at=fa, max_position=50,
                               max_heading_deg=30)
        rows[case] = l3.simulate(90.0, 6.0, st)
        assert rows[case]['error'] == '' and rows[case]['held']
    print(f"\nbeam 6 m/s: max excursion after 150 s intact {rows['intact']['max_position']:.2f}"
          f" m, group A tripping at 150 s {rows['A']['max_position']:.2f} m")
    assert rows['A']['max_position'] > rows['intact']['max_position'] + 0.2


def test_seed_statistic():
    st = l3.Level3Settings()
    base = {'direction_deg': 0.0, 'wind_speed': 5.0, 'error': '', 'wall_s': 1.0,
            't_end': 600.0}
    rows = [dict(base, seed=1, held=True, max_position=2.0, max_heading_deg=1.0),
            dict(base, seed=2, held=False, max_position=5.5, max_heading_deg=1.0)]
    c = l3.combine(rows, st)
    assert not c['held'] and c['max_position'] == 5.5 and c['seeds'] == [1, 2]
    m = l3.combine(rows, l3.Level3Settings(statistic='mean'))
    assert m['held'] and m['max_position'] == pytest.approx(3.75)
    err = l3.combine([dict(rows[0], error='boom')], st)
    assert not err['held']


def test_environment_overrides_follow_the_table():
    tb = load_beaufort()
    ov = l3.environment_overrides(90.0, 13.8, tb)
    assert ov['wind_speed'] == 13.8 and ov['wave_hs'] == pytest.approx(3.1)
    assert ov['wave_tp'] == pytest.approx(8.5) and ov['current_speed'] == pytest.approx(0.75)
    for k in ('wind_direction_from', 'wave_direction_from', 'current_direction_from'):
        assert ov[k] == pytest.approx(math.pi / 2)


@pytest.mark.parametrize('opt', [['--settle', '-1'], ['--window', '0'],
                                 ['--tolerance', 'nan'], ['--max-position', '0'],
                                 ['--workers', '0'], ['--scenario', 'no_such_scenario'],
                                 ['--case', 'no_such_thruster'], ['--seeds', '-1'],
                                 ['--failure-at', '1e6'], ['--vessel', 'cybership2']])
def test_bad_input_is_refused(opt, tmp_path, capsys):
    assert cli.main(opt + ['-o', str(tmp_path)]) == 2
    assert 'error' in capsys.readouterr().err


# --------------------------------------------------------------------------- slow: the tool
@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('l3')
    rc = cli.main(['--directions', *map(str, DIRECTIONS), '--settle', '150', '--window',
                   '150', '--tolerance', str(TOL), '--seeds', '1', '2', '--workers', '2',
                   '-o', str(out)])
    assert rc == 0
    return out, json.loads((out / 'capability_l3.json').read_text())


@pytest.mark.slow
def test_tool_level3_at_most_level2(run):
    out, data = run
    top = load_beaufort().max_wind_speed
    rows = data['directions']
    assert [r['direction_deg'] for r in rows] == DIRECTIONS and data['statistic'] == 'all'
    for r in rows:
        assert r['static_level'] == 2
        assert r['wind_speed'] <= min(r['static_wind_speed'], top) + 1e-9, r
    assert (out / 'capability_l3.png').stat().st_size > 10_000


@pytest.mark.slow
def test_tool_reports_a_consistent_bisection(run):
    _, data = run
    assert data['workers'] == 2 and data['total_wall_s'] > 0
    tb = load_beaufort()
    for r in data['directions']:
        runs = r['runs']
        assert r['simulations'] == len(runs) >= 1
        assert all(not x['error'] and x['seeds'] == [1, 2] for x in runs), runs
        assert runs[0]['wind_speed'] == pytest.approx(tb.max_wind_speed)
        v = r['wind_speed']
        assert r['dp_number'] == tb.capability_number(v)
        if r['capped']:
            continue
        held = [x['wind_speed'] for x in runs if x['held']]
        lost = [x['wind_speed'] for x in runs if not x['held']]
        assert v == 0.0 or any(math.isclose(v, h, abs_tol=1e-3) for h in held)
        above = [x for x in lost if x > v]
        assert above and min(above) - v <= TOL + 1e-9
        for x in runs:
            per = x['per_seed']
            assert x['held'] == all(p['held'] for p in per)
            worst = max(p['max_position'] for p in per)
            assert x['max_position'] == pytest.approx(worst, abs=1e-4)   # JSON: 4 decimals
    assert np.isfinite(data['total_simulations'])
