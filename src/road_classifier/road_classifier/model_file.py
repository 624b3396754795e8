"""Keeping what was learnt: the classifier's current road model as a parameter file.

:func:`current_model` turns a filter's parameters and its latest step into the parameters of
a filter that starts from what this one knows now: the trained types and those born on line
(``new_1``, ...) as types of their own, each with the region mean and covariance the particles
hold (weighted over them, as ``/road/classification`` reports them). :func:`write_model`
writes it as a ``classifier_node`` section (every key, as ``road_classifier train`` does) and,
given the fusion's estimate, a ``fusion_node`` section whose prior mu of each type is the
fusion's current mixture mean and variance. Both the nodes and the offline tools accept the
file; ``road_classifier train --model`` retrains it and renames its types (retrain.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from .params import to_ros_parameters, validate_params


def current_model(params: dict, result, type_names) -> dict:
    """Validated parameters of the model a filter holds at ``result`` (a StepResult)."""
    model = dict(params)
    component_type = np.asarray(result.component_type, dtype=np.int64)
    trained = len(params['component_type'])
    weights = np.concatenate([np.asarray(params['component_weight'], dtype=float),
                              np.ones(len(component_type) - trained)])
    model.update(type_names=list(type_names), component_type=component_type.tolist(),
                 component_weight=weights.tolist(),
                 region_means=np.asarray(result.means, dtype=float).ravel().tolist(),
                 region_covariances=np.asarray(result.covariances, dtype=float).ravel().tolist())
    return validate_params(model)


def write_model(path, params: dict, result, type_names, fusion_estimate: dict | None = None,
                comment: str = '', fusion_process_noise=None) -> dict:
    """Write :func:`current_model` (and the fusion's mu of each type) to ``path``; returns the
    document written. ``fusion_process_noise``: the fusion's process noise of each type (born
    ones included), written with the estimate so the section configures the fusion whole."""
    document = to_ros_parameters(current_model(params, result, type_names))
    if fusion_estimate is not None:
        document['fusion_node'] = {'ros__parameters': {
            'type_names': list(type_names),
            'prior_mu': [float(v) for v in fusion_estimate['type_mu']],
            'prior_mu_variance': [float(v) for v in fusion_estimate['type_mu_variance']]}}
        if fusion_process_noise is not None:
            document['fusion_node']['ros__parameters']['process_noise'] = [
                float(v) for v in fusion_process_noise]
    text = yaml.safe_dump(document, sort_keys=False, width=100)
    header = '# road model saved on line (road_classifier model_file)' + (f': {comment}' if comment else '')
    Path(path).write_text(header + '\n' + text)
    return document
