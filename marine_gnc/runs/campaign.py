"""Campaigns: many in-process scenario runs as Dask tasks, one results table.

    campaign config/campaigns/dp_demo_seeds.yaml [--workers 2] [--scheduler tcp://HOST:8786]
    python -m marine_gnc.runs.campaign FILE ...

A campaign YAML names a base scenario, optional base overrides, a full-factorial ``sweep``
and/or a ``monte_carlo`` draw over node parameters::

    name: dp_demo_seeds
    scenario: dp_demo
    duration: 600.0                   # optional: the scenario's own by default
    set: {dp_controller: {law: pid}}  # optional base overrides, by node
    sweep:                            # every combination of the listed values
      simulator.seed: [1, 2, 3, 4]
      simulator.current_direction_from_deg: [0.0, 90.0]   # _deg: a radian parameter in deg
    monte_carlo:                      # optional: n more cases with seeded random draws
      n: 8
      seed: 1                         # and a simulator seed drawn per case (seed_per_case)
      vary:
        simulator.current_speed: {uniform: [0.2, 0.8]}

Every value is checked before any case runs. Each case runs
:func:`marine_gnc.runs.batch.run_in_process` (the loop objects in one process, no ROS) as
one Dask task: an embedded ``LocalCluster`` with ``--workers`` processes and its dashboard
by default, or any running scheduler (``--scheduler``, checked on connect to run this
``marine_gnc``: :mod:`marine_gnc.runs.cluster`). ``cases.jsonl`` in the output directory
starts with the campaign's fingerprint and gets every finished case at once, so a campaign
stopped with Ctrl-C keeps what finished and ``--resume`` runs only the rest (and refuses the
cases of another campaign); ``results.csv`` holds one row per case: its parameters, every
summary figure, pass/fail, the seed, and the error of a case that raised or whose task
failed (recorded, the others go on). Exit 0 when every case passed, 1 when one failed or
raised, 2 for a refused input.
``report.md`` with ``distributions.png`` and ``pass_rate.png`` is the campaign report
(:mod:`marine_gnc.runs.campaign_report`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
import functools
import itertools
import os
import json
import math
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

import numpy as np

import marine_gnc
from marine_gnc.core import jsonout
from marine_gnc.core.config import ConfigError, load_yaml, resolve, Section
from marine_gnc.loops import dp as dp_loop
from marine_gnc.loops.allocation import allocation_specs
from marine_gnc.loops.observer import observer_params
from marine_gnc.loops.plant import plant_specs
from marine_gnc.models.vessel import load_vessel
from marine_gnc.runs import cli
from marine_gnc.runs.campaign_report import write_report
from marine_gnc.runs.cluster import (check_address, ClusterError, connect, security,
                                     single_blas_thread)
from marine_gnc.runs.digest import code_digest
from marine_gnc.runs.dp_stack import OBSERVERS
from marine_gnc.runs.scenario import load_scenario

KEYS = ('name', 'description', 'scenario', 'duration', 'set', 'sweep', 'monte_carlo')
MC_KEYS = ('n', 'seed', 'vary', 'seed_per_case')
#: parameters a campaign cannot vary: fixed by the scenario's structure
FIXED = ('vessel', 'use_sim_time', 'lockstep', 'paused', 'publish_clock')
#: parameters every node takes that its specs do not list
COMMON = ('seed', 'datum_lat', 'datum_lon')
#: the first line of ``cases.jsonl``: the campaign its cases belong to
FINGERPRINT = 'fingerprint'


class ResumeError(ValueError):
    """``--resume`` of kept cases that belong to another campaign (the difference named)."""


@dataclass
class Campaign:
    """A parsed campaign file: the base scenario and the list of cases."""

    name: str
    path: Path
    scenario: str
    duration: float | None
    base: dict
    cases: list = field(default_factory=list)   # [{'case': i, 'node.param': value, ...}]
    spec: dict = field(default_factory=dict)    # the set / sweep / monte_carlo as read
    vessel: str = ''


@functools.lru_cache(maxsize=16)
def _specs_of(node: str, vessel: str) -> dict:
    """{parameter: ParamSpec} of a node of the DP stack."""
    v = load_vessel(vessel)
    if node == 'simulator':
        specs = plant_specs(vessel, v)
    elif node in OBSERVERS:
        specs = observer_params(OBSERVERS[node])
    elif node == 'dp_controller':
        specs = dp_loop.parameter_specs(v)
    elif node == 'allocation':
        specs = allocation_specs(v.layout)
    else:
        return {}
    return {s.name: s for s in specs}


def _is_angle(spec) -> bool:
    """A scalar parameter in radians (its unit, or its description says so)."""
    return isinstance(spec.default, float) and (
        spec.unit == 'rad' or '(rad' in spec.description)


def degree_key(name: str, specs: dict) -> str | None:
    """The radian parameter that ``NAME_deg`` gives in degrees, or None.

    Examples: ``current_direction_from_deg`` -> ``current_direction_from`` (radians).
    """
    if name in specs or not name.endswith('_deg'):
        return None
    base = specs.get(name[:-4])
    return name[:-4] if base is not None and _is_angle(base) else None


def _check_param(sec: Section, key: str, nodes: dict, vessel: str, values: list) -> None:
    node, dot, name = key.partition('.')
    if not dot or node not in nodes:
        raise sec.error(key, f'expected NODE.PARAM with NODE one of {sorted(nodes)}')
    specs = _specs_of(node, vessel)
    rad = degree_key(name, specs)
    if rad is not None:
        name = rad
        values = [math.radians(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                  else v for v in values]
    if name in FIXED or (name not in specs and name not in COMMON):
        what = 'fixed by the scenario' if name in FIXED else 'not a parameter of ' + node
        raise sec.error(key, what)
    if not values:
        raise sec.error(key, 'empty sweep: give at least one value')
    spec = specs.get(name)
    for v in values:
        reason = spec.check(v) if spec is not None else None
        if reason:
            raise sec.error(key, f'value {v!r}: {reason}')


def _scenario(root: Section):
    """The campaign's base scenario; a missing one named by the campaign's key."""
    name = root.string('scenario')
    try:
        return load_scenario(name)
    except ConfigError as exc:
        if exc.key == 'scenarios':      # no such file: say which key of the campaign
            raise root.error('scenario', f'no scenario {name!r} ({exc.reason})') from None
        raise


def load_campaign(name: str) -> Campaign:
    """Read and check a campaign file; errors name the file and the key.

    Every value of ``set``, ``sweep`` and ``monte_carlo`` is checked against the parameter's
    type and range here, before any case runs. A ``NODE.PARAM_deg`` key gives a radian
    parameter in degrees.
    """
    path = resolve('campaigns', name)
    root = Section(load_yaml(path), path)
    for k in root.data:
        if k not in KEYS:
            raise root.error(k, f'unknown key; known: {", ".join(KEYS)}')
    sc = _scenario(root)
    duration = root.number('duration', positive=True) if root.has('duration') else None
    base = root.raw('set', {}) or {}
    if not isinstance(base, dict) or any(n not in sc.nodes for n in base):
        raise root.error('set', f'expected a mapping of the scenario\'s nodes {sorted(sc.nodes)}')
    bsec = Section(base, path, 'set.')
    for node, params in base.items():
        if not isinstance(params, dict):
            raise bsec.error(node, 'expected a mapping PARAM: value')
        for pname, v in params.items():
            _check_param(bsec, f'{node}.{pname}', sc.nodes, sc.vessel, [v])
    axes = []
    sweep = root.raw('sweep', {}) or {}
    if not isinstance(sweep, dict):
        raise root.error('sweep', 'expected a mapping NODE.PARAM: [values]')
    ssec = Section(sweep, path, 'sweep.')
    for key, values in sweep.items():
        if not isinstance(values, list):
            raise ssec.error(key, 'expected a list of values')
        _check_param(ssec, key, sc.nodes, sc.vessel, values)
        axes.append((key, values))
    cases = [dict(zip([k for k, _ in axes], combo))
             for combo in itertools.product(*[v for _, v in axes])] if axes else []
    mc = root.raw('monte_carlo', None)
    if mc is not None:
        cases = _monte_carlo(mc, path, sc, cases, seed_swept='simulator.seed' in sweep)
    if not cases:
        raise root.error('sweep', 'no cases: give a sweep or a monte_carlo section')
    for i, c in enumerate(cases):
        c['case'] = i
    spec = {'set': base, 'sweep': sweep, 'monte_carlo': mc,
            'drawn_seed': mc is not None and 'simulator.seed' not in sweep
            and 'simulator.seed' in cases[0] and 'simulator.seed' not in (mc.get('vary') or {})}
    return Campaign(root.string('name', path.stem), path, root.string('scenario'),
                    duration, base, cases, spec, sc.vessel)


def _monte_carlo(mc: Any, path: Path, sc, cases: list, seed_swept: bool) -> list:
    """The sweep cases times ``n`` seeded draws (and a drawn ``simulator.seed`` per draw
    unless ``seed_per_case: false`` or the seed is swept)."""
    if not isinstance(mc, dict):
        raise ConfigError(path, 'monte_carlo', 'expected a mapping with n, seed, vary')
    msec = Section(mc, path, 'monte_carlo.')
    for k in mc:
        if k not in MC_KEYS:
            raise msec.error(k, f'unknown key; known: {", ".join(MC_KEYS)}')
    n = msec.number('n', positive=True)
    if n != int(n):
        raise msec.error('n', f'expected a whole number of draws, got {n!r}')
    n = int(n)
    seed = msec.number('seed', 1, nonneg=True)
    if seed != int(seed):
        raise msec.error('seed', f'expected a whole number, got {seed!r}')
    per_case = mc.get('seed_per_case', True)
    if not isinstance(per_case, bool):
        raise msec.error('seed_per_case', f'expected true or false, got {per_case!r}')
    rng = np.random.default_rng(int(seed))
    vary = msec.raw('vary', {})
    if not isinstance(vary, dict) or not vary:
        raise msec.error('vary', 'expected a mapping NODE.PARAM: {uniform: [lo, hi]}')
    vsec = Section(vary, path, 'monte_carlo.vary.')
    draws = {}
    for key, dist in vary.items():
        kind = list(dist)[0] if isinstance(dist, dict) and len(dist) == 1 else None
        ab = dist[kind] if kind in ('uniform', 'normal') else None
        if not (isinstance(ab, list) and len(ab) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                        and math.isfinite(x) for x in ab)):
            raise vsec.error(key, 'expected {uniform: [lo, hi]} or {normal: [mean, std]} '
                                  'with finite numbers')
        a, b = (float(x) for x in ab)
        if (kind == 'uniform' and b < a) or (kind == 'normal' and b < 0):
            raise vsec.error(key, f'{kind}: [{a:g}, {b:g}] is empty (expected '
                                  + ('lo <= hi)' if kind == 'uniform' else 'std >= 0)'))
        draws[key] = rng.uniform(a, b, n) if kind == 'uniform' else rng.normal(a, b, n)
        _check_param(vsec, key, sc.nodes, sc.vessel, [float(x) for x in draws[key]])
    if per_case and not seed_swept and 'simulator.seed' not in vary \
            and 'simulator' in sc.nodes:
        draws['simulator.seed'] = rng.integers(1, 2**31 - 1, n)
    mc_cases = [{k: (int(v[i]) if k.endswith('.seed') else float(v[i]))
                 for k, v in draws.items()} for i in range(n)]
    return [dict(c, **m) for c in (cases or [{}]) for m in mc_cases]


def _overrides(camp: Campaign, case: dict) -> dict:
    """The node overrides of one case: the base ``set`` and the case's values (``_deg``
    keys in radians under their parameter's name)."""
    out: dict = {}
    items = [(f'{n}.{k}', v) for n, p in camp.base.items() for k, v in p.items()]
    items += [(k, v) for k, v in case.items() if k != 'case']
    for key, v in items:
        node, _, name = key.partition('.')
        if name.endswith('_deg') and isinstance(v, (int, float)):
            rad = degree_key(name, _specs_of(node, camp.vessel))
            if rad is not None:
                name, v = rad, math.radians(v)
        if name == 'seed':
            v = int(v)
        out.setdefault(node, {})[name] = v
    return out


