"""Issue 12, acceptance 1 (summary part): a scenario run in one process on the loop objects
gives the summary figures of the four-process lockstep run.

The golden dp_demo run (four node processes in lockstep, recorded before the loop-core
refactor, 60 s) was recorded by the ``scenario`` runner; its bag is read with
``analysis.read_run`` as the runner reads it. The in-process run of the same scenario
(``marine_gnc.runs.batch``) is read with the same code from its message views. Every
figure of the two summaries agrees within ``REL`` (a recording of another machine: a stated
tolerance, issue 23), and a 1e-3 change of a pid gain moves some figure by 100 times that.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from support import golden
from marine_gnc.runs import analysis, batch
from marine_gnc.runs.scenario import load_scenario

FIGURES = ('dp', 'observer', 'actuators', 'actuator_power', 'criteria', 'pass', 'notes')
#: relative: the golden tolerance at the end of the 60 s run is 6.1e-7 of a signal's scale
#: (``golden.tolerance``); measured across CPU kernels: 3e-15
REL = 1e-6


def differences(ref, got, path='') -> list[tuple[str, float]]:
    """(figure, relative difference) where two summaries differ; inf for a difference that
    is not of numbers (a key, a string, pass/fail, a count, NaN against a number)."""
    if isinstance(ref, dict) and isinstance(got, dict):
        out = [(f'{path}.{k}', math.inf) for k in set(ref) ^ set(got)]
        for k in set(ref) & set(got):
            out += differences(ref[k], got[k], f'{path}.{k}')
        return out
    if isinstance(ref, (list, tuple)) and isinstance(got, (list, tuple)) \
            and len(ref) == len(got):
        return [d for i, (a, b) in enumerate(zip(ref, got))
                for d in differences(a, b, f'{path}[{i}]')]
    if isinstance(ref, float) and isinstance(got, float) and not isinstance(ref, bool):
        if math.isnan(ref) and math.isnan(got):
            return []
        d = abs(ref - got) / max(abs(ref), abs(got), 1e-300)
        return [(path, d)] if d > 0.0 or math.isnan(d) else []
    return [] if ref == got else [(path, math.inf)]


def _golden_summary():
    scenario, sets, duration = golden.SCENARIOS['scenario_dp_demo_pid']
    sc = load_scenario(scenario)
    sc.duration = duration
    sc.criteria.update({'window': [30.0, 60.0], 'observer_start': 20.0})
    overrides = batch.parse_sets(sc, sets + ['simulator.lockstep_timeout=5.0'])
    info = batch.run_info(sc, overrides)
    ref = analysis.summarize(analysis.read_run(golden.DATA / 'dp_demo_pid_bag',
                                               **{k: getattr(info, k) for k in
                                                  ('criteria', 'duration')}))
    return sc, overrides, ref


@pytest.mark.repro
def test_in_process_summary_matches_the_four_process_summary(tmp_path):
    sc, overrides, ref = _golden_summary()
    code, got = batch.run_in_process(sc, tmp_path, overrides, quiet=True)
    diff = [d for k in FIGURES for d in differences(ref.get(k), got.get(k), k)]
    worst = max((r for _, r in diff), default=0.0)
    print(f'\nposition p95 {got["dp"]["position_error_p95"]:.4f} m, observer RMS '
          f'{got["observer"]["position_rms"]:.4f} m: largest relative difference {worst:.2g}')
    assert worst <= REL, [d for d in diff if d[1] > REL]
    assert got['messages']['ground_truth/odom'] == 600
    assert (tmp_path / 'dp.png').stat().st_size > 20000
    assert code == (0 if ref['pass'] else 1)
    # the tolerance catches a change: pid.wn 1e-3 larger moves a figure by 100 x REL or more
    changed = dict(overrides)
    changed['dp_controller'] = dict(changed.get('dp_controller', {}),
                                    **{'pid.wn': [0.08 * (1 + 1e-3)] * 3})
    _, other = batch.run_in_process(sc, tmp_path / 'gain', changed, quiet=True,
                                    make_plot=False)
    moved = max(r for k in FIGURES for _, r in differences(ref.get(k), other.get(k), k))
    print(f'pid.wn 1e-3 larger: largest relative difference {moved:.2g}')
    assert moved >= 100 * REL


def test_scenario_cli_in_process_and_bad_set(tmp_path):
    res = subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.scenario', '--in-process',
                          'separation_principle', '--duration', '30', '--quiet', '--no-plot',
                          '-o', str(tmp_path)], capture_output=True, text=True, timeout=300)
    s = json.loads((tmp_path / 'summary.json').read_text())
    assert s['in_process'] and s['law'] == 'pd_bias' and s['messages']['imu/data'] == 300
    assert res.returncode in (0, 1), res.stderr
    bad = subprocess.run([sys.executable, '-m', 'marine_gnc.runs.batch', 'dp_demo',
                          '--set', 'controller.law=pid'], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and 'controller.law=pid' in bad.stderr
