"""`road_classifier tune`: choose the classifier's free parameters by the evidence, without labels.

The filter computes its marginal likelihood p(y_1:k) (``log_evidence``, the running sum of each
step's log Σ w_i Z_i). It is the probability of the drive under the model, so it compares
parameter values on any drive, labelled or not (a model that explains the measurements better
has the higher evidence). This tool maximises the total log evidence over one or more drives of
the parameters a calibration drive does not pin down well:

- ``clutter_probability`` p_c (the labelled clutter fraction of one calibration drive);
- ``process_noise`` q of the region-mean random walk (a principle in ``train``, not a fit);
- the association prior's parameters, for the prior the file names: Gamma ``gamma_shape``,
  ``gamma_scale``, ``gamma_floor`` ε; Markov ``markov_stay_probability`` (when no explicit
  ``markov_matrix``).

The road model (regions, volume) and the noise model stay as trained: they are fitted to labels.

Search: coordinate-wise in a transformed space where each parameter acts multiplicatively
(log10 of p_c, q, a, b, ε; log10(1 - stay) for the Markov stay probability), a pattern search
with steps of a decade (half a decade for the shape) then a third of that, and a parabola through
the last three points of each coordinate to finish. No gradients (the particle estimate of the
evidence is not smooth in the parameters); each seed's search uses that seed for every
evaluation (common random numbers, so two parameter values are compared on the same draws). One
search per seed; the chosen value of each parameter is the median over the seeds in the
transformed space, and the spread over the seeds is reported with it.

Cost: one evaluation is one filter run over the road measurements of every drive (the
classifier alone: no estimator, no fusion), read from the bags once. Few particles suffice for
the evidence's comparisons (``--particles``, measured in road_classifier/README.md); the
evaluations of all seeds at each search move run in parallel on ``--workers`` processes.
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm
from friction_io.bag import read_bag
from friction_io.cli import UserError, print_json_line, run_cli

from .params import default_params_path, load_params, to_ros_parameters, validate_params
from .rbmcda import FilterError, RBMCDAFilter

SURFACE = '/road/surface'


@dataclass(frozen=True)
class Dimension:
    """One tuned parameter and the space it is searched in: x = log10(value) (``complement``:
    log10(1 - value)), within [low, high] of the value, first step ``step`` in x."""
    key: str
    low: float
    high: float
    step: float = 1.0
    complement: bool = False

    def to_x(self, value: float) -> float:
        value = min(max(value, self.low), self.high)
        return math.log10(1.0 - value if self.complement else value)

    def to_value(self, x: float) -> float:
        value = 10.0 ** x
        value = 1.0 - value if self.complement else value
        return float(min(max(value, self.low), self.high))

    def x_bounds(self) -> tuple[float, float]:
        a, b = self.to_x(self.low), self.to_x(self.high)
        return min(a, b), max(a, b)


# The search space. Bounds are wide on purpose (the evidence decides), inside the parameter
# table's ranges. q [sensor units^2 per step] from a frozen region (1e-12: a mean moves 5e-5 in
# 2000 steps, 100 s at 20 Hz) to one that moves 0.14, three region widths, in 20 steps (1e-3).
DIMENSIONS = {
    'clutter_probability': Dimension('clutter_probability', 1e-4, 0.5),
    'process_noise': Dimension('process_noise', 1e-12, 1e-3),
    'gamma_shape': Dimension('gamma_shape', 0.05, 20.0, step=0.5),
    'gamma_scale': Dimension('gamma_scale', 0.05, 1e5),
    'gamma_floor': Dimension('gamma_floor', 1e-6, 0.5),
    'markov_stay_probability': Dimension('markov_stay_probability', 0.5, 1.0 - 1e-6,
                                         complement=True),
}
PRIOR_KEYS = {'uniform': (), 'gamma': ('gamma_shape', 'gamma_scale', 'gamma_floor'),
              'markov': ('markov_stay_probability',)}
SWEEP_STEPS = (1.0, 1.0 / 3.0)     # step factors of the two sweeps (a decade, then a third)


def default_keys(params: dict) -> list[str]:
    """What is tuned for this parameter file: p_c, q and the named prior's parameters."""
    keys = ['clutter_probability', 'process_noise'] + list(PRIOR_KEYS[params['prior']])
    if params['prior'] == 'markov' and params['markov_matrix']:
        keys.remove('markov_stay_probability')       # an explicit matrix: nothing to tune
    return keys


