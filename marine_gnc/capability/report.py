"""DP capability output a DP engineer hands on: polar plot, tables, Markdown and HTML report.

The presentation follows DNV-ST-0111 [2.4.2]-[2.4.3] and Appendix A: a polar plot of the
limiting wind speed per environment direction (from, clockwise from the bow) with a ring per
Beaufort number, the intact vessel and each failure case overlaid, the notation
DP capability-L1 (A, B, C, D) in the title; the per-direction numbers, the loads and the
thrust data in tables; the inputs and the assumptions. Pure matplotlib (Agg) and text.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from marine_gnc.capability.level1 import INTACT, Level1Result


def notation(result: Level1Result) -> str:
    """``DP capability-L<level> (A, B, C, D)``, NA where a number is missing."""
    num = result.summary()['dp_capability_numbers']
    return f'DP capability-L{result.level} (' + ', '.join(
        str(num.get(k)) if num.get(k) is not None else 'NA' for k in 'ABCD') + ')'


def _closed(d, v):
    """Radians and values, closed over 360 deg when the directions go round (a gap at the
    end no larger than 1.5 steps); a partial rose stays open."""
    d, v = np.asarray(d, float), np.asarray(v, float)
    step = np.min(np.diff(d)) if d.size > 1 else 360.0
    if d.size > 2 and d[0] + 360.0 - d[-1] <= 1.5 * step:
        d, v = np.append(d, d[0]), np.append(v, v[0])
    return np.radians(d), v


def plot(result: Level1Result, path: Path, title: str = '', cases: Sequence[str] | None = None,
         extra: Sequence[tuple] = (), subtitle: str | None = None) -> None:
    """Polar capability plot: limiting wind speed per direction, Beaufort rings.

    Parameters
    ----------
    result : Level1Result
    path : Path
        PNG written.
    title : str
        First title line (default: the vessel and the level).
    cases : sequence of str, optional
        Cases to draw (default: intact and the redundancy groups, or every case when there
        are no groups).
    extra : sequence of (directions_deg, wind_speed, label, style dict)
        Further curves (e.g. Level 3 points over Level 2).
    subtitle : str, optional
        Second title line (default: the notation).
    """
    import matplotlib  # lazy: matplotlib only for the plot
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # lazy: matplotlib only for the plot

    fig = plt.figure(figsize=(8.0, 9.4))
    ax = _polar_axes(fig, result.table)
    if cases is None:
        cases = _default_cases(result)
    _draw_cases(ax, result, cases)
    for dd, vv, lab, st in extra:
        ax.plot(np.radians(np.asarray(dd, float)), np.asarray(vv, float), label=lab,
                **({'marker': 's', 'ls': 'none', 'ms': 7, 'zorder': 8} | dict(st)))
    _label_rings(ax, result.table, _curve_points(result, cases, extra))
    _finish(fig, ax, result, title, subtitle)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _polar_axes(fig, table):
    """The polar axes of :func:`plot`: north up, clockwise, a ring per Beaufort number.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    table : marine_gnc.capability.level1.BeaufortTable

    Returns
    -------
    matplotlib.projections.polar.PolarAxes
    """
    ax = fig.add_subplot(111, projection='polar')
    ax.set_theta_zero_location('N')
    ax.set_theta_direction(-1)
    rings = [float(w) for n, w in zip(table.number, table.wind_speed) if n >= 1]
    ax.set_rgrids(rings, labels=[''] * len(rings))
    ax.grid(True, color='0.8', lw=0.6, ls=':')
    return ax


def _default_cases(result: Level1Result) -> list[str]:
    """The cases :func:`plot` draws by default.

    Parameters
    ----------
    result : Level1Result

    Returns
    -------
    list of str
        Intact and the redundancy groups, or every failure case when there are no groups.
    """
    groups = [c for c in result.failure_cases if result.kinds[c] == 'group']
    return [c for c in result.cases if c == INTACT] + (groups or result.failure_cases)


def _draw_cases(ax, result: Level1Result, cases: Sequence[str]) -> None:
    """One closed curve per case (intact black and bold), labelled with its DP numbers and
    worst direction; the intact directions that hold the table top marked.

    Parameters
    ----------
    ax : matplotlib.projections.polar.PolarAxes
    result : Level1Result
    cases : sequence of str
    """
    colors = iter(['tab:red', 'tab:blue', 'tab:orange', 'tab:green', 'tab:purple',
                   'tab:brown', 'tab:pink', 'tab:olive', 'tab:cyan'])
    worst = result.worst_single_failure()
    d = result.directions_deg
    for c in cases:
        v = result.wind_speed[c]
        n = result.dp_number(c)
        st = {'color': 'k', 'lw': 2.4, 'zorder': 6} if c == INTACT else \
            {'color': next(colors), 'lw': 1.5, 'zorder': 5,
             'ls': '--' if result.kinds[c] == 'group' else '-'}
        lab = (f'{c}' + ('' if c == INTACT else f' ({result.kinds[c]} lost: '
                         + '+'.join(result.failed[c]) + ')')
               + f': DP number {int(n.min())}..{int(n.max())}, worst '
               f'{float(v.min()):.1f} m/s at {float(d[int(np.argmin(v))]):.0f} deg'
               + ('  [worst single failure]' if c == worst else ''))
        ax.plot(*_closed(d, v), marker='o', ms=2.5, label=lab, **st)
        cap = result.capped[c]
        if c == INTACT and np.any(cap):
            ax.plot(np.radians(d[cap]), v[cap], 'o', mfc='none', mec='k', ms=6, zorder=7,
                    label='intact: holds Beaufort 11, the table top (not searched above)')


def _curve_points(result: Level1Result, cases: Sequence[str],
                  extra: Sequence[tuple]) -> np.ndarray:
    """Points (x to starboard, y ahead, in m/s) along the drawn curves and of the extra
    curves, for placing the ring labels where no curve runs.

    Parameters
    ----------
    result : Level1Result
    cases : sequence of str
    extra : sequence of (directions_deg, wind_speed, label, style dict)

    Returns
    -------
    (N, 2) numpy.ndarray
        Eight points per segment of each case's closed curve, then the extra points.
    """
    d = result.directions_deg
    pts = []
    for c in cases:
        dd, vv = _closed(d, result.wind_speed[c])
        for a0, a1, r0, r1 in zip(dd[:-1], dd[1:], vv[:-1], vv[1:]):
            for f in np.linspace(0.0, 1.0, 8):
                a, r = a0 + f * (a1 - a0), r0 + f * (r1 - r0)
                pts.append((r * math.sin(a), r * math.cos(a)))
    for dd, vv, _, _ in extra:
        pts += [(r * math.sin(math.radians(a)), r * math.cos(math.radians(a)))
                for a, r in zip(dd, vv)]
    return np.array(pts) if pts else np.zeros((0, 2))


def _label_rings(ax, table, pts: np.ndarray) -> None:
    """The radial scale: Beaufort number and wind speed on each ring from Beaufort 2, in the
    lower half at the angle farthest from the curves (the outer rings off the angle labels).

    Parameters
    ----------
    ax : matplotlib.projections.polar.PolarAxes
    table : marine_gnc.capability.level1.BeaufortTable
    pts : (N, 2) numpy.ndarray
        :func:`_curve_points`.
    """
    top = table.max_wind_speed
    cand = np.radians(np.arange(95.0, 265.0, 5.0))      # the lower half, away from the title
    for n, w in zip(table.number, table.wind_speed):
        if n < 2:
            continue
        w = float(w)
        xy = np.stack([w * np.sin(cand), w * np.cos(cand)], axis=1)
        if len(pts):
            dist = np.min(np.hypot(xy[:, None, 0] - pts[None, :, 0],
                                   xy[:, None, 1] - pts[None, :, 1]), axis=1)
            score = dist - 0.02 * np.abs(cand - math.radians(180.0))
            if w > 0.8 * top:                 # outer rings: keep off the angle labels
                off = np.abs(((np.degrees(cand) + 15.0) % 30.0) - 15.0)
                score = score - 100.0 * (off < 10.0)
            a = cand[int(np.argmax(score))]
        else:
            a = math.radians(157.5)
        ax.text(a, w, f'BF{n} {w:g} m/s', fontsize=6.5, color='0.25', ha='center',
                va='center', zorder=9,
                bbox={'boxstyle': 'round,pad=0.12', 'fc': 'white', 'ec': 'none',
                      'alpha': 0.85})


def _finish(fig, ax, result: Level1Result, title: str, subtitle: str | None) -> None:
    """Radial limit, angle labels, the two title lines, the legend below and the margins.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    ax : matplotlib.projections.polar.PolarAxes
    result : Level1Result
    title, subtitle
        As :func:`plot`.
    """
    ax.set_ylim(0, result.table.max_wind_speed * 1.04)
    ax.set_xticks(np.radians(np.arange(0, 360, 30)))
    ax.set_xticklabels(['0° bow'] + [f'{a}°' for a in range(30, 180, 30)] + ['180° stern']
                       + [f'{a}°' for a in range(210, 360, 30)])
    s = result.settings
    ax.set_title((title or f'DNV-ST-0111 DP capability Level {result.level}: '
                  f'{s.get("vessel", "")}')
                 + f'\n{notation(result) if subtitle is None else subtitle}', fontsize=11,
                 pad=26)
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.07), fontsize=7.5, frameon=False,
              title='limiting mean wind speed (10 m, 1 h); wind, waves and current from the '
                    'direction, clockwise from the bow', title_fontsize=7.5)
    fig.subplots_adjust(left=0.07, right=0.93, top=0.89, bottom=0.24)


# --------------------------------------------------------------------------- report
def _md_table(head: Sequence[str], rows: Sequence[Sequence]) -> str:
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    out += ['| ' + ' | '.join(str(x) for x in r) + ' |' for r in rows]
    return '\n'.join(out)


def report_sections(result: Level1Result, load_rows: list[dict] | None = None,
                    command: str = '', assumptions: Sequence[str] = ()) -> list:
    """The report as a list of ('h', text) / ('p', text) / ('table', head, rows) items."""
    s = result.settings
    summ = result.summary()
    num = summ['dp_capability_numbers']
    out: list = [('h1', f'DP capability Level {result.level}: {s.get("vessel", "")}'),
                 ('p', f'**{notation(result)}** (DNV-ST-0111, Edition December 2021): A, B the '
                       'intact numbers within +-30 deg of the bow and over 360 deg, C, D the '
                       'same for the worst-case single failure (the per-direction worst of the '
                       'redundancy groups). ' + (f'Reproduce with `{command}`.' if command
                                                 else ''))]
    out.append(('h2', 'Inputs'))
    out.append(('p', f'Vessel file `{s.get("vessel_file", "")}`: {s.get("vessel_source", "")}.'
                     f' Loads: {s.get("loads", "")}; dynamic factor {s["dynamic_factor"]:g} '
                     '([3.2.2]); weather: ' + result.table.source + '.'))
    m = s.get('main', {})
    if m:
        out.append(('table', ['quantity', 'value'], [[k, v] for k, v in m.items()]))
    thr = s.get('thrusters', {})
    if thr:
        out.append(('h2', 'Thrusters ([3.9], Table A-3)'))
        out.append(('table', ['name', 'type', 'x m', 'y m', 'z m', 'P_B kW', 'D m', 'ducted',
                              'group', 'T_nom kN', 'T_nom rev kN', 'T_eff calm kN'],
                    [[n, t['type'], t['x'], t['y'], t['z'], t['power_kw'], t['diameter'],
                      t['ducted'], t['group'], round(t['nominal_thrust'] / 1e3, 1),
                      round(t['nominal_thrust_reversed'] / 1e3, 1),
                      round(t['effective_thrust_calm'] / 1e3, 1)] for n, t in thr.items()]))
        out.append(('table', ['redundancy group', 'thrusters', 'power kW (90 % usable)'],
                    [[g, ', '.join(x['thrusters']), x['power_kw']]
                     for g, x in s.get('groups', {}).items()]))
    out.append(('h2', 'Results per case'))
    out.append(('table', ['case', 'lost', 'min DP number', 'worst direction deg',
                          'min wind m/s', 'number within +-30 deg'],
                [[c, '+'.join(result.failed[c]) or '-', cs['dp_number_all'],
                  cs['worst_direction_deg'], round(cs['min_wind_speed'], 2),
                  cs['dp_number_bow']] for c, cs in summ['cases'].items()]))
    out.append(('p', f'Worst single failure: {summ["worst_single_failure"]}. Numbers: '
                     + ', '.join(f'{k} = {v}' for k, v in num.items()) + '.'))
    out.append(('h2', 'DP capability number per direction'))
    cases = result.cases
    out.append(('table', ['direction deg'] + cases,
                [[f'{d:g}'] + [int(result.dp_number(c)[k]) for c in cases]
                 for k, d in enumerate(result.directions_deg)]))
    out.append(('h2', 'Limiting wind speed per direction (m/s, interpolated between rows)'))
    out.append(('table', ['direction deg'] + cases,
                [[f'{d:g}'] + [f'{result.wind_speed[c][k]:.2f}' for c in cases]
                 for k, d in enumerate(result.directions_deg)]))
    if load_rows:
        out.append(('h2', 'Loads of the intact vessel at the first row it does not hold '
                          '(kN, kN m; FRD: x forward, y starboard)'))
        keys = ['direction_deg', 'beaufort', 'held'] + [
            f'{p}_{a}' for p in ('wind', 'current', 'waves', 'required') for a in 'XYN']
        out.append(('table', keys, [[r[k] for k in keys] for r in load_rows]))
        ukeys = ['direction_deg', 'utilisation_beaufort'] + [
            k for k in load_rows[0] if k.startswith('util_')]
        out.append(('h2', 'Thrust utilisation of the intact vessel at the last row it holds '
                          '(|f| / effective thrust, [2.4.6])'))
        out.append(('table', ukeys, [[r[k] for k in ukeys] for r in load_rows]))
    if assumptions:
        out.append(('h2', 'Assumptions and what is not confirmed'))
        out += [('li', a) for a in assumptions]
    return out


def write_markdown(sections: list, path: Path, image: str = '') -> None:
    lines = []
    for item in sections:
        kind = item[0]
        if kind == 'h1':
            lines += [f'# {item[1]}', '']
            if image:
                lines += [f'![capability plot]({image})', '']
        elif kind == 'h2':
            lines += [f'## {item[1]}', '']
        elif kind == 'p':
            lines += [item[1], '']
        elif kind == 'li':
            lines += [f'- {item[1]}']
        else:
            lines += [_md_table(item[1], item[2]), '']
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')


def write_html(sections: list, path: Path, image: str = '') -> None:
    e = html.escape
    body = []
    in_list = False
    for item in sections:
        kind = item[0]
        if kind != 'li' and in_list:
            body.append('</ul>')
            in_list = False
        if kind == 'h1':
            body.append(f'<h1>{e(item[1])}</h1>')
            if image:
                body.append(f'<img src="{e(image)}" alt="capability plot" style="max-width:'
                            '640px">')
        elif kind == 'h2':
            body.append(f'<h2>{e(item[1])}</h2>')
        elif kind == 'p':
            body.append(f'<p>{e(item[1]).replace("**", "")}</p>')
        elif kind == 'li':
            if not in_list:
                body.append('<ul>')
                in_list = True
            body.append(f'<li>{e(item[1])}</li>')
        else:
            head = ''.join(f'<th>{e(str(h))}</th>' for h in item[1])
            rows = ''.join('<tr>' + ''.join(f'<td>{e(str(x))}</td>' for x in r) + '</tr>'
                           for r in item[2])
            body.append(f'<table><tr>{head}</tr>{rows}</table>')
    if in_list:
        body.append('</ul>')
    style = ('body{font-family:sans-serif;max-width:1100px;margin:2em auto}'
             'table{border-collapse:collapse;font-size:12px;margin:0.5em 0}'
             'td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}')
    Path(path).write_text('<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
                          f'<title>DP capability</title><style>{style}</style></head><body>\n'
                          + '\n'.join(body) + '\n</body></html>\n', encoding='utf-8')
