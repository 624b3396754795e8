"""A fusion pipeline fed a hand-made drive: every particle on one road type, road steps every
50 ms, tyre samples every 10 ms (none valid unless given), in stamp order as the node takes them."""
from __future__ import annotations

import numpy as np

MS = 1_000_000


def one_type_drive(params, association: int, seconds: float, tyre_fields: dict, n: int = 20):
    """(last estimate, counters) of ``FusionPipeline(params)`` over ``seconds`` of drive on type
    ``association`` (1-based); ``tyre_fields`` {sample index: fields added to that tyre sample}."""
    from friction_fusion.fusion import FusionPipeline
    pipeline = FusionPipeline(params)
    events = []
    for k in range(int(round(seconds * 20)) + 1):
        events.append((50 * MS * k, 0, {'stamp_ns': 50 * MS * k, 'run_id': 'r', 'step': k,
                                        'ancestors': np.arange(n), 'associations': np.full(n, association),
                                        'weights': np.full(n, 1.0 / n)}))
    for j in range(int(round(seconds * 100)) + 1):
        fields = {'stamp_ns': 10 * MS * j, 'mu': float('nan'), 'mu_variance': float('nan'), 'mu_valid': False}
        fields.update(tyre_fields.get(j, {}))
        events.append((fields['stamp_ns'], 1, fields))
    estimates = []
    for _, kind, fields in sorted(events, key=lambda e: (e[0], e[1])):
        estimates += pipeline.add_particles(fields) if kind == 0 else pipeline.add_tyre(fields)
    estimates += pipeline.flush()
    return estimates[-1], pipeline.counters()