def fingerprint(camp: Campaign) -> dict:
    """What the kept cases of ``camp`` depend on: scenario, duration, set, sweep, Monte Carlo
    spec, the cases (so the seeds), the package version and code (with its config files)."""
    # as it reads back from cases.jsonl (plain JSON types), so the two compare equal
    return json.loads(jsonout.dumps({
        'scenario': camp.scenario, 'duration': camp.duration, 'set': camp.spec.get('set'),
        'sweep': camp.spec.get('sweep'), 'monte_carlo': camp.spec.get('monte_carlo'),
        'cases': camp.cases, 'version': marine_gnc.__version__, 'code': code_digest()}))


def _short(v: Any, n: int = 60) -> str:
    t = jsonout.dumps(v)
    return t if len(t) <= n else t[:n - 3] + '...'


def difference(kept: dict, now: dict) -> str | None:
    """The first difference between two fingerprints, one phrase; None when equal."""
    for k in now:
        a, b = kept.get(k), now[k]
        if a == b:
            continue
        if k == 'cases' and isinstance(a, list) and isinstance(b, list):
            if len(a) != len(b):
                return f'cases: {len(a)} in the kept cases, {len(b)} now'
            i = next(i for i, (x, y) in enumerate(zip(a, b)) if x != y)
            keys = sorted(set(a[i]) | set(b[i]))
            p = next(p for p in keys if a[i].get(p) != b[i].get(p))
            return f'case {i} {p}: {_short(a[i].get(p))} in the kept cases, ' \
                   f'{_short(b[i].get(p))} now'
        while isinstance(a, dict) and isinstance(b, dict):     # down to the differing key
            sub = next(x for x in list(b) + list(a) if a.get(x) != b.get(x))
            k, a, b = f'{k}.{sub}', a.get(sub), b.get(sub)
        return f'{k}: {_short(a)} in the kept cases, {_short(b)} now'
    return None