def read_drive(path) -> np.ndarray:
    """(m, d) road measurements of a bag, as the intake accepts them (stamps increasing, finite
    values); UserError for a missing bag, one without /road/surface, or none accepted."""
    values, last = [], None
    for item in read_bag(path, [SURFACE], required=[SURFACE]):
        y = np.asarray(item.msg.values, dtype=float)
        if (last is not None and item.stamp_ns <= last) or not np.all(np.isfinite(y)):
            continue
        last = item.stamp_ns
        values.append(y)
    if not values:
        raise UserError(f'bag {path}: no usable {SURFACE} measurement')
    dims = {len(y) for y in values}
    if len(dims) != 1:
        raise UserError(f'bag {path}: {SURFACE} measurements of different dimensions {sorted(dims)}')
    return np.array(values)


def log_evidence(params: dict, drives: list, particles: int, seed: int) -> float:
    """Σ over drives of the filter's log p(y_1:k) with these parameters; one Generator (seed)
    per drive in turn. -inf when a step fails: the model cannot explain a measurement."""
    rng = np.random.default_rng(seed)
    total = 0.0
    for values in drives:
        filt = RBMCDAFilter.from_params(params, n_particles=particles, rng=rng,
                                        keep_history=False)
        try:
            for y in values:
                filt.advance(y)
        except FilterError:
            return -math.inf
        total += filt.log_evidence
    return total if math.isfinite(total) else -math.inf


# The worker processes' copy of the drives and the base parameters (set before the pool forks,
# or by the initializer), so that a task carries only its parameter values and seed.
_SHARED: dict = {}


def _init_shared(params: dict, drives: list, particles: int) -> None:
    _SHARED.update(params=params, drives=drives, particles=particles)


def _evaluate(task: tuple) -> float:
    values, seed = task
    params = dict(_SHARED['params'])
    params.update(values)
    return log_evidence(params, _SHARED['drives'], _SHARED['particles'], seed)


class Evaluator:
    """Evaluates batches of (parameter values, seed) on a process pool (or in process)."""

    def __init__(self, params: dict, drives: list, particles: int, workers: int, bar=None):
        _init_shared(params, drives, particles)
        self.pool = None
        self.workers = workers
        if workers > 1:
            context = multiprocessing.get_context('fork')
            self.pool = context.Pool(workers, initializer=_init_shared,
                                     initargs=(params, drives, particles))
        self.bar = bar
        self.count = 0           # filter runs
        self.repeats = 0         # tasks answered from earlier runs (same values and seed)
        self._known: dict = {}

    def __call__(self, tasks: list) -> list[float]:
        keys = [(seed, tuple(sorted(values.items()))) for values, seed in tasks]
        first = {}                                # one run per distinct new task
        for i, key in enumerate(keys):
            if key not in self._known:
                first.setdefault(key, i)
        todo = list(first.values())
        self.repeats += len(tasks) - len(todo)
        if self.pool is None:
            iterator = ((i, _evaluate(tasks[i])) for i in todo)
        else:
            iterator = self.pool.imap_unordered(_indexed, [(i, tasks[i]) for i in todo])
        for index, value in iterator:
            self._known[keys[index]] = value
            self.count += 1
            if self.bar is not None:
                self.bar.update(1)
        return [self._known[key] for key in keys]

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool.join()


def _indexed(item):
    index, task = item
    return index, _evaluate(task)


def estimated_evaluations(n_dims: int, n_seeds: int) -> int:
    """Expected evaluations (for the progress bar): start, two trials and about one extension
    per coordinate and sweep, one parabola per coordinate in the last sweep, the final check."""
    return n_seeds * (1 + n_dims * (3 * len(SWEEP_STEPS) + 1) + 1)


