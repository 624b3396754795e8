"""The road-surface sensor (RoadEye-like): one d-dimensional measurement per 50 ms.

Paper section 2.2.2: each road type's measurements fall in a Gaussian region, eq. (10)
y ~ N(m_j, R_j), whose mean drifts slowly (here an Ornstein-Uhlenbeck process per surface and
dimension: bounded, unlike eq. (11)'s random walk, so long drives stay realistic); a region may be
a mixture of several modes. ``noise_scale`` widens (or narrows) every region about its mean by
that factor in standard deviation, ``drift_scale`` the drift, for a sensor that differs from its
calibration drive; the clutter box stays the nominal one. Clutter, eq. (12): with probability
``clutter_rate`` a measurement is uniform over a box enclosing every region (means +- 4 std,
plus ``clutter_margin``). The sensor
is assumed to look at the road at the front axle: a measurement belongs to the surface under
the car at its stamp.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from .scenario import Scenario


@dataclass
class RoadMeasurements:
    values: np.ndarray        # (m, d)
    clutter: np.ndarray       # (m,) bool
    region_mean: np.ndarray   # (m, d) drifting mean of the mode drawn (NaN for clutter)
    component: np.ndarray     # (m,) mode index within the surface's region (-1 for clutter)


def clutter_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the uniform clutter distribution, each (d,)."""
    lows, highs = [], []
    for surface in scenario.surfaces:
        region = surface.region
        std = np.sqrt(np.diagonal(region.covariances, axis1=1, axis2=2))
        lows.append((region.means - 4.0 * std).min(axis=0))
        highs.append((region.means + 4.0 * std).max(axis=0))
    margin = scenario.road_sensor.clutter_margin
    return np.min(lows, axis=0) - margin, np.max(highs, axis=0) + margin


def region_drift(scenario: Scenario, m: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """(T, m, d) offsets of each surface's region mean: stationary OU, std
    ``drift_std * drift_scale``."""
    sensor = scenario.road_sensor
    shape = (len(scenario.surfaces), m, scenario.dimension)
    if sensor.drift == 0:
        return np.zeros(shape)
    rho = np.exp(-dt / sensor.drift_time_constant)
    shocks = rng.standard_normal(shape) * sensor.drift
    shocks[:, 1:] *= np.sqrt(1.0 - rho * rho)
    return lfilter([1.0], [1.0, -rho], shocks, axis=1)


def measure(scenario: Scenario, surface_index: np.ndarray, dt: float,
            rng: np.random.Generator) -> RoadMeasurements:
    """Road measurements for the surfaces (indices into ``scenario.surfaces``) under the car."""
    m, d = surface_index.shape[0], scenario.dimension
    drift = region_drift(scenario, m, dt, rng)
    clutter = rng.random(m) < scenario.road_sensor.clutter_rate
    low, high = clutter_box(scenario)
    uniform = low + (high - low) * rng.random((m, d))
    normal = rng.standard_normal((m, d)) * scenario.road_sensor.noise_scale
    pick = rng.random(m)
    values = np.empty((m, d))
    region_mean = np.full((m, d), np.nan)
    component = np.full(m, -1, dtype=np.int64)
    for j, surface in enumerate(scenario.surfaces):
        region = surface.region
        rows = np.flatnonzero((surface_index == j) & ~clutter)
        comp = np.searchsorted(np.cumsum(region.weights)[:-1], pick[rows], side='right')
        chol = np.linalg.cholesky(region.covariances)          # (K, d, d)
        mean = region.means[comp] + drift[j, rows]
        values[rows] = mean + np.einsum('nij,nj->ni', chol[comp], normal[rows])
        region_mean[rows], component[rows] = mean, comp
    values[clutter] = uniform[clutter]
    return RoadMeasurements(values=values, clutter=clutter, region_mean=region_mean, component=component)
