"""Figures of merit of a run against ground truth (plain NumPy; used by ``evaluate`` and ``plot``).

Inputs are arrays read from two bags: the input drive (``/ground_truth/road``) and the outputs
(``/road/classification``, ``/road/classification_smoothed`` (the fixed-lag marginal),
``/road/classification_retrospective`` (the final best particle's history, offline tools only),
``/friction/estimate``, ``/friction/tyre``), or the same from a run in memory
(:func:`evaluate_run`, what ``batch`` uses: it may write no bag). Outputs are matched to truth by
header stamp, exactly (every output carries the stamp of the measurement it belongs to); a tyre
measurement is compared with the truth of the most recent road measurement at or before its stamp
(the road under the car); a valid μ with an excitation span is judged on the road of its
excitation (vehicle_dynamics_estimator.truth).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from friction_io.bag import read_bag
from friction_io.cli import UserError

TRUTH_TOPIC = '/ground_truth/road'
OUTPUT_TOPICS = ('/road/classification', '/road/classification_smoothed', '/road/classification_retrospective',
                 '/friction/estimate', '/friction/tyre')


@dataclass
class Truth:
    stamp_ns: np.ndarray
    road_type: np.ndarray
    mu: np.ndarray
    clutter: np.ndarray

    def type_mu(self) -> dict[int, float]:
        """μ of each road type present (the last value seen, types may change μ over a drive)."""
        return {int(t): float(self.mu[self.road_type == t][-1]) for t in np.unique(self.road_type)}


@dataclass
class Outputs:
    classification: dict = field(default_factory=dict)   # stamp -> road_type
    smoothed: dict = field(default_factory=dict)          # fixed-lag marginal
    retrospective: dict = field(default_factory=dict)     # final best particle's history
    estimate_stamp: list = field(default_factory=list)
    estimate_mu: list = field(default_factory=list)
    estimate_var: list = field(default_factory=list)
    estimate_q: list = field(default_factory=list)
    estimate_road_type: list = field(default_factory=list)
    quantile_level: float | None = None
    estimate_type_mu: list = field(default_factory=list)
    estimate_type_var: list = field(default_factory=list)
    type_names: list = field(default_factory=list)
    tyre_stamp: list = field(default_factory=list)
    tyre_valid: list = field(default_factory=list)
    tyre_mu: list = field(default_factory=list)
    tyre_source: list = field(default_factory=list)
    tyre_slip: list = field(default_factory=list)
    tyre_force: list = field(default_factory=list)
    tyre_condition: list = field(default_factory=list)
    tyre_span: list = field(default_factory=list)        # (excitation_start_ns, excitation_end_ns)
    tyre_lower_bound: list = field(default_factory=list)
    tyre_bound_valid: list = field(default_factory=list)


def read_truth(path, required: bool = True) -> Truth | None:
    """The drive's ground truth; None for a drive without it when not ``required``."""
    rows = [(m.stamp_ns, m.msg.road_type, m.msg.mu_max, m.msg.clutter)
            for m in read_bag(path, [TRUTH_TOPIC], required=[TRUTH_TOPIC] if required else [])]
    if not rows and not required:
        return None
    if not rows:
        raise UserError(f'bag {path} has no {TRUTH_TOPIC} messages')
    stamp, road_type, mu, clutter = (np.array(c) for c in zip(*rows))
    order = np.argsort(stamp, kind='stable')
    return Truth(stamp[order].astype(np.int64), road_type[order].astype(int), mu[order].astype(float),
                 clutter[order].astype(bool))


