"""An untrained surface near a trained one (a benchmark: it prints figures, it asserts nothing).

    python tools/bench/untrained_surface.py [--seeds 0 1 2 3 4] [--only ...]

The drive: tools/bench/untrained_near_wet.yaml (black ice, mu 0.15, whose sensor region lies
3.1 of wet's standard deviations from wet tarmac's region, between wet and ice; visited twice),
and the same drive without the two visits. Every run: the bundled parameters (trained on
bags/calibration, which never visits black ice) with their defaults, 100 particles, drive and
classifier seed s. Printed, one JSON line each:

1. ``classifier``: per seed, the classifier core's misclassified trained-type measurements
   (filtered road_type, non-clutter) outside the black-ice visits, with and without the visits
   (goal: ratio <= 1.5); the share of the second visit's non-clutter measurements given to its
   most frequent type and whether that is a born one (goal >= 90 %, born); wet's region mean
   moved over the first visit (Mahalanobis under wet's trained R).
2. ``no_birth``: confirmed births on the drives without a new surface (bags/paper,
   bags/calibration and shifted.yaml seed 1 with the bundled model, five_surfaces.yaml seed 1
   with a model trained on its calibration drive), seeds 0-4: 20 runs (goal: 0).
3. ``quantile``: per seed, the drive through ``friction_fusion offline`` (estimator, classifier,
   fusion): the share of road measurements whose /friction/estimate lower quantile is above the
   true mu, overall and per trained type (goal <= 1 %).
4. ``step_cost``: ``road_classifier bench`` (synthetic drive, N = 100) median step time; with
   ``--before DIR`` also that of the classifier package in DIR (a checkout's
   src/road_classifier), alternated three times.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tools' / 'bench'))
SCENARIO = ROOT / 'tools' / 'bench' / 'untrained_near_wet.yaml'
NEW = 5             # the simulator's id of black ice
TRAINED = (1, 2, 3, 4)


def scenarios(tmp: Path) -> dict:
    """'with' and 'without' (the visits cut out) scenario files."""
    spec = yaml.safe_load(SCENARIO.read_text())
    without = dict(spec, segments=[s for s in spec['segments'] if s['surface'] != 'black_ice'],
                   description='the drive of untrained_near_wet.yaml without black ice')
    path = tmp / 'without.yaml'
    path.write_text(yaml.safe_dump(without))
    return {'with': SCENARIO, 'without': path}


def visits(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the contiguous runs where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]


def classify(params: dict, values: np.ndarray, seed: int, watch=None):
    """Filtered road types of every step, the final type names, the filter, and the weighted
    mean of component ``watch`` at every step (None: not kept)."""
    from road_classifier.rbmcda import RBMCDAFilter
    filt = RBMCDAFilter.from_params(params, n_particles=100, rng=np.random.default_rng(seed),
                                    keep_history=False)
    types = np.zeros(len(values), dtype=int)
    watched = np.zeros((len(values), values.shape[1])) if watch is not None else None
    for k, y in enumerate(values):
        result = filt.step(y)
        types[k] = result.road_type
        if watch is not None:
            watched[k] = result.means[watch]
    return types, filt.type_names, filt, watched


def classifier_figures(seed: int, files: dict, params: dict) -> dict:
    from friction_fusion.sim import load_scenario, simulate_drive
    wrong = {}
    line = {'what': 'classifier', 'seed': seed}
    R_wet_inv = np.linalg.inv(np.asarray(params['region_covariances'])[1])
    for label, path in files.items():
        drive = simulate_drive(load_scenario(path), seed=seed)
        truth, clutter = drive.truth_road_type, drive.truth_clutter
        types, names, filt, wet = classify(params, drive.road_values, seed, watch=1)
        trained = np.isin(truth, TRAINED) & ~clutter
        wrong[label] = int(np.sum(types[trained] != truth[trained]))
        line[f'trained_misclassified_{label}'] = wrong[label]
        line[f'trained_measurements_{label}'] = int(trained.sum())
        if label == 'with':
            first, second = visits(truth == NEW)[:2]
            keep = second[~clutter[second]]
            ids, counts = np.unique(types[keep], return_counts=True)
            mode = int(ids[counts.argmax()])
            shift = wet[first[-1]] - wet[first[0] - 1]
            line.update(born_types=names[len(TRAINED):], second_visit_type=(['clutter'] + list(names))[mode],
                        second_visit_share=round(float(counts.max() / len(keep)), 4),
                        second_visit_born=mode > len(TRAINED),
                        first_visit_share_born=round(float(np.mean(types[first[~clutter[first]]]
                                                                   > len(TRAINED))), 4),
                        wet_region_shift_sigma=round(float(np.sqrt(shift @ R_wet_inv @ shift)), 3),
                        rejected_births=getattr(filt.births, 'rejected_births', None))
    line['ratio'] = round(wrong['with'] / max(wrong['without'], 1), 3)
    return line


def no_birth(seeds) -> dict:
    from classifier_goals import drives, five_surface_model
    from road_classifier.params import default_params_path, load_params
    from road_classifier.rbmcda import RBMCDAFilter
    data = drives()
    bundled = load_params(default_params_path())
    models = {'paper': bundled, 'calibration': bundled, 'shifted': bundled,
              'five_surfaces': five_surface_model(data['five_surfaces_calibration'])}
    born = {}
    for name, params in models.items():
        born[name] = []
        for seed in seeds:
            filt = RBMCDAFilter.from_params(params, n_particles=100,
                                            rng=np.random.default_rng(seed), keep_history=False)
            for y in data[name][0]:
                filt.step(y)
            born[name].append(len(filt.births.names) if filt.births is not None else 0)
    return {'what': 'no_birth', 'runs': len(seeds) * len(models),
            'confirmed_births': sum(map(sum, born.values())), 'per_drive': born}


def quantile_figures(seed: int, tmp: Path) -> dict:
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    from friction_io.bag import read_bag
    from road_classifier.params import default_params_path
    bag = tmp / f'drive_{seed}'
    write_bag(simulate_drive(load_scenario(SCENARIO), seed=seed), bag)
    out = tmp / f'out_{seed}'
    run_offline(bag, out, default_params_path(), seed=seed, particles=100, show_progress=False)
    truth, lower = {}, {}
    for item in read_bag(out, ['/ground_truth/road', '/friction/estimate']):
        if item.topic == '/ground_truth/road':
            truth[item.stamp_ns] = (int(item.msg.road_type), float(item.msg.mu_max))
        else:
            lower[item.stamp_ns] = float(item.msg.mu_lower_quantile)
    stamps = sorted(set(truth) & set(lower))
    surface = np.array([truth[s][0] for s in stamps])
    above = np.array([lower[s] > truth[s][1] for s in stamps])
    line = {'what': 'quantile', 'seed': seed, 'road_measurements': len(stamps),
            'above_truth_percent': round(100.0 * float(above.mean()), 3)}
    for t in (*TRAINED, NEW):
        mask = surface == t
        line[f'above_truth_percent_type_{t}'] = round(100.0 * float(above[mask].mean()), 3) \
            if mask.any() else None
    return line


def step_cost(before: str | None) -> dict:
    line = {'what': 'step_cost', 'particles': 100}
    runs = {'after': str(ROOT / 'src' / 'road_classifier')}
    if before:
        runs['before'] = before
    times = {label: [] for label in runs}
    for _ in range(3):
        for label, package in runs.items():
            env = dict(os.environ, PYTHONPATH=package + os.pathsep + os.environ.get('PYTHONPATH', ''))
            out = subprocess.run([sys.executable, '-c',
                                  'from road_classifier.bench import main; main([])'],
                                 env=env, capture_output=True, text=True, check=True).stdout
            times[label].append(json.loads(out.strip().splitlines()[-1])['us_per_step'])
    for label, values in times.items():
        line[f'us_per_step_{label}'] = round(float(np.median(values)), 1)
    if before:
        line['ratio'] = round(line['us_per_step_after'] / line['us_per_step_before'], 3)
    return line


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    parser.add_argument('--only', nargs='+', default=['classifier', 'no_birth', 'quantile', 'step_cost'],
                        choices=('classifier', 'no_birth', 'quantile', 'step_cost'))
    parser.add_argument('--before', help='src/road_classifier of the code to compare the step with')
    parser.add_argument('--params', help='classifier parameter file (default: the bundled one)')
    args = parser.parse_args(argv)
    from road_classifier.params import default_params_path, load_params
    params = load_params(args.params or default_params_path())
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        if 'classifier' in args.only:
            files = scenarios(tmp)
            lines = [classifier_figures(seed, files, params) for seed in args.seeds]
            for line in lines:
                print(json.dumps(line), flush=True)
            print(json.dumps({
                'what': 'classifier_summary',
                'ratio_max': max(line['ratio'] for line in lines),
                'ratio_total': round(sum(line['trained_misclassified_with'] for line in lines)
                                     / max(1, sum(line['trained_misclassified_without']
                                                  for line in lines)), 3),
                'second_visit_share_min': min(line['second_visit_share'] for line in lines),
                'second_visit_born_all': all(line['second_visit_born'] for line in lines),
                'wet_region_shift_sigma_max': max(line['wet_region_shift_sigma'] for line in lines)}),
                flush=True)
        if 'no_birth' in args.only:
            print(json.dumps(no_birth(args.seeds)), flush=True)
        if 'quantile' in args.only:
            for seed in args.seeds:
                print(json.dumps(quantile_figures(seed, tmp)), flush=True)
        if 'step_cost' in args.only:
            print(json.dumps(step_cost(args.before)), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
