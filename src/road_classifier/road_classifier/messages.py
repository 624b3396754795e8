"""Core results -> dicts of message fields, shared by the node and the bag tool (friction_io
turns the same dict into an rclpy or a rosbags message, so live and offline outputs agree)."""
from __future__ import annotations

import numpy as np


def classification_fields(result, type_names, smoothed_type: int | None = None) -> dict:
    """RoadClassification of one step. With ``smoothed_type`` (fixed-lag or final best particle)
    the message is the smoothed one: road_type that type, probabilities one-hot on it (a single
    particle's history is a hard decision), region estimates those of ``result``."""
    probabilities = np.asarray(result.probabilities, dtype=float)
    road_type = int(result.road_type)
    if smoothed_type is not None:
        road_type = int(smoothed_type)
        probabilities = np.zeros_like(probabilities)
        probabilities[road_type] = 1.0
    means = np.asarray(result.means, dtype=float)
    return {'road_type': road_type, 'probabilities': probabilities,
            'type_names': ['clutter', *type_names], 'effective_sample_size': float(result.ess),
            'dimension': int(means.shape[1]),
            'component_type': np.asarray(result.component_type, dtype=np.uint8),
            'region_means': means.ravel(),
            'region_covariances': np.asarray(result.covariances, dtype=float).ravel(),
            'smoothed': smoothed_type is not None}


def particle_set_fields(result, run_id: str) -> dict:
    """ParticleSet of one step (ancestors, associations, weights with RBMCDAFilter's semantics)."""
    return {'run_id': run_id, 'step': int(result.step),
            'ancestors': np.asarray(result.ancestors, dtype=np.uint32),
            'associations': np.asarray(result.associations, dtype=np.uint8),
            'weights': np.asarray(result.weights, dtype=float)}