def read_log(path: Path, fp: dict) -> dict[int, dict]:
    """The kept cases of ``cases.jsonl`` by case number, checked against the campaign.

    A torn last line (the campaign killed while writing it) is dropped with a WARN on stderr.

    Raises
    ------
    ResumeError
        No fingerprint, another campaign's fingerprint (the difference named) or a broken
        line before the last.
    """
    lines = [ln for ln in path.read_text(encoding='utf-8').splitlines() if ln.strip()]
    rows: dict[int, dict] = {}
    kept = None
    for k, line in enumerate(lines):
        try:
            row = json.loads(line)
            if not isinstance(row, dict):
                raise ValueError('not an object')
        except ValueError:
            if k == len(lines) - 1:
                print(f'[campaign] WARN {path}: line {k + 1} is torn (the campaign stopped '
                      'while writing it): dropped, its case runs again', file=sys.stderr)
                break
            raise ResumeError(f'{path}: line {k + 1} is not JSON; run without --resume '
                              'to start again') from None
        if k == 0:
            kept = row.get(FINGERPRINT)
            if kept is None:
                raise ResumeError(f'{path}: no campaign fingerprint on line 1 (written by an '
                                  'older campaign); run without --resume to start again')
            diff = difference(kept, fp)
            if diff is not None:
                raise ResumeError(f'{path}: the kept cases belong to another campaign '
                                  f'({diff}); run without --resume, or with another --output')
            continue
        if not isinstance(row.get('case'), int) or row['case'] >= len(fp['cases']):
            raise ResumeError(f'{path}: line {k + 1} is not a case of this campaign')
        rows[row['case']] = _absent_as_nan(row)
    return rows


