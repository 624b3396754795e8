"""The classifier's parameters: one table (defaults, units, ranges) shared by the node's
declarations and by ``load_params`` for the offline tools, and the ros__parameters YAML file.

A file written by ``road_classifier train`` holds the road model (type names, per-component
region means and covariances, measurement volume) and the filter settings; every key left
out takes the default below.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Spec:
    default: object
    description: str
    low: float | None = None       # inclusive numeric range
    high: float | None = None
    choices: tuple = ()


# Filter settings (the road model keys follow in MODEL_KEYS).
SETTINGS = {
    'particles': Spec(100, 'number of particles N', 1, 1_000_000),
    'seed': Spec(0, 'seed of the numpy random Generator (-1: from the OS)', -1, 2**31 - 1),
    'process_noise': Spec(1e-6, 'q of the region-mean random walk, Q = q I per step '
                          '[measurement units^2 per step]', 0.0, 1e6),
    'initial_mean_variance': Spec(1e-4, 'initial variance of each region mean, P0 = p0 I '
                                  '[measurement units^2]', 0.0, 1e6),
    'clutter_probability': Spec(0.02, 'prior probability p_c of a clutter measurement', 0.0, 0.999),
    # fixed+scale by default: a sensor is never as clean as on its calibration drive; one
    # sensor-wide factor learnt from every type follows it at no loss when it matches
    # (docs/design.md, "The road model")
    'noise_model': Spec('fixed+scale', 'measurement-region covariance: fixed | vb-diag | vb-full | '
                        'fixed+scale | vb-full+scale (+scale: a sensor-wide noise factor)',
                        choices=('fixed', 'vb-diag', 'vb-full', 'fixed+scale', 'vb-full+scale')),
    'vb_forgetting': Spec(0.999, 'VB forgetting factor rho per update', 0.5, 1.0),
    'vb_iterations': Spec(3, 'VB fixed-point iterations per update', 1, 100),
    'vb_prior_strength': Spec(10.0, 'initial alpha (vb-diag) or nu (vb-full): weight of the '
                              'trained covariance, in samples for vb-full (2 alpha for vb-diag)',
                              0.5, 1e9),
    'vb_scale_prior_strength': Spec(10.0, '+scale noise models: weight of the trained sensor '
                                    'noise (scale 1), in measurements of any road type',
                                    0.5, 1e9),
    'prior': Spec('gamma', 'association prior: uniform | gamma | markov',
                  choices=('uniform', 'gamma', 'markov')),
    'gamma_shape': Spec(1.0, 'shape a of the Gamma time-to-next-association prior (eq. 13)',
                        1e-3, 1e3),
    'gamma_scale': Spec(2.0, 'scale b of the Gamma prior [gamma_time_unit]', 1e-6, 1e9),
    'gamma_time_unit': Spec('steps', 'unit of the Gamma prior time: steps (road-sensor '
                            'measurements) | seconds (steps / nominal_rate_hz)',
                            choices=('steps', 'seconds')),
    'gamma_floor': Spec(0.01, 'Gamma prior: probability epsilon of a type drawn regardless of '
                        'the history (keeps types not seen for long reachable)', 0.0, 1.0),
    'nominal_rate_hz': Spec(20.0, 'nominal road-sensor rate [Hz] turning steps into seconds',
                            1e-3, 1e6),
    'markov_stay_probability': Spec(0.99, 'Markov prior: probability of keeping the last type',
                                    0.0, 1.0),
    'markov_matrix': Spec([], 'Markov prior: T x T row-stochastic matrix, row-major '
                          '(empty: built from markov_stay_probability)'),
    'resampling': Spec('systematic', 'resampling scheme: systematic | stratified',
                       choices=('systematic', 'stratified')),
    'resampling_threshold': Spec(0.5, 'resample when ESS < threshold * N', 0.0, 1.0),
    'resampling_order': Spec('previous', 'what a step resamples on: previous (the previous '
                             'weights, then propagate and draw) | adapted (the weights times '
                             "each particle's predictive likelihood of the new measurement, "
                             'then draw: fully adapted)', choices=('previous', 'adapted')),
    'fixed_lag': Spec(20, 'lag L of the on-line fixed-lag classification [steps]', 0, 100_000),
    # the regions' own motion and the sensor's common mode (docs/road-regions.md)
    'region_reversion_time': Spec(100.0, "time constant tau [s at nominal_rate_hz] of each trained "
                                  "region's mean reversion to its trained mean; 0: a random "
                                  'walk with process_noise only', 0.0, 1e6),
    'region_motion_std': Spec(0.01, "stationary standard deviation of each trained region's own "
                              'motion about its trained mean [sensor units]', 0.0, 1e3),
    'common_mode': Spec(True, "a sensor-wide gain moving every region together, learnt from "
                        'every trained-type measurement (noise models fixed and fixed+scale; '
                        'the VB models have none)'),
    'common_gain_std': Spec(0.02, 'common mode: prior standard deviation of the gain', 1e-9, 10.0),
    'common_gain_drift': Spec(0.001, 'common mode: random-walk standard deviation of the gain '
                              '[per sqrt(s)]', 0.0, 10.0),
    # road types born on line (births.py, road_classifier README "Road types born on line"); 0: off
    'birth_probability': Spec(0.002, 'prior probability p_b that a measurement starts a new road '
                              'type (0: no births)', 0.0, 0.5),
    'birth_max_types': Spec(4, 'born types (slots) each particle can hold', 1, 64),
    'birth_confirm_count': Spec(10, 'associations M a born type needs within '
                                'birth_confirm_window of its birth to be confirmed', 1, 100_000),
    'birth_confirm_window': Spec(2.0, 'S [s at nominal_rate_hz]: an unnamed birth dies this long '
                                 'after it was born', 0.05, 3600.0),
    # the friction fusion's valid mu and lower bounds as road-type evidence (type_evidence.py)
    'type_evidence': Spec(True, "multiply the particle weights by the friction fusion's road-type "
                          'evidence (/friction/road_type_evidence: each valid mu and lower bound under '
                          "each particle's own type and mu filter)"),
    # longer than a replay's in-flight window (friction_fusion replay --max-rate: 20 road
    # measurements, 1 s at 20 Hz) plus a road period, so replays apply it where offline does
    'type_evidence_delay': Spec(1.5, 'road-type evidence of a tyre measurement stamped t is applied '
                                'before the first road measurement stamped at or after t + this [s]: '
                                'the same step live and offline, if the evidence arrives within it',
                                0.0, 60.0),
    'birth_share': Spec(0.5, 'weight of the particles holding a confirmed birth at which it is '
                        'named (new_1, new_2, ...)', 0.0, 1.0),
}

MODEL_KEYS = {
    'type_names': Spec(['dry_tarmac', 'wet_tarmac', 'snow', 'ice'], 'road type names, type 1 first'),
    'dimension': Spec(3, 'dimension d of the measurement space', 1, 1000),
    'component_type': Spec([], 'road type id (1..T) of each Gaussian component'),
    'component_weight': Spec([], 'mixing weight of each component within its type'),
    'region_means': Spec([], 'component region means, row-major C x d [sensor units]'),
    'region_covariances': Spec([], 'component region covariances, row-major C x d x d '
                               '[sensor units^2]'),
    'measurement_volume': Spec(1.0, 'volume V of the measurement space; clutter density 1/V '
                               '[sensor units^d]', 1e-300, 1e300),
}

ALL_KEYS = {**SETTINGS, **MODEL_KEYS}


def validate_params(raw: dict) -> dict:
    """Defaults filled in, types and ranges checked, arrays reshaped; ValueError names the key."""
    unknown = sorted(set(raw) - set(ALL_KEYS))
    if unknown:
        raise ValueError(f'unknown parameter(s): {", ".join(unknown)}')
    params = {}
    for key, spec in ALL_KEYS.items():
        value = raw.get(key, spec.default)
        if isinstance(spec.default, bool):
            value = bool(value)
        elif isinstance(spec.default, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f'{key}: expected an integer, got {value!r}')
        elif isinstance(spec.default, float):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f'{key}: expected a number, got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'{key}: must be finite, got {value!r}')
        elif isinstance(spec.default, str):
            if value not in spec.choices:
                raise ValueError(f'{key}: {value!r} is not one of {", ".join(spec.choices)}')
        elif isinstance(spec.default, list):
            if not isinstance(value, (list, tuple, np.ndarray)):
                raise ValueError(f'{key}: expected a list, got {value!r}')
            value = list(value)
        if spec.low is not None and not spec.low <= value <= spec.high:
            raise ValueError(f'{key}: {value!r} outside [{spec.low:g}, {spec.high:g}]')
        params[key] = value
    _validate_model(params)
    return params


def _validate_model(params: dict) -> None:
    names = [str(n) for n in params['type_names']]
    if not names:
        raise ValueError('type_names: at least one road type is needed')
    if len(names) > 255:
        raise ValueError(f'type_names: {len(names)} road types, at most 255 (type ids are 8-bit '
                         'in the messages and the history)')
    params['type_names'] = names
    n_types, d = len(names), params['dimension']
    if not params['region_means']:
        raise ValueError('region_means: the road model is missing (train one with '
                         '`road_classifier train`)')
    ctype = np.asarray(params['component_type'] or range(1, n_types + 1), dtype=np.int64)
    n_comp = len(ctype)
    if np.any(ctype < 1) or np.any(ctype > n_types) or len(set(ctype.tolist())) != n_types:
        raise ValueError(f'component_type: each of the types 1..{n_types} needs a component '
                         f'and no other id is allowed')
    means = np.asarray(params['region_means'], dtype=float)
    if means.size != n_comp * d or not np.all(np.isfinite(means)):
        raise ValueError(f'region_means: needs {n_comp} x {d} finite numbers, got {means.size}')
    covs = np.asarray(params['region_covariances'], dtype=float)
    if covs.size != n_comp * d * d or not np.all(np.isfinite(covs)):
        raise ValueError(f'region_covariances: needs {n_comp} x {d} x {d} finite numbers, '
                         f'got {covs.size}')
    covs = covs.reshape(n_comp, d, d)
    if not np.allclose(covs, np.swapaxes(covs, 1, 2)) or np.any(np.linalg.eigvalsh(covs) <= 0):
        raise ValueError('region_covariances: every covariance must be symmetric positive definite')
    weight = np.asarray(params['component_weight'] or np.ones(n_comp), dtype=float)
    if weight.shape != (n_comp,) or np.any(weight <= 0):
        raise ValueError(f'component_weight: needs {n_comp} positive numbers')
    for j in range(1, n_types + 1):
        weight[ctype == j] /= weight[ctype == j].sum()
    if params['markov_matrix'] and len(params['markov_matrix']) != n_types * n_types:
        raise ValueError(f'markov_matrix: needs {n_types * n_types} entries')
    params.update(component_type=ctype, component_weight=weight,
                  region_means=means.reshape(n_comp, d), region_covariances=covs)


def read_parameter_file(path: str | Path) -> dict:
    """The classifier's ros__parameters in a parameter file: ``/**`` then ``classifier_node``."""
    from friction_io.params import load_node_parameters
    return load_node_parameters(path, 'classifier_node')


def load_params(path: str | Path) -> dict:
    """Parameter file -> validated parameter dict (ValueError naming the bad key)."""
    try:
        return validate_params(read_parameter_file(path))
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None


def default_params_path() -> Path:
    """The bundled parameter file (installed share/road_classifier/config, or the source tree)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('road_classifier')) / 'config' / 'default.yaml'
        if path.exists():
            return path
    except Exception:  # noqa: BLE001 - not installed: the source tree
        pass
    return Path(__file__).resolve().parent.parent / 'config' / 'default.yaml'


def to_ros_parameters(params: dict, node_name: str = 'classifier_node') -> dict:
    """Validated params -> the YAML mapping of a ROS 2 parameter file (plain lists, flat arrays)."""
    out = {}
    for key in ALL_KEYS:
        value = params[key]
        if isinstance(value, np.ndarray):
            value = [v.item() for v in value.ravel()]
        out[key] = value
    return {node_name: {'ros__parameters': out}}
