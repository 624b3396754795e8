"""Where the RMSE of mu (road under the car) comes from: a decomposition of its squared
error over a drive, by true surface visit and by cause, and two floors. Not a test.

usage: tools/bench/rmse_breakdown.py IN_BAG OUT_BAG [--params FILE] [--steps FILE]
       tools/bench/rmse_breakdown.py --work DIR RUN [RUN ...]     (RUN = drive:seed, tools/bench/bench_friction.py's layout)

One JSON line per run: rmse, parts (each cause's share of the squared error), misclassified (share
of steps whose published road type is not the true one), oracle_rmse, ident_rmse and per visit the
same with valid_mu (valid mu excited there), first_valid_s, best_bound.

IN_BAG holds /ground_truth/road, OUT_BAG is `friction_fusion offline`'s output (its /road/particles
and /friction/tyre); --params the file the run used (its fusion_node section). The fusion is
replayed from OUT_BAG's two input streams through :class:`FusionPipeline` (the object offline and
the node run; ``reproduced``: its estimates equal the bag's. With a changed fusion installed it
measures that fusion on the run's inputs, and ``bag_rmse`` is the run's own), and at every road
step the published mu, the mixture over particles of each particle's own type
sum_i w_i mu_i(k_i), is split exactly into four additive parts of its error e = mu - mu_true:

  a  misclassification: sum over particles on a wrong type of w_i (mu_i(k_i) - mu_i(t))
  d  clutter / unknown road: the same over particles with no type (none yet, an unknown road, or
     a born type no mu reached), which the estimate gives the conservative type's mu
  b  right type, no valid mu yet: sum over particles whose true type t has fused no valid mu
     of w_i (mu_i(t) - mu_true) (its prior, or its prior truncated at a lower bound: b_bound)
  c  right type, valid mu learnt but wrong: the same over the particles where t has one

(mu_i(j): particle i's type-j Gaussian, truncated at its floor, mean.) Each part's share of the
squared error is e * e_x: the parts' Shapley values of e^2 = (sum_x e_x)^2, summing to e^2 exactly
(a share is negative where that part cancels another).

Floors:
  oracle   the same fusion and tyre stream fed the TRUE road type at every road step (one particle
           of weight 1): the RMSE left with a perfect classifier
  ident    identifiability: an estimator that knows the true type and, from the first valid mu
           excited on a surface (most of its excitation span on it) on, its mu exactly; before it,
           the prior of that type truncated at the highest lower bound excited on the surface so
           far. No estimator that uses these priors and these tyre measurements honestly (a type's
           mu moves off its prior only on data from that type) can do better.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PARTS = ('a', 'd', 'b', 'c')
NS = 1_000_000_000


def fusion_params(params_path):
    from friction_fusion.fusion.params import node_section
    from friction_fusion.offline.pipeline import fusion_parameters, read_yaml
    return fusion_parameters(node_section(read_yaml(Path(params_path)), 'fusion_node') if params_path else {})


def read_streams(out_bag):
    """(events [(stamp, order, kind, fields)], estimates [fields]) of an offline output bag."""
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    events, estimates = [], []
    for order, m in enumerate(read_bag(out_bag, ['/friction/tyre', '/road/particles', '/friction/estimate'],
                                       required=['/friction/tyre', '/road/particles'])):
        fields = message_to_fields(m.msg)
        if m.topic == '/friction/estimate':
            estimates.append(fields)
        else:
            events.append((int(fields['stamp_ns']), order, 'tyre' if m.topic == '/friction/tyre' else 'step',
                           fields))
    events.sort(key=lambda e: (e[0], e[1]))
    return events, estimates


def make_tracing_fusion(params):
    """A FrictionFusion that also tracks, per particle and type, whether a valid mu was fused."""
    from friction_fusion.fusion.fusion import FrictionFusion

    class TracingFusion(FrictionFusion):
        learnt = None

        def fuse_measurement(self, stamp_ns, mu, variance, excitation_start_ns=0, excitation_end_ns=0):
            if self.m is None:
                return super().fuse_measurement(stamp_ns, mu, variance, excitation_start_ns, excitation_end_ns)
            self._predict_to(stamp_ns)          # the prediction now, so P changes below only by updates
            before = self.P.copy()
            updated = super().fuse_measurement(stamp_ns, mu, variance, excitation_start_ns, excitation_end_ns)
            self.learnt |= self.P < before
            return updated

        def apply_step(self, stamp_ns, run_id, step, ancestors, associations, weights, type_names=()):
            n = int(weights.size)
            consistent = (self.m is not None and run_id == self.run_id and self.step is not None
                          and step == self.step + 1 and n == self.n_particles
                          and int(ancestors.max()) < self.n_particles)
            if consistent:
                self.learnt = self.learnt[ancestors]
            else:   # a re-initialised mirror: a type counts as learnt if most of the weight had learnt it
                share = (self.weights @ self.learnt) if self.learnt is not None else np.zeros(len(self.prior_m))
                self.learnt = np.tile(share > 0.5, (n, 1))
            estimate = super().apply_step(stamp_ns, run_id, step, ancestors, associations, weights, type_names)
            if self.learnt.shape[1] < self.n_types:
                self.learnt = np.hstack([self.learnt, np.zeros((n, self.n_types - self.learnt.shape[1]), bool)])
            return estimate

    return TracingFusion(params)


def split_error(fusion, estimate, true_type: int, true_mu: float) -> dict:
    """The estimate's error mu - true_mu as the four additive parts a, d, b, c (and b_bound)."""
    from friction_fusion.fusion.mixture import truncated_moments
    w = fusion.weights
    mean, _ = truncated_moments(fusion.m, fusion.P, fusion.floor)
    rows = np.arange(w.size)
    e = float(estimate['mu']) - true_mu
    parts = dict.fromkeys((*PARTS, 'b_bound'), 0.0)
    if not 1 <= true_type <= fusion.n_types:        # a surface no type stands for: all clutter/unknown
        parts['d'] = e
        return {'e': e, **parts}
    t = true_type - 1
    ref = mean[:, t]
    conservative = int(np.argmin(estimate['type_mu_lower_quantile']))
    if estimate['road_type'] == 0:                   # the estimate is the conservative type's mixture
        parts['d'] = float(estimate['mu']) - float(w @ ref)
    else:
        fallback = (fusion.known <= 0)
        columns = np.where(fallback, conservative, fusion.known - 1)
        fallback |= ~fusion.measured[rows, columns]
        columns = np.where(fallback, conservative, columns)
        own = mean[rows, columns]
        wrong = ~fallback & (columns != t)
        parts['a'] = float(np.sum(w[wrong] * (own - ref)[wrong]))
        parts['d'] = float(np.sum(w[fallback] * (own - ref)[fallback]))
    learnt = fusion.learnt[:, t]
    parts['c'] = float(np.sum(w[learnt] * (ref[learnt] - true_mu)))
    parts['b'] = float(np.sum(w[~learnt] * (ref[~learnt] - true_mu)))
    bounded = ~learnt & (fusion.floor[:, t] > 0)
    parts['b_bound'] = float(np.sum(w[bounded] * (ref[bounded] - true_mu)))
    return {'e': e, **parts}


