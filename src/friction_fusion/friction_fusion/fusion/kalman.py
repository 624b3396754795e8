"""Scalar Kalman filters of every road type's friction potential, one per particle, as arrays.

State: means ``m`` and variances ``P``, both shaped (N particles, T road types).
"""
from __future__ import annotations

import numpy as np


def predict(P: np.ndarray, process_noise: np.ndarray | float, dt: float) -> None:
    """Random-walk prediction over ``dt`` seconds, in place (eq. 15).

    mu_j(k) = mu_j(k-1) + q_j, q_j ~ N(0, Q_j dt): the means stay, every variance grows by Q_j dt.
    """
    if dt > 0.0:
        P += np.asarray(process_noise) * dt


def update(m: np.ndarray, P: np.ndarray, columns: np.ndarray, y: float, r: float,
           gate: float = 0.0, updated_columns: np.ndarray | None = None) -> tuple[int, int]:
    """Kalman update of one mu measurement ``y`` with variance ``r``, in place (eq. 16).

    Particle i updates only its own road type ``columns[i]`` (0-based; -1 = this particle has no
    road type for the measurement and skips it). ``gate`` > 0 is an innovation gate: a particle
    whose innovation exceeds ``gate`` standard deviations, |y - m| > gate sqrt(P + r), skips the
    measurement too; ``updated_columns`` (an (N,) array, e.g. ``columns`` itself) gets -1 for
    each gated particle, so that it names the cells updated. Returns (particles updated,
    particles gated).
    """
    rows = np.flatnonzero(columns >= 0)
    if rows.size == 0:
        return 0, 0
    cols = columns[rows]
    prior_m = m[rows, cols]
    prior_P = P[rows, cols]
    innovation_variance = prior_P + r
    innovation = y - prior_m
    gated = 0
    if gate > 0.0:
        inside = innovation * innovation <= gate * gate * innovation_variance
        gated = int(rows.size - np.count_nonzero(inside))
        if gated:
            if updated_columns is not None:
                updated_columns[rows[~inside]] = -1
            rows, cols = rows[inside], cols[inside]
            prior_m, prior_P = prior_m[inside], prior_P[inside]
            innovation_variance, innovation = innovation_variance[inside], innovation[inside]
    gain = prior_P / innovation_variance
    m[rows, cols] = prior_m + gain * innovation
    # P r / (P + r) instead of (1 - K) P: positive by construction.
    P[rows, cols] = prior_P * r / innovation_variance
    return int(rows.size), gated



def update_mixed_span(m: np.ndarray, P: np.ndarray, shares: np.ndarray, y: float, r: float,
                      gate: float = 0.0) -> tuple:
    """Update of one mu ``y`` (variance ``r``) whose excitation span each particle spent partly on
    different road types, in place; ``shares`` (N, T): particle i's share of the span on each type
    (rows summing to 1; a row of zeros skips the particle).

    Measurement model: a fit over data from several surfaces reads, to first order, their
    share-weighted mu, E[y] = sum_j s_j m_j; how far from it depends on where in the span its
    identifying samples lay, which is not known. Taking the surface under them as type j with
    probability s_j (y = mu_J + v, J ~ s, v ~ N(0, r)) gives the variance, which also covers the
    plain linear mix (whose variance r + sum_j s_j^2 P_j is smaller). Particle i updates the type
    c with the largest share by the linear minimum-variance update with these moments:

        E[y] = sum_j s_j m_j,  Var[y] = r + sum_j s_j (P_j + (m_j - E[y])^2),  Cov[mu_c, y] = s_c P_c,
        K = s_c P_c / Var[y],  m_c += K (y - E[y]),  P_c = P_c (Var[y] - s_c^2 P_c) / Var[y].

    With one type (s_c = 1) this is :func:`update` exactly; the more of the span lies on other
    types, and the further their mu from type c's, the less y moves mu_c. The other types are
    left alone (updating them too would need the cross-covariance the update creates; leaving
    them is the conservative side). The largest share is the first on a tie. ``gate`` as in
    :func:`update`, on y - E[y] against sqrt(Var[y]).
    Returns (columns (N,) updated, -1 where skipped or gated; particles gated; E[y] and Var[y]
    of the rows updated, in row order).
    """
    columns = np.where(shares.max(axis=1) > 0.0, np.argmax(shares, axis=1), -1)
    rows = np.flatnonzero(columns >= 0)
    if rows.size == 0:
        return columns, 0, np.zeros(0), np.zeros(0)
    cols = columns[rows]
    s = shares[rows]
    mean = np.einsum('ij,ij->i', s, m[rows])
    share = s[np.arange(rows.size), cols]
    prior_P = P[rows, cols]
    # Var[y] = r + s_c P_c + (the other types' P) + (the spread of the means); one type: r + P_c
    others = np.einsum('ij,ij->i', s, P[rows]) - share * prior_P
    spread = np.einsum('ij,ij->i', s, (m[rows] - mean[:, None]) ** 2)
    rest = others + spread
    variance = share * prior_P + r + rest
    innovation = y - mean
    gated = 0
    if gate > 0.0:
        inside = innovation * innovation <= gate * gate * variance
        gated = int(rows.size - np.count_nonzero(inside))
        columns[rows[~inside]] = -1
        rows, cols, share, prior_P = rows[inside], cols[inside], share[inside], prior_P[inside]
        variance, innovation, rest = variance[inside], innovation[inside], rest[inside]
    gain = share * prior_P / variance
    m[rows, cols] += gain * innovation
    # Var[y] - s_c^2 P_c = r + s_c (1 - s_c) P_c + rest: positive by construction, r for one type
    P[rows, cols] = prior_P * (r + share * (1.0 - share) * prior_P + rest) / variance
    return columns, gated, y - innovation, variance
