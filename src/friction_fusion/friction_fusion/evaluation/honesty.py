"""Is the published lower quantile ever above the true mu? Figures of a run against ground truth.

The worst thing the system can publish is a lower quantile above the true friction: a braking
system that trusts it brakes too late. These figures say how often, by how much, and how far
below the truth the quantile stays where it is honest (a quantile made safe by being low
everywhere is not useful either). "After the first valid mu" of a surface: from the first valid
mu whose excitation lay on that surface on, when the system has had the chance to learn it.
Used by tools/bench/evidence_faults.py and the tests of evidence that may be wrong.
"""
from __future__ import annotations

import numpy as np

from .metrics import read_outputs, read_truth, road_under_car


def read_run(in_bag, out_bag) -> dict:
    """Truth of the drive and the run's estimates, valid mu and lower bounds (as
    :func:`.metrics.read_outputs` reads them), as arrays."""
    truth, out = read_truth(in_bag), read_outputs(out_bag)
    stamps = np.array(out.tyre_stamp, dtype=np.int64)
    ends = np.array([end for _, end in out.tyre_span], dtype=np.int64).reshape(-1)
    ends = np.where(ends > 0, ends, stamps)               # no span: the road at the stamp
    valid = np.array(out.tyre_valid, dtype=bool)
    bound = np.array(out.tyre_bound_valid, dtype=bool) & ~valid
    return {'truth': truth, 'stamp': np.array(out.estimate_stamp, dtype=np.int64), 'q': np.array(out.estimate_q),
            'mu': np.array(out.estimate_mu), 'valid_stamp': stamps[valid],
            'valid_mu': np.array(out.tyre_mu)[valid] if valid.size else np.zeros(0),
            'valid_span_end': ends[valid],
            'bound': np.array(out.tyre_lower_bound)[bound] if bound.size else np.zeros(0),
            'bound_span_end': ends[bound]}


def honesty_figures(run: dict, tolerance: float = 1e-9) -> dict:
    """Share of road measurements whose lower quantile is above the true mu (overall and per
    surface id), its largest excess after each surface's first valid mu, the median distance of
    the quantile below the truth after it, and the valid mu's and the bounds' errors."""
    truth = run['truth']
    index = {int(s): k for k, s in enumerate(truth.stamp_ns.tolist())}
    rows = np.array([index.get(int(s), -1) for s in run['stamp'].tolist()], dtype=np.int64)
    keep = rows >= 0
    rows, q, stamp = rows[keep], run['q'][keep], run['stamp'][keep]
    true_mu, surface = truth.mu[rows], truth.road_type[rows]
    above = q > true_mu + tolerance
    valid_surface = (truth.road_type[road_under_car(truth, run['valid_span_end'])]
                     if run['valid_span_end'].size else np.zeros(0, dtype=np.int64))
    per_surface = {}
    for s in np.unique(surface).tolist():
        on = surface == s
        first = run['valid_stamp'][valid_surface == s]
        after = on & (stamp >= first.min()) if first.size else np.zeros_like(on)
        per_surface[int(s)] = {
            'steps': int(on.sum()),
            'above_fraction': float(above[on].mean()) if on.any() else 0.0,
            'max_excess_after_first_valid': float(np.max(q[after] - true_mu[after])) if after.any() else None,
            'median_gap_after_first_valid': float(np.median(true_mu[after] - q[after])) if after.any() else None,
        }
    valid_truth = truth.mu[road_under_car(truth, run['valid_span_end'])] if run['valid_mu'].size else np.zeros(0)
    error = run['valid_mu'] - valid_truth
    bound_truth = truth.mu[road_under_car(truth, run['bound_span_end'])] if run['bound'].size else np.zeros(0)
    gaps = [v['median_gap_after_first_valid'] for v in per_surface.values()
            if v['median_gap_after_first_valid'] is not None]
    excess = [v['max_excess_after_first_valid'] for v in per_surface.values()
              if v['max_excess_after_first_valid'] is not None]
    return {
        'steps': int(rows.size),
        'rmse': float(np.sqrt(np.mean((run['mu'][keep] - true_mu) ** 2))) if rows.size else None,
        'above_fraction': float(above.mean()) if rows.size else 0.0,
        'max_excess_after_first_valid': max(excess) if excess else None,
        'median_gap_after_first_valid': float(np.median(gaps)) if gaps else None,
        'per_surface': per_surface,
        'valid_mu': int(error.size),
        'valid_median_abs_error': float(np.median(np.abs(error))) if error.size else None,
        'valid_abs_errors': np.abs(error).tolist(),
        'valid_max_over': float(error.max()) if error.size else None,
        'bounds': int(run['bound'].size),
        'bounds_above_truth': int(np.count_nonzero(run['bound'] > bound_truth + tolerance)),
        'bound_max_over': float((run['bound'] - bound_truth).max()) if run['bound'].size else None,
    }

