"""Where the road classifier's step cost goes (a benchmark: it prints figures, it asserts nothing).

    python tools/bench/classifier_step_cost.py [--particles 100] [--repeat 3]

``road_classifier bench``'s synthetic drive (4 types, d = 3, `fixed` noise, Gamma prior, 2000
steps, seed 0) with the model's parts switched on one after the other: births off, random-walk
regions and no common mode (the model of a0d5c50), then births, each region's mean reversion and
the common-mode gain (today's defaults). One JSON line per configuration: the least over
``--repeat`` runs of the median step time in microseconds. The configurations are run in turn,
``--repeat`` times over, so that a drift in the machine's load reaches them all alike. Run it
with another checkout's src/road_classifier first on PYTHONPATH to measure that revision.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from road_classifier import bench
from road_classifier.rbmcda import RBMCDAFilter

CONFIGURATIONS = [
    ('births off, random-walk regions, no common mode',
     {'birth_probability': 0.0, 'region_reversion_time': 0.0, 'common_mode': False}),
    ('+ births', {'region_reversion_time': 0.0, 'common_mode': False}),
    ('+ mean reversion', {'common_mode': False}),
    ('+ common mode (defaults)', {}),
]


def median_step(particles: int, overrides: dict) -> float:
    """Median µs per step of bench's drive with ``overrides`` of the parameters."""
    rng = np.random.default_rng(0)
    params = bench.synthetic_params(4, 3, rng)
    filt = RBMCDAFilter.from_params(params, n_particles=particles, rng=rng, noise_model='fixed',
                                    prior='gamma', keep_history=False, **overrides)
    means = np.asarray(params['region_means']).reshape(4, 3)
    steps = 2000
    truth = (np.arange(steps) // 100) % 4
    values = means[truth] + rng.normal(0.0, 0.03, size=(steps, 3))
    clutter = rng.random(steps) < 0.02
    values[clutter] = rng.uniform(0.0, 1.0, size=(int(clutter.sum()), 3))
    seconds, _ = bench.time_steps(filt, values)
    return float(np.median(seconds) * 1e6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    best = {name: float('inf') for name, _ in CONFIGURATIONS}
    for _ in range(args.repeat):
        for name, overrides in CONFIGURATIONS:
            best[name] = min(best[name], median_step(args.particles, overrides))
    for name, _ in CONFIGURATIONS:
        print(json.dumps({'configuration': name, 'particles': args.particles,
                          'us_per_step': round(best[name], 1)}))


if __name__ == '__main__':
    main()
