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

from .linalg import LOG_2PI, cholesky_columns, kalman_update_columns
from .model import RoadModel
from .noise import NOISE_MODELS
from .params import validate_params
from .priors import make_prior
from .resampling import RESAMPLERS, effective_sample_size


def _view(array: np.ndarray, shape: tuple) -> np.ndarray:
    """``array`` reshaped without copying (raises rather than silently copy)."""
    view = array.view()
    view.shape = shape
    return view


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
        C = model.n_components
        self._d, self._C = d, C
        self._fixed_factor = getattr(noise, 'reuses_factor', False)
        # One store (rows, N*C), particle-major columns: the Kalman means m (d rows) and
        # covariances P (d*d rows), entry-major so that each matrix entry is one contiguous batch
        # (see linalg), then the work rows of a step, by columns j of [S; m - y; P] (d rows of
        # d + 1 + d, factored in place by linalg.cholesky_columns): S = P + R into L, the
        # residual m - y into -z = -L⁻¹(y - m), a copy of P into W = L⁻¹P (fixed noise only: the
        # gain of every component, from the factor of its predictive likelihood), then diag L
        # (d). One take gathers everything the update of the chosen components needs, one
        # scatter writes their m and P back. .m_entries (d, N, C), .P_entries (d, d, N, C) are
        # views into it; .m and .P the particle-first views (N, C, d) and (N, C, d, d).
        dd = d * d
        self._k_rows = 2 * d + 1 if self._fixed_factor else d + 1
        self._store = np.zeros((d + dd + d * self._k_rows + d, n * C))
        self._store[:d] = np.broadcast_to(model.means.T[:, None, :], (d, n, C)).reshape(d, -1)
        self._store[d:d + dd] = np.broadcast_to(
            model.initial_mean_variance * np.eye(d)[:, :, None], (d, d, n * C)).reshape(dd, -1)
        self._bind_store()
        self.q = model.process_noise
        self.logw = np.full(n, -math.log(n))
        self._weights = np.full(n, 1.0 / n)
        self._ess = effective_sample_size(self._weights)
        self._ess_limit = self.threshold * self.n - 1e-9
        self.prior_state = prior.initial_state(n)
        self.noise_state = noise.initial_state(n)
        self.k = 0
        self.ring = np.zeros((n, self.lag + 1), dtype=np.uint8)   # last lag+1 associations
        self._ancestry: list[np.ndarray] = []      # per step (ancestors, associations), offline
        self._log_comp_weight = model.log_component_weight()
        self._log_clutter = model.log_clutter()
        self._comp_weight_col = np.ascontiguousarray(self._log_comp_weight[:, None])
        self._half_d_log2pi = 0.5 * d * LOG_2PI
        # one component per type in type order: the type prior needs no reindexing
        self._comp_index = None if np.array_equal(model.component_type,
                                                  np.arange(1, model.n_types + 1)) \
            else model.component_type - 1
        self._identity = np.arange(self.n)
        self._identity.flags.writeable = False     # shared by every non-resampling step
        self._indicator = model.type_indicator()
        self._choice_type = np.concatenate([[0], model.component_type]).astype(np.int64)
        self._flat_base = np.arange(n) * C - 1     # + choice: column of the chosen component
        # the choices are laid out choice-major (C+1, N), so that every reduction over them runs
        # along the leading axis (one pass over contiguous rows); row 0, clutter, is constant
        self._log_joint = np.empty((C + 1, n))
        self._log_joint[0] = self._log_clutter
        self._joint = np.empty((C + 1, n))
        self._cdf = np.empty((C, n))
        self._below = np.empty((C, n), dtype=bool)
        self._count_dtype = np.uint8 if C < 255 else np.int64
        # numpy sums a contiguous row of at most 8 numbers left to right, as a reduction over
        # the leading axis does: equal normalisers; longer rows are summed pairwise
        self._rowwise_norm = C + 1 > 8
        if self._fixed_factor:     # R of every (particle, component), laid out as S: one pass
            self._R_tiled = np.broadcast_to(noise.entries(self.noise_state),
                                            (d, d, n, C)).reshape(d, d, n * C).copy()

    def _bind_store(self):
        d, C, n = self._d, self._C, self.n
        dd = d * d
        store = self._store
        self._m_flat = store[:d]                                          # (d, N*C)
        self.m_entries = _view(self._m_flat, (d, n, C))
        self._P_flat = store[d:d + dd]                                     # (d*d, N*C)
        self.P_entries = _view(self._P_flat, (d, d, n, C))
        self._P_diag = store[d:d + dd:d + 1]                               # (d, N*C)
        rows = self._k_rows
        K = self._K = store[d + dd:d + dd + d * rows].reshape(d, rows, n * C)
        # S is exactly symmetric (P by construction, R symmetrised): its rows are its columns
        self._S4 = _view(K[:, :d], (d, d, n, C))
        self._negz = K[:, d]
        self._P_copy = K[:, d + 1:] if rows > d + 1 else None
        self._P_square = _view(self._P_flat, (d, d, n * C))
        self._diagL = store[d + dd + d * rows:]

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
        if y.shape != (self._d,):
            raise ValueError(f'measurement has shape {y.shape}, expected ({self._d},)')
        if not all(map(math.isfinite, y.tolist())):              # a loop over d, not arrays
            raise ValueError('measurement has NaN or infinite values')
        return y

    def _resample_if_needed(self) -> tuple[np.ndarray, bool]:
        # the tolerance keeps equal weights (ESS = N up to rounding) from resampling at threshold 1
        if self.k == 0 or self._ess >= self._ess_limit:
            return self._identity, False
        idx = self.resample(self._weights, self.rng)
        n, C = self.n, self._C
        self._store = self._store.reshape(-1, n, C).take(idx, axis=1).reshape(-1, n * C)
        self._bind_store()
        self.ring = self.ring[idx]
        self.prior_state = {k: v[idx] for k, v in self.prior_state.items()}
        self.noise_state = {k: v[idx] for k, v in self.noise_state.items()}
        self.logw = np.full(n, -math.log(n))
        self._weights = np.full(n, 1.0 / n)
        self._ess = effective_sample_size(self._weights)
        return idx, True

    def step(self, y) -> StepResult:
        """Process one measurement y (d,) (eq. 4-14); raises ValueError leaving the state as is."""
        y = self.check_measurement(y)
        ancestors, resampled = self._resample_if_needed()
        n, k, d, C = self.n, self.k, self._d, self._C
        noise = self.noise

        if self.q > 0:
            np.add(self._P_diag, self.q, out=self._P_diag)                   # P <- P + q I
        if self._fixed_factor:                                                # S = P + R
            np.add(self._P_square, self._R_tiled, out=self._K[:, :d])
        else:
            np.add(self.P_entries, noise.entries(self.noise_state), out=self._S4)
        negz = self._negz
        np.subtract(self._m_flat, y[:, None], out=negz)                       # m - y
        if self._fixed_factor:
            np.copyto(self._P_copy, self._P_square)
        log_det = cholesky_columns(self._K, self._diagL)    # S -> L, m - y -> -z, P -> W
        square = negz * negz
        maha = square[0] if d == 1 else np.add(square[0], square[1])
        for j in range(2, d):
            np.add(maha, square[j], out=maha)
        log_lik = maha + log_det                    # -2 log N(y; m, S) up to the constant d log 2π
        log_lik *= -0.5
        log_lik -= self._half_d_log2pi

        log_type_prior = self.prior.log_prior(self.prior_state, k, n)          # (N,T)
        if self._comp_index is not None:
            log_type_prior = log_type_prior[:, self._comp_index]
        log_joint = self._log_joint                               # (C+1, N), row 0 clutter
        comp = log_joint[1:]
        np.add(log_lik.reshape(n, C).T, log_type_prior.T, out=comp)
        np.add(comp, self._comp_weight_col, out=comp)
        top = log_joint.max(axis=0)                  # log-sum-exp, exp kept for reuse
        joint = np.subtract(log_joint, top, out=self._joint)
        np.exp(joint, out=joint)
        norm = np.ascontiguousarray(joint.T).sum(axis=1) if self._rowwise_norm \
            else joint.sum(axis=0)
        choice_prob = np.divide(joint, norm, out=joint)                       # (C+1, N)
        log_norm = np.log(norm)
        log_norm += top                                                       # (N,)

        u = self.rng.random(n)
        cdf = np.add.accumulate(choice_prob[:C], axis=0, out=self._cdf)
        below = np.less(cdf, u, out=self._below)  # the last choice (cdf 1) is never below u
        choice = np.add.reduce(below.view(np.uint8), axis=0, dtype=self._count_dtype)
        types = self._choice_type.take(choice)

        logw = self.logw
        np.add(logw, log_norm, out=logw)
        np.fmax(logw, -np.inf, out=logw)                                      # NaN -> -inf
        top = logw.max()
        if not math.isfinite(top):                 # every particle failed: start afresh
            logw[:] = 0.0
            top = 0.0
        weights = np.subtract(logw, top)
        np.exp(weights, out=weights)
        total = weights.sum()
        np.subtract(logw, top + math.log(total), out=logw)
        weights /= total
        self._weights = weights

        flat = (self._flat_base + choice)[below[0]]   # (particle, component) of non-clutter
        gathered = self._store.take(flat, axis=1)
        update = gathered[:d + d * d]
        if self._fixed_factor:
            # R is the one of the predictive likelihood: reuse its Cholesky factor
            kalman_update_columns(gathered, d)
        else:
            rows, comps = np.divmod(flat, C)
            m_new, P_new = noise.update(self.noise_state, rows, comps, gathered[:d],
                                        gathered[d:d + d * d].reshape(d, d, -1), y)
            update[:d] = m_new
            update[d:] = P_new.reshape(d * d, -1)
        self._store[:d + d * d, flat] = update
        self.prior_state = self.prior.update(self.prior_state, types, k)

        self.ring[:, k % (self.lag + 1)] = types
        if self.keep_history:
            self._ancestry.append((ancestors, types.astype(np.uint8)))
        self.k = k + 1
        best = int(weights.argmax())
        smoothed = None
        if k >= self.lag:
            smoothed = (k - self.lag, int(self.ring[best, (k - self.lag) % (self.lag + 1)]))
        R = noise.covariance(self.noise_state)
        # (N, C+1) in the layout the weighting always had (same BLAS call, same rounding); with
        # one component per type the indicator is the identity, and p @ I == p exactly
        choice_prob = np.ascontiguousarray(choice_prob.T)
        self._ess = ess = effective_sample_size(weights)
        return StepResult(
            step=k, road_type=int(types[best]),
            probabilities=weights @ (choice_prob if self._comp_index is None
                                     else choice_prob @ self._indicator),
            ess=ess, ancestors=ancestors, associations=types,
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
