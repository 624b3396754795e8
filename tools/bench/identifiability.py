"""Is mu identifiable on a drive? Per visit of a surface: the highest utilisation the
drive reached against the true mu, the valid mu and lower bounds the estimator published there,
and what the fusion can make of a visit without a valid mu (its prior truncated at the best bound).
Not a test; prints one JSON row per visit and writes a figure.

usage: tools/bench/identifiability.py [--seeds 0,1,2,3,4] [--drives paper,calibration,...] [--figure PNG]

Drives as in tools/bench/bench_friction.py: `paper` and `calibration` are the bundled bags' own drives
(scenario and seed of bags/README.md: the same bytes), the rest the scenario files of
test/scenarios with the drive seed = the seed (noisy with its estimator parameters). The estimator
runs on the simulated CAN signals in memory; the utilisation is the hidden truth's
max(|F_x / F_z| front axle, |a_y| / g) / mu, the quantity the estimator's lower bound uses.

Per visit: `utilisation` (highest, fraction of mu), `valid` (valid longitudinal mu whose excitation
middle lies in the visit), `bound` (highest episode lower bound published in the visit, mu >= it),
`bounded_prior_mean` (the fusion's prior for the surface truncated at `bound`: the estimate an
honest fusion gives without a valid mu) and its error against the truth.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'test' / 'scenarios'
BUNDLED = {'paper': 1, 'calibration': 2}          # bags/README.md: --scenario NAME --seed S
DRIVES = ('paper', 'calibration', 'shifted', 'noisy', 'long_changes', 'five_surfaces', 'magic_formula_curves')


def drive_visits(name: str, seed: int) -> list[dict]:
    from friction_fusion.fusion.mixture import truncated_moments
    from friction_fusion.fusion.params import FusionParameters
    from friction_fusion.sim import load_scenario, simulate_drive
    from friction_fusion.sim.drive import chassis_fields
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    from vehicle_dynamics_estimator.params import load_params_file

    if name in BUNDLED:
        scenario, drive_seed = load_scenario(name), BUNDLED[name]
    else:
        scenario, drive_seed = load_scenario(SCENARIOS / f'{name}.yaml'), seed
    estimator_file = SCENARIOS / f'{name}_estimator.yaml'
    params = load_params_file(estimator_file) if estimator_file.exists() else None
    drive = simulate_drive(scenario, seed=drive_seed)
    est = VehicleDynamicsEstimator.from_params(params)
    stamps = drive.chassis_stamp_ns
    valid_mid, bounds = [], []                       # (stamp, mu), (stamp, bound)
    for k in range(stamps.size):
        for out in est.process({**chassis_fields(drive, k), 'stamp_ns': int(stamps[k])}):
            span = (out['excitation_start_ns'], out['excitation_end_ns'])
            if out['mu_valid'] and out['source'] == 0:
                valid_mid.append(((span[0] + span[1]) // 2, out['mu']))
            elif out.get('mu_lower_bound_valid'):
                bounds.append((span[1], out['mu_lower_bound']))
    surface = drive.true_surface
    mu = drive.true_mu
    utilisation = np.maximum(np.abs(drive.true_normalized_force),
                             np.abs(drive.true_lateral_acceleration) / scenario.vehicle.gravity)
    names = dict(zip((int(i) for i in drive.surface_ids), drive.surface_names))
    fusion = FusionParameters()
    priors = {n: (m, v) for n, m, v in zip(fusion.type_names, fusion.prior_mu, fusion.prior_mu_variance)}
    edges = np.concatenate([[0], np.flatnonzero(np.diff(surface)) + 1, [surface.size]])
    rows = []
    for a, b in zip(edges[:-1], edges[1:]):
        t0, t1 = stamps[a], stamps[b - 1]
        inside = [m for s, m in valid_mid if t0 <= s <= t1]
        bound = max([u for s, u in bounds if t0 <= s <= t1], default=0.0)
        true_mu = float(mu[a])
        row = {'drive': name, 'seed': drive_seed, 'surface': names[int(surface[a])], 'mu': true_mu,
               't0': round((t0 - stamps[0]) * 1e-9, 1), 't1': round((t1 - stamps[0]) * 1e-9, 1),
               'utilisation': round(float(np.max(utilisation[a:b])) / true_mu, 3),
               'valid': len(inside), 'valid_mu': [round(m, 3) for m in inside], 'bound': round(bound, 3)}
        if row['surface'] in priors:
            m, v = priors[row['surface']]
            mean, _ = truncated_moments(np.array([m]), np.array([v]), np.array([bound]))
            row['bounded_prior_mean'] = round(float(mean[0]), 3)
            row['bounded_prior_error'] = round(float(mean[0]) - true_mu, 3)
        rows.append(row)
    return rows


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.4))
    valid = np.array([r['valid'] > 0 for r in rows])
    mu = np.array([r['mu'] for r in rows])
    util = np.array([r['utilisation'] for r in rows])
    jitter = np.random.default_rng(0).uniform(-0.012, 0.012, mu.size)
    ax1.scatter(util[~valid], mu[~valid] + jitter[~valid], s=14, facecolors='none', edgecolors='tab:red',
                label='no valid μ in the visit')
    ax1.scatter(util[valid], mu[valid] + jitter[valid], s=14, color='tab:blue', label='≥ 1 valid μ')
    cal = np.array([r['drive'] == 'calibration' for r in rows])
    ax1.scatter(util[cal], mu[cal], s=90, facecolors='none', edgecolors='k', label='bags/calibration')
    ax1.set_xlabel('highest utilisation reached in the visit, fraction of μ')
    ax1.set_ylabel('true μ of the surface')
    ax1.set_xlim(0, 1.0)
    ax1.legend(fontsize=8, loc='upper right')
    ax1.set_title('(a) what the excitation reached, per visit')
    has = np.array(['bounded_prior_mean' in r and r['valid'] == 0 for r in rows])
    bound = np.array([r['bound'] for r in rows])
    est = np.array([r.get('bounded_prior_mean', np.nan) for r in rows])
    ax2.plot([0, 1.4], [0, 1.4], color='0.6', lw=0.8)
    ax2.scatter(mu[has], bound[has], s=14, marker='v', color='tab:green', label='best lower bound μ ≥ u')
    ax2.scatter(mu[has], est[has], s=14, color='tab:orange', label='prior truncated at it (the estimate)')
    ax2.scatter(mu[has & cal], est[has & cal], s=90, facecolors='none', edgecolors='k', label='bags/calibration')
    ax2.set_xlabel('true μ')
    ax2.set_ylabel('μ')
    ax2.legend(fontsize=8, loc='upper left')
    ax2.set_title('(b) visits without a valid μ: bound and estimate')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='0,1,2,3,4')
    parser.add_argument('--drives', default=','.join(DRIVES))
    parser.add_argument('--figure', default=str(ROOT / 'out' / 'identifiability.png'))
    args = parser.parse_args(argv)
    rows = []
    for name in args.drives.split(','):
        if name not in DRIVES:
            print(f'error: unknown drive {name!r} (one of {", ".join(DRIVES)})', file=sys.stderr)
            return 2
        seeds = [0] if name in BUNDLED else [int(s) for s in args.seeds.split(',')]
        for seed in seeds:
            for row in drive_visits(name, seed):
                rows.append(row)
                print(json.dumps(row), flush=True)
    figure(rows, Path(args.figure))
    return 0


if __name__ == '__main__':
    sys.exit(main())
