"""A sensor-wide noise scale per particle: R_c = s Σ_c for every component c.

A road sensor that is noisier than on its calibration drive (spray, dirt on the window, ageing)
widens every region at once. The per-region VB models of :mod:`.noise` learn that from each
region's own measurements only, so a road type met for the first time after the sensor has
changed arrives with its narrow trained region while the region seen before has widened, and
the wide one takes the new type's measurements. Here one factor s per particle multiplies the
shape Σ_c of every component and is learnt from every measurement that particle associates,
whatever the type: the first segment's lesson carries over to the next.

Model (a mean-field variational Bayes extension of Särkkä & Nummenmaa 2009, as noise.py's):
y ~ N(m_c, Σ_c / λ), precision λ = 1/s ~ Gamma(a, b) (shape, rate) per particle, starting at
a = b = ``scale_prior_strength`` · d / 2 (E[λ] = 1: the trained noise, with the weight of
that many measurements, each adding d/2 to a; parameter ``vb_scale_prior_strength``). The
shape Σ_c is either

- ``fixed``: the trained R_c (``noise_model: fixed+scale``): one number per particle learnt;
- ``vb-full``: inverse-Wishart IW(ν, V) per (particle, component) as in
  :class:`.noise.FullVBNoise` (``noise_model: vb-full+scale``), the residuals divided by s.

At an update of the chosen component of each particle: a = ρa + d/2, b⁻ = ρb (the forgetting ρ
of the VB models, per update of the particle, so the scale follows a sensor that changes), the
shape's prediction (ν = ρν + 1, V⁻ = ρV), then ``iterations`` times: Kalman update with
R = (b/a) Σ̂_c; E = (y − m⁺)(y − m⁺)ᵀ + P⁺; b = b⁻ + ½ tr(E[Σ_c⁻¹] E); V = V⁻ + (a/b) E
(E[Σ_c⁻¹] = ν V⁻¹ of the shape before the measurement, resp. R_c⁻¹). The point estimate in
the predictive likelihood is (b/a) Σ̂_c with Σ̂_c = V/ν, resp. R_c.

``learn_scale=False`` keeps s = 1 exactly: then ``vb-full+scale`` is ``vb-full`` bit for bit and
``fixed+scale`` is ``fixed`` in its draws, weights, evidence and regions, bit for bit.

With the fixed shape, s R_c has R_c's eigenvectors, so the regions are filtered in R_c's
eigenbasis as with ``fixed`` (regions.ScaledEigenRegions; ``fixed_shape``) and the update is
:meth:`ScaledNoise.update_eigen`, the same iterations elementwise (no Cholesky): equal to the
full form (:meth:`ScaledNoise.update`) to rounding, at a third of its step cost.

The state is the shape's (per particle and component) plus ``scale_shape`` a and ``scale_rate``
b (N,) per particle, so :meth:`ScaledNoise.write_changes` writes the changes itself.
"""
from __future__ import annotations

import numpy as np

from .noise import FullVBNoise, kalman_update, symmetrise


class _TrainedShape:
    """Σ_c = the trained R_c (fixed+scale)."""

    def __init__(self, R: np.ndarray):
        self.R = symmetrise(np.asarray(R, dtype=float))               # (C, d, d)
        self.R_entries = np.ascontiguousarray(self.R.transpose(1, 2, 0)[:, :, None])
        self.R_inverse_entries = np.ascontiguousarray(np.linalg.inv(self.R).transpose(1, 2, 0))

    def initial_state(self, n: int) -> dict:
        return {}

    def covariance(self, state: dict, components: int | None = None) -> np.ndarray:
        return self.R[:components]                                        # (C, d, d)

    def entries(self, state: dict) -> np.ndarray:
        return self.R_entries                                             # (d, d, 1, C)

    def predict(self, state, rows, comps) -> dict:
        return {'comps': comps}

    def matrix(self, ctx) -> np.ndarray:
        return self.R_entries[:, :, 0, ctx['comps']]                     # (d, d, n)

    def absorb(self, ctx, outer, P, precision) -> None:
        pass

    def entries_scaled(self, state: dict, scale: np.ndarray) -> np.ndarray:
        return self.R_entries * scale[:, None]                            # (d, d, N, C)

    def predicted_inverse(self, state, rows, comps) -> np.ndarray:
        return self.R_inverse_entries[:, :, comps]

    def changes(self, ctx) -> dict:
        return {}


