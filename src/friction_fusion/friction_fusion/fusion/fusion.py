"""The composed fusion core: a mirror of the classifier's particles, each carrying a Kalman
filter of every road type's mu, and the pipeline that feeds it both streams in stamp order.

:class:`FrictionFusion` holds the per-particle state and applies one tyre measurement or one road
step at a time. :class:`FusionPipeline` puts :class:`~.alignment.StampAligner` in front of it and
is the one entry point of the live node and the offline tool, so the two cannot diverge.
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from typing import Mapping

import numpy as np

from . import kalman
from .alignment import StampAligner
from .components import ComponentLabels
from .evidence import robust_mu_update, soft_bound_update
from .history import RoadTypeHistory
from .mixture import (belief_layout, believed_from_layout, believed_mixtures, censored_component_quantiles,
                      component_moments, component_quantiles, mixture_moments)
from .params import FusionParameters
from .type_evidence import (LOWER_BOUND, VALID_MU, bound_log_likelihood, informative,
                            unattributed_mu_log_likelihood)

NS_PER_S = 1_000_000_000


# A road step works on arrays of N (100) particles or a handful of components, where numpy's
# reductions (min, max, all: ~4 us of fixed cost each on the dev VM) cost far more than their
# arithmetic; argmin/argmax and count_nonzero answer the same questions for a fraction of it.
def _least(values: np.ndarray):
    """values.min() of a non-empty array (the first NaN if it holds one, as min)."""
    return values[values.argmin()]


def _greatest(values: np.ndarray):
    """values.max() of a non-empty array (the first NaN if it holds one, as max)."""
    return values[values.argmax()]


def _every(mask: np.ndarray) -> bool:
    """mask.all() of a bool array."""
    return np.count_nonzero(mask) == mask.size


class FrictionFusion:
    """Per-particle friction state: m, P (N, T), last non-clutter association (N,), weights (N,),
    and the road-type history (N, steps) that attributes a mu to the road of its excitation.

    ``type_quantiles`` False: estimates carry no ``type_mu_lower_quantile`` (a caller that never
    reads it, e.g. ``offline`` writing no /friction/estimate); each type's quantile is then solved
    only on the steps whose estimate falls back to the conservative type. Every other field is
    the same either way."""

    def __init__(self, params: FusionParameters | None = None, type_quantiles: bool = True):
        self.params = params or FusionParameters()
        self.type_quantiles = bool(type_quantiles)
        self.type_names = list(self.params.type_names)
        self.n_types = len(self.type_names)
        self.prior_m = np.asarray(self.params.prior_mu, dtype=float)
        self.prior_P = np.asarray(self.params.prior_mu_variance, dtype=float)
        self.process_noise = np.asarray(self.params.process_noise, dtype=float)
        self.delay_ns = round(self.params.road_sensor_delay * NS_PER_S)
        self.horizon_ns = round(self.params.attribution_horizon * NS_PER_S)
        # the published lower quantiles' form (``lower_quantile``: censored or truncated)
        self._quantiles = censored_component_quantiles if self.params.lower_quantile == 'censored' \
            else component_quantiles
        self.history: RoadTypeHistory | None = None
        self.m: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.floor: np.ndarray | None = None   # (N, T) each Gaussian is truncated at this (0, or a bound)
        self.belief: np.ndarray | None = None  # (N, T) probability that the floor holds (evidence.py)
        # (N, T) each cell's changed-surface alternative filter and its weight (0: none; evidence.py)
        self.alt_m: np.ndarray | None = None
        self.alt_P: np.ndarray | None = None
        self.alt_w: np.ndarray | None = None
        self.conflict: np.ndarray | None = None   # (N, T) bool: the type's last valid mu contradicted it
        # (kind, (N,) log-likelihood) of the last valid mu or bound under each particle (type_evidence.py)
        self.type_evidence: tuple | None = None
        # which cells of m, P, floor are copies of each other (resampling): the estimate's components
        self.labels: ComponentLabels | None = None
        # 0..N-1: the particles' row indices, and the ancestors of a step that resamples nothing
        self._particles = np.zeros(0, dtype=np.int64)
        # (N, T) the type has a measured mu in the particle: configured types by their prior, a type
        # born on line once a valid mu reached it (until then its estimate is the conservative
        # type's, as an unknown road's; a lower bound raises its floor but says nothing of where
        # above it mu lies: the broad prior's mean would be the estimate)
        self.measured: np.ndarray | None = None
        self.road_type: np.ndarray | None = None   # last non-clutter association, 1..T, 0 = none yet
        self.clutter_since: np.ndarray | None = None   # stamp [ns] a particle's clutter run began, -1: none
        self.unknown: np.ndarray | None = None   # (N,) bool: the road under the particle is unknown
        self.known: np.ndarray | None = None     # (N,) its road type for attribution and output, 0: none
        self.unknown_ns = round(self.params.unknown_road_after * NS_PER_S)
        self.weights: np.ndarray | None = None
        self.time_ns: int | None = None
        self.run_id: str | None = None
        self.step: int | None = None
        self.synchronized = False
        self.fused = 0                 # measurements fused into at least one particle
        self.dropped = 0               # measurements no particle had a road type for
        self.particle_drops = 0        # (measurement, particle) pairs skipped for lack of a road type
        self.dropped_outside_horizon = 0   # spans before the oldest step held / older than the horizon
        self.skipped_type_change = 0   # measurements at least one particle skipped: span partly on no type
        self.particle_skips_type_change = 0
        self.mixed_span = 0            # measurements at least one particle fused over a span of several types
        self.particle_mixed_span = 0
        self.gated = 0                 # measurements at least one particle gated out
        self.particle_gated = 0
        self.resyncs = 0
        self.unknown_road_steps = 0    # steps whose most probable road was an unknown one
        self.bounds_fused = 0          # lower bounds mu >= u fused into at least one particle
        self.mu_conflicts = 0          # valid mu that most of the weight found in conflict with its type
        self.mu_outliers = 0           # ... explained most probably as a wrong fit
        self.mu_surface_changes = 0    # ... explained most probably as a changed surface

    @property
    def n_particles(self) -> int:
        return 0 if self.weights is None else int(self.weights.size)

    def _predict_to(self, stamp_ns: int) -> None:
        """Random walk up to stamp_ns; never backwards, and a jump back of over a second (a new
        timeline, e.g. a bag replayed again) restarts the clock without a prediction."""
        if self.time_ns is not None and self.P is not None:
            kalman.predict(self.P, self.process_noise, (stamp_ns - self.time_ns) / NS_PER_S)
        if self.time_ns is None or stamp_ns > self.time_ns or stamp_ns < self.time_ns - NS_PER_S:
            self.time_ns = int(stamp_ns)

    def fuse_measurement(self, stamp_ns: int, mu: float, variance: float,
                         excitation_start_ns: int = 0, excitation_end_ns: int = 0) -> int:
        """Kalman-update each particle's road type with one valid mu (eq. 15, 16).

        The road type is the one the particle held over the steps covering the excitation span
        [excitation_start_ns, excitation_end_ns], the data that identified mu; a particle whose
        type changed inside the span updates the type it held longest, by the mixture model of
        :meth:`_fuse_over_span`; a span partly on no road type is skipped and a span older than
        the horizon dropped. Without a span (0) it is the particle's road type at ``stamp_ns``.
        Particles whose innovation exceeds the gate skip it too. Returns the number of particles
        updated.
        """
        if self.m is None:
            self.dropped += 1
            return 0
        self._predict_to(stamp_ns)
        with self._relabelling_updates():
            if excitation_start_ns > 0 and self.history is not None:
                return self._fuse_over_span(mu, variance, excitation_start_ns, excitation_end_ns)
            columns, no_type = self._attributed_columns(0, 0)
            self._mark_measured(columns)
            prior_m, prior_P = self.m.copy(), self.P.copy()
            updated, gated = kalman.update(self.m, self.P, columns, float(mu), float(variance),
                                           self.params.innovation_gate, updated_columns=columns)
            rows = np.flatnonzero(columns >= 0)
            cols = columns[rows]
            self._robust(rows, cols, prior_m, prior_P, prior_m[rows, cols], prior_P[rows, cols] + variance,
                         mu, variance)
        return self._count_fused(updated, gated, no_type)

    def _robust(self, rows, cols, prior_m, prior_P, mean, variance, mu: float, r: float) -> None:
        """The plain update just applied to cells (rows, cols) becomes the update under the three
        explanations of a valid mu (:func:`.evidence.robust_mu_update`); conflicts flagged and counted."""
        p = self.params
        # a particle the mu is not attributed to holds a road of no known type (type_evidence.py)
        log_likelihood = np.full(self.n_particles, unattributed_mu_log_likelihood(
            float(mu), float(r), p.born_prior_mu, p.born_prior_mu_variance))
        self.type_evidence = (VALID_MU, log_likelihood)
        if rows.size == 0:
            return
        hypotheses = robust_mu_update(self, rows, cols, prior_m[rows, cols], prior_P[rows, cols], mean, variance,
                                      float(mu), float(r), p.mu_outlier_probability,
                                      p.surface_change_probability, p.surface_change_variance,
                                      p.mu_outlier_range)
        log_likelihood[rows] = hypotheses.log_likelihood
        self.conflict[rows, cols] = hypotheses.same < 0.5
        # a floor whose belief is gone is no floor (one component fewer to carry)
        gone = self.belief[rows, cols] < 1e-9
        if gone.any():
            self.floor[rows[gone], cols[gone]] = 0.0
            self.belief[rows[gone], cols[gone]] = 1.0
        weights = self.weights[rows]
        total = float(weights.sum())
        if total > 0.0 and float(weights @ hypotheses.same) < 0.5 * total:
            self.mu_conflicts += 1
            if float(weights @ hypotheses.outlier) >= float(weights @ hypotheses.alternative):
                self.mu_outliers += 1
            else:
                self.mu_surface_changes += 1

    @contextmanager
    def _relabelling_updates(self):
        """The cells of m, P, floor the block changes get new component labels (:mod:`.components`:
        equal labels must mean equal filters)."""
        before = [a.copy() for a in self._filters()]
        try:
            yield
        finally:
            after = self._filters()
            changed = np.zeros(self.m.shape, dtype=bool)
            for old, new in zip(before, after):
                changed |= old != new
            self.labels.relabel(changed, *after)

    def _filters(self) -> tuple:
        """The (N, T) arrays that make a cell's filter: what equal component labels mean equal."""
        return self.m, self.P, self.floor, self.belief, self.alt_m, self.alt_P, self.alt_w

    def _count_fused(self, updated: int, gated: int, no_type: np.ndarray) -> int:
        self.particle_gated += gated
        self.gated += int(gated > 0)
        if updated:
            self.fused += 1
        elif no_type.all():
            self.dropped += 1
        return updated

    def _fuse_over_span(self, mu: float, variance: float, start_ns: int, end_ns: int) -> int:
        """A valid mu with an excitation span: each particle's share of the span on each road type
        (its history), one type -> the Kalman update of that type; several -> the update of the
        type with the largest share under the mixture model of :func:`kalman.update_mixed_span`
        (to first order the fit reads the share-weighted mu; its variance allows for the fit's
        identifying samples lying on any of the surfaces, each with the probability of its
        share); a span partly on no road type (none yet, an unknown road) is skipped."""
        shares = self.history.span_shares(start_ns, end_ns, self.n_types)
        if shares is None:
            self.dropped_outside_horizon += 1
            return 0
        no_type = shares[:, 0] >= 1.0
        partly_none = (shares[:, 0] > 0.0) & ~no_type
        mixed = ~partly_none & (shares[:, 1:].max(axis=1) < 1.0)
        self.particle_drops += int(np.count_nonzero(no_type))
        skipped = int(np.count_nonzero(partly_none))
        self.particle_skips_type_change += skipped
        self.skipped_type_change += int(skipped > 0)
        typed = np.where((shares[:, 0] > 0.0)[:, None], 0.0, shares[:, 1:])
        prior_m, prior_P = self.m.copy(), self.P.copy()
        columns, gated, mean, predictive = kalman.update_mixed_span(self.m, self.P, typed, float(mu), float(variance),
                                                                    self.params.innovation_gate)
        rows = np.flatnonzero(columns >= 0)
        self._robust(rows, columns[rows], prior_m, prior_P, mean, predictive, mu, variance)
        fused_mixed = int(np.count_nonzero(mixed & (columns >= 0)))
        self.particle_mixed_span += fused_mixed
        self.mixed_span += int(fused_mixed > 0)
        self._mark_measured(columns)
        return self._count_fused(int(np.count_nonzero(columns >= 0)), gated, no_type)

    def fuse_lower_bound(self, stamp_ns: int, bound: float, excitation_start_ns: int = 0,
                         excitation_end_ns: int = 0, bound_variance: float = math.nan) -> int:
        """Soft censored update mu >= ``bound`` (variance ``bound_variance``; NaN: the parameter
        ``bound_variance_default``) of each particle's road type over the excitation span, with
        the odds ``bound_outlier_probability`` of the bound being wrong (:mod:`.evidence`). The
        type is the one the particle held over the span; a particle whose type changed inside the
        span skips it, since a bound reached on a mix of surfaces need not hold for the one held
        longest. Returns the number of particles whose floor rose."""
        if self.m is None:
            return 0
        self._predict_to(stamp_ns)
        attributed = self._attributed_columns(excitation_start_ns, excitation_end_ns)
        if attributed is None:
            return 0
        variance = bound_variance if math.isfinite(bound_variance) and bound_variance >= 0.0 \
            else self.params.bound_variance_default
        p = self.params
        self.type_evidence = (LOWER_BOUND, bound_log_likelihood(
            self.m, self.P, self.floor, self.belief, attributed[0], float(bound), float(variance),
            p.bound_outlier_probability, p.born_prior_mu, p.born_prior_mu_variance))
        with self._relabelling_updates():
            updated = soft_bound_update(self.m, self.P, self.floor, self.belief, attributed[0], float(bound),
                                        float(variance), self.params.bound_outlier_probability,
                                        self.params.quantile_level)
        self.bounds_fused += int(updated > 0)
        return updated

    def _mark_measured(self, columns: np.ndarray) -> None:
        rows = np.flatnonzero(columns >= 0)
        self.measured[rows, columns[rows]] = True

    def _attributed_columns(self, excitation_start_ns: int, excitation_end_ns: int):
        """(columns (N,), no_type (N,) bool) of the road type each particle held over the span, -1
        where it has none or its type changed inside the span; None for a span outside the history.

        Without a span (0) it is the particle's road type at the latest step.
        """
        columns = self.known - 1        # the latest step's road type, that of the message stamp
        type_change = None
        if excitation_start_ns > 0 and self.history is not None:
            span = self.history.span_types(excitation_start_ns, excitation_end_ns)
            if span is None:
                self.dropped_outside_horizon += 1
                return None
            lowest, highest = span
            type_change = lowest != highest
            columns = np.where(type_change, -1, lowest.astype(np.int64) - 1)
            changed = int(np.count_nonzero(type_change))
            self.particle_skips_type_change += changed
            self.skipped_type_change += int(changed > 0)
        no_type = columns < 0 if type_change is None else (columns < 0) & ~type_change
        self.particle_drops += int(np.count_nonzero(no_type))
        return columns, no_type

    def _reinitialise(self, n_particles: int) -> None:
        """A fresh mirror of n particles; every type starts from the type-level mixture so far."""
        if self.m is None:
            mean, variance = self.prior_m, self.prior_P
        else:
            mean, variance = mixture_moments(self.weights, self.m, self.P)
        # every type starts from the mixture's Gaussian moments, truncated at the lowest floor
        # all particles agreed on (0 at the start: friction is not negative)
        floor = np.zeros(self.n_types) if self.floor is None else self.floor.min(axis=0)
        belief = np.ones(self.n_types) if self.belief is None else self.belief.min(axis=0)
        self.m = np.tile(mean, (n_particles, 1))
        self.P = np.tile(variance, (n_particles, 1))
        self.floor = np.tile(floor, (n_particles, 1))
        self.belief = np.tile(np.where(floor > 0.0, belief, 1.0), (n_particles, 1))
        self.alt_m, self.alt_P, self.alt_w = (np.zeros((n_particles, self.n_types)) for _ in range(3))
        self.conflict = np.zeros((n_particles, self.n_types), dtype=bool)
        self.labels = ComponentLabels(n_particles, self.n_types)
        self._particles = np.arange(n_particles)
        measured = np.arange(self.n_types) < len(self.params.type_names)
        if self.measured is not None:
            measured |= self.measured.all(axis=0)
        self.measured = np.tile(measured, (n_particles, 1))
        self.road_type = np.zeros(n_particles, dtype=np.int64)
        self.clutter_since = np.full(n_particles, -1, dtype=np.int64)
        self.unknown = np.zeros(n_particles, dtype=bool)
        self.known = self.road_type
        self.weights = np.full(n_particles, 1.0 / n_particles)
        # the new particles have no past: spans before this step are dropped
        self.history = RoadTypeHistory(n_particles, self.horizon_ns) if self.horizon_ns > 0 else None

    def match_types(self, type_names) -> None:
        """Follow the classifier's road types (a ParticleSet's ``type_names``; empty: as
        configured): a type born there gets a column in every particle, mu from the broad born
        prior (``born_prior_mu``, ``born_prior_mu_variance``) and the mean process noise, so its
        lower quantile stays low until measured; a new run without them drops them."""
        names = list(type_names) or list(self.params.type_names)
        if names == self.type_names:
            return
        keep = min(len(names), len(self.type_names))
        born = len(names) - keep
        self.type_names, self.n_types = names, len(names)
        columns = [(self.prior_m, self.params.born_prior_mu),
                   (self.prior_P, self.params.born_prior_mu_variance),
                   (self.process_noise, float(np.mean(self.params.process_noise)))]
        self.prior_m, self.prior_P, self.process_noise = (
            np.concatenate([values[:keep], np.full(born, fill)]) for values, fill in columns)
        if self.m is not None:
            n = self.n_particles
            self.m = np.hstack([self.m[:, :keep], np.full((n, born), self.params.born_prior_mu)])
            self.P = np.hstack([self.P[:, :keep],
                                np.full((n, born), self.params.born_prior_mu_variance)])
            self.floor = np.hstack([self.floor[:, :keep], np.zeros((n, born))])
            self.belief = np.hstack([self.belief[:, :keep], np.ones((n, born))])
            self.alt_m, self.alt_P, self.alt_w = (np.hstack([a[:, :keep], np.zeros((n, born))])
                                                  for a in (self.alt_m, self.alt_P, self.alt_w))
            self.conflict = np.hstack([self.conflict[:, :keep], np.zeros((n, born), dtype=bool)])
            self.measured = np.hstack([self.measured[:, :keep], np.zeros((n, born), dtype=bool)])
            self.labels.add_columns(keep, born)

    def apply_step(self, stamp_ns: int, run_id: str, step: int, ancestors: np.ndarray,
                   associations: np.ndarray, weights: np.ndarray, type_names=()) -> dict:
        """Mirror one classifier step (checked arrays, see :func:`check_particle_set`) and estimate.

        Resampling is carried along by indexing every per-particle array with ``ancestors`` once;
        then each particle's road type becomes its new association unless that is clutter, and is
        recorded in the history from the step's effective stamp (s_k + road_sensor_delay).
        A new run, a step gap or a particle-count change re-initialises the mirror
        (``synchronized`` false for this step).
        """
        self.match_types(type_names)
        n = int(weights.size)
        first = self.m is None
        consistent = (not first and run_id == self.run_id and self.step is not None
                      and step == self.step + 1 and n == self.weights.size
                      and int(_greatest(ancestors)) < n)
        self._predict_to(stamp_ns)
        if consistent:
            # most steps keep every particle (the classifier resamples when its weights degenerate)
            if not _every(ancestors == self._particles):
                self._resample(ancestors)
            self.synchronized = True
        else:
            if not first:
                self.resyncs += 1
            self._reinitialise(n)
            # A run observed from its first step is in sync; joined midway it is not yet.
            self.synchronized = first and step == 0
        associated = associations > 0
        self.road_type = np.where(associated, associations, self.road_type)
        self.clutter_since = np.where(associated, -1,
                                      np.where(self.clutter_since < 0, int(stamp_ns), self.clutter_since))
        unknown = self._unknown_at(stamp_ns)
        if self.history is not None:
            # a road found unknown now was unknown since its clutter run began: no mu excited
            # there may go to the type held before it
            newly = (unknown & ~self.unknown).nonzero()[0]
            if newly.size:
                self.history.mark_unknown(newly, self.clutter_since[newly] + self.delay_ns)
        self.unknown = unknown
        self.known = np.where(unknown, 0, self.road_type)
        if self.history is not None:
            self.history.append(stamp_ns + self.delay_ns, self.known)
        self.weights = weights
        self.run_id, self.step = run_id, int(step)
        return self.estimate(stamp_ns)

    def _resample(self, ancestors: np.ndarray) -> None:
        """Carry the classifier's resampling along: every per-particle array indexed by ``ancestors``."""
        self.m = self.m[ancestors]
        self.P = self.P[ancestors]
        self.floor = self.floor[ancestors]
        self.belief = self.belief[ancestors]
        self.alt_m, self.alt_P, self.alt_w = self.alt_m[ancestors], self.alt_P[ancestors], self.alt_w[ancestors]
        self.conflict = self.conflict[ancestors]
        self.measured = self.measured[ancestors]
        self.road_type = self.road_type[ancestors]
        self.clutter_since = self.clutter_since[ancestors]
        self.unknown = self.unknown[ancestors]
        self.labels.resample(ancestors)
        if self.history is not None:
            self.history.resample(ancestors)

    def _unknown_at(self, stamp_ns: int) -> np.ndarray:
        """(N,) bool: the particle has associated every road measurement with clutter from the
        first of them to ``stamp_ns`` for at least ``unknown_road_after`` (a road unlike every
        trained type: its friction is no type's)."""
        if self.unknown_ns <= 0:
            return np.zeros(self.road_type.size, dtype=bool)
        return (self.clutter_since >= 0) & (int(stamp_ns) - self.clutter_since >= self.unknown_ns)

    def types_in_conflict(self) -> list[str]:
        """Names of the road types most of whose weight holds a valid mu in conflict (evidence.py)."""
        if self.conflict is None:
            return []
        return [name for name, flag in zip(self.type_names, (self.weights @ self.conflict > 0.5).tolist()) if flag]

    def road_type_posterior(self) -> np.ndarray:
        """(T + 1,) marginal posterior of the road type under the car from the particle weights and
        each particle's current road type: entry 0 is the weight of particles with none (no
        association yet, or an unknown road), entry j that of type j."""
        return np.bincount(self.known, weights=self.weights, minlength=self.n_types + 1)

    def estimate(self, stamp_ns: int) -> dict:
        """FrictionEstimate fields: per-type mixtures (eq. 17) and the road under the car.

        ``road_type`` is the most probable entry of the marginal road-type posterior
        (:meth:`road_type_posterior`). mu, its variance and lower quantile are those of the mixture
        over particles of each particle's own current type, sum_i w_i N(m_{i,k_i}, P_{i,k_i}); a
        particle without a type (none yet, or an unknown road) contributes the type with the
        lowest lower quantile (the conservative choice), and so does one on a type born on line
        that no valid mu has reached yet. When "no type" is the most probable
        entry, road_type is 0 and the figures are the conservative type's mixture, as before.
        Every component is its Gaussian truncated at its floor (0, or the highest lower bound fused):
        moments are of mixtures of truncated Gaussians; quantiles of the same Gaussians censored at
        their floors (``lower_quantile: censored``, the default) or truncated; never below 0.
        """
        level = self.params.quantile_level
        quantiles = self._quantiles
        rows = self._particles
        # each distinct filter once (components.py), its truncated moments for every mixture
        components = self.labels.components(self.weights)
        layout = self.labels.memo.get('belief_layout')
        if layout is None:        # the components' filters but P are as the labels last changed them
            layout = self.labels.memo['belief_layout'] = belief_layout(
                *(components.at(a) for a in (self.m, self.floor, self.belief, self.alt_m, self.alt_P, self.alt_w)))
        believed = believed_from_layout(layout, components.at(self.P))
        gaussians, mean_t, variance_t = believed.gaussians, believed.mean, believed.variance
        type_mu, type_variance = component_moments(components.weights, mean_t, variance_t, components.bounds)
        own_type = self.known - 1
        # every particle has a type and a measured one (a born type no mu has reached is not):
        # no particle falls back to the conservative type, so the own-type mixture is known now
        # and its quantile is solved with the types', in one pass
        typed = _every(own_type >= 0) and _every(self.measured[rows, own_type])
        posterior = self.road_type_posterior()
        road_type = int(posterior.argmax())
        # the types' quantiles: published, or needed for the conservative type (a particle without
        # a measured type, or no type the most probable)
        solve_types = self.type_quantiles or not typed or road_type == 0
        type_quantile = None
        if typed:
            columns = own_type
            own_weights = components.mixture_weights(columns, self.weights)
            if solve_types:
                *type_quantile, own_quantile = quantiles(
                    level, gaussians,
                    believed_mixtures(believed, components.type_mixtures() + [components.mixture(own_weights)]))
            else:
                (own_quantile,) = quantiles(level, gaussians,
                                            believed_mixtures(believed, [components.mixture(own_weights)]))
        else:
            type_quantile = quantiles(level, gaussians, believed_mixtures(believed, components.type_mixtures()))
        conservative = -1
        if type_quantile is not None:
            type_quantile = np.array(type_quantile)
            # the lowest lower quantile among the types some particle has measured (configured types
            # by their prior; a born type no valid mu has reached is what falls back, not a fallback:
            # its broad prior censored at 0 has quantile 0); among equal ones (censored quantiles held
            # on one floor, e.g. 0 under flat priors) the lowest mean
            candidates = np.flatnonzero(self.measured.any(axis=0))
            order = np.lexsort((type_mu[candidates], type_quantile[candidates]))
            conservative = int(candidates[order[0]])
        unknown_road = False
        if road_type == 0:
            # an unknown road (not merely none yet) holds most of the "no type" weight
            none_yet = float(self.weights[(self.known == 0) & ~self.unknown].sum())
            unknown_road = float(self.weights[self.unknown].sum()) > none_yet
            self.unknown_road_steps += int(unknown_road)
        if not typed:
            columns = np.where(self.known > 0, own_type, conservative)
            # a born type no mu has reached yet is as unknown as an unknown road: the conservative type
            columns = np.where(self.measured[rows, columns], columns, conservative)
        if road_type == 0:
            mu, variance, quantile = (type_mu[conservative], type_variance[conservative],
                                      type_quantile[conservative])
        else:
            if not typed:
                own_weights = components.mixture_weights(columns, self.weights)
                (own_quantile,) = quantiles(level, gaussians,
                                            believed_mixtures(believed, [components.mixture(own_weights)]))
            whole = np.array([0, own_weights.size])
            (mu,), (variance,) = component_moments(own_weights, mean_t, variance_t, whole)
            quantile = own_quantile
        best = int(self.weights.argmax())
        best_mu = mean_t[components.of(best, columns[best])]
        # the road under the car has evidence in conflict: most of the weight's own-type cell does
        conflict = bool(road_type > 0 and float(self.weights @ self.conflict[rows, columns]) > 0.5)
        estimate = {
            'stamp_ns': int(stamp_ns),
            'road_type': road_type,
            'mu': float(mu),
            'mu_variance': float(variance),
            'type_mu': type_mu,
            'type_mu_variance': type_variance,
            'mu_lower_quantile': float(quantile),
            'quantile_level': float(level),
            'mu_best_particle': float(best_mu),
            'type_mu_lower_quantile': type_quantile,
            'type_names': list(self.type_names),
            'mu_measurements_fused': int(self.fused),
            'synchronized': bool(self.synchronized),
            'road_type_probability': float(posterior[road_type]),
            'evidence_conflict': conflict,
            'unknown_road': unknown_road,
        }
        if not self.type_quantiles:
            del estimate['type_mu_lower_quantile']
        return estimate


