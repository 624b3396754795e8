"""Association priors p(c_k = j | c_{1:k-1}) over the road types (paper eq. 7, 13-14).

A prior is a small object with three vectorised methods over all particles:

- ``initial_state(n)``: dict of per-particle arrays, particles on the leading axis;
- ``log_prior(state, step, n)``: ``(n, T)`` log-probabilities of the types (normalised over types;
  the clutter probability p_c is applied by the filter, outside the prior);
- ``update(state, types, step)``: the state after each particle associated ``types`` (0 clutter).

Resampling indexes every array of the state with the ancestors, so a user-written prior only
needs to keep its per-particle memory in such arrays. Register it in ``PRIORS``.
"""
from __future__ import annotations

import math

import numpy as np
from .linalg import logsumexp


class UniformPrior:
    """Every type equally probable, whatever happened before."""

    def __init__(self, n_types: int):
        self.n_types = n_types
        self._cache = None

    def initial_state(self, n: int) -> dict:
        return {}

    def log_prior(self, state: dict, step: int, n: int) -> np.ndarray:
        if self._cache is None or len(self._cache) != n:
            self._cache = np.full((n, self.n_types), -math.log(self.n_types))
            self._cache.flags.writeable = False        # the same every step: built once
        return self._cache

    def update(self, state: dict, types: np.ndarray, step: int) -> dict:
        return state


class GammaPrior:
    """Paper eq. 13-14: the time from an association of type j to its next one is Gamma(a, b).

    The prior of type j at step k is the Gamma density at Δ_j, the time since type j's last
    association (Δ_j counts from the start for a type never seen), normalised over the types:
    p(c_k = j) ∝ Δ_j^(a-1) exp(-Δ_j / b). With the paper's a = 1 the density is proportional to
    the survival function exp(-Δ_j / b): a type seen recently is likelier. Δ is measured in
    road-sensor steps divided by ``rate_hz`` (seconds at the nominal rate), or in steps when
    ``rate_hz`` is None, so a run depends on the sequence only, never on arrival jitter. The
    parameter defaults count steps (b = 2 steps, 0.1 s at 20 Hz): with b = 2 s the prior is
    nearly flat over the sub-second flicker between overlapping types (README, measured).

    The density forgets a type exponentially fast (after a minute away, e^-30 with b = 2 s), so
    a road type not driven on for a while could never be associated again; a floor ε, the
    probability that the next measurement's type ignores the history (a road change), keeps
    every type reachable: p_j = (1 - ε) f(Δ_j) / Σ_i f(Δ_i) + ε / T.
    """

    def __init__(self, n_types: int, shape: float = 1.0, scale: float = 2.0,
                 rate_hz: float | None = 20.0, floor: float = 0.01):
        self.n_types = n_types
        self.shape = float(shape)
        self.scale = float(scale)
        self.time_per_step = 1.0 / rate_hz if rate_hz else 1.0
        self.floor = float(floor)
        self.floor_share = self.floor / n_types
        self.keep = 1.0 - self.floor
        # as 0-d arrays for the step (a ufunc converts a Python float on every call)
        self._floor_share, self._keep = np.array(self.floor_share), np.array(self.keep)
        self.rate = self.time_per_step / self.scale      # the Gamma normaliser cancels
        self._table = self._exp_table() if self.shape == 1.0 else None
        self._type_ids = np.arange(1, n_types + 1)[:, None]               # (T, 1)

    def initial_state(self, n: int) -> dict:
        # kept type-major in memory (an F-ordered (n, T) array, so last.T is contiguous): every
        # reduction over the types then runs over whole particle rows; the numbers are the same
        # in any layout (resampling hands back C order, which update() turns back)
        return {'last_step': np.asfortranarray(np.full((n, self.n_types), -1, dtype=np.int64))}

    def _exp_table(self):
        """exp(-i * rate) for i = 0 .. until it underflows to 0 (the density of a type unseen
        for i steps, bit for bit what np.exp gives), or None when that table would be large."""
        if not self.rate > 0:
            return None
        size = math.ceil(746.0 / self.rate) + 2                  # exp(-746) == 0.0
        if size > 1 << 20:
            return None
        table = np.exp(-np.arange(size) * self.rate)
        return table if table[-1] == 0.0 else None

    def log_prior(self, state: dict, step: int, n: int) -> np.ndarray:
        last = state['last_step']
        if self.n_types > 8:            # numpy sums rows of more than 8 pairwise: keep row order
            return self._log_prior_rows(np.ascontiguousarray(last), step)
        last = last.T                                                        # (T, n)
        if self.shape == 1.0:                 # -Δ_j / b up to a constant, which cancels
            top = np.maximum.reduce(last, axis=0)
            if self.floor != 0.0 and self._table is not None:
                density = self._table.take(top - last, mode='clip')         # exp((last - top) rate)
            else:
                logp = np.subtract(last, top) * self.rate
        else:
            logp = (last - step) * self.rate + (self.shape - 1.0) * np.log(
                (step - last) * self.time_per_step)
            logp -= logp.max(axis=0)
        if self.floor == 0.0:
            return (logp - logsumexp(logp, axis=0)).T
        if self.shape != 1.0 or self._table is None:
            density = np.exp(logp, out=logp)
        scale = np.add.reduce(density, axis=0)  # left to right over at most 8 types, as by rows
        np.divide(self._keep, scale, out=scale)
        density *= scale
        density += self._floor_share
        return np.log(density, out=density).T                               # (n, T)

    def _log_prior_rows(self, last: np.ndarray, step: int) -> np.ndarray:
        if self.shape == 1.0:
            logp = (last - last.max(axis=1, keepdims=True)) * self.rate
        else:
            logp = (last - step) * self.rate + (self.shape - 1.0) * np.log(
                (step - last) * self.time_per_step)
            logp = logp - logp.max(axis=1, keepdims=True)
        if self.floor == 0.0:
            return logp - logsumexp(logp, axis=1)[:, None]
        density = np.exp(logp)
        return np.log(density * (self.keep / density.sum(axis=1, keepdims=True)) + self.floor_share)

    def update(self, state: dict, types: np.ndarray, step: int) -> dict:
        """In place: last_step of the associated type of every non-clutter particle = step."""
        last = state['last_step']
        if not last.flags.f_contiguous:
            last = np.asfortranarray(last)
        np.putmask(last.T, self._type_ids == types, step)
        return {'last_step': last}


