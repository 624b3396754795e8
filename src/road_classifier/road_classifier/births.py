"""Road types born on line: RBMCDA with an unknown number of targets (Särkkä, Vehtari &
Lampinen 2007, sec. 5; paper sec. 4, "an unknown number of road types").

Every particle owns ``max_types`` preallocated *slots*, extra Gaussian components after the
trained ones (the filter's arrays are sized for them once, so the step stays vectorised). A
slot is free, tentative or a born type. Next to clutter and the known types, the optimal
importance distribution of each particle gets one more choice, **birth**: the measurement
starts a new road type, in the particle's first free slot. Its prior probability is
``birth_probability`` (p_b) and its predictive density that of a region mean uniform over the
measurement volume, p_b / V (the density of y under a broad region prior: the clutter term's
form, so a birth competes with clutter on the first measurement and wins on the next ones only
if they gather where it was born). The slot's region filter holds a broad prior, variance
P_b = (V^(1/d))² / 12 per axis (a uniform over the volume's side), so the ordinary Kalman update
of the birth puts its mean at the measurement (a broad region prior centred on it) with
covariance ≈ R_b, the born region's noise: the mean of the trained types' covariances (a new
surface seen through the same sensor), learnt further by the VB noise models. The known types
share 1 − p_c − p_b; the association prior is renormalised over each particle's active types.

**Confirmation** (per particle, then by the particle system):
- a slot that has taken ``birth_confirm_count`` (M) associations, the birth included, within
  ``birth_confirm_window`` seconds (S, at ``nominal_rate_hz``) of its birth is confirmed;
- a confirmed slot becomes a born type of the outputs when the particles holding a confirmed
  slot of the same birth (same birth step) carry at least ``birth_share`` of the weight: it is
  given the next id T + 1, T + 2, … and the name new_1, new_2, …; a confirmed slot whose region
  mean lies within ``MATCH_DISTANCE`` region standard deviations (Mahalanobis under R_b) of an
  existing born type's weighted mean is that type (another particle's birth of the same
  surface, a step later);
- a slot that is not a born type S seconds after its birth dies: its slot is freed (broad prior
  and the noise model's prior again). Born types do not die.
Until a birth is named, its associations are reported as clutter (id 0), so the fusion's
unknown-road rule covers that time. All of this is array work over (N, max_types); the only
Python loops run over distinct births awaiting a name and over the named types, on the steps
that have such candidates.
"""
from __future__ import annotations

import math

import numpy as np

from scipy.special import gammaincinv

from .birth_gate import GroupGate
from .model import RoadModel

GATE_PROBABILITY = 0.999   # a measurement inside this ellipsoid of any active region starts no type
MATCH_DISTANCE = 2.0       # region standard deviations: a confirmed slot this close is that born type
NAME_PREFIX = 'new_'


def extend_model(model: RoadModel, slots: int) -> RoadModel:
    """The filter's model with ``slots`` born-type components after the trained ones (ids T+1..)."""
    T, d = model.n_types, model.dimension
    born_R = model.covariances.mean(axis=0)
    return RoadModel(
        [*model.type_names, *(f'slot_{b + 1}' for b in range(slots))],
        np.concatenate([model.component_type, T + 1 + np.arange(slots)]),
        np.concatenate([model.component_weight, np.ones(slots)]),
        np.vstack([model.means, np.broadcast_to(model.means.mean(axis=0), (slots, d))]),
        np.concatenate([model.covariances, np.broadcast_to(born_R, (slots, d, d))]),
        model.volume, model.clutter_probability, model.process_noise, model.initial_mean_variance)


