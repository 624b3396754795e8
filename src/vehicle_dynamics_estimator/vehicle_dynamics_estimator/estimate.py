"""``vehicle_dynamics_estimator estimate IN_BAG -o OUT_BAG [--params FILE]``: the estimator over a bag.

Reads ChassisSignals, runs the same core as the node, writes every TyreFrictionMeasurement to the
output bag and prints a one-line JSON summary: valid mu estimates and, where the bag has
RoadTruth, their median absolute error and how many overestimate mu by more than 0.2 (rule:
:mod:`.truth`); the
per-sample time of the core (outside fit instants) and the time of a fit.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from friction_io.bag import BagWriter, bag_message_count, read_bag
from friction_io.cli import UserError, print_json_line, progress, run_cli
from friction_io.convert import message_to_fields

from .estimator import SOURCE_LATERAL, SOURCE_LONGITUDINAL, VehicleDynamicsEstimator
from .params import load_params_file
from .truth import mu_errors

OVERESTIMATE = 0.2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='vehicle_dynamics_estimator estimate', description=__doc__.split('\n')[0])
    parser.add_argument('bag', help='input rosbag2 with ChassisSignals (mcap or sqlite3)')
    parser.add_argument('-o', '--output', required=True, help='output rosbag2 (must not exist)')
    parser.add_argument('--params', help='ROS 2 parameter file (default: built-in defaults = config/default.yaml)')
    parser.add_argument('--storage', default='mcap', choices=('mcap', 'sqlite3'), help='output storage')
    parser.add_argument('--chassis-topic', default='/vehicle/chassis')
    parser.add_argument('--truth-topic', default='/ground_truth/road')
    parser.add_argument('--output-topic', default='/friction/tyre')
    return parser


def error_summary(valid, truth_stamps, truth_mu) -> dict:
    """Median |error| and overestimates > 0.2 of the valid μ (see :mod:`.truth` for the rule)."""
    errors, excess = mu_errors(*valid, truth_stamps, truth_mu)
    if errors.size == 0:
        return {'median_abs_error': None, 'overestimates_gt_0_2': 0, 'overestimate_fraction': None}
    over = int(np.sum(excess > OVERESTIMATE))
    return {'median_abs_error': float(np.median(np.abs(errors))), 'overestimates_gt_0_2': over,
            'overestimate_fraction': over / errors.size}


def effective_mass_summary(estimator) -> dict:
    """The effective mass at the end of the bag: mass, std [kg], converged, prior [kg], the
    resistance force F_0 [N] and drag coefficient D [kg/m] learnt alongside."""
    s = estimator.effective_mass.summary()
    return {'mass': s['effective_mass'], 'std': s['effective_mass_std'],
            'converged': s['effective_mass_converged'], 'prior': s['effective_mass_prior'],
            'resistance_force': s['resistance_force'], 'drag_coefficient': s['drag_coefficient']}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        params = load_params_file(args.params) if args.params else None
        estimator = VehicleDynamicsEstimator.from_params(params)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    topics = [args.chassis_topic, args.truth_topic]
    total = bag_message_count(args.bag, topics)
    # per source: mu, stamp, excitation start, excitation end of every valid estimate
    valid = {SOURCE_LONGITUDINAL: ([], [], [], []), SOURCE_LATERAL: ([], [], [], [])}
    truth_stamps, truth_mu = [], []
    step_times, fit_times = [], []
    outputs = {SOURCE_LONGITUDINAL: 0, SOURCE_LATERAL: 0}
    with BagWriter(args.output, storage=args.storage,
                   topic_types={args.output_topic: 'friction_msgs/msg/TyreFrictionMeasurement'}) as writer:
        for message in progress(read_bag(args.bag, topics, required=[args.chassis_topic]), total):
            if message.topic == args.truth_topic:
                truth_stamps.append(message.stamp_ns)
                truth_mu.append(float(message.msg.mu_max))
                continue
            sample = message_to_fields(message.msg)
            start = time.perf_counter()
            results = estimator.process(sample)
            elapsed = time.perf_counter() - start
            (fit_times if estimator.fitted_this_step else step_times).append(elapsed)
            for out in results:
                writer.write(args.output_topic, out, out['stamp_ns'])
                outputs[out['source']] += 1
                if out['mu_valid']:
                    for column, key in zip(valid[out['source']],
                                           ('mu', 'stamp_ns', 'excitation_start_ns', 'excitation_end_ns')):
                        column.append(out[key])
    if not step_times and not fit_times:
        raise UserError(f'bag {args.bag} has no messages on {args.chassis_topic}')
    summary = {
        'chassis_samples': estimator.counters['samples'],
        'rejected_samples': estimator.counters['rejected'],
        'longitudinal_outputs': outputs[SOURCE_LONGITUDINAL], 'lateral_outputs': outputs[SOURCE_LATERAL],
        'mu_valid': len(valid[SOURCE_LONGITUDINAL][0]),
        'lateral_mu_valid': len(valid[SOURCE_LATERAL][0]),
        'truth': bool(truth_stamps),
        'rolling_radius_ratio': estimator.ratio.rho,
        # measured / configured noise of the CAN signals (>= 1; noise.py): above ~1.2 the car is
        # noisier than its noise parameters say
        'noise_ratio': {'wheel_speed': estimator.noise.wheel_scale, 'torque': estimator.noise.torque_scale,
                        'acceleration': estimator.noise.acceleration_scale},
        # the car as it is today (effective_mass.py): M = m / g_T, its std, converged, F_0, D
        'effective_mass': effective_mass_summary(estimator),
        'mean_step_us': 1e6 * float(np.mean(step_times)) if step_times else None,
        'max_step_us': 1e6 * float(np.max(step_times)) if step_times else None,
        'mean_fit_ms': 1e3 * float(np.mean(fit_times)) if fit_times else None,
        'counters': {k: v for k, v in estimator.counters.items() if v},
        'output': args.output,
    }
    if truth_stamps:
        summary.update(error_summary(valid[SOURCE_LONGITUDINAL], truth_stamps, truth_mu))
        lateral = error_summary(valid[SOURCE_LATERAL], truth_stamps, truth_mu)
        summary['lateral_median_abs_error'] = lateral['median_abs_error']
    print_json_line(summary)
    return 0


def entry_point() -> None:
    sys.exit(run_cli(main, prog='vehicle_dynamics_estimator estimate'))
