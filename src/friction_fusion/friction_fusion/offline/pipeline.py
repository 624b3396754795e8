"""``friction_fusion offline IN_BAG -o OUT [--outputs tables|bag|bag:TOPIC,...] [--params FILE]
[--seed S] [--particles N] [--storage mcap|sqlite3] [--jobs 1|2]``: the three cores chained over a
bag, as the live graph runs them.

The input's /vehicle/chassis and /road/surface are processed in stamp order: the estimator core
turns each chassis sample into TyreFrictionMeasurements, the classifier core each road sample
into a RoadClassification and a ParticleSet (through road_classifier.messages, as its node),
and :class:`~.fusion.FusionPipeline` (the very object the fusion node runs) both into
FrictionEstimates. With ``--jobs 2`` (the default on two cores) the estimator runs ahead in a
process of its own (:mod:`.estimator_process`): its outputs depend on the chassis samples alone,
and they reach the fusion in the same order. Written: /friction/tyre, /road/classification (association marginal),
/road/particles, /friction/estimate, /road/classification_smoothed (the fixed-lag marginal, as
the classifier node publishes it; the last `fixed_lag` measurements from the final posterior),
/road/classification_retrospective (the final best particle's history, the paper's figure) and a
copy of /ground_truth/road (``--outputs bag``, the default; ``bag:TOPIC,...`` writes those topics
only), and with ``--outputs tables`` the Parquet tables of :mod:`.tables` under OUT/tables/
(docs/tables.md). What is written changes nothing the cores compute. One JSON line on stdout
summarises counts, timings, the classifier's log evidence and, where the bag has truth,
classification and friction errors.

``--params FILE`` may hold a section per node, in the ROS 2 parameter-file layout::

    estimator_node:   {ros__parameters: {...}}   # vehicle_dynamics_estimator parameters
    classifier_node:  {ros__parameters: {...}}   # over road_classifier's config/default.yaml
    fusion_node:      {ros__parameters: {...}}   # over friction_fusion's config/fusion.yaml

Sections of other nodes are ignored, and so are node-only keys the cores do not know (listed in
the summary as ``ignored_parameters``).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from friction_io.bag import BagWriter, read_bag
from friction_io.cli import UserError, print_json_line, progress, run_cli
from friction_io.params import read_parameter_document

from ..fusion import FusionParameters, FusionPipeline
from ..fusion.params import node_section
from . import estimator_process
from .estimator_process import EstimatorProcess, EstimatorProcessError
from .outputs import BAG_TOPICS, NoBag, OutputSpec, TopicFilter, parse_outputs
from .tables import DriveTables, partition

CHASSIS, ROAD, TRUTH = '/vehicle/chassis', '/road/surface', '/ground_truth/road'


def package_config(package: str, name: str) -> Path:
    """A package's installed config file, or the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(package)) / 'config' / name
        if path.exists():
            return path
    except Exception:  # noqa: BLE001 - not installed
        pass
    return Path(__file__).resolve().parents[3] / package / 'config' / name


def read_yaml(path: Path) -> dict:
    """A parameter-file document; UserError (one line) when it cannot be read."""
    try:
        return read_parameter_document(path)
    except ValueError as exc:
        raise UserError(str(exc).splitlines()[0]) from None


def fusion_parameters(section: dict) -> FusionParameters:
    """The fusion's parameters: config/fusion.yaml's fusion_node section with ``section`` (a
    parameter file's, see :func:`~.fusion.params.node_section`) over it; ValueError names a bad one."""
    values = node_section(read_parameter_document(package_config('friction_fusion', 'fusion.yaml')),
                          'fusion_node')
    values.update(section)
    return FusionParameters.from_dict(values)


