"""``OUT/summary.csv``: one row per drive x sweep point, written by ``batch``, read by ``plot-sweep``;
``OUT/summary.parquet`` beside it holds the same table, typed.

Columns: ``drive``, ``name``, ``point`` (the sweep label, ``KEY=V,...``), ``sweep.KEY`` (the swept
values), ``seed``, ``particles``, ``params`` (the parameter file the task ran with), ``status``
(``ok`` or ``failed``), ``error`` (one line), ``wall_s`` (the task on its worker), ``finished_unix``
(when it finished, Unix time in s: the order a worker ran its rows in), ``worker``
(host:pid), ``worker_rss_mb`` / ``worker_peak_rss_mb`` (that worker process after the task),
``output``, then ``count.*`` (inputs read and rejected), ``clutter_alarm_steps``, ``fusion.*``
(the fusion's counters) and, for drives with ground truth, ``eval.*``: the figures of
``friction_fusion evaluate --json`` flattened with dots (``eval.friction.rmse``,
``eval.classification_smoothed.misclassified``, ``eval.friction.final_type_mu.snow.error``, ...).
"""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path

LEADING = ('drive', 'name', 'point')
FIXED = ('seed', 'particles', 'params', 'status', 'error', 'wall_s', 'finished_unix', 'worker',
         'worker_rss_mb', 'worker_peak_rss_mb', 'output')


def columns(rows: list[dict]) -> list[str]:
    present = {key for row in rows for key in row}
    sweep = []
    for row in rows:
        sweep += [k for k in row if k.startswith('sweep.') and k not in sweep]
    rest = sorted(present - set(LEADING) - set(FIXED) - set(sweep))
    return [*LEADING, *sweep, *FIXED, *rest]


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return str(value)


def write_summary(path: Path, rows: list[dict]) -> None:
    """Write the table atomically (a temporary file renamed over ``path``)."""
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.tmp')
    names = columns(rows)
    with open(tmp, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in rows:
            writer.writerow([_cell(row.get(name)) for name in names])
    os.replace(tmp, path)


def write_summary_parquet(path: Path, rows: list[dict]) -> None:
    """The same rows and columns as Parquet (numbers typed, empty cells null), atomically."""
    from ..offline.tables import summary_table, write_parquet
    write_parquet(summary_table(rows, columns(rows)), Path(path))


def _value(text: str):
    if text == '':
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {'true': True, 'false': False}.get(text, text)


def read_summary(path: Path) -> list[dict]:
    """The rows of a summary.csv, numbers as numbers, empty cells as None; ValueError if unreadable."""
    try:
        with open(path, newline='') as handle:
            reader = csv.DictReader(handle)
            rows = [{k: _value(v) for k, v in row.items()} for row in reader]
            fields = reader.fieldnames or []
    except FileNotFoundError:
        raise ValueError(f'summary not found: {path}') from None
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise ValueError(f'cannot read summary {path}: {exc}') from None
    if not {'status', 'point'} <= set(fields):
        raise ValueError(f'{path} is not a batch summary.csv (no status/point columns)')
    return rows
