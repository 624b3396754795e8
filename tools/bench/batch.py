"""Benchmark of ``friction_fusion batch`` (run by ``tools/bench.sh batch``; prints JSON lines).

1. Speed-up: the same D drives one after another with ``friction_fusion offline`` (one process
   each, as a user would run them) and with ``batch --workers W``, measured in one run, back to
   back; goal on the 2-core VM: batch wall <= 0.6 x sequential wall.
2. Memory: resident set size of every worker process after each of its drives (summary.csv's
   ``worker_rss_mb``, ``worker_peak_rss_mb``) over the D drives; goal: flat.

Drives are simulated (scenario ``calibration``, 80 s, seeds 1..D) into the work directory once.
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


def run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / 'run'), *map(str, args)], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--work', default='/tmp/friction_bench/batch')
    parser.add_argument('--drives', type=int, default=20)
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--scenario', default='calibration')
    parser.add_argument('--particles', type=int, default=100)
    args = parser.parse_args()
    work = Path(args.work)
    drives = []
    for seed in range(1, args.drives + 1):
        path = work / 'drives' / f'{args.scenario}_{seed:03d}'
        if not path.exists():     # simulated under another name, renamed when complete
            partial = path.with_name(path.name + '.partial')
            shutil.rmtree(partial, ignore_errors=True)
            partial.parent.mkdir(parents=True, exist_ok=True)
            proc = run('friction_fusion', 'simulate', '--scenario', args.scenario, '--seed', seed, '-o', partial)
            if proc.returncode:
                raise SystemExit(f'simulate failed: {proc.stderr.strip()}')
            partial.rename(path)
        drives.append(path)

    sequential = work / 'sequential'
    shutil.rmtree(sequential, ignore_errors=True)
    sequential.mkdir(parents=True)
    started = time.perf_counter()
    for drive in drives:
        proc = run('friction_fusion', 'offline', drive, '-o', sequential / drive.name, '--particles', args.particles)
        if proc.returncode:
            raise SystemExit(f'offline failed on {drive}: {proc.stderr.strip()}')
    sequential_s = time.perf_counter() - started

    out = work / 'batch'
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    proc = run('friction_fusion', 'batch', *drives, '-o', out, '--workers', args.workers,
               '--particles', args.particles)
    batch_s = time.perf_counter() - started
    if proc.returncode:
        raise SystemExit(f'batch failed: {proc.stderr.strip()[-2000:]}')

    from friction_fusion.batch.summary import read_summary
    rows = read_summary(out / 'summary.csv')
    load = os.getloadavg()
    print(json.dumps({'drives': len(drives), 'workers': args.workers, 'cores': os.cpu_count(),
                      'sequential_offline_wall_s': round(sequential_s, 1), 'batch_wall_s': round(batch_s, 1),
                      'ratio': round(batch_s / sequential_s, 3), 'goal_ratio': 0.6,
                      'load_average_1_5_15': [round(x, 1) for x in load]}))
    workers: dict[str, list] = {}
    for row in rows:
        workers.setdefault(row['worker'], []).append((row['worker_rss_mb'], row['worker_peak_rss_mb']))
    for worker, samples in workers.items():
        rss = [r for r, _ in samples]
        print(json.dumps({'worker': worker, 'drives': len(samples), 'rss_mb_first': rss[0], 'rss_mb_last': rss[-1],
                          'rss_mb_max': max(rss), 'peak_rss_mb_first': samples[0][1],
                          'peak_rss_mb_last': samples[-1][1], 'rss_mb': rss}))


if __name__ == '__main__':
    main()
