"""Scenarios in one process, without ROS: the batch path of the ``scenario`` runner.

    python -m marine_gnc.runs.batch dp_demo --output runs/dp_demo_batch
    scenario --in-process dp_demo            # the same through the ROS runner's command line

:func:`run_in_process` runs a scenario of ``config/scenarios/`` on the loop objects
(:class:`marine_gnc.runs.dp_stack.DPStack`: the trajectory of the four-process lockstep run,
bit for bit), reads the run's messages with the code that reads a bag
(:func:`marine_gnc.runs.analysis.run_from_messages`) and writes the same ``summary.json``
and ``dp.png`` as the ROS runner. Exit code 0 when every criterion holds, 1 when one fails,
2 for a configuration error.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np
import yaml

from marine_gnc.core import jsonout
from marine_gnc.core.config import ConfigError
from marine_gnc.runs import analysis
from marine_gnc.loops.datum import datum_radians
from marine_gnc.runs import cli
from marine_gnc.runs.cluster import single_blas_thread
from marine_gnc.runs.dp_stack import scenario_stack
from marine_gnc.runs.scenario import load_scenario, plot, Scenario

#: Integer-typed parameters; every other number given on the command line is a double.
INT_PARAMS = ('seed',)


def parse_value(name: str, text: str):
    """A ``--set`` value as the parameter's type (numbers are doubles but ``seed``)."""
    v = yaml.safe_load(text)
    if isinstance(v, int) and not isinstance(v, bool) and name not in INT_PARAMS:
        return float(v)
    return v


def parse_sets(sc: Scenario, items: list[str]) -> dict:
    """``NODE.PARAM=VALUE`` overrides by node; ConfigError naming the item."""
    overrides: dict = {}
    for item in items:
        key, sep, value = item.partition('=')
        node, dot, pname = key.partition('.')
        if not sep or not dot or node not in sc.nodes:
            raise ConfigError('--set', item, f'expected NODE.PARAM=VALUE with NODE in '
                                             f'{sorted(sc.nodes)}')
        overrides.setdefault(node, {})[pname] = parse_value(pname, value)
    return overrides


def run_info(sc: Scenario, overrides: dict) -> analysis.RunInfo:
    """The RunInfo of a scenario run (datum, wave period and dropout from the simulator's
    parameters), as the ROS runner stores it in the bag."""
    sim_p = dict(sc.nodes.get('simulator') or {})
    sim_p.update(overrides.get('simulator', {}))
    datum = datum_radians(sim_p)        # datum_lat_deg/lon_deg, or the deprecated radians
    wave_tp = float(sim_p.get('wave_tp', 9.0))
    win = sim_p.get('gnss_dropout_windows', [])
    dropout = (float(win[0]), float(win[1])) if len(win) >= 2 and win[1] > win[0] else None
    return analysis.RunInfo.from_scenario(sc, wave_tp, dropout, datum, sc.vessel)


def run_in_process(sc: Scenario, out: Path, overrides: dict | None = None,
                   quiet: bool = False, make_plot: bool = True) -> tuple[int, dict]:
    """Run a DP scenario in one process; write ``summary.json`` (and ``dp.png``) to ``out``.

    Returns
    -------
    (int, dict)
        Exit code (0 pass, 1 a criterion failed) and the summary.
    """
    overrides = overrides or {}
    out.mkdir(parents=True, exist_ok=True)
    stack = scenario_stack(sc, overrides)
    period = stack.plant.period
    n_end = int(round(sc.duration / period))
    t0 = time.perf_counter()
    next_report = 0.0
    while int(round(stack.t / period)) < n_end:
        stack.period()
        if not quiet and stack.t >= next_report - 1e-9:
            _progress(sc, stack, time.perf_counter() - t0)
            next_report += sc.duration / 10.0
    wall = time.perf_counter() - t0
    messages = stack.trace.messages(stack.alloc.names)
    run = analysis.run_from_messages(run_info(sc, overrides), messages)
    summary = analysis.summarize(run)
    counts: dict = {}
    for topic, _, _ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    summary.update({
        'law': stack.dp.values.get('law'), 'seed': int(stack.plant.values['seed']),
        'lockstep': True, 'in_process': True, 'wall_time_s': round(wall, 2),
        'real_time_factor': round(sc.duration / wall, 2) if wall > 0 else None,
        'lockstep_misses': 0, 'messages': counts,
        'refused': [str(r) for r in stack.refused[:20]],
    })
    write_outputs(summary, run, sc, out, make_plot)
    if not quiet:
        report(summary, out)
    return (0 if summary.get('pass') else 1), summary