class _WishartShape(FullVBNoise):
    """Σ_c ~ IW(ν, V) per (particle, component): noise.FullVBNoise's state, prior and covariance,
    with the steps the scale's update needs (vb-full+scale)."""

    def __init__(self, R: np.ndarray, forgetting: float, prior_strength: float):
        super().__init__(R, forgetting=forgetting, prior_strength=prior_strength)

    def entries(self, state: dict) -> np.ndarray:
        return state['V'].transpose(2, 3, 0, 1) / state['nu']             # (d, d, N, C)

    def predict(self, state, rows, comps) -> dict:
        nu = self.rho * state['nu'][rows, comps] + 1.0
        V_pred = self.rho * state['V'][rows, comps].transpose(1, 2, 0)    # (d, d, n)
        return {'nu': nu, 'V_pred': V_pred, 'V': V_pred}

    def matrix(self, ctx) -> np.ndarray:
        return ctx['V'] / ctx['nu']

    def absorb(self, ctx, outer, P, precision) -> None:
        # s fixed at 1: the operations of noise.FullVBNoise in its order (equal bit for bit)
        V = ctx['V_pred'] + outer + P if precision is None \
            else ctx['V_pred'] + precision * (outer + P)
        ctx['V'] = 0.5 * (V + V.transpose(1, 0, 2))

    def entries_scaled(self, state: dict, scale: np.ndarray) -> np.ndarray:
        return state['V'].transpose(2, 3, 0, 1) * (scale[:, None] / state['nu'])

    def predicted_inverse(self, state, rows, comps) -> np.ndarray:
        """(d, d, n) E[Σ⁻¹] = ν V⁻¹ before the measurement (the forgetting cancels)."""
        inverse = np.linalg.inv(state['V'][rows, comps])
        return (inverse * state['nu'][rows, comps][:, None, None]).transpose(1, 2, 0)

    def changes(self, ctx) -> dict:
        return {'nu': ctx['nu'], 'V': ctx['V'].transpose(2, 0, 1)}


