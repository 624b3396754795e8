"""Valid μ against ground truth (for the bag tools' summaries; plain NumPy).

The truth in force at a time is the last RoadTruth stamped at or before it (the road under the
car: the sensor samples the road at the front axle). A valid μ describes the road the tyres were
on during its excitation (``excitation_start_ns``..``excitation_end_ns``), not the road at the
sample that completed the fit, so:
- its error is against the truth at the middle of the excitation;
- it overestimates when it exceeds even the highest true μ met during the excitation.
Without an excitation span (0, 0) the message stamp stands for both.
"""
from __future__ import annotations

import numpy as np


def mu_errors(mu, stamp_ns, start_ns, end_ns, truth_stamp_ns, truth_mu):
    """(error against the truth mid-excitation, excess over the span's highest truth), arrays."""
    mu = np.asarray(mu, dtype=float)
    stamp = np.asarray(stamp_ns, dtype=np.int64)
    start = np.asarray(start_ns, dtype=np.int64)
    end = np.asarray(end_ns, dtype=np.int64)
    no_span = (start <= 0) | (end < start)
    start = np.where(no_span, stamp, start)
    end = np.where(no_span, stamp, end)
    order = np.argsort(np.asarray(truth_stamp_ns, dtype=np.int64), kind='stable')
    t = np.asarray(truth_stamp_ns, dtype=np.int64)[order]
    truth = np.asarray(truth_mu, dtype=float)[order]
    if mu.size == 0 or t.size == 0:
        return np.zeros(0), np.zeros(0)

    def in_force(times):
        return np.clip(np.searchsorted(t, times, side='right') - 1, 0, t.size - 1)

    middle = in_force(start + (end - start) // 2)
    first, last = in_force(start), in_force(end)
    # highest truth over [first, last] per estimate: a running maximum restarted at each first
    highest = np.array([truth[a:b + 1].max() for a, b in zip(first, last)])
    return mu - truth[middle], mu - highest
