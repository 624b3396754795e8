"""Per-sample CPU of the vehicle-dynamics estimator on a bag, and its outputs for an
equality check between two versions of the code.

Each /vehicle/chassis message of BAG is decoded to its field dict (friction_io.cdr, as the nodes
receive it) before timing; then every sample is timed alone with time.thread_time() (this
thread's CPU, not wall time) around

- ``VehicleDynamicsEstimator.process(fields)`` (default: the core), or
- ``EstimatorNode.on_chassis(fields)`` with ``--node``: the core plus the node's publish into an
  in-process handover of /friction/tyre with one consumer that keeps what it is given (what
  ``friction_fusion graph`` does, without the classifier and the fusion).

Prints one line per run and a JSON line: mean, median, p99 and max per sample [us] over all
runs, the best run's mean, and the output count. ``--dump FILE`` pickles the outputs of the first
run (the core's dicts, or with --node the consumer's carried fields); ``--compare FILE`` checks
them against such a dump: every key, type and value equal (floats bit for bit, NaN equal to NaN),
else the differences and the largest relative one are printed (exit 1).

``--against DIR`` runs another revision's core (the ``vehicle_dynamics_estimator`` package folder
of a checkout) in the same process: each sample goes to both estimators in turn (which one first
drawn per sample, seeded: the once-a-second noise recomputation and other periodic work do not
always fall to the same one), so that a machine whose load drifts slows both alike. The JSON line then
holds both summaries (mean, median, p99 [us]), the ratios of the means and of the medians (this /
against) and ``identical_outputs`` (every output of every run the same, as ``--compare`` checks;
else the differences of the first run are printed and the exit is 1). Not with ``--node``.

usage: source tools/env.sh
       python tools/bench/estimator_step.py BAG [--params P.yaml] [--node] [--runs N]
                                            [--perturb SEED] [--dump OUT.pkl] [--compare REF.pkl]
                                            [--against DIR]
The timer's own cost (two thread_time calls and the loop, measured on an empty step) is printed
as ``timer_us`` and is included in every figure. One process at a time on a shared machine: the
figures are only as quiet as the machine. A missing bag or file is one ``error:`` line, exit 2.
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import pickle
import random
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

from revisions import load_revision, relative_difference   # tools/bench/revisions.py


def load_samples(bag: str) -> list[dict]:
    from friction_fusion.bags.replay import load_messages
    from friction_io.cdr import decoder
    from friction_io.convert import message_class
    messages = load_messages(bag, ('/vehicle/chassis',))
    if not messages:
        raise SystemExit(f'error: {bag} has no /vehicle/chassis messages')
    decode = decoder(message_class(messages[0][1]))
    return [decode(raw) for _, _, _, _, raw in messages]


def perturb(samples: list[dict], seed: int) -> list[dict]:
    """The bag's samples with, seeded, what a simulated drive rarely holds, so that an equality
    check also runs those paths: rejected samples (NaN wheel, torque, steering; a missing field;
    a wheel-speed spike; a repeated stamp), NaN accelerations, gaps that restart the filters,
    and yaw-rate deficits in curves (lateral saturation, mu_lat claims)."""
    rng = random.Random(seed)
    out = []
    shift = 0
    no_acceleration = saturated = 0          # samples left in such a stretch
    for fields in samples:
        fields = dict(fields)
        fields['wheel_speed'] = [float(w) for w in fields['wheel_speed']]
        r = rng.random()
        if r < 0.0005:
            shift += 1_000_000_000           # a 1 s gap
        fields['stamp_ns'] += shift
        if r < 0.002:
            fields['wheel_speed'][rng.randrange(4)] = math.nan
        elif r < 0.004:
            fields['driveshaft_torque'] = math.nan
        elif r < 0.006:
            fields['steering_angle'] = math.nan
        elif r < 0.008:
            del fields['yaw_rate']
        elif r < 0.010:
            fields['wheel_speed'][rng.randrange(4)] += 50.0
        elif r < 0.012 and out:
            fields['stamp_ns'] = out[-1]['stamp_ns']
        elif r < 0.014:
            fields['lateral_acceleration'] = math.nan
        elif r < 0.015:
            no_acceleration = 300
        if no_acceleration:
            no_acceleration -= 1
            fields['longitudinal_acceleration'] = math.nan
        if not saturated and abs(fields['lateral_acceleration']) > 1.0 and rng.random() < 0.02:
            saturated = 100
        if saturated:
            saturated -= 1
            if 'yaw_rate' in fields:
                fields['yaw_rate'] *= 0.4
        out.append(fields)
    return out


def core_runner(params_path: str | None, estimator_module=None):
    """() -> (step(fields), outputs list) of a fresh estimator per run; ``estimator_module``: the
    ``estimator`` module of another revision (default this tree's)."""
    from friction_io.params import node_parameters, read_parameter_document
    from vehicle_dynamics_estimator.params import PARAMETERS
    if estimator_module is None:
        from vehicle_dynamics_estimator import estimator as estimator_module
    VehicleDynamicsEstimator = estimator_module.VehicleDynamicsEstimator
    values = {}
    if params_path:
        document = read_parameter_document(params_path)     # a graph's file: its estimator_node and /** keys
        values = node_parameters(document, 'estimator_node', known=set(PARAMETERS))

    def fresh():
        estimator = VehicleDynamicsEstimator.from_params(values)
        outputs: list = []

        def step(fields):
            outputs.append(estimator.process(fields))
        return step, outputs
    return fresh, lambda: None


def node_runner(params_path: str | None):
    import rclpy
    from friction_io.handover import Handover
    from vehicle_dynamics_estimator.node import EstimatorNode
    args = ['--ros-args'] + (['--params-file', params_path] if params_path else [])
    rclpy.init(args=args)
    nodes = []

    def fresh():
        handover = Handover(('/friction/tyre',))
        outputs: list = []
        handover.add_consumer('/friction/tyre', outputs.append, None)
        node = EstimatorNode(handover=handover)
        nodes.append(node)
        return node.on_chassis, outputs

    def close():
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return fresh, close


def output_count(outputs: list) -> int:
    """Output dicts in a run: the core returns a list per sample, the node's consumer gets each."""
    return sum(len(o) if isinstance(o, list) else 1 for o in outputs)


def same(a, b) -> bool:
    """Equal type and value; floats bit for bit (so NaN == NaN and 0.0 != -0.0)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return struct.pack('<d', a) == struct.pack('<d', b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def compare(outputs: list, reference: list) -> int:
    """Print the differences between two output streams; return their count."""
    if len(outputs) != len(reference):
        print(f'different output counts: {len(outputs)} vs reference {len(reference)}')
        return abs(len(outputs) - len(reference)) or 1
    differences, worst = 0, 0.0
    for k, (got, want) in enumerate(zip(outputs, reference)):
        if same(got, want):
            continue
        got_list = got if isinstance(got, list) else [got]
        want_list = want if isinstance(want, list) else [want]
        if len(got_list) != len(want_list):
            differences += 1
            print(f'sample {k}: {len(got_list)} outputs vs reference {len(want_list)}')
            continue
        for g, w in zip(got_list, want_list):
            for key in sorted(set(g) | set(w)):
                if key in g and key in w and same(g[key], w[key]):
                    continue
                differences += 1
                worst = max(worst, relative_difference(g.get(key), w.get(key)))
                if differences <= 20:
                    print(f'sample {k} {key}: {g.get(key)!r} vs reference {w.get(key)!r}')
    print(f'{differences} differences, largest relative {worst:.3g}' if differences else 'outputs identical')
    return differences


def timer_cost(thread_time, samples: int = 20000) -> float:
    """Mean [s] of the timing around an empty step: what every per-sample figure includes."""
    def empty(fields):
        return None
    total = 0.0
    for _ in range(samples):
        start = thread_time()
        empty(None)
        total += thread_time() - start
    return total / samples


def summary(seconds: list) -> dict:
    """Mean, median and p99 [us] of per-sample times [s]."""
    ordered = sorted(seconds)
    n = len(ordered)
    return {'mean_us': round(1e6 * statistics.fmean(ordered), 1), 'median_us': round(1e6 * ordered[n // 2], 1),
            'p99_us': round(1e6 * ordered[min(n - 1, int(0.99 * n))], 1)}


def paired(args, samples: list) -> int:
    """``--against``: this tree's core and another revision's over the same samples, in turn."""
    with tempfile.TemporaryDirectory(prefix='estimator_step_') as scratch:
        (other,) = load_revision('vehicle_dynamics_estimator', args.against, 'estimator_against',
                                 Path(scratch), ('estimator',))
        fresh_this, _ = core_runner(args.params)
        fresh_other, _ = core_runner(args.params, other)
        thread_time = time.thread_time
        seconds: dict = {'this': [], 'against': []}
        identical, first = True, None
        this_first = [bit == 1 for bit in random.Random(0).choices((0, 1), k=len(samples))]
        for run in range(args.runs):
            (step_a, out_a), (step_b, out_b) = fresh_this(), fresh_other()
            times_a, times_b = [0.0] * len(samples), [0.0] * len(samples)
            gc.collect()
            gc.freeze()
            for k, fields in enumerate(samples):
                if this_first[k]:
                    start = thread_time()
                    step_a(fields)
                    middle = thread_time()
                    step_b(fields)
                    times_a[k], times_b[k] = middle - start, thread_time() - middle
                else:
                    start = thread_time()
                    step_b(fields)
                    middle = thread_time()
                    step_a(fields)
                    times_b[k], times_a[k] = middle - start, thread_time() - middle
            gc.unfreeze()
            seconds['this'] += times_a
            seconds['against'] += times_b
            identical = identical and same(out_a, out_b)
            if first is None:
                first = (out_a, out_b)
            print(f'run {run + 1}: mean {1e6 * statistics.fmean(times_a):.1f} us per sample (against '
                  f'{1e6 * statistics.fmean(times_b):.1f})', file=sys.stderr)
    this, against = summary(seconds['this']), summary(seconds['against'])
    print(json.dumps({
        'bag': args.bag, 'timed': 'VehicleDynamicsEstimator.process', 'samples': len(samples), 'runs': args.runs,
        'this': this, 'against': against,
        'ratio_mean': round(this['mean_us'] / against['mean_us'], 3),
        'ratio_median': round(this['median_us'] / against['median_us'], 3),
        'timer_us': round(1e6 * timer_cost(thread_time), 1), 'identical_outputs': identical}))
    if not identical:
        compare(*first)
    return 0 if identical else 1


def main(argv=None) -> int:
    from friction_io.cli import UserError
    try:
        return run(argv)
    except (UserError, OSError, ValueError) as exc:     # a bag, parameter file or dump
        print(f'error: {exc}', file=sys.stderr)
        return 2


def run(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag')
    parser.add_argument('--params', help='ROS parameter file; its estimator_node section is used')
    parser.add_argument('--node', action='store_true', help='time EstimatorNode.on_chassis, not the core')
    parser.add_argument('--runs', type=int, default=3, help='runs over the bag, a fresh estimator each (default 3)')
    parser.add_argument('--perturb', type=int, metavar='SEED',
                        help='add rejected samples, gaps and lateral saturation to the bag\'s (seeded)')
    parser.add_argument('--dump', help='pickle the first run\'s outputs here')
    parser.add_argument('--compare', help='compare the first run\'s outputs with this dump')
    parser.add_argument('--against', metavar='DIR',
                        help='another revision\'s vehicle_dynamics_estimator package folder, run in turn with this one')
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error('--runs must be at least 1')
    if args.against and (args.node or args.dump or args.compare):
        parser.error('--against times the core alone, without --node, --dump or --compare')
    if args.against and not (Path(args.against) / 'estimator.py').is_file():
        raise ValueError(f'{args.against} is not a vehicle_dynamics_estimator package folder (no estimator.py)')

    reference = None
    if args.compare:
        with open(args.compare, 'rb') as f:
            try:
                reference = pickle.load(f)
            except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
                raise ValueError(f'{args.compare} is not a --dump of this tool ({exc})') from None
    samples = load_samples(args.bag)
    if args.perturb is not None:
        samples = perturb(samples, args.perturb)
    if args.against:
        return paired(args, samples)
    fresh, close = (node_runner if args.node else core_runner)(args.params)
    thread_time = time.thread_time
    per_sample: list[float] = []
    run_means = []
    first_outputs = None
    try:
        for run in range(args.runs):
            step, outputs = fresh()
            gc.collect()
            gc.freeze()             # what is loaded so far is never collected: no gc pauses of it in the figures
            times = [0.0] * len(samples)
            for k, fields in enumerate(samples):
                start = thread_time()
                step(fields)
                times[k] = thread_time() - start
            gc.unfreeze()
            per_sample += times
            run_means.append(1e6 * statistics.fmean(times))
            print(f'run {run + 1}: mean {run_means[-1]:.1f} us per sample, {output_count(outputs)} outputs',
                  file=sys.stderr)
            if first_outputs is None:
                first_outputs = outputs
    finally:
        close()

    per_sample.sort()
    n = len(per_sample)
    print(json.dumps({
        'bag': args.bag, 'timed': 'EstimatorNode.on_chassis' if args.node else 'VehicleDynamicsEstimator.process',
        'samples': len(samples), 'runs': args.runs,
        'mean_us': round(1e6 * statistics.fmean(per_sample), 1),
        'median_us': round(1e6 * per_sample[n // 2], 1),
        'p99_us': round(1e6 * per_sample[min(n - 1, int(0.99 * n))], 1),
        'max_us': round(1e6 * per_sample[-1], 1),
        'best_run_mean_us': round(min(run_means), 1),
        'timer_us': round(1e6 * timer_cost(thread_time), 1),
        'outputs': output_count(first_outputs)}))
    if args.dump:
        with open(args.dump, 'wb') as f:
            pickle.dump(first_outputs, f)
    if reference is not None:
        return 1 if compare(first_outputs, reference) else 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