def search(dims: list[Dimension], start: dict, seeds: list[int], evaluate) -> dict:
    """Coordinate-wise pattern search of the evidence, one search per seed, all seeds moved in
    lockstep (each batch holds the trial points of every seed still moving). Per coordinate:
    both neighbours at ±h, then on in the better direction while the evidence rises; in the
    last sweep, the vertex of the parabola through the best point and its neighbours.
    Returns the best x (seeds, dims) in the search space, its evidence, the start's evidence."""
    n = len(seeds)
    x = np.array([[d.to_x(start[d.key]) for d in dims]] * n)            # (seeds, dims)

    def as_values(row) -> dict:
        return {d.key: d.to_value(v) for d, v in zip(dims, row)}

    best = np.array(evaluate([(as_values(x[i]), seeds[i]) for i in range(n)]))
    start_evidence = best.copy()
    for sweep, factor in enumerate(SWEEP_STEPS):
        for j, dim in enumerate(dims):
            low, high = dim.x_bounds()
            h = dim.step * factor
            seen = [{x[i, j]: best[i]} for i in range(n)]     # x_j -> evidence, per seed

            def run(trials):
                """Evaluate (seed index, x_j) pairs not seen yet; returns their evidence."""
                todo = sorted({(i, xj) for i, xj in trials if xj not in seen[i]})
                rows = []
                for i, xj in todo:
                    row = x[i].copy()
                    row[j] = xj
                    rows.append((as_values(row), seeds[i]))
                for (i, xj), value in zip(todo, evaluate(rows)):
                    seen[i][xj] = value
                return [seen[i][xj] for i, xj in trials]

            step_to = lambda i, sign: float(np.clip(x[i, j] + sign * h, low, high))
            run([(i, step_to(i, s)) for i in range(n) for s in (-1.0, 1.0)])
            direction = np.zeros(n)
            for i in range(n):
                for sign, target in [(s, step_to(i, s)) for s in (-1.0, 1.0)]:
                    if seen[i][target] > best[i]:
                        x[i, j], best[i], direction[i] = target, seen[i][target], sign
            while np.any(direction):
                moving = np.flatnonzero(direction)
                got = run([(i, step_to(i, direction[i])) for i in moving])
                for i, value in zip(moving, got):
                    target = step_to(i, direction[i])
                    if value > best[i] and target != x[i, j]:
                        x[i, j], best[i] = target, value
                    else:
                        direction[i] = 0.0
            if sweep == len(SWEEP_STEPS) - 1:
                trials = []
                for i in range(n):
                    vertex = parabola_vertex(seen[i], x[i, j], h)
                    if vertex is not None:
                        trials.append((i, float(np.clip(vertex, low, high))))
                for (i, xj), value in zip(trials, run(trials)):
                    if value > best[i]:
                        x[i, j], best[i] = xj, value
    return {'x': x, 'evidence': best, 'start_evidence': start_evidence}


