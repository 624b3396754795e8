"""Rao-Blackwellised Monte Carlo Data Association (Särkkä, Vehtari & Lampinen 2004, 2007;
paper sec. 2.2.1, eq. 4-9), vectorised over all particles and components.

Each particle holds one association history and, per Gaussian component, the Kalman mean and
covariance of its region mean (eq. 8). A step is a fixed sequence of array operations:

1. resample (when the ESS fell below threshold * N) with a pure weights -> ancestors function;
2. predict every component, P <- P + q I (eq. 11);
3. the optimal importance distribution over the C + 1 choices (clutter first):
   p(c | .) ∝ prior(c) N(y; m_c, P_c + R_c), clutter p_c / V (eq. 10, 12, 14);
4. draw one choice per particle from it (inverse CDF with one uniform per particle);
5. log-weight update by the log of its normaliser (the predictive likelihood of y);
6. Kalman (or VB adaptive Kalman) update of the chosen component only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .linalg import gaussian_log_density
from .model import RoadModel
from .noise import NOISE_MODELS
from .params import validate_params
from .priors import make_prior
from .resampling import RESAMPLERS, effective_sample_size


@dataclass
class StepResult:
    step: int                   # 0-based index of this measurement
    road_type: int              # association of the highest-weight particle (0 clutter)
    probabilities: np.ndarray   # (T+1,) association probabilities, clutter first
    ess: float                  # effective sample size after the update
    ancestors: np.ndarray       # (N,) parent of each particle in the previous step
    associations: np.ndarray    # (N,) type drawn by each particle (0 clutter)
    weights: np.ndarray         # (N,) normalised weights after the update
    means: np.ndarray           # (C, d) weighted region means
    covariances: np.ndarray     # (C, d, d) weighted region covariances
    component_type: np.ndarray  # (C,) type id of each component
    resampled: bool
    smoothed: tuple | None      # (step_index, road_type) `lag` steps back, once available


class RBMCDAFilter:
    """RBMCDA road-type classifier. Build with :meth:`from_params`; feed ``step(y)``."""

    def __init__(self, model: RoadModel, prior, noise, n_particles: int,
                 rng: np.random.Generator, resampling: str = 'systematic',
                 resampling_threshold: float = 0.5, fixed_lag: int = 20,
                 keep_history: bool = True):
        if n_particles < 1:
            raise ValueError('n_particles must be at least 1')
        self.model, self.prior, self.noise = model, prior, noise
        self.n = int(n_particles)
        self.rng = rng
        self.resample = RESAMPLERS[resampling]
        self.threshold = float(resampling_threshold)
        self.lag = int(fixed_lag)
        self.keep_history = keep_history
        n, d = self.n, model.dimension
        # Kalman means and covariances, stored entry-major, (d, N, C) and (d, d, N, C), so that
        # each matrix entry is one contiguous batch (see linalg); .m and .P are the
        # particle-first views (N, C, d) and (N, C, d, d).
        C = model.n_components
        self.m_entries = np.broadcast_to(model.means.T[:, None, :], (d, n, C)).copy()
        self.P_entries = np.broadcast_to(
            model.initial_mean_variance * np.eye(d)[:, :, None, None], (d, d, n, C)).copy()
        self.q = model.process_noise
        self.logw = np.full(n, -math.log(n))
        self._weights = np.full(n, 1.0 / n)
        self.prior_state = prior.initial_state(n)
        self.noise_state = noise.initial_state(n)
        self.k = 0
        self.ring = np.zeros((n, self.lag + 1), dtype=np.uint8)   # last lag+1 associations
        self._ancestry: list[np.ndarray] = []      # per step (ancestors, associations), offline
        self._log_comp_weight = model.log_component_weight()
        self._log_clutter = model.log_clutter()
        # one component per type in type order: the type prior needs no reindexing
        self._comp_index = None if np.array_equal(model.component_type,
                                                  np.arange(1, model.n_types + 1)) \
            else model.component_type - 1
        self._identity = np.arange(self.n)
        self._identity.flags.writeable = False     # shared by every non-resampling step
        self._indicator = model.type_indicator()
        self._choice_type = np.concatenate([[0], model.component_type]).astype(np.int64)

    @classmethod
    def from_params(cls, params: dict, n_particles: int | None = None,
                    rng: np.random.Generator | None = None, **overrides) -> 'RBMCDAFilter':
        """Filter from a (validated or raw) parameter dict; ``overrides`` replace its keys;
        ``keep_history=False`` keeps only the fixed-lag ring (bounded memory on line)."""
        keep_history = overrides.pop('keep_history', True)
        raw = {k: v for k, v in params.items()}
        raw.update(overrides)
        if n_particles is not None:
            raw['particles'] = n_particles
        params = validate_params(raw)
        if rng is None:
            rng = np.random.default_rng(None if params['seed'] < 0 else params['seed'])
        model = RoadModel.from_params(params)
        noise = NOISE_MODELS[params['noise_model']](
            model.covariances, forgetting=params['vb_forgetting'],
            iterations=params['vb_iterations'], prior_strength=params['vb_prior_strength'])
        return cls(model, make_prior(params, model.n_types), noise, params['particles'], rng,
                   params['resampling'], params['resampling_threshold'], params['fixed_lag'],
                   keep_history)

    @property
    def m(self) -> np.ndarray:
        """(N, C, d) Kalman means of the region means (a view)."""
        return self.m_entries.transpose(1, 2, 0)

    @property
    def P(self) -> np.ndarray:
        """(N, C, d, d) their covariances (a view)."""
        return self.P_entries.transpose(2, 3, 0, 1)

    @property
    def type_names(self) -> list:
        return self.model.type_names

    @property
    def weights(self) -> np.ndarray:
        """(N,) normalised weights."""
        return self._weights

    def check_measurement(self, y) -> np.ndarray:
        """y as a (d,) float array; ValueError for a wrong dimension or non-finite values."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self.model.dimension,):
            raise ValueError(f'measurement has shape {y.shape}, expected ({self.model.dimension},)')
        if not np.isfinite(y).all():
            raise ValueError('measurement has NaN or infinite values')
        return y

    def _resample_if_needed(self) -> tuple[np.ndarray, bool]:
        weights = self._weights
        # the tolerance keeps equal weights (ESS = N up to rounding) from resampling at threshold 1
        if self.k == 0 or effective_sample_size(weights) >= self.threshold * self.n - 1e-9:
            return self._identity, False
        idx = self.resample(weights, self.rng)
        # take() keeps them C-contiguous, which the in-place scatter of the update relies on
        self.m_entries = self.m_entries.take(idx, axis=1)
        self.P_entries = self.P_entries.take(idx, axis=2)
        self.ring = self.ring[idx]
        self.prior_state = {k: v[idx] for k, v in self.prior_state.items()}
        self.noise_state = {k: v[idx] for k, v in self.noise_state.items()}
        self.logw = np.full(self.n, -math.log(self.n))
        self._weights = np.full(self.n, 1.0 / self.n)
        return idx, True

    def step(self, y) -> StepResult:
        """Process one measurement y (d,) (eq. 4-14); raises ValueError leaving the state as is."""
        y = self.check_measurement(y)
        ancestors, resampled = self._resample_if_needed()
        n, k = self.n, self.k

        if self.q > 0:
            for i in range(self.model.dimension):                 # P <- P + q I
                self.P_entries[i, i] += self.q
        S = self.P_entries + self.noise.entries(self.noise_state)             # (d,d,N,C)
        residual = y[:, None, None] - self.m_entries                          # (d,N,C)
        log_lik, L, z = gaussian_log_density(S, residual)                     # (N,C)

        log_type_prior = self.prior.log_prior(self.prior_state, k, n)          # (N,T)
        log_joint = np.empty((n, self.model.n_components + 1))
        log_joint[:, 0] = self._log_clutter
        if self._comp_index is not None:
            log_type_prior = log_type_prior[:, self._comp_index]
        log_joint[:, 1:] = log_lik + log_type_prior + self._log_comp_weight
        top = log_joint.max(axis=1, keepdims=True)          # log-sum-exp, exp kept for reuse
        joint = np.exp(log_joint - top)
        norm = joint.sum(axis=1)
        choice_prob = joint / norm[:, None]
        log_norm = np.log(norm) + top[:, 0]                                   # (N,)

        u = self.rng.random(n)
        cdf = choice_prob.cumsum(axis=1)
        cdf[:, -1] = 1.0                          # rounding must never leave u beyond the last
        choice = (cdf < u[:, None]).sum(axis=1)
        types = self._choice_type[choice]

        logw = self.logw + log_norm
        logw[np.isnan(logw)] = -np.inf
        top = logw.max()
        if not np.isfinite(top):                   # every particle failed: start afresh
            logw[:] = 0.0
            top = 0.0
        weights = np.exp(logw - top)
        total = weights.sum()
        self.logw = logw - (top + math.log(total))
        weights /= total
        self._weights = weights

        rows = np.flatnonzero(choice)
        comps = choice[rows] - 1
        flat = rows * self.model.n_components + comps     # (particle, component) in (N*C)
        factor = ([[None if e is None else e.take(flat) for e in row] for row in L],
                  [e.take(flat) for e in z]) if self.noise.name == 'fixed' else None
        d = self.model.dimension
        m_flat, P_flat = self.m_entries.reshape(d, -1), self.P_entries.reshape(d, d, -1)
        m_new, P_new = self.noise.update(self.noise_state, rows, comps, m_flat.take(flat, axis=1),
                                         P_flat.take(flat, axis=2), y, factor)
        m_flat[:, flat] = m_new
        P_flat[:, :, flat] = P_new
        self.prior_state = self.prior.update(self.prior_state, types, k)

        self.ring[:, k % (self.lag + 1)] = types
        if self.keep_history:
            self._ancestry.append((ancestors, types.astype(np.uint8)))
        self.k += 1
        best = int(weights.argmax())
        smoothed = None
        if k >= self.lag:
            smoothed = (k - self.lag, int(self.ring[best, (k - self.lag) % (self.lag + 1)]))
        R = self.noise.covariance(self.noise_state)
        return StepResult(
            step=k, road_type=int(types[best]),
            probabilities=weights @ (choice_prob @ self._indicator),
            ess=effective_sample_size(weights), ancestors=ancestors, associations=types,
            weights=weights, means=(self.m_entries.transpose(0, 2, 1) @ weights).T,
            covariances=R if R.ndim == 3 else (weights @ R.reshape(n, -1)).reshape(R.shape[1:]),
            component_type=self.model.component_type.copy(), resampled=resampled,
            smoothed=smoothed)

    def best_history(self) -> np.ndarray:
        """(k,) associations of the currently highest-weight particle over all steps, traced
        back through the ancestors (the paper's retrospective 'best particle at the end')."""
        if not self.keep_history:
            raise RuntimeError('best_history needs keep_history=True')
        out = np.zeros(len(self._ancestry), dtype=np.int64)
        particle = int(self.logw.argmax())
        for step in range(len(self._ancestry) - 1, -1, -1):
            ancestors, types = self._ancestry[step]
            out[step] = types[particle]
            particle = int(ancestors[particle])
        return out

    def fixed_lag(self) -> list[tuple[int, int]]:
        """The remaining fixed-lag results at the end of a run: (step, road type) of the
        highest-weight particle for each step not yet emitted by ``step().smoothed``."""
        best = int(self.logw.argmax())
        first = max(0, self.k - self.lag)
        return [(j, int(self.ring[best, j % (self.lag + 1)])) for j in range(first, self.k)]
