"""The campaign report from a synthetic results table (no simulation)."""

import math

import numpy as np

from marine_gnc.runs.campaign_report import write_report

SEEDS = [1, 2, 3, 4, 5]
DIRS = [0.0, 1.5708, 3.1416, 4.7124]
LAWS = ['pid', 'lqr']
PARAMS = ['simulator.seed', 'simulator.current_direction_from', 'dp_controller.law']


def _table() -> list[dict]:
    """40 cases (5 seeds x 4 directions x 2 laws): some raise, some have NaN figures."""
    rng = np.random.default_rng(7)
    rows = []
    for i, (seed, d, law) in enumerate((s, d, law) for s in SEEDS for d in DIRS
                                       for law in LAWS):
        row = {'case': i, 'simulator.seed': seed, 'simulator.current_direction_from': d,
               'dp_controller.law': law}
        if i in (3, 17, 30):
            row.update(error='ValueError: refused design | bad\ngains', wall_s=0.1)
            row['pass'] = False
            rows.append(row)
            continue
        p95 = 0.3 + 0.2 * d + (0.3 if law == 'lqr' else 0.0) + 0.05 * rng.random()
        if i in (5, 6):
            p95 = math.nan   # a short run
        row.update({
            'pass': bool(p95 < 1.0), 'error': '', 'wall_s': 2.0 + rng.random(),
            'dp.position_error_p95': p95,
            'dp.heading_error_p95_deg': 0.3 + 0.1 * rng.random(),
            'observer.position_rms': 0.15 + 0.05 * rng.random(),
            'actuators.max_utilization': 0.5 + 0.5 * rng.random(),
            'criteria.position_error_p95.pass': bool(p95 < 1.0),
        })
        rows.append(row)
    return rows


def _section(md: str, title: str) -> list[str]:
    lines = md.split('## ' + title, 1)[1].split('\n## ', 1)[0].splitlines()
    return [ln for ln in lines if ln.startswith('| ') and not ln.startswith('| parameter')
            and not ln.startswith('| case') and not ln.startswith('|---')]


def test_report_files_rates_and_worst(tmp_path):
    rows = _table()
    paths = write_report(rows, tmp_path, 'synthetic', PARAMS)
    assert paths[0] == tmp_path / 'report.md' and paths[0].exists()
    for f in ('distributions.png', 'pass_rate.png'):
        assert tmp_path / f in paths and (tmp_path / f).stat().st_size > 1000
    md = (tmp_path / 'report.md').read_text()
    # pass rates, computed here independently
    table = {}
    for ln in _section(md, 'Pass rate per parameter'):
        cells = [c.strip() for c in ln.strip('|').split('|')]
        table[(cells[0].strip('`'), cells[1])] = cells
    for p in PARAMS:
        for v in {r[p] for r in rows}:
            grp = [r for r in rows if r[p] == v]
            ok = sum(1 for r in grp if r['pass'] and not r.get('error'))
            label = f'{v:.4g}' if isinstance(v, float) else str(v)
            cells = table[(p, label)]
            assert int(cells[2]) == len(grp) and int(cells[3]) == ok
            assert cells[5] == f'{100.0 * ok / len(grp):.1f} %'
    assert len(table) == len(SEEDS) + len(DIRS) + len(LAWS)
    # the 5 worst by position p95, NaN and raised left out
    ran = [r for r in rows if not r.get('error')
           and math.isfinite(r['dp.position_error_p95'])]
    expect = [r['case'] for r in sorted(ran, key=lambda r: -r['dp.position_error_p95'])[:5]]
    worst = [int(ln.strip('|').split('|')[0]) for ln in _section(md, 'Worst cases')]
    assert worst == expect
    assert '2 cases with a NaN figure left out' in md
    # the raised cases with their errors, one table row each
    raised = _section(md, 'Cases that raised')
    assert [int(ln.strip('|').split('|')[0]) for ln in raised] == [3, 17, 30]
    assert all('ValueError: refused design \\| bad gains' in ln for ln in raised)
    assert f'{len(rows)} cases:' in md


def test_report_all_raised(tmp_path):
    rows = [{'case': i, 'simulator.seed': i % 3, 'pass': False, 'wall_s': 0.01,
             'error': 'RuntimeError: boom'} for i in range(6)]
    paths = write_report(rows, tmp_path, 'broken')
    md = (tmp_path / 'report.md').read_text()
    assert 'No case ran: all 6 raised' in md
    assert 'no ranking' in md
    assert not (tmp_path / 'distributions.png').exists()
    assert (tmp_path / 'pass_rate.png').exists() and tmp_path / 'pass_rate.png' in paths
    assert md.count('RuntimeError: boom') == 6
    assert '| `simulator.seed` | 0 | 2 | 0 | 2 | 0.0 % |' in md


def test_report_empty_and_all_nan(tmp_path):
    write_report([], tmp_path / 'empty')
    assert 'No cases' in (tmp_path / 'empty' / 'report.md').read_text()
    rows = [{'case': i, 'simulator.seed': i, 'pass': False, 'error': '', 'wall_s': 1.0,
             'dp.position_error_p95': math.nan} for i in range(3)]
    write_report(rows, tmp_path / 'nan')
    md = (tmp_path / 'nan' / 'report.md').read_text()
    assert 'no ranking' in md and 'Every figure is NaN' in md


def test_report_monte_carlo_binned(tmp_path):
    rng = np.random.default_rng(3)
    speeds = rng.uniform(0.2, 0.8, 20)
    rows = [{'case': i, 'simulator.current_speed': float(v), 'pass': bool(v < 0.5),
             'error': '', 'wall_s': 1.0, 'dp.position_error_p95': float(v)}
            for i, v in enumerate(speeds)]
    write_report(rows, tmp_path)
    md = (tmp_path / 'report.md').read_text()
    groups = [ln for ln in _section(md, 'Pass rate per parameter')]
    assert len(groups) == 5 and 'equal-width ranges' in md
    assert sum(int(ln.strip('|').split('|')[2]) for ln in groups) == 20