def replay(params, events, step_fields, truth_at, on_step=None, fusion=None):
    """Feed the events (tyre fields / particle-set fields via ``step_fields``) to a FusionPipeline;
    ``on_step(fusion, estimate)`` after each estimate. Returns the estimates."""
    from friction_fusion.fusion import FusionPipeline
    pipeline = FusionPipeline(params)
    if fusion is not None:
        pipeline.fusion = fusion
    estimates = []

    def take(ready):
        for estimate in ready:
            estimates.append(estimate)
            if on_step is not None:
                on_step(pipeline.fusion, estimate)

    for stamp, _, kind, fields in events:
        if kind == 'tyre':
            take(pipeline.add_tyre(fields))
        else:
            take(pipeline.add_particles(step_fields(fields)))
    take(pipeline.flush())
    return estimates


def truncated_mean(m, v, floor):
    from friction_fusion.fusion.mixture import truncated_moments
    return float(truncated_moments(np.array([m]), np.array([v]), np.array([floor]))[0][0])


def identifiability(params, events, truth, steps):
    """Per road step (stamps ``steps``) the identifiability floor's error, and per surface the
    stamp of its first valid mu and the bounds excited on it."""
    t_stamp, t_type = truth['stamp'], truth['type']

    def in_force(ns):
        return int(np.clip(np.searchsorted(t_stamp, ns, side='right') - 1, 0, t_stamp.size - 1))

    def excited(fields):
        """(middle of the excitation span, the true surface under most of it): the fusion updates
        the type a particle held longest over the span (a fit across a change is informative of
        it, kalman.update_mixed_span), so the floor counts it as identifying that surface."""
        start, end = int(fields.get('excitation_start_ns', 0)), int(fields.get('excitation_end_ns', 0))
        stamp = int(fields['stamp_ns'])
        if start <= 0 or end < start:
            start = end = stamp
        first, last = in_force(start), in_force(end)
        return start + (end - start) // 2, int(np.bincount(t_type[first:last + 1]).argmax())

    # first_valid: type -> publication stamp; valid: (middle, type); bounds: (stamp, middle, type, bound)
    first_valid, valid, bounds = {}, [], []
    for stamp, _, kind, fields in events:
        if kind != 'tyre':
            continue
        if fields.get('mu_valid'):
            middle, ty = excited(fields)
            first_valid.setdefault(ty, stamp)
            valid.append((middle, ty))
        elif fields.get('mu_lower_bound_valid') and np.isfinite(fields.get('mu_lower_bound', np.nan)) \
                and fields['mu_lower_bound'] > 0:
            bounds.append((stamp, *excited(fields), float(fields['mu_lower_bound'])))
    prior_m = list(params.prior_mu)
    prior_v = list(params.prior_mu_variance)
    errors = np.zeros(len(steps))
    cache = {}
    for k, (stamp, ty, mu) in enumerate(steps):
        if ty in first_valid and first_valid[ty] <= stamp:
            continue
        if not 1 <= ty <= len(prior_m):
            errors[k] = np.nan
            continue
        best = max([b for s, _, t, b in bounds if t == ty and s <= stamp], default=0.0)
        key = (ty, best)
        if key not in cache:
            cache[key] = truncated_mean(prior_m[ty - 1], prior_v[ty - 1], best)
        errors[k] = cache[key] - mu
    return errors, first_valid, valid, bounds


