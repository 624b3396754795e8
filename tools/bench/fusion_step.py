"""CPU of the fusion's road step: one JSON line (src/friction_fusion/README.md "Step cost").

Runs :class:`friction_fusion.fusion.FusionPipeline` as the fusion node does over the streams of a
bag: the estimator and classifier cores run once beforehand, in process, as ``friction_fusion
offline`` chains them (the same parameters, the ``--params`` file's sections), and their
/friction/tyre and /road/particles fields are carried as the composed graph hands them to the
fusion node (``friction_io.convert.carried_fields``: the dict a consumer reads from the message).
Every ``add_particles`` call (the particle-set checks, the stamp aligner, the mirror's step and
the estimate) is timed with the thread's CPU clock (``time.thread_time``); the line holds the
median, p90, p99 and mean per road step in microseconds, the number of steps, and the CPU of all
``add_tyre`` calls per road step. ``--repeat`` runs the streams again and keeps, per step, the
least of the passes.

``--against DIR`` runs another revision's package directory (the ``friction_fusion`` folder of a
checkout, e.g. ``git archive``'d) in the same process, the two pipelines taking each message in
turn (the first one alternating by road step), so that a machine whose load drifts slows both
alike; the line then holds both summaries, the ratio of the medians (this / against) and the
check of the outputs: every field of every estimate, and the counters at the end, the same bit
for bit (``identical_outputs``), else per differing field the number of estimates it differs in
and its largest relative difference (``differences``).

    python tools/bench/fusion_step.py [--params PARAMS.yaml] [--bag BAG] [--particles N]
        [--seed S] [--repeat K] [--against DIR]
"""
import argparse
import dataclasses
import gc
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from revisions import load_revision, relative_difference, same_bits, step_summary   # tools/bench/revisions.py

ROOT = Path(__file__).resolve().parents[2]


def streams(bag: str, params: str | None, seed: int | None, particles: int | None) -> tuple:
    """(the fusion's parameters, [(kind 'tyre' or 'particles', fields)] in the order the fusion
    receives them): the offline chain's estimator and classifier over ``bag``."""
    from friction_fusion.offline.pipeline import CHASSIS, ROAD, build_cores, load_inputs
    from friction_io.convert import carried_fields
    from friction_msgs.msg import ParticleSet, TyreFrictionMeasurement
    from road_classifier.intake import Intake
    from road_classifier.messages import particle_set_fields

    estimator, classifier, pipeline, _, seed = build_cores(params, seed, particles)
    intake = Intake(classifier)
    run_id = f'offline-seed{seed}'
    events = []
    for stamp_ns, _, topic, fields, _ in load_inputs(bag):
        if topic == CHASSIS:
            try:
                outputs = estimator.process(fields)
            except ValueError:
                continue
            events += [('tyre', carried_fields(TyreFrictionMeasurement, out, out['stamp_ns']))
                       for out in outputs]
        elif topic == ROAD:
            result, _, _ = intake.step(stamp_ns, fields['values'])
            if result is not None:
                particle_set = particle_set_fields(result, run_id, classifier.type_names)
                events.append(('particles', carried_fields(ParticleSet, particle_set, stamp_ns)))
    return pipeline.params, events


class Comparison:
    """Per field: the number of outputs it differs in and the largest relative difference."""

    def __init__(self):
        self.differing: dict[str, dict] = {}

    def add(self, name: str, a, b) -> None:
        if same_bits(a, b):
            return
        entry = self.differing.setdefault(name, {'outputs': 0, 'largest_relative': 0.0})
        entry['outputs'] += 1
        try:
            difference = relative_difference(a, b)
        except (TypeError, ValueError):
            difference = float('inf')                  # not numbers: names, flags of other types
        entry['largest_relative'] = max(entry['largest_relative'], difference)

    def estimates(self, first: list, second: list) -> None:
        if len(first) != len(second):
            self.add('estimate_count', len(first), len(second))
        for a, b in zip(first, second):
            for name in sorted(a.keys() | b.keys()):
                self.add(name, a.get(name), b.get(name))


