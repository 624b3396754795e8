"""Two output bags of one drive compared: valid mu episodes, lower quantile, misclassification.

For routes that must give the same results within a known resolution (a drive through a CAN
log and back, a live graph against ``offline``): each valid mu of the first run is paired with the
valid mu of the second whose excitation starts nearest, the lower quantiles of the estimates are
compared at equal stamps, and the misclassification counts against the drive's truth.
"""
from __future__ import annotations

import numpy as np

from .metrics import misclassified, read_outputs, read_truth


def valid_mu(out) -> list[tuple[int, float]]:
    """(excitation start [ns], mu) of every valid mu of a run's outputs, in order."""
    return [(span[0], float(mu)) for valid, mu, span in zip(out.tyre_valid, out.tyre_mu, out.tyre_span) if valid]


def pair_episodes(a: list, b: list) -> list[tuple[float, float, float]]:
    """(mu of a, mu of b, |start difference| [s]) for each episode of ``a``, paired with the one of
    ``b`` starting nearest (no pair when ``b`` is empty)."""
    if not b:
        return []
    starts = np.array([s for s, _ in b], dtype=np.int64)
    pairs = []
    for start, mu in a:
        j = int(np.argmin(np.abs(starts - start)))
        pairs.append((mu, b[j][1], abs(int(starts[j]) - start) * 1e-9))
    return pairs


def compare_runs(truth_bag, out_a, out_b) -> dict:
    """Figures of run b against run a (same drive, ``truth_bag`` holding its /ground_truth/road)."""
    truth = read_truth(truth_bag)
    a, b = read_outputs(out_a), read_outputs(out_b)
    episodes_a, episodes_b = valid_mu(a), valid_mu(b)
    pairs = pair_episodes(episodes_a, episodes_b)
    qa = dict(zip(a.estimate_stamp, a.estimate_q))
    qb = dict(zip(b.estimate_stamp, b.estimate_q))
    common = sorted(set(qa) & set(qb))
    quantile_diff = np.abs(np.array([qa[s] - qb[s] for s in common])) if common else np.array([np.nan])
    wrong = {}
    for name, run in (('a', a), ('b', b)):
        wrong[name] = {kind: misclassified(truth, getattr(run, kind))['misclassified']
                       for kind in ('classification', 'smoothed', 'retrospective')}
    return {
        'valid_mu_a': len(episodes_a), 'valid_mu_b': len(episodes_b),
        'mu_a': [round(mu, 4) for _, mu in episodes_a], 'mu_b': [round(mu, 4) for _, mu in episodes_b],
        'max_mu_difference': max((abs(x - y) for x, y, _ in pairs), default=None),
        'max_start_difference_s': max((d for _, _, d in pairs), default=None),
        'estimates_compared': len(common),
        'max_lower_quantile_difference': float(np.max(quantile_diff)),
        'share_lower_quantile_within_0_01': float(np.mean(quantile_diff <= 0.01)),
        'final_lower_quantile_difference': float(quantile_diff[-1]),
        'mean_lower_quantile_difference': float(np.mean(quantile_diff)),
        'misclassified_a': wrong['a'], 'misclassified_b': wrong['b'],
    }