class ScaledNoise:
    """R_c = s Σ_c, s a sensor-wide scale per particle (see the module)."""

    def __init__(self, R: np.ndarray, forgetting: float = 0.999, iterations: int = 3,
                 prior_strength: float = 10.0, scale_prior_strength: float = 10.0,
                 shape: str = 'vb-full', learn_scale: bool = True):
        if shape == 'fixed':
            self.shape = _TrainedShape(R)
        elif shape == 'vb-full':
            self.shape = _WishartShape(R, forgetting, prior_strength)
        else:
            raise ValueError(f'scale shape {shape!r}: fixed or vb-full')
        self.name = f'{shape}+scale'
        # a fixed trained shape: the regions are filtered in R_c's eigenbasis
        # (regions.ScaledEigenRegions), the update by update_eigen
        self.fixed_shape = shape == 'fixed'
        self.d = np.asarray(R).shape[-1]
        self.rho = float(forgetting)
        self.iterations = int(iterations)
        self.a0 = float(scale_prior_strength) * self.d / 2.0
        self.learn_scale = bool(learn_scale)
        # update_eigen's constants as 0-d arrays (a ufunc converts a Python float each call)
        self._constants = (np.array(self.rho), np.array(1.0), np.array(0.5))
        self._half_d = np.array(0.5 * self.d)

    def initial_state(self, n: int) -> dict:
        state = self.shape.initial_state(n)
        state['scale_shape'] = np.full(n, self.a0)
        state['scale_rate'] = np.full(n, self.a0)
        return state

    @staticmethod
    def scale(state: dict) -> np.ndarray:
        """(N,) point estimate of s per particle, E[λ]⁻¹ = b/a."""
        return state['scale_rate'] / state['scale_shape']

    def covariance(self, state: dict, components: int | None = None) -> np.ndarray:
        return self.shape.covariance(state, components) * self.scale(state)[:, None, None, None]

    def entries(self, state: dict) -> np.ndarray:
        if not self.learn_scale:                      # s = 1: the shape's own numbers
            return self.shape.entries(state)
        return self.shape.entries_scaled(state, self.scale(state))        # (d, d, N, C)

    def update(self, state, rows, comps, m, P, y):
        ctx = self.shape.predict(state, rows, comps)
        if self.learn_scale:
            a = self.rho * state['scale_shape'][rows] + 0.5 * self.d
            b_pred = self.rho * state['scale_rate'][rows]
            b = b_pred
            # E[Σ⁻¹] of the shape before this measurement: one inverse per step, not per
            # iteration (the shape's own change by one measurement is left out of the scale's)
            inverse = self.shape.predicted_inverse(state, rows, comps)
        for _ in range(self.iterations):
            R = self.shape.matrix(ctx) * (b / a) if self.learn_scale else self.shape.matrix(ctx)
            m_new, P_new = kalman_update(m, P, R, y)
            residual = y[:, None] - m_new
            outer = residual[:, None] * residual[None, :]
            if self.learn_scale:
                # b⁻ + ½ tr(E[Σ⁻¹] E), E = outer + P⁺ (both symmetric)
                b = b_pred + 0.5 * np.sum(inverse * (outer + P_new), axis=(0, 1))
            self.shape.absorb(ctx, outer, P_new, a / b if self.learn_scale else None)
        changes = self.shape.changes(ctx)
        if self.learn_scale:
            changes['scale_shape'], changes['scale_rate'] = a, b
        return m_new, P_new, changes

    def update_eigen(self, state, rows, m, p, r, residual):
        """:meth:`update` with the fixed shape and the scale learnt, in the eigenbasis of each
        chosen R_c (regions.ScaledEigenRegions): rotated means m, predicted variances p, R_c's
        eigenvalues r and the rotated residual e = y - m, all (d, n). P and R are diagonal
        there, so the Kalman update with R = s r (s = b/a) is elementwise: with c = p / r and
        w = s r / (p + s r) = 1 / (1 + c / s), m⁺ = m + (1 - w) e, p⁺ = w p, y - m⁺ = w e, and
        tr(R_c⁻¹ E) for E = (y - m⁺)(y - m⁺)ᵀ + P⁺ is Σ_j w_j (w_j e_j² / r_j + c_j). The
        iterations of :meth:`update` (only b changes between them). In place: m and p become
        m⁺ and p⁺ in that basis; returns (m⁺, p⁺, changes)."""
        rho, one, half = self._constants
        a = state['scale_shape'].take(rows)
        a *= rho
        a += self._half_d
        b_pred = state['scale_rate'].take(rows)
        b_pred *= rho
        b = b_pred
        c = p / r
        square = residual * residual
        square /= r
        w = term = None
        for _ in range(self.iterations):
            w = np.multiply(c, a / b, out=w)
            w += one
            np.reciprocal(w, out=w)
            term = np.multiply(w, square, out=term)
            term += c
            term *= w
            b = np.add.reduce(term, axis=0)
            b *= half
            b += b_pred
        # the last Kalman update is the one with the scale before the last b
        np.subtract(one, w, out=term)
        term *= residual
        m += term
        p *= w
        return m, p, {'scale_shape': a, 'scale_rate': b}

    def write_changes(self, state: dict, rows, comps, changes: dict) -> None:
        """Commit: the shape's keys per (particle, component), the scale's per particle (each
        particle updates at most one component per step)."""
        for key, values in changes.items():
            if key in ('scale_shape', 'scale_rate'):
                state[key][rows] = values
            else:
                state[key][rows, comps] = values


def _scaled(shape: str):
    def make(R, **settings):
        return ScaledNoise(R, shape=shape, **settings)
    return make


SCALED_NOISE_MODELS = {'fixed+scale': _scaled('fixed'), 'vb-full+scale': _scaled('vb-full')}
