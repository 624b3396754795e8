"""``friction_fusion batch DRIVE... -o OUT [--outputs SPEC] [--params P] [--seed S] [--particles N]
[--workers N | --scheduler ADDRESS] [--sweep KEY=V1,V2,...]... [--resume]``

Runs ``friction_fusion offline`` over every drive (x every sweep point) as one Dask task each:
on a LocalCluster of N worker processes on this machine (N = cores by default), or on the
cluster of an existing scheduler (``--scheduler tcp://HOST:8786``; the drives and OUT must be at
the same paths on every worker). Each task gives the same outputs and figures as ``offline``
with the same drive, parameters and seed. ``--outputs`` (default ``tables``) says what a task
writes: the Parquet datasets OUT/tables/road/ and OUT/tables/events/ (partitioned by drive and
sweep point, docs/tables.md) and/or an output bag in OUT/NAME/ (NAME the drive directory's name;
sweep points in OUT/NAME/KEY=V/). Also OUT/params/ (the parameter file of each point),
OUT/summary.csv and OUT/summary.parquet (one row per task: status, error, wall time, counts and,
with ground truth, evaluate's figures).
One JSON line on stdout; each failed task one line on stderr; exit 1 if any task failed.

Sweep keys: ``particles``, ``seed``, or ``NODE.PARAMETER`` with NODE estimator_node,
classifier_node or fusion_node (e.g. ``classifier_node.clutter_probability``,
``estimator_node.vehicle.mass``); values are YAML, a list in brackets (``[1.1,0.7,0.3,0.1]``).
Several --sweep options make the grid of every combination.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from friction_io.cli import UserError, print_json_line, run_cli

from .plan import make_plan
from ..offline.tables import prune_empty
from .summary import write_summary, write_summary_parquet
from .sweep import grid, parse_sweep
from .task import one_line, read_marker, run_task, task_row


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='friction_fusion batch', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('drives', nargs='+', metavar='DRIVE', help='input rosbag2 directories')
    parser.add_argument('-o', '--output', required=True, help='output directory')
    parser.add_argument('--params', help='parameter file (as for offline) under every sweep point')
    parser.add_argument('--seed', type=int, default=None, help='classifier seed (default: as offline)')
    parser.add_argument('--particles', type=int, default=None, help='classifier particles (default: as offline)')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=None,
                       help='worker processes of the local cluster (default: the number of cores)')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='an existing Dask scheduler, e.g. tcp://host:8786, instead of a local cluster')
    parser.add_argument('--sweep', action='append', default=[], metavar='KEY=V1,V2,...',
                        help='a parameter and its values (repeatable: the grid of all combinations)')
    parser.add_argument('--outputs', action='append', metavar='SPEC',
                        help='what each task writes: tables, bag, bag:TOPIC,... (comma-separated, '
                             'repeatable; default tables); see docs/tables.md')
    parser.add_argument('--resume', action='store_true',
                        help='skip tasks whose output is complete; rerun failed and interrupted ones')
    args = parser.parse_args(argv)
    if args.particles is not None and args.particles < 1:
        raise UserError('--particles must be at least 1')
    if args.seed is not None and args.seed < 0:
        raise UserError('--seed must be >= 0')
    if args.workers is not None and args.workers < 1:
        raise UserError('--workers must be at least 1')
    from ..offline.outputs import parse_outputs
    try:
        args.outputs = parse_outputs(args.outputs or ['tables']).text
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return args


def plan_run(args):
    """(tasks, parameter documents, OUT) from the command line; UserError before anything runs."""
    from ..offline.pipeline import read_yaml
    base_document = read_yaml(args.params) if args.params else {}
    try:
        sweeps = [parse_sweep(text) for text in args.sweep]
        points = grid(sweeps)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    for option, value in (('seed', args.seed), ('particles', args.particles)):
        if value is not None and any(s.key == option for s in sweeps):
            raise UserError(f'--{option} and --sweep {option}=... both given')
    out = Path(args.output)
    tasks, documents = make_plan(args.drives, out, base_document, points, args.seed, args.particles,
                                 args.outputs)
    return tasks, documents, out


def split_resumed(tasks, resume: bool):
    """(tasks to run, rows of complete outputs): UserError for outputs in the way."""
    to_run, done = [], {}
    for task in tasks:
        output = Path(task.output)
        if not output.exists():
            to_run.append(task)
            continue
        if not resume:
            raise UserError(f'output {output} exists; pass --resume to continue that run, or choose another -o')
        marker = read_marker(output)
        if marker is None:
            to_run.append(task)        # interrupted: the task clears it
        elif marker['config'] != task.config:
            raise UserError(f'output {output} was made with other parameters or another drive; '
                            f'choose another -o')
        else:
            done[task] = marker['row']
    return to_run, done


def failed_row(task, exc: BaseException) -> dict:
    row = task_row(task)
    row['error'] = one_line(exc)
    return row


def main(argv=None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    tasks, documents, out = plan_run(args)
    to_run, rows = split_resumed(tasks, args.resume)
    import yaml
    for path, document in documents.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(document, sort_keys=False))
    resumed = len(rows)
    if to_run:
        from tqdm import tqdm

        from .cluster import dask_client, run_tasks
        bar = tqdm(total=len(tasks), initial=resumed, desc='batch', unit='drive', file=sys.stderr,
                   dynamic_ncols=True, disable=not sys.stderr.isatty())

        def on_row(task, row):
            rows[task] = row
            bar.update(1)
            if row['status'] != 'ok':
                bar.write(f'batch: failed: {task.drive}{" " + task.label if task.label else ""}: {row["error"]}',
                          file=sys.stderr)
        try:
            with dask_client(args.workers, args.scheduler) as client:
                run_tasks(client, to_run, run_task, failed_row, on_row)
        finally:
            bar.close()
    prune_empty(out / 'tables')          # the sweep levels of drives whose every task failed
    ordered = [rows[task] for task in tasks]
    write_summary(out / 'summary.csv', ordered)
    write_summary_parquet(out / 'summary.parquet', ordered)
    failed = sum(row['status'] != 'ok' for row in ordered)
    print_json_line({'tasks': len(tasks), 'ok': len(tasks) - failed, 'failed': failed, 'resumed': resumed,
                     'ran': len(to_run), 'summary': str(out / 'summary.csv'), 'outputs': args.outputs,
                     'wall_s': round(time.perf_counter() - started, 3)})
    return 1 if failed else 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion batch'))
