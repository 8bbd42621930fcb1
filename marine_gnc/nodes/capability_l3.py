"""``capability_l3`` (= ``capability --level 3``): DP capability Level 3 (time domain), no ROS.

    capability --level 3 --directions 0 90 180 270 --seeds 1 2 3 --workers 2
    capability_l3 --case A --failure-at 300 --settle 300 --window 300

Per environment direction (from, relative to the bow, clockwise), bisects the mean wind speed
of the Beaufort table (Hs, Tp and current from the same row interpolation as Levels 1 and 2)
with the full closed loop of the ``dp_demo`` stack on the capability vessel (default
``psv_mmc887``; :mod:`marine_gnc.capability.level3`): the same thrust losses ([3.9]) and failure
cases as the static levels, the static levels' mean wave drift varying slowly with the wave
groups, several seeds per condition and a statistic (``--statistic all``: every seed holds;
``mean``). Held when, after ``--settle`` s, the true position stays within
``--max-position`` m and the heading within ``--max-heading`` deg of the setpoint for
``--window`` s; with ``--failure-at`` the case's actuators trip during an intact run and the
window measures the transient. Each simulation is a Dask task; directions and seeds in
parallel on an embedded LocalCluster (``--workers``) or a running scheduler
(``--scheduler``). Writes ``capability_l3.json`` (per direction: limit, Beaufort number,
simulations, wall time, every run; the Level 2 limits of the same case alongside) and
``capability_l3.png`` (Level 3 points over the Level 2 envelope) into ``--output``.

Exit code 0 on success, 2 for bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from marine_gnc.capability import level3 as l3
from marine_gnc.core import jsonout
from marine_gnc.runs import cli
from marine_gnc.runs.cluster import single_blas_thread

PROG = 'capability_l3'


def _parser() -> argparse.ArgumentParser:
    ap = cli.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    ap.add_argument('--scenario', default='dp_demo', help='base scenario (timeline emptied)')
    ap.add_argument('--directions', type=float, nargs='+', default=[0.0, 90.0, 180.0, 270.0],
                    help='environment directions (deg from, relative to the bow)')
    ap.add_argument('--settle', type=float, default=l3.DEFAULT_SETTLE,
                    help='settling time (simulated s)')
    ap.add_argument('--window', type=float, default=l3.DEFAULT_WINDOW,
                    help='evaluation window (simulated s)')
    ap.add_argument('--max-position', type=float, default=l3.DEFAULT_MAX_POSITION,
                    help='position excursion limit (m)')
    ap.add_argument('--max-heading', type=float, default=l3.DEFAULT_MAX_HEADING_DEG,
                    help='heading deviation limit (deg)')
    ap.add_argument('--tolerance', type=float, default=l3.DEFAULT_TOLERANCE,
                    help='bisection bracket width (m/s)')
    ap.add_argument('--seed', type=int, default=None,
                    help='one simulator seed (instead of --seeds)')
    ap.add_argument('--seeds', type=int, nargs='+', default=list(l3.DEFAULT_SEEDS),
                    help='simulator seeds per condition')
    ap.add_argument('--statistic', default='all', choices=list(l3.STATISTICS),
                    help='held when every seed holds (all) or the mean excursions hold (mean)')
    ap.add_argument('--vessel', default=l3.DEFAULT_VESSEL,
                    help='vessel (its DNV data give the thrust losses and the cases)')
    ap.add_argument('--no-losses', action='store_true',
                    help='leave out the [3.9] thrust losses (comparisons only)')
    ap.add_argument('--drift-group-factor', type=float, default=l3.DEFAULT_DRIFT_GROUP_FACTOR,
                    help='correlation time of the slowly varying wave drift in Tp (0: mean)')
    ap.add_argument('--failure-at', type=float, default=None,
                    help='trip the case\'s actuators at this time of an intact run (s)')
    ap.add_argument('--case', default='intact',
                    help='intact, a thruster or a redundancy group of the vessel file: its '
                         'actuators failed in the plant and left out by the allocation')
    ap.add_argument('--workers', type=int, default=2, help='embedded LocalCluster processes')
    ap.add_argument('--scheduler', default=None,
                    help='address of a running Dask scheduler (tcp:// or tls://HOST:PORT)')
    ap.add_argument('--no-dashboard', action='store_true',
                    help='no dashboard for the embedded cluster')
    ap.add_argument('--output', '-o', default='runs/capability_l3', help='output directory')
    ap.add_argument('--no-plot', action='store_true', help='JSON only')
    ap.add_argument('--quiet', action='store_true')
    return ap


def main(args: list[str] | None = None) -> int:
    """Entry point of ``capability_l3``; the exit code."""
    single_blas_thread()        # the same floating point as the Dask workers
    ap = _parser()
    try:
        a = ap.parse_args(sys.argv[1:] if args is None else args)
    except SystemExit as exc:         # --help (0) or an argparse error (2, message printed)
        return int(exc.code or 0)
    try:
        # lazy: runs.scenario loads scipy.signal (~1 s), not needed for --help or a bad option
        from marine_gnc.runs.scenario import load_scenario
        load_scenario(a.scenario)         # a bad name: exit 2 before any cluster starts
        st = l3.Level3Settings(scenario=a.scenario, settle=a.settle, window=a.window,
                               max_position=a.max_position, max_heading_deg=a.max_heading,
                               tolerance=a.tolerance, seed=a.seed, case=a.case,
                               failed=l3.case_actuators(a.case, a.vessel), vessel=a.vessel,
                               seeds=tuple(a.seeds), statistic=a.statistic,
                               losses=not a.no_losses,
                               drift_group_factor=a.drift_group_factor,
                               failure_at=a.failure_at).check()
        lv2 = l3.static_limits(a.directions, vessel=a.vessel, case=a.case)

        def progress(row):
            if not a.quiet:
                print(f'[capability_l3] {row["direction_deg"]:6.1f} deg  '
                      f'{row["wind_speed"]:6.2f} m/s  seed {row["seed"]}  '
                      f'{"held" if row["held"] else "lost"}  max {row["max_position"]:.2f} m, '
                      f'{row["max_heading_deg"]:.2f} deg  ({row["wall_s"]:.1f} s)'
                      + (f'  error: {row["error"]}' if row['error'] else ''), flush=True)
        res = l3.run_level3(a.directions, st, workers=a.workers, scheduler=a.scheduler,
                            progress=progress, dashboard=not a.no_dashboard and not a.quiet)
    except ValueError as exc:           # ConfigError is one too: names the file and key
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    out = Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    data = res.to_dict({'level': 2, 'wind_speed': lv2.wind_speed[a.case],
                        'capped': lv2.capped[a.case]})
    (out / 'capability_l3.json').write_text(jsonout.dumps(data, indent=1) + '\n')
    if not a.no_plot:
        full = l3.static_limits(list(range(0, 360, 10)), vessel=a.vessel, case=a.case)
        l3.plot(res, out / 'capability_l3.png', full)
    if not a.quiet:
        print(f'{"dir deg":>8} {"L3 m/s":>7} {"BF":>3} {"L2 m/s":>7} {"steps":>5} {"wall s":>7}')
        for k, d in enumerate(res.directions_deg):
            v2 = lv2.wind_speed[a.case][k]
            print(f'{d:8.1f} {res.wind_speed[k]:7.2f} {res.table.band(res.wind_speed[k]):3d} '
                  f'{v2:7.2f}{"*" if lv2.capped[a.case][k] else " "}'
                  f'{res.simulations[k]:5d} {res.wall_s[k]:7.1f}')
        print(f'[capability_l3] {int(res.simulations.sum())} bisection steps x '
              f'{1 if st.seed is not None else len(st.seeds)} seeds, '
              f'{res.total_wall_s:.1f} s wall ({res.workers or "external"} workers); '
              f'* Level 2 capped at the table top; wrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
