"""The campaign report: ``report.md`` and PNG plots from a campaign's results table.

    python -m marine_gnc.runs.campaign_report runs/<name>     # again, from cases.jsonl

From the rows :func:`marine_gnc.runs.campaign.run_campaign` returns (the case parameters as
``NODE.PARAM`` keys, the summary figures ``dp.*``, ``observer.*``, ``actuators.*``,
``criteria.*.pass``, ``pass``, ``error``, ``wall_s``, ``case``) it writes into the output
directory:

- ``report.md``: counts, the distribution of the main figures, the 5 worst cases by
  position error p95 with their parameters, the pass rate per value of each swept
  parameter, the failed criteria and the list of cases that raised with their errors;
- ``distributions.png``: histograms of the main figures over the cases that ran;
- ``pass_rate.png``: bar charts of the pass rate per value of each swept parameter.

A case that raised counts as not passing. A figure that is NaN (a run too short for its
window) is left out of its histogram and the worst-case ranking, and the report says how
many were. A table where every case raised still gives a report (without the plots of the
figures).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys
from typing import Any, Iterable

import numpy as np

from marine_gnc.runs import cli

#: the figures plotted and summarised: (column, label)
MAIN_FIGURES = (
    ('dp.position_error_p95', 'position error p95 [m]'),
    ('dp.heading_error_p95_deg', 'heading error p95 [deg]'),
    ('observer.position_rms', 'observer position RMS [m]'),
    ('actuators.max_utilization', 'max actuator utilisation [-]'),
)
#: the figure the worst cases are ranked by (largest first)
RANK_BY = 'dp.position_error_p95'
#: column prefixes of the summary figures (everything else dotted is a case parameter)
SUMMARY_SECTIONS = ('dp', 'observer', 'actuators', 'criteria')
#: a parameter with more distinct values than this (a Monte Carlo draw) is binned
MAX_LEVELS = 12
#: bins of a binned parameter
N_BINS = 5
N_WORST = 5


def _num(v: Any) -> float:
    """A figure as a float; NaN for a missing, empty or non-numeric value."""
    if isinstance(v, bool):
        return float(v)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _truthy(v: Any) -> bool:
    """``pass`` as a bool, also when read back from CSV text."""
    if isinstance(v, str):
        return v.strip().lower() in ('true', '1', 'yes')
    return bool(v)


def _raised(row: dict) -> bool:
    return bool(row.get('error'))


def passed(row: dict) -> bool:
    """True when the case ran and passed every criterion."""
    return not _raised(row) and _truthy(row.get('pass'))


def parameter_keys(rows: list[dict]) -> list[str]:
    """The case parameters: the ``NODE.PARAM`` keys that are not summary figures."""
    keys: list[str] = []
    for r in rows:
        for k in r:
            if ('.' in k and k.partition('.')[0] not in SUMMARY_SECTIONS
                    and k not in keys):
                keys.append(k)
    return keys


def _fmt(v: Any) -> str:
    """A parameter value or figure for a table."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return 'NaN' if math.isnan(v) else f'{v:.4g}'
    return str(v)


def _cell(text: str) -> str:
    """Text safe in one markdown table cell."""
    return ' '.join(str(text).split()).replace('|', '\\|')


