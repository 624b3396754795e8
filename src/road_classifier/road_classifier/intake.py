"""What stands in front of the filter wherever measurements arrive (node, classify, offline).

A measurement is classified only if its stamp is after the previous accepted one and its values
pass the filter's checks; otherwise it is rejected by reason, counted, and the filter state is
left alone. One place, so the live node and the bag tools accept exactly the same measurements.

It also watches what the filter makes of them: a road or a sensor unlike the trained model shows
as measurements the filter can only explain as clutter, far more often than the clutter
probability says (:class:`ClutterWatch`), and a sensor noisier (or cleaner) than on its
calibration drive as residuals wider than the trained regions (:class:`NoiseWatch`).
"""
from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np
from scipy.special import gammaincinv
from .rbmcda import FilterError

REASONS = ('stamp_backwards', 'invalid_values', 'filter_error')


CLUTTER_WINDOW = 200        # measurements (10 s at 20 Hz)
CLUTTER_SIGMAS = 6.0
CLUTTER_FLOOR = 0.15


class ClutterWatch:
    """Share of the last ``window`` measurements that the best particle explains as clutter or
    as a road type born on line (births.py): either way, not by the trained model.

    With the trained model right, that share is Binomial(window, p_c) / window plus a few
    misassociations; the alarm is raised above p_c + ``sigmas`` binomial standard deviations,
    and never below ``floor`` (15 %: a sensor that merely produces more clutter than trained, say
    5 % against 2 %, classifies well and is no alarm). Measured: at most 0.055 on the paper
    drive (p_c 0.02), 0.07 on a five-surface drive with a matching model (p_c 0.04), under 0.15
    with 5 % clutter against a 2 % model; 0.84 on the five-surface drive classified with the
    four-type bundled model (a fifth surface and other regions).
    """

    def __init__(self, clutter_probability: float, window: int = CLUTTER_WINDOW,
                 sigmas: float = CLUTTER_SIGMAS, floor: float = CLUTTER_FLOOR):
        p = min(max(float(clutter_probability), 0.0), 1.0)
        self.recent: deque = deque(maxlen=window)
        self.clutter = 0
        self.threshold = max(floor, p + sigmas * math.sqrt(p * (1.0 - p) / window))
        self.alarm_steps = 0

    def add(self, road_type: int) -> None:
        if len(self.recent) == self.recent.maxlen:
            self.clutter -= self.recent[0]
        is_clutter = int(road_type == 0)
        self.recent.append(is_clutter)
        self.clutter += is_clutter
        self.alarm_steps += int(self.alarm)

    @property
    def fraction(self) -> float:
        return self.clutter / len(self.recent) if self.recent else 0.0

    @property
    def alarm(self) -> bool:
        """True once the window is full and its clutter share is above the threshold."""
        return len(self.recent) == self.recent.maxlen and self.fraction > self.threshold


NOISE_WINDOW = 200          # classified road measurements (10 s at 20 Hz)
NOISE_RATIO_HIGH = 1.35     # std factor above which the sensor is noisier than trained
NOISE_RATIO_LOW = 0.75      # ... below which it is cleaner than trained


def _squared_distance(r: list, inverse: list) -> float:
    """rᵀ A r for a vector r and a matrix A given as lists of floats, summed as numpy.einsum
    sums 'i,ij,j': over i then j, each term (r_i A_ij) r_j, from 0 (equal bit for bit)."""
    total = 0.0
    for r_i, row in zip(r, inverse):
        for A_ij, r_j in zip(row, r):
            total += r_i * A_ij * r_j
    return total


