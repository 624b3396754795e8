"""Which of the fusion's per-particle mu filters are copies of each other: component labels.

Resampling copies particles, and a particle's mu filter of a road type changes only when it fuses
a measurement, so most of the N components of a road type's mixture are exact copies (on the
bundled drives a type has one to three distinct components among 100 particles). The estimate
needs each distinct component once; sorting the (N, T) float arrays to find them every step costs
more than the rest of the estimate. Instead every (particle, type) cell carries a small integer
label, kept so that equal labels in a column mean equal (m, P, floor):

- a fresh mirror, and a type born on line, start with one label per column (every particle holds
  the same prior);
- resampling copies labels with the filters (:meth:`ComponentLabels.resample`);
- the random-walk prediction adds the same variance to a whole column (copies stay copies);
- the cells a measurement or a bound changed get new labels, one per distinct new filter
  (:meth:`ComponentLabels.relabel`).

Labels are conservative: two cells with different labels may still hold equal numbers (they are
then two components of equal value, which changes no figure), never the other way round. A
component is a (column, label) pair; its weight in a mixture is found by counting (``bincount``),
with no sort.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Components(NamedTuple):
    """The distinct filters, column by column: component c is cell (rows[c], cols[c]) of the
    (N, T) arrays; ``weights`` its summed weight in its road type's mixture, column j's
    components being ``bounds[j]:bounds[j + 1]``; ``keys`` (N, T) the component key of every cell
    and ``position`` the component of a key (-1 for keys no cell holds)."""
    rows: np.ndarray
    cols: np.ndarray
    weights: np.ndarray
    bounds: np.ndarray
    keys: np.ndarray
    position: np.ndarray

    def of(self, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """The component of each cell (rows[i], columns[i])."""
        return self.position[self.keys[rows, columns]]

    def mixture_weights(self, columns: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """The weight of every component in the mixture over particles that takes particle i's
        filter of type ``columns[i]`` with weight ``weights[i]`` (e.g. each particle's own type)."""
        keys = self.keys[np.arange(columns.size), columns]
        return np.bincount(self.position[keys], weights=weights, minlength=self.rows.size)


class ComponentLabels:
    """(N, T) int64 labels of the fusion's mu filters (module doc), below ``2 N + 64`` (renumbered
    when new ones would pass it)."""

    def __init__(self, n_particles: int, n_types: int):
        self.labels = np.zeros((n_particles, n_types), dtype=np.int64)
        self._limit = 2 * n_particles + 64

    def resample(self, ancestors: np.ndarray) -> None:
        self.labels = self.labels[ancestors]

    def add_columns(self, keep: int, born: int) -> None:
        """Keep the first ``keep`` columns and append ``born`` of one label each (a born type's prior)."""
        self.labels = np.hstack([self.labels[:, :keep],
                                 np.zeros((self.labels.shape[0], born), dtype=np.int64)])

    def relabel(self, changed: np.ndarray, *arrays: np.ndarray) -> None:
        """New labels for the cells of the (N, T) bool mask ``changed`` (their filters were
        updated), from the filters' new values ``arrays`` (m, P, floor): changed cells of a column
        with bit-equal values share a label (copies that took the same update stay copies)."""
        rows, cols = np.nonzero(changed)
        if rows.size == 0:
            return
        values = [cols.astype(np.int64)] + [a[rows, cols].view(np.int64) for a in arrays]
        index = np.unique(np.stack(values, axis=1), axis=0, return_inverse=True)[1].reshape(-1)
        first = int(self.labels.max()) + 1
        if first + int(index.max()) >= self._limit:
            self._compact()
            first = int(self.labels.max()) + 1
        self.labels[rows, cols] = first + index

    def _compact(self) -> None:
        """Renumber each column's labels 0.. (the same partition into copies)."""
        for column in range(self.labels.shape[1]):
            self.labels[:, column] = np.unique(self.labels[:, column], return_inverse=True)[1].reshape(-1)

    def components(self, weights: np.ndarray) -> Components:
        """The distinct filters and their weights in each road type's mixture over particles."""
        n, n_types = self.labels.shape
        span = int(self.labels.max()) + 1                 # keys: column * span + label
        keys = self.labels + span * np.arange(n_types)
        flat = keys.ravel()
        total = span * n_types
        summed = np.bincount(flat, weights=np.repeat(weights, n_types), minlength=total)
        held = np.bincount(flat, minlength=total) > 0
        present = np.flatnonzero(held)
        position = np.full(total, -1, dtype=np.int64)
        position[present] = np.arange(present.size)
        representative = np.empty(total, dtype=np.int64)
        representative[flat] = np.repeat(np.arange(n), n_types)
        cols = present // span
        bounds = np.searchsorted(cols, np.arange(n_types + 1))
        return Components(representative[present], cols, summed[present], bounds, keys, position)