def visits_of(types, clutter):
    """(start, stop) index ranges of the runs of one true road type (clutter flags ignored)."""
    edges = np.flatnonzero(np.diff(types)) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [types.size]])
    return list(zip(starts.tolist(), stops.tolist()))


def breakdown(in_bag, out_bag, params_path=None, steps_out: list | None = None) -> dict:
    from friction_fusion.evaluation.metrics import read_truth
    params = fusion_params(params_path)
    truth_obj = read_truth(in_bag)
    truth = {'stamp': truth_obj.stamp_ns, 'type': truth_obj.road_type, 'mu': truth_obj.mu}
    index = {int(s): i for i, s in enumerate(truth_obj.stamp_ns)}
    events, bag_estimates = read_streams(out_bag)
    names = list(params.type_names)

    rows = []

    def on_step(fusion, estimate):
        i = index.get(int(estimate['stamp_ns']))
        if i is None:
            return
        ty, mu = int(truth_obj.road_type[i]), float(truth_obj.mu[i])
        row = split_error(fusion, estimate, ty, mu)
        row.update(i=i, type=ty, mu_true=mu, published=int(estimate['road_type']),
                   p_true=float(fusion.road_type_posterior()[ty]) if ty <= fusion.n_types else 0.0)
        rows.append(row)

    fusion = make_tracing_fusion(params)
    estimates = replay(params, events, lambda f: f, index, on_step, fusion)
    replayed = np.array([e['mu'] for e in estimates])
    published = np.array([e['mu'] for e in bag_estimates])
    # the replay is the installed fusion: equal to the bag's when the run used it, else the
    # decomposition is of the installed fusion on the run's inputs (and the bag's RMSE is printed)
    reproduced = bool(replayed.shape == published.shape and np.allclose(replayed, published, atol=1e-9, rtol=0))
    bag_mu = {int(f['stamp_ns']): float(f['mu']) for f in bag_estimates}
    bag_err = np.array([bag_mu[int(truth_obj.stamp_ns[r['i']])] - r['mu_true'] for r in rows
                        if int(truth_obj.stamp_ns[r['i']]) in bag_mu])

    e = np.array([r['e'] for r in rows])
    parts = {x: np.array([r[x] for r in rows]) for x in (*PARTS, 'b_bound')}
    closure = float(np.max(np.abs(e - sum(parts[x] for x in PARTS)))) if e.size else 0.0
    total = float(np.sum(e ** 2))
    n = e.size

    def shares(sel):
        return {x: round(float(np.sum(e[sel] * parts[x][sel])) / total, 4) if total else 0.0
                for x in (*PARTS, 'b_bound')}

    # floor (i): the true road type, one particle, the same tyre stream
    run_id = 'oracle'
    counter = {'step': 0}

    def oracle_fields(fields):
        i = index.get(int(fields['stamp_ns']))
        ty = int(truth_obj.road_type[i]) if i is not None else 0
        step = counter['step']
        counter['step'] += 1
        return {'stamp_ns': int(fields['stamp_ns']), 'run_id': run_id, 'step': step,
                'ancestors': np.zeros(1, np.int64), 'associations': np.array([ty], np.int64),
                'weights': np.ones(1), 'type_names': list(fields.get('type_names', []))}

    oracle = replay(params, events, oracle_fields, index)
    oracle_err = np.array([e_['mu'] - truth_obj.mu[index[int(e_['stamp_ns'])]] for e_ in oracle
                           if int(e_['stamp_ns']) in index])
    steps = [(int(truth_obj.stamp_ns[r['i']]), r['type'], r['mu_true']) for r in rows]
    ident, first_valid, valid, bounds = identifiability(params, events, truth, steps)

    t0 = int(truth_obj.stamp_ns[0])
    step_types = np.array([r['type'] for r in rows])
    step_index = np.array([r['i'] for r in rows])
    visits = []
    for a, b in visits_of(step_types, None):
        sel = np.zeros(n, bool)
        sel[a:b] = True
        ty = int(step_types[a])
        start_ns, stop_ns = int(truth_obj.stamp_ns[step_index[a]]), int(truth_obj.stamp_ns[step_index[b - 1]])
        # excited on the visit (the middle of the excitation span inside it)
        in_visit = [bd for _, mid, t, bd in bounds if t == ty and start_ns <= mid <= stop_ns]
        valid_in_visit = sum(1 for mid, t in valid if t == ty and start_ns <= mid <= stop_ns)
        valid_before = ty in first_valid and first_valid[ty] <= stop_ns
        visits.append({
            'surface': names[ty - 1] if 1 <= ty <= len(names) else f'type_{ty}',
            't': [round((start_ns - t0) / NS, 1), round((stop_ns - t0) / NS, 1)],
            'mu_true': round(float(rows[a]['mu_true']), 3),
            'share': round(float(np.sum(e[sel] ** 2)) / total, 4) if total else 0.0,
            'rmse': round(float(np.sqrt(np.mean(e[sel] ** 2))), 4),
            'parts': shares(sel),
            'misclassified': round(float(np.mean(np.array([r['published'] for r in rows[a:b]]) != ty)), 4),
            'mean_p_true': round(float(np.mean([r['p_true'] for r in rows[a:b]])), 3),
            'valid_mu': valid_in_visit,
            'first_valid_s': (round((first_valid[ty] - t0) / NS, 1) if valid_before else None),
            'best_bound': round(max(in_visit), 3) if in_visit else None,
            'ident_rmse': round(float(np.sqrt(np.nanmean(ident[sel] ** 2))), 4),
            'oracle_rmse': None,
        })
    # oracle per visit: its estimates are on the same stamps
    oracle_by_stamp = {int(e_['stamp_ns']): e_['mu'] for e_ in oracle}
    for v, (a, b) in zip(visits, visits_of(step_types, None)):
        err = [oracle_by_stamp[int(truth_obj.stamp_ns[r['i']])] - r['mu_true'] for r in rows[a:b]
               if int(truth_obj.stamp_ns[r['i']]) in oracle_by_stamp]
        v['oracle_rmse'] = round(float(np.sqrt(np.mean(np.square(err)))), 4) if err else None
    if steps_out is not None:      # the per-step parts, for a closer look
        steps_out.extend({'t': round((int(truth_obj.stamp_ns[r['i']]) - t0) / NS, 3),
                          **{k: r[k] for k in ('type', 'mu_true', 'published', 'p_true', 'e', *PARTS, 'b_bound')},
                          'clutter': bool(truth_obj.clutter[r['i']]), 'ident': float(ident[k])}
                         for k, r in enumerate(rows))
    return {
        'in': str(in_bag), 'out': str(out_bag), 'steps': n,
        'rmse': round(float(np.sqrt(total / n)), 4) if n else None,
        'reproduced': reproduced,
        'bag_rmse': round(float(np.sqrt(np.mean(bag_err ** 2))), 4) if bag_err.size else None,
        'parts': shares(np.ones(n, bool)),
        'closure': closure,
        'misclassified': round(float(np.mean(np.array([r['published'] for r in rows]) != step_types)), 4),
        'oracle_rmse': round(float(np.sqrt(np.mean(oracle_err ** 2))), 4),
        'ident_rmse': round(float(np.sqrt(np.nanmean(ident ** 2))), 4),
        'visits': visits,
    }


