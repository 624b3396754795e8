"""The friction fusion's road-type evidence into the particle weights, at a stamp fixed by the data.

The fusion computes, for each valid mu and lower bound it fuses, the measurement's likelihood
under each particle of a classifier step s (friction_fusion.fusion.type_evidence). The particles
have moved on since s: particle j of the current step descends from particle a_j(s) of step s
(the ancestors of every step since), and its association history up to s, hence its mu filter,
is its ancestor's. So its factor is the ancestor's, f_j = f_{a_j(s)}, and
:meth:`RBMCDAFilter.apply_log_factor` multiplies it into the weights.

When: a measurement stamped t is applied just before the first road measurement stamped at or
after t + ``type_evidence_delay``. The stamp, not the arrival, decides, so the live nodes and the
offline pipeline apply every factor at the same step. Live, the evidence is on its way for that
long after the tyre measurement that carried it (the fusion fuses it once the next road step is
known, a road period or two later, ms of computing); a factor that arrives after its step was
classified is applied at once, mapped the same way, and counted (``late``). Evidence of a step
older than the ancestry kept (``horizon`` steps), of another run, of a particle count that is not
the filter's or with unusable values is refused, counted by reason; the weights stay as they were.
"""
from __future__ import annotations

import heapq
from collections import deque
from itertools import count

import numpy as np

REASONS = ('other_run', 'wrong_size', 'bad_values', 'unknown_step', 'no_weight')
HORIZON_STEPS = 400        # ancestry kept: 20 s at 20 Hz


def for_filter(filt, run_id: str | None = None):
    """The filter's :class:`TypeEvidence` as its parameters set it (``type_evidence``,
    ``type_evidence_delay``), or None when it takes none."""
    params = filt.params
    return TypeEvidence(filt, params['type_evidence_delay'], run_id) if params['type_evidence'] else None


class TypeEvidence:
    """Pending road-type evidence of one classifier run, and the ancestry that maps it to the
    current particles."""

    def __init__(self, filt, delay_s: float, run_id: str | None = None, horizon: int = HORIZON_STEPS):
        self.filter = filt
        self.delay_ns = round(float(delay_s) * 1e9)
        self.run_id = run_id
        self._ancestry: deque = deque(maxlen=int(horizon))   # (step, ancestors), oldest first
        self._pending: list = []                              # heap of (apply at, arrival, step, log factor)
        self._arrival = count()
        self.last_stamp_ns: int | None = None                 # of the last road measurement classified
        self.received = 0
        self.applied = 0
        self.late = 0
        self.rejected = {reason: 0 for reason in REASONS}

    def add(self, fields) -> str | None:
        """One RoadTypeEvidence (field dict: stamp_ns, run_id, step, log_likelihood). Kept for its
        step, or applied at once if that has passed; returns None, or the reason it was refused."""
        self.received += 1
        checked = self._check(fields)
        if isinstance(checked, str):
            self.rejected[checked] += 1
            return checked
        stamp_ns, step, log_factor = checked
        due_ns = stamp_ns + self.delay_ns
        heapq.heappush(self._pending, (due_ns, next(self._arrival), step, log_factor))
        if self.last_stamp_ns is not None and due_ns <= self.last_stamp_ns:
            self.late += 1
            self.apply_due(due_ns)
        return None

    def _check(self, fields):
        """(stamp_ns, step, log factor) of usable evidence, else the reason it is refused."""
        if self.run_id is not None and str(fields.get('run_id', '')) != self.run_id:
            return 'other_run'
        try:
            log_factor = np.asarray(fields['log_likelihood'], dtype=float).reshape(-1)
            step, stamp_ns = int(fields['step']), int(fields['stamp_ns'])
        except (KeyError, TypeError, ValueError):
            return 'bad_values'
        if log_factor.size != self.filter.n:
            return 'wrong_size'
        if np.isnan(log_factor).any() or np.isposinf(log_factor).any() or np.isneginf(log_factor).all():
            return 'bad_values'
        if not self._ancestry or not self._ancestry[0][0] <= step <= self._ancestry[-1][0]:
            return 'unknown_step'
        return stamp_ns, step, log_factor

    def apply_due(self, stamp_ns: int) -> int:
        """Apply every pending factor due at or before ``stamp_ns`` (before that road measurement is
        classified). Returns how many were applied."""
        done = 0
        while self._pending and self._pending[0][0] <= stamp_ns:
            _, _, step, log_factor = heapq.heappop(self._pending)
            mapped = self._map(step, log_factor)
            if mapped is None:
                self.rejected['unknown_step'] += 1
                continue
            try:
                self.filter.apply_log_factor(mapped)
            except ValueError:
                self.rejected['no_weight'] += 1
                continue
            self.applied += 1
            done += 1
        return done

    def _map(self, step: int, log_factor: np.ndarray) -> np.ndarray | None:
        """The factor of step ``step``'s particles for the current particles (their ancestors)."""
        lineage = None
        for at, ancestors in reversed(self._ancestry):
            if at == step:
                return log_factor if lineage is None else log_factor[lineage]
            lineage = ancestors if lineage is None else ancestors[lineage]
        return None

    def record(self, stamp_ns: int, result) -> None:
        """After a classified step: its ancestors extend the lineage."""
        self.last_stamp_ns = int(stamp_ns)
        self._ancestry.append((int(result.step), np.asarray(result.ancestors)))

    def counters(self) -> dict:
        return {'type_evidence_received': self.received, 'type_evidence_applied': self.applied,
                'type_evidence_late': self.late, 'type_evidence_pending': len(self._pending),
                **{f'type_evidence_rejected_{k}': v for k, v in self.rejected.items()}}