def run_case(scenario: str, duration: float | None, overrides: dict, case: dict) -> dict:
    """One case in this process (a Dask task): its parameters and summary figures, or its
    error. Never raises; returns only the summary figures (the trace stays here)."""
    # lazy: only a case (a Dask worker) runs one; the client skips analysis and bags (~50 ms)
    from marine_gnc.runs.batch import run_in_process
    single_blas_thread()
    row: dict[str, Any] = dict(case)
    t0 = time.perf_counter()
    try:
        sc = load_scenario(scenario)
        if duration is not None:
            sc.duration = duration
        with tempfile.TemporaryDirectory(prefix='case_') as tmp:
            _, s = run_in_process(sc, Path(tmp), overrides, quiet=True, make_plot=False)
        row.update(_flat(s))
        row['seed'] = s.get('seed')
        row['error'] = ''
    except Exception as exc:   # noqa: BLE001 - a failed case is recorded, the rest go on
        row['error'] = _one_line(exc)
        row['pass'] = False
    row['wall_s'] = round(time.perf_counter() - t0, 3)
    return row


def _one_line(exc: BaseException, n: int = 300) -> str:
    """``Type: message`` on one line, at most ``n`` characters."""
    text = f'{type(exc).__name__}: {" ".join(str(exc).split())}'.rstrip(': ')
    return text if len(text) <= n else text[:n - 3] + '...'


