"""`road_classifier classify`: run the RBMCDA classifier over the /road/surface messages of a
bag; write /road/classification (the association marginal), /road/particles,
/road/classification_smoothed (the fixed-lag marginal, as the node publishes it; the last
`fixed_lag` measurements from the final posterior) and /road/classification_retrospective (the
final best particle's history), every measurement, to a new bag; print a one-line JSON summary
(log evidence; misclassified non-clutter steps where the bag has /ground_truth/road)."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from friction_io.bag import BagWriter, bag_message_count, read_bag
from friction_io.cli import UserError, print_json_line, progress, run_cli

from .intake import Intake
from .messages import (classification_fields, particle_set_fields, retrospective_fields,
                       smoothed_fields)
from .params import default_params_path, load_params
from .rbmcda import RBMCDAFilter

SURFACE, TRUTH = '/road/surface', '/ground_truth/road'


def build_filter(params_path, seed: int | None, particles: int | None) -> RBMCDAFilter:
    try:
        params = load_params(params_path or default_params_path())
        rng = None if seed is None else np.random.default_rng(seed)
        return RBMCDAFilter.from_params(params, n_particles=particles, rng=rng)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def write_smoothed(writer, result, type_names, lagged, stamps, smoothed: dict) -> None:
    """One /road/classification_smoothed message, stamped like the measurement it classifies."""
    fields = smoothed_fields(result, type_names, lagged)
    smoothed[lagged[0]] = fields['road_type']
    writer.write('/road/classification_smoothed', fields, stamps[lagged[0]])


def main(argv=None):
    parser = argparse.ArgumentParser(prog='road_classifier classify', description=__doc__)
    parser.add_argument('in_bag', help='bag with /road/surface (and optionally /ground_truth/road)')
    parser.add_argument('-o', '--output', required=True, help='output bag (must not exist)')
    parser.add_argument('--params', help='parameter file (default: the bundled config/default.yaml)')
    parser.add_argument('--seed', type=int, help='random seed (default: the file\'s `seed`)')
    parser.add_argument('--particles', type=int, help='number of particles (default: the file\'s)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    args = parser.parse_args(argv)
    if args.particles is not None and args.particles < 1:
        raise UserError('--particles must be at least 1')
    filt = build_filter(args.params, args.seed, args.particles)
    run_id = f'classify-{args.seed if args.seed is not None else "default"}'
    truth, stamps, filtered, best_particle, smoothed = {}, [], [], [], {}
    intake = Intake(filt)
    started = time.perf_counter()
    total = bag_message_count(args.in_bag, [SURFACE, TRUTH])
    with BagWriter(args.output, storage=args.storage) as writer:
        for item in progress(read_bag(args.in_bag, [SURFACE, TRUTH], required=[SURFACE]),
                             total=total, desc='classify'):
            if item.topic == TRUTH:
                truth[item.stamp_ns] = (int(item.msg.road_type), bool(item.msg.clutter))
                continue
            step, _, _ = intake.step(item.stamp_ns, item.msg.values)
            if step is None:
                continue
            result = step   # the last accepted step also carries the regions of the smoothed messages
            stamps.append(item.stamp_ns)
            filtered.append(result.road_type)
            best_particle.append(result.best_particle_type)
            writer.write('/road/classification',
                         classification_fields(result, filt.type_names), item.stamp_ns)
            writer.write('/road/particles', particle_set_fields(result, run_id, filt.type_names), item.stamp_ns)
            if result.smoothed is not None:
                write_smoothed(writer, result, filt.type_names, result.smoothed, stamps, smoothed)
        for lagged in (filt.fixed_lag() if stamps else []):    # the end: the final posterior
            write_smoothed(writer, result, filt.type_names, lagged, stamps, smoothed)
        retrospective = filt.best_history() if stamps else np.zeros(0, dtype=int)
        for stamp, road_type in zip(stamps, retrospective):
            writer.write('/road/classification_retrospective',
                         retrospective_fields(result, filt.type_names, road_type), stamp)
    summary = {'input': str(args.in_bag), 'output': str(args.output), 'classified': len(stamps),
               # numerical failures are listed only when one happened (never seen so far)
               'rejected': {k: v for k, v in intake.rejected.items() if v or k != 'filter_error'},
               'particles': filt.n, 'log_evidence': filt.log_evidence,
               'born_types': list(filt.births.names) if filt.births is not None else [],
               # measurements classified while the clutter watch was in alarm (intake.ClutterWatch)
               'clutter_alarm_steps': intake.clutter.alarm_steps,
               # measurements classified while the noise watch was in alarm (intake.NoiseWatch)
               # and the last measured road-sensor noise over the trained (standard deviation)
               'noise_alarm_steps': intake.noise.alarm_steps,
               'sensor_noise_ratio': round(intake.noise.ratio, 3),
               'seconds': round(time.perf_counter() - started, 3)}
    labelled = [(k, truth[s][0]) for k, s in enumerate(stamps) if s in truth and not truth[s][1]]
    if labelled:
        index = np.array([k for k, _ in labelled])
        real = np.array([t for _, t in labelled])
        smoothed_types = np.array([smoothed[k] for k in range(len(stamps))])
        summary.update(labelled_road_steps=len(labelled),
                       misclassified_filtered=int(np.sum(np.array(filtered)[index] != real)),
                       misclassified_smoothed=int(np.sum(smoothed_types[index] != real)),
                       misclassified_retrospective=int(np.sum(retrospective[index] != real)),
                       misclassified_best_particle=int(np.sum(np.array(best_particle)[index] != real)))
    print_json_line(summary)


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier classify'))
