"""The model balance of issue 12 (:class:`marine_gnc.capability.level1.Level1`: the project's load
models against the thrusters, no thrust losses) and the capability tool's bad input. The
DNV-ST-0111 Level 1 and 2 analyses of the tool are tested in test_capability_dnv.py.

1. The limiting environment per direction agrees with an independent check: a scipy
   ``linprog`` feasibility problem, built here from the thruster positions and limits (the
   azimuth polygon from its vertices), is feasible at 0.99 x the found wind speed and
   infeasible at 1.01 x (feasible at the table top where the limit is capped).
2. Removing a thruster (or a group) never increases the capability in any direction.
3. (The command-line tool: test_capability_dnv.py.)
4. Bad input (unknown thruster in a group, negative utilisation, malformed option, bad table)
   is refused with a ValueError / exit code 2 naming the key.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from marine_gnc.capability import level1 as cap
from marine_gnc.core.config import ConfigError
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import capability as cli

GROUPS = {'bow_tunnels': ['bow_tunnel_1', 'bow_tunnel_2']}


@pytest.fixture(scope='module')
def vessel():
    return load_vessel('supply_vessel')


@pytest.fixture(scope='module')
def full(vessel):
    """Default settings, every case (intact, each thruster, the bow-tunnel group)."""
    lv = cap.Level1(vessel, groups=GROUPS)
    return lv, lv.run()


@pytest.fixture(scope='module')
def reduced(vessel):
    """Utilisation 0.7: the intact vessel is limited below the table top too."""
    lv = cap.Level1(vessel, utilisation=0.7)
    return lv, lv.run(cases=['intact', 'azimuth_port'], step_deg=20.0)


def lp_feasible(vessel, tau, utilisation, failed=(), sides=16) -> bool:
    """Independent check: is there an extended thrust f with B f = tau within the limits?

    Tunnels |Fy| <= u T_max, main |Fx| <= u T_max; an azimuth's (Fx, Fy) inside the regular
    polygon with vertices at 2 pi k / sides on the circle of radius u T_max. Variables are
    f / (u T_max), equations in MN and MN m.
    """
    cols, bounds, poly = [], [], []
    for t in vessel.layout.thrusters:
        if t.name in failed:
            continue
        s = utilisation * t.max_thrust
        if t.kind == 'azimuth':
            jx = len(cols)
            cols += [(1.0 * s, 0.0, -t.y * s), (0.0, 1.0 * s, t.x * s)]
            bounds += [(-1.0, 1.0)] * 2
            a = 2 * math.pi * np.arange(sides + 1) / sides
            vx, vy = np.cos(a), np.sin(a)
            for k in range(sides):      # facet through vertices k, k+1: n . p <= n . v_k
                n = np.array([vy[k + 1] - vy[k], vx[k] - vx[k + 1]])
                poly.append((jx, n, float(n @ [vx[k], vy[k]])))
        else:
            col = (0.0, 1.0, t.x) if t.kind == 'tunnel' else (1.0, 0.0, -t.y)
            cols.append(tuple(c * s for c in col))
            bounds.append((-1.0, 1.0))
    B = np.array(cols).T / 1e6
    A_ub = np.zeros((len(poly), len(cols)))
    b_ub = np.zeros(len(poly))
    for r, (jx, n, b) in enumerate(poly):
        A_ub[r, jx:jx + 2] = n
        b_ub[r] = b
    res = linprog(np.zeros(len(cols)), A_ub=A_ub if poly else None,
                  b_ub=b_ub if poly else None, A_eq=B, b_eq=np.asarray(tau) / 1e6,
                  bounds=bounds, method='highs')
    assert res.status in (0, 2), res.message
    return res.status == 0


def _check_against_lp(vessel, lv, result):
    checked = 0
    for c in result.cases:
        failed = result.failed[c]
        for d, v, capped in zip(result.directions_deg, result.wind_speed[c], result.capped[c]):
            below = lv.required_thrust(d, 0.99 * v)
            assert lp_feasible(vessel, below, lv.utilisation, failed), (c, d, v)
            if capped:
                top = lv.required_thrust(d, lv.table.max_wind_speed)
                assert lp_feasible(vessel, top, lv.utilisation, failed), (c, d, v)
            else:
                above = lv.required_thrust(d, min(1.01 * v, lv.table.max_wind_speed))
                assert not lp_feasible(vessel, above, lv.utilisation, failed), (c, d, v)
            checked += 1
    return checked


def test_limit_agrees_with_independent_lp(vessel, full):
    lv, res = full
    assert list(res.directions_deg) == list(range(0, 360, 10))
    assert res.cases == ['intact', 'bow_tunnel_1', 'bow_tunnel_2', 'azimuth_stbd',
                         'azimuth_port', 'bow_tunnels']
    n = _check_against_lp(vessel, lv, res)
    assert n == 36 * 6
    # Some failure limits lie inside the table, so the "infeasible above" half is exercised.
    assert sum(int(np.sum(~res.capped[c])) for c in res.failure_cases) > 50


def test_limit_agrees_with_lp_at_reduced_utilisation(vessel, reduced):
    lv, res = reduced
    assert not np.all(res.capped['intact'])
    _check_against_lp(vessel, lv, res)


def test_removing_thrusters_never_increases_capability(full, reduced):
    for lv, res in (full, reduced):
        intact = res.wind_speed['intact']
        for c in res.failure_cases:
            assert np.all(res.wind_speed[c] <= intact + 1e-9), c
    lv, res = full
    for m in GROUPS['bow_tunnels']:
        assert np.all(res.wind_speed['bow_tunnels'] <= res.wind_speed[m] + 1e-9)
    # and a stricter utilisation never helps either
    lv7, res7 = reduced
    for c in res7.cases:
        sub = np.isin(res.directions_deg, res7.directions_deg)
        assert np.all(res7.wind_speed[c] <= res.wind_speed[c][sub] + 1e-9), c


def test_loads_are_the_project_models(vessel, full):
    lv, _ = full
    V = 20.0
    w = lv.table.weather(V)
    head = lv.loads(0.0, V)
    q = 0.5 * vessel.wind.rho_air * V ** 2
    assert head.wind == pytest.approx([-vessel.wind.c_x * q * vessel.wind.A_F, 0, 0], abs=1e-6)
    assert head.waves == pytest.approx([-cap.DEFAULT_WAVE_DRIFT * w.hs ** 2, 0, 0], abs=1e-6)
    assert head.current == pytest.approx(-vessel.damping(np.array([w.current_speed, 0, 0])),
                                         abs=1e-6)
    beam = lv.loads(90.0, V)        # from starboard: pushed to port (-y)
    assert beam.wind[1] == pytest.approx(-vessel.wind.c_y * q * vessel.wind.A_L)
    assert beam.current[1] < 0 and beam.waves[1] < 0
    for d in (30.0, 70.0, 120.0, 160.0):   # port/starboard mirror
        a, b = lv.loads(d, V).total, lv.loads(360.0 - d, V).total
        assert b == pytest.approx(a * np.array([1, -1, -1]), rel=1e-9, abs=1e-6)
    assert np.allclose(lv.required_thrust(45.0, V),
                       -lv.table.dynamic_factor * lv.loads(45.0, V).total)


def test_table_interpolation_and_numbers():
    t = cap.load_beaufort()
    assert list(t.number) == list(range(12))
    assert t.max_wind_speed == pytest.approx(32.6)
    w = t.weather(15.45)                     # halfway between BF 6 and BF 7
    assert w.hs == pytest.approx(0.5 * (3.1 + 4.2))
    assert w.current_speed == pytest.approx(0.75)
    assert t.band(13.8) == 6 and t.band(13.9) == 7 and t.band(32.6) == 11
    assert t.capability_number(13.8) == 6 and t.capability_number(17.0) == 6
    assert t.capability_number(17.1) == 7


def test_bad_group_is_refused(vessel, tmp_path, capsys):
    with pytest.raises(ValueError, match=r'groups\.fwd: unknown thruster "bow_tunnel_9"'):
        cap.Level1(vessel, groups={'fwd': ['bow_tunnel_1', 'bow_tunnel_9']})
    with pytest.raises(ValueError, match=r'groups\.fwd: empty group'):
        cap.Level1(vessel, groups={'fwd': []})
    out = tmp_path / 'bad'
    assert cli.main(['--output', str(out), '--group', 'fwd=bow_tunnel,bow_tunnel_9']) == 2
    err = capsys.readouterr().err
    assert 'groups.fwd' in err and 'bow_tunnel_9' in err
    assert cli.main(['--output', str(out), '--group', 'fwd']) == 2
    assert '--group' in capsys.readouterr().err
    assert not out.exists()


def test_bad_utilisation_is_refused(vessel, tmp_path, capsys):
    for u in (-0.5, 0.0, 1.5, math.nan):
        with pytest.raises(ValueError, match='utilisation'):
            cap.Level1(vessel, utilisation=u)
    out = tmp_path / 'bad'
    assert cli.main(['--output', str(out), '--tolerance', '-0.5']) == 2
    assert '--tolerance' in capsys.readouterr().err
    assert cli.main(['--output', str(out), '--level', '4']) == 2   # argparse
    assert not out.exists()


def test_bad_table_names_file_and_key(tmp_path):
    p = tmp_path / 'table.yaml'
    p.write_text('rows:\n'
                 '  - {beaufort: 0, wind_speed: 0.0, hs: 0.0, tp: null, current: 0.0}\n'
                 '  - {beaufort: 1, wind_speed: -1.5, hs: 0.1, tp: 3.5, current: 0.25}\n',
                 encoding='utf-8')
    with pytest.raises(ConfigError, match=r'rows\[1\]\.wind_speed'):
        cap.load_beaufort(str(p))
