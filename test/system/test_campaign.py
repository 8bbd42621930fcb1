"""Issues 12 and 26: campaigns of in-process runs as Dask tasks (embedded LocalCluster or an
external scheduler started the documented way), results table, cases that raise or whose
task fails on the cluster, fingerprinted resume, inputs refused in one line before any case
runs, exit codes, a quiet Ctrl-C.

Cases are short (30 s or less of dp_demo) so the test stays quick; the wall-time and memory
benchmarks are ``bench/bench_campaign.py`` and ``bench/bench_campaign_memory.py``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import threading

import pytest
import yaml

from marine_gnc.core.config import ConfigError
from marine_gnc.runs import campaign as cmp

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]


def _write(tmp: Path, data: dict, name: str = 'camp') -> Path:
    p = tmp / f'{name}.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


BASE = {'name': 'small', 'scenario': 'dp_demo', 'duration': 30.0,
        'sweep': {'simulator.seed': [1, 2], 'simulator.current_speed': [0.3, 0.6]}}


def _same(a: list[dict], b: list[dict]) -> bool:
    """Rows equal but for the wall time (NaN figures compare equal)."""
    def key(rows):
        return json.dumps([{k: v for k, v in r.items() if k != 'wall_s'} for r in rows],
                          sort_keys=True)
    return key(a) == key(b)


def _table(path: Path) -> list[dict]:
    with open(path, newline='') as f:
        return list(csv.DictReader(f))


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_campaign_on_the_embedded_cluster_records_every_case_and_a_failing_one(tmp_path):
    data = dict(BASE, sweep={'simulator.seed': [1, 2],
                             'dp_controller.pid.wn': [[0.08, 0.08, 0.08], [1e-9, 0.08, 0.08]]})
    camp = cmp.load_campaign(str(_write(tmp_path, data)))
    assert len(camp.cases) == 4
    rows = cmp.run_campaign(camp, tmp_path / 'out', workers=2, quiet=True)
    assert [r['case'] for r in rows] == [0, 1, 2, 3]
    raised = [r for r in rows if r['error']]
    # wn = 1e-9 is refused by the design (Kd not positive definite): recorded, the rest ran
    assert len(raised) == 2 and all('ValueError' in r['error'] for r in raised), \
        [r['error'] for r in rows]
    ok = [r for r in rows if not r['error']]
    # 30 s cases: the scenario's windows (from 400 s) are empty, the actuator figures are not
    assert len(ok) == 2 and all(r['actuators.max_utilization'] > 0.1 for r in ok)
    assert [r['seed'] for r in ok] == [1, 2]
    table = _table(tmp_path / 'out' / 'results.csv')
    assert len(table) == 4 and 'simulator.seed' in table[0] and 'error' in table[0]
    assert [t['seed'] for t in table if not t['error']] == ['1', '2']


def _first_case_log(camp, out: Path) -> dict:
    """cases.jsonl holding the fingerprint and case 0 (a campaign stopped after one case)."""
    out.mkdir(parents=True, exist_ok=True)
    first = cmp.run_case(camp.scenario, camp.duration, cmp._overrides(camp, camp.cases[0]),
                         camp.cases[0])
    (out / 'cases.jsonl').write_text(json.dumps({'fingerprint': cmp.fingerprint(camp)}) + '\n'
                                     + json.dumps(first) + '\n')
    return first


def test_resume_runs_only_the_missing_cases_and_drops_a_torn_last_line(tmp_path, capsys):
    camp = cmp.load_campaign(str(_write(tmp_path, BASE)))
    out = tmp_path / 'out'
    first = _first_case_log(camp, out)
    with open(out / 'cases.jsonl', 'a') as f:      # killed while writing case 1
        f.write('{"simulator.seed": 1, "simulator.current_speed": 0.6, "case": 1, "dp.po')
    rows = cmp.run_campaign(camp, out, workers=1, resume=True, quiet=True)
    err = capsys.readouterr().err
    assert 'WARN' in err and 'line 3 is torn' in err, err
    assert len(rows) == 4 and _same([rows[0]], [first])
    lines = (out / 'cases.jsonl').read_text().splitlines()
    assert len(lines) == 5 and 'fingerprint' in json.loads(lines[0])
    assert sorted(json.loads(x)['case'] for x in lines[1:]) == [0, 1, 2, 3]


def test_resume_of_another_campaign_is_refused_naming_the_difference(tmp_path, capsys):
    path = _write(tmp_path, BASE)
    out = tmp_path / 'out'
    _first_case_log(cmp.load_campaign(str(path)), out)
    before = (out / 'cases.jsonl').read_text()
    changed = dict(BASE, sweep={'simulator.seed': [101, 102], 'simulator.current_speed':
                                [0.3, 0.6]})
    _write(tmp_path, changed)
    code = cmp.main([str(path), '-o', str(out), '--resume', '--workers', '1', '--quiet'])
    err = _one_line_error(capsys)
    assert code == 2
    assert 'another campaign' in err and 'sweep' in err and '101' in err, err
    _write(tmp_path, dict(BASE, duration=20.0))
    assert cmp.main([str(path), '-o', str(out), '--resume', '--quiet']) == 2
    err = _one_line_error(capsys)
    assert 'duration: 30.0 in the kept cases, 20.0 now' in err, err
    assert (out / 'cases.jsonl').read_text() == before       # nothing ran, nothing written
    (out / 'cases.jsonl').write_text(before.split('\n', 1)[1])  # an old log: no fingerprint
    _write(tmp_path, BASE)
    assert cmp.main([str(path), '-o', str(out), '--resume', '--quiet']) == 2
    assert 'no campaign fingerprint' in _one_line_error(capsys)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _clean_env() -> dict:
    """This environment without the test's PYTHONPATH (conftest puts the checkout on it)."""
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    return env