def bench_layout(work: Path, run: str):
    from friction_io.cli import UserError
    drive, _, seed = run.partition(':')
    if not drive or not seed.isdigit():
        raise UserError(f'{run!r}: a run is drive:seed, e.g. noisy:3')
    d = work / f'{drive}_{seed}'
    in_bag = ROOT / 'bags' / drive if (ROOT / 'bags' / drive).is_dir() else d / 'in'
    params = d / 'Pc.yaml'
    return in_bag, work / f'{drive}_{seed}_out', params if params.exists() else None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('bags', nargs='*', help='IN_BAG OUT_BAG, or drive:seed runs with --work')
    parser.add_argument('--params', help='the parameter file the run used (its fusion_node section)')
    parser.add_argument('--work', help="tools/bench/bench_friction.py's work directory: arguments are drive:seed")
    parser.add_argument('--steps', help='also write every road step\'s parts, one JSON line each, to this file')
    args = parser.parse_args(argv)
    if args.work:
        jobs = [(run, *bench_layout(Path(args.work), run)) for run in args.bags]
    elif len(args.bags) == 2:
        jobs = [('run', Path(args.bags[0]), Path(args.bags[1]), args.params)]
    else:
        parser.error('give IN_BAG OUT_BAG, or --work DIR and drive:seed runs')
    steps_file = open(args.steps, 'w') if args.steps else None
    for name, in_bag, out_bag, params in jobs:
        steps = [] if steps_file else None
        print(json.dumps({'run': name, **breakdown(in_bag, out_bag, params, steps)}), flush=True)
        for step in steps or []:
            steps_file.write(json.dumps({'run': name, **step}) + '\n')
    if steps_file:
        steps_file.close()
    return 0


if __name__ == '__main__':
    from friction_io.cli import run_cli
    sys.exit(run_cli(main, prog='rmse_breakdown'))