def read_outputs(path) -> Outputs:
    out = Outputs()
    seen = set()
    for m in read_bag(path, OUTPUT_TOPICS):
        seen.add(m.topic)
        msg = m.msg
        if m.topic == '/road/classification':
            out.classification[m.stamp_ns] = int(msg.road_type)
        elif m.topic == '/road/classification_smoothed':
            out.smoothed[m.stamp_ns] = int(msg.road_type)
        elif m.topic == '/road/classification_retrospective':
            out.retrospective[m.stamp_ns] = int(msg.road_type)
        elif m.topic == '/friction/estimate':
            out.estimate_stamp.append(m.stamp_ns)
            out.estimate_mu.append(msg.mu)
            out.estimate_var.append(msg.mu_variance)
            out.estimate_q.append(getattr(msg, 'mu_lower_quantile', np.nan))
            out.estimate_road_type.append(int(msg.road_type))
            out.quantile_level = float(getattr(msg, 'quantile_level', 0.0)) or None
            out.estimate_type_mu.append(np.asarray(msg.type_mu, dtype=float))
            out.estimate_type_var.append(np.asarray(msg.type_mu_variance, dtype=float))
            out.type_names = list(getattr(msg, 'type_names', []))
        else:
            out.tyre_stamp.append(m.stamp_ns)
            out.tyre_valid.append(bool(msg.mu_valid))
            out.tyre_mu.append(msg.mu)
            out.tyre_source.append(int(msg.source))
            out.tyre_slip.append(msg.slip)
            out.tyre_force.append(msg.normalized_force)
            out.tyre_condition.append(int(getattr(msg, 'driving_condition', 0)))
            out.tyre_span.append((int(getattr(msg, 'excitation_start_ns', 0)),
                                  int(getattr(msg, 'excitation_end_ns', 0))))
            out.tyre_lower_bound.append(float(getattr(msg, 'mu_lower_bound', np.nan)))
            out.tyre_bound_valid.append(bool(getattr(msg, 'mu_lower_bound_valid', False)))
    if not seen:
        raise UserError(f'bag {path} has none of the output topics {", ".join(OUTPUT_TOPICS)}')
    return out


def misclassified(truth: Truth, classified: dict) -> dict:
    """Misclassified non-clutter road measurements (the paper's figure) and missing outputs."""
    keep = ~truth.clutter
    stamps = truth.stamp_ns[keep]
    got = np.array([classified.get(int(s), -1) for s in stamps])
    present = got >= 0
    return {'steps': int(keep.sum()), 'classified': int(present.sum()),
            'misclassified': int(np.sum(present & (got != truth.road_type[keep]))),
            'missing': int(np.sum(~present))}


def road_under_car(truth: Truth, stamps_ns) -> np.ndarray:
    """Index of the truth sample in force at each stamp (last road measurement at or before it)."""
    idx = np.searchsorted(truth.stamp_ns, np.asarray(stamps_ns, dtype=np.int64), side='right') - 1
    return np.clip(idx, 0, len(truth.stamp_ns) - 1)


