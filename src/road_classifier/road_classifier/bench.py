"""`road_classifier bench`: time one RBMCDA step on a synthetic problem, print one JSON line.

The synthetic drive is like the paper's: T regions of standard deviation 0.03, the second 1.5
standard deviations from the first (as dry and wet tarmac overlap), 2 % clutter uniform over the
unit cube, each type driven for 100 steps in turn, so that the weights degenerate now and then
and the filter resamples (the paper drive resamples on 0.9 % of its steps at 100 particles); the
line gives the fraction of steps that resampled and their median time."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from friction_io.cli import UserError, print_json_line, run_cli

from .rbmcda import RBMCDAFilter


def synthetic_params(n_types: int, dim: int, rng: np.random.Generator) -> dict:
    """T Gaussian regions in the unit cube of R^d, standard deviation 0.03, the second one
    overlapping the first (1.5 standard deviations apart)."""
    means = rng.uniform(0.2, 0.8, size=(n_types, dim))
    if n_types > 1:
        means[1] = means[0] + 1.5 * 0.03 / np.sqrt(dim)
    covs = np.broadcast_to(np.eye(dim) * 0.03 ** 2, (n_types, dim, dim))
    return {'type_names': [f'type{j + 1}' for j in range(n_types)], 'dimension': dim,
            'region_means': means.ravel().tolist(), 'region_covariances': covs.ravel().tolist(),
            'measurement_volume': 1.0}


def time_steps(filt, measurements) -> tuple[np.ndarray, np.ndarray]:
    """Seconds of each step, and whether it resampled."""
    out = np.empty(len(measurements))
    resampled = np.zeros(len(measurements), dtype=bool)
    clock = time.perf_counter
    for k, y in enumerate(measurements):
        start = clock()
        result = filt.step(y)
        out[k] = clock() - start
        resampled[k] = result.resampled
    return out, resampled


def main(argv=None):
    parser = argparse.ArgumentParser(prog='road_classifier bench', description=__doc__)
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--steps', type=int, default=2000)
    parser.add_argument('--types', type=int, default=4)
    parser.add_argument('--dim', type=int, default=3)
    parser.add_argument('--noise', choices=('fixed', 'vb-diag', 'vb-full', 'fixed+scale', 'vb-full+scale'), default='fixed')
    parser.add_argument('--prior', choices=('uniform', 'gamma', 'markov'), default='gamma')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    if args.particles < 1 or args.steps < 1 or args.types < 1 or args.dim < 1:
        raise UserError('--particles, --steps, --types and --dim must be positive')
    rng = np.random.default_rng(args.seed)
    params = synthetic_params(args.types, args.dim, rng)
    filt = RBMCDAFilter.from_params(params, n_particles=args.particles, rng=rng,
                                    noise_model=args.noise, prior=args.prior,
                                    keep_history=False)
    means = np.asarray(params['region_means']).reshape(args.types, args.dim)
    truth = (np.arange(args.steps) // 100) % args.types
    measurements = means[truth] + rng.normal(0.0, 0.03, size=(args.steps, args.dim))
    clutter = rng.random(args.steps) < 0.02
    measurements[clutter] = rng.uniform(0.0, 1.0, size=(int(clutter.sum()), args.dim))
    seconds, resampled = time_steps(filt, measurements)
    print_json_line({'us_per_step': float(np.median(seconds) * 1e6),
                     'us_per_step_mean': float(seconds.mean() * 1e6),
                     'resampled_fraction': float(resampled.mean()),
                     'us_per_resampling_step': float(np.median(seconds[resampled]) * 1e6)
                     if resampled.any() else None,
                     'particles': args.particles, 'steps': args.steps, 'types': args.types,
                     'dim': args.dim, 'noise': args.noise, 'prior': args.prior})


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier bench'))