def run_pass(packages: dict, params, events: list, comparison: Comparison | None) -> dict:
    """One pass over the events: {label: (CPU seconds of each add_particles call, CPU seconds
    of all add_tyre calls)}; the outputs compared into ``comparison`` when given."""
    pipelines = {label: fusion.FusionPipeline(fusion.FusionParameters.from_dict(dataclasses.asdict(params)))
                 for label, fusion in packages.items()}
    step_seconds = {label: [] for label in packages}
    tyre_seconds = dict.fromkeys(packages, 0.0)
    order = list(packages)
    clock = time.thread_time
    steps = 0
    gc.collect()
    for kind, fields in events:
        outputs = {}
        for label in (order if steps % 2 == 0 else order[::-1]):
            pipeline = pipelines[label]
            call = pipeline.add_tyre if kind == 'tyre' else pipeline.add_particles
            start = clock()
            outputs[label] = call(fields)
            elapsed = clock() - start
            if kind == 'tyre':
                tyre_seconds[label] += elapsed
            else:
                step_seconds[label].append(elapsed)
        steps += kind == 'particles'
        if comparison is not None:
            comparison.estimates(*outputs.values())
    finals = {label: (pipeline.flush(), pipeline.counters()) for label, pipeline in pipelines.items()}
    if comparison is not None:
        (estimates_a, counters_a), (estimates_b, counters_b) = finals.values()
        comparison.estimates(estimates_a, estimates_b)
        comparison.add('counters', counters_a, counters_b)
    return {label: (np.array(step_seconds[label]), tyre_seconds[label]) for label in packages}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params', help='parameter file with estimator_node / classifier_node / '
                                         'fusion_node sections, as `friction_fusion offline --params`')
    parser.add_argument('--bag', default=str(ROOT / 'bags' / 'calibration'))
    parser.add_argument('--particles', type=int, default=None,
                        help='classifier particles (default: the classifier parameter, 100)')
    parser.add_argument('--seed', type=int, default=None, help="the classifier's seed (default: its parameter)")
    parser.add_argument('--repeat', type=int, default=1,
                        help='passes over the streams; per step the least CPU of them')
    parser.add_argument('--against', help="another revision's friction_fusion package directory")
    args = parser.parse_args()
    if (args.particles is not None and args.particles < 1) or args.repeat < 1:
        parser.error('--particles and --repeat must be at least 1')
    if args.against and not (Path(args.against) / 'fusion' / '__init__.py').is_file():
        parser.error(f'--against {args.against}: not a friction_fusion package directory (no fusion/__init__.py)')
    from friction_io.cli import UserError
    try:
        params, events = streams(args.bag, args.params, args.seed, args.particles)
    except UserError as exc:
        parser.error(str(exc))
    comparison = Comparison() if args.against else None
    with tempfile.TemporaryDirectory(prefix='fusion_step_') as scratch:
        packages = {'this': load_revision('friction_fusion', None, 'friction_fusion', Path(scratch), ('fusion',))[0]}
        if args.against:
            packages['against'] = load_revision('friction_fusion', args.against, 'friction_fusion_against',
                                                Path(scratch), ('fusion',))[0]
        passes = [run_pass(packages, params, events, comparison if k == 0 else None)
                  for k in range(args.repeat)]
    line = {'bag': args.bag, 'params': args.params, 'particles': args.particles, 'repeat': args.repeat,
            'tyre_messages': sum(kind == 'tyre' for kind, _ in events)}
    for label in packages:
        seconds = np.min([run[label][0] for run in passes], axis=0)
        tyre = min(run[label][1] for run in passes)
        line[label] = {'steps': len(seconds), **step_summary(seconds),
                       'add_tyre_us_per_step': round(1e6 * tyre / max(len(seconds), 1), 1)}
    if args.against:
        line['ratio_median'] = round(line['this']['median_us'] / line['against']['median_us'], 3)
        line['ratio_mean'] = round(line['this']['mean_us'] / line['against']['mean_us'], 3)
        line['identical_outputs'] = not comparison.differing
        if comparison.differing:
            line['differences'] = comparison.differing
    print(json.dumps(line), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
