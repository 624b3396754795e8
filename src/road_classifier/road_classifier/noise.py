"""Measurement-noise models of the road regions, R_j in y ~ N(m_j, R_j) (paper eq. 10, sec. 2.2.3).

- ``FixedNoise``: R_j from training, the same in every particle.
- ``DiagonalVBNoise``: Särkkä & Nummenmaa (2009) variational-Bayes adaptive Kalman filter,
  R = diag(σ²), each σ_i² inverse-gamma IG(α_i, β_i).
- ``FullVBNoise``: the full-covariance extension (paper ref. [17]), R inverse-Wishart IW(ν, V).

``covariance(state)`` gives R per component, (C, d, d) or (N, C, d, d); ``entries(state)``
the same entry-major, broadcastable to (d, d, N, C); ``update`` works on the entry-major means
(d, n) and predicted covariances (d, d, n) of the n (particle ``rows``, component ``comps``)
pairs associated, reads the state and returns (m, P, changes) without writing it: ``changes``
maps each state key to the n new values, which the filter writes when it commits the step (a
failure leaves the state as it was). A model with ``fixed_covariance`` (fixed R) has no
``update``: its regions are filtered in the eigenbasis of R (regions.EigenRegions).
The VB forgetting (α ← ρα, β ← ρβ; ν ← ρν, V ← ρV) is applied to a component when it is
updated, so a road type not seen for a long time keeps its learnt region shape; the
fixed-point iterations then alternate the Kalman update with the noise update. The point
estimate used in the Kalman step is E[R⁻¹]⁻¹: diag(β/α), resp. V/ν.
"""
from __future__ import annotations

import numpy as np

from .linalg import cholesky_entries, factored_kalman_update, lower_solve


def symmetrise(matrices: np.ndarray) -> np.ndarray:
    return 0.5 * (matrices + np.swapaxes(matrices, -1, -2))


def kalman_update(m: np.ndarray, P: np.ndarray, R: np.ndarray, y: np.ndarray):
    """Kalman update, H = I, entry-major: m (d, n), P and R (d, d, n), y (d,)."""
    L, _ = cholesky_entries(P + R)
    return factored_kalman_update(m, P, L, lower_solve(L, y[:, None] - m))


class FixedNoise:
    name = 'fixed'
    fixed_covariance = True      # the regions are filtered in R's eigenbasis (regions.py)

    def __init__(self, R: np.ndarray, **_):
        self.R = symmetrise(np.asarray(R, dtype=float))   # (C, d, d)
        self.R_entries = np.ascontiguousarray(self.R.transpose(1, 2, 0)[:, :, None])

    def initial_state(self, n: int) -> dict:
        return {}

    def covariance(self, state: dict, components: int | None = None) -> np.ndarray:
        """R of the first ``components`` components (None: all)."""
        return self.R[:components]

    def entries(self, state: dict) -> np.ndarray:
        return self.R_entries                           # (d, d, 1, C)


class DiagonalVBNoise:
    name = 'vb-diag'

    def __init__(self, R: np.ndarray, forgetting: float = 0.999, iterations: int = 3,
                 prior_strength: float = 10.0):
        self.R0 = np.asarray(R, dtype=float)
        self.rho = float(forgetting)
        self.iterations = int(iterations)
        self.alpha0 = float(prior_strength)

    def initial_state(self, n: int) -> dict:
        variances = np.diagonal(self.R0, axis1=-2, axis2=-1)            # (C, d)
        alpha = np.full((n,) + variances.shape, self.alpha0)
        return {'alpha': alpha, 'beta': alpha * variances}

    def covariance(self, state: dict, components: int | None = None) -> np.ndarray:
        variances = state['beta'][:, :components] / state['alpha'][:, :components]
        return variances[..., :, None] * np.eye(variances.shape[-1])

    def entries(self, state: dict) -> np.ndarray:
        variances = (state['beta'] / state['alpha']).transpose(2, 0, 1)          # (d, N, C)
        return np.eye(len(variances))[:, :, None, None] * variances[:, None]

    def update(self, state, rows, comps, m, P, y):
        alpha = self.rho * state['alpha'][rows, comps] + 0.5
        beta_pred = self.rho * state['beta'][rows, comps]
        beta = beta_pred
        eye = np.eye(m.shape[0])[:, :, None]
        for _ in range(self.iterations):
            m_new, P_new = kalman_update(m, P, eye * (beta / alpha).T[:, None, :], y)
            beta = beta_pred + 0.5 * (np.square(y[:, None] - m_new).T
                                      + np.diagonal(P_new, axis1=0, axis2=1))
        return m_new, P_new, {'alpha': alpha, 'beta': beta}


class FullVBNoise:
    name = 'vb-full'

    def __init__(self, R: np.ndarray, forgetting: float = 0.999, iterations: int = 3,
                 prior_strength: float = 10.0):
        self.R0 = symmetrise(np.asarray(R, dtype=float))
        self.rho = float(forgetting)
        self.iterations = int(iterations)
        self.nu0 = float(prior_strength)

    def initial_state(self, n: int) -> dict:
        nu = np.full((n, self.R0.shape[0]), self.nu0)
        return {'nu': nu, 'V': nu[..., None, None] * self.R0}

    def covariance(self, state: dict, components: int | None = None) -> np.ndarray:
        return state['V'][:, :components] / state['nu'][:, :components, None, None]

    def entries(self, state: dict) -> np.ndarray:
        return state['V'].transpose(2, 3, 0, 1) / state['nu']

    def update(self, state, rows, comps, m, P, y):
        nu = self.rho * state['nu'][rows, comps] + 1.0
        V_pred = self.rho * state['V'][rows, comps].transpose(1, 2, 0)           # (d, d, n)
        V = V_pred
        for _ in range(self.iterations):
            m_new, P_new = kalman_update(m, P, V / nu, y)
            residual = y[:, None] - m_new
            V = V_pred + residual[:, None] * residual[None, :] + P_new
            V = 0.5 * (V + V.transpose(1, 0, 2))
        return m_new, P_new, {'nu': nu, 'V': V.transpose(2, 0, 1)}


NOISE_MODELS = {'fixed': FixedNoise, 'vb-diag': DiagonalVBNoise, 'vb-full': FullVBNoise}
