"""Parameters of the friction fusion, their defaults, units and checks.

The same names are the ``fusion_node`` ROS parameters and the ``fusion_node`` section of a
parameter file (``config/fusion.yaml``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping

DEFAULT_TYPE_NAMES = ('dry_tarmac', 'wet_tarmac', 'snow', 'ice')
# keys of a fusion_node section that concern only the node, not the core (ignored here)
NODE_ONLY_KEYS = ('queue_depth', 'use_sim_time')


@dataclass(frozen=True)
class FusionParameters:
    type_names: tuple = DEFAULT_TYPE_NAMES
    prior_mu: tuple = (1.0, 0.7, 0.3, 0.1)               # prior mean of mu per type
    # prior variance per type: (0.4 prior_mu)^2, a std relative to mu (config/fusion.yaml says why)
    prior_mu_variance: tuple = (0.16, 0.0784, 0.0144, 0.0016)
    # random-walk variance rate [1/s] (eq. 15): a type's mu drifts by ~0.05 (1 sigma) in 10 min
    process_noise: tuple = (4e-6, 4e-6, 4e-6, 4e-6)
    road_sensor_delay: float = 0.0                        # [s] road sample reaches the tyres this much later
    quantile_level: float = 0.05                          # probability of the conservative lower quantile
    lower_quantile: str = 'censored'                      # censored | truncated: the quantile next to a bound
    tyre_wait_timeout: float = 0.2                        # [s wall] wait for the tyre stream before a step
    max_buffered_tyre: int = 2000                         # valid mu kept waiting for the next road step
    attribution_horizon: float = 20.0                     # [s] road-type history for excitation spans (0: off)
    innovation_gate: float = 0.0                          # |mu - m| > gate sqrt(P + R) skips a particle (0: off)
    bound_outlier_probability: float = 0.02               # odds of a lower bound being wrong (evidence.py)
    bound_variance_default: float = 0.0                   # [-^2] variance of a bound whose message has none
    mu_outlier_probability: float = 0.02                  # odds of a valid mu being a wrong fit
    mu_outlier_range: float = 2.0                         # a wrong fit's mu is uniform on [0, this]
    surface_change_probability: float = 0.01              # odds that a valid mu finds its type's surface changed
    surface_change_variance: float = 0.09                 # [-^2] prior variance added to mu when it changed
    unknown_road_after: float = 1.0                       # [s] of clutter in a row: road unknown (0: never)
    born_prior_mu: float = 0.65                           # prior mean of mu of a road type born on line
    born_prior_mu_variance: float = 0.16                  # its prior variance (std 0.4: train's unnamed surface)
    road_type_evidence: bool = True                       # publish each valid mu / bound as road-type evidence

    DESCRIPTIONS = {
        'type_names': 'road type names, type 1 first (the classifier\'s order)',
        'prior_mu': 'prior mean of each road type\'s friction potential mu_max [-]',
        'prior_mu_variance': 'prior variance of each road type\'s mu_max [-^2]',
        'process_noise': 'random-walk variance growth of each type\'s mu per second [1/s] (eq. 15)',
        'road_sensor_delay': 'time [s] after its stamp at which a road measurement applies to the tyres',
        'quantile_level': 'probability of the reported lower quantile of mu (0 < level < 0.5)',
        'lower_quantile': ('how the lower quantile treats the mass a component\'s Gaussian puts below its '
                           'floor (the highest lower bound): truncated (spread over the floor and above, '
                           'as the moments) or censored (held on the floor: the quantile never rises above '
                           'what a bound proves from the prior\'s shape alone)'),
        'tyre_wait_timeout': ('wall time [s] of tyre-stream silence after which a waiting road step '
                              'is fused anyway (it waits 10x this at most)'),
        'max_buffered_tyre': 'valid mu measurements buffered while waiting for the next road step',
        'attribution_horizon': ('time [s] of road-type history per particle: a valid mu is attributed to '
                                'the road type over its excitation span if that began within this time '
                                'of the latest road step (0: to the road type at its stamp)'),
        'innovation_gate': ('a particle skips a valid mu whose innovation exceeds this many standard '
                            'deviations, |mu - m| > gate sqrt(P + R) (0: no gate)'),
        'bound_outlier_probability': ('probability that a lower bound is wrong (a CAN fault no check caught, '
                                      'a bound reached on another surface): P(u | mu) = (1 - this) Phi((mu - u) / '
                                      'sigma_u) + this; measured on seeded CAN-fault drives (0: bounds are certain)'),
        'bound_variance_default': ('variance [-^2] of a lower bound whose message carries none '
                                   '(mu_lower_bound_variance NaN)'),
        'mu_outlier_probability': ('prior probability that a valid mu is a wrong fit: its likelihood is uniform '
                                   'on [0, mu_outlier_range] and it leaves the type\'s mu alone (0: never)'),
        'mu_outlier_range': 'upper end of the uniform likelihood of a wrong fit\'s mu [-]',
        'surface_change_probability': ('prior probability that a valid mu finds the surface of its road type '
                                       'changed (a wet road freezing): mu is then updated from its prior with '
                                       'surface_change_variance added, and the type\'s floor no longer holds (0: never)'),
        'surface_change_variance': 'variance [-^2] added to a type\'s mu under the changed-surface hypothesis',
        'unknown_road_after': ('time [s] a particle must have associated every road measurement with '
                               'clutter before the road under it counts as unknown: no valid mu is '
                               'attributed to it and, for the best particle, the estimate falls back to '
                               'the type with the lowest lower quantile, road_type 0 (0: never)'),
        'born_prior_mu': ('prior mean of mu_max of a road type the classifier gives birth to on line '
                          '(new_1, new_2, ...) [-]'),
        'born_prior_mu_variance': 'prior variance of a born road type\'s mu_max [-^2]',
        'road_type_evidence': ('publish each valid mu and lower bound as evidence of the road type: its '
                               'likelihood under each particle\'s own type and mu filter, which the classifier '
                               'multiplies into its particle weights (/friction/road_type_evidence; false: none)'),
    }

    @property
    def n_types(self) -> int:
        return len(self.type_names)

    @classmethod
    def from_dict(cls, values: Mapping | None) -> 'FusionParameters':
        """Build and check parameters; unknown keys and bad values raise ValueError saying which.

        Accepts a whole ``fusion_node`` section: its node-only keys (NODE_ONLY_KEYS) are ignored.
        """
        values = {k: v for k, v in (values or {}).items() if k not in NODE_ONLY_KEYS}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown fusion parameter(s): {", ".join(unknown)}')
        kwargs = {}
        for name in known:
            if name in values:
                value = values[name]
                kwargs[name] = tuple(value) if isinstance(value, (list, tuple)) else value
        params = cls(**kwargs)
        params.check()
        return params

    def check(self) -> None:
        if not isinstance(self.road_type_evidence, bool):
            raise ValueError(f'road_type_evidence must be true or false, got {self.road_type_evidence!r}')
        n = len(self.type_names)
        if n < 1 or any(not str(name) for name in self.type_names):
            raise ValueError('type_names must list at least one non-empty name')
        for name in ('prior_mu', 'prior_mu_variance', 'process_noise'):
            value = getattr(self, name)
            if not isinstance(value, (list, tuple)):
                raise ValueError(f'{name} must be a list of one value per road type, got {value!r}')
            if len(value) != n:
                raise ValueError(f'{name} has {len(value)} values, type_names has {n}')
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
                raise ValueError(f'{name} must hold finite numbers, got {list(value)}')
        if any(v <= 0.0 for v in self.prior_mu_variance):
            raise ValueError(f'prior_mu_variance must be > 0, got {list(self.prior_mu_variance)}')
        if any(v < 0.0 for v in self.process_noise):
            raise ValueError(f'process_noise must be >= 0, got {list(self.process_noise)}')
        if not (math.isfinite(self.road_sensor_delay) and 0.0 <= self.road_sensor_delay <= 10.0):
            raise ValueError(f'road_sensor_delay must be in [0, 10] s, got {self.road_sensor_delay}')
        if not 0.0 < self.quantile_level < 0.5:
            raise ValueError(f'quantile_level must be in (0, 0.5), got {self.quantile_level}')
        if self.lower_quantile not in ('truncated', 'censored'):
            raise ValueError(f'lower_quantile must be truncated or censored, got {self.lower_quantile!r}')
        if not (math.isfinite(self.tyre_wait_timeout) and self.tyre_wait_timeout > 0.0):
            raise ValueError(f'tyre_wait_timeout must be > 0 s, got {self.tyre_wait_timeout}')
        if not (isinstance(self.max_buffered_tyre, int) and self.max_buffered_tyre >= 1):
            raise ValueError(f'max_buffered_tyre must be an integer >= 1, got {self.max_buffered_tyre}')
        if not (isinstance(self.born_prior_mu, (int, float)) and math.isfinite(self.born_prior_mu)):
            raise ValueError(f'born_prior_mu must be a finite number, got {self.born_prior_mu!r}')
        if not (isinstance(self.born_prior_mu_variance, (int, float))
                and math.isfinite(self.born_prior_mu_variance) and self.born_prior_mu_variance > 0.0):
            raise ValueError(f'born_prior_mu_variance must be > 0, got {self.born_prior_mu_variance!r}')
        for name, upper in (('attribution_horizon', 3600.0), ('innovation_gate', 100.0),
                            ('unknown_road_after', 3600.0), ('bound_variance_default', 1.0),
                            ('surface_change_variance', 10.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= upper):
                raise ValueError(f'{name} must be in [0, {upper:g}], got {value!r}')

        for name in ('bound_outlier_probability', 'mu_outlier_probability', 'surface_change_probability'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < 0.5):
                raise ValueError(f'{name} must be in [0, 0.5), got {value!r}')
        if self.mu_outlier_probability + self.surface_change_probability >= 1.0:
            raise ValueError('mu_outlier_probability + surface_change_probability must be below 1')
        if not (isinstance(self.mu_outlier_range, (int, float)) and math.isfinite(self.mu_outlier_range)
                and self.mu_outlier_range > 0.0):
            raise ValueError(f'mu_outlier_range must be > 0, got {self.mu_outlier_range!r}')

    def as_dict(self) -> dict:
        return {f.name: (list(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple)
                         else getattr(self, f.name)) for f in fields(self)}


def node_section(document: Mapping | None, node_name: str) -> dict:
    """The ``ros__parameters`` a node called ``node_name`` gets from a parameter-file document.

    ROS 2's rule (see :mod:`friction_io.params`): ``/**`` first, then ``node_name`` or
    ``/node_name``; sections of other nodes are ignored.
    """
    if document is not None and not isinstance(document, Mapping):
        raise ValueError('parameter file must be a mapping of node names to sections')
    from friction_io.params import node_parameters
    known = {f.name for f in fields(FusionParameters)} | set(NODE_ONLY_KEYS)
    return node_parameters(document, node_name, known=known)