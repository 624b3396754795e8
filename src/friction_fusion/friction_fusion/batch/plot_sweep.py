"""``friction_fusion plot-sweep OUT/summary.csv -o DIR``: one PNG per metric of a ``batch --sweep``
run against the swept parameter: the median over drives, the band between their quartiles, their
range, and each drive as a thin line.

Metrics (default): ``wall_s``, ``clutter_alarm_steps`` and the ``eval.*`` figures of the run:
misclassified (filtered, smoothed), friction coverage, RMSE, lower quantile above truth, final μ
error per type, valid μ and their errors; not the drive's own descriptors (measurement counts,
true μ) nor what another figure already says (classified, missing, final μ estimate and std).
``--metric COLUMN`` (repeatable) plots any numeric column instead. Only ``ok`` rows count. With one
numeric sweep key the x axis is its value (logarithmic when the values span more than 20x);
otherwise each sweep point is one place on it, in the order of the summary.
"""
from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from friction_io.cli import UserError, run_cli

from .summary import read_summary

RUN_METRICS = ('wall_s', 'clutter_alarm_steps')
# columns that describe the drive, not the run: the same at every sweep point
DRIVE_DESCRIPTORS = re.compile(r'(^eval\.(road|clutter)_measurements$|\.steps$|\.truth$|^eval\.vehicle_dynamics\.samples$)')
# figures another one already conveys
REDUNDANT = re.compile(r'(\.classified$|\.missing$|\.estimate$|\.std$|\.valid_lateral$)')


def is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def metric_columns(rows: list[dict]) -> list[str]:
    names = []
    for row in rows:
        names += [k for k in row if k not in names]
    return [k for k in names if (k in RUN_METRICS or (k.startswith('eval.') and not DRIVE_DESCRIPTORS.search(k)
                                                       and not REDUNDANT.search(k)))
            and any(is_number(row.get(k)) for row in rows)]


def sweep_axis(rows: list[dict]) -> tuple[str, list, dict, bool]:
    """(axis label, x positions in order, x of each point label, numeric?)."""
    keys = [k for k in rows[0] if k.startswith('sweep.')] if rows else []
    if not keys:
        raise UserError('the summary has no swept parameter (run batch with --sweep KEY=V1,V2,...)')
    labels = []
    for row in rows:
        if row['point'] not in labels:
            labels.append(row['point'])
    if len(keys) == 1:
        values = {row['point']: row[keys[0]] for row in rows}
        if all(is_number(v) for v in values.values()):
            order = sorted(labels, key=lambda p: values[p])
            return keys[0][len('sweep.'):], [values[p] for p in order], values, True
    positions = {label: i for i, label in enumerate(labels)}
    return ', '.join(k[len('sweep.'):] for k in keys), labels, positions, False


def plot_metric(rows, metric, axis, xs, x_of, numeric, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    points = list(x_of) if not numeric else sorted(x_of, key=lambda p: x_of[p])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    by_drive: dict[str, list] = {}
    for row in rows:
        if is_number(row.get(metric)):
            by_drive.setdefault(row['drive'], []).append((x_of[row['point']], row[metric]))
    for i, series in enumerate(by_drive.values()):
        series.sort()
        ax.plot([x for x, _ in series], [y for _, y in series], color='0.75', lw=0.8, zorder=1,
                label='each drive' if i == 0 else None)
    stats = []
    for point in points:
        values = np.array([row[metric] for row in rows if row['point'] == point and is_number(row.get(metric))])
        if values.size:
            stats.append((x_of[point], *np.percentile(values, [0, 25, 50, 75, 100]), values.size))
    if stats:
        x, low, q1, median, q3, high, n = (np.array(c) for c in zip(*stats))
        ax.fill_between(x, q1, q3, color='tab:blue', alpha=0.25, label='quartiles over drives', zorder=2)
        ax.vlines(x, low, high, color='tab:blue', lw=1.0, label='range', zorder=2)
        ax.plot(x, median, 'o-', color='tab:blue', label='median', zorder=3)
    if numeric:
        positive = [v for v in xs if v > 0]
        if len(positive) == len(xs) and max(xs) > 20 * min(xs):
            ax.set_xscale('log')
    else:
        ax.set_xticks(range(len(xs)), xs, rotation=20, ha='right', fontsize=8)
    drives = len(by_drive)
    ax.set_xlabel(axis)
    ax.set_ylabel(metric)
    ax.set_title(f'{metric} ({drives} drive{"s" if drives != 1 else ""})', fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def file_name(metric: str) -> str:
    return re.sub(r'[^A-Za-z0-9._=-]+', '_', metric) + '.png'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion plot-sweep', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('summary', help='summary.csv of a batch run with --sweep')
    parser.add_argument('-o', '--output', required=True, help='directory for the PNG files')
    parser.add_argument('--metric', action='append', default=None, metavar='COLUMN',
                        help='a numeric column of the summary to plot (repeatable; default: the run\'s figures)')
    args = parser.parse_args(argv)
    try:
        rows = read_summary(args.summary)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    ok = [row for row in rows if row.get('status') == 'ok']
    if not ok:
        raise UserError(f'{args.summary} has no ok rows to plot')
    axis, xs, x_of, numeric = sweep_axis(ok)
    metrics = metric_columns(ok)
    if args.metric:
        unknown = [m for m in args.metric if not any(is_number(row.get(m)) for row in ok)]
        if unknown:
            raise UserError(f'no numeric column {unknown[0]!r} in {args.summary}')
        metrics = args.metric
    directory = Path(args.output)
    directory.mkdir(parents=True, exist_ok=True)
    for metric in metrics:
        path = directory / file_name(metric)
        plot_metric(ok, metric, axis, xs, x_of, numeric, path)
        print(path)
    return 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion plot-sweep'))
