"""Batched linear solves with a cheap upper bound of the condition number, for the servo
loop vectorised over runs (``replicate.batch``).

The loop stops a run whose cond(Lhat) exceeds a bound (``servo.servo``); the 2-norm
condition number needs an SVD per matrix, several times the cost of a whole control
step. An upper bound computed with the solve settles almost every run; only runs whose
bound exceeds the threshold need the exact value.
"""

from __future__ import annotations

import numpy as np

from replicate.geometry import Array, entries, stack


def solve_with_cond_bound(L: Array, e: Array) -> tuple[Array, Array]:
    """x = L^-1 e for matrices L (..., n, n) and vectors e (..., n), and an upper bound of
    the 2-norm condition number of each L.

    Where every L is lower block-triangular with 3x3 blocks, L = [[A, 0], [C, D]] (L_ssp,
    eq. 18), the blocks are inverted in closed form (``block_solve``); otherwise by Gaussian
    elimination (``gauss_solve``). Singular matrices give non-finite x and an infinite bound.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if L.shape[-2:] == (6, 6) and not L[..., :3, 3:].any():
            return block_solve(L, e)
        return gauss_solve(L, e)


def _inverse3(m: list[Array]) -> tuple[list[Array], Array]:
    """adj(M) and det M of 3x3 matrices given by their row-major entries: M^-1 = adj M / det M."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    adj = [
        m11 * m22 - m12 * m21, m02 * m21 - m01 * m22, m01 * m12 - m02 * m11,
        m12 * m20 - m10 * m22, m00 * m22 - m02 * m20, m02 * m10 - m00 * m12,
        m10 * m21 - m11 * m20, m01 * m20 - m00 * m21, m00 * m11 - m01 * m10,
    ]  # fmt: skip
    return adj, m00 * adj[0] + m01 * adj[3] + m02 * adj[6]


def _times3(m: list[Array], b: list[Array]) -> list[Array]:
    """M b for a 3x3 matrix given by its row-major entries and b by its components."""
    return [m[3 * i] * b[0] + m[3 * i + 1] * b[1] + m[3 * i + 2] * b[2] for i in range(3)]


def _sum2(values: list[Array]) -> Array:
    return sum(v * v for v in values)


def cond3_bound(M: Array) -> Array:
    """An upper bound of the condition numbers of 3x3 matrices (..., 3, 3):
    cond(M) <= |M|_F |M^-1|_F = |M|_F |adj M|_F / |det M|."""
    m = entries(M)
    adj, det = _inverse3(m)
    return np.sqrt(_sum2(m) * _sum2(adj)) / np.abs(det)


def block_solve(L: Array, e: Array) -> tuple[Array, Array]:
    """x = L^-1 e for L = [[A, 0], [C, D]] (..., 6, 6), 3x3 blocks: x_t = A^-1 e_t and
    x_r = D^-1 (e_r - C x_t), with A^-1 = adj A / det A; and the bound

        cond(L) <= |L|_F (a + d + d |C|_F a),  a = |A|_F^2 / (2 |det A|) >= |A^-1|_2

    (d likewise for D), from L^-1 = [[A^-1, 0], [-D^-1 C A^-1, D^-1]], the triangle
    inequality over the blocks and 1/sigma_3 = sigma_1 sigma_2 / |det| <= |A|_F^2 / 2|det|.
    """
    A, C, D = L[..., :3, :3], L[..., 3:, :3], L[..., 3:, 3:]
    adj_A, det_A = _inverse3(entries(A))
    adj_D, det_D = _inverse3(entries(D))
    x_t = [xi / det_A for xi in _times3(adj_A, [e[..., 0], e[..., 1], e[..., 2]])]
    r = [e[..., 3 + i] - Cx for i, Cx in enumerate(_times3(entries(C), x_t))]
    x_r = [xi / det_D for xi in _times3(adj_D, r)]
    A2, C2, D2 = (np.einsum("...ij,...ij->...", M, M) for M in (A, C, D))
    a, d = A2 / (2 * np.abs(det_A)), D2 / (2 * np.abs(det_D))
    return stack([*x_t, *x_r]), np.sqrt(A2 + C2 + D2) * (a + d + d * np.sqrt(C2) * a)


def gauss_solve(L: Array, e: Array) -> tuple[Array, Array]:
    """x = L^-1 e by Gaussian elimination with partial pivoting (the first largest |pivot|,
    as LAPACK's dgesv), vectorised over the matrices, and the bound
    cond(L) <= |L|_F^n / |det L| (sigma_min >= |det L| / sigma_max^(n-1), sigma_max <= |L|_F),
    det L = +-prod(pivots).
    """
    n, batch = L.shape[-1], L.shape[:-2]
    runs = int(np.prod(batch))
    M = np.empty((n, n + 1, runs))  # the augmented matrices [L e], entry-major
    M[:, :n] = L.reshape(runs, n, n).transpose(1, 2, 0)
    M[:, n] = e.reshape(runs, n).T
    frob2 = (M[:, :n] ** 2).sum(axis=(0, 1))
    det = np.ones(runs)
    flat, row_size = M.reshape(-1), (n + 1) * runs
    entry = np.arange(row_size).reshape(n + 1, runs)  # offset of entry j of run r in a row
    for k in range(n):
        size = np.abs(M[k:, k])
        first = size == size.max(axis=0)  # the first largest: the largest weight n - k - 1 - i
        p = n - 1 - (first * np.arange(n - k - 1, -1, -1)[:, None]).max(axis=0)
        det = np.where(p == k, det, -det)
        rows_p = p * row_size + entry[k:]  # swap rows k and p of every run
        row_p = flat[rows_p]
        flat[rows_p] = M[k, k:]
        M[k, k:] = row_p
        det *= M[k, k]
        M[k + 1 :, k:] -= (M[k + 1 :, k] / M[k, k])[:, None] * M[k, None, k:]
    x = M[:, n]
    for k in reversed(range(n)):  # back substitution, column by column
        x[k] /= M[k, k]
        x[:k] -= M[:k, k] * x[k]
    return x.T.reshape(*batch, n), (np.sqrt(frob2) ** n / np.abs(det)).reshape(batch)


def cond_exceeds(L: Array, bound: Array, threshold: float, rows: np.ndarray) -> np.ndarray:
    """Whether cond_2(L) > threshold for the matrices ``rows`` (a mask) of L (runs, n, n),
    given upper bounds of their condition numbers: the SVD runs only where the bound is
    above the threshold. A matrix with a non-finite entry counts as above it (its condition
    number is infinite or undefined)."""
    above = np.zeros(len(L), dtype=bool)
    check = (rows & ~(bound <= threshold)).nonzero()[0]
    if len(check):
        M = L[check]
        finite = np.isfinite(M).all(axis=(-2, -1))
        exceeds = np.ones(len(check), dtype=bool)
        exceeds[finite] = np.linalg.cond(M[finite]) > threshold
        above[check] = exceeds
    return above