def parabola_vertex(seen: dict, centre: float, h: float) -> float | None:
    """Maximum of the parabola through (centre - h), centre, (centre + h) when all three were
    evaluated, are finite and make a concave parabola; inside [centre - h, centre + h]."""
    def near(target):
        return next((v for xj, v in seen.items() if abs(xj - target) < 1e-9 * h), None)
    left, middle, right = near(centre - h), near(centre), near(centre + h)
    if left is None or right is None or not all(map(math.isfinite, (left, middle, right))):
        return None
    curvature = left - 2.0 * middle + right
    if curvature >= 0.0:
        return None
    return centre + 0.5 * h * (left - right) / curvature


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and of its finished children (the workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main(argv=None):
    parser = argparse.ArgumentParser(prog='road_classifier tune', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('drives', nargs='+', help='bags with /road/surface (no labels needed)')
    parser.add_argument('--params', help='parameter file to start from (default: the bundled '
                                         'config/default.yaml); its other keys are kept')
    parser.add_argument('-o', '--output', required=True, help='parameter file to write (YAML)')
    parser.add_argument('--keys', help='comma-separated parameters to tune (default: '
                                       'clutter_probability, process_noise and the prior\'s)')
    parser.add_argument('--particles', type=int, default=30,
                        help='particles per evaluation (default %(default)s)')
    parser.add_argument('--seeds', type=int, default=3, help='searches, one per seed '
                                                             '(default %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='first seed (default %(default)s)')
    parser.add_argument('--workers', type=int, default=min(2, os.cpu_count() or 1),
                        help='worker processes (default %(default)s)')
    args = parser.parse_args(argv)
    if args.particles < 1 or args.seeds < 1 or args.workers < 1:
        raise UserError('--particles, --seeds and --workers must be at least 1')
    output = Path(args.output)
    if not output.parent.exists():
        raise UserError(f'output directory {output.parent} does not exist')
    params_path = Path(args.params) if args.params else default_params_path()
    try:
        params = load_params(params_path)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    keys = [k.strip() for k in args.keys.split(',') if k.strip()] if args.keys \
        else default_keys(params)
    unknown = [k for k in keys if k not in DIMENSIONS]
    if unknown or not keys:
        raise UserError(f'--keys: cannot tune {", ".join(unknown) or "nothing"}; choose from '
                        f'{", ".join(DIMENSIONS)}')
    started, cpu_started = time.perf_counter(), cpu_seconds()
    drives = [read_drive(path) for path in args.drives]
    for path, values in zip(args.drives, drives):
        if values.shape[1] != params['dimension']:
            raise UserError(f'bag {path}: {values.shape[1]}-dimensional measurements, the '
                            f'parameters have dimension {params["dimension"]}')
    dims = [DIMENSIONS[k] for k in keys]
    seeds = list(range(args.seed, args.seed + args.seeds))
    bar = tqdm(total=estimated_evaluations(len(dims), len(seeds)), desc='tune', unit='run',
               file=sys.stderr, dynamic_ncols=True) if sys.stderr.isatty() else None
    evaluator = Evaluator(params, drives, args.particles, min(args.workers, 2 * len(seeds)), bar)
    try:
        found = search(dims, params, seeds, evaluator)
        x = found['x']
        chosen = {d.key: d.to_value(float(np.median(x[:, j]))) for j, d in enumerate(dims)}
        final = np.array(evaluator([(chosen, s) for s in seeds]))
    finally:
        evaluator.close()
        if bar is not None:
            bar.total = bar.n          # the estimate of the search's length, now known
            bar.close()
    tuned = dict(params)
    tuned.update(chosen)
    tuned = validate_params(tuned)
    write_parameter_file(output, params_path, tuned, args.drives, chosen)
    per_seed = {d.key: [d.to_value(float(v)) for v in x[:, j]] for j, d in enumerate(dims)}
    print_json_line({
        'output': str(output), 'drives': [str(p) for p in args.drives],
        'measurements': int(sum(len(v) for v in drives)), 'particles': args.particles,
        'seeds': seeds, 'tuned': chosen, 'start': {k: params[k] for k in keys},
        'per_seed': per_seed,
        'spread': {k: [min(v), max(v)] for k, v in per_seed.items()},
        # keys whose chosen value is a bound of the search: the evidence is flat or still rising
        # there (the prior family's limit), not a maximum inside the space
        'at_bound': [d.key for d in dims if any(math.isclose(chosen[d.key], b, rel_tol=1e-9)
                                                for b in (d.low, d.high))],
        'log_evidence_start': _stats(found['start_evidence']),
        'log_evidence_tuned': _stats(final),
        'evaluations': evaluator.count, 'repeats_skipped': evaluator.repeats,
        # wall and CPU (user + system, workers included) seconds from reading the bags on
        'wall_s': round(time.perf_counter() - started, 1),
        'cpu_s': round(cpu_seconds() - cpu_started, 1), 'workers': evaluator.workers})


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {'mean': round(float(values.mean()), 2), 'std': round(float(values.std(ddof=1)), 2)
            if len(values) > 1 else 0.0, 'per_seed': [round(float(v), 2) for v in values]}


def write_parameter_file(output: Path, source: Path, tuned: dict, drives, chosen: dict) -> None:
    """The input file with its classifier_node section holding every key (tuned ones changed);
    any other section (fusion_node) kept as it was."""
    try:
        document = yaml.safe_load(Path(source).read_text()) or {}
    except (OSError, yaml.YAMLError):
        document = {}
    if not isinstance(document, dict):
        document = {}
    document.update(to_ros_parameters(tuned))
    names = ', '.join(Path(p).name for p in drives)
    header = (f'# road_classifier parameters tuned by `road_classifier tune` (maximum evidence) '
              f'on {names},\n# starting from {Path(source).name}; tuned: '
              f'{", ".join(f"{k} {v:.4g}" for k, v in chosen.items())}.\n')
    output.write_text(header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None,
                                              width=100))


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier tune'))
