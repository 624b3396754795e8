"""Benchmark of ``friction_fusion batch`` (run by ``tools/bench.sh batch``; prints JSON lines).

1. Speed-up (``wall``): the same D drives one after another with ``friction_fusion offline``
   (one process each, as a user would run them) and with ``batch --workers W``, measured in one
   run, back to back; goal on the 2-core VM: batch wall <= 0.6 x sequential wall.
2. Memory (``memory``): ``batch --workers 1`` over the same D drives, so that one worker process
   runs all of them; its resident set size after each drive (summary.csv's ``worker_rss_mb``,
   after a gc.collect(), in the order the worker ran them): after drive 1, 5, 10, 20 and the
   least-squares slope over the last 10 drives (never including the first), MB per drive; goal:
   flat (a slope of a few hundredths of a MB per drive is allocator noise; Dask's profiler made
   ~13 MB per drive on the loaded VM, docs/batch.md).
   The same per worker of the W-worker run is printed too (each worker ran about D / W drives).

Drives are simulated (scenario ``calibration``, 80 s, seeds 1..D) into the work directory once.
Wall times depend on the machine's load: the load average is printed with the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MARKS = (1, 5, 10, 20)
SLOPE_OVER = 10


def run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / 'run'), *map(str, args)], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)


def simulate(work: Path, scenario: str, count: int) -> list[Path]:
    drives = []
    for seed in range(1, count + 1):
        path = work / 'drives' / f'{Path(scenario).stem}_{seed:03d}'
        if not path.exists():     # simulated under another name, renamed when complete
            partial = path.with_name(path.name + '.partial')
            shutil.rmtree(partial, ignore_errors=True)
            partial.parent.mkdir(parents=True, exist_ok=True)
            proc = run('friction_fusion', 'simulate', '--scenario', scenario, '--seed', seed, '-o', partial)
            if proc.returncode:
                raise SystemExit(f'simulate failed: {proc.stderr.strip()}')
            partial.rename(path)
        drives.append(path)
    return drives


def run_batch(drives: list[Path], out: Path, workers: int, particles: int) -> tuple[float, list[dict]]:
    """(wall s, summary rows) of one batch run."""
    from friction_fusion.batch.summary import read_summary
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    proc = run('friction_fusion', 'batch', *drives, '-o', out, '--workers', workers, '--particles', particles,
               '--outputs', 'bag')       # like for like with the offline loop, which writes bags
    wall = time.perf_counter() - started
    if proc.returncode:
        raise SystemExit(f'batch failed: {proc.stderr.strip()[-2000:]}')
    return wall, read_summary(out / 'summary.csv')


def slope(values: list[float]) -> float:
    """Least-squares slope of values against their index."""
    n = len(values)
    mean_x, mean_y = (n - 1) / 2, sum(values) / n
    den = sum((i - mean_x) ** 2 for i in range(n))
    return sum((i - mean_x) * (v - mean_y) for i, v in enumerate(values)) / den if den else 0.0


def memory_figures(rows: list[dict]) -> list[dict]:
    """Per worker: RSS after its drives 1, 5, 10, 20 (those it ran) and the slope over its last 10
    (without the first: a worker of the W-worker run may have run only about 10)."""
    by_worker: dict[str, list[dict]] = {}
    for row in rows:
        by_worker.setdefault(row['worker'], []).append(row)
    figures = []
    for worker, worker_rows in by_worker.items():
        worker_rows.sort(key=lambda r: r['finished_unix'])
        rss = [r['worker_rss_mb'] for r in worker_rows]
        last = rss[max(1, len(rss) - SLOPE_OVER):]      # never the first drive's warm-up
        figures.append({
            'worker': worker, 'drives': len(rss),
            **{f'rss_mb_after_{k}': rss[k - 1] for k in MARKS if k <= len(rss)},
            f'slope_mb_per_drive_last_{len(last)}': round(slope(last), 3),
            'peak_rss_mb': max(r['worker_peak_rss_mb'] for r in worker_rows),
            'task_wall_s_median': sorted(r['wall_s'] for r in worker_rows)[len(rss) // 2],
            'rss_mb': rss})
    return figures


def load() -> list[float]:
    return [round(x, 1) for x in os.getloadavg()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--work', default='/tmp/friction_bench/batch')
    parser.add_argument('--drives', type=int, default=20)
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--scenario', default='calibration')
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--only', choices=('wall', 'memory'), help='one part only (default: both)')
    args = parser.parse_args()
    work = Path(args.work)
    drives = simulate(work, args.scenario, args.drives)
    common = {'drives': len(drives), 'scenario': args.scenario, 'particles': args.particles,
              'cores': os.cpu_count()}

    if args.only in (None, 'wall'):
        sequential = work / 'sequential'
        shutil.rmtree(sequential, ignore_errors=True)
        sequential.mkdir(parents=True)
        load_before = load()
        started = time.perf_counter()
        for drive in drives:
            proc = run('friction_fusion', 'offline', drive, '-o', sequential / drive.name,
                       '--particles', args.particles)
            if proc.returncode:
                raise SystemExit(f'offline failed on {drive}: {proc.stderr.strip()}')
        sequential_s = time.perf_counter() - started
        batch_s, rows = run_batch(drives, work / 'batch', args.workers, args.particles)
        print(json.dumps({'figure': 'wall', **common, 'workers': args.workers,
                          'sequential_offline_wall_s': round(sequential_s, 1), 'batch_wall_s': round(batch_s, 1),
                          'ratio': round(batch_s / sequential_s, 3), 'goal_ratio': 0.6,
                          'load_average_1_5_15_before': load_before, 'load_average_1_5_15_after': load()}),
              flush=True)
        for figure in memory_figures(rows):
            print(json.dumps({'figure': f'memory_{args.workers}_workers', **figure}), flush=True)

    if args.only in (None, 'memory'):
        load_before = load()
        wall, rows = run_batch(drives, work / 'batch_one_worker', 1, args.particles)
        for figure in memory_figures(rows):
            print(json.dumps({'figure': 'memory', **common, 'workers': 1, 'batch_wall_s': round(wall, 1),
                              **figure, 'load_average_1_5_15_before': load_before,
                              'load_average_1_5_15_after': load()}), flush=True)


if __name__ == '__main__':
    main()
