"""`road_classifier bench`: time one RBMCDA step on a synthetic problem, print one JSON line."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from friction_io.cli import UserError, print_json_line, run_cli

from .rbmcda import RBMCDAFilter


def synthetic_params(n_types: int, dim: int, rng: np.random.Generator) -> dict:
    """T well-spread Gaussian regions in the unit cube of R^d, standard deviation 0.03."""
    means = rng.uniform(0.2, 0.8, size=(n_types, dim))
    covs = np.broadcast_to(np.eye(dim) * 0.03 ** 2, (n_types, dim, dim))
    return {'type_names': [f'type{j + 1}' for j in range(n_types)], 'dimension': dim,
            'region_means': means.ravel().tolist(), 'region_covariances': covs.ravel().tolist(),
            'measurement_volume': 1.0}


def time_steps(filt, measurements) -> np.ndarray:
    """Seconds of each step."""
    out = np.empty(len(measurements))
    clock = time.perf_counter
    for k, y in enumerate(measurements):
        start = clock()
        filt.step(y)
        out[k] = clock() - start
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(prog='road_classifier bench', description=__doc__)
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--steps', type=int, default=2000)
    parser.add_argument('--types', type=int, default=4)
    parser.add_argument('--dim', type=int, default=3)
    parser.add_argument('--noise', choices=('fixed', 'vb-diag', 'vb-full'), default='fixed')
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
    seconds = time_steps(filt, measurements)
    print_json_line({'us_per_step': float(np.median(seconds) * 1e6),
                     'us_per_step_mean': float(seconds.mean() * 1e6),
                     'particles': args.particles, 'steps': args.steps, 'types': args.types,
                     'dim': args.dim, 'noise': args.noise, 'prior': args.prior})


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier bench'))
