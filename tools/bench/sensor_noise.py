"""Benchmark: the classifier on a sensor that differs from its calibration.

The bundled parameters (road_classifier/config/default.yaml, trained on bags/calibration, sensor
noise 1.0x) classify paper-like drives whose road-sensor noise is 1.0x (bundled `paper`), 1.3x
and 1.6x (test/scenarios/paper_sensor_*.yaml) the calibration's, seeds 0-4, 100 particles, one
noise model at a time. Prints one JSON line per drive and model, then one summary line per
model and factor (total misclassified non-clutter steps: filtered = `road_type` of
/road/classification, the argmax of each step's marginal association probabilities;
best_particle = the highest-weight particle's draw (`best_particle_type`); smoothed = the
fixed-lag marginal of /road/classification_smoothed, the last `fixed_lag` steps from the final
posterior as the offline tools publish them; retrospective = the final best particle's history,
/road/classification_retrospective) and the goals checked. Models: `default` is the bundled file's noise_model.

usage: tools/bench/sensor_noise.py [--models default,fixed,vb-diag,vb-full] [--seeds 0,1,2,3,4]
                                   [--factors 1.0,1.3,1.6] [--particles 100] [--set KEY=VALUE ...]
Run in the built environment (`source tools/env.sh`, or `tools/bench.sh sensor`).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import yaml

from friction_fusion.sim import load_scenario, simulate_drive
from road_classifier.intake import Intake
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

OUTPUTS = ('filtered', 'best_particle', 'smoothed', 'retrospective')
SCENARIOS = Path(__file__).resolve().parents[2] / 'test' / 'scenarios'


def scenario_for(factor: float):
    return load_scenario('paper') if factor == 1.0 else \
        load_scenario(SCENARIOS / f'paper_sensor_{factor:.1f}.yaml')


def smoothed_types(results, filt) -> np.ndarray:
    """(k,) argmax of the fixed-lag marginal of every step: those the steps gave (``results``,
    StepResults) and the last ``fixed_lag`` from the final posterior, as the offline tools
    publish /road/classification_smoothed."""
    smoothed = np.full(len(results), -1)       # (step, marginal probabilities, best's association)
    for step, marginal, _ in [r.smoothed for r in results if r.smoothed is not None] + filt.fixed_lag():
        smoothed[step] = int(np.argmax(marginal))
    return smoothed


def classify(params: dict, drive, seed: int, particles: int, **overrides) -> dict:
    """Misclassified non-clutter steps of each output (module docstring); the noise watch's last
    ratio and alarm steps."""
    filt = RBMCDAFilter.from_params(params, n_particles=particles,
                                    rng=np.random.default_rng(seed), **overrides)
    intake = Intake(filt)
    started = time.perf_counter()
    results = [intake.step(s, y)[0] for s, y in zip(drive.road_stamp_ns, drive.road_values)]
    outputs = {'filtered': np.array([r.road_type for r in results]),
               'best_particle': np.array([r.best_particle_type for r in results]),
               'smoothed': smoothed_types(results, filt), 'retrospective': filt.best_history()}
    road, truth = ~drive.truth_clutter, drive.truth_road_type
    row = {f'misclassified_{name}': int(np.sum(types[road] != truth[road]))
           for name, types in outputs.items()}
    return {**row, 'road_steps': int(road.sum()), 'sensor_noise_ratio': round(intake.noise.ratio, 3),
            'noise_alarm_steps': intake.noise.alarm_steps,
            'seconds': round(time.perf_counter() - started, 2)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--models', default='default,fixed')
    parser.add_argument('--seeds', default='0,1,2,3,4')
    parser.add_argument('--factors', default='1.0,1.3,1.6')
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--set', nargs='*', default=[], metavar='KEY=VALUE',
                        help='parameter overrides for every model (YAML values)')
    args = parser.parse_args(argv)
    params = load_params(default_params_path())
    overrides = {k: yaml.safe_load(v) for k, v in (s.split('=', 1) for s in args.set)}
    seeds = [int(s) for s in args.seeds.split(',')]
    factors = [float(f) for f in args.factors.split(',')]
    models = args.models.split(',')
    totals = {}
    for factor in factors:
        scenario = scenario_for(factor)
        for seed in seeds:
            drive = simulate_drive(scenario, seed=seed)
            for model in models:
                chosen = dict(overrides)
                if model != 'default':
                    chosen['noise_model'] = model
                row = classify(params, drive, seed, args.particles, **chosen)
                print(json.dumps({'model': model, 'noise_factor': factor, 'seed': seed, **row}),
                      flush=True)
                total = totals.setdefault((model, factor), dict.fromkeys(OUTPUTS + ('road_steps',), 0))
                for key in total:
                    total[key] += row[key if key == 'road_steps' else f'misclassified_{key}']
    for model in models:
        name = params['noise_model'] + ' (default)' if model == 'default' else model
        for factor in factors:
            total = totals[(model, factor)]
            print(json.dumps({'summary': name, 'noise_factor': factor, 'seeds': seeds,
                              'overrides': overrides,
                              **{f'misclassified_{k}': total[k] for k in OUTPUTS},
                              'road_steps': total['road_steps'],
                              'smoothed_percent': round(100 * total['smoothed'] / total['road_steps'], 3)}))
        if 1.0 in factors and 1.6 in factors:
            at_1, at_16 = totals[(model, 1.0)], totals[(model, 1.6)]
            print(json.dumps({'goals': name,
                              'filtered_1.6_over_1.0': round(at_16['filtered'] / max(at_1['filtered'], 1), 2),
                              'ratio_at_most_2': at_16['filtered'] <= 2 * at_1['filtered'],
                              'smoothed_1.6_at_most_0.5_percent':
                                  at_16['smoothed'] <= 0.005 * at_16['road_steps']}))


if __name__ == '__main__':
    main()
