"""The road model of paper sec. 2.2.2: the state of each Gaussian component (a target) is the
mean of its measurement region; components belong to road types (K >= 1 per type).

- dynamics, eq. 11: m_k = m_{k-1} + w, w ~ N(0, q I);
- measurement, eq. 10: y ~ N(m_c, R_c) for an association with component c (H = I);
- clutter, eq. 12: uniform density 1/V over the measurement volume, prior probability p_c.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class RoadModel:
    type_names: list            # T names, type 1 first
    component_type: np.ndarray  # (C,) type id 1..T of each component
    component_weight: np.ndarray  # (C,) mixing weight within its type (sums to 1 per type)
    means: np.ndarray           # (C, d) initial region means
    covariances: np.ndarray     # (C, d, d) region (measurement-noise) covariances R
    volume: float               # V of the clutter density
    clutter_probability: float  # p_c
    process_noise: float        # q
    initial_mean_variance: float  # P0 = p0 I

    @classmethod
    def from_params(cls, params: dict) -> 'RoadModel':
        return cls(list(params['type_names']), np.asarray(params['component_type']),
                   np.asarray(params['component_weight'], dtype=float),
                   np.asarray(params['region_means'], dtype=float),
                   np.asarray(params['region_covariances'], dtype=float),
                   float(params['measurement_volume']), float(params['clutter_probability']),
                   float(params['process_noise']), float(params['initial_mean_variance']))

    @property
    def n_types(self) -> int:
        return len(self.type_names)

    @property
    def n_components(self) -> int:
        return len(self.component_type)

    @property
    def dimension(self) -> int:
        return self.means.shape[1]

    def log_clutter(self) -> float:
        """log(p_c / V): the clutter term of the optimal importance distribution."""
        return math.log(self.clutter_probability) - math.log(self.volume) \
            if self.clutter_probability > 0 else -math.inf

    def log_component_weight(self) -> np.ndarray:
        """(C,) log of (1 - p_c) times the component's weight within its type."""
        with np.errstate(divide='ignore'):
            return np.log1p(-self.clutter_probability) + np.log(self.component_weight)

    def type_indicator(self) -> np.ndarray:
        """(C+1, T+1) 0/1 matrix summing choice probabilities (clutter first) into types."""
        indicator = np.zeros((self.n_components + 1, self.n_types + 1))
        indicator[0, 0] = 1.0
        indicator[np.arange(1, self.n_components + 1), self.component_type] = 1.0
        return indicator
