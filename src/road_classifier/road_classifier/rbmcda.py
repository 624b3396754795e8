"""Rao-Blackwellised Monte Carlo Data Association (Särkkä, Vehtari & Lampinen 2004, 2007;
paper sec. 2.2.1, eq. 4-9), vectorised over all particles and components.

Each particle holds one association history and, per Gaussian component, the Kalman mean and
covariance of its region mean (eq. 8; :mod:`.regions` holds them). A step is a fixed sequence of
array operations, computed into scratch arrays and committed only at its end, so that a
numerical failure anywhere leaves the filter exactly as it was (:class:`FilterError`):

1. predict every component, P + q I (eq. 11), and its predictive likelihood N(y; m, S),
   S = P + q I + R, on the particles as they are (a resampled copy has its ancestor's numbers);
2. the optimal importance distribution over the C + 1 choices (clutter first):
   p(c | .) ∝ prior(c) N(y; m_c, S_c), clutter p_c / V (eq. 10, 12, 14), and its normaliser
   Z_i, the particle's predictive likelihood of y;
3. the step's log predictive likelihood log p(y_k | y_1:k-1) = log Σ w_i Z_i (the evidence);
4. resample with a pure weights -> ancestors function when the ESS is below threshold * N:
   on the previous weights w_i (``resampling_order: previous``, as Särkkä et al.) or on
   w_i Z_i (``adapted``: the fully adapted order; Z_i does not depend on the draw, so y_k
   already chooses which particles carry on);
5. draw one choice per particle from its importance distribution (inverse CDF, one uniform
   per particle); log-weights + log Z_i (previous order) or w_i Z_i as resampled (adapted);
6. Kalman (or VB adaptive Kalman) update of the chosen component only, its gain from the
   factor of step 1.

The reported figures (association marginal, fixed-lag marginal, ancestral line) are the
functions of :mod:`.summaries`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .births import Births, extend_model
from .common_mode import CommonMode
from .model import RoadModel
from .noise import NOISE_MODELS
from .params import validate_params
from .priors import make_prior
from .regions import Dynamics, make_regions
from .resampling import RESAMPLERS, effective_sample_size
from .sensor_scale import SCALED_NOISE_MODELS
from .summaries import ancestral_line, association_marginal, fixed_lag_marginal

ORDERS = ('previous', 'adapted')
# the region representations the common mode runs in (regions.EigenRegions and its scaled form);
# the VB models learn each region's covariance and follow a drift region by region
COMMON_MODE_NOISE_MODELS = ('fixed', 'fixed+scale')


class FilterError(RuntimeError):
    """A numerical failure inside a step; the filter is left exactly as before the step."""


def _view(array: np.ndarray, shape: tuple) -> np.ndarray:
    """``array`` reshaped without copying (raises rather than silently copy)."""
    view = array.view()
    view.shape = shape
    return view


@dataclass
class StepResult:
    step: int                   # 0-based index of this measurement
    road_type: int              # argmax of the association marginal (0 clutter)
    best_particle_type: int     # association drawn by the highest-weight particle
    probabilities: np.ndarray   # (T+1,) association marginal p(c_k | y_1:k), clutter first
    ess: float                  # effective sample size after the update
    ancestors: np.ndarray       # (N,) parent of each particle in the previous step
    associations: np.ndarray    # (N,) type drawn by each particle (0 clutter)
    weights: np.ndarray         # (N,) normalised weights after the update
    means: np.ndarray           # (C, d) weighted region means
    covariances: np.ndarray     # (C, d, d) weighted region covariances
    component_type: np.ndarray  # (C,) type id of each component
    resampled: bool
    # (j, (T+1,) fixed-lag marginal p(c_j | y_1:k), best particle's line at j) for
    # j = k - lag, once available
    smoothed: tuple | None
    step_log_likelihood: float  # log p(y_k | y_1:k-1)
    log_evidence: float         # log p(y_1:k), the running sum


class RBMCDAFilter:
    """RBMCDA road-type classifier. Build with :meth:`from_params`; feed ``step(y)``."""

    def __init__(self, model: RoadModel, prior, noise, n_particles: int,
                 rng: np.random.Generator, resampling: str = 'systematic',
                 resampling_threshold: float = 0.5, fixed_lag: int = 20,
                 keep_history: bool = True, resampling_order: str = 'previous',
                 births: Births | None = None, reversion_steps: float = 0.0,
                 common_mode: dict | None = None, motion_variance: float = 0.0):
        if n_particles < 1:
            raise ValueError('n_particles must be at least 1')
        if model.n_types > 255:
            raise ValueError(f'{model.n_types} road types: at most 255 (type ids are 8-bit in '
                             'the messages and the history)')
        if resampling_order not in ORDERS:
            raise ValueError(f'resampling_order: {resampling_order!r} is not one of '
                             f'{", ".join(ORDERS)}')
        self.model, self.prior, self.noise = model, prior, noise
        self.n = int(n_particles)
        self.rng = rng
        self.resample = RESAMPLERS[resampling]
        self.threshold = float(resampling_threshold)
        self.lag = int(fixed_lag)
        self.keep_history = keep_history
        self.adapted = resampling_order == 'adapted'
        n, d = self.n, model.dimension
        C = model.n_components
        self._d, self._C = d, C
        trained = C if births is None else births.C
        self.regions = make_regions(model, noise, n,
                                    Dynamics(model, trained, reversion_steps, motion_variance))
        # the sensor's gain shared by every region (common_mode.py), None: off
        self.common = None
        if common_mode is not None:
            if not hasattr(self.regions, 'innovation'):
                raise ValueError(f'common_mode: not available with noise model '
                                 f'{getattr(noise, "name", type(noise).__name__)!r} '
                                 '(fixed and fixed+scale only)')
            self.common = CommonMode(self.regions.rotated_means[:, :trained], n, **common_mode)
        self.births = births    # road types born on line (births.py), None: a fixed set
        self.q = model.process_noise
        self.logw = np.full(n, -math.log(n))
        self._weights = np.full(n, 1.0 / n)
        self._ess = effective_sample_size(self._weights)
        self._ess_limit = self.threshold * self.n - 1e-9
        self.prior_state = prior.initial_state(n)
        self.noise_state = noise.initial_state(n)
        if births is not None:                      # every slot starts free: the broad prior
            rows, slots = np.divmod(np.arange(n * births.B), births.B)
            births.reset_slots(rows, births.C + slots, self.regions, noise, self.noise_state)
        self.k = 0
        self._means = None        # (C, d) weighted region means of the last step (calibration)
        self._weighted_gain = (None, 1.0)    # (weights, Σ w_i g_i) of the last step's outputs
        self.log_evidence = 0.0
        self.ring = np.zeros((self.lag + 1, n), dtype=np.uint8)   # last lag+1 associations
        self._ancestry: list[np.ndarray] = []      # per step (ancestors, associations), offline
        self._log_comp_weight = model.log_component_weight()
        self._log_clutter = model.log_clutter()
        self._comp_weight_col = np.ascontiguousarray(self._log_comp_weight[:, None])
        # one component per type in type order: the type prior needs no reindexing
        self._comp_index = None if np.array_equal(model.component_type,
                                                  np.arange(1, model.n_types + 1)) \
            else model.component_type - 1
        self._identity = np.arange(self.n)
        self._identity.flags.writeable = False     # shared by every non-resampling step
        self._indicator = None if self._comp_index is None else model.type_indicator()
        self._choice_type = np.concatenate([[0], model.component_type]).astype(np.int64)
        # the choices are laid out choice-major (C+1, N), so that every reduction over them runs
        # along the leading axis (one pass over contiguous rows); row 0, clutter, is constant
        self._log_joint = np.empty((C + 1, n))
        self._log_joint[0] = self._log_clutter
        self._comp_joint = self._log_joint[1:]
        self._comp_weight_rows = np.repeat(self._comp_weight_col, n, axis=1)   # (C, N)
        self._joint = np.empty((C + 1, n))
        self._top, self._norm, self._log_norm = np.empty(n), np.empty(n), np.empty(n)
        # component index of each choice (clutter -1): of the drawn choices, one take
        self._choice_component = np.arange(-1, C)
        self._cdf = np.empty((C, n))
        self._below = np.empty((C, n), dtype=bool)
        self._count_dtype = np.uint8 if C < 255 else np.int64
        # numpy sums a contiguous row of at most 8 numbers left to right, as a reduction over
        # the leading axis does: equal normalisers; longer rows are summed pairwise
        self._rowwise_norm = C + 1 > 8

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
        births = None
        if params['birth_probability'] > 0:         # births.py: slots after the trained types
            births = Births(model, params['particles'], params['birth_probability'],
                            params['birth_max_types'], params['birth_confirm_count'],
                            round(params['birth_confirm_window'] * params['nominal_rate_hz']),
                            params['birth_share'])
            model = extend_model(model, params['birth_max_types'])
        scaled = params['noise_model'] in SCALED_NOISE_MODELS     # sensor-wide scale (sensor_scale.py)
        noise = (SCALED_NOISE_MODELS if scaled else NOISE_MODELS)[params['noise_model']](
            model.covariances, forgetting=params['vb_forgetting'],
            iterations=params['vb_iterations'], prior_strength=params['vb_prior_strength'],
            **({'scale_prior_strength': params['vb_scale_prior_strength']} if scaled else {}))
        common = None
        if params['common_mode'] and params['noise_model'] in COMMON_MODE_NOISE_MODELS:
            common = {'gain_std': params['common_gain_std'],
                      'gain_drift': params['common_gain_drift'],
                      'step_seconds': 1.0 / params['nominal_rate_hz']}
        filt = cls(model, make_prior(params, model.n_types), noise, params['particles'], rng,
                   params['resampling'], params['resampling_threshold'], params['fixed_lag'],
                   keep_history, params['resampling_order'], births,
                   params['region_reversion_time'] * params['nominal_rate_hz'], common,
                   params['region_motion_std'] ** 2)
        filt.params = params            # what it was built from (model_file.current_model)
        return filt

    @property
    def m(self) -> np.ndarray:
        """(N, C, d) Kalman means of the region means."""
        return self.regions.m

    @property
    def P(self) -> np.ndarray:
        """(N, C, d, d) their covariances."""
        return self.regions.P

    @property
    def type_names(self) -> list:
        return self.model.type_names if self.births is None else self.births.type_names

    @property
    def trained_model(self) -> RoadModel:
        """The road model as trained (without the born-type slots)."""
        return self.model if self.births is None else self.births.known

    @property
    def n_types(self) -> int:
        """Road types of the outputs (trained, plus those born so far)."""
        return self.model.n_types if self.births is None else self.births.n_types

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

    def step(self, y) -> StepResult:
        """Process one measurement y (d,) (eq. 4-14). ValueError for a malformed measurement,
        FilterError for a numerical failure; either way the filter is left exactly as it was."""
        return self._step(y, summaries=True)

    def advance(self, y) -> float:
        """:meth:`step` without the step's summaries (marginals, weighted regions): the same
        state, draws and evidence afterwards, for a caller that needs only ``log_evidence``
        (``tune``). Returns log p(y_k | y_1:k-1); the same errors as :meth:`step`."""
        return self._step(y, summaries=False)

    def apply_log_factor(self, log_factor) -> float:
        """Multiply each particle's weight by exp(log_factor[i]): a likelihood of other evidence
        under that particle's own hypothesis (e.g. the fusion's valid μ under the particle's
        type and μ filter). Applied to the log-weights now, so the next step's resampling
        decision (ESS) and its draws see it; NaN counts as -inf. Returns log Σ w_i f_i, which is
        added to ``log_evidence``. ValueError for a wrong shape or a factor that leaves no
        particle with weight (the filter is then unchanged)."""
        log_factor = np.asarray(log_factor, dtype=float)
        if log_factor.shape != (self.n,):
            raise ValueError(f'log factor has shape {log_factor.shape}, expected ({self.n},)')
        if np.isposinf(log_factor).any():
            raise ValueError('log factor has +inf values')
        logw = np.add(self.logw, log_factor)
        np.fmax(logw, -np.inf, out=logw)                                  # NaN -> -inf
        top = logw.max()
        if not math.isfinite(top):
            raise ValueError('the log factor leaves no particle with weight')
        weights = np.exp(logw - top)
        total = weights.sum()
        log_total = float(top + math.log(total))
        logw -= log_total
        weights /= total
        self.logw, self._weights = logw, weights
        self._ess = effective_sample_size(weights)
        self.log_evidence += log_total
        return log_total

    def _step(self, y, summaries: bool):
        y = self.check_measurement(y)
        # the VB update may fail after the draws: only then is the generator's state saved
        saved = self.rng.bit_generator.state if self.regions.may_fail_after_draw else None
        try:
            proposal = self._propose(y, summaries)
        except FilterError:
            if saved is not None:
                self.rng.bit_generator.state = saved
            raise
        except (ArithmeticError, ValueError) as exc:        # LinAlgError is a ValueError
            if saved is not None:
                self.rng.bit_generator.state = saved
            raise FilterError(f'{type(exc).__name__}: {exc}') from exc
        return self._commit(proposal, summaries)

    def _predictive(self, y):
        """Steps 1-2 on the committed particles: (choice probabilities (C+1, N), log Z (N,)),
        both in scratch arrays valid until the next step."""
        n, k = self.n, self.k
        # born-type slots beyond every particle's active ones and first free one: not computed
        components = None if self.births is None else self.births.components_in_use()
        if self.common is None:
            log_lik = self.regions.log_likelihood(y, self.noise_state, None, components)
        else:                            # in each particle's calibration coordinates
            calibrated, log_jacobian = self.common.calibrated(y)
            log_lik = self.regions.log_likelihood(calibrated, self.noise_state,
                                                  self.common.spread(), components)
            log_lik += log_jacobian                                           # (C, N)
        log_type_prior = self.prior.log_prior(self.prior_state, k, n)          # (N,T)
        if self.births is not None:
            log_type_prior = self.births.log_type_prior(log_type_prior)
        if self._comp_index is not None:
            log_type_prior = log_type_prior[:, self._comp_index]
        log_joint = self._log_joint                               # (C+1, N), row 0 clutter
        comp = self._comp_joint
        np.add(log_lik, log_type_prior.T, out=comp)
        np.add(comp, self._comp_weight_rows, out=comp)
        if self.births is not None:                       # free slots: the birth hypothesis
            self.births.birth_choices(comp, log_lik, self._group_open(y))
        top = np.maximum.reduce(log_joint, axis=0, out=self._top)   # log-sum-exp, exp kept
        joint = self._joint
        if components is None or components == self._C:
            np.subtract(log_joint, top, out=joint)
            np.exp(joint, out=joint)
        else:             # the slots beyond those in use are -inf in every particle: exp 0
            live = joint[:components + 1]
            np.subtract(log_joint[:components + 1], top, out=live)
            np.exp(live, out=live)
            joint[components + 1:] = 0.0
        norm = np.add.reduce(np.ascontiguousarray(joint.T), axis=1) if self._rowwise_norm \
            else np.add.reduce(joint, axis=0, out=self._norm)
        choice_prob = np.divide(joint, norm, out=joint)                       # (C+1, N)
        log_norm = np.log(norm, out=self._log_norm)
        log_norm += top                                                       # (N,)
        return choice_prob, log_norm

    def _group_open(self, y) -> bool:
        """The births' group test (birth_gate.py) on y against the weighted trained regions,
        all in the weighted common mode's calibration coordinates."""
        weights, C = self._weights, self.births.C
        if self.common is not None:
            cached, gain = self._weighted_gain
            y = y / (gain if cached is weights else self.common.weighted(weights))
        scale = 1.0
        if 'scale_rate' in self.noise_state:
            scale = float(weights.dot(self.noise_state['scale_rate'] /
                                      self.noise_state['scale_shape']))
        if self._means is None:
            self._means = self.regions.weighted_means(weights)
        return self.births.group_test(y, self._means[:C], scale)

    def _propose(self, y, summaries: bool = True) -> dict:
        """Everything of a step into new arrays; the filter's state is only read (the
        association marginal only with ``summaries``)."""
        n, k, C = self.n, self.k, self._C
        choice_prob, log_norm = self._predictive(y)
        # log p(y_k | y_1:k-1) = log Σ w_i Z_i: the previous normalised weights, before any
        # resampling (in either order; its estimate does not depend on the resampling draw)
        logw = np.add(self.logw, log_norm)
        top = np.maximum.reduce(logw)
        if math.isnan(top):                # a NaN weight becomes -inf (fmax leaves the rest)
            np.fmax(logw, -np.inf, out=logw)
            top = np.maximum.reduce(logw)
        if not math.isfinite(top):
            raise FilterError('no particle can explain the measurement (every weight is zero)')
        weights = np.subtract(logw, top)
        np.exp(weights, out=weights)
        total = np.add.reduce(weights)
        step_log_likelihood = float(top + math.log(total))
        if not math.isfinite(step_log_likelihood):
            raise FilterError(f'log predictive likelihood {step_log_likelihood}')
        resampled = False
        ancestors = self._identity
        if self.adapted:
            np.subtract(logw, step_log_likelihood, out=logw)
            weights /= total
            # Rao-Blackwellised over the resampling: the weights that chose the ancestors
            marginal_weights, marginal_choices = weights, choice_prob
            if effective_sample_size(weights) < self._ess_limit:
                ancestors, resampled = self.resample(weights, self.rng), True
                logw = np.full(n, -math.log(n))
                weights = np.full(n, 1.0 / n)
        elif k > 0 and self._ess < self._ess_limit:
            # the tolerance keeps equal weights (ESS = N up to rounding) from resampling at 1
            ancestors, resampled = self.resample(self._weights, self.rng), True
            logw = log_norm[ancestors] - math.log(n)
            top = logw.max()
            if not math.isfinite(top):
                raise FilterError('every resampled particle has zero weight')
            weights = np.subtract(logw, top)
            np.exp(weights, out=weights)
            total = weights.sum()
            np.subtract(logw, top + math.log(total), out=logw)
            weights /= total
        else:
            np.subtract(logw, step_log_likelihood, out=logw)
            weights /= total
        draw_prob = choice_prob[:, ancestors] if resampled else choice_prob
        if not self.adapted:
            marginal_weights, marginal_choices = weights, draw_prob

        u = self.rng.random(n)
        cdf = np.add.accumulate(draw_prob[:C], axis=0, out=self._cdf)
        below = np.less(cdf, u, out=self._below)  # the last choice (cdf 1) is never below u
        choice = np.add.reduce(below.view(np.uint8), axis=0, dtype=self._count_dtype)
        types = self._choice_type.take(choice)

        rows = below[0].nonzero()[0]                          # non-clutter particles
        component = self._choice_component.take(choice.take(rows))
        target = self.regions.columns(rows, component)                     # after the step
        if resampled:                                   # the columns as they are, to update
            parents = ancestors.take(rows)
            source = self.regions.columns(parents, component)
        else:
            parents, source = rows, target
        update = self.regions.propose(source, parents, component, y, self.noise_state)
        common_update = None
        if self.common is not None:        # only a trained type's measurement: see common_mode.py
            if rows.size and np.maximum.reduce(component) < self.common.C:     # the usual step: no slot
                common_rows, common_source, common_parents, common_component = \
                    rows, source, parents, component
            else:
                trained = component < self.common.C
                common_rows, common_source = rows[trained], source[trained]
                common_parents, common_component = parents[trained], component[trained]
            if common_rows.size:
                residual, s = self.regions.innovation(common_source)
                common_update = (common_rows, self.common.propose(
                    common_parents, common_component, residual, s))
        if not summaries:
            marginal = None
        elif self.births is None:
            marginal = association_marginal(marginal_weights,
                                            np.ascontiguousarray(marginal_choices.T),
                                            self._indicator)
        else:
            marginal = self.births.marginal(marginal_weights, marginal_choices,
                                            ancestors if resampled and not self.adapted else None)
        return {'ancestors': ancestors, 'resampled': resampled, 'logw': logw, 'weights': weights,
                'types': types, 'target': target, 'update': update, 'common': common_update,
                'chosen': (rows, component),
                'step_log_likelihood': step_log_likelihood, 'marginal': marginal}

    def _commit(self, p: dict, summaries: bool = True):
        """The proposal becomes the filter's state (nothing here can fail); the StepResult, or
        without ``summaries`` the step's log predictive likelihood."""
        n, k, C = self.n, self.k, self._C
        ancestors, types = p['ancestors'], p['types']
        target = p['target']
        self.regions.commit(ancestors if p['resampled'] else None, target, p['update'])
        if self.common is not None:
            rows, values = p['common'] or (None, None)
            self.common.commit(ancestors if p['resampled'] else None, rows, values)
        if p['resampled']:
            self.ring = self.ring[:, ancestors]
            self.prior_state = {key: v[ancestors] for key, v in self.prior_state.items()}
            self.noise_state = {key: v[ancestors] for key, v in self.noise_state.items()}
        changes = p['update'][1]
        if changes:
            rows, comps = p['chosen']
            if hasattr(self.noise, 'write_changes'):   # per-particle keys (sensor_scale.py)
                self.noise.write_changes(self.noise_state, rows, comps, changes)
            else:
                for key, values in changes.items():
                    self.noise_state[key][rows, comps] = values
        self.prior_state = self.prior.update(self.prior_state, types, k)
        if self.births is not None:                # births.py: confirm, name, free; output ids
            if p['resampled']:
                self.births.resample(ancestors)
            types = self.births.commit(types, k, p['weights'], self.regions, self.noise,
                                       self.noise_state)
        self.logw = p['logw']
        self._weights = weights = p['weights']
        self._ess = ess = effective_sample_size(weights)
        self.ring[k % (self.lag + 1)] = types
        if self.keep_history:
            self._ancestry.append((ancestors, types.astype(np.uint8)))
        self.k = k + 1
        self.log_evidence += p['step_log_likelihood']
        if not summaries:
            if self.births is not None:              # births.outputs keeps the born regions
                self._means = self.regions.weighted_means(weights)
                self.births.outputs(self._means, self.noise, self.noise_state, weights,
                                    self.regions)
            return p['step_log_likelihood']
        # region means of the outputs in the sensor's coordinates (common_mode.py)
        best = int(weights.argmax())         # the first of equal weights, as the fusion takes it
        smoothed = None
        if k >= self.lag:
            smoothed = self._lagged_marginal(k - self.lag, best)
        marginal = p['marginal']
        means = self._means = self.regions.weighted_means(weights)
        if self.births is None:
            R = self.noise.covariance(self.noise_state)
            covariances = R if R.ndim == 3 else weights.dot(R.reshape(n, -1)).reshape(R.shape[1:])
            component_type = self.model.component_type.copy()
        else:
            means, covariances, component_type = self.births.outputs(
                means, self.noise, self.noise_state, weights, self.regions)
        if self.common is not None:
            gain = self.common.weighted(weights)
            self._weighted_gain = (weights, gain)        # the next step's group test reads it
            means = means * gain
        return StepResult(
            step=k, road_type=int(marginal.argmax()), best_particle_type=int(types[best]),
            probabilities=marginal, ess=ess, ancestors=ancestors, associations=types,
            weights=weights, means=means, covariances=covariances,
            component_type=component_type, resampled=p['resampled'],
            smoothed=smoothed, step_log_likelihood=p['step_log_likelihood'],
            log_evidence=self.log_evidence)

    def _lagged_marginal(self, step: int, best: int | None = None) -> tuple:
        """(step, fixed-lag marginal, best particle's association) of a step in the ring;
        ``best`` the highest-weight particle when the caller has it."""
        lagged = self.ring[step % (self.lag + 1)]
        if best is None:
            best = int(self._weights.argmax())
        return (step, fixed_lag_marginal(self._weights, lagged, self.n_types), int(lagged[best]))

    def best_history(self) -> np.ndarray:
        """(k,) associations of the currently highest-weight particle over all steps, traced
        back through the ancestors (the paper's retrospective 'best particle at the end')."""
        if not self.keep_history:
            raise RuntimeError('best_history needs keep_history=True')
        return ancestral_line(self._ancestry, int(self.logw.argmax()))

    def fixed_lag(self) -> list[tuple]:
        """The remaining fixed-lag results at the end of a run, from the final posterior, as
        ``step().smoothed`` gives them, for each step it has not given yet."""
        return [self._lagged_marginal(j) for j in range(max(0, self.k - self.lag), self.k)]