def write_outputs(summary: dict, run, sc: Scenario, out: Path, make_plot: bool) -> None:
    """``summary.json`` (strict JSON: a figure the run could not give is null, its reason
    named) and, with ``make_plot``, ``dp.png``, of the run evaluated from its bag (``run``:
    :func:`marine_gnc.runs.analysis.run_from_messages`'s result): the same files for the
    in-process runner and the node runner."""
    with open(out / 'summary.json', 'w', encoding='utf-8') as f:
        jsonout.dump(summary, f, analysis.absent_reason(run.info, run.info.duration),
                     indent=2)
    if make_plot:
        plot(run.info, run.rec, run.layout, out / 'dp.png',
             f'{sc.name} ({summary["law"]}): {sc.description}')


def _progress(sc: Scenario, stack, wall: float) -> None:
    txt = f'[scenario] t = {stack.t:6.1f} / {sc.duration:.0f} s  wall {wall:6.1f} s'
    period = stack.last_period
    if period is not None:
        sp = sc.setpoint_at(np.array([stack.t]), np.zeros(3))[0]
        e = period.eta - sp
        txt += f'  error N {e[0]:+6.2f} m  E {e[1]:+6.2f} m  psi {math.degrees(e[2]):+6.2f} deg'
    print(txt, flush=True)


def report(s: dict, out: Path) -> None:
    """Print a run's summary (both runners)."""
    print('\n[scenario] summary', flush=True)
    dp = s.get('dp', {})
    obs = s.get('observer', {})
    print(f'  DP over {dp.get("window")}: position p95 {dp.get("position_error_p95", 0):.3f} m, '
          f'heading p95 {dp.get("heading_error_p95_deg", 0):.3f} deg')
    if obs:
        print(f'  observer: position RMS {obs["position_rms"]:.3f} m, heading RMS '
              f'{obs["heading_rms_deg"]:.3f} deg, WF power ratio {obs.get("wf_power_ratio")}')
        if 'dropout_max_error' in obs:
            print(f'  GNSS dropout {obs["dropout"]}: max error {obs["dropout_max_error"]:.2f} m,'
                  f' after reconvergence {obs["after_dropout_max_error"]:.2f} m')
    print(f'  actuators: {s.get("actuators")}')
    print(f'  wall {s["wall_time_s"]} s, real-time factor {s["real_time_factor"]}, '
          f'lockstep misses {s.get("lockstep_misses")}'
          + (' (in one process)' if s.get('in_process') else ''))
    for name, cr in s['criteria'].items():
        print(f'  [{"PASS" if cr["pass"] else "FAIL"}] {name}: {cr["value"]:.4g} '
              f'(limit {cr["limit"]:.4g})')
    if 'error' in s:
        print(f'  ERROR: {s["error"]}')
    print(f'  => {"PASS" if s.get("pass") else "FAIL"}; wrote {out}/summary.json, {out}/dp.png'
          + (f', {out}/bag' if s.get('bag') else ''), flush=True)


def add_run_arguments(ap: argparse.ArgumentParser) -> None:
    """The command-line options of a scenario run (both runners)."""
    ap.add_argument('name', help='scenario name in config/scenarios/ or a YAML path')
    ap.add_argument('--output', '-o', default=None, help='output directory (runs/<name>)')
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='override a node parameter, e.g. dp_controller.law=lqr')
    ap.add_argument('--duration', type=float, default=None, help='simulated seconds')
    ap.add_argument('--quiet', action='store_true')
    ap.add_argument('--no-plot', action='store_true')


def prepare(args: argparse.Namespace) -> tuple[Scenario, dict, Path]:
    """The scenario, its overrides and the output directory of parsed run options
    (:func:`add_run_arguments`); ConfigError naming the file and key."""
    sc = load_scenario(args.name)
    overrides = parse_sets(sc, args.set)
    if args.duration is not None:
        sc.duration = args.duration
    return sc, overrides, Path(args.output or f'runs/{sc.name}')


def main(argv: list[str] | None = None) -> int:
    """``python -m marine_gnc.runs.batch NAME`` (no ROS needed)."""
    single_blas_thread()        # the floating point of a campaign's case (Dask's workers)
    ap = cli.ArgumentParser(prog='batch', description=__doc__.split('\n\n')[0])
    add_run_arguments(ap)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        sc, overrides, out = prepare(args)
        code, _ = run_in_process(sc, out, overrides, quiet=args.quiet,
                                 make_plot=not args.no_plot)
    except ConfigError as exc:
        print(f'configuration error: {exc}', file=sys.stderr)
        return 2
    return code


if __name__ == '__main__':
    raise SystemExit(main())
