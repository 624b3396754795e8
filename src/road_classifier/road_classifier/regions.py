"""The per-particle Kalman filters of the region means (paper eq. 8, 10-11), one per (particle,
component), all in one array with particles on the leading axis of its columns.

Three representations, one interface (``log_likelihood``, ``propose``, ``commit``,
``weighted_means``, ``m``, ``P``), chosen by the noise model:

- :class:`EigenRegions`, fixed R_c (``noise_model: fixed``). With P0 = p0 I and Q = q I every
  covariance of component c commutes with R_c: the prediction adds q I, and the update
  P - P (P + R)⁻¹ P is a rational function of P and R_c. So in the eigenbasis of R_c
  (R_c = U_c diag(r_c) U_cᵀ) P_c = U_c diag(p) U_cᵀ for every particle: d numbers instead of
  d x d, S = P + R diagonal, no Cholesky, the gain p / (p + r) elementwise. Exact; the means
  are kept rotated, m̃ = U_cᵀ m, the measurement rotated once per component.
- :class:`ScaledEigenRegions`, R_ic = s_i R_c (``noise_model: fixed+scale``, a scale per
  particle): s_i R_c has R_c's eigenvectors, so the same basis holds, S = p + q + s_i r; the
  scale's VB update runs in it too (sensor_scale.ScaledNoise.update_eigen).
- :class:`FullRegions`, any R (the VB noise models, R per particle and changing): m and P in
  full, S factored by a Cholesky over all columns (linalg.cholesky_columns), the update by the
  noise model.

Every trained region's own motion is mean-reverting to its trained mean (docs/road-regions.md):
x_k = μ_c + a (x_{k-1} - μ_c) + w, a = exp(-1 / τ), w ~ N(0, ((1 - a²) σ_m² + q) I), so its
stationary variance is about σ_m² (``region_motion_std``) and it cannot wander off to another
surface; a born slot (births.py) has no calibration and keeps
the random walk (a = 1, q). With a scalar a the prediction keeps P = p I in R_c's eigenbasis.
The measurement a region filter sees may differ per particle (``y`` (d, N): the sensor's
calibration coordinates of each particle's common mode, common_mode.py), and the common mode's
variance adds to each trained region's S (``spread``).

A step reads the committed arrays only (``log_likelihood`` predicts into scratch, ``propose``
into new arrays: the chosen columns gathered by one take and updated there); ``commit`` makes
the prediction the state and writes the updated columns over it, so a failure in between
leaves the regions as they were.
"""
from __future__ import annotations

import numpy as np

from .linalg import LOG_2PI, cholesky_columns

# numbers a step's log-likelihood may compute beyond the components in use, so that its operations
# run over whole contiguous rows of the scratch: an operation on the first components of each row
# (strided) costs about as much as one on 4096 more contiguous numbers
CONTIGUOUS_EXTRA = 4096


def _view(array: np.ndarray, shape: tuple) -> np.ndarray:
    """``array`` reshaped without copying (raises rather than silently copy)."""
    view = array.view()
    view.shape = shape
    return view


class _Rows:
    """Views of one buffer of :class:`EigenRegions`, made once: its blocks of d rows, (d, C*N)
    each (m̃, p, ỹ - m̃ first, s last), the means and residuals also as (d*C, N) for the
    operations with a per-component constant (a step then makes no view)."""

    def __init__(self, buffer: np.ndarray, d: int, C: int, n: int):
        self.state = buffer[:2 * d]                 # m̃ and p: what resampling copies
        self.m, self.p, self.residual = (buffer[j * d:(j + 1) * d] for j in range(3))
        self.s = buffer[-d:]
        self.m2 = _view(self.m, (d * C, n))
        self.m3 = _view(self.m, (d, C, n))
        self.residual3 = _view(self.residual, (d, C, n))
        self.state3 = _view(self.state, (2 * d, C, n))
        self._n = n
        self._cuts = {}

    def cut(self, K: int):
        """(p, s, residual (d, K*N), m⁻ and residual (d, K, N)) of the first K components,
        views made once per K."""
        cut = self._cuts.get(K)
        if cut is None:
            cols = K * self._n
            cut = self._cuts[K] = (self.p[:, :cols], self.s[:, :cols],
                                   self.residual[:, :cols], self.m3[:, :K],
                                   self.residual3[:, :K])
        return cut


