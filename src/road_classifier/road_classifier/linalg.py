"""Small dense linear algebra over many d x d matrices at once.

LAPACK's batched calls cost tens of microseconds of set-up for a few hundred 3 x 3 matrices;
writing the Cholesky factorisation out over the d x d entries (a loop over the dimension,
never over particles or components) makes each entry one array operation across the whole
batch. Matrices are entry-major, (d, d, ...), so that each entry is one contiguous batch.
Equal to numpy.linalg to rounding.
"""
from __future__ import annotations

import math

import numpy as np

LOG_2PI = math.log(2.0 * math.pi)


def cholesky_entries(S: np.ndarray):
    """Lower Cholesky factor of S, given entry-major (d, d, ...) so that each S[i, j] is one
    contiguous batch, as a nested list L[i][j] (i >= j) of (...) arrays, and log det S.
    Raises LinAlgError unless every S is positive definite."""
    d = S.shape[0]
    L = [[None] * d for _ in range(d)]
    log_det = 0.0
    det_chunk = None
    for j in range(d):
        pivot = S[j, j]
        for k in range(j):
            pivot = pivot - L[j][k] * L[j][k]
        L[j][j] = np.sqrt(pivot)
        # one log per 8 pivots: fewer array operations, no underflow of the product
        det_chunk = pivot if j % 8 == 0 else det_chunk * pivot
        if j % 8 == 7 or j == d - 1:
            log_det = log_det + np.log(det_chunk)
        for i in range(j + 1, d):
            acc = S[i, j]
            for k in range(j):
                acc = acc - L[i][k] * L[j][k]
            L[i][j] = acc / L[j][j]
    # a pivot <= 0 (or NaN) anywhere makes every later pivot NaN, the last one included
    if not (L[d - 1][d - 1] > 0).all():
        raise np.linalg.LinAlgError('covariance not positive definite')
    return L, log_det


def cholesky_columns(K: np.ndarray, diag: np.ndarray):
    """In-place Cholesky factorisation with forward substitution of extra rows, right-looking,
    over M matrices at once, stored by columns.

    K is (d, d + e, M), K[j, i] = A[i, j] for the (d + e) x d matrix A = [S; B]: the M
    symmetric d x d matrices S over e extra rows B (right-hand sides bᵀ). Afterwards
    K[j, i] = L[i, j] (i > j), K[j, d + r] = (L⁻¹ b_r)_j, K[j, j] the pivots and
    diag[j] = L[j, j] (diag (d, M)). Column j is four array operations over all its rows (each
    a contiguous block), and every entry receives exactly the operations of
    :func:`cholesky_entries` and :func:`lower_solve`, in the same order: equal bit for bit.
    Returns log det S (M,); raises LinAlgError unless every S is positive definite."""
    d = K.shape[0]
    log_det = chunk = None
    for j in range(d):
        pivot = K[j, j]
        root = np.sqrt(pivot, out=diag[j])
        col = K[j, j + 1:]                                      # L[i, j], i > j, and the b rows
        np.divide(col, root, out=col)
        if j + 1 < d:                                           # A[i, l] -= L[i, j] L[l, j]
            rest = K[j + 1:, j + 1:]
            np.subtract(rest, col[None, :] * col[:d - j - 1, None], out=rest)
        chunk = pivot if j % 8 == 0 else chunk * pivot      # as cholesky_entries
        if j % 8 == 7 or j == d - 1:
            chunk = np.log(chunk)
            log_det = chunk if log_det is None else log_det + chunk
    if not diag[d - 1].min() > 0:                 # NaN or a pivot <= 0 (see cholesky_entries)
        raise np.linalg.LinAlgError('covariance not positive definite')
    return log_det


def factored_kalman_update(m, P, L, z):
    """Kalman update (H = I) of n rows, entry-major: m (d, n), P (d, d, n), given the Cholesky
    entries L of S = P + R and z = L⁻¹ (y - m): with W = L⁻¹ P, m + Wᵀ z and P - Wᵀ W (no
    second factorisation). Returns (m, P) in the same layout, P symmetrised."""
    d = m.shape[0]
    W = [None] * d
    for j in range(d):
        acc = P[j]                                                  # row j, (d, n)
        for k in range(j):
            acc = acc - L[j][k] * W[k]
        W[j] = acc / L[j][j]
    W = np.stack(W)                                                 # (d, d, n)
    m_new = m + (np.stack(z)[:, None, :] * W).sum(axis=0)
    P_new = P - (W[:, :, None, :] * W[:, None, :, :]).sum(axis=0)
    return m_new, 0.5 * (P_new + P_new.transpose(1, 0, 2))


def lower_solve(L, b: np.ndarray) -> list:
    """Entries of L⁻¹ b for b entry-major (d, ...), by forward substitution."""
    d = b.shape[0]
    z = [None] * d
    for j in range(d):
        acc = b[j]
        for k in range(j):
            acc = acc - L[j][k] * z[k]
        z[j] = acc / L[j][j]
    return z


def logsumexp(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """log(sum(exp(x))) along ``axis``, stable; every row needs one finite entry (the callers'
    rows always have one: a Gaussian log-likelihood or a normalised log-weight)."""
    top = x.max(axis=axis, keepdims=True)
    return np.log(np.exp(x - top).sum(axis=axis)) + top.squeeze(axis=axis)
