"""DP capability Level 3, time domain (issue 12, acceptance 4).

At 4 directions (0, 90, 180, 270 deg) the command-line tool bisects the wind speed with the
full closed loop of dp_demo (settle 150 s + window 150 s, tolerance 1 m/s, 2 workers of an
embedded LocalCluster, about 70-80 s here) and writes the JSON and the plot:

1. the time-domain limit is at most the intact Level 1 limit of the same direction (the
   table's top where Level 1 is capped): dynamics only cost capability;
2. the run reports its simulations and wall time, and the bisection is consistent: the limit
   is a held run (or 0), a lost run lies within the tolerance above it (unless capped);
3. bad settings are refused with exit code 2 before any cluster starts.
"""

from __future__ import annotations

import json
import math

import pytest

from marine_gnc import capability_l3 as l3
from marine_gnc.capability import load_beaufort
from marine_gnc.nodes import capability_l3 as cli

pytestmark = pytest.mark.slow

DIRECTIONS = [0.0, 90.0, 180.0, 270.0]
TOL = 1.0


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('l3')
    rc = cli.main(['--directions', *map(str, DIRECTIONS), '--settle', '150', '--window',
                   '150', '--tolerance', str(TOL), '--workers', '2', '-o', str(out)])
    assert rc == 0
    return out, json.loads((out / 'capability_l3.json').read_text())


def test_level3_at_most_level1(run):
    _, data = run
    top = load_beaufort().max_wind_speed
    rows = data['directions']
    assert [r['direction_deg'] for r in rows] == DIRECTIONS
    for r in rows:
        v1 = min(r['level1_wind_speed'], top)
        assert r['wind_speed'] <= v1 + 1e-9, r
        if r['level1_capped']:
            assert r['level1_wind_speed'] == pytest.approx(top)
    print('\n'.join(f'{r["direction_deg"]:5.0f} deg: L3 {r["wind_speed"]:.2f} m/s '
                    f'(BF{r["beaufort"]}, DP number {r["dp_number"]}), L1 '
                    f'{r["level1_wind_speed"]:.2f} m/s{" (capped)" if r["level1_capped"] else ""}'
                    f', {r["simulations"]} simulations, {r["wall_s"]:.1f} s'
                    for r in rows))


def test_reports_simulations_wall_time_and_a_consistent_bisection(run):
    out, data = run
    assert (out / 'capability_l3.png').stat().st_size > 10_000
    assert data['workers'] == 2 and data['total_wall_s'] > 0
    assert data['total_simulations'] == sum(r['simulations'] for r in data['directions'])
    tb = load_beaufort()
    for r in data['directions']:
        runs = r['runs']
        assert r['simulations'] == len(runs) >= 1 and r['wall_s'] > 0
        assert all(not x['error'] for x in runs), runs
        assert runs[0]['wind_speed'] == pytest.approx(tb.max_wind_speed)
        held = [x['wind_speed'] for x in runs if x['held']]
        lost = [x['wind_speed'] for x in runs if not x['held']]
        v = r['wind_speed']
        assert r['beaufort'] == tb.band(v) and r['dp_number'] == tb.capability_number(v)
        if r['capped']:
            assert len(runs) == 1 and runs[0]['held']
            continue
        assert v == 0.0 or any(math.isclose(v, h, abs_tol=1e-3) for h in held)
        above = [x for x in lost if x > v]
        assert above and min(above) - v <= TOL + 1e-9
        # a bisection of [0, top] to TOL: about log2(top / TOL) + 1 runs
        assert len(runs) <= math.ceil(math.log2(tb.max_wind_speed / TOL)) + 1
        for x in runs:
            if not x['held']:
                assert x['max_position'] >= 5.0 or x['max_heading_deg'] >= 3.0 - 1e-9
            else:
                assert x['max_position'] < 5.0 and x['max_heading_deg'] < 3.0
                assert x['t_end'] == pytest.approx(300.0)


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
                                 ['--case', 'no_such_thruster']])
def test_bad_input_is_refused(opt, tmp_path, capsys):
    assert cli.main(opt + ['-o', str(tmp_path)]) == 2
    assert 'error' in capsys.readouterr().err


def test_failure_case_costs_excursion_in_the_same_weather():
    # A bow tunnel thruster out (plant and allocation), beam sea at 20 m/s, same seed: the
    # loop still holds, with a larger excursion than intact (2.68 m against 2.06 m here).
    assert l3.case_actuators('bow_tunnel_1') == ('bow_tunnel_1',)
    assert l3.case_actuators('intact') == ()
    with pytest.raises(ValueError, match='known: intact, bow_tunnel_1'):
        l3.case_actuators('bow_tunnel_9')
    rows = {}
    for case in ('intact', 'bow_tunnel_1'):
        st = l3.Level3Settings(settle=100, window=100, case=case,
                               failed=l3.case_actuators(case))
        rows[case] = l3.simulate(90.0, 20.0, st)
        assert rows[case]['error'] == ''
    print(f"\nbeam 20 m/s: max excursion intact {rows['intact']['max_position']:.2f} m, "
          f"bow_tunnel_1 failed {rows['bow_tunnel_1']['max_position']:.2f} m")
    assert rows['bow_tunnel_1']['max_position'] > 1.1 * rows['intact']['max_position']