def _flat(s: dict) -> dict:
    """The summary figures as flat columns (``dp.position_error_p95``, ...); an absent
    figure (NaN in memory, ``null`` in a summary.json: :mod:`marine_gnc.core.jsonout`) is NaN."""
    out: dict[str, Any] = {'pass': bool(s.get('pass'))}
    for sec in ('dp', 'observer', 'actuators'):
        for k, v in (s.get(sec) or {}).items():
            if v is None:
                v = math.nan
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out[f'{sec}.{k}'] = v
            elif isinstance(v, dict):
                for k2, v2 in v.items():
                    v2 = math.nan if v2 is None else v2
                    if isinstance(v2, (int, float)):
                        out[f'{sec}.{k}.{k2}'] = v2
    for k, cr in (s.get('criteria') or {}).items():
        out[f'criteria.{k}.pass'] = bool(cr.get('pass'))
    return out


def _absent_as_nan(row: dict) -> dict:
    """A row of ``cases.jsonl`` as it was in memory: an absent figure (``null`` with
    ``<key>_reason``, :mod:`marine_gnc.core.jsonout`) back to NaN, the reason dropped."""
    out = dict(row)
    for k in [k for k in row if k.endswith('_reason')]:
        base = k[:-len('_reason')]
        if base in out and out[base] is None:
            out[base] = math.nan
            del out[k]
    return out


def prepare_log(camp: Campaign, out: Path, resume: bool) -> dict[int, dict]:
    """The kept cases (``resume``) or none, before any cluster starts; ResumeError."""
    log = out / 'cases.jsonl'
    if resume and log.exists():
        return read_log(log, fingerprint(camp))
    return {}


def run_campaign(camp: Campaign, out: Path, workers: int = 2, scheduler: str | None = None,
                 resume: bool = False, quiet: bool = False, dashboard: bool = False,
                 tls: Any = None, done: dict[int, dict] | None = None) -> list[dict]:
    """Run every case not yet in ``out/cases.jsonl``; write ``results.csv``; all rows.

    A case whose task fails on the cluster (the package not importable there, a worker lost
    beyond Dask's retries) is recorded with its error like a case that raised.

    Raises
    ------
    ResumeError
        ``resume`` of another campaign's cases.
    marine_gnc.runs.cluster.ClusterError
        A bad worker count or scheduler, or a cluster without this marine_gnc.
    """
    from dask.distributed import as_completed  # lazy: Dask is heavy (~0.15 s), campaigns only
    fp = fingerprint(camp)
    out.mkdir(parents=True, exist_ok=True)
    log = out / 'cases.jsonl'
    if done is None:
        done = prepare_log(camp, out, resume)
    todo = [c for c in camp.cases if c['case'] not in done]
    conn = connect(scheduler, workers, dashboard=dashboard, tls=tls)
    if conn.dashboard and not quiet:
        print(f'[campaign] dashboard: {conn.dashboard}', flush=True)
    t0 = time.perf_counter()
    try:
        futures = {conn.client.submit(run_case, camp.scenario, camp.duration,
                                      _overrides(camp, c), c, pure=False): c for c in todo}
        tmp = log.with_suffix('.jsonl.tmp')     # the kept cases survive a kill here
        with open(tmp, 'w', encoding='utf-8') as f:
            f.write(jsonout.dumps({FINGERPRINT: fp}) + '\n')
            for i in sorted(done):
                f.write(jsonout.dumps(done[i]) + '\n')
        os.replace(tmp, log)
        with open(log, 'a', encoding='utf-8') as f:
            for k, fut in enumerate(as_completed(futures), 1):
                try:
                    row = fut.result()
                except Exception as exc:   # noqa: BLE001 - the task itself failed: recorded
                    row = dict(futures[fut], error=_one_line(exc), wall_s=math.nan)
                    row['pass'] = False
                done[int(row['case'])] = row
                f.write(jsonout.dumps(row) + '\n')
                f.flush()
                if not quiet:
                    _bar(k, len(todo), time.perf_counter() - t0)
    finally:
        conn.close()
    rows = [done[i] for i in sorted(done)]
    write_csv(rows, out / 'results.csv')
    _report(camp, rows, out)
    return rows