def check_particle_set(fields: Mapping, configured_names):
    """ParticleSet fields -> (stamp_ns, run_id, step, ancestors, associations, weights,
    type_names) or ValueError. ``type_names`` (the classifier's, born types after the trained
    ones; empty in older messages) must begin with ``configured_names``."""
    try:
        stamp_ns = int(fields['stamp_ns'])
        run_id = str(fields['run_id'])
        step = int(fields['step'])
        ancestors = np.asarray(fields['ancestors'], dtype=np.int64).reshape(-1)
        associations = np.asarray(fields['associations'], dtype=np.int64).reshape(-1)
        weights = np.asarray(fields['weights'], dtype=float).reshape(-1)
        names = fields.get('type_names')        # a list, or an array from a message
        type_names = () if names is None else tuple(map(str, names))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f'malformed particle set: {exc}') from None
    configured = tuple(configured_names)
    if type_names and type_names[:len(configured)] != configured:
        raise ValueError(f'particle set road types ({", ".join(type_names)}) do not begin with the '
                         f'configured ones ({", ".join(configured)})')
    n_types = max(len(type_names), len(configured))
    n = weights.size
    if n == 0:
        raise ValueError('empty particle set')
    if ancestors.size != n or associations.size != n:
        raise ValueError(f'particle set arrays differ in length: {ancestors.size} ancestors, '
                         f'{associations.size} associations, {n} weights')
    if _least(ancestors) < 0 or _least(associations) < 0 or _greatest(associations) > n_types:
        raise ValueError(f'particle set association outside 0..{n_types} or negative ancestor')
    unusable = 'particle set weights must be finite, non-negative, not all zero'
    if not (_least(weights) >= 0.0 and _greatest(weights) < math.inf):     # NaN fails both
        raise ValueError(unusable)
    total = np.add.reduce(weights)       # weights.sum() of a 1-D array, without its Python wrapper
    if total <= 0.0:
        raise ValueError(unusable)
    return stamp_ns, run_id, step, ancestors, associations, weights / total, type_names


