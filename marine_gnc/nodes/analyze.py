"""``analyze``: the figures, plots and Markdown report of a recorded run (no ROS needed).

    analyze runs/dp_demo/bag -o runs/dp_demo/analysis [--window 400 600] [--duration 600]
    analyze my_bag --setpoint 0 10 5 45      # a bag recorded by hand: setpoint at t = 0 s

Reads the bag with rosbags and computes what ``scenario`` writes to ``summary.json`` with the
same code (:mod:`marine_gnc.runs.analysis`): DP error statistics, observer errors, actuator limits,
thrust and power per actuator, cross-track error per leg (with ``guidance/cross_track_error``),
and the heading-autopilot and seakeeping figures when their modules and topics exist. Writes
``summary.json``, ``report.md`` and PNG plots.

Criteria only when the bag's run had some (a bag the ``scenario`` runner wrote): exit code 0
when the run passes them, 1 when it fails one. A bag recorded by hand (``bag_recorder``) has
none: the figures are reported, ``"pass": null`` in ``summary.json``, exit code 0. The DP
setpoint history comes from ``dp/setpoint`` in the bag, or from ``--setpoint`` (which
replaces it); without any, the errors are against (0, 0, 0) and a WARNING line says so. The
evaluation window never starts before the bag's first message (moved, with a note). Exit
code 2 for a bag that cannot be read (the error names the file; a bag of a killed recorder:
run ``bag_recover`` first) and for a bag without any message on the run's topics (the line
says which topics the bag has). ``summary.json`` is strict JSON: an absent figure (no
sample in its window) is ``null`` with ``<figure>_reason`` beside it, never NaN.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from marine_gnc.core import jsonout
from marine_gnc.runs import analysis
from marine_gnc.bags import BagError
from marine_gnc.core.config import ConfigError
from marine_gnc.runs import cli


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``analyze``."""
    ap = cli.ArgumentParser(prog='analyze', description=__doc__.split('\n\n')[0],
                            epilog=__doc__.split('\n\n', 2)[2],
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', help='bag directory (metadata.yaml and storage files)')
    ap.add_argument('--output', '-o', default=None, help='output directory (<bag>_analysis)')
    ap.add_argument('--window', type=float, nargs=2, default=None, metavar=('START', 'END'),
                    help='evaluation window (s), default the run\'s criteria window')
    ap.add_argument('--duration', type=float, default=None, help='use messages up to this')
    ap.add_argument('--vessel', default=None, help='vessel file (default the run\'s)')
    ap.add_argument('--setpoint', type=float, nargs=4, action='append', default=None,
                    metavar=('T', 'N', 'E', 'PSI_DEG'),
                    help='DP setpoint from time T (s, message stamps) on: North, East (m), '
                    'heading (deg); repeat for a history; replaces the bag\'s setpoints')
    ap.add_argument('--baseline', default=None, metavar='BAG',
                    help='a run without roll damping: gives the roll reduction (13.135)')
    ap.add_argument('--quiet', action='store_true')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    out = Path(args.output or f'{args.bag.rstrip("/")}_analysis')
    setpoints = None
    if args.setpoint:
        setpoints = [(t, [n, e, math.radians(psi)]) for t, n, e, psi in args.setpoint]
        if not all(math.isfinite(x) for sp in args.setpoint for x in sp):
            ap.error(f'--setpoint: values must be finite, got {args.setpoint}')
    if args.window is not None and not args.window[0] < args.window[1]:
        ap.error(f'--window: START must be before END, got {args.window}')
    try:
        run = analysis.read_run(args.bag, duration=args.duration, vessel=args.vessel,
                                setpoints=setpoints)
        if not run.counts:
            in_bag = ', '.join(f'{t} {n}' for t, (_, n) in sorted(run.topics.items()) if n)
            print(f'analyze: {args.bag}: nothing to analyse: no message on the run\'s topics '
                  f'({", ".join(analysis.RUN_TOPICS)})'
                  f'; the bag has {in_bag or "no messages"}', file=sys.stderr)
            return 2
        if args.window is not None:
            run.info.criteria['window'] = list(args.window)
        notes = [n for n in [run.setpoint_note, analysis.clip_window(run)] if n]
        warnings = analysis.setpoint_warnings(run)
        base = analysis.read_run(args.baseline) if args.baseline else None
        summary = analysis.summarize(run, base)
        if 'error' in summary and not analysis.has_criteria(run.info):
            warnings.append(summary['error'])
        summary['notes'] = [f'WARNING: {w}' for w in warnings] + notes + summary['notes']
        if not analysis.has_criteria(run.info):
            summary['pass'] = None
        summary['verdict'] = analysis.verdict(run, summary)
        files = analysis.write_report(run, summary, out)
    except (BagError, ConfigError) as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 2
    with open(out / 'summary.json', 'w', encoding='utf-8') as f:
        jsonout.dump(summary, f, analysis.absent_reason(run.info, run.info.duration),
                     indent=2)
    for w in warnings:      # loud, even with --quiet
        print(f'analyze: WARNING: {w}', file=sys.stderr)
    if not args.quiet:
        print(f'analyze: {args.bag}: {summary["verdict"]}; wrote '
              f'{out / "summary.json"}, ' + ', '.join(str(p) for p in files))
        for n in summary['notes']:
            if not n.startswith('WARNING: '):
                print(f'  note: {n}')
    if summary['pass'] is None:
        return 0
    return 0 if summary['pass'] else 1


if __name__ == '__main__':
    raise SystemExit(main())