def _report(camp: Campaign, rows: list[dict], out: Path) -> None:
    """Write ``report.md`` and its plots; a report that fails leaves the table intact."""
    drawn = camp.spec.get('drawn_seed')       # one seed per draw: not a swept parameter
    params = [k for k in (camp.cases[0] if camp.cases else {})
              if k != 'case' and not (drawn and k == 'simulator.seed')]
    try:
        write_report(rows, out, camp.name, params)
    except Exception as exc:   # noqa: BLE001 - the results table is written already
        print(f'[campaign] report not written: {type(exc).__name__}: {exc}', file=sys.stderr)


def _bar(k: int, n: int, wall: float) -> None:
    w = 30
    filled = int(w * k / n) if n else w
    eta = wall / k * (n - k) if k else math.nan
    print(f'\r[campaign] [{"#" * filled}{"." * (w - filled)}] {k}/{n} cases, '
          f'{wall:.0f} s, about {eta:.0f} s left', end='' if k < n else '\n', flush=True)


def write_csv(rows: list[dict], path: Path) -> None:
    """One row per case, the union of the columns (case parameters first)."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, '') for k in cols})


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run marine_gnc campaign``: 0 when every case passed, 1 when one
    failed or raised, 2 for a bad campaign, option or cluster (one line), 130 on Ctrl-C."""
    single_blas_thread()
    ap = cli.ArgumentParser(prog='campaign', description=__doc__.split('\n\n')[0])
    ap.add_argument('file', help='campaign YAML (config/campaigns/<name> or a path)')
    ap.add_argument('--output', '-o', default=None, help='output directory (runs/<name>)')
    ap.add_argument('--workers', type=int, default=2, help='embedded LocalCluster processes')
    ap.add_argument('--scheduler', default=None,
                    help='address of a running Dask scheduler (tcp:// or tls://HOST:PORT)')
    ap.add_argument('--tls-ca-file', default=None, help='TLS: CA certificate (PEM)')
    ap.add_argument('--tls-cert', default=None, help='TLS: this client\'s certificate (PEM)')
    ap.add_argument('--tls-key', default=None, help='TLS: this client\'s private key (PEM)')
    ap.add_argument('--no-dashboard', action='store_true',
                    help='no dashboard for the embedded cluster')
    ap.add_argument('--resume', action='store_true', help='run only the cases not yet done')
    ap.add_argument('--quiet', action='store_true')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        camp = load_campaign(args.file)
        out = Path(args.output or f'runs/{camp.name}')
        if args.scheduler is not None:
            check_address(args.scheduler)
        elif args.workers < 1:
            raise ClusterError(f'--workers {args.workers}: expected a positive number of '
                               'worker processes')
        tls = security(args.tls_ca_file, args.tls_cert, args.tls_key)
        done = prepare_log(camp, out, args.resume)
    except (ConfigError, ClusterError, ResumeError) as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return 2
    try:
        rows = run_campaign(camp, out, args.workers, args.scheduler, args.resume, args.quiet,
                            dashboard=not args.no_dashboard, tls=tls, done=done)
    except (ClusterError, ResumeError) as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'\n[campaign] interrupted: finished cases kept in {out}/cases.jsonl '
              '(--resume runs the rest)', file=sys.stderr)
        return 130
    raised = [r['case'] for r in rows if r.get('error')]
    failed = [r['case'] for r in rows if not r.get('error') and not r.get('pass')]
    passed = len(rows) - len(raised) - len(failed)

    def which(cases: list) -> str:
        return f' (case {", ".join(map(str, cases[:10]))}{", ..." if len(cases) > 10 else ""})' \
            if cases else ''
    print(f'[campaign] {len(rows)} cases: {passed} pass, {len(failed)} fail{which(failed)}, '
          f'{len(raised)} raised{which(raised)}; wrote {out}/results.csv and {out}/report.md')
    return 1 if failed or raised else 0


if __name__ == '__main__':
    raise SystemExit(main())
