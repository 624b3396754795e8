"""Benchmark of what ``offline`` writes: the bag against the tables only, and ``batch`` over a fleet.

    tools/bench/offline_outputs.py [--drive bags/paper] [--particles 100] [--runs 3]
        [--reference-root WORKTREE] [--fleet 10 [--fleet-drive BAG]] [--workers 2]

1. ``offline`` of this tree on DRIVE with ``--outputs bag`` and with ``--outputs tables``, the two
   alternating (bag, tables, bag, tables, ...), each the whole command (``./run``, start-up
   included). With ``--reference-root`` (a built worktree of another revision, e.g. the one
   before the tables) its ``offline`` (bag output, its default) runs third in every round. Prints
   every run, the median wall and CPU time (user + system of the command's processes) of each,
   the ratios tables / bag and reference / tables (median of the rounds' ratios) and the
   real-time factor of each (drive duration / time).
2. With ``--fleet D``: D copies of DRIVE (or of ``--fleet-drive``); a sequential loop of
   ``offline`` over them (the reference tree's, else this tree's with ``--outputs bag``), one
   process per drive, then this tree's ``batch --workers W`` with its default outputs (tables);
   drives per minute of each and their ratio, and the CPU time of each.

Wall times depend on the machine's load (the load average is printed with the figures); CPU
times much less so.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(command: list) -> tuple[float, float]:
    """(wall s, CPU s) of one command: its processes' user + system time, which on a shared machine
    says what the command costs when the wall time says mostly how busy the others were."""
    cpu, started = _children_cpu(), time.perf_counter()
    proc = subprocess.run([str(c) for c in command], capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - started, _children_cpu() - cpu
    if proc.returncode:
        raise SystemExit(f'{" ".join(map(str, command))} failed: {proc.stderr.strip()[-800:]}')
    return wall, cpu


def offline(root: Path, drive: Path, out: Path, particles: int, outputs: str | None) -> list:
    command = [root / 'run', 'friction_fusion', 'offline', drive, '-o', out, '--particles', particles]
    return command + (['--outputs', outputs] if outputs else [])


def drive_seconds(drive: Path) -> float:
    """The drive's duration: first to last /road/surface stamp."""
    from friction_io.bag import read_bag
    stamps = [m.stamp_ns for m in read_bag(drive, ['/road/surface'])]
    return (max(stamps) - min(stamps)) * 1e-9


def emit(record: dict) -> None:
    print(json.dumps(record), flush=True)


def bench_offline(args, work: Path, duration: float) -> None:
    kinds = {'bag': (ROOT, 'bag'), 'tables': (ROOT, 'tables')}
    if args.reference_root:
        kinds['reference'] = (args.reference_root, None)
    walls: dict = {kind: [] for kind in kinds}
    cpus: dict = {kind: [] for kind in kinds}
    for round_ in range(args.runs):
        for kind, (root, outputs) in kinds.items():
            out = work / f'{kind}_{round_}'
            shutil.rmtree(out, ignore_errors=True)
            wall, cpu = timed(offline(root, args.drive, out, args.particles, outputs))
            shutil.rmtree(out, ignore_errors=True)
            walls[kind].append(wall)
            cpus[kind].append(cpu)
            emit({'run': round_, 'kind': kind, 'wall_s': round(wall, 3), 'cpu_s': round(cpu, 3),
                  'load': os.getloadavg()[0]})
    result = {'drive': str(args.drive), 'drive_s': round(duration, 1), 'particles': args.particles,
              'runs': args.runs}
    for measure, values in (('wall', walls), ('cpu', cpus)):
        median = {kind: statistics.median(v) for kind, v in values.items()}
        result.update({f'{kind}_{measure}_s': round(value, 3) for kind, value in median.items()})
        result.update({f'{kind}_x_real_time_{measure}': round(duration / value, 1) for kind, value in median.items()})
        # the median of each round's ratio (the runs of a round ran back to back: robust to drift in load)
        result[f'tables_over_bag_{measure}'] = round(statistics.median(
            t / b for t, b in zip(values['tables'], values['bag'])), 3)
        if 'reference' in median:
            result[f'reference_over_tables_{measure}'] = round(statistics.median(
                r / t for r, t in zip(values['reference'], values['tables'])), 2)
    result['load'] = os.getloadavg()
    emit(result)


def bench_fleet(args, work: Path) -> None:
    drives = []
    source = args.fleet_drive or args.drive
    for i in range(args.fleet):
        copy = work / 'fleet' / f'{source.name}_{i:02d}'
        if not copy.exists():
            shutil.copytree(source, copy)
        drives.append(copy)
    root, outputs = (args.reference_root, None) if args.reference_root else (ROOT, 'bag')
    sequential = sequential_cpu = 0.0
    for drive in drives:
        out = work / 'sequential' / drive.name
        shutil.rmtree(out, ignore_errors=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        wall, cpu = timed(offline(root, drive, out, args.particles, outputs))
        sequential, sequential_cpu = sequential + wall, sequential_cpu + cpu
    shutil.rmtree(work / 'sequential', ignore_errors=True)
    out = work / 'batch'
    shutil.rmtree(out, ignore_errors=True)
    batch, batch_cpu = timed([ROOT / 'run', 'friction_fusion', 'batch', *drives, '-o', out,
                              '--workers', args.workers, '--particles', args.particles])
    shutil.rmtree(out, ignore_errors=True)
    per_minute = {'sequential': 60.0 * len(drives) / sequential, 'batch': 60.0 * len(drives) / batch}
    emit({'fleet': len(drives), 'drive': str(source), 'particles': args.particles,
          'sequential': 'reference offline' if args.reference_root else 'offline --outputs bag',
          'sequential_wall_s': round(sequential, 1), 'batch_workers': args.workers, 'batch_outputs': 'tables',
          'batch_wall_s': round(batch, 1),
          'sequential_drives_per_min': round(per_minute['sequential'], 2),
          'batch_drives_per_min': round(per_minute['batch'], 2),
          'batch_over_sequential': round(per_minute['batch'] / per_minute['sequential'], 2),
          'sequential_cpu_s': round(sequential_cpu, 1), 'batch_cpu_s': round(batch_cpu, 1),
          'load': os.getloadavg()})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--drive', type=Path, default=ROOT / 'bags' / 'paper')
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--runs', type=int, default=3, help='rounds of the alternating offline runs')
    parser.add_argument('--reference-root', type=Path, help='a built worktree of the revision to compare with')
    parser.add_argument('--fleet', type=int, default=0, help='drives of the batch comparison (0: none)')
    parser.add_argument('--fleet-drive', type=Path, help='the drive the fleet copies (default: --drive)')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--work', type=Path, help='scratch directory (default: a temporary one)')
    args = parser.parse_args()
    args.drive = args.drive.resolve()
    args.fleet_drive = args.fleet_drive.resolve() if args.fleet_drive else None
    work = args.work or Path(tempfile.mkdtemp(prefix='offline_outputs_'))
    work.mkdir(parents=True, exist_ok=True)
    try:
        if args.runs:
            bench_offline(args, work, drive_seconds(args.drive))
        if args.fleet:
            bench_fleet(args, work)
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
