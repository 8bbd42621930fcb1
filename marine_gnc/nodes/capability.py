"""``capability``: DP capability by DNV-ST-0111 (Level 1, 2 or 3) of a vessel, no ROS needed.

    capability                                   # Level 1 of psv_mmc887 into runs/capability
    capability --level 2 --vessel psv_mmc887 --step 5
    capability --level 3 --directions 0 90 --seeds 1 2 3     # = capability_l3 ...

Level 1 (default) and Level 2 (:mod:`marine_gnc.capability.dnv`): for every environment
direction (0..350 deg, step ``--step``, [2.4.6]) and for the intact vessel, every single
thruster and every redundancy group of the vessel file (and ``--group`` options), the DP
capability number (the last row of the weather table whose factored loads the effective
thrust balances, counted up from Beaufort 1) and the limiting wind speed between the rows.
Level 1 takes the standard's load formulas from the main particulars (``dp`` of the vessel
file), Level 2 the vessel's own wind and current models and its drift table (or the Level 1
drift formula). ``--table`` takes a site's own wind/Hs/Tp/current relation (Level 2-site).
Writes ``capability.csv`` (case x direction), ``capability.json`` (settings, per case arrays,
summary and the notation), ``capability.png`` (polar plot), ``capability_loads.csv`` (loads
per direction) and ``capability_report.md`` / ``capability_report.html`` into ``--output``.

``--level 3`` runs the time-domain analysis (:mod:`marine_gnc.nodes.capability_l3`, the same
options as ``capability_l3``).

Exit code 0 on success, 2 for bad input (the message names the option or the file and key).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
import sys

from marine_gnc.capability import level1 as cap
from marine_gnc.core import jsonout
from marine_gnc.capability import report as rep
from marine_gnc.capability import dnv_st_0111 as dnv
from marine_gnc.capability.dnv import DNVCapability, model_for_level2
from marine_gnc.runs import cli
from marine_gnc.runs.cluster import single_blas_thread

PROG = 'capability'
DEFAULT_VESSEL = 'psv_mmc887'

#: What the report states as assumptions of this implementation (doc/capability.md has more).
ASSUMPTIONS = (
    'Formulas of [3.5]-[3.7], [3.9.2]-[3.9.5], [3.11.3], [3.12.3] and Tables 2-1, 3-1 to 3-4 '
    'as in two independent public transcriptions of DNV-ST-0111; the PDF was not opened here '
    '(doc/capability.md lists what is confirmed by both and what by one).',
    'Thrust-thruster interaction is taken as the forbidden sectors of [3.11.3] (no thruster '
    'flushes a working one within 15 D); the reduced thrust of [3.11.4] (flushing a dead '
    'thruster) and the skeg losses of [3.11.5] are not applied; rudders ([3.10]) are not '
    'modelled.',
    'Power at part thrust P = P_B (T / T_eff)^1.5, from inverting [3.9.2]; chords of the '
    'curve in the balance (conservative).',
    'The limiting wind speed between two rows interpolates Hs, Tp and current linearly in the '
    'wind speed (this package); the DP capability numbers use the rows only.',
    'Worst-case single failure: the loss of one redundancy group (its thrusters and its '
    'switchboard power).',
)


def _parser() -> argparse.ArgumentParser:
    ap = cli.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    ap.add_argument('--level', default='1', choices=['1', '2', '3'],
                    help='DNV-ST-0111 level: 1 (standard formulas), 2 (vessel models), '
                         '3 (time domain: capability_l3)')
    ap.add_argument('--vessel', default=DEFAULT_VESSEL, help='vessel name or YAML path')
    ap.add_argument('--output', '-o', default='runs/capability', help='output directory')
    ap.add_argument('--table', default='beaufort',
                    help='weather table in config/capability (name or YAML path); a site table '
                         'for Level 2-site')
    ap.add_argument('--step', type=float, default=10.0, help='direction step (deg)')
    ap.add_argument('--dynamic-factor', type=float, default=dnv.DYNAMIC_FACTOR,
                    help='factor on the summed loads (1.25, [3.2.2])')
    ap.add_argument('--group', action='append', default=[], metavar='NAME=T1,T2',
                    help='further thruster group failing together (repeatable; no power of '
                         'its own)')
    ap.add_argument('--tolerance', type=float, default=0.05,
                    help='bisection bracket of the limit between two rows (m/s)')
    ap.add_argument('--no-ventilation', action='store_true',
                    help='leave out the [3.9.4] ventilation loss (comparisons only)')
    ap.add_argument('--no-plot', action='store_true', help='tables, JSON and report only')
    ap.add_argument('--quiet', action='store_true')
    return ap


def parse_groups(specs: list[str]) -> dict[str, list[str]]:
    """``NAME=T1,T2`` strings to a mapping; ValueError naming ``--group`` if malformed."""
    out: dict[str, list[str]] = {}
    for s in specs:
        name, sep, members = s.partition('=')
        name = name.strip()
        ms = [m.strip() for m in members.split(',') if m.strip()]
        if not sep or not name or not ms:
            raise ValueError(f'--group: expected NAME=THRUSTER[,THRUSTER...], got "{s}"')
        if name in out:
            raise ValueError(f'--group: group "{name}" given twice')
        out[name] = ms
    return out


def write_csv(rows: list[dict], path: Path) -> None:
    """A list of equal dicts as CSV."""
    with open(path, 'w', encoding='utf-8', newline='') as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def analysis(a: argparse.Namespace) -> DNVCapability:
    """The Level 1/2 analysis of the options (ValueError / ConfigError on bad input)."""
    level = int(a.level)
    vessel = dnv.load_dp_vessel(a.vessel, level)
    extra = parse_groups(a.group)
    if extra:
        groups = list(vessel.groups)
        names = vessel.names
        for g, ms in cap.check_groups(extra, names).items():
            if g in {x.name for x in groups}:
                raise ValueError(f'--group: "{g}" is a redundancy group of the vessel file')
            groups.append(dnv.RedundancyGroup(g, tuple(ms), None))
        vessel = dnv.DPVessel(vessel.name, vessel.main, vessel.thrusters, tuple(groups),
                              vessel.source, vessel.file)
    model = drift = None
    if level == 2:
        model, drift = model_for_level2(a.vessel)
    if not (a.tolerance > 0):
        raise ValueError(f'--tolerance must be > 0, got {a.tolerance}')
    return DNVCapability(vessel, level, cap.load_beaufort(a.table), model=model, drift=drift,
                         dynamic_factor=a.dynamic_factor, tolerance=a.tolerance,
                         ventilation=not a.no_ventilation)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``capability``."""
    single_blas_thread()        # the same floating point as the Dask workers of Level 3
    argv = sys.argv[1:] if args is None else list(args)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument('--level', default='1')
    known, rest = pre.parse_known_args(argv)
    if known.level == '3':
        from marine_gnc.nodes import capability_l3  # lazy: --level 3 only (~10 ms of start-up)
        return capability_l3.main(rest)
    ap = _parser()
    try:
        a = ap.parse_args(argv)
    except SystemExit as exc:         # --help (0) or an argparse error (2, message printed)
        return int(exc.code or 0)
    try:
        eng = analysis(a)
        result = eng.run(step_deg=a.step)
    except ValueError as exc:         # ConfigError is a ValueError: it names file and key
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    out = Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / 'capability.csv', out / 'capability.json', out / 'capability_loads.csv']
    write_csv(result.rows(), files[0])
    data = result.to_dict()
    data['notation'] = rep.notation(result)
    loads = eng.load_rows(result)
    data['loads_intact'] = loads
    with open(files[1], 'w', encoding='utf-8') as f:
        jsonout.dump(data, f, indent=1)
    write_csv(loads, files[2])
    image = ''
    if not a.no_plot:
        files.append(out / 'capability.png')
        rep.plot(result, files[-1])
        image = 'capability.png'
    command = 'capability ' + ' '.join(argv) if argv else 'capability'
    sections = rep.report_sections(result, loads, command, ASSUMPTIONS)
    files += [out / 'capability_report.md', out / 'capability_report.html']
    rep.write_markdown(sections, files[-2], image)
    rep.write_html(sections, files[-1], image)
    if not a.quiet:
        summ = result.summary()
        print(f'{PROG}: Level {eng.level}, {eng.vessel.name}, {len(result.directions_deg)} '
              f'directions, {len(result.cases)} cases; wrote ' + ', '.join(str(p) for p in files))
        for c, s in summ['cases'].items():
            print(f'  {c:>18}: DP number {s["dp_number_all"]:2d} (worst at '
                  f'{s["worst_direction_deg"]:.0f} deg, {s["min_wind_speed"]:.1f} m/s), '
                  f'{s["dp_number_bow"]} within +-30 deg of the bow')
        print(f'  worst single failure: {summ["worst_single_failure"]}; {rep.notation(result)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