def build_cores(params_path, seed: int | None, particles: int | None, type_quantiles: bool = True):
    """(estimator, classifier, fusion pipeline, ignored keys, classifier seed) from the defaults,
    the --params file and the command line; ``type_quantiles`` False: the pipeline's estimates
    carry no per-type lower quantiles (:class:`~.fusion.FrictionFusion`), for a run that writes
    no /friction/estimate."""
    from road_classifier.params import ALL_KEYS, read_parameter_file
    from road_classifier.rbmcda import RBMCDAFilter
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    from vehicle_dynamics_estimator.params import PARAMETERS

    from friction_io.params import node_parameters
    try:
        document = read_yaml(params_path) if params_path else {}
        # each core gets the /** keys it declares, as each node does, then its own section
        sections = {'estimator_node': node_parameters(document, 'estimator_node', known=set(PARAMETERS)),
                    'classifier_node': node_parameters(document, 'classifier_node', known=set(ALL_KEYS)),
                    'fusion_node': node_section(document, 'fusion_node')}
    except ValueError as exc:
        raise UserError(f'{params_path}: {exc}') from None
    ignored = []

    estimator_values = sections['estimator_node']
    ignored += [f'estimator_node.{k}' for k in estimator_values if k not in PARAMETERS]
    try:
        estimator = VehicleDynamicsEstimator.from_params(
            {k: v for k, v in estimator_values.items() if k in PARAMETERS})
    except ValueError as exc:
        raise UserError(f'estimator parameters: {exc}') from None

    classifier_default = package_config('road_classifier', 'default.yaml')
    try:
        classifier_values = dict(read_parameter_file(classifier_default))
    except ValueError as exc:
        raise UserError(f'classifier defaults: {exc}') from None
    ignored += [f'classifier_node.{k}' for k in sections['classifier_node'] if k not in ALL_KEYS]
    classifier_values.update({k: v for k, v in sections['classifier_node'].items() if k in ALL_KEYS})
    if seed is not None:
        classifier_values['seed'] = seed
    try:
        # the classifier seeds its generator from its `seed` parameter, as its node does
        classifier = RBMCDAFilter.from_params(classifier_values, n_particles=particles)
    except ValueError as exc:
        raise UserError(f'classifier parameters: {exc}') from None

    try:
        fusion_params = fusion_parameters(sections['fusion_node'])
    except ValueError as exc:
        raise UserError(f'fusion parameters: {exc}') from None
    if list(fusion_params.type_names) != list(classifier.type_names):
        raise UserError(f'fusion road types ({", ".join(fusion_params.type_names)}) differ from the '
                        f'classifier\'s ({", ".join(classifier.type_names)}): set fusion_node type_names '
                        f'(`road_classifier train` writes a matching fusion_node section)')
    return (estimator, classifier, FusionPipeline(fusion_params, type_quantiles), ignored,
            classifier_values.get('seed', 0))


def load_inputs(path):
    """Chassis, road and truth messages as (stamp_ns, bag order, topic, fields, message) in stamp order."""
    events = []
    for order, message in enumerate(read_bag(path, (CHASSIS, ROAD, TRUTH), required=(CHASSIS, ROAD),
                                             fields=True)):
        if message.stamp_ns is None:
            continue
        events.append((message.stamp_ns, order, message.topic, message.msg, message))
    events.sort()      # by (stamp, bag order): the order is unique, nothing further is compared
    return events


def open_outputs(out, outputs: OutputSpec, storage: str):
    """The bag writer of a run (a stand-in without a bag, one dropping unwanted topics)."""
    if not outputs.bag:
        return NoBag()
    writer = BagWriter(out, storage=storage)
    return writer if outputs.bag_topics == frozenset(BAG_TOPICS) else TopicFilter(writer, outputs.bag_topics)