class NoiseWatch:
    """Road-sensor noise measured on line against the trained regions, as a factor on their
    standard deviation (1: as calibrated; the simulator's ``road_sensor.noise_scale``).

    Each measurement the best particle gives to a road type has the squared Mahalanobis distance
    r² = (y − m_c)ᵀ R_c⁻¹ (y − m_c) to the estimated region mean m_c under the *trained* R_c (the
    type's nearest component), χ²_d-distributed when the sensor is as calibrated and s² χ²_d
    when every region is s times wider. The ratio is s = sqrt(median r² / median χ²_d) over the
    last ``window`` such measurements: the median keeps misassociated clutter from inflating it,
    and it does not depend on the noise model the filter uses. Alarm (recalibrate: `road_classifier
    train`) once the window is full and s > ``high`` or s < ``low``. Measured with the bundled
    model (tools/bench/sensor_noise.py): see src/road_classifier/README.md.
    """

    def __init__(self, covariances: np.ndarray, component_type: np.ndarray,
                 window: int = NOISE_WINDOW, high: float = NOISE_RATIO_HIGH,
                 low: float = NOISE_RATIO_LOW):
        covariances = np.asarray(covariances, dtype=float)
        self.inverse = np.linalg.inv(covariances)                       # (C, d, d)
        self.component_type = np.asarray(component_type)
        # each trained type's components and their inverse covariances, as Python floats:
        # a distance is a few products, cheaper than the array calls it would take
        self._components = {}
        for road_type in np.unique(self.component_type).tolist():
            comps = np.flatnonzero(self.component_type == road_type).tolist()
            self._components[road_type] = [(c, self.inverse[c].tolist()) for c in comps]
        self.recent: deque = deque(maxlen=window)
        self._sorted: list = []            # the same values, in order
        self._ratio: float | None = 1.0
        # the median of chi2_d as scipy.stats.chi2.median computes it (2 P^-1(d/2, 1/2)), without
        # importing scipy.stats (about a second of start-up in every node and tool)
        self.chi2_median = float(2.0 * gammaincinv(covariances.shape[-1] / 2.0, 0.5))
        self.high, self.low = float(high), float(low)
        self.alarm_steps = 0

    def add(self, road_type: int, means: np.ndarray, y: np.ndarray) -> None:
        """One classified measurement y (d,): the best particle's road type (0: clutter, not
        counted) and the weighted region means (C, d) of this step."""
        trained = self._components.get(road_type)    # None: clutter, or a type born on line
        if trained is not None:                     # (which has no calibration)
            values = np.asarray(y, dtype=float).tolist()
            distance = min(_squared_distance([v - m for v, m in zip(values, means[c].tolist())],
                                             inverse) for c, inverse in trained)
            if len(self.recent) == self.recent.maxlen:     # the oldest leaves the window
                del self._sorted[bisect.bisect_left(self._sorted, self.recent[0])]
            self.recent.append(distance)
            bisect.insort(self._sorted, distance)
            self._ratio = None
        self.alarm_steps += int(self.alarm)

    @property
    def ratio(self) -> float:
        """Measured over trained standard deviation (1.0 before any road measurement)."""
        if self._ratio is None:
            self._ratio = math.sqrt(self._median() / self.chi2_median) if self.recent else 1.0
        return self._ratio

    def _median(self) -> float:
        """The window's median as numpy.median gives it, from the window kept sorted (the
        median of every step is then no sort of the window)."""
        values, n = self._sorted, len(self._sorted)
        middle = n // 2
        return values[middle] if n % 2 else (values[middle - 1] + values[middle]) / 2.0

    @property
    def alarm(self) -> bool:
        if len(self.recent) < self.recent.maxlen:
            return False
        ratio = self.ratio
        return ratio > self.high or ratio < self.low


class Intake:
    """Stamp order and value checks around :meth:`RBMCDAFilter.step`, the clutter and noise watches,
    and the friction fusion's road-type evidence applied at its step (``evidence``, a
    :class:`~.type_evidence.TypeEvidence` of the same filter; None: none)."""

    def __init__(self, filt, evidence=None):
        self.filter = filt
        self.evidence = evidence
        self.last_stamp: int | None = None
        self.rejected = {reason: 0 for reason in REASONS}
        self.clutter = ClutterWatch(filt.trained_model.clutter_probability)
        self._trained_types = filt.trained_model.n_types
        self.noise = NoiseWatch(filt.trained_model.covariances, filt.trained_model.component_type)

    def step(self, stamp_ns: int, values):
        """(StepResult, None, '') when classified, else (None, reason, detail) with the count raised."""
        if self.last_stamp is not None and stamp_ns <= self.last_stamp:
            return self._reject('stamp_backwards', f'stamp {stamp_ns} ns not after {self.last_stamp} ns')
        try:
            values = self.filter.check_measurement(values)
        except (TypeError, ValueError) as exc:
            return self._reject('invalid_values', str(exc))
        if self.evidence is not None:
            self.evidence.apply_due(stamp_ns)
        try:
            result = self.filter.step(values)
        except FilterError as exc:       # a numerical failure: the filter is as it was before
            return self._reject('filter_error', str(exc))
        except Exception as exc:  # noqa: BLE001 - numerical trouble must not stop a node or a tool
            return self._reject('filter_error', repr(exc))
        self.last_stamp = int(stamp_ns)
        if self.evidence is not None:
            self.evidence.record(stamp_ns, result)
        # a born type is a road the trained model does not know: the alarm counts it as clutter
        best = result.best_particle_type
        self.clutter.add(0 if best > self._trained_types else best)
        self.noise.add(result.road_type, result.means, values)
        return result, None, ''

    def _reject(self, reason: str, detail: str):
        self.rejected[reason] += 1
        return None, reason, detail
