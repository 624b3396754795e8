"""Core results -> dicts of message fields, shared by the node and the bag tools (friction_io
turns the same dict into an rclpy or a rosbags message, so live and offline outputs agree).

Three RoadClassification outputs, one meaning each, on line and offline alike:
/road/classification (the association marginal of each step), /road/classification_smoothed
(the fixed-lag marginal, :attr:`StepResult.smoothed`) and /road/classification_retrospective
(the final best particle's history, written by the offline tools only)."""
from __future__ import annotations

import numpy as np


def _fields(result, type_names, road_type, probabilities, best_particle_type, smoothed) -> dict:
    means = np.asarray(result.means, dtype=float)
    return {'road_type': int(road_type), 'probabilities': np.asarray(probabilities, dtype=float),
            'type_names': ['clutter', *type_names], 'effective_sample_size': float(result.ess),
            'dimension': int(means.shape[1]),
            'component_type': np.asarray(result.component_type, dtype=np.uint8),
            'region_means': means.ravel(),
            'region_covariances': np.asarray(result.covariances, dtype=float).ravel(),
            'smoothed': smoothed, 'best_particle_type': int(best_particle_type),
            'step_log_likelihood': float(result.step_log_likelihood),
            'log_evidence': float(result.log_evidence)}


def classification_fields(result, type_names) -> dict:
    """/road/classification of one step: road_type the argmax of the association marginal."""
    return _fields(result, type_names, result.road_type, result.probabilities,
                   result.best_particle_type, False)


def smoothed_fields(result, type_names, lagged: tuple) -> dict:
    """/road/classification_smoothed for ``lagged`` = (step, fixed-lag marginal, best line's
    type) as :attr:`StepResult.smoothed` or ``fixed_lag()`` give it; ``result`` is the step
    whose posterior gave it (ESS, regions, evidence); the stamp is that of ``lagged[0]``."""
    _, marginal, best_line = lagged
    marginal = np.asarray(marginal, dtype=float)
    return _fields(result, type_names, int(marginal.argmax()), marginal, best_line, True)


def retrospective_fields(result, type_names, road_type: int) -> dict:
    """/road/classification_retrospective: the final best particle's association, probabilities
    one-hot on it (one particle's history is a hard decision); ``result`` the last step."""
    probabilities = np.zeros(len(type_names) + 1)
    probabilities[int(road_type)] = 1.0
    return _fields(result, type_names, road_type, probabilities, road_type, True)


def particle_set_fields(result, run_id: str, type_names=()) -> dict:
    """ParticleSet of one step (ancestors, associations, weights with RBMCDAFilter's semantics);
    ``type_names`` the filter's road types then (they grow when a type is born)."""
    return {'run_id': run_id, 'step': int(result.step),
            'ancestors': np.asarray(result.ancestors, dtype=np.uint32),
            'associations': np.asarray(result.associations, dtype=np.uint8),
            'weights': np.asarray(result.weights, dtype=float),
            'type_names': [str(name) for name in type_names]}
