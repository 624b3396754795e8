"""The group test that opens the birth gate: recent measurements that no region explains together.

A surface whose region lies between two trained ones (a Mahalanobis distance of 3 from one of
them, say) gives measurements that each lie inside that region's 99.9 % ellipsoid, so a gate on
single measurements never lets it be born. Its measurements are still unexplained *as a group*:
their mean lies far outside where the mean of that many measurements of the region would lie.

The last ``window`` measurements that lie inside some region's 99.9 % ellipsoid (those outside
every ellipsoid open the gate on their own, births.py) are split into two halves of h; the group
is unexplained when for each half and each region c (trained, or a born type)

    h (ȳ_half - m_c)ᵀ Σ_c⁻¹ (ȳ_half - m_c) > χ²_d(0.999),

the mean of h draws from N(m_c, Σ_c) lying outside its own 99.9 % ellipsoid. Both halves must
fail: at a change from one trained surface to another a window straddles the two, and one of
its halves is then (mostly) one surface and is explained. m_c and Σ_c are the particles'
weighted region means and covariances of the previous step, in the sensor's calibration
coordinates of the weighted common mode (common_mode.py).

When the gate opens this way, the birth hypothesis is evaluated with a region prior centred on
the window's mean (births.py): the group is the evidence that a surface is there, and where.
"""
from __future__ import annotations

import numpy as np


class GroupGate:
    """A filter-wide window of in-ellipsoid measurements and its group test (see the module)."""

    def __init__(self, d: int, window: int, gate: float):
        if window < 2:
            raise ValueError(f'birth group window {window}: at least 2 measurements')
        self.window, self.half = int(window), int(window) // 2
        self.gate = float(gate)
        self.d = d
        size = self.window - 1              # the window's measurements before the current one
        self._size = size
        # the ring written twice, at j and j + size: the window in chronological order is then
        # the slice [next, next + size), and each half a slice of it (no gather per step)
        self._ring2 = np.zeros((2 * size, d))
        self._ring = self._ring2[:size]
        self._filled, self._next = 0, 0
        self._newest_start = size - (self.half - 1)
        self.opened = 0                    # steps on which the group test opened the gate
        self._halves = np.empty((d, 2))     # the window halves' means, scratch of test
        self._halves_columns = (self._halves[:, 0], self._halves[:, 1])
        # per position of the window's start in the doubled ring: its oldest h rows and its
        # newest h - 1 (the current measurement completes the second half)
        self._window_halves = [(self._ring2[start:start + self.half],
                                self._ring2[start + self._newest_start:start + size])
                               for start in range(size)]
        self._scratches = {}

    def test(self, y: np.ndarray, whitened_means: np.ndarray, whitening: np.ndarray,
             scale: float):
        """(open, keep): whether the window ending with y is unexplained, and whether y enters
        the window (inside some region's ellipsoid). Region k's inverse covariance is
        W_kᵀ W_k / scale, ``whitening`` the (K*d, d) stack of the W_k, ``whitened_means``
        (K, d) the W_k m_k. Reads the window only."""
        K, d = whitened_means.shape
        limit = self.gate * scale
        single, single_flat, single_distance, pair, pair_flat, pair_distance = self._scratch(K)
        np.dot(whitening, y, out=single_flat)
        np.subtract(single, whitened_means, out=single)
        np.multiply(single, single, out=single)
        np.add.reduce(single, axis=1, out=single_distance)
        keep = bool(np.minimum.reduce(single_distance) <= limit)
        if not keep or self._filled < self.window - 1:
            return False, keep
        h = self.half
        oldest, newest = self._window_halves[self._next]       # of the window, oldest first
        halves = self._halves
        np.add.reduce(oldest, axis=0, out=self._halves_columns[0])
        newest = np.add.reduce(newest, axis=0, out=self._halves_columns[1])
        newest += y
        halves /= h
        np.dot(whitening, halves, out=pair_flat)
        np.subtract(pair, whitened_means[:, :, None], out=pair)
        np.multiply(pair, pair, out=pair)
        np.add.reduce(pair, axis=1, out=pair_distance)                     # (K, 2)
        return bool(np.minimum.reduce(pair_distance, axis=None) * h > limit), keep

    def _scratch(self, K: int) -> tuple:
        """test's scratch for K regions: the residuals of y (K, d), as (K*d,), and their squared
        norms (K,); those of the two halves' means (K, d, 2), as (K*d, 2), and theirs (K, 2);
        made once per K."""
        scratch = self._scratches.get(K)
        if scratch is None:
            d = self.d
            single, pair = np.empty((K, d)), np.empty((K, d, 2))
            scratch = self._scratches[K] = (single, single.reshape(K * d), np.empty(K),
                                            pair, pair.reshape(K * d, 2), np.empty((K, 2)))
        return scratch

    def centre(self) -> np.ndarray:
        """(d,) the mean of the window's measurements before the current one."""
        return self._ring.mean(axis=0)

    def commit(self, y: np.ndarray, keep: bool, opened: bool) -> None:
        if keep:
            self._ring2[self._next] = y
            self._ring2[self._next + self._size] = y
            self._next = (self._next + 1) % self._size
            self._filled = min(self._filled + 1, self._size)
        self.opened += opened
