"""Scenarios: YAML files of surfaces, segment schedule, car, driver, noise and road sensor.

Every scenario is ``scenarios/defaults.yaml`` with the scenario file merged over it (mappings key
by key, except a surface's ``region`` and ``segments``; everything else replaced), then checked: unknown keys, wrong types, non-positive values
and covariances that are not positive definite are refused with a :class:`ScenarioError` that
names the file and the key.
"""
from __future__ import annotations

import copy
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import yaml

from friction_io.cli import UserError
from vehicle_dynamics_estimator.vehicle import VehicleParameters

from .can_faults import parse_faults
from .tyre import MAGIC_FORMULA, TYRE_MODELS, TyreModel

SCENARIO_DIR = Path(__file__).resolve().parent / 'scenarios'
STANDARD_IDS = {'dry_tarmac': 1, 'wet_tarmac': 2, 'snow': 3, 'ice': 4}  # RoadTruth constants


class ScenarioError(UserError, ValueError):
    """A scenario that cannot be loaded: one line naming the file and the offending key."""


@dataclass(frozen=True)
class Region:
    """Road-sensor measurement region of one surface: a Gaussian mixture (one mode by default)."""
    weights: np.ndarray       # (K,)
    means: np.ndarray         # (K, d)
    covariances: np.ndarray   # (K, d, d)


@dataclass(frozen=True)
class Surface:
    name: str
    id: int
    mu: float
    slip_stiffness: float
    cornering_stiffness: float
    region: Region
    tyre: TyreModel = TyreModel()   # the longitudinal curve (brush unless the surface says)


@dataclass(frozen=True)
class CarParameters:
    radius_mismatch: float
    track_width: float
    engine_power: float
    max_driveshaft_torque: float
    driveline_time_constant: float
    traction_control_limit: float
    abs_limit: float
    brake_front_share: float
    rolling_resistance: float
    drag_area: float
    air_density: float
    rear_cornering_factor: float
    yaw_time_constant: float
    lateral_limit: float
    initial_speed: float
    torque_signal_gain: float
    combined_slip: bool = False     # friction ellipse: curves take their share of the friction


@dataclass(frozen=True)
class DriverParameters:
    cruise_speed: tuple
    cruise_duration: tuple
    speed_gain: float
    cruise_max_acceleration: float
    probabilities: dict
    accelerate_acceleration: tuple
    accelerate_duration: tuple
    launch_speed: tuple
    launch_deceleration: float
    launch_duration: tuple
    brake_deceleration: tuple
    brake_duration: tuple
    coast_duration: tuple
    strong_episodes_per_segment: int
    curve_rate: float
    curve_duration: tuple
    curve_lateral_acceleration: tuple
    max_speed: float
    min_speed: float
    caution_mu: float


@dataclass(frozen=True)
class NoiseParameters:
    wheel_speed: float
    driveshaft_torque_relative: float
    driveshaft_torque_absolute: float
    steering_angle: float
    yaw_rate: float
    longitudinal_acceleration: float
    lateral_acceleration: float
    longitudinal_acceleration_available: bool


@dataclass(frozen=True)
class RoadSensorParameters:
    clutter_rate: float
    clutter_margin: float
    drift_std: float
    drift_time_constant: float
    noise_scale: float        # factor on every region's standard deviation (the measured sensor)
    drift_scale: float        # factor on drift_std

    @property
    def drift(self) -> float:
        """Stationary standard deviation of the region-mean drift: drift_std x drift_scale."""
        return self.drift_std * self.drift_scale


@dataclass(frozen=True)
class Scenario:
    """A loaded, checked scenario. ``segments`` is a list of (surface name, duration [s]) or,
    for a random schedule, None with ``random_segments`` set (drawn per seed by the drive)."""
    name: str
    description: str
    source: str
    vehicle: VehicleParameters
    car: CarParameters
    surfaces: tuple           # of Surface, ordered by id
    segments: tuple | None
    random_segments: dict | None
    driver: DriverParameters
    noise: NoiseParameters
    road_sensor: RoadSensorParameters
    config: dict              # the merged configuration as loaded (for provenance)
    can_faults: tuple = ()    # of can_faults.FaultSpec: CAN faults injected into the chassis signals

    @property
    def dimension(self) -> int:
        return self.surfaces[0].region.means.shape[1]

    def surface(self, name: str) -> Surface:
        for surface in self.surfaces:
            if surface.name == name:
                return surface
        raise KeyError(name)