def _longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of consecutive true values."""
    best = run = 0
    for flag in flags.tolist():
        run = run + 1 if flag else 0
        best = max(best, run)
    return best


def friction_figures(truth: Truth, out: Outputs) -> dict:
    if not out.estimate_stamp:
        return {'coverage': 0.0}
    est_stamp = np.asarray(out.estimate_stamp, dtype=np.int64)
    index = {int(s): i for i, s in enumerate(truth.stamp_ns)}
    matched = np.array([index.get(int(s), -1) for s in est_stamp])
    ok = matched >= 0
    mu = np.asarray(out.estimate_mu)[ok]
    true_mu = truth.mu[matched[ok]]
    err = mu - true_mu
    half = len(truth.stamp_ns) // 2
    second = matched[ok] >= half
    q = np.asarray(out.estimate_q)[ok]
    figures = {
        'coverage': float(len(set(est_stamp[ok].tolist())) / len(truth.stamp_ns)),
        'rmse': float(np.sqrt(np.mean(err ** 2))) if err.size else None,
        'rmse_second_half': float(np.sqrt(np.mean(err[second] ** 2))) if second.any() else None,
        'quantile_above_truth_fraction': float(np.mean(q > true_mu)) if q.size else None,
        # the worst the lower quantile claimed: its largest excess over the true mu (negative: never
        # above) and the longest run of consecutive road measurements with it above the truth
        'quantile_above_truth_max_excess': float(np.max(q - true_mu)) if q.size else None,
        'quantile_above_truth_longest_run': _longest_run(q > true_mu),
        'final_type_mu': {},
    }
    final = out.estimate_type_mu[-1]
    final_var = out.estimate_type_var[-1]
    names = out.type_names or [f'type_{j + 1}' for j in range(len(final))]
    for type_id, mu_true in truth.type_mu().items():
        if 1 <= type_id <= len(final):
            figures['final_type_mu'][names[type_id - 1]] = {
                'estimate': float(final[type_id - 1]), 'std': float(np.sqrt(final_var[type_id - 1])),
                'truth': mu_true, 'error': float(final[type_id - 1] - mu_true)}
    return figures


def vehicle_dynamics_figures(truth: Truth, out: Outputs) -> dict:
    valid = np.asarray(out.tyre_valid, dtype=bool)
    if not valid.size:
        return {'samples': 0, 'valid_mu': 0}
    from vehicle_dynamics_estimator.truth import mu_errors
    span = np.asarray(out.tyre_span, dtype=np.int64).reshape(-1, 2)[valid]
    err, excess = mu_errors(np.asarray(out.tyre_mu, dtype=float)[valid],
                            np.asarray(out.tyre_stamp, dtype=np.int64)[valid], span[:, 0], span[:, 1],
                            truth.stamp_ns, truth.mu)
    source = np.asarray(out.tyre_source)[valid]
    return {'samples': int(valid.size), 'valid_mu': int(valid.sum()),
            'valid_lateral': int(np.sum(source == 1)),
            'median_abs_error': float(np.median(np.abs(err))) if err.size else None,
            'overestimates_over_0.2': int(np.sum(excess > 0.2))}


def evaluate(in_bag, out_bag) -> dict:
    return figures(read_truth(in_bag), read_outputs(out_bag))


def evaluate_run(truths, results, classifications, smoothed: dict, retrospective, estimates, tyres) -> dict:
    """:func:`evaluate`'s figures from a run in memory (``offline``'s lists: truth (stamp, fields),
    road steps (stamp, result), their classification fields, step -> fixed-lag type, the final
    best history, estimate fields, tyre output fields), with no output bag to read back."""
    rows = [(stamp, f['road_type'], f['mu_max'], f['clutter']) for stamp, f in truths]
    stamp, road_type, mu, clutter = (np.array(c) for c in zip(*rows))
    order = np.argsort(stamp, kind='stable')
    truth = Truth(stamp[order].astype(np.int64), road_type[order].astype(int), mu[order].astype(float),
                  clutter[order].astype(bool))
    out = Outputs()
    steps = [s for s, _ in results]
    out.classification = {s: int(c['road_type']) for s, c in zip(steps, classifications)}
    out.smoothed = {steps[k]: int(t) for k, t in smoothed.items()}
    out.retrospective = {s: int(t) for s, t in zip(steps, retrospective)}
    for e in estimates:
        out.estimate_stamp.append(e['stamp_ns'])
        out.estimate_mu.append(e['mu'])
        out.estimate_var.append(e['mu_variance'])
        out.estimate_q.append(e['mu_lower_quantile'])
        out.estimate_type_mu.append(np.asarray(e['type_mu'], dtype=float))
        out.estimate_type_var.append(np.asarray(e['type_mu_variance'], dtype=float))
        out.type_names = list(e['type_names'])
    for t in tyres:
        out.tyre_stamp.append(t['stamp_ns'])
        out.tyre_valid.append(bool(t['mu_valid']))
        out.tyre_mu.append(t['mu'])
        out.tyre_source.append(int(t['source']))
        out.tyre_slip.append(t['slip'])
        out.tyre_force.append(t['normalized_force'])
        out.tyre_condition.append(int(t['driving_condition']))
        out.tyre_span.append((int(t['excitation_start_ns']), int(t['excitation_end_ns'])))
    return figures(truth, out)


def figures(truth: Truth, out: Outputs) -> dict:
    """Every figure of merit of one run's outputs against its truth."""
    return {
        'road_measurements': int(len(truth.stamp_ns)),
        'clutter_measurements': int(truth.clutter.sum()),
        'classification_filtered': misclassified(truth, out.classification) if out.classification else None,
        'classification_smoothed': misclassified(truth, out.smoothed) if out.smoothed else None,
        'classification_retrospective': misclassified(truth, out.retrospective) if out.retrospective else None,
        'friction': friction_figures(truth, out),
        'vehicle_dynamics': vehicle_dynamics_figures(truth, out),
    }