class Dynamics:
    """Per-component prediction x = μ + a (x - μ) + w, w ~ N(0, c I) (see the module)."""

    def __init__(self, model, trained: int, reversion_steps: float, motion_variance: float = 0.0):
        C, q = model.n_components, model.process_noise
        a = np.ones(C)
        if reversion_steps > 0:
            a[:trained] = np.exp(-1.0 / reversion_steps)
        self.a = a
        self.c = (1.0 - a * a) * motion_variance + q
        self.target = (1.0 - a)[:, None] * model.means          # (C, d) (1 - a) μ
        self.reverting = bool((a < 1.0).any())


class EigenRegions:
    """Fixed R: the filters in the eigenbasis of each component's R (see the module). Columns
    are component-major (C, N), so every operation with a per-component constant runs along
    the particles (long contiguous rows)."""

    may_fail_after_draw = False
    blocks = 4          # d-row blocks of a buffer (ScaledEigenRegions: 5)

    def __init__(self, model, R: np.ndarray, n: int, dynamics: Dynamics | None = None):
        d, C = model.dimension, model.n_components
        self.d, self.C, self.n = d, C, n
        self.q = model.process_noise
        dynamics = dynamics or Dynamics(model, 0, 0.0)
        self.dynamics = dynamics
        self.reverting = dynamics.reverting
        r, U = np.linalg.eigh(R)                              # (C, d), (C, d, d)
        self.U = U
        self._r = np.ascontiguousarray(r.T.reshape(-1, 1))                # (d*C, 1), j-major
        c_rows = np.tile(dynamics.c, d)[:, None]                          # (d*C, 1), j-major
        # r + c of every column: p + (r + c) is then one operation on contiguous rows
        self._r_plus_q = np.repeat(self._r + c_rows, n, axis=1).reshape(d, -1)
        # ỹ = U_cᵀ y of every component as one (d*C, d) matrix product, j-major as the rows
        self._Ut_rows = np.ascontiguousarray(U.transpose(2, 0, 1).reshape(d * C, d))
        # two buffers (blocks * d, C*N): the state, rotated means m̃ (d rows) and variances p
        # along the eigenvectors (d rows), then scratch rows, the residual ỹ - m̃ (d rows) and
        # s = p + q + r (d rows), with constants a subclass gathers in between. A step predicts
        # every column into the other buffer (its state rows m⁻, p⁻, then ỹ - m⁻ and S), so
        # that one take of its leading rows gathers what an update needs, and commit makes it
        # the state by a swap (or a resampling take) instead of predicting again.
        self._buffers = [np.empty((self.blocks * d, C * n)) for _ in range(2)]
        self._rows = [_Rows(buffer, d, C, n) for buffer in self._buffers]
        current = self._rows[0]
        rotated = np.einsum('cji,cj->ic', U, model.means)          # (d, C): U_cᵀ m_c
        current.m2[...] = rotated.reshape(-1, 1)
        self._initial_rotated = rotated
        current.p[...] = model.initial_mean_variance
        # the mean reversion's a, (1 - a) μ̃, a² and c of every entry (d, C*N): an operation
        # with an array of its own shape is one pass, with a broadcast one row by row
        a = dynamics.a
        columns = (d, C, n)
        self._a_full = np.broadcast_to(a[None, :, None], columns).reshape(d, -1).copy()
        self._target_full = np.broadcast_to(((1.0 - a)[None, :] * rotated)[:, :, None],
                                            columns).reshape(d, -1).copy()
        self._a2_full = np.broadcast_to((a * a)[None, :, None], columns).reshape(d, -1).copy()
        self._c_full = np.broadcast_to(dynamics.c[None, :, None], columns).reshape(d, -1).copy()
        # the constants of every step as 0-d arrays: a ufunc converts a Python float each call
        self._q = np.array(self.q)
        self._minus_half = np.array(-0.5)
        self._half_d_log2pi = np.array(0.5 * d * LOG_2PI)
        self._work = (np.empty((d, C * n)), np.empty(C * n), np.empty(C * n))
        self._log_lik = _view(self._work[2], (C, n))
        self._proposed = None           # (columns, ỹ - m⁻, S) gathered by the last propose
        self._constant_cuts = {}

    def columns(self, particles: np.ndarray, components: np.ndarray) -> np.ndarray:
        """Column index of each (particle, component)."""
        return components * self.n + particles

    def log_likelihood(self, y: np.ndarray, noise_state, spread=None,
                       components: int | None = None) -> np.ndarray:
        """(C, N) log N(y; m⁻_c, P⁻_c + R_c (+ spread)) of every (component, particle) (into
        scratch); y (d,) or (d, N) per particle, ``spread`` (C_t, N) added to the first C_t
        components' S. The components after the first ``components`` are -inf (born-type
        slots no particle uses, births.py); they are computed all the same when they are few
        (:meth:`_extent`), each operation then running over whole contiguous rows, the numbers
        of each component the same either way."""
        K = self._extent(components)
        current, work = self._rows
        p, s = work.cut(K)[:2]
        r_plus_q = self._constant_cut(K)[0]
        if self.reverting:                    # s = a² p + (r + c), p⁻ = a² p + c
            np.multiply(current.p, self._a2_full, out=work.p)
            np.add(p, r_plus_q, out=s)
            work.p += self._c_full
        else:
            np.add(current.cut(K)[0], r_plus_q, out=s)
        self._predict_rest()
        self._add_spread(spread)
        return self._log_likelihood_from_scratch(y, K, components)

    def _extent(self, components: int | None) -> int:
        """The components a log-likelihood computes: all of them (whole contiguous rows) unless
        those after the first ``components`` hold more than ``CONTIGUOUS_EXTRA`` numbers."""
        if components is None or (self.C - components) * self.n * self.d <= CONTIGUOUS_EXTRA:
            return self.C
        return components

    def _constant_cut(self, K: int):
        """(r + c, c (d, K*N), the scratch of log N (d, K*N), (K*N,), (K*N,)) of the first K
        components, views made once per K."""
        cut = self._constant_cuts.get(K)
        if cut is None:
            cols = K * self.n
            quad, total, log_lik = self._work
            cut = self._constant_cuts[K] = (self._r_plus_q[:, :cols], self._c_full[:, :cols],
                                            quad[:, :cols], total[:cols], log_lik[:cols])
        return cut

    def _predict_rest(self) -> None:
        """The predicted means m⁻ of every column into the step's buffer (and p⁻ where the
        caller has not written it): what commit makes the state."""
        current, work = self._rows
        if self.reverting:
            np.multiply(current.m, self._a_full, out=work.m)
            work.m += self._target_full
        else:
            np.copyto(work.m, current.m)
            if self.q > 0:
                np.add(current.p, self._q, out=work.p)
            else:
                np.copyto(work.p, current.p)

    def _add_spread(self, spread) -> None:
        if spread is not None:
            s = self._rows[1].s
            trained = spread.size
            s[:, :trained] += spread.reshape(-1)

    def _log_likelihood_from_scratch(self, y: np.ndarray, K: int,
                                     components: int | None = None) -> np.ndarray:
        """log N(y; m⁻_c, S) of the first K components, m⁻ and S already in the step's buffer
        (S diagonal); those after the first ``components`` (None: all) then -inf."""
        d, C = self.d, self.C
        _, s, residual, m, residual3 = self._rows[1].cut(K)
        y_rot = self._Ut_rows.dot(y).reshape(d, C, -1)[:, :K]         # (d, K, 1) or (d, K, N)
        np.subtract(y_rot, m, out=residual3)
        # preallocated scratch: no page faults per step
        quad, total, log_lik = self._constant_cut(K)[2:]
        np.multiply(residual, residual, out=quad)
        np.divide(quad, s, out=quad)
        # reductions over the leading axis run over its rows in order: (q_0 + q_1) + q_2 ...
        np.add.reduce(quad, axis=0, out=total)
        np.multiply.reduce(s, axis=0, out=log_lik)                        # det S, then its log
        np.log(log_lik, out=log_lik)
        log_lik += total
        log_lik *= self._minus_half
        log_lik -= self._half_d_log2pi
        if components is not None and components < C:
            self._work[2][components * self.n:] = -np.inf
        return self._log_lik                    # (C, N), valid until the next call

    def propose(self, source: np.ndarray, particles: np.ndarray, components: np.ndarray, y,
                noise_state):
        """Updated (m̃, p) of the columns ``source`` (of ``particles``, ``components``) from the
        step's buffer of ``log_likelihood`` (m⁻, p⁻, ỹ - m⁻, S): ((2d, n) new m̃ then p, noise
        changes)."""
        d = self.d
        block = self._buffers[1].take(source, axis=1)
        p, residual, s = block[d:2 * d], block[2 * d:3 * d], block[-d:]
        gain = np.divide(p, s)
        block[:d] += gain * residual
        p -= gain * p
        self._proposed = (source, residual, s)      # left as they were: innovation reads them
        return block[:2 * d], {}

    def innovation(self, source: np.ndarray):
        """The rotated innovation ẽ and the diagonal S (d, n) of the columns ``source``, from
        the scratch of ``log_likelihood`` (the common mode's update, common_mode.py); after
        :meth:`propose` of the same columns, its gathered copies."""
        proposed = self._proposed
        if proposed is not None and proposed[0] is source:
            return proposed[1], proposed[2]
        rows = self._rows[1]
        return rows.residual.take(source, axis=1), rows.s.take(source, axis=1)

    @property
    def rotated_means(self) -> np.ndarray:
        """(d, C) U_cᵀ μ_c, the initial (trained) means in each component's eigenbasis."""
        return self._initial_rotated

    def commit(self, ancestors, target: np.ndarray, proposal) -> None:
        """The predicted state of ``log_likelihood`` becomes the state, resampled
        (``ancestors`` or None); the updated columns written over it."""
        d, n, C = self.d, self.n, self.C
        current, work = self._rows
        if ancestors is not None:
            np.take(work.state3, ancestors, axis=2, out=current.state3)
        else:
            self._buffers.reverse()
            self._rows.reverse()
        self._rows[0].state[:, target] = proposal[0]

    def reset(self, columns: np.ndarray, variance: float) -> None:
        """The initial mean and P = variance I in ``columns`` (a freed born-type slot,
        births.py); I commutes with every R, so the eigenbasis holds."""
        rows = self._rows[0]
        rows.m[:, columns] = self._initial_rotated[:, columns // self.n]
        rows.p[:, columns] = variance

    def singular(self, columns: np.ndarray) -> np.ndarray:
        """Whether the filter of each of ``columns`` has a non-finite mean or a variance that is
        not positive."""
        state = self._rows[0].state.take(columns, axis=1)                # (2d, n)
        p = state[self.d:]
        return ~(np.isfinite(state).all(axis=0) & (p > 0).all(axis=0))

    def weighted_means(self, weights: np.ndarray) -> np.ndarray:
        """(C, d) Σ_i w_i m_ic."""
        d, C = self.d, self.C
        rotated = self._rows[0].m2.dot(weights).reshape(d, C)
        return np.einsum('cij,jc->ci', self.U, rotated)

    @property
    def m(self) -> np.ndarray:
        """(N, C, d) Kalman means of the region means."""
        d, n, C = self.d, self.n, self.C
        return np.einsum('cij,jcn->nci', self.U, _view(self._rows[0].m, (d, C, n)))

    @property
    def P(self) -> np.ndarray:
        """(N, C, d, d) their covariances."""
        d, n, C = self.d, self.n, self.C
        p = _view(self._rows[0].p, (d, C, n))
        return np.einsum('cij,jcn,ckj->ncik', self.U, p, self.U)


class FullRegions:
    """Any R, per particle (VB): m and P in full, S factored by Cholesky (see the module)."""

    may_fail_after_draw = True

    def __init__(self, model, noise, n: int, dynamics: Dynamics | None = None):
        d, C = model.dimension, model.n_components
        self.d, self.C, self.n = d, C, n
        self.q = model.process_noise
        self.dynamics = dynamics = dynamics or Dynamics(model, 0, 0.0)
        self.reverting = dynamics.reverting
        self._c_cols = np.tile(dynamics.c, n)                   # (N*C,) particle-major columns
        self.noise = noise
        dd = d * d
        # state (d + d*d, N*C): m (d rows), P (d*d rows) entry-major, so that each matrix entry
        # is one contiguous batch (see linalg)
        self._state = np.zeros((d + dd, n * C))
        self._initial_means = model.means.T.copy()                       # (d, C)
        self._state[:d] = np.broadcast_to(model.means.T[:, None, :], (d, n, C)).reshape(d, -1)
        self._state[d:] = np.broadcast_to(
            model.initial_mean_variance * np.eye(d)[:, :, None], (d, d, n * C)).reshape(dd, -1)
        self._spare = np.empty_like(self._state)
        # scratch by columns j of [S; m - y] (d rows of d + 1, factored in place by
        # cholesky_columns: S -> L, m - y -> -z = -L⁻¹(y - m)), then diag L (d rows)
        self._scratch = np.empty((d * (d + 1) + d, n * C))
        self._K = self._scratch[:d * (d + 1)].reshape(d, d + 1, n * C)
        self._S4 = _view(self._K[:, :d], (d, d, n, C))
        self._S_diag = self._scratch[0:d * (d + 1):d + 2]                 # S[j, j]
        self._negz = self._K[:, d]
        self._diagL = self._scratch[d * (d + 1):]
        self._half_d_log2pi = 0.5 * d * LOG_2PI

    def columns(self, particles: np.ndarray, components: np.ndarray) -> np.ndarray:
        """Column index of each (particle, component)."""
        return particles * self.C + components

    def _P_entries(self):
        d, n, C = self.d, self.n, self.C
        return _view(self._state[d:], (d, d, n, C))

    def log_likelihood(self, y: np.ndarray, noise_state, spread=None,
                       components: int | None = None) -> np.ndarray:
        """As EigenRegions.log_likelihood; every component is computed."""
        if y.ndim != 1 or spread is not None:
            raise ValueError('the full-covariance regions take no common mode (common_mode.py)')
        d, n, C = self.d, self.n, self.C
        negz = self._negz
        if self.reverting:                          # S = a² P + R + c I, m⁻ = a m + (1 - a) μ
            dyn = self.dynamics
            np.multiply(self._P_entries(), dyn.a * dyn.a, out=self._S4)
            self._S4 += self.noise.entries(noise_state)
            np.add(self._S_diag, self._c_cols, out=self._S_diag)
            negz3 = _view(negz, (d, n, C))
            np.multiply(_view(self._state[:d], (d, n, C)), dyn.a, out=negz3)
            negz3 += dyn.target.T[:, None, :]
            negz -= y[:, None]
        else:
            np.add(self._P_entries(), self.noise.entries(noise_state), out=self._S4)   # S = P + R
            if self.q > 0:
                np.add(self._S_diag, self.q, out=self._S_diag)                      # + q I
            np.subtract(self._state[:d], y[:, None], out=negz)                     # m - y
        log_det = cholesky_columns(self._K, self._diagL)
        square = negz * negz
        maha = square[0] if d == 1 else np.add(square[0], square[1])
        for j in range(2, d):
            np.add(maha, square[j], out=maha)
        log_lik = maha + log_det
        log_lik *= -0.5
        log_lik -= self._half_d_log2pi
        return log_lik.reshape(self.n, self.C).T                          # (C, N) view

    def propose(self, source: np.ndarray, particles: np.ndarray, components: np.ndarray, y,
                noise_state):
        d = self.d
        m = self._state[:d].take(source, axis=1)
        P = self._state[d:].take(source, axis=1)
        if self.reverting:
            a = self.dynamics.a.take(components)
            m *= a
            m += self.dynamics.target.T[:, components]
            P *= a * a
            P[::d + 1] += self.dynamics.c.take(components)
        elif self.q > 0:
            P[::d + 1] += self.q                                              # predicted P
        m_new, P_new, changes = self.noise.update(noise_state, particles, components, m,
                                                  P.reshape(d, d, -1), y)
        P_new = P_new.reshape(d * d, -1)
        if not (np.isfinite(m_new).all() and np.isfinite(P_new).all()):
            raise FloatingPointError('the VB update gave non-finite values')
        return (m_new, P_new), changes

    def commit(self, ancestors, target: np.ndarray, proposal) -> None:
        d, n, C = self.d, self.n, self.C
        if ancestors is not None:
            np.take(self._state.reshape(-1, n, C), ancestors, axis=1,
                    out=self._spare.reshape(-1, n, C))
            self._state, self._spare = self._spare, self._state
        if self.reverting:
            dyn = self.dynamics
            m3 = _view(self._state[:d], (d, n, C))
            m3 *= dyn.a
            m3 += dyn.target.T[:, None, :]
            P3 = _view(self._state[d:], (d * d, n, C))
            P3 *= dyn.a * dyn.a
            diag = self._state[d::d + 1]
            diag += self._c_cols
        elif self.q > 0:
            diag = self._state[d::d + 1]
            np.add(diag, self.q, out=diag)
        (m, P), _ = proposal
        self._state[:d, target] = m
        self._state[d:, target] = P

    def reset(self, columns: np.ndarray, variance: float) -> None:
        """The initial mean and P = variance I in ``columns`` (a freed born-type slot,
        births.py)."""
        self._state[:self.d, columns] = self._initial_means[:, columns % self.C]
        self._state[self.d:, columns] = (variance * np.eye(self.d)).reshape(-1, 1)

    def singular(self, columns: np.ndarray) -> np.ndarray:
        """Whether the filter of each of ``columns`` has a non-finite mean or covariance or a
        diagonal entry that is not positive."""
        d = self.d
        state = self._state.take(columns, axis=1)
        return ~(np.isfinite(state).all(axis=0) & (state[d::d + 1] > 0).all(axis=0))

    def weighted_means(self, weights: np.ndarray) -> np.ndarray:
        d, n, C = self.d, self.n, self.C
        return (_view(self._state[:d], (d, n, C)).transpose(0, 2, 1) @ weights).T

    @property
    def m(self) -> np.ndarray:
        d, n, C = self.d, self.n, self.C
        return _view(self._state[:d], (d, n, C)).transpose(1, 2, 0)

    @property
    def P(self) -> np.ndarray:
        return self._P_entries().transpose(2, 3, 0, 1)


class ScaledEigenRegions(EigenRegions):
    """R_ic = s_i R_c, a fixed trained R_c times a scale per particle (``fixed+scale``,
    sensor_scale.py): R_c's eigenvectors are s_i R_c's, so P stays diagonal in R_c's eigenbasis
    as with a fixed R (:class:`EigenRegions`), S = p + q + s_i r. The update (the scale's VB
    iterations) is the noise model's, in the same basis (``ScaledNoise.update_eigen``)."""

    blocks = 5          # and r of every column (rows 3d..4d, before s), for the update's take

    def __init__(self, model, noise, n: int, dynamics: Dynamics | None = None):
        super().__init__(model, noise.shape.R, n, dynamics)   # R_c's eigenbasis, eigenvalues _r
        self.noise = noise
        d, C = self.d, self.C
        for buffer in self._buffers:
            _view(buffer[3 * d:4 * d], (d * C, n))[...] = self._r
        self._r_columns = _view(self._buffers[0][3 * d:4 * d], (d * C, n))   # never written
        self._scaled_r = np.empty((d, C * n))
        self._scaled_cuts = {}

    def _scaled_cut(self, K: int):
        """(r (d, K, N), s_i r (d, K*N) and (d, K, N)) of the first K components, views made
        once per K."""
        cut = self._scaled_cuts.get(K)
        if cut is None:
            d, C, n = self.d, self.C, self.n
            cut = self._scaled_cuts[K] = (_view(self._r_columns, (d, C, n))[:, :K],
                                          self._scaled_r[:, :K * n],
                                          _view(self._scaled_r, (d, C, n))[:, :K])
        return cut

    def log_likelihood(self, y: np.ndarray, noise_state, spread=None,
                       components: int | None = None) -> np.ndarray:
        if not self.noise.learn_scale:                     # s = 1: the fixed R's numbers
            return super().log_likelihood(y, noise_state, spread, components)
        C = self.C
        K = self._extent(components)
        r, scaled_r, scaled_r3 = self._scaled_cut(K)
        np.multiply(r, self.noise.scale(noise_state), out=scaled_r3)                # s_i r
        current, work = self._rows
        p, s = work.cut(K)[:2]
        if self.reverting:                    # s = (a² p + s_i r) + c, p⁻ = a² p + c
            np.multiply(current.p, self._a2_full, out=work.p)
            np.add(p, scaled_r, out=s)
            s += self._constant_cut(K)[1]
            work.p += self._c_full
        else:
            np.add(current.cut(K)[0], scaled_r, out=s)
            if self.q > 0:
                np.add(s, self._q, out=s)
        self._predict_rest()
        self._add_spread(spread)
        # the rest as a fixed R, with S = p⁻ + s_i r in the scratch
        return self._log_likelihood_from_scratch(y, K, components)

    def propose(self, source: np.ndarray, particles: np.ndarray, components: np.ndarray, y,
                noise_state):
        if not self.noise.learn_scale:                     # s = 1: the fixed R's update
            return super().propose(source, particles, components, y, noise_state)
        d = self.d
        block = self._buffers[1][:4 * d].take(source, axis=1)        # m⁻, p⁻, ỹ - m⁻, r
        m, p, residual, r = block[:d], block[d:2 * d], block[2 * d:3 * d], block[3 * d:]
        _, _, changes = self.noise.update_eigen(noise_state, particles, m, p, r, residual)
        return block[:2 * d], changes


def make_regions(model, noise, n: int, dynamics: Dynamics | None = None):
    """The representation for ``noise``: eigenbasis for a fixed R or a fixed R times a scale
    per particle, full otherwise."""
    if getattr(noise, 'fixed_covariance', False):
        return EigenRegions(model, noise.R, n, dynamics)
    if getattr(noise, 'fixed_shape', False):
        return ScaledEigenRegions(model, noise, n, dynamics)
    return FullRegions(model, noise, n, dynamics)
