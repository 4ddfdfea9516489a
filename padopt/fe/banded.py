"""Banded symmetric kernels (numba): LDL^T factorisation, the solve, and selected inversion (Takahashi) of
the band of the inverse. One storage for every band in padopt, row-major along the offset:
f[i, d] = A[i + d, i], d = 0..p, shape (n, p + 1), so that each DOF's column below the diagonal is
contiguous. A factor in place holds f[i, 0] = D_i and f[i, d] = L[i + d, i].

Track models are quasi one-dimensional, so numbering the DOFs along the track keeps the band narrow and
these loops cost O(n p^2); the selected inversion gives the whole diagonal of K^-1 (the compliance at
every DOF) without n solves (Takahashi, Fagan & Chen 1973; Erisman & Tinney 1975). A block-diagonal band
(chains that do not couple) factors block by block with no fill between blocks, so a slice f[lo:hi] of
its factor is the factor of block lo..hi-1.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def ldl_banded(f):
    """In-place banded LDL^T of f (n, p + 1). Returns -1 - j if pivot j is not positive (the matrix is not
    positive definite there), else the number of rows."""
    return _ldl_rows(f, 0, f, False)  # keep False: the third argument is not touched (no allocation per call)


@njit(cache=True, nogil=True)
def ldl_banded_kept(f, undivided):
    """ldl_banded of f, bit for bit, that also keeps each column's entries as they were before their division
    by the pivot in `undivided` (n, p + 1): what ldl_banded_resume needs of an earlier factor."""
    return _ldl_rows(f, 0, undivided, True)


@njit(cache=True, nogil=True)
def ldl_banded_resume(f, undivided, start):
    """ldl_banded_kept of a matrix A (n, p + 1), in place and bit for bit, from an earlier factor of a matrix
    whose columns 0..start-1 equal A's (every entry in a row or column below `start` the same): f holds
    that factor in its rows below `start` and A from `start` on, `undivided` the factor's columns before
    their division (ldl_banded_kept) below `start`. Those columns of the factor are A's as well; their
    updates of the rows from `start` on are applied in the order the whole factorisation applies them, and
    the factorisation goes on from row `start`. A change of the matrix in its last rows costs only those
    rows."""
    n, w = f.shape
    p = w - 1
    for c in range(max(0, start - p), start):
        d = f[c, 0]
        m = min(p, n - 1 - c)
        for i in range(start - c, m + 1):
            lci = undivided[c, i] / d
            if lci != 0.0:
                for k in range(i, m + 1):
                    f[c + i, k - i] -= lci * undivided[c, k]
    return _ldl_rows(f, start, undivided, True)


@njit(cache=True, nogil=True)
def _ldl_rows(f, start, undivided, keep):
    """The factorisation's columns from `start` on, the earlier ones done and their updates applied (with
    keep: each column's entries also copied to `undivided` before their division by the pivot; without it
    `undivided` is neither read nor written)."""
    n, w = f.shape
    p = w - 1
    for j in range(start, n):
        d = f[j, 0]
        if not d > 0.0:
            return -1 - j
        m = min(p, n - 1 - j)
        if keep:
            for i in range(w):
                undivided[j, i] = f[j, i]
        for i in range(1, m + 1):
            lij = f[j, i] / d
            if lij != 0.0:
                for k in range(i, m + 1):
                    # A[j+k, j+i] -= L[j+i, j] * A[j+k, j]
                    f[j + i, k - i] -= lij * f[j, k]
        for i in range(1, m + 1):
            f[j, i] /= d
    return n


@njit(cache=True, nogil=True)
def band_solve(f, x, start):
    """Solve (L D L^T) x = b in place for one vector b (n,) and a factor f from ldl_banded; b is zero
    before index `start` (skipped)."""
    n, w = f.shape
    p = w - 1
    for j in range(start, n):
        xj = x[j]
        if xj != 0.0:
            lim = min(p, n - 1 - j)
            for i in range(1, lim + 1):
                x[j + i] -= f[j, i] * xj
    for j in range(start, n):
        x[j] /= f[j, 0]
    for j in range(n - 1, -1, -1):
        lim = min(p, n - 1 - j)
        s = x[j]
        for i in range(1, lim + 1):
            s -= f[j, i] * x[j + i]
        x[j] = s


@njit(cache=True, nogil=True)
def selected_inverse(f, width):
    """Band of Z = A^-1 of half-width max(width, p) from the LDL^T factor f, in the same storage:
    zt[i, d] = Z[i + d, i].

    Z[j, i] = -sum_k L[i+k, i] Z[j, i+k] (j > i) and Z[i, i] = 1/D_i - sum_k L[i+k, i] Z[i+k, i]; every
    entry inside the band needs only entries inside it, so the band is exact. For each (i, k) the update
    over the offsets d >= k is one contiguous axpy."""
    n, pw = f.shape
    p = pw - 1
    w = max(width, p)
    zt = np.zeros((n, w + 1))
    col = np.zeros(w + 1)
    for i in range(n - 1, -1, -1):
        kmax = min(p, n - 1 - i)
        dmax = min(w, n - 1 - i)
        for d in range(dmax + 1):
            col[d] = 0.0
        for k in range(1, kmax + 1):
            l = f[i, k]
            if l == 0.0:
                continue
            q = i + k
            # offsets d >= k: Z[i+d, q] = zt[q, d-k]
            row = zt[q]
            top = min(dmax, w + k)
            for d in range(k, top + 1):
                col[d] -= l * row[d - k]
            # offsets 1 <= d < k: Z[i+d, q] = Z[q, i+d] = zt[i+d, k-d]
            for d in range(1, min(k, dmax + 1)):
                col[d] -= l * zt[i + d, k - d]
        s = 0.0
        for k in range(1, kmax + 1):
            s += f[i, k] * col[k]
        zt[i, 0] = 1.0 / f[i, 0] - s
        for d in range(1, dmax + 1):
            zt[i, d] = col[d]
    return zt