def bundled_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml') if p.stem != 'defaults')


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ScenarioError(f'cannot read scenario {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' (line {where.line + 1})' if where is not None else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ScenarioError(f'scenario {path} is not valid YAML{line}: {problem}') from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f'scenario {path} must be a YAML mapping, got {type(data).__name__}')
    return data


_REPLACED_WHOLE = {'region', 'segments'}   # mappings a scenario replaces rather than merges


def _merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key not in _REPLACED_WHOLE:
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Load a bundled scenario by name (``paper``, ``calibration``, ``winter``) or a YAML file."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix in ('.yaml', '.yml') or os.sep in text or path.is_file():
        if not path.is_file():
            raise ScenarioError(f'scenario file not found: {path}')
        name = path.stem
    else:
        path = SCENARIO_DIR / f'{text}.yaml'
        if text == 'defaults' or not path.is_file():
            raise ScenarioError(f'unknown scenario {text!r}; bundled: {", ".join(bundled_scenarios())} '
                                '(or give a path to a .yaml file)')
        name = text
    config = _merge(_read_yaml(SCENARIO_DIR / 'defaults.yaml'), _read_yaml(path))
    return _build(name, str(path), config)


def _build(name: str, source: str, config: dict) -> Scenario:
    check = _Checker(source)
    known = {'description', 'vehicle', 'car', 'surfaces', 'segments', 'driver', 'noise', 'road_sensor',
             'can_faults'}
    check.keys(config, known, '', required=known - {'can_faults'})
    try:
        vehicle = VehicleParameters(**check.mapping(config['vehicle'], 'vehicle'))
        vehicle.validate()
    except TypeError as exc:
        raise ScenarioError(f'scenario {source}: vehicle: {exc}') from None
    except ValueError as exc:
        raise ScenarioError(f'scenario {source}: {exc}') from None
    car = check.dataclass(CarParameters, config['car'], 'car', allow_zero={'radius_mismatch'},
                          signed={'radius_mismatch'})
    for key in ('traction_control_limit', 'abs_limit', 'brake_front_share', 'lateral_limit'):
        if not getattr(car, key) < 1.0:
            raise ScenarioError(f'scenario {source}: car.{key} must be below 1')
    driver = check.dataclass(DriverParameters, config['driver'], 'driver',
                             allow_zero={'strong_episodes_per_segment', 'curve_rate'})
    probs = driver.probabilities
    check.keys(probs, {'accelerate', 'launch', 'brake', 'coast'}, 'driver.probabilities')
    if any(not isinstance(v, (int, float)) or v < 0 for v in probs.values()) or sum(probs.values()) <= 0:
        raise ScenarioError(f'scenario {source}: driver.probabilities must be non-negative numbers, not all 0')
    noise = check.dataclass(NoiseParameters, config['noise'], 'noise', allow_zero='all')
    sensor = check.dataclass(RoadSensorParameters, config['road_sensor'], 'road_sensor',
                             allow_zero={'clutter_rate', 'clutter_margin', 'drift_std', 'drift_scale'})
    if not sensor.clutter_rate < 1.0:
        raise ScenarioError(f'scenario {source}: road_sensor.clutter_rate must be below 1')
    surfaces = _surfaces(check, config['surfaces'])
    segments, random_segments = _segments(check, config['segments'], {s.name for s in surfaces})
    faults = parse_faults(check, config.get('can_faults'), {s.name for s in surfaces})
    return Scenario(name=name, description=str(config.get('description') or ''), source=source,
                    vehicle=vehicle, car=car, surfaces=surfaces, segments=segments,
                    random_segments=random_segments, driver=driver, noise=noise,
                    road_sensor=sensor, config=config, can_faults=faults)


def _surfaces(check: '_Checker', table) -> tuple:
    table = check.mapping(table, 'surfaces')
    if not table:
        check.fail('surfaces', 'at least one surface is needed')
    ids, dimension, out = {}, None, []
    next_id = max(STANDARD_IDS.values()) + 1
    for name, spec in table.items():
        where = f'surfaces.{name}'
        spec = check.mapping(spec, where)
        check.keys(spec, {'id', 'mu', 'slip_stiffness', 'cornering_stiffness', 'region', 'tyre'}, where,
                   required={'mu', 'slip_stiffness', 'cornering_stiffness', 'region'})
        surface_id = spec.get('id', STANDARD_IDS.get(name))
        if surface_id is None:
            while next_id in ids:
                next_id += 1
            surface_id = next_id
        if not isinstance(surface_id, int) or not 1 <= surface_id <= 255 or surface_id in ids:
            check.fail(f'{where}.id', f'must be a unique integer 1..255, got {surface_id!r}')
        ids[surface_id] = name
        region = _region(check, spec['region'], f'{where}.region')
        if dimension is not None and region.means.shape[1] != dimension:
            check.fail(f'{where}.region', f'dimension {region.means.shape[1]} differs from {dimension}')
        dimension = region.means.shape[1]
        out.append(Surface(name=str(name), id=surface_id,
                           mu=check.positive(spec['mu'], f'{where}.mu'),
                           slip_stiffness=check.positive(spec['slip_stiffness'], f'{where}.slip_stiffness'),
                           cornering_stiffness=check.positive(spec['cornering_stiffness'],
                                                              f'{where}.cornering_stiffness'),
                           region=region, tyre=_tyre(check, spec.get('tyre'), f'{where}.tyre')))
    return tuple(sorted(out, key=lambda s: s.id))


def _tyre(check: '_Checker', spec, where: str) -> TyreModel:
    """``tyre: {model: brush}`` (the default) or ``{model: magic_formula, shape: S, curvature: E}``."""
    if spec is None:
        return TyreModel()
    spec = check.mapping(spec, where)
    check.keys(spec, {'model', 'shape', 'curvature'}, where, required={'model'})
    model = spec['model']
    if model not in TYRE_MODELS:
        check.fail(f'{where}.model', f'must be one of {", ".join(TYRE_MODELS)}, got {model!r}')
    if model != MAGIC_FORMULA:
        if set(spec) - {'model'}:
            check.fail(where, 'shape and curvature belong to model magic_formula')
        return TyreModel()
    default = TyreModel()
    shape = check.number(spec.get('shape', default.shape), f'{where}.shape')
    curvature = check.number(spec.get('curvature', default.curvature), f'{where}.curvature')
    if not 1.0 < shape < 2.0:
        check.fail(f'{where}.shape', f'must be in (1, 2) (a peak, then a fall), got {shape}')
    if not -5.0 <= curvature < 1.0:
        check.fail(f'{where}.curvature', f'must be in [-5, 1), got {curvature}')
    return TyreModel(MAGIC_FORMULA, shape, curvature)


def _region(check: '_Checker', spec, where: str) -> Region:
    spec = check.mapping(spec, where)
    if 'modes' in spec:
        check.keys(spec, {'modes'}, where)
        modes = spec['modes']
        if not isinstance(modes, list) or not modes:
            check.fail(f'{where}.modes', 'must be a non-empty list')
        parts = [_gaussian(check, m, f'{where}.modes[{i}]', weighted=True) for i, m in enumerate(modes)]
    else:
        parts = [_gaussian(check, spec, where, weighted=False)]
    dims = {p[1].shape[0] for p in parts}
    if len(dims) != 1:
        check.fail(where, 'all modes must have the same dimension')
    weights = np.array([p[0] for p in parts], dtype=float)
    return Region(weights=weights / weights.sum(), means=np.array([p[1] for p in parts]),
                  covariances=np.array([p[2] for p in parts]))


def _gaussian(check: '_Checker', spec, where: str, weighted: bool):
    spec = check.mapping(spec, where)
    allowed = {'mean', 'std', 'correlation', 'covariance'} | ({'weight'} if weighted else set())
    check.keys(spec, allowed, where, required={'mean'} | ({'weight'} if weighted else set()))
    mean = check.vector(spec['mean'], f'{where}.mean')
    d = mean.shape[0]
    if 'covariance' in spec:
        if 'std' in spec or 'correlation' in spec:
            check.fail(where, 'give either covariance or std (+ correlation), not both')
        try:
            cov = np.array(spec['covariance'], dtype=float)
        except (TypeError, ValueError):
            check.fail(f'{where}.covariance', 'must be a d x d matrix of numbers')
        if cov.shape != (d, d):
            check.fail(f'{where}.covariance', f'must be {d} x {d}, got shape {cov.shape}')
    else:
        if 'std' not in spec:
            check.fail(where, 'needs std (with an optional correlation) or covariance')
        std = check.vector(spec['std'], f'{where}.std')
        if std.shape != (d,) or np.any(std <= 0):
            check.fail(f'{where}.std', f'must be {d} positive numbers')
        rho = spec.get('correlation', 0.0)
        if not isinstance(rho, (int, float)) or not -1.0 / max(d - 1, 1) < rho < 1.0:
            check.fail(f'{where}.correlation', f'must be a number in (-1/(d-1), 1), got {rho!r}')
        corr = np.full((d, d), float(rho))
        np.fill_diagonal(corr, 1.0)
        cov = corr * np.outer(std, std)
    if not np.allclose(cov, cov.T) or np.any(np.linalg.eigvalsh(0.5 * (cov + cov.T)) <= 0):
        check.fail(where, 'covariance must be symmetric positive definite')
    weight = check.positive(spec['weight'], f'{where}.weight') if weighted else 1.0
    return weight, mean, 0.5 * (cov + cov.T)


def _segments(check: '_Checker', spec, names: set):
    if isinstance(spec, dict):
        check.keys(spec, {'random'}, 'segments')
        rnd = check.mapping(spec['random'], 'segments.random')
        check.keys(rnd, {'surfaces', 'duration', 'total'}, 'segments.random')
        chosen = rnd['surfaces']
        if not isinstance(chosen, list) or len(chosen) < 2 or any(s not in names for s in chosen):
            check.fail('segments.random.surfaces', f'must list at least two of {sorted(names)}')
        low, high = check.range(rnd['duration'], 'segments.random.duration')
        total = check.positive(rnd['total'], 'segments.random.total')
        return None, {'surfaces': list(chosen), 'duration': (low, high), 'total': total}
    if not isinstance(spec, list) or not spec:
        check.fail('segments', 'must be a non-empty list of {surface, duration} (or {random: ...})')
    out = []
    for i, seg in enumerate(spec):
        where = f'segments[{i}]'
        seg = check.mapping(seg, where)
        check.keys(seg, {'surface', 'duration'}, where, required={'surface', 'duration'})
        if seg['surface'] not in names:
            check.fail(f'{where}.surface', f'unknown surface {seg["surface"]!r}; known: {sorted(names)}')
        out.append((seg['surface'], check.positive(seg['duration'], f'{where}.duration')))
    return tuple(out), None


class _Checker:
    """Type and range checks that raise one-line ScenarioErrors naming the key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, message: str):
        raise ScenarioError(f'scenario {self.source}: {where}: {message}')

    def mapping(self, value, where):
        if not isinstance(value, dict):
            self.fail(where, f'must be a mapping, got {type(value).__name__}')
        return value

    def keys(self, mapping, allowed, where, required=None):
        unknown = sorted(set(map(str, mapping)) - set(allowed))
        if unknown:
            self.fail(where or 'top level', f'unknown key(s) {", ".join(unknown)}; '
                      f'allowed: {", ".join(sorted(allowed))}')
        missing = sorted(set(required if required is not None else allowed) - set(mapping))
        if missing:
            self.fail(where or 'top level', f'missing key(s) {", ".join(missing)}')

    def number(self, value, where) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            self.fail(where, f'must be a finite number, got {value!r}')
        return float(value)

    def positive(self, value, where, allow_zero=False) -> float:
        value = self.number(value, where)
        if value < 0 or (value == 0 and not allow_zero):
            self.fail(where, f'must be {"non-negative" if allow_zero else "positive"}, got {value}')
        return value

    def range(self, value, where) -> tuple:
        if not isinstance(value, list) or len(value) != 2:
            self.fail(where, f'must be [min, max], got {value!r}')
        low, high = (self.positive(v, where, allow_zero=True) for v in value)
        if low > high:
            self.fail(where, f'min {low} exceeds max {high}')
        return (low, high)

    def vector(self, value, where) -> np.ndarray:
        if not isinstance(value, list) or not value:
            self.fail(where, f'must be a non-empty list of numbers, got {value!r}')
        return np.array([self.number(v, where) for v in value])

    def dataclass(self, cls, value, where, allow_zero=(), signed=()):
        value = self.mapping(value, where)
        names = [f.name for f in fields(cls)]
        self.keys(value, set(names), where)
        kwargs = {}
        for f in fields(cls):
            item, key = value[f.name], f'{where}.{f.name}'
            zero_ok = allow_zero == 'all' or f.name in allow_zero
            if f.type == 'bool':
                if not isinstance(item, bool):
                    self.fail(key, f'must be true or false, got {item!r}')
                kwargs[f.name] = item
            elif f.type == 'tuple':
                kwargs[f.name] = self.range(item, key)
            elif f.type == 'dict':
                kwargs[f.name] = dict(self.mapping(item, key))
            elif f.type == 'int':
                if isinstance(item, bool) or not isinstance(item, int) or item < 0:
                    self.fail(key, f'must be a non-negative integer, got {item!r}')
                kwargs[f.name] = item
            elif f.name in signed:
                kwargs[f.name] = self.number(item, key)
            else:
                kwargs[f.name] = self.positive(item, key, allow_zero=zero_ok)
        return cls(**kwargs)
