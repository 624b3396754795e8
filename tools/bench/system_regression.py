"""The whole system on drives without a new surface, against another revision (a benchmark: it
prints figures, it asserts nothing).

    python tools/bench/system_regression.py [--reference-root WORKTREE] [--seeds 0 1 2 3 4]
        [--drives paper calibration shifted five_surfaces]

Drives: bags/paper and bags/calibration with the bundled parameters, test/scenarios/shifted.yaml
(seed 1, bundled parameters) and five_surfaces.yaml (seed 1, a model trained by each revision's
own ``road_classifier train`` on five_surfaces_calibration.yaml, seed 11). Each through
``friction_fusion offline --seed S --particles 100`` of this tree and, with ``--reference-root``
(a built worktree of another revision), of that one. Per drive and revision, the mean over the
seeds of: misclassified non-clutter measurements, filtered and fixed-lag (``evaluate``); the
share of road measurements whose lower quantile is above the true mu; and the median distance of
the lower quantile below the true mu on each surface after that surface's first valid mu (the
median over the surfaces). One JSON line per drive and revision, then the differences.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'test' / 'scenarios'
FIVE = 'dry_tarmac,wet_tarmac,snow,ice,gravel'
DRIVES = ('paper', 'calibration', 'shifted', 'five_surfaces')


def run(root: Path, *args) -> str:
    proc = subprocess.run([str(root / 'run'), *map(str, args)], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)
    if proc.returncode:
        raise SystemExit(f'{root}: {" ".join(map(str, args))} failed: {proc.stderr.strip()[-600:]}')
    return proc.stdout


def drives(tmp: Path) -> dict:
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    out = {'paper': ROOT / 'bags' / 'paper', 'calibration': ROOT / 'bags' / 'calibration'}
    for name, scenario, seed in (('shifted', 'shifted.yaml', 1), ('five_surfaces', 'five_surfaces.yaml', 1),
                                 ('five_calibration', 'five_surfaces_calibration.yaml', 11)):
        out[name] = tmp / name
        write_bag(simulate_drive(load_scenario(SCENARIOS / scenario), seed=seed), out[name])
    return out


def quantile_figures(path: Path) -> tuple[float, float]:
    """(share of road measurements with the lower quantile above the true mu, median over the
    surfaces of the median distance below the truth after the surface's first valid mu)."""
    from friction_io.bag import read_bag
    truth, lower, valid = {}, {}, []
    for item in read_bag(path, ['/ground_truth/road', '/friction/estimate', '/friction/tyre']):
        if item.topic == '/ground_truth/road':
            truth[item.stamp_ns] = (int(item.msg.road_type), float(item.msg.mu_max))
        elif item.topic == '/friction/estimate':
            lower[item.stamp_ns] = float(item.msg.mu_lower_quantile)
        elif item.msg.mu_valid:
            valid.append(item.stamp_ns)
    stamps = np.array(sorted(set(truth) & set(lower)))
    surface = np.array([truth[s][0] for s in stamps])
    gap = np.array([truth[s][1] - lower[s] for s in stamps])
    # the surface under the car when each valid mu was published
    first = {}
    for stamp in sorted(valid):
        k = int(np.searchsorted(stamps, stamp, side='right')) - 1
        if k >= 0:
            first.setdefault(int(surface[k]), stamp)
    medians = [float(np.median(gap[(surface == t) & (stamps >= s)])) for t, s in first.items()
               if t > 0 and np.any((surface == t) & (stamps >= s))]
    return float(np.mean(gap < 0.0)), float(np.median(medians)) if medians else float('nan')


def figures(root: Path, drive: Path, params: Path | None, seed: int, out: Path) -> dict:
    args = ['friction_fusion', 'offline', drive, '-o', out, '--seed', seed, '--particles', 100]
    run(root, *(args + (['--params', params] if params else [])))
    evaluation = json.loads(run(root, 'friction_fusion', 'evaluate', drive, out, '--json'))
    # read by that revision's own friction_io: its bags carry its own message definitions
    above, gap = json.loads(subprocess.run(
        ['bash', '-c', f'set +u; source "{root}/tools/env.sh"; exec python "{Path(__file__).resolve()}" '
                       f'--quantiles "{out}"'], capture_output=True, text=True, check=True).stdout)
    return {'filtered': evaluation['classification_filtered']['misclassified'],
            'fixed_lag': evaluation['classification_smoothed']['misclassified'],
            'above_truth_percent': 100.0 * above, 'median_gap_after_first_mu': gap}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--reference-root', type=Path, help='a built worktree of the revision to compare with')
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    parser.add_argument('--drives', nargs='+', default=list(DRIVES), choices=DRIVES)
    parser.add_argument('--quantiles', type=Path, help=argparse.SUPPRESS)    # one output bag's two figures
    args = parser.parse_args(argv)
    if args.quantiles:
        print(json.dumps(quantile_figures(args.quantiles)))
        return 0
    roots = {'today': ROOT}
    if args.reference_root:
        roots['reference'] = args.reference_root.resolve()
    results = {}
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        bags = drives(tmp)
        for label, root in roots.items():
            five = tmp / f'five_{label}.yaml'
            if 'five_surfaces' in args.drives:
                run(root, 'road_classifier', 'train', bags['five_calibration'], '-o', five, '--type-names', FIVE)
            for drive in args.drives:
                params = five if drive == 'five_surfaces' else None
                rows = [figures(root, bags[drive], params, seed, tmp / f'{label}_{drive}_{seed}')
                        for seed in args.seeds]
                line = {'what': 'drive', 'revision': label, 'drive': drive, 'seeds': args.seeds}
                for key in rows[0]:
                    line[key] = round(float(np.mean([r[key] for r in rows])), 4)
                line['per_seed'] = rows
                results[(label, drive)] = line
                print(json.dumps(line), flush=True)
    if 'reference' in roots:
        for drive in args.drives:
            today, before = results[('today', drive)], results[('reference', drive)]
            print(json.dumps({'what': 'difference', 'drive': drive,
                              **{key: round(today[key] - before[key], 4) for key in
                                 ('filtered', 'fixed_lag', 'above_truth_percent', 'median_gap_after_first_mu')}}),
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