class MarkovPrior:
    """First-order Markov chain over the types: p(c_k = j | last type i) = A[i, j].

    The last type is the last non-clutter association; before any, the types are uniform.
    """

    def __init__(self, n_types: int, transition: np.ndarray):
        transition = np.asarray(transition, dtype=float)
        if transition.shape != (n_types, n_types):
            raise ValueError(f'markov_matrix: needs {n_types}x{n_types} entries')
        if np.any(transition < 0) or not np.allclose(transition.sum(axis=1), 1.0):
            raise ValueError('markov_matrix: rows must be non-negative and sum to 1')
        self.n_types = n_types
        with np.errstate(divide='ignore'):
            uniform_row = np.full((1, n_types), -math.log(n_types))
            self.log_table = np.vstack([uniform_row, np.log(transition)])  # row 0: no type yet

    def initial_state(self, n: int) -> dict:
        return {'last_type': np.zeros(n, dtype=np.int64)}

    def log_prior(self, state: dict, step: int, n: int) -> np.ndarray:
        return self.log_table[state['last_type']]

    def update(self, state: dict, types: np.ndarray, step: int) -> dict:
        return {'last_type': np.where(types > 0, types, state['last_type'])}


def markov_matrix(n_types: int, stay_probability: float) -> np.ndarray:
    """Transition matrix staying with ``stay_probability``, leaving to any other type equally."""
    if n_types == 1:
        return np.ones((1, 1))
    move = (1.0 - stay_probability) / (n_types - 1)
    return np.full((n_types, n_types), move) + np.eye(n_types) * (stay_probability - move)


PRIORS = ('uniform', 'gamma', 'markov')


def make_prior(params: dict, n_types: int):
    """The association prior named by ``params['prior']``."""
    name = params['prior']
    if name == 'uniform':
        return UniformPrior(n_types)
    if name == 'gamma':
        rate = params['nominal_rate_hz'] if params['gamma_time_unit'] == 'seconds' else None
        return GammaPrior(n_types, params['gamma_shape'], params['gamma_scale'], rate,
                          params['gamma_floor'])
    if name == 'markov':
        matrix = params.get('markov_matrix') or []
        if len(matrix):
            matrix = np.asarray(matrix, dtype=float).reshape(n_types, n_types) \
                if len(matrix) == n_types * n_types else np.asarray(matrix)
        else:
            matrix = markov_matrix(n_types, params['markov_stay_probability'])
        return MarkovPrior(n_types, matrix)
    raise ValueError(f'prior: unknown {name!r}; choose one of {", ".join(PRIORS)}')
