"""The floor under the classifier's errors on a noisier sensor: what the true model
itself gets wrong.

On the drives of tools/bench/sensor_noise.py (paper-like, sensor noise 1.0x / 1.3x / 1.6x the
calibration's, seeds 0-4) three classifiers that are *given* the simulator's truth:

- ``bayes_point``: each measurement on its own, y -> argmax_j N(y; mu_j(k), s^2 Sigma_j), the
  true region means (drift included, step by step) and the true covariances scaled by the
  sensor's factor s: the overlap of the regions;
- ``bayes_filtered`` / ``bayes_smoothed``: the exact forward (forward-backward) recursion of a
  hidden Markov road with the same true regions, 2 % clutter uniform over the simulator's box,
  and a road that stays with probability 1 - 1/1250 per step (one change per 62.5 s, the drive's
  segment length) and otherwise moves to any other type: the Bayes-optimal causal (resp.
  offline) decision, p(type j, not clutter | y), the floor of ``filtered`` (resp. ``smoothed``)
  in sensor_noise.py for any classifier that does not know the segment plan;
- ``oracle_filter``: the RBMCDA filter itself (100 particles, the bundled prior and clutter),
  ``noise_model: fixed`` with the true scaled covariances and the true initial means: what the
  filter gets wrong when its noise is exactly right: ``oracle_filtered`` (its marginal argmax),
  ``oracle_smoothed`` (its fixed-lag marginal, the last ``fixed_lag`` steps from the final
  posterior) and ``oracle_retrospective`` (the final best particle's history).

Misclassified non-clutter steps, total over the seeds, one JSON line per factor.

usage: tools/bench/sensor_floor.py [--seeds 0,1,2,3,4] [--factors 1.0,1.3,1.6] [--no-oracle]
Run in the built environment (`source tools/env.sh`).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

import numpy as np
from scipy.special import logsumexp

import friction_fusion.sim.road_sensor as road_sensor
from friction_fusion.sim import simulate_drive
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sensor_noise import scenario_for, smoothed_types  # noqa: E402

STAY = 1.0 - 1.0 / 1250.0


def drive_with_drift(scenario, seed):
    """The simulated drive and the (T, m, d) drift offsets of every surface's region mean."""
    captured = []
    original = road_sensor.region_drift

    def recording(*args):
        captured.append(original(*args))
        return captured[-1]
    road_sensor.region_drift = recording
    try:
        drive = simulate_drive(scenario, seed=seed)
    finally:
        road_sensor.region_drift = original
    return drive, captured[-1]


def true_log_densities(scenario, drive, drift):
    """(m, T) log N(y_k; mu_j + drift_j(k), s^2 Sigma_j) for every surface j (one mode each)."""
    s = scenario.road_sensor.noise_scale
    y = drive.road_values
    out = np.empty((len(y), len(scenario.surfaces)))
    for j, surface in enumerate(scenario.surfaces):
        region = surface.region
        if len(region.weights) != 1:
            raise SystemExit('sensor_floor: one mode per surface only')
        L = np.linalg.cholesky(s * s * region.covariances[0])
        z = np.linalg.solve(L, (y - region.means[0] - drift[j]).T)
        out[:, j] = -0.5 * np.sum(z * z, axis=0) - np.log(np.diag(L)).sum() \
            - 0.5 * y.shape[1] * np.log(2 * np.pi)
    return out


def hmm_decisions(log_dens, log_clutter, p_c):
    """Filtered and smoothed argmax_j p(type j, not clutter | y) of the Markov road."""
    m, T = log_dens.shape
    A = np.full((T, T), (1.0 - STAY) / (T - 1))
    np.fill_diagonal(A, STAY)
    log_A = np.log(A)
    log_road = np.log1p(-p_c) + log_dens                            # (m, T)
    log_emit = np.logaddexp(log_road, log_clutter)                  # y | type j
    log_pred = np.empty((m, T))
    log_alpha = np.full(T, -np.log(T))
    for k in range(m):
        log_pred[k] = log_alpha if k == 0 else logsumexp(log_alpha[:, None] + log_A, axis=0)
        a = log_pred[k] + log_emit[k]
        log_alpha = a - logsumexp(a)
    log_beta = np.zeros((m, T))
    for k in range(m - 2, -1, -1):
        b = logsumexp(log_A + (log_emit[k + 1] + log_beta[k + 1])[None, :], axis=1)
        log_beta[k] = b - b.max()
    filtered = np.argmax(log_pred + log_road, axis=1)
    smoothed = np.argmax(log_pred + log_road + log_beta, axis=1)
    return filtered, smoothed


def oracle_filter(params, scenario, drive, seed):
    s = scenario.road_sensor.noise_scale
    surfaces = {sf.id: sf for sf in scenario.surfaces}
    names = params['type_names']
    ids = {sf.name: sf.id for sf in scenario.surfaces}
    true = [surfaces[ids[name]].region for name in names]
    filt = RBMCDAFilter.from_params(
        params, n_particles=100, rng=np.random.default_rng(seed), noise_model='fixed',
        region_means=np.concatenate([r.means[0] for r in true]).tolist(),
        region_covariances=np.concatenate([(s * s * r.covariances[0]).ravel() for r in true]).tolist())
    results = [filt.step(y) for y in drive.road_values]
    smoothed = smoothed_types(results, filt)
    type_ids = np.array([0] + [ids[name] for name in names])
    return {'oracle_filtered': type_ids[[r.road_type for r in results]],
            'oracle_smoothed': type_ids[smoothed],
            'oracle_retrospective': type_ids[filt.best_history()]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seeds', default='0,1,2,3,4')
    parser.add_argument('--factors', default='1.0,1.3,1.6')
    parser.add_argument('--no-oracle', action='store_true', help='skip the RBMCDA oracle (slow)')
    args = parser.parse_args(argv)
    params = load_params(default_params_path())
    for factor in [float(f) for f in args.factors.split(',')]:
        scenario = scenario_for(factor)
        total = {}
        for seed in [int(s) for s in args.seeds.split(',')]:
            drive, drift = drive_with_drift(scenario, seed)
            road, truth = ~drive.truth_clutter, drive.truth_road_type
            ids = np.array([sf.id for sf in scenario.surfaces])
            low, high = drive.clutter_low, drive.clutter_high
            p_c = scenario.road_sensor.clutter_rate
            log_clutter = np.log(p_c) - np.log(np.prod(high - low))
            log_dens = true_log_densities(scenario, drive, drift)
            filtered, smoothed = hmm_decisions(log_dens, log_clutter, p_c)
            decisions = {'bayes_point': ids[np.argmax(log_dens, axis=1)],
                         'bayes_filtered': ids[filtered], 'bayes_smoothed': ids[smoothed]}
            if not args.no_oracle:
                decisions.update(oracle_filter(params, scenario, drive, seed))
            row = {name: int(np.sum(d[road] != truth[road])) for name, d in decisions.items()}
            row['road_steps'] = int(road.sum())
            print(json.dumps({'noise_factor': factor, 'seed': seed, **row}), flush=True)
            for key, value in row.items():
                total[key] = total.get(key, 0) + value
        print(json.dumps({'summary': 'floor', 'noise_factor': factor, 'seeds': args.seeds, **total}),
              flush=True)


if __name__ == '__main__':
    main()