def run_offline(in_bag, out_bag, params_path=None, seed: int | None = None, particles: int | None = None,
                storage: str = 'mcap', show_progress: bool | None = None, save_model=None,
                outputs: OutputSpec | None = None, tables_at: tuple | None = None,
                evaluation: bool = False, jobs: int = 1) -> dict:
    """Run the chained cores over ``in_bag``; returns the summary dict.

    ``outputs`` (default: the whole bag) says what is written: the bag is ``out_bag``; the tables
    go under ``out_bag/tables`` (partition ``drive=NAME`` of the input's directory name) unless
    ``tables_at`` = (tables root, partition) says where. Without a bag, ``out_bag`` is created
    for the tables and must not exist. ``evaluation``: the summary gets ``evaluation``, the
    figures ``evaluate`` would read from the bag, computed from the run itself. ``jobs`` 2: the
    estimator runs ahead in a process of its own (:mod:`.estimator_process`; same outputs)."""
    started = time.perf_counter()
    from road_classifier import type_evidence
    from road_classifier.intake import Intake
    from road_classifier.messages import (classification_fields, particle_set_fields,
                                          retrospective_fields, smoothed_fields)
    outputs = outputs or OutputSpec(bag_topics=frozenset(BAG_TOPICS))
    estimator, classifier, pipeline, ignored, seed = build_cores(
        params_path, seed, particles, type_quantiles=outputs.writes('/friction/estimate'))
    type_names = list(pipeline.params.type_names)
    tables_root, part = tables_at or (Path(out_bag) / 'tables', partition(Path(in_bag).resolve().name))
    if outputs.tables and not outputs.bag and tables_at is None:
        if Path(out_bag).exists():
            raise UserError(f'output {out_bag} exists; remove it or choose another name')
        if not Path(out_bag).resolve().parent.exists():
            raise UserError(f'output directory {Path(out_bag).parent} does not exist')
    if jobs not in (1, 2):
        raise UserError(f'--jobs {jobs}: 1 (one process) or 2 (the estimator in a process of its own)')
    events = load_inputs(in_bag)
    loaded = time.perf_counter()
    ahead = None
    if jobs == 2:
        ahead = EstimatorProcess(estimator, [fields for _, _, topic, fields, _ in events if topic == CHASSIS])
    seconds = {'estimator': 0.0, 'classifier': 0.0, 'fusion': 0.0}
    counts = {'chassis': 0, 'road': 0, 'truth': 0, 'road_rejected': 0, 'chassis_rejected': 0}
    run_id = f'offline-seed{seed}'
    evidence = type_evidence.for_filter(classifier, run_id)
    intake = Intake(classifier, evidence)
    results, classifications, estimates, truths, valid_mu_stamps = [], [], [], [], []
    smoothed = {}                                  # classifier step -> fixed-lag road type
    tables = DriveTables(events[0][0] if events else None) if outputs.tables else None
    tyres = [] if evaluation else None             # every tyre output, for the in-memory evaluation
    write_smoothed_topic = outputs.writes('/road/classification_smoothed')
    write_classification = outputs.writes('/road/classification')

    def write_smoothed(writer, result, lagged):
        if write_smoothed_topic:
            fields = smoothed_fields(result, classifier.type_names, lagged)
            writer.write('/road/classification_smoothed', fields, results[lagged[0]][0])
        smoothed[lagged[0]] = int(np.asarray(lagged[1]).argmax())

    with ahead or nullcontext(), open_outputs(out_bag, outputs, storage) as writer:
        def pass_type_evidence():
            # each valid mu and bound fused is road-type evidence, as the fusion node publishes it
            for item in pipeline.take_type_evidence():
                writer.write('/friction/road_type_evidence', item, item['stamp_ns'])
                if evidence is not None:
                    evidence.add(item)

        def fuse(call, fields):
            tick = time.perf_counter()
            ready = call(fields)
            seconds['fusion'] += time.perf_counter() - tick
            pass_type_evidence()
            for estimate in ready:
                writer.write('/friction/estimate', estimate, estimate['stamp_ns'])
                estimates.append(estimate)

        bar = progress(events, total=len(events), desc='offline', enabled=show_progress)
        for stamp_ns, _, topic, fields, message in bar:
            if topic == CHASSIS:
                counts['chassis'] += 1
                if ahead is not None:
                    outputs_of_sample = ahead.next()
                    if outputs_of_sample is None:
                        counts['chassis_rejected'] += 1
                        continue
                else:
                    tick = time.perf_counter()
                    try:
                        outputs_of_sample = estimator.process(fields)
                    except ValueError:
                        counts['chassis_rejected'] += 1
                        continue
                    finally:
                        seconds['estimator'] += time.perf_counter() - tick
                for output in outputs_of_sample:
                    writer.write('/friction/tyre', output, output['stamp_ns'])
                    if output.get('mu_valid'):
                        valid_mu_stamps.append(output['stamp_ns'])
                    if tables is not None:
                        tables.add_tyre(output)
                    if tyres is not None:
                        tyres.append(output)
                    fuse(pipeline.add_tyre, output)
            elif topic == ROAD:
                counts['road'] += 1
                tick = time.perf_counter()
                result, _, _ = intake.step(stamp_ns, fields['values'])   # as the classifier node
                seconds['classifier'] += time.perf_counter() - tick
                if result is None:
                    counts['road_rejected'] += 1
                    continue
                if write_classification:
                    classification = classification_fields(result, classifier.type_names)
                    writer.write('/road/classification', classification, stamp_ns)
                else:       # what the tables and the summary read of it
                    classification = {'road_type': int(result.road_type), 'probabilities': result.probabilities}
                particles = particle_set_fields(result, run_id, classifier.type_names)
                writer.write('/road/particles', particles, stamp_ns)
                results.append((stamp_ns, result))
                classifications.append(classification)
                if tables is not None:
                    tables.add_step(stamp_ns, classification)
                if result.smoothed is not None:
                    write_smoothed(writer, result, result.smoothed)
                fuse(pipeline.add_particles, {**particles, 'stamp_ns': stamp_ns})
            else:
                counts['truth'] += 1
                writer.write_raw(TRUTH, message.rawdata, message.log_time_ns, message.msgtype)
                truths.append((stamp_ns, fields))
        tick = time.perf_counter()
        for estimate in pipeline.flush():
            writer.write('/friction/estimate', estimate, estimate['stamp_ns'])
            estimates.append(estimate)
        seconds['fusion'] += time.perf_counter() - tick
        pass_type_evidence()
        last = results[-1][1] if results else None
        for lagged in (classifier.fixed_lag() if results else []):     # the final posterior
            write_smoothed(writer, last, lagged)
        retrospective = classifier.best_history() if results else []
        if outputs.writes('/road/classification_retrospective'):
            for (stamp_ns, _), road_type in zip(results, retrospective):
                writer.write('/road/classification_retrospective',
                             retrospective_fields(last, classifier.type_names, road_type), stamp_ns)
        written = dict(writer.counts)

    summary = {
        'input': str(in_bag), 'output': str(out_bag), 'seed': seed, 'outputs': outputs.text,
        'particles': int(classifier.n), 'counts': counts, 'written': written,
        'fusion': pipeline.counters(),
        # road measurements classified while far more of them were clutter than the model expects
        # (road_classifier.intake.ClutterWatch): the road or sensor differs from the training
        'clutter_alarm_steps': intake.clutter.alarm_steps,
        # ... while the road-sensor noise was outside the trained one's band (intake.NoiseWatch),
        # and the last measured ratio (standard deviation, 1 = as calibrated)
        'noise_alarm_steps': intake.noise.alarm_steps,
        'sensor_noise_ratio': round(intake.noise.ratio, 3),
        'classifier_rejected': dict(intake.rejected),
        'type_evidence': evidence.counters() if evidence is not None else {},
        'log_evidence': classifier.log_evidence,
        # road types the classifier gave birth to (road_classifier/births.py; [] with births off)
        'born_types': list(classifier.births.names) if classifier.births is not None else [],
    }
    if tables is not None:
        tables.estimates, tables.retrospective = estimates, [int(t) for t in retrospective]
        tables.smoothed, tables.truth = smoothed, {stamp: fields for stamp, fields in truths}
        tables.type_names = list(classifier.type_names)
        metadata = {'drive': Path(in_bag).resolve().name, 'input': str(in_bag), 'seed': seed,
                    'particles': int(classifier.n)}
        rows = tables.write(tables_root, part, metadata)
        summary['tables'] = {'path': str(tables_root), 'partition': str(part), 'rows': rows}
    if ahead is not None:              # the estimator's CPU time in its own process
        seconds['estimator'] = ahead.seconds
    summary['seconds'] = {**{k: round(v, 3) for k, v in seconds.items()},
                          'read': round(loaded - started, 3), 'total': round(time.perf_counter() - started, 3)}
    summary['fusion_us_per_road_step'] = round(1e6 * seconds['fusion'] / max(len(results), 1), 1)
    if ignored:
        summary['ignored_parameters'] = ignored
    if save_model and last is not None:     # road types born on line kept, with the fusion's mu
        from road_classifier.model_file import write_model
        try:
            write_model(save_model, classifier.params, last, classifier.type_names,
                        estimates[-1] if estimates else None, comment=f'offline {in_bag}',
                        fusion_process_noise=pipeline.fusion.process_noise)
        except OSError as exc:
            raise UserError(f'--save-model: {exc}') from None
        summary['saved_model'] = str(save_model)
        summary['type_names'] = list(classifier.type_names)
    if truths:
        summary['truth'] = truth_metrics(truths, results, classifications,
                                         [smoothed[k] for k in range(len(results))], retrospective,
                                         estimates, valid_mu_stamps, type_names)
    if evaluation and truths:
        from ..evaluation.metrics import evaluate_run
        summary['evaluation'] = evaluate_run(truths, results, classifications, smoothed, retrospective,
                                             estimates, tyres)
    return summary


