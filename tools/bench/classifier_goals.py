"""Classifier goals (a benchmark: it prints figures, it asserts nothing).

    tools/bench.sh goals            (or: python tools/bench/classifier_goals.py [--seeds 0 1 2 3 4])

Runs the classifier core alone over the road measurements of each drive: the bundled bags
(paper, calibration) and the drives of the unseen-drive tests (shifted.yaml seed 1 with the
bundled model; five_surfaces.yaml seed 1 with a model trained on its calibration drive, seed 11),
seeds 0-4, 10 and 100 particles. Prints one JSON line per drive and particle count: misclassified
non-clutter measurements, mean and per seed, for

- ``filtered``: /road/classification road_type;
- ``smoothed``: /road/classification_smoothed (on line: the fixed lag, its last L measurements
  from the final posterior);
- ``retrospective``: the final best particle's history (the paper's figure);
- ``best_particle``: the best particle's draw (today's ``best_particle_type``),

and whether every classification carried a finite ``log_evidence``. It also runs against another
revision of the classifier package put on PYTHONPATH, whose outputs may be the draw and the best
particle's lineage.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CACHE = Path('/tmp/friction_goal_drives')


def bag_drive(path: Path):
    from friction_io.bag import read_bag
    values, truth = {}, {}
    for item in read_bag(path, ['/road/surface', '/ground_truth/road']):
        if item.topic == '/road/surface':
            values[item.stamp_ns] = np.asarray(item.msg.values, dtype=float)
        else:
            truth[item.stamp_ns] = (int(item.msg.road_type), bool(item.msg.clutter))
    stamps = sorted(values)
    return (np.array([values[s] for s in stamps]), np.array([truth[s][0] for s in stamps]),
            np.array([truth[s][1] for s in stamps]))


def simulated(scenario: str, seed: int):
    from friction_fusion.sim import load_scenario, simulate_drive
    drive = simulate_drive(load_scenario(ROOT / 'test' / 'scenarios' / scenario), seed=seed)
    return drive.road_values, drive.truth_road_type, drive.truth_clutter


def drives() -> dict:
    """name -> (values, truth type, clutter, parameter overrides or None), cached in /tmp."""
    CACHE.mkdir(exist_ok=True)
    out = {}
    sources = {'paper': lambda: bag_drive(ROOT / 'bags' / 'paper'),
               'calibration': lambda: bag_drive(ROOT / 'bags' / 'calibration'),
               'shifted': lambda: simulated('shifted.yaml', 1),
               'five_surfaces': lambda: simulated('five_surfaces.yaml', 1),
               'five_surfaces_calibration': lambda: simulated('five_surfaces_calibration.yaml', 11)}
    for name, make in sources.items():
        path = CACHE / f'{name}.npz'
        if not path.exists():
            values, types, clutter = make()
            np.savez(path, values=values, types=types, clutter=clutter)
        data = np.load(path)
        out[name] = (data['values'], data['types'], data['clutter'])
    return out


def five_surface_model(calibration) -> dict:
    from road_classifier.train import clutter_probability, fit_road_model
    values, types, clutter = calibration
    keep = ~clutter & (types > 0)
    params = fit_road_model(values[keep], types[keep],
                            ['dry_tarmac', 'wet_tarmac', 'snow', 'ice', 'gravel'])
    params['clutter_probability'] = clutter_probability(int(clutter.sum()), len(types))
    return params


def run(params: dict, values, particles: int, seed: int, overrides: dict) -> dict:
    from road_classifier.rbmcda import RBMCDAFilter
    filt = RBMCDAFilter.from_params(params, n_particles=particles, rng=np.random.default_rng(seed),
                                    **overrides)
    k = len(values)
    filtered = np.zeros(k, dtype=int)
    best = np.zeros(k, dtype=int)
    smoothed = np.full(k, -1)
    finite = True
    for j, y in enumerate(values):
        result = filt.step(y)
        filtered[j] = result.road_type
        best[j] = getattr(result, 'best_particle_type', result.road_type)
        finite &= math.isfinite(getattr(result, 'log_evidence', math.nan))
        if result.smoothed is not None:
            step, value = result.smoothed[:2]
            smoothed[step] = value if np.ndim(value) == 0 else int(np.argmax(value))
    for lagged in filt.fixed_lag():
        step, value = lagged[:2]
        smoothed[step] = value if np.ndim(value) == 0 else int(np.argmax(value))
    return {'filtered': filtered, 'best_particle': best, 'smoothed': smoothed,
            'retrospective': filt.best_history(), 'finite_log_evidence': bool(finite),
            'log_evidence': float(getattr(filt, 'log_evidence', math.nan))}


def paired_line(name: str, seeds, first: int, second: int, counts_by_n: dict) -> dict:
    """Per-seed differences of the error counts, ``second`` minus ``first`` particles (a
    positive mean: more particles err more), mean, standard error, and how many seeds each way."""
    line = {'drive': name, 'paired': f'{second} minus {first} particles', 'seeds': seeds}
    for key in ('filtered', 'smoothed'):
        diff = np.array(counts_by_n[second][key]) - np.array(counts_by_n[first][key])
        line[key] = {'per_seed': diff.tolist(), 'mean': round(float(diff.mean()), 3),
                     'std_error': round(float(diff.std(ddof=1) / np.sqrt(len(diff))), 3)
                     if len(diff) > 1 else None,
                     'more_errors': int(np.sum(diff > 0)), 'fewer_errors': int(np.sum(diff < 0)),
                     'equal': int(np.sum(diff == 0))}
    return line


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    parser.add_argument('--particles', type=int, nargs='+', default=[10, 100])
    parser.add_argument('--drives', nargs='+', default=['paper', 'calibration', 'shifted', 'five_surfaces'])
    parser.add_argument('--label', default='', help='printed with each line (e.g. before / after)')
    parser.add_argument('--reference', type=int, metavar='N',
                        help='also count, per seed, the non-clutter measurements whose filtered and '
                             'smoothed types differ from an N-particle run (seed 0): the distance to '
                             'the converged posterior, which a consistent estimator shrinks with N')
    parser.add_argument('--order', choices=('previous', 'adapted'),
                        help='resampling_order (default: the parameter file\'s)')
    parser.add_argument('--paired', action='store_true',
                        help='also print, per drive, the per-seed differences of the first two '
                             '--particles counts (second minus first), their mean and standard '
                             'error: each seed drives both counts, so the seed-to-seed spread of '
                             'the drive cancels')
    args = parser.parse_args(argv)
    overrides = {'resampling_order': args.order} if args.order else {}
    from road_classifier.params import default_params_path, load_params
    data = drives()
    bundled = load_params(default_params_path())
    models = {name: bundled for name in ('paper', 'calibration', 'shifted')}
    models['five_surfaces'] = five_surface_model(data['five_surfaces_calibration'])
    for name in args.drives:
        values, types, clutter = data[name]
        road = ~clutter
        reference = run(models[name], values, args.reference, 0, overrides) if args.reference else None
        counts_by_n = {}
        for particles in args.particles:
            figures = {key: [] for key in ('filtered', 'smoothed', 'retrospective', 'best_particle')}
            finite, evidence = True, []
            apart = {'filtered': [], 'smoothed': []}
            for seed in args.seeds:
                result = run(models[name], values, particles, seed, overrides)
                for key in figures:
                    figures[key].append(int(np.sum(result[key][road] != types[road])))
                if reference is not None:
                    for key in apart:
                        apart[key].append(int(np.sum(result[key][road] != reference[key][road])))
                finite &= result['finite_log_evidence']
                evidence.append(result['log_evidence'])
            line = {'label': args.label, 'order': args.order, 'drive': name, 'particles': particles,
                    'non_clutter': int(road.sum()), 'seeds': args.seeds}
            for key, counts in figures.items():
                # standard error of the mean over the seeds
                line[key] = {'mean': float(np.mean(counts)), 'per_seed': counts,
                             'std_error': round(float(np.std(counts, ddof=1) / np.sqrt(len(counts))), 2)
                             if len(counts) > 1 else None}
            if reference is not None:
                line['reference_particles'] = args.reference
                line['differ_from_reference'] = {key: {'mean': float(np.mean(c)), 'per_seed': c}
                                                 for key, c in apart.items()}
            line['smoothed_percent'] = round(100.0 * np.mean(figures['smoothed']) / road.sum(), 3)
            line['finite_log_evidence'] = finite
            line['log_evidence'] = [round(e, 1) for e in evidence]
            print(json.dumps(line), flush=True)
            counts_by_n[particles] = figures
        if args.paired and len(args.particles) >= 2:
            print(json.dumps(paired_line(name, args.seeds, args.particles[0], args.particles[1],
                                         counts_by_n)), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
