"""One task of a batch run, executed on a Dask worker: a drive through ``offline`` into its outputs
(tables, bag), ``evaluate``'s figures where the drive has ground truth, a completion marker, a
small row returned.

The worker writes the output itself; only the row (a few dozen numbers) travels back. A user
error (a bag that cannot be read, bad parameters) is a ``failed`` row at once, its partial bag and
tables removed: running it again would fail the same way. Any other exception is raised after the
partial output is removed, so
Dask's ``retries`` try the task again; a worker that dies mid-task makes the scheduler run the
task on another worker, which first removes the remains (an output without its marker).
"""
from __future__ import annotations

import gc
import json
import os
import shutil
import socket
import time
from pathlib import Path

from friction_io.cli import UserError

from .plan import Task

MARKER = 'batch.json'


def one_line(exc: BaseException) -> str:
    """An exception as the one line a summary row holds."""
    text = str(exc).strip().splitlines()
    message = text[0] if text else ''
    return message if isinstance(exc, UserError) else f'{type(exc).__name__}: {message}'.rstrip(': ')


def task_row(task: Task) -> dict:
    """The columns every row has, whatever its outcome."""
    row = {'drive': task.drive, 'name': task.name, 'point': task.label, 'params': task.params_file,
           'seed': task.seed, 'particles': task.particles, 'status': 'failed', 'error': '',
           'output': task.output}
    row.update({f'sweep.{s.key}': s.value for s in task.point})
    return row


def memory_mb() -> tuple[float | None, float]:
    """(resident set size now, peak resident set size) of this process, MB."""
    import resource
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e6   # Linux: kB
    try:
        pages = int(Path('/proc/self/statm').read_text().split()[1])
        return pages * os.sysconf('SC_PAGE_SIZE') / 1e6, peak
    except (OSError, ValueError, IndexError):
        return None, peak


def summary_columns(summary: dict, figures: dict | None) -> dict:
    """Counts and figures of one drive, flattened: ``count.*``, ``fusion.*``, ``eval.*``."""
    columns = {f'count.{k}': v for k, v in summary['counts'].items()}
    columns['particles'] = summary['particles']
    columns['seed'] = summary['seed']
    columns['clutter_alarm_steps'] = summary['clutter_alarm_steps']
    columns.update({f'fusion.{k}': v for k, v in summary['fusion'].items() if not isinstance(v, (dict, list))})
    columns.update({f'tables.{k}_rows': v for k, v in summary.get('tables', {}).get('rows', {}).items()})
    if figures is not None:
        columns.update(flatten(figures, 'eval.'))
    return columns


def flatten(tree: dict, prefix: str) -> dict:
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f'{prefix}{key}.'))
        elif not isinstance(value, (list, tuple)):
            flat[f'{prefix}{key}'] = value
    return flat


def write_marker(output: Path, task: Task, row: dict) -> None:
    """The completion marker, atomically: a temporary file renamed over the final name."""
    tmp = output / f'.{MARKER}.tmp'
    tmp.write_text(json.dumps({'config': task.config, 'row': row}, sort_keys=True, default=float))
    os.replace(tmp, output / MARKER)


def read_marker(output: Path) -> dict | None:
    """The marker of a complete output ({'config', 'row'}), None if there is none."""
    try:
        marker = json.loads((Path(output) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) and 'row' in marker else None


def run_task(task: Task) -> dict:
    """Run one drive at one sweep point into ``task.output``; returns its summary row."""
    from ..offline.pipeline import run_offline
    from ..offline.outputs import parse_outputs
    from ..offline.tables import remove_partition

    started = time.perf_counter()
    output = Path(task.output)
    row = task_row(task)
    outputs = parse_outputs(task.outputs)

    def remove_remains():
        shutil.rmtree(output, ignore_errors=True)
        if outputs.tables:
            remove_partition(task.tables, task.partition)
    try:
        remove_remains()         # of an attempt on a worker that died
        output.parent.mkdir(parents=True, exist_ok=True)
        # the figures evaluate reads from an output bag, from the run itself (with or without a bag)
        summary = run_offline(task.drive, output, task.params_file, task.seed, task.particles,
                              show_progress=False, outputs=outputs, tables_at=(task.tables, task.partition),
                              evaluation=True)
        output.mkdir(exist_ok=True)       # holds the marker when no bag was written
        row.update(summary_columns(summary, summary.get('evaluation')))
        row['status'] = 'ok'
    except UserError as exc:
        remove_remains()
        row['error'] = one_line(exc)
    except BaseException:
        remove_remains()
        raise
    row['wall_s'] = round(time.perf_counter() - started, 3)
    row['finished_unix'] = round(time.time(), 3)      # orders a worker's rows (the summary is in plan order)
    gc.collect()
    rss, peak = memory_mb()
    row.update({'worker': f'{socket.gethostname()}:{os.getpid()}',
                'worker_rss_mb': None if rss is None else round(rss, 1), 'worker_peak_rss_mb': round(peak, 1)})
    if row['status'] == 'ok':
        write_marker(output, task, row)
    return row
