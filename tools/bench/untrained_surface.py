"""An untrained surface near a trained one (a benchmark: it prints figures, it asserts nothing).

    python tools/bench/untrained_surface.py [--seeds 0 1 2 3 4] [--only ...]

The drive: tools/bench/untrained_near_wet.yaml (black ice, mu 0.15, whose sensor region lies
3.1 of wet's standard deviations from wet tarmac's region, between wet and ice; visited twice),
and the same drive without the two visits; ``--scenario`` another such drive (its untrained
surface named black_ice, id 5): untrained_near_dry.yaml (mu 0.5, 3.0 sigma from dry tarmac),
untrained_near_snow.yaml (mu 0.12, 3.0 sigma from snow) and untrained_inside_wet.yaml (mu 0.15,
1.0 sigma from wet: a surface the road sensor cannot tell from wet tarmac). Every run: the bundled parameters (trained on
bags/calibration, which never visits black ice) with their defaults, 100 particles, drive and
classifier seed s. Printed, one JSON line each:

1. ``classifier``: per seed, the misclassified trained-type measurements (filtered road_type,
   non-clutter) outside the black-ice visits, with and without the visits (goal: ratio <= 1.5).
   "Without" is the same simulated drive with the visits cut out (:func:`cut_surface`: its
   chassis and road samples removed, the later stamps moved back so the drive runs on), so both
   runs see the same sensor noise and region drift on every trained segment; ``resimulated``
   is the ratio against the scenario re-simulated without the visits (other noise and drift
   draws: a comparison that the drift's realisation dominates at these counts). The share of the second visit's non-clutter measurements given to its
   most frequent type and whether that is a born one (goal >= 90 %, born); how far the region
   mean of the trained type nearest the new surface moved over the first visit (Mahalanobis
   under its trained R).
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
SCENARIOS = ROOT / 'test' / 'scenarios'
NEW = 5             # the simulator's id of black ice
TRAINED = (1, 2, 3, 4)


def scenarios(tmp: Path, scenario: Path = SCENARIO) -> dict:
    """'with' and 'without' scenario files (the latter re-simulated without the two visits)."""
    spec = yaml.safe_load(scenario.read_text())
    without = dict(spec, segments=[s for s in spec['segments'] if s['surface'] != 'black_ice'],
                   description='the same drive without black ice')
    path = tmp / 'without.yaml'
    path.write_text(yaml.safe_dump(without))
    return {'with': scenario, 'without': path}


def visits(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the contiguous runs where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]


def params_names(params_path: Path) -> list:
    from road_classifier.params import load_params
    return load_params(params_path)['type_names']


def cut_surface(drive, surface_id: int):
    """``drive`` without its samples on surface ``surface_id``: whole road periods (a road sample
    and its chassis samples) removed, the stamps after each cut moved back by its length, so the
    drive runs on where the surface ended. Every other sample is the same draw."""
    import dataclasses
    from friction_fusion.sim.drive import CHASSIS_PERIOD_NS, ROAD_DECIMATION
    if drive.faults:
        raise ValueError('cut_surface: a drive with CAN faults (their sample indices would move)')
    keep_road = drive.truth_road_type != surface_id
    keep = np.repeat(keep_road, ROAD_DECIMATION)[:drive.chassis_stamp_ns.size]
    n = int(keep.sum())
    stamps = drive.chassis_stamp_ns[0] + CHASSIS_PERIOD_NS * np.arange(n, dtype=np.int64)
    chassis = {name: getattr(drive, name)[keep] for name in (
        'wheel_speed', 'driveshaft_torque', 'steering_angle', 'yaw_rate',
        'longitudinal_acceleration', 'lateral_acceleration', 'brake_active')}
    road = {name: getattr(drive, name)[keep_road] for name in (
        'road_values', 'truth_road_type', 'truth_mu', 'truth_clutter', 'truth_region_mean')}
    present = None if drive.chassis_present is None else drive.chassis_present[keep]
    return dataclasses.replace(
        drive, chassis_stamp_ns=stamps, road_stamp_ns=stamps[::ROAD_DECIMATION], **chassis, **road,
        truth={name: values[keep] for name, values in drive.truth.items()}, chassis_present=present)


def run_system(drive, seed: int, tmp: Path, params_path: Path, label: str) -> dict:
    """``drive`` (a simulated Drive) through ``friction_fusion offline`` (estimator, classifier,
    fusion, and the fusion's road-type evidence back to the classifier, as on line), seed
    ``seed``: per road measurement the truth, the filtered road type, the trained region means and the
    lower quantile."""
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.sim import write_bag
    from friction_io.bag import read_bag
    bag, out = tmp / f'drive_{label}_{seed}', tmp / f'out_{label}_{seed}'
    write_bag(drive, bag)
    summary = run_offline(bag, out, params_path, seed=seed, particles=100, show_progress=False)
    truth, road, lower = {}, {}, {}
    for item in read_bag(out, ['/ground_truth/road', '/road/classification', '/friction/estimate']):
        msg = item.msg
        if item.topic == '/ground_truth/road':
            truth[item.stamp_ns] = (int(msg.road_type), float(msg.mu_max), bool(msg.clutter))
        elif item.topic == '/road/classification':
            d = int(msg.dimension)
            road[item.stamp_ns] = (int(msg.road_type), np.asarray(msg.region_means, dtype=float).reshape(-1, d)[:4])
        else:
            lower[item.stamp_ns] = float(msg.mu_lower_quantile)
    stamps = sorted(set(truth) & set(road) & set(lower))
    return {'truth': np.array([truth[s][0] for s in stamps]), 'mu': np.array([truth[s][1] for s in stamps]),
            'clutter': np.array([truth[s][2] for s in stamps]), 'types': np.array([road[s][0] for s in stamps]),
            'regions': np.array([road[s][1] for s in stamps]), 'lower': np.array([lower[s] for s in stamps]),
            'names': list(params_names(params_path)) + list(summary['born_types']), 'born': list(summary['born_types']),
            'type_evidence': summary.get('type_evidence', {})}


def nearest_trained(scenario: Path, params: dict) -> int:
    """Index (0-based) of the trained region nearest (Mahalanobis under its R) to the untrained
    surface's region mean in ``scenario``."""
    mean = np.asarray(yaml.safe_load(scenario.read_text())['surfaces']['black_ice']['region']['mean'])
    d = mean.size
    means = np.asarray(params['region_means'], dtype=float).reshape(-1, d)
    covariances = np.asarray(params['region_covariances'], dtype=float).reshape(-1, d, d)
    return int(np.argmin([(mean - m) @ np.linalg.solve(R, mean - m) for m, R in zip(means, covariances)]))


def classifier_figures(seed: int, runs: dict, params: dict, neighbour: int = 1) -> dict:
    """Misclassified trained-type measurements outside the new surface, with and without it; the
    second visit's type; the region shift of the trained type nearest the new surface
    (``neighbour``, 0-based) over the first visit."""
    line = {'what': 'classifier', 'seed': seed}
    wrong = {}
    d = len(runs['with']['regions'][0][0])
    R_inv = np.linalg.inv(np.asarray(params['region_covariances'], dtype=float).reshape(-1, d, d)[neighbour])
    for label, run in runs.items():
        truth, clutter, types = run['truth'], run['clutter'], run['types']
        trained = np.isin(truth, TRAINED) & ~clutter
        wrong[label] = int(np.sum(types[trained] != truth[trained]))
        line[f'trained_misclassified_{label}'] = wrong[label]
        line[f'trained_measurements_{label}'] = int(trained.sum())
        if label == 'with':
            names = run['names'] or [f'type_{i}' for i in range(1, int(types.max()) + 1)]
            first, second = visits(truth == NEW)[:2]
            keep = second[~clutter[second]]
            ids, counts = np.unique(types[keep], return_counts=True)
            mode = int(ids[counts.argmax()])
            region = run['regions'][:, neighbour]
            shift = region[first[-1]] - region[first[0] - 1]
            line.update(born_types=run['born'], second_visit_type=(['clutter'] + list(names))[mode],
                        second_visit_share=round(float(counts.max() / len(keep)), 4),
                        second_visit_born=mode > len(TRAINED),
                        first_visit_share_born=round(float(np.mean(types[first[~clutter[first]]]
                                                                   > len(TRAINED))), 4),
                        neighbour=params['type_names'][neighbour],
                        neighbour_region_shift_sigma=round(float(np.sqrt(shift @ R_inv @ shift)), 3),
                        type_evidence_applied=run['type_evidence'].get('type_evidence_applied'))
    line['ratio'] = round(wrong['with'] / max(wrong['without'], 1), 3)
    line['ratio_resimulated'] = round(wrong['with'] / max(wrong['resimulated'], 1), 3)
    return line


def no_birth(seeds, tmp: Path, params_path: Path) -> dict:
    """Confirmed births through the whole system (offline) on drives without a new surface."""
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    five_bag = tmp / 'five_calibration'
    write_bag(simulate_drive(load_scenario(SCENARIOS / 'five_surfaces_calibration.yaml'), seed=11), five_bag)
    five_params = tmp / 'five.yaml'
    subprocess.run([str(ROOT / 'run'), 'road_classifier', 'train', str(five_bag), '-o', str(five_params),
                    '--type-names', 'dry_tarmac,wet_tarmac,snow,ice,gravel'], check=True, capture_output=True)
    drives = {'paper': (ROOT / 'bags' / 'paper', params_path), 'calibration': (ROOT / 'bags' / 'calibration', params_path)}
    for name, scenario, model in (('shifted', 'shifted.yaml', params_path), ('five_surfaces', 'five_surfaces.yaml', five_params)):
        bag = tmp / f'nb_{name}'
        write_bag(simulate_drive(load_scenario(SCENARIOS / scenario), seed=1), bag)
        drives[name] = (bag, model)
    born = {}
    for name, (bag, model) in drives.items():
        born[name] = []
        for seed in seeds:
            out = tmp / f'nb_out_{name}_{seed}'
            summary = run_offline(bag, out, model, seed=seed, particles=100, show_progress=False,
                                  outputs=_tables_only())
            born[name].append(len(summary['born_types']))
    return {'what': 'no_birth', 'runs': len(seeds) * len(drives),
            'confirmed_births': sum(map(sum, born.values())), 'per_drive': born}


def _tables_only():
    from friction_fusion.offline.outputs import OutputSpec
    return OutputSpec(tables=True)


def quantile_figures(seed: int, run: dict) -> dict:
    above = run['lower'] > run['mu']
    line = {'what': 'quantile', 'seed': seed, 'road_measurements': int(above.size),
            'above_truth_percent': round(100.0 * float(above.mean()), 3)}
    for t in (*TRAINED, NEW):
        mask = run['truth'] == t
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
    parser.add_argument('--scenario', type=Path, default=SCENARIO,
                        help='the drive with the untrained surface (its surface black_ice, id 5; '
                             'default untrained_near_wet.yaml; also untrained_near_dry.yaml, '
                             'untrained_near_snow.yaml, untrained_inside_wet.yaml)')
    args = parser.parse_args(argv)
    from road_classifier.params import default_params_path, load_params
    params_path = Path(args.params or default_params_path())
    params = load_params(params_path)
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        if 'classifier' in args.only or 'quantile' in args.only:
            files = scenarios(tmp, args.scenario)
            neighbour = nearest_trained(args.scenario, params)
            lines, quantiles = [], []
            from friction_fusion.sim import load_scenario, simulate_drive
            for seed in args.seeds:
                drive = simulate_drive(load_scenario(files['with']), seed=seed)
                drives = {'with': drive}
                if 'classifier' in args.only:
                    drives['without'] = cut_surface(drive, NEW)
                    drives['resimulated'] = simulate_drive(load_scenario(files['without']), seed=seed)
                runs = {label: run_system(d, seed, tmp, params_path, label) for label, d in drives.items()}
                if 'classifier' in args.only:
                    lines.append(classifier_figures(seed, runs, params, neighbour))
                    print(json.dumps(lines[-1]), flush=True)
                if 'quantile' in args.only:
                    quantiles.append(quantile_figures(seed, runs['with']))
                    print(json.dumps(quantiles[-1]), flush=True)
            if lines:
                print(json.dumps({
                    'what': 'classifier_summary',
                    'ratio_max': max(line['ratio'] for line in lines),
                    'ratio_total': round(sum(line['trained_misclassified_with'] for line in lines)
                                         / max(1, sum(line['trained_misclassified_without']
                                                      for line in lines)), 3),
                    'ratio_total_resimulated': round(
                        sum(line['trained_misclassified_with'] for line in lines)
                        / max(1, sum(line['trained_misclassified_resimulated'] for line in lines)), 3),
                    'second_visit_share_min': min(line['second_visit_share'] for line in lines),
                    'second_visit_born_all': all(line['second_visit_born'] for line in lines),
                    'neighbour_region_shift_sigma_max': max(line['neighbour_region_shift_sigma']
                                                            for line in lines)}),
                    flush=True)
            if quantiles:
                print(json.dumps({'what': 'quantile_summary',
                                  'above_truth_percent_max': max(q['above_truth_percent'] for q in quantiles),
                                  'trained_type_above_truth_percent_max': max(
                                      q[f'above_truth_percent_type_{t}'] or 0.0 for q in quantiles for t in TRAINED)}),
                      flush=True)
        if 'no_birth' in args.only:
            print(json.dumps(no_birth(args.seeds, tmp, params_path)), flush=True)
        if 'step_cost' in args.only:
            print(json.dumps(step_cost(args.before)), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