def check_tyre(fields: Mapping):
    """TyreFrictionMeasurement fields -> (stamp_ns, (mu, variance, excitation_start_ns,
    excitation_end_ns)) or (stamp_ns, None) if not valid. A missing span (older messages) is (0, 0).

    Raises ValueError for a measurement flagged valid whose numbers are unusable.
    """
    stamp_ns = int(fields['stamp_ns'])
    if not fields.get('mu_valid', False):
        return stamp_ns, None
    mu, variance = float(fields['mu']), float(fields['mu_variance'])
    if not (math.isfinite(mu) and math.isfinite(variance) and variance > 0.0):
        raise ValueError(f'valid mu with unusable values (mu {mu}, variance {variance})')
    start_ns = int(fields.get('excitation_start_ns', 0))
    end_ns = int(fields.get('excitation_end_ns', 0))
    if start_ns > 0 and not start_ns <= end_ns <= stamp_ns:
        raise ValueError(f'excitation span {start_ns}..{end_ns} is not an interval before the stamp {stamp_ns}')
    if start_ns <= 0:
        start_ns = end_ns = 0
    return stamp_ns, (mu, variance, start_ns, end_ns)


def check_lower_bound(fields: Mapping):
    """(bound, excitation_start_ns, excitation_end_ns, variance) of a TyreFrictionMeasurement that closes an
    excitation episode (``mu_lower_bound_valid``), or None. A missing or unusable bound (NaN, <= 0)
    is None: it carries no information; a span that is not an interval before the stamp is (0, 0)."""
    if not fields.get('mu_lower_bound_valid', False) or fields.get('mu_valid', False):
        return None
    bound = float(fields.get('mu_lower_bound', math.nan))
    if not (math.isfinite(bound) and bound > 0.0):
        return None
    stamp_ns = int(fields['stamp_ns'])
    start_ns = int(fields.get('excitation_start_ns', 0))
    end_ns = int(fields.get('excitation_end_ns', 0))
    if not (start_ns > 0 and start_ns <= end_ns <= stamp_ns):
        start_ns = end_ns = 0
    variance = float(fields.get('mu_lower_bound_variance', math.nan))    # NaN: older messages
    return bound, start_ns, end_ns, variance


