"""CPU of the road classifier's per-measurement step: one JSON line (src/road_classifier/README.md
"Step cost").

Runs the classifier as the node does (``Intake.step``: stamp and value checks, the RBMCDA step,
the clutter and noise watches; ``keep_history=False``) over the /road/surface messages of a bag,
decoded beforehand, and times every step with the thread's CPU clock (``time.thread_time``).
Prints the median, p90, p99 and mean per step in microseconds, the same over the steps that
resampled, and the number of steps. Every pass is the same seeded run; ``--repeat`` runs it again
and keeps, per step, the least of the passes.

``--against DIR`` times another revision's package directory (the ``road_classifier`` folder of a
checkout, e.g. ``git archive``'d) in the same process, the two filters stepping the same
measurements alternately, so that a machine whose load drifts slows both alike; the line then
holds both summaries, the ratio of the medians (this / against) and whether every step's
outputs (every StepResult field, rejections included) are the same bit for bit, else the first
step that differs and its fields. ``--set KEY=VALUE`` overrides a parameter (YAML value).

    python tools/bench/classifier_step.py --params PARAMS.yaml [--bag BAG] [--particles N]
        [--repeat K] [--against DIR] [--set noise_model=vb-full ...]
"""
import argparse
import gc
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from friction_io.bag import read_bag

from revisions import load_revision, same_bits, step_summary   # tools/bench/revisions.py

ROOT = Path(__file__).resolve().parents[2]


def road_measurements(bag: str) -> list:
    """(stamp ns, values (d,)) of every /road/surface message of the bag."""
    return [(item.stamp_ns, np.asarray(item.msg.values, dtype=float))
            for item in read_bag(bag, ['/road/surface'], required=['/road/surface'])]


def time_steps(packages: dict, params_path: str, overrides: dict, particles: int, seed: int,
               measurements: list) -> tuple:
    """One pass: ({label: (CPU seconds of each accepted step, whether it resampled)}, the first
    (step, differing fields) between the packages' outputs or None), the packages stepping
    each measurement in turn (the first one alternating)."""
    intakes = {}
    for label, (intake, params, rbmcda) in packages.items():
        filt = rbmcda.RBMCDAFilter.from_params(params.load_params(params_path),
                                               n_particles=particles,
                                               rng=np.random.default_rng(seed),
                                               keep_history=False, **overrides)
        intakes[label] = intake.Intake(filt)
    times = {label: [] for label in packages}
    resampled = {label: [] for label in packages}
    order = list(packages)
    clock = time.thread_time
    difference = None
    gc.collect()
    for k, (stamp, values) in enumerate(measurements):
        outputs = {}
        for label in (order if k % 2 == 0 else order[::-1]):
            start = clock()
            outputs[label] = result, _, _ = intakes[label].step(stamp, values)
            elapsed = clock() - start
            if result is not None:
                times[label].append(elapsed)
                resampled[label].append(result.resampled)
        if len(outputs) == 2 and difference is None:
            fields = output_differences(*outputs.values())
            if fields:
                difference = (k, fields)
    return ({label: (np.array(times[label]), np.array(resampled[label], dtype=bool))
             for label in packages}, difference)


def output_differences(first: tuple, second: tuple) -> list:
    """Names of what differs between two Intake.step outputs (StepResult fields)."""
    (a, *rejected_a), (b, *rejected_b) = first, second
    if a is None or b is None:
        return [] if a is b and rejected_a == rejected_b else ['rejection']
    return [name for name in a.__dataclass_fields__
            if not same_bits(getattr(a, name), getattr(b, name))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params', default=str(ROOT / 'src/road_classifier/config/default.yaml'),
                        help='parameter file (default: the bundled config/default.yaml)')
    parser.add_argument('--bag', default=str(ROOT / 'bags' / 'calibration'))
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--repeat', type=int, default=1,
                        help='passes over the bag; per step the least CPU of them')
    parser.add_argument('--against', help="another revision's road_classifier package directory")
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='a parameter override (repeatable), e.g. noise_model=vb-full')
    args = parser.parse_args()
    if args.particles < 1 or args.repeat < 1:
        parser.error('--particles and --repeat must be at least 1')
    if not all('=' in item for item in args.set):
        parser.error('--set takes KEY=VALUE')
    overrides = {key: yaml.safe_load(value)
                 for key, value in (item.split('=', 1) for item in args.set)}
    measurements = road_measurements(args.bag)
    with tempfile.TemporaryDirectory(prefix='classifier_step_') as scratch:
        modules = ('intake', 'params', 'rbmcda')
        packages = {'this': load_revision('road_classifier', None, 'road_classifier', Path(scratch), modules)}
        if args.against:
            packages['against'] = load_revision('road_classifier', args.against, 'road_classifier_against',
                                                Path(scratch), modules)
        runs = [time_steps(packages, args.params, overrides, args.particles, args.seed,
                           measurements) for _ in range(args.repeat)]
    passes = [times for times, _ in runs]
    line = {'bag': args.bag, 'params': args.params, 'overrides': overrides,
            'particles': args.particles, 'repeat': args.repeat}
    for label in packages:
        seconds = np.min([run[label][0] for run in passes], axis=0)
        resampled = passes[0][label][1]
        line[label] = {'steps': len(seconds), **step_summary(seconds),
                       'resampling_steps': int(resampled.sum()),
                       'resampling': step_summary(seconds[resampled])}
    if args.against:
        line['ratio_median'] = round(line['this']['median_us'] / line['against']['median_us'], 3)
        difference = runs[0][1]
        line['identical_outputs'] = difference is None
        if difference is not None:
            line['first_difference'] = {'step': difference[0], 'fields': difference[1]}
    print(json.dumps(line), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
