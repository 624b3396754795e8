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
with no sort. Which cell belongs to which component depends on the labels alone, so it is worked
out once and kept until the labels change (a resampling, an update, a born type); most road steps
change only the weights. So is what the fusion works out from the components' filters but their
variances (which the random walk moves every step): :attr:`ComponentLabels.memo`.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Components(NamedTuple):
    """The distinct filters, column by column: component c is cell (rows[c], cols[c]) of the
    (N, T) arrays; ``weights`` its summed weight in its road type's mixture, column j's
    components being ``bounds[j]:bounds[j + 1]``; ``cells`` (N, T) the component of every cell;
    ``index`` the flat index rows * T + cols of each component's cell; ``segments`` column j's
    components as range(bounds[j], bounds[j + 1])."""
    rows: np.ndarray
    cols: np.ndarray
    weights: np.ndarray
    bounds: np.ndarray
    cells: np.ndarray
    index: np.ndarray
    segments: list

    def at(self, values: np.ndarray) -> np.ndarray:
        """Each component's entry of an (N, T) array of the filters (m, P or floor)."""
        return values.take(self.index)

    def of(self, row: int, column: int) -> int:
        """The component of cell (row, column)."""
        return int(self.cells[row, column])

    def mixture_weights(self, columns: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """The weight of every component in the mixture over particles that takes particle i's
        filter of type ``columns[i]`` with weight ``weights[i]`` (e.g. each particle's own type)."""
        return np.bincount(self.cells[np.arange(columns.size), columns], weights=weights,
                           minlength=self.rows.size)

    def type_mixtures(self) -> list:
        """Each road type's mixture as (its components, the weights of the components), as
        :func:`.mixture.component_quantiles` takes mixtures."""
        weights = self.weights.tolist()
        return [(segment, weights) for segment in self.segments]

    def mixture(self, weights: np.ndarray) -> tuple:
        """The mixture of every component with ``weights`` (e.g. :meth:`mixture_weights`'), as
        :func:`.mixture.component_quantiles` takes mixtures."""
        return range(self.rows.size), weights.tolist()


class _Partition(NamedTuple):
    """What the labels alone decide: the fields of :class:`Components` but the weights, and the
    component of every cell flattened row by row (``flat``) for counting the weights."""
    rows: np.ndarray
    cols: np.ndarray
    bounds: np.ndarray
    cells: np.ndarray
    index: np.ndarray
    segments: list
    flat: np.ndarray


class ComponentLabels:
    """(N, T) int64 labels of the fusion's mu filters (module doc), below ``2 N + 64`` (renumbered
    when new ones would pass it). Change them only through the methods: each one forgets the
    partition into components worked out from the labels before."""

    def __init__(self, n_particles: int, n_types: int):
        self.labels = np.zeros((n_particles, n_types), dtype=np.int64)
        self._limit = 2 * n_particles + 64
        self._partition: _Partition | None = None
        # emptied whenever the labels change: values worked out from the components' m, floor,
        # belief and alternatives, which only an update changes, and an update relabels its cells
        self.memo: dict = {}

    def _forget(self) -> None:
        self._partition = None
        self.memo = {}

    def resample(self, ancestors: np.ndarray) -> None:
        self.labels = self.labels[ancestors]
        self._forget()

    def add_columns(self, keep: int, born: int) -> None:
        """Keep the first ``keep`` columns and append ``born`` of one label each (a born type's prior)."""
        self.labels = np.hstack([self.labels[:, :keep],
                                 np.zeros((self.labels.shape[0], born), dtype=np.int64)])
        self._forget()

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
        self._forget()

    def _compact(self) -> None:
        """Renumber each column's labels 0.. (the same partition into copies)."""
        for column in range(self.labels.shape[1]):
            self.labels[:, column] = np.unique(self.labels[:, column], return_inverse=True)[1].reshape(-1)

    def components(self, weights: np.ndarray) -> Components:
        """The distinct filters and their weights in each road type's mixture over particles."""
        if self._partition is None:
            self._partition = self._partition_of_labels()
        rows, cols, bounds, cells, index, segments, flat = self._partition
        n_types = cells.shape[1]
        summed = np.bincount(flat, weights=weights.repeat(n_types), minlength=rows.size)
        return Components(rows, cols, summed, bounds, cells, index, segments)

    def _partition_of_labels(self) -> _Partition:
        """Each (column, label) pair held by a cell is a component, numbered column by column."""
        n, n_types = self.labels.shape
        span = int(self.labels.max()) + 1                 # keys: column * span + label
        keys = self.labels + span * np.arange(n_types)
        flat = keys.ravel()
        total = span * n_types
        present = np.flatnonzero(np.bincount(flat, minlength=total))
        position = np.full(total, -1, dtype=np.int64)
        position[present] = np.arange(present.size)
        representative = np.empty(total, dtype=np.int64)
        representative[flat] = np.repeat(np.arange(n), n_types)
        cols = present // span
        bounds = np.searchsorted(cols, np.arange(n_types + 1))
        rows, cells = representative[present], position[keys]
        segments = [range(start, stop) for start, stop in zip(bounds[:-1].tolist(), bounds[1:].tolist())]
        return _Partition(rows, cols, bounds, cells, rows * n_types + cols, segments, cells.ravel())