class FusionPipeline:
    """Both input streams in, estimates out, in the one order live and offline share.

    ``add_tyre`` and ``add_particles`` take message fields (header as ``stamp_ns``, as
    :func:`friction_io.convert.message_to_fields` gives them) and return the FrictionEstimate field
    dicts that became ready; ``poll(force=True)`` applies the oldest pending step without waiting
    for the tyre stream; ``flush()`` applies all of them (end of input).
    """

    def __init__(self, params: FusionParameters | None = None, type_quantiles: bool = True):
        self.params = params or FusionParameters()
        self.fusion = FrictionFusion(self.params, type_quantiles)
        self.aligner = StampAligner(self.fusion.delay_ns,
                                    self.params.max_buffered_tyre)
        self.tyre_count = 0
        self.valid_mu_count = 0
        self.lower_bound_count = 0
        self.step_count = 0
        self.estimate_count = 0
        self.rejected: dict[str, int] = {}
        self.type_evidence: list[dict] = []    # RoadTypeEvidence fields not yet taken (take_type_evidence)
        self.type_evidence_count = 0

    def reject(self, reason: str) -> None:
        """Count an input refused (by reason, in `rejected` of the counters)."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def add_tyre(self, fields: Mapping) -> list[dict]:
        """One TyreFrictionMeasurement (valid or not: every one advances the tyre clock)."""
        try:
            stamp_ns, measurement = check_tyre(fields)
        except (KeyError, TypeError, ValueError):
            self.reject('tyre_bad_values')
            raise
        self.tyre_count += 1
        payload = None
        if measurement is not None:
            self.valid_mu_count += 1
            payload = ('mu', (stamp_ns, *measurement))
        else:
            bound = check_lower_bound(fields)
            if bound is not None:
                self.lower_bound_count += 1
                payload = ('bound', (stamp_ns, *bound))
        self.aligner.add_tyre(stamp_ns, payload)
        events = self.aligner.pop_ready()
        return self._run(events) if events else []

    def add_particles(self, fields: Mapping) -> list[dict]:
        """One ParticleSet; ValueError (and no state change) for a malformed one."""
        try:
            checked = check_particle_set(fields, self.params.type_names)
        except ValueError:
            self.reject('particles_malformed')
            raise
        self.step_count += 1
        self.aligner.add_step(checked[0], checked)
        return self._run(self.aligner.pop_ready())

    def poll(self, force: bool = False) -> list[dict]:
        return self._run(self.aligner.pop_ready(force=force))

    def flush(self) -> list[dict]:
        return self._run(self.aligner.flush())

    def _run(self, events) -> list[dict]:
        estimates = []
        for kind, payload in events:
            if kind == 'tyre':
                what, values = payload
                self.fusion.type_evidence = None
                if what == 'mu':
                    self.fusion.fuse_measurement(*values)
                else:
                    self.fusion.fuse_lower_bound(*values)
                self._keep_type_evidence(values[0])
            else:
                estimates.append(self.fusion.apply_step(*payload))
        self.estimate_count += len(estimates)
        return estimates

    def _keep_type_evidence(self, stamp_ns: int) -> None:
        """The fused measurement's road-type evidence (type_evidence.py), for the classifier: only
        from a mirror in step with the classifier's particles, and only if it tells them apart."""
        fusion, evidence = self.fusion, self.fusion.type_evidence
        if not (self.params.road_type_evidence and evidence is not None and fusion.synchronized):
            return
        kind, log_likelihood = evidence
        if not informative(log_likelihood):
            return
        self.type_evidence.append({'stamp_ns': int(stamp_ns), 'run_id': fusion.run_id, 'step': int(fusion.step),
                                   'kind': int(kind), 'log_likelihood': np.array(log_likelihood, dtype=float)})
        self.type_evidence_count += 1

    def take_type_evidence(self) -> list[dict]:
        """The RoadTypeEvidence fields kept since the last call (oldest first)."""
        taken, self.type_evidence = self.type_evidence, []
        return taken

    def counters(self) -> dict:
        """Counts for diagnostics and summaries."""
        fusion, aligner = self.fusion, self.aligner
        return {
            'tyre_messages': self.tyre_count, 'valid_mu': self.valid_mu_count,
            'lower_bounds': self.lower_bound_count, 'lower_bounds_fused': fusion.bounds_fused,
            'particle_sets': self.step_count, 'estimates': self.estimate_count,
            'mu_fused': fusion.fused, 'mu_dropped_no_road_type': fusion.dropped,
            'particle_drops_no_road_type': fusion.particle_drops,
            'mu_dropped_outside_horizon': fusion.dropped_outside_horizon,
            'mu_skipped_type_change': fusion.skipped_type_change,
            'particle_skips_type_change': fusion.particle_skips_type_change,
            'mu_mixed_span': fusion.mixed_span, 'particle_mixed_span': fusion.particle_mixed_span,
            'mu_gated': fusion.gated, 'particle_gated': fusion.particle_gated,
            'mu_conflicts': fusion.mu_conflicts, 'mu_outliers': fusion.mu_outliers,
            'mu_surface_changes': fusion.mu_surface_changes,
            'road_type_evidence': self.type_evidence_count,
            'types_in_conflict': ','.join(fusion.types_in_conflict()),
            'resyncs': fusion.resyncs, 'unknown_road_steps': fusion.unknown_road_steps,
            'synchronized': fusion.synchronized, 'late_tyres': aligner.late_tyres,
            'overflow_tyres': aligner.overflow_tyres, 'forced_steps': aligner.forced_steps,
            'time_jumps': aligner.time_jumps,
            'pending_steps': aligner.pending_steps, 'buffered_mu': aligner.buffered_tyres,
            'rejected': dict(self.rejected),
        }