def truth_metrics(truths, results, classifications, smoothed, retrospective, estimates, valid_mu_stamps,
                  type_names) -> dict:
    """Errors against /ground_truth/road (matched by stamp)."""
    truth_by_stamp = {stamp: fields for stamp, fields in truths}
    filtered_wrong = smoothed_wrong = retrospective_wrong = non_clutter = 0
    for (stamp, _), classification, smoothed_type, retro_type in zip(results, classifications, smoothed,
                                                                      retrospective):
        truth = truth_by_stamp.get(stamp)
        if truth is None or truth['clutter']:
            continue
        non_clutter += 1
        filtered_wrong += classification['road_type'] != truth['road_type']
        smoothed_wrong += int(smoothed_type) != truth['road_type']
        retrospective_wrong += int(retro_type) != truth['road_type']
    matched = [(e['mu'], truth_by_stamp[e['stamp_ns']]['mu_max']) for e in estimates
               if e['stamp_ns'] in truth_by_stamp]
    second_half = np.array(matched[len(matched) // 2:], dtype=float).reshape(-1, 2)
    rmse = float(np.sqrt(np.mean((second_half[:, 0] - second_half[:, 1]) ** 2))) if len(second_half) else None
    # each valid mu is attributed to the true surface of the latest truth sample at or before it
    stamps = np.array([s for s, _ in truths])
    order = np.argsort(stamps, kind='stable')
    stamps = stamps[order]
    true_types = np.array([truths[i][1]['road_type'] for i in order])
    index = np.searchsorted(stamps, np.asarray(valid_mu_stamps, dtype=np.int64), side='right') - 1
    excited = np.bincount(true_types[index[index >= 0]], minlength=len(type_names) + 1)
    final = estimates[-1] if estimates else None
    per_type = {}
    for j, name in enumerate(type_names, start=1):
        truth_mu = [fields['mu_max'] for _, fields in truths if fields['road_type'] == j]
        entry = {'valid_mu_on_type': int(excited[j]), 'truth_mu': truth_mu[-1] if truth_mu else None}
        if final is not None:
            entry['final_mu'] = float(final['type_mu'][j - 1])
            entry['final_mu_std'] = float(np.sqrt(final['type_mu_variance'][j - 1]))
            if truth_mu:
                entry['error'] = entry['final_mu'] - truth_mu[-1]
        per_type[name] = entry
    return {
        'non_clutter_measurements': non_clutter,
        'misclassified_filtered': int(filtered_wrong), 'misclassified_smoothed': int(smoothed_wrong),
        'misclassified_retrospective': int(retrospective_wrong),
        'estimates_with_truth': len(matched), 'rmse_mu_second_half': rmse, 'per_type': per_type,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion offline', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='input rosbag2 with /vehicle/chassis and /road/surface')
    parser.add_argument('-o', '--output', required=True,
                        help='output rosbag2, or with tables only a directory (must not exist); '
                             'tables go to OUTPUT/tables/')
    parser.add_argument('--outputs', action='append', metavar='SPEC',
                        help='what to write: tables, bag, bag:TOPIC,... (comma-separated, repeatable; '
                             'default bag); see docs/tables.md')
    parser.add_argument('--params', help='parameter file with estimator_node / classifier_node / fusion_node sections')
    parser.add_argument('--seed', type=int, default=None,
                        help="seed of the classifier (default: its `seed` parameter, 0, as the node)")
    parser.add_argument('--particles', type=int, default=None,
                        help='classifier particles (default: the classifier parameter, 100)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='output storage (default mcap)')
    parser.add_argument('--save-model', metavar='FILE',
                        help='write the final road model (trained and born types, with the fusion\'s mu '
                             'of each) as a parameter file that --params and the nodes accept')
    parser.add_argument('--jobs', type=int, choices=(1, 2), default=default_jobs(),
                        help='2: the estimator in a process of its own, beside the classifier and the '
                             'fusion (the same outputs; default 2 where the machine has two cores and '
                             'can fork, else 1)')
    args = parser.parse_args(argv)
    if args.particles is not None and args.particles < 1:
        raise UserError('--particles must be at least 1')
    if args.seed is not None and args.seed < 0:
        raise UserError('--seed must be >= 0')
    try:
        outputs = parse_outputs(args.outputs or ['bag'])
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        summary = run_offline(args.bag, args.output, args.params, args.seed, args.particles, args.storage,
                              save_model=args.save_model, outputs=outputs, jobs=args.jobs)
    except EstimatorProcessError as exc:
        raise UserError(f'{exc} (offline --jobs 1 runs it in this process)') from None
    print_json_line(summary)
    return 0


def default_jobs() -> int:
    """2 where the estimator can run beside the other cores (two cores or more, fork), else 1."""
    return 2 if estimator_process.available() and (os.cpu_count() or 1) >= 2 else 1


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion offline'))