def is_binned(values: list) -> bool:
    """True for more than ``MAX_LEVELS`` distinct numeric values (a Monte Carlo draw)."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    return numeric and len(set(values)) > MAX_LEVELS


def levels(rows: list[dict], key: str) -> list[tuple[str, list[dict]]]:
    """The groups of a parameter: [(label, rows)], one per value, or one per value range
    (``N_BINS`` equal-width bins, the last one closed) for a parameter with more than
    ``MAX_LEVELS`` distinct numeric values (a Monte Carlo draw)."""
    have = [r for r in rows if key in r]
    values = []
    for r in have:
        if r[key] not in values:
            values.append(r[key])
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        values.sort()
    if not is_binned(values):
        return [(_fmt(v), [r for r in have if r[key] == v]) for v in values]
    lo, hi = float(values[0]), float(values[-1])
    edges = [lo + (hi - lo) * i / N_BINS for i in range(N_BINS + 1)]
    edges[-1] = hi
    out = []
    for i in range(N_BINS):
        a, b = edges[i], edges[i + 1]
        last = i == N_BINS - 1
        grp = [r for r in have if a <= r[key] < b or (last and r[key] == b)]
        out.append((f'[{a:.4g}, {b:.4g}{"]" if last else ")"}', grp))
    return out


def pass_rates(rows: list[dict], key: str) -> list[dict]:
    """Per group of a parameter: label, cases, passed, raised, rate (NaN when empty)."""
    out = []
    for label, grp in levels(rows, key):
        n = len(grp)
        p = sum(1 for r in grp if passed(r))
        out.append({'value': label, 'cases': n, 'passed': p,
                    'raised': sum(1 for r in grp if _raised(r)),
                    'rate': p / n if n else math.nan})
    return out


def _pct(rate: float) -> str:
    return 'n/a' if math.isnan(rate) else f'{100.0 * rate:.1f} %'


def _stats(values: list[float]) -> str:
    a = np.asarray(values, dtype=float)
    return ' | '.join(f'{x:.4g}' for x in (a.min(), np.median(a), np.percentile(a, 95),
                                           a.max()))


def _panel_grid(n: int):
    """A figure with ``n`` panels in two columns (one for a single panel): (fig, axes)."""
    import matplotlib  # lazy: matplotlib only for the plots
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen
    ncol = 2 if n > 1 else 1
    nrow = math.ceil(n / ncol)
    return plt.subplots(nrow, ncol, figsize=(5.5 * ncol, 3.6 * nrow), squeeze=False)


def _save_panels(fig, axes, n: int, title: str, path: Path) -> Path:
    """Hide the panels after the first ``n``, title, save to ``path`` and close."""
    import matplotlib.pyplot as plt  # lazy: matplotlib only for the plots
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_distributions(ran: list[dict], path: Path) -> Path | None:
    """Histograms of the main figures over the cases that ran (pass and fail stacked);
    None when no figure has a finite value."""
    panels = []
    for key, label in MAIN_FIGURES:
        ok = [_num(r.get(key)) for r in ran if passed(r)]
        bad = [_num(r.get(key)) for r in ran if not passed(r)]
        ok = [v for v in ok if math.isfinite(v)]
        bad = [v for v in bad if math.isfinite(v)]
        if ok or bad:
            panels.append((key, label, ok, bad))
    if not panels:
        return None
    fig, axes = _panel_grid(len(panels))
    for ax, (key, label, ok, bad) in zip(axes.flat, panels):
        data = [ok, bad]
        lo, hi = min(ok + bad), max(ok + bad)
        bins = 15 if hi > lo else 1
        rng = (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)
        ax.hist(data, bins=bins, range=rng, stacked=True, color=['tab:green', 'tab:red'],
                label=[f'pass ({len(ok)})', f'fail ({len(bad)})'], edgecolor='white')
        ax.set_xlabel(label)
        ax.set_ylabel('cases')
        ax.set_title(key, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save_panels(fig, axes, len(panels),
                        f'Distributions over the {len(ran)} cases that ran', path)


def plot_pass_rates(rates: dict[str, list[dict]], path: Path) -> Path | None:
    """One bar chart per swept parameter: the pass rate per value (cases on the bars)."""
    rates = {k: v for k, v in rates.items() if v}
    if not rates:
        return None
    fig, axes = _panel_grid(len(rates))
    for ax, (key, groups) in zip(axes.flat, rates.items()):
        x = list(range(len(groups)))
        y = [0.0 if math.isnan(g['rate']) else 100.0 * g['rate'] for g in groups]
        bars = ax.bar(x, y, color='tab:blue')
        for b, g in zip(bars, groups):
            xy = (b.get_x() + b.get_width() / 2, b.get_height())
            ax.annotate(f'{g["passed"]}/{g["cases"]}', xy, ha='center', va='bottom',
                        fontsize=8)
        ax.set_xticks(x, [g['value'] for g in groups],
                      rotation=30 if len(groups) > 4 else 0, fontsize=8)
        ax.set_ylim(0, 110)
        ax.set_ylabel('pass rate [%]')
        ax.set_title(key, fontsize=10)
        ax.grid(alpha=0.3, axis='y')
    return _save_panels(fig, axes, len(rates),
                        'Pass rate per parameter value (passed/cases on the bars)', path)


def worst_cases(ran: list[dict], n: int = N_WORST, key: str = RANK_BY) -> list[dict]:
    """The ``n`` cases that ran with the largest finite ``key``, largest first."""
    finite = [r for r in ran if math.isfinite(_num(r.get(key)))]
    return sorted(finite, key=lambda r: (-_num(r.get(key)), _num(r.get('case'))))[:n]


def _header_lines(rows: list[dict], ran: list[dict], raised: list[dict],
                  params: list[str]) -> list[str]:
    """The counts, the case wall time and the swept parameters (``rows`` not empty).

    Parameters
    ----------
    rows : list of dict
        Every case of the results table.
    ran, raised : list of dict
        The cases that ran, and those that raised.
    params : list of str
        The swept parameters.

    Returns
    -------
    list of str
        Lines of ``report.md``.
    """
    n_pass = sum(1 for r in rows if passed(r))
    wall = [_num(r.get('wall_s')) for r in rows]
    wall = [w for w in wall if math.isfinite(w)]
    lines = [f'{len(rows)} cases: {n_pass} pass, {len(ran) - n_pass} fail, '
             f'{len(raised)} raised; pass rate {_pct(n_pass / len(rows))} '
             '(a case that raised counts as not passing).']
    if wall:
        lines += [f'Case wall time: {sum(wall):.1f} s in all, {sum(wall) / len(wall):.2f} s '
                  f'mean, {max(wall):.2f} s max (summed over the workers).']
    lines += ['', f'Swept parameters: {", ".join(f"`{p}`" for p in params) or "none"}.', '']
    return lines


def _distribution_lines(rows: list[dict], ran: list[dict], figures: dict[str, str]) -> list[str]:
    """``## Distributions``: min, median, p95 and max of the main figures over the cases
    that ran, and the histogram.

    Parameters
    ----------
    rows, ran : list of dict
        Every case, and the cases that ran.
    figures : dict of str to str
        The PNG file name per section (``distributions`` when the histogram was drawn).

    Returns
    -------
    list of str
        Lines of ``report.md``.
    """
    lines = ['## Distributions', '']
    if not ran:
        return lines + [f'No case ran: all {len(rows)} raised (see below), so there are no '
                        'figures to plot.', '']
    lines += [f'Over the {len(ran)} cases that ran (NaN figures, from runs too short '
              'for the window, left out).', '',
              '| figure | cases | NaN | min | median | p95 | max |',
              '|---|---|---|---|---|---|---|']
    for key, _ in MAIN_FIGURES:
        vals = [_num(r.get(key)) for r in ran]
        fin = [v for v in vals if math.isfinite(v)]
        stats = _stats(fin) if fin else ' | '.join(['n/a'] * 4)
        lines.append(f'| `{key}` | {len(fin)} | {len(vals) - len(fin)} | {stats} |')
    lines.append('')
    if 'distributions' in figures:
        lines += [f'![distributions]({figures["distributions"]})', '']
    else:
        lines += ['Every figure is NaN: no histogram.', '']
    return lines


def _case_table(cases: list[dict], cols: list[str]) -> list[str]:
    """A markdown table of ``cases``, one row each, the columns ``cols`` (dotted names as
    code), and the blank line after it."""
    lines = ['| ' + ' | '.join(f'`{c}`' if '.' in c else c for c in cols) + ' |',
             '|' + '---|' * len(cols)]
    for r in cases:
        lines.append('| ' + ' | '.join(_cell(_fmt(r.get(c, ''))) for c in cols) + ' |')
    lines.append('')
    return lines


def _worst_lines(ran: list[dict], params: list[str]) -> list[str]:
    """``## Worst cases``: the :data:`N_WORST` cases that ran with the largest
    :data:`RANK_BY`, with their parameters.

    Parameters
    ----------
    ran : list of dict
        The cases that ran.
    params : list of str
        The swept parameters (columns of the table).

    Returns
    -------
    list of str
        Lines of ``report.md``.
    """
    lines = ['## Worst cases', '']
    worst = worst_cases(ran)
    n_nan = sum(1 for r in ran if not math.isfinite(_num(r.get(RANK_BY))))
    if not worst:
        return lines + [f'No case that ran has a finite `{RANK_BY}`: no ranking.', '']
    lines += [f'The {len(worst)} worst by `{RANK_BY}` (largest first)'
              + (f'; {n_nan} cases with a NaN figure left out.' if n_nan else '.'), '']
    cols = ['case'] + params + [RANK_BY, 'dp.heading_error_p95_deg', 'pass']
    return lines + _case_table(worst, cols)


def _pass_rate_lines(rows: list[dict], params: list[str],
                     figures: dict[str, str]) -> list[str]:
    """``## Pass rate per parameter``: cases, passed, raised and the rate per value (or
    value range) of each swept parameter, and the bar charts.

    Parameters
    ----------
    rows : list of dict
        Every case.
    params : list of str
        The swept parameters.
    figures : dict of str to str
        The PNG file name per section (``pass_rate`` when the bar charts were drawn).

    Returns
    -------
    list of str
        Lines of ``report.md``.
    """
    lines = ['## Pass rate per parameter', '']
    rates = {p: pass_rates(rows, p) for p in params}
    if not params:
        return lines + ['No swept parameter.', '']
    if 'pass_rate' in figures:
        lines += [f'![pass rate]({figures["pass_rate"]})', '']
    lines += ['| parameter | value | cases | passed | raised | pass rate |',
              '|---|---|---|---|---|---|']
    for p, groups in rates.items():
        for g in groups:
            lines.append(f'| `{p}` | {_cell(g["value"])} | {g["cases"]} | '
                         f'{g["passed"]} | {g["raised"]} | {_pct(g["rate"])} |')
    lines.append('')
    binned = [p for p in params if is_binned([r[p] for r in rows if p in r])]
    if binned:
        lines += [f'{", ".join(f"`{p}`" for p in binned)}: more than {MAX_LEVELS} '
                  f'distinct values (a Monte Carlo draw), shown in {N_BINS} equal-width '
                  'ranges.', '']
    return lines


def _failed_criteria_lines(ran: list[dict]) -> list[str]:
    """``## Failed criteria``: how many of the cases that ran failed each criterion, most
    first; no lines when none failed.

    Parameters
    ----------
    ran : list of dict
        The cases that ran.

    Returns
    -------
    list of str
        Lines of ``report.md``.
    """
    crit: dict[str, int] = {}
    for r in ran:
        for k, v in r.items():
            if k.startswith('criteria.') and k.endswith('.pass') and not _truthy(v):
                c = k[len('criteria.'):-len('.pass')]
                crit[c] = crit.get(c, 0) + 1
    if not crit:
        return []
    lines = ['## Failed criteria', '', '| criterion | cases failing |', '|---|---|']
    for c, k in sorted(crit.items(), key=lambda kv: (-kv[1], kv[0])):
        lines.append(f'| `{c}` | {k} of {len(ran)} |')
    lines.append('')
    return lines


def _raised_lines(raised: list[dict], params: list[str]) -> list[str]:
    """``## Cases that raised``: each with its parameters and error.

    Parameters
    ----------
    raised : list of dict
        The cases that raised.
    params : list of str
        The swept parameters (columns of the table).

    Returns
    -------
    list of str
        Lines of ``report.md``.
    """
    lines = ['## Cases that raised', '']
    if not raised:
        return lines + ['None.', '']
    return lines + _case_table(raised, ['case'] + params + ['error'])


def report_markdown(rows: list[dict], name: str = 'campaign',
                    params: Iterable[str] | None = None,
                    figures: dict[str, str] | None = None) -> str:
    """The text of ``report.md``; ``figures`` maps a section to the PNG file name.

    Its sections, in order: the counts, the distributions, the worst cases, the pass rate
    per parameter, the failed criteria (when any failed), the cases that raised.
    """
    figures = figures or {}
    params = list(params) if params is not None else parameter_keys(rows)
    ran = [r for r in rows if not _raised(r)]
    raised = [r for r in rows if _raised(r)]
    lines = [f'# Campaign report: {name}', '']
    if not rows:
        return '\n'.join(lines + ['No cases in the results table: nothing to report.', ''])
    lines += _header_lines(rows, ran, raised, params)
    lines += _distribution_lines(rows, ran, figures)
    lines += _worst_lines(ran, params)
    lines += _pass_rate_lines(rows, params, figures)
    lines += _failed_criteria_lines(ran)
    lines += _raised_lines(raised, params)
    return '\n'.join(lines)


def write_report(rows: list[dict], out: Path, name: str = 'campaign',
                 params: Iterable[str] | None = None) -> list[Path]:
    """Write ``report.md`` and its PNG plots into ``out``; the paths written.

    Parameters
    ----------
    rows : list of dict
        The results table, one dict per case (as :func:`run_campaign` returns it).
    out : Path
        Output directory (created if needed).
    name : str
        Campaign name for the title.
    params : iterable of str, optional
        The swept parameters (``NODE.PARAM``); by default every dotted key that is not a
        summary figure.

    Returns
    -------
    list of Path
        ``report.md`` first, then the plots written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params = list(params) if params is not None else parameter_keys(rows)
    ran = [r for r in rows if not _raised(r)]
    written: list[Path] = []
    figures: dict[str, str] = {}
    if plot_distributions(ran, out / 'distributions.png') is not None:
        figures['distributions'] = 'distributions.png'
        written.append(out / 'distributions.png')
    rates = {p: pass_rates(rows, p) for p in params}
    if rows and plot_pass_rates(rates, out / 'pass_rate.png') is not None:
        figures['pass_rate'] = 'pass_rate.png'
        written.append(out / 'pass_rate.png')
    md = out / 'report.md'
    md.write_text(report_markdown(rows, name, params, figures), encoding='utf-8')
    return [md] + written


def load_rows(out: Path) -> list[dict]:
    """The rows of a campaign output directory, from ``cases.jsonl``, by case (the
    fingerprint line and a torn last line left out)."""
    rows = []
    for line in (Path(out) / 'cases.jsonl').read_text().splitlines():
        try:
            row = json.loads(line) if line.strip() else None
        except ValueError:
            continue
        if isinstance(row, dict) and 'case' in row:
            rows.append(row)
    return sorted(rows, key=lambda r: int(r['case']))


def main(argv: list[str] | None = None) -> int:
    """Write the report of a campaign output directory again."""
    ap = cli.ArgumentParser(prog='campaign_report', description=__doc__.split('\n\n')[0])
    ap.add_argument('output', help='campaign output directory (with cases.jsonl)')
    ap.add_argument('--name', default=None, help='title (the directory name by default)')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    out = Path(args.output)
    if not (out / 'cases.jsonl').exists():
        print(f'no cases.jsonl in {out}', file=sys.stderr)
        return 2
    paths = write_report(load_rows(out), out, args.name or out.name)
    print(f'[campaign] wrote {", ".join(str(p) for p in paths)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
