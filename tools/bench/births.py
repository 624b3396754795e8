"""Goals of road types born on line (a benchmark: it prints figures, asserts nothing).

    tools/bench.sh births          (or: python tools/bench/births.py [--seeds 0 1 2 3 4])

1. ``slush``: tools/bench/slush_twice.yaml (slush, mu 0.22, an untrained sensor region, visited
   twice), drive seed s, through ``friction_fusion offline`` (estimator, classifier, fusion) with
   the bundled parameters (trained on bags/calibration: no slush), 100 particles, classifier seed
   s, births off (``before``) and on (``after``). Per seed: confirmed born types, the share of
   the second visit's non-clutter measurements classified (/road/classification) as the one most
   frequent type there and whether that is a born one, valid mu on each visit, the mu error
   (RMSE of /friction/estimate mu against the truth) over the second visit, and the share of road
   measurements whose lower quantile is above the true mu.
2. ``no_birth``: the classifier core with births on over the drives without a new surface
   (bags/paper and bags/calibration with the bundled model; shifted.yaml seed 1 with it;
   five_surfaces.yaml seed 1 with a model trained on its calibration drive), seeds 0-4, 100
   particles: confirmed born types per seed (goal: none).
3. ``step_cost``: CPU seconds (process time) of the classifier core over bags/paper at N = 100,
   births on / off, alternated three times; the ratio of the medians.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tools' / 'bench'))
SCENARIO = ROOT / 'tools' / 'bench' / 'slush_twice.yaml'
BIRTHS = {'birth_probability': 0.002}      # the on switch; every other birth key its default


def visits(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the contiguous runs where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]


def slush_run(seed: int, births: dict, tmp: Path) -> dict:
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    from road_classifier.params import default_params_path, read_parameter_file
    drive_bag = tmp / f'drive_{seed}'
    if not drive_bag.exists():
        write_bag(simulate_drive(load_scenario(SCENARIO), seed=seed), drive_bag)
    params = {**read_parameter_file(default_params_path()), **births}
    params_file = tmp / f'params_{seed}_{bool(births)}.yaml'
    params_file.write_text(yaml.safe_dump({'classifier_node': {'ros__parameters': params}}))
    out = tmp / f'out_{seed}_{bool(births)}'
    run_offline(drive_bag, out, params_file, seed=seed, particles=100, show_progress=False)
    truth, road, estimate, valid_mu = {}, {}, {}, []
    for item in read_bag(out, ['/ground_truth/road', '/road/classification', '/friction/estimate',
                               '/friction/tyre']):
        if item.topic == '/friction/tyre':
            if item.msg.mu_valid:
                valid_mu.append(item.stamp_ns)
            continue
        fields = message_to_fields(item.msg)
        {'/ground_truth/road': truth, '/road/classification': road,
         '/friction/estimate': estimate}[item.topic][item.stamp_ns] = fields
    stamps = np.array(sorted(road))
    true_type = np.array([truth[s]['road_type'] for s in stamps])
    clutter = np.array([truth[s]['clutter'] for s in stamps])
    true_mu = np.array([truth[s]['mu_max'] for s in stamps])
    classified = np.array([road[s]['road_type'] for s in stamps])
    names = list(road[stamps[-1]]['type_names'])
    est = [estimate.get(s) for s in stamps]
    mu = np.array([e['mu'] if e else np.nan for e in est])
    lower = np.array([e['mu_lower_quantile'] if e else np.nan for e in est])
    slush = visits(true_type == 5)
    first, second = slush[0], slush[-1]
    keep = second[~clutter[second]]
    types, counts = np.unique(classified[keep], return_counts=True)
    mode = int(types[counts.argmax()])
    valid_mu = np.array(valid_mu)

    def mu_count(index):
        return int(((valid_mu >= stamps[index[0]]) & (valid_mu <= stamps[index[-1]])).sum())
    return {'seed': seed, 'born_types': names[5:], 'second_visit_type': names[mode],
            'second_visit_share': round(float(counts.max() / len(keep)), 4),
            'second_visit_born': mode > 4,
            'valid_mu_first_visit': mu_count(first), 'valid_mu_second_visit': mu_count(second),
            'second_visit_mu_rmse': round(float(np.sqrt(np.nanmean((mu[second] - true_mu[second]) ** 2))), 4),
            'quantile_above_truth_fraction': round(float(np.mean(lower > true_mu)), 5)}


def no_birth(seeds) -> list[dict]:
    from classifier_goals import drives, five_surface_model
    from road_classifier.params import default_params_path, load_params
    from road_classifier.rbmcda import RBMCDAFilter
    data = drives()
    bundled = load_params(default_params_path())
    models = {'paper': bundled, 'calibration': bundled, 'shifted': bundled,
              'five_surfaces': five_surface_model(data['five_surfaces_calibration'])}
    lines = []
    for name, params in models.items():
        values = data[name][0]
        born, tentative = [], []
        for seed in seeds:
            filt = RBMCDAFilter.from_params(params, n_particles=100, rng=np.random.default_rng(seed),
                                            keep_history=False, **BIRTHS)
            for y in values:
                filt.step(y)
            born.append(len(filt.births.names))
            tentative.append(int(filt.births.deaths))
        lines.append({'what': 'no_birth', 'drive': name, 'steps': len(values), 'seeds': list(seeds),
                      'confirmed_births': born, 'births_died': tentative})
    return lines


def step_cost(repeats: int = 3) -> dict:
    from classifier_goals import drives
    from road_classifier.params import default_params_path, load_params
    from road_classifier.rbmcda import RBMCDAFilter
    values = drives()['paper'][0]
    bundled = load_params(default_params_path())
    seconds = {'off': [], 'on': []}
    for _ in range(repeats):
        for label, births in (('off', {}), ('on', BIRTHS)):
            filt = RBMCDAFilter.from_params(bundled, n_particles=100, rng=np.random.default_rng(0),
                                            keep_history=False, **births)
            started = time.process_time()
            for y in values:
                filt.step(y)
            seconds[label].append(time.process_time() - started)
    off, on = np.median(seconds['off']), np.median(seconds['on'])
    return {'what': 'step_cost', 'particles': 100, 'steps': len(values),
            'us_per_step_off': round(1e6 * off / len(values), 1),
            'us_per_step_on': round(1e6 * on / len(values), 1), 'ratio': round(on / off, 3),
            'cpu_s_off': [round(s, 2) for s in seconds['off']],
            'cpu_s_on': [round(s, 2) for s in seconds['on']]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    parser.add_argument('--only', choices=('slush', 'no_birth', 'step_cost'), nargs='+',
                        default=['slush', 'no_birth', 'step_cost'])
    parser.add_argument('--labels', choices=('before', 'after'), nargs='+', default=['before', 'after'],
                        help='slush: births off (before) and/or on (after)')
    args = parser.parse_args(argv)
    if 'slush' in args.only:
        with tempfile.TemporaryDirectory() as tmp:
            for label, births in (('before', {}), ('after', BIRTHS)):
                if label not in args.labels:
                    continue
                rows = [slush_run(seed, births, Path(tmp)) for seed in args.seeds]
                for row in rows:
                    print(json.dumps({'what': 'slush', 'label': label, **row}), flush=True)
                print(json.dumps({
                    'what': 'slush_summary', 'label': label,
                    'second_visit_share_min': min(r['second_visit_share'] for r in rows),
                    'second_visit_born_all': all(r['second_visit_born'] for r in rows),
                    'second_visit_mu_rmse_max': max(r['second_visit_mu_rmse'] for r in rows),
                    'quantile_above_truth_max': max(r['quantile_above_truth_fraction'] for r in rows)}),
                    flush=True)
    if 'no_birth' in args.only:
        for line in no_birth(args.seeds):
            print(json.dumps(line), flush=True)
    if 'step_cost' in args.only:
        print(json.dumps(step_cost()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