class Births:
    """Birth, confirmation, naming and death of road types over all particles (see module)."""

    def __init__(self, model: RoadModel, n: int, probability: float, max_types: int,
                 confirm_count: int, window_steps: int, share: float):
        if not 0.0 < probability < 1.0 - model.clutter_probability:
            raise ValueError(f'birth_probability: {probability} must be in (0, 1 - '
                             f'clutter_probability)')
        self.known = model                      # the trained model (outputs)
        self.T, self.C, self.B = model.n_types, model.n_components, int(max_types)
        self.n, self.d = n, model.dimension
        self.M, self.window, self.share = int(confirm_count), int(window_steps), float(share)
        self.log_probability = math.log(probability)
        self.log_birth = self.log_probability - math.log(model.volume)
        self._log_birth_group = None
        # chi2_d quantile as scipy.stats.chi2.ppf gives it (2 P^-1(d/2, p)), without importing
        # scipy.stats (about a second of start-up in every node and tool)
        self.gate = float(2.0 * gammaincinv(self.d / 2.0, GATE_PROBABILITY))
        covariances = np.concatenate([model.covariances, np.broadcast_to(
            model.covariances.mean(axis=0), (self.B, self.d, self.d))])
        log_peak = -0.5 * (np.linalg.slogdet(covariances)[1] + self.d * math.log(2 * math.pi))
        self._log_gate = (log_peak - 0.5 * self.gate)[:, None]          # (C+B, 1)
        self._log_gate_known = self._log_gate[:self.C]
        # birth_choices' scratch with every slot free: y inside each trained region, any
        self._inside = (np.empty((self.C, n), dtype=bool), np.empty(n, dtype=bool))
        self._known_R_inv = np.linalg.inv(model.covariances)
        self._group_pending = (False, False, None)
        self._slot_choices = True               # birth_choices: some slot's choice may be > 0
        # log_type_prior's (T+B, N) type-major prior and its exp, and the exp by particle rows
        # (N, T+B), zero beyond the columns written (``_prior_columns``): scratch of every step
        self._prior = np.empty((self.T + self.B, n))
        self._prior_exp = np.empty((self.T + self.B, n))
        self._prior_rows = np.zeros((n, self.T + self.B))
        self._prior_columns = 0
        self._prior_by_particle = self._prior.T
        self._prior_top, self._prior_norm = np.empty(n), np.empty(n)
        self._prior_tail_free = False           # whether the slot rows of _prior are all -inf
        # the views of the step with every slot free: (T, N) exp, (N, T) columns, (T, N) prior
        self._prior_trained_views = (self._prior_exp[:self.T], self._prior_rows[:, :self.T],
                                     self._prior[:self.T])
        self.rejected_births = 0        # births refused because their region went singular
        p_c = model.clutter_probability
        self.log_keep = math.log1p(-p_c - probability) - math.log1p(-p_c)
        self.born_R = model.covariances.mean(axis=0)
        self._born_R_inv = np.linalg.inv(self.born_R)
        self.group = GroupGate(self.d, self.M, self.gate)     # birth_gate.py
        # W_c with W_cᵀ W_c = R_c⁻¹ (the group test's whitening), trained then the born type's
        whitening = np.linalg.cholesky(np.concatenate([self._known_R_inv,
                                                       self._born_R_inv[None]])).transpose(0, 2, 1)
        self._known_whitening = whitening[:self.C]
        self._born_whitening = whitening[self.C]
        self._whitening_stack = self._known_whitening.reshape(-1, self.d)
        self._whitening_products = np.empty((self.C, self.d, self.d))
        self._whitened_means = np.empty((self.C, self.d))
        self._stack, self._stack_types = self._whitening_stack, 0     # _born_stack
        self._born_log_det_2pi = float(np.linalg.slogdet(2 * math.pi * self.born_R)[1])
        self.prior_variance = model.volume ** (2.0 / self.d) / 12.0
        self.indicator = None if np.array_equal(model.component_type, np.arange(1, self.T + 1)) \
            else model.type_indicator()
        shape = (n, self.B)
        self.birth_step = np.full(shape, -1, dtype=np.int64)     # -1: free
        self.count = np.zeros(shape, dtype=np.int64)             # associations since birth
        self.confirmed = np.zeros(shape, dtype=bool)
        self.type_id = np.zeros(shape, dtype=np.int64)           # output id of a born type, 0: none
        self.names: list[str] = []
        self._last_regions: list[tuple] = []    # (mean, R) of each born type when last held
        self.confirmed_births = 0
        self.deaths = 0
        self._changed()

    def _changed(self) -> None:
        """The slots' state (birth_step, type_id) has changed: its summaries are stale."""
        self._summary = None
        self._candidates = None     # whether some confirmed slot has no name (commit), unknown

    def _slots(self) -> '_SlotSummary':
        """What every step reads of the slots' state, recomputed only after it changed."""
        if self._summary is None:
            self._summary = _SlotSummary(self.birth_step, self.type_id, self.C, self.B)
        return self._summary

    # -- the proposal: the birth hypothesis in the optimal importance distribution --

    @property
    def n_types(self) -> int:
        """Road types of the outputs: trained plus born."""
        return self.T + len(self.names)

    @property
    def type_names(self) -> list:
        return [*self.known.type_names, *self.names]

    def components_in_use(self) -> int:
        """Components whose likelihood a step needs: the trained ones, every slot up to the
        last one active in any particle, and one more (each particle's first free slot lies
        at most there)."""
        return self._slots().in_use

    def log_type_prior(self, log_prior: np.ndarray) -> np.ndarray:
        """(N, T+B) association prior renormalised over each particle's active types and scaled
        by (1 - p_c - p_b) / (1 - p_c) (the filter applies 1 - p_c); free slots -inf."""
        # type-major (T+B, N): the maximum runs down whole particle rows; the sum runs along
        # each particle's T+B types in their order, as numpy sums a row (pairwise beyond 8), the
        # types not in use 0
        prior, T = self._prior, self.T
        types = log_prior.T
        slots = self._slots()
        top, norm = self._prior_top, self._prior_norm
        if slots.any_active:
            np.copyto(prior, types)
            np.copyto(prior[T:], -np.inf, where=slots.free.T)
            self._prior_tail_free = False
            # the slots beyond those in use are free in every particle: -inf, exp 0
            live = T + slots.in_use - self.C
            rows = prior[:live]
            np.maximum.reduce(prior, axis=0, out=top)
            exp, columns, out = self._prior_exp[:live], self._prior_rows[:, :live], prior[:live]
        else:                   # every slot free in every particle: the trained types alone
            if not self._prior_tail_free:           # the slot rows: -inf until a slot is active
                prior[T:] = -np.inf
                self._prior_tail_free = True
            live = T
            rows = types[:T]
            np.maximum.reduce(rows, axis=0, out=top)
            exp, columns, out = self._prior_trained_views
        np.subtract(rows, top, out=exp)
        np.exp(exp, out=exp)
        by_particle = self._prior_rows
        if live < self._prior_columns:
            by_particle[:, live:self._prior_columns] = 0.0
        self._prior_columns = live
        np.copyto(columns, exp.T)
        np.add.reduce(by_particle, axis=1, out=norm)
        np.log(norm, out=norm)
        norm += top
        norm -= self.log_keep
        np.subtract(rows, norm, out=out)                # the rows beyond stay -inf
        return self._prior_by_particle                  # prior.T, valid until the next call

    def group_test(self, y: np.ndarray, known_means: np.ndarray, scale: float) -> bool:
        """The group test of birth_gate.py on y (calibration coordinates of the weighted common
        mode) against the weighted trained regions ``known_means`` (C, d) and the born types,
        covariances R times the weighted sensor scale; kept for :meth:`commit`."""
        # W_c m_c: the products summed along each row, left to right (two array operations)
        products = np.multiply(self._known_whitening, known_means[:, None, :],
                               out=self._whitening_products)
        whitened = np.add.reduce(products, axis=2, out=self._whitened_means)
        stack = self._whitening_stack
        if self.names:
            born = np.array([mean for mean, _ in self._last_regions]) @ self._born_whitening.T
            whitened = np.concatenate([whitened, born])
            stack = self._born_stack()
        opened, keep = self.group.test(y, whitened, stack, scale)
        self._group_pending = (opened, keep, y)
        self._log_birth_group = None
        if opened:
            # the birth's predictive density with its region prior N(centre, R_b / (W - 1)):
            # N(y; centre, (1 + 1 / (W - 1)) s R_b)
            residual = self._born_whitening @ (y - self.group.centre())
            inflation = scale * (1.0 + 1.0 / (self.group.window - 1))
            self._log_birth_group = self.log_probability - 0.5 * (
                residual @ residual / inflation + self.d * math.log(inflation)
                + self._born_log_det_2pi)
        return opened

    def _born_stack(self) -> np.ndarray:
        """The group test's whitening stack with the born types' W_b, made once per count of
        born types."""
        G = len(self.names)
        if self._stack_types != G:
            self._stack = np.concatenate([self._whitening_stack,
                                          np.tile(self._born_whitening, (G, 1))])
            self._stack_types = G
        return self._stack

    def birth_choices(self, comp: np.ndarray, log_lik: np.ndarray,
                      group_open: bool = False) -> None:
        """In place on the (C+B, N) component rows: each particle's first free slot takes the
        birth hypothesis log(p_b / V), its other free slots -inf; active slots stay. The birth
        gate: where y lies outside the ``GATE_PROBABILITY`` ellipsoid of every active region of
        the particle (``log_lik`` (C+B, N); the Mahalanobis distance read off the density
        against the region's peak under its prior R), or everywhere when ``group_open`` (the
        recent measurements unexplained together, birth_gate.py; the birth then has the
        density of :meth:`group_test`, its region prior centred on the group)."""
        summary = self._slots()
        slots = comp[self.C:]
        # whether some slot may take this step's measurement (else every slot's choice is 0)
        self._slot_choices = summary.any_active
        if summary.any_active:
            np.copyto(slots, -np.inf, where=summary.free.T)
        else:
            slots[...] = -np.inf
        if summary.nowhere_free:
            return
        if group_open:
            may_birth = summary.any_free
            log_birth = self._log_birth_group
        else:
            log_birth = self.log_birth
            if summary.any_active:
                inside = np.greater_equal(log_lik, self._log_gate)      # (C+B, N)
                inside[self.C:] &= summary.active.T
                inside = np.logical_or.reduce(inside, axis=0)
            else:                                       # no slot region to lie inside
                known_inside, inside = self._inside
                np.greater_equal(log_lik[:self.C], self._log_gate_known, out=known_inside)
                np.logical_or.reduce(known_inside, axis=0, out=inside)
            if summary.everywhere_free:
                if np.logical_and.reduce(inside):
                    return
                may_birth = ~inside
            else:
                may_birth = summary.any_free & ~inside
        if np.logical_or.reduce(may_birth):
            particles = np.flatnonzero(may_birth)
            slots[summary.first_free.take(particles), particles] = log_birth
            self._slot_choices = True

    def marginal(self, weights: np.ndarray, choices: np.ndarray, ancestors) -> np.ndarray:
        """(T+1+G,) association marginal over the output types: known components summed into
        their types, a slot into its born type (tentative: clutter, id 0). ``choices`` (C+B+1, N),
        ``ancestors`` the particles whose slots the choices belong to (None: as they are)."""
        known = choices[:self.C + 1].T
        known_marginal = weights @ known if self.indicator is None \
            else (weights @ known) @ self.indicator
        if not self._slot_choices:           # every slot's choice 0: nothing to add
            if self.n_types == self.T:
                return known_marginal
            return np.concatenate([known_marginal, np.zeros(self.n_types - self.T)])
        marginal = np.zeros(self.n_types + 1)
        marginal[:self.T + 1] = known_marginal
        ids = self.type_id if ancestors is None else self.type_id[ancestors]
        marginal += np.bincount(ids.T.ravel(), weights=(choices[self.C + 1:] * weights).ravel(),
                                minlength=self.n_types + 1)
        return marginal

    # -- the commit: bookkeeping, confirmation, naming, death --

    def resample(self, ancestors: np.ndarray) -> None:
        for name in ('birth_step', 'count', 'confirmed', 'type_id'):
            setattr(self, name, getattr(self, name)[ancestors])
        self._changed()

    def commit(self, types: np.ndarray, k: int, weights: np.ndarray, regions, noise,
               noise_state: dict) -> np.ndarray:
        """Record step k's associations ``types`` (filter ids: slot b is T+1+b), confirm, name
        and free slots, reset the freed slots' regions; returns the output ids of ``types``."""
        T = self.T
        opened, keep, y = self._group_pending
        if y is not None:
            self.group.commit(y, keep, opened)
        rows = np.flatnonzero(types > T) if np.maximum.reduce(types) > T else None
        if rows is not None:
            slot = types[rows] - T - 1
            born = self.birth_step[rows, slot] < 0
            self.birth_step[rows[born], slot[born]] = k
            self.count[rows, slot] += 1
            self._changed()
            self._reject_singular(rows, slot, regions, noise, noise_state)
        # only births not yet named are confirmed or die: their slots have type_id 0
        summary = self._slots()
        if summary.pending:
            pending = summary.pending_mask
            age = None
            if rows is not None:
                # a slot reaches M only on a step that counts it (and then within its window,
                # since an unnamed slot dies at the window's end): on others none is to confirm
                age = k - self.birth_step
                confirm = pending & (self.count >= self.M)
                confirm &= age <= self.window
                self.confirmed |= confirm
                self._candidates = None
            # whether some pending birth is S old, from the summary before any naming
            dying = k - summary.first_pending_birth >= self.window
            if self._candidates is None:    # confirmed births without a name
                self._candidates = bool(np.logical_or.reduce(self.confirmed & pending, axis=None))
            named = self._candidates
            if named:
                self._name(weights, regions)
            if dying:
                dead = (k - self.birth_step if age is None else age) >= self.window
                if named:
                    dead &= self.type_id == 0          # a slot named at this step does not die
                dead &= pending
                if np.logical_or.reduce(dead, axis=None):
                    self._free(dead, regions, noise, noise_state)
        if rows is None:
            return types
        out = types.copy()
        out[rows] = self.type_id[rows, slot]
        return out

    def _reject_singular(self, rows, slot, regions, noise, noise_state: dict) -> None:
        """A birth whose region filter this step's update made singular (a non-finite mean, a
        variance that is not positive) is refused: its slots in ``rows`` are freed, counted in
        ``rejected_births``; the trained regions and every other slot stay as they are."""
        bad = regions.singular(regions.columns(rows, self.C + slot))
        if bad.any():
            rows, slot = rows[bad], slot[bad]
            self.rejected_births += int(len(np.unique(self.birth_step[rows, slot])))
            self.birth_step[rows, slot] = -1
            self.count[rows, slot] = 0
            self.confirmed[rows, slot] = False
            self.type_id[rows, slot] = 0
            self._changed()
            self.reset_slots(rows, self.C + slot, regions, noise, noise_state)

    def _name(self, weights: np.ndarray, regions) -> None:
        """Confirmed slots without a name: an existing born type if close to it, else a new one
        when their birth holds ``share`` of the weight."""
        candidates = self.confirmed & (self.type_id == 0)
        m = regions.m
        means = m[:, self.C:]                                           # (N, B, d)
        # distinct from every trained region of its particle (else a clone of a known type): the
        # mean of `count` measurements of region c lies within gate / count of it (chi2_d)
        diff = means[:, :, None, :] - m[:, None, :self.C, :]             # (N, B, C, d)
        clone = np.einsum('nbci,cij,nbcj->nbc', diff, self._known_R_inv, diff) \
            * np.maximum(self.count, 1)[:, :, None] < self.gate
        candidates &= ~clone.any(axis=2)
        for j in range(len(self.names)):
            type_id = self.T + 1 + j
            centre = self.type_mean(type_id, weights, means)
            if centre is None:
                continue
            diff = means - centre
            close = np.einsum('nbi,ij,nbj->nb', diff, self._born_R_inv, diff) \
                <= MATCH_DISTANCE ** 2
            self.type_id[candidates & close] = type_id
            self._changed()
            candidates &= ~close
        if not candidates.any():
            return
        for step in np.unique(self.birth_step[candidates]):
            group = candidates & (self.birth_step == step)
            if weights[group.any(axis=1)].sum() >= self.share and self.n_types < 255:
                self.names.append(self._next_name())
                self._last_regions.append((np.zeros(self.d), self.born_R))
                self.type_id[group] = self.n_types
                self._changed()
                self.confirmed_births += 1

    def _next_name(self) -> str:
        """new_1, new_2, ...: the first not taken (a saved model may have kept some)."""
        taken, j = set(self.type_names), 1
        while f'{NAME_PREFIX}{j}' in taken:
            j += 1
        return f'{NAME_PREFIX}{j}'

    def type_mean(self, type_id: int, weights: np.ndarray, means: np.ndarray):
        """Weighted mean (d,) of the slots holding born type ``type_id``, None if none does."""
        holding = (self.type_id == type_id) * weights[:, None]
        total = holding.sum()
        return None if total <= 0 else np.einsum('nb,nbd->d', holding, means) / total

    def _free(self, dead: np.ndarray, regions, noise, noise_state: dict) -> None:
        rows, slot = np.nonzero(dead)
        self.deaths += rows.size
        self.birth_step[dead] = -1
        self._changed()
        self.count[dead] = 0
        self.confirmed[dead] = False
        comps = self.C + slot
        self.reset_slots(rows, comps, regions, noise, noise_state)

    def reset_slots(self, rows, comps, regions, noise, noise_state: dict) -> None:
        """The slots' broad region prior and the noise model's prior again."""
        regions.reset(regions.columns(rows, comps), self.prior_variance)
        if noise_state:
            initial = noise.initial_state(1)
            for key, values in noise_state.items():
                if values.ndim < 2:     # per particle, not per component (sensor_scale.py):
                    continue            # a born type is seen by the same sensor, with its scale
                values[rows, comps] = initial[key][0, comps]

    def outputs(self, means: np.ndarray, noise, noise_state: dict, weights: np.ndarray,
                regions):
        """Region means (C+G, d), covariances (C+G, d, d) and component types (C+G,) of the
        outputs: the trained components, then each born type weighted over the particles."""
        known_R = noise.covariance(noise_state, self.C)      # the slots' only for born types
        if known_R.ndim == 4:
            known_R = (weights @ known_R.reshape(self.n, -1)).reshape(known_R.shape[1:])
        if not self.names:
            return means[:self.C], known_R, self.known.component_type.copy()
        R = noise.covariance(noise_state)
        slot_means = regions.m[:, self.C:]
        for j in range(len(self.names)):
            holding = (self.type_id == self.T + 1 + j) * weights[:, None]
            total = holding.sum()
            if total > 0:                # else the region last seen (no particle holds it now)
                holding /= total
                self._last_regions[j] = (
                    np.einsum('nb,nbd->d', holding, slot_means),
                    self.born_R if R.ndim == 3 else np.einsum('nb,nbij->ij', holding, R[:, self.C:]))
        born_means = [mean for mean, _ in self._last_regions]
        born_R = [cov for _, cov in self._last_regions]
        return (np.vstack([means[:self.C], born_means]), np.concatenate([known_R, born_R]),
                np.concatenate([self.known.component_type,
                                self.T + 1 + np.arange(len(self.names))]))


class _SlotSummary:
    """Functions of the slots' state that every step needs (:meth:`Births._slots`)."""

    def __init__(self, birth_step: np.ndarray, type_id: np.ndarray, C: int, B: int):
        self.free = birth_step < 0                                      # (N, B)
        self.active = ~self.free
        self.any_free = self.free.any(axis=1)                           # (N,)
        self.everywhere_free = bool(self.any_free.all())
        self.nowhere_free = not self.any_free.any()
        self.first_free = self.free.argmax(axis=1)                      # (N,)
        columns = self.active.any(axis=0)
        self.any_active = bool(columns.any())
        last = int(np.flatnonzero(columns)[-1]) if self.any_active else -1
        # the trained components, every slot up to the last active one, and one more
        self.in_use = C + min(B, last + 2)
        self.pending_mask = self.active & (type_id == 0)               # births not yet named
        self.pending = bool(self.pending_mask.any())
        self._birth_step = birth_step
        self._first_pending_birth = None

    @property
    def first_pending_birth(self) -> int:
        """The earliest birth step of the births not yet named (there are some)."""
        if self._first_pending_birth is None:
            self._first_pending_birth = int(np.minimum.reduce(self._birth_step[self.pending_mask]))
        return self._first_pending_birth