def _start(cmd: list[str], cwd: Path, ready: str) -> subprocess.Popen:
    """Start a dask process (no PYTHONPATH) and return once its log says ``ready``."""
    p = subprocess.Popen(cmd, cwd=cwd, env=_clean_env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    for line in p.stderr:
        if ready in line:     # drain the rest of its log, so that it never blocks on it
            threading.Thread(target=p.stderr.read, daemon=True).start()
            return p
    raise AssertionError(f'{cmd} ended before "{ready}" (exit {p.wait()})')


class _Cluster:
    """``dask scheduler`` and ``dask worker`` processes on loopback, as doc/campaigns.md
    starts them from a checkout: ``python -m distributed.cli.dask_*`` run in the checkout's
    root (so ``marine_gnc`` imports without PYTHONPATH); ``cwd`` elsewhere gives machines
    that cannot import it."""

    def __init__(self):
        self.port = _free_port()
        self.address = f'tcp://127.0.0.1:{self.port}'
        self.procs: list[subprocess.Popen] = []

    def scheduler(self, cwd: Path = REPO) -> None:
        self.procs.append(_start([sys.executable, '-m', 'distributed.cli.dask_scheduler',
                                  '--host', '127.0.0.1', '--port', str(self.port),
                                  '--no-dashboard'], cwd, 'Scheduler at'))

    def worker(self, cwd: Path = REPO) -> None:
        self.procs.append(_start([sys.executable, '-m', 'distributed.cli.dask_worker',
                                  self.address, '--nthreads', '1', '--no-dashboard'], cwd,
                                 'Registered to'))

    def stop(self) -> None:
        for p in self.procs[::-1]:
            os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            p.wait(timeout=30)


def test_external_cluster_started_the_documented_way_gives_the_same_table(tmp_path, capsys):
    camp = cmp.load_campaign(str(_write(tmp_path, BASE)))
    local = cmp.run_campaign(camp, tmp_path / 'local', workers=2, quiet=True)
    cl = _Cluster()
    try:
        cl.scheduler()
        cl.worker()
        cl.worker()
        remote = cmp.run_campaign(camp, tmp_path / 'remote', scheduler=cl.address, quiet=True)
        # a third worker that cannot import marine_gnc (started outside the checkout):
        # named, with what to run, before any case runs
        cl.worker(cwd=tmp_path)
        code = cmp.main([str(tmp_path / 'camp.yaml'), '-o', str(tmp_path / 'bad'),
                         '--scheduler', cl.address, '--quiet'])
        err = _one_line_error(capsys)
    finally:
        cl.stop()
    assert _same(remote, local)
    assert all(not r['error'] for r in remote)

    def csv_rows(name):
        return [{k: v for k, v in r.items() if k != 'wall_s'}
                for r in _table(tmp_path / name / 'results.csv')]
    assert csv_rows('remote') == csv_rows('local') and len(csv_rows('local')) == 4
    assert code == 2 and not (tmp_path / 'bad' / 'cases.jsonl').exists()
    assert err.count('ModuleNotFoundError') == 1 and 'worker tcp://127.0.0.1:' in err, err
    assert f'scheduler {cl.address}' not in err and 'doc/campaigns.md' in err, err


def test_a_scheduler_without_the_package_is_named_and_its_cases_fail_per_case(
        tmp_path, capsys):
    """The scheduler unpickles the task graph too: checked on connect; without the check the
    failure is recorded per case and the campaign goes on (exit 1)."""
    from marine_gnc.runs import cluster
    path = _write(tmp_path, dict(BASE, duration=5.0))
    camp = cmp.load_campaign(str(path))
    cl = _Cluster()
    try:
        cl.scheduler(cwd=tmp_path)
        cl.worker()
        code = cmp.main([str(path), '-o', str(tmp_path / 'a'), '--scheduler', cl.address,
                         '--quiet'])
        err = _one_line_error(capsys)
        conn = cluster.connect(cl.address, check=False)
        try:
            f = conn.client.submit(cmp.run_case, camp.scenario, camp.duration, {},
                                   camp.cases[0], pure=False)
            with pytest.raises(Exception, match='deserializ'):
                f.result()
        finally:
            conn.close()
    finally:
        cl.stop()
    assert code == 2 and err.count('ModuleNotFoundError') == 1, err
    assert f'scheduler {cl.address}' in err, err


def test_a_task_that_fails_on_the_cluster_is_recorded_per_case(tmp_path, monkeypatch):
    """A case whose task raises outside run_case (here: every odd case's arguments cannot be
    unpickled on the worker) is a row with its error; the other cases ran."""
    camp = cmp.load_campaign(str(_write(tmp_path, dict(BASE, duration=5.0))))
    real = cmp._overrides

    def poisoned(c, case):
        out = real(c, case)
        if case['case'] % 2:
            out['simulator']['poison'] = _Unpicklable()
        return out
    monkeypatch.setattr(cmp, '_overrides', poisoned)
    rows = cmp.run_campaign(camp, tmp_path / 'out', workers=1, quiet=True)
    assert [bool(r['error']) for r in rows] == [False, True, False, True], rows
    assert all('RuntimeError' in r['error'] for r in rows[1::2]), [r['error'] for r in rows]
    assert all(math.isnan(r['wall_s']) for r in rows[1::2])


class _Unpicklable:
    def __reduce__(self):
        return (_refuse, ())


def _refuse():
    raise RuntimeError('refuse to unpickle')


@pytest.mark.parametrize('args, words', [
    (['--workers', '0'], ['--workers 0', 'positive']),
    (['--workers', '-1'], ['--workers -1', 'positive']),
    (['--scheduler', 'nonsense'], ["'nonsense'", 'tcp://HOST:PORT']),
    (['--scheduler', 'http://127.0.0.1:8786'], ['http://', 'tcp://HOST:PORT']),
    (['--scheduler', 'tcp://127.0.0.1'], ['tcp://HOST:PORT']),
    (['--scheduler', 'tcp://127.0.0.1:1'], ['tcp://127.0.0.1:1', 'no scheduler answered']),
    (['--scheduler', 'tls://127.0.0.1:1'], ['tls://', '--tls-ca-file']),
    (['--tls-ca-file', '/nonexistent/ca.pem', '--tls-cert', '/x.pem'],
     ['--tls-ca-file /nonexistent/ca.pem', 'no such file']),
])
def test_bad_options_one_line_exit_2(tmp_path, capsys, args, words):
    path = _write(tmp_path, dict(BASE, duration=5.0))
    code = cmp.main([str(path), '-o', str(tmp_path / 'o'), '--quiet'] + args)
    err = _one_line_error(capsys)
    assert code == 2 and all(w in err for w in words), err
    assert not (tmp_path / 'o' / 'cases.jsonl').exists()


@pytest.mark.parametrize('patch, words', [
    ({'set': {'dp_controller': {'law': 'nonsense_law'}}},
     ['key "set.dp_controller.law"', 'nonsense_law']),
    ({'set': {'dp_controller': {'nonsense': 1.0}}}, ['key "set.dp_controller.nonsense"']),
    ({'scenario': 'no_such_scenario'}, ['camp.yaml: key "scenario"', 'no_such_scenario']),
    ({'monte_carlo': {'n': 2.5, 'vary': {'simulator.current_speed': {'uniform': [0.2, 0.8]}}}},
     ['key "monte_carlo.n"', 'whole number']),
    ({'monte_carlo': {'n': 2, 'vary': {'simulator.current_speed': {'uniform': [0.8, 0.2]}}}},
     ['key "monte_carlo.vary.simulator.current_speed"', 'lo <= hi']),
    ({'monte_carlo': {'n': 2, 'vary': {'simulator.current_speed': {'uniform': ['a', 1]}}}},
     ['key "monte_carlo.vary.simulator.current_speed"', 'finite numbers']),
    ({'monte_carlo': {'n': 2, 'draws': 3, 'vary': {}}}, ['key "monte_carlo.draws"']),
    ({'sweep': {'dp_controller.kp_deg': [1.0]}}, ['key "sweep.dp_controller.kp_deg"']),
])
def test_bad_values_are_refused_before_any_case_runs(tmp_path, capsys, patch, words):
    path = _write(tmp_path, dict(BASE, **patch))
    code = cmp.main([str(path), '-o', str(tmp_path / 'o'), '--quiet'])
    err = _one_line_error(capsys)
    assert code == 2 and all(w in err for w in words), err
    assert not (tmp_path / 'o').exists()


def test_file_messages_name_what_is_wrong(tmp_path, capsys):
    assert cmp.main([str(tmp_path / 'nonexistent.yaml'), '--quiet']) == 2
    err = _one_line_error(capsys)
    assert 'nonexistent.yaml:' in err and '.yaml.yaml' not in err, err
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\nsweep: {simulator.seed: [1, 2}\n')
    assert cmp.main([str(bad), '--quiet']) == 2
    err = _one_line_error(capsys)
    assert 'bad.yaml' in err and 'YAML syntax error at line 2' in err, err


def test_exit_code_is_1_when_a_case_failed_or_raised(tmp_path, capsys):
    data = dict(BASE, duration=5.0, sweep={'dp_controller.pid.wn': [[0.08, 0.08, 0.08],
                                                                    [1e-9, 0.08, 0.08]]})
    code = cmp.main([str(_write(tmp_path, data)), '-o', str(tmp_path / 'o'), '--workers', '1',
                     '--quiet', '--no-dashboard'])
    out = capsys.readouterr().out
    # 5 s cases fail their criteria (empty windows: NaN); case 1 raised
    assert code == 1 and '1 fail (case 0)' in out and '1 raised (case 1)' in out, out


def test_degrees_and_the_seed_per_monte_carlo_draw(tmp_path):
    camp = cmp.load_campaign(str(_write(tmp_path, dict(BASE, sweep={
        'simulator.current_direction_from_deg': [90.0],
        'simulator.wind_direction_from': [0.5]}))))
    ov = cmp._overrides(camp, camp.cases[0])['simulator']
    assert ov['current_direction_from'] == math.radians(90.0) and ov['wind_direction_from'] == 0.5
    assert 'current_direction_from_deg' not in ov
    mc = cmp.load_campaign('dp_demo_current_mc')
    seeds = [c['simulator.seed'] for c in mc.cases]
    assert len(set(seeds)) == len(seeds) == 8 and all(isinstance(s, int) for s in seeds)
    assert all(-180.0 <= c['simulator.current_direction_from_deg'] <= 180.0 for c in mc.cases)
    fixed = cmp.load_campaign(str(_write(tmp_path, {
        'scenario': 'dp_demo', 'monte_carlo': {'n': 3, 'seed_per_case': False, 'vary': {
            'simulator.current_speed': {'uniform': [0.2, 0.8]}}}}, 'fixed')))
    assert all('simulator.seed' not in c for c in fixed.cases)
    # the same spec twice: the same draws (the campaign seed), so resume fingerprints match
    assert cmp.load_campaign('dp_demo_current_mc').cases == mc.cases


def test_ctrl_c_ends_quietly(tmp_path):
    path = _write(tmp_path, dict(BASE, duration=3000.0, sweep={'simulator.seed': [1, 2, 3]}))
    env = dict(os.environ)
    p = subprocess.Popen([sys.executable, '-m', 'marine_gnc.runs.campaign', str(path), '-o',
                          str(tmp_path / 'o')], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = p.stdout.readline()       # the dashboard address: the cluster is up
    os.killpg(p.pid, signal.SIGINT)   # as a terminal's Ctrl-C: the whole process group
    out, err = p.communicate(timeout=120)
    assert first.startswith('[campaign] dashboard: http://127.0.0.1:'), first
    assert p.returncode == 130, (out, err)
    assert err.strip().splitlines() == [
        f'[campaign] interrupted: finished cases kept in {tmp_path / "o"}/cases.jsonl '
        '(--resume runs the rest)'], err


@pytest.mark.parametrize('patch, key', [
    ({'sweeps': {}}, 'sweeps'),
    ({'sweep': {'simulator.vessel': ['auv']}}, 'sweep.simulator.vessel'),
    ({'sweep': {'simulator.seed': []}}, 'sweep.simulator.seed'),
    ({'sweep': {'dp_controller.gain': [1.0]}}, 'sweep.dp_controller.gain'),
    ({'sweep': {'observer.wave_period': [9.0]}}, 'sweep.observer.wave_period'),
    ({'sweep': {'simulator.current_speed': [-1.0]}}, 'sweep.simulator.current_speed'),
])
def test_bad_campaign_files_are_refused_with_file_and_key(tmp_path, patch, key):
    path = _write(tmp_path, dict(BASE, **patch))
    with pytest.raises(ConfigError) as err:
        cmp.load_campaign(str(path))
    assert str(path) in str(err.value) and f'"{key}"' in str(err.value), str(err.value)


def test_a_campaign_row_equals_the_batch_run_of_its_case_bit_for_bit(tmp_path):
    """Both at one BLAS thread (the batch runner sets it, Dask's workers too), whatever the
    environment the batch runner starts in."""
    camp = cmp.load_campaign(str(_write(tmp_path, dict(BASE, sweep={
        'simulator.seed': [3], 'simulator.current_direction_from_deg': [45.0]}))))
    row = cmp.run_campaign(camp, tmp_path / 'c', workers=1, quiet=True)[0]
    env = {k: v for k, v in os.environ.items() if not k.endswith('_NUM_THREADS')}
    subprocess.run([sys.executable, '-m', 'marine_gnc.runs.batch', 'dp_demo', '--duration',
                    '30', '--set', 'simulator.seed=3', '--set',
                    f'simulator.current_direction_from={math.radians(45.0)!r}', '--quiet',
                    '--no-plot', '-o', str(tmp_path / 'b')], env=env, check=False, timeout=300)
    flat = cmp._flat(json.loads((tmp_path / 'b' / 'summary.json').read_text()))
    figures = [k for k in flat if k.startswith(('dp.', 'observer.', 'actuators.'))]
    assert len(figures) >= 10 and not row['error']
    assert json.dumps({k: row[k] for k in flat}) == json.dumps(flat)
