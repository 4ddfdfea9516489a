"""Sparse assembly as data: element matrices and springs become COO entries (row, column, value), the
pieces are joined in order, and one CSR or CSC matrix is built from them; duplicate entries add up.
Units are the caller's (stiffness N/m, N and N m/rad; mass kg; damping N s/m).
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True, eq=False)
class Coo:
    """Entries A[rows[i], cols[i]] += values[i] of a sparse matrix."""

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)

    @classmethod
    def join(cls, parts: Iterable[Coo]) -> Coo:
        """The entries of every part, in order."""
        parts = list(parts)
        if not parts:
            return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
        return cls(np.concatenate([p.rows for p in parts]), np.concatenate([p.cols for p in parts]),
                   np.concatenate([p.values for p in parts]))

    def lower(self) -> Coo:
        """The entries on and below the diagonal (rows >= cols)."""
        keep = self.rows >= self.cols
        return Coo(self.rows[keep], self.cols[keep], self.values[keep])

    def mirrored(self) -> Coo:
        """A lower triangle completed to its symmetric matrix: the entries, then the transposes of the
        off-diagonal ones."""
        off = self.rows != self.cols
        return Coo(np.concatenate([self.rows, self.cols[off]]), np.concatenate([self.cols, self.rows[off]]),
                   np.concatenate([self.values, self.values[off]]))

    def shifted(self, offset: int) -> Coo:
        """The same entries with rows and columns moved by offset (a block further down the diagonal)."""
        return Coo(self.rows + offset, self.cols + offset, self.values)

    def scaled(self, factors) -> Coo:
        """The same entries with values multiplied by factors (scalar or one per entry)."""
        return Coo(self.rows, self.cols, self.values * factors)

    def csr(self, n: int) -> sp.csr_matrix:
        """The n x n matrix (CSR)."""
        return sp.csr_matrix((self.values, (self.rows, self.cols)), shape=(n, n))

    def csc(self, n: int) -> sp.csc_matrix:
        """The n x n matrix (CSC)."""
        return sp.csc_matrix((self.values, (self.rows, self.cols)), shape=(n, n))


def element_entries(dofs: np.ndarray, mats: np.ndarray) -> Coo:
    """Entries of element matrices mats (n, k, k) on their global DOFs dofs (n, k), element by element and
    row-major within an element."""
    dofs = np.asarray(dofs, np.int64)
    k = dofs.shape[1]
    return Coo(np.repeat(dofs, k, axis=1).ravel(), np.tile(dofs, (1, k)).ravel(),
               np.asarray(mats, float).reshape(len(dofs), -1).ravel())


def nonzero_element_entries(dofs: np.ndarray, mats: np.ndarray) -> Coo:
    """The entries of `element_entries(dofs, mats)` without the exact zeros of mats, in the same order.
    Assembled, they give the same matrix (a zero adds nothing to a sum); they only make less data to join
    and convert: a 3-D beam's 12 x 12 global matrix is at least half exact zeros (its in-plane and vertical
    DOFs do not couple), about 70 % on a beam along a global axis."""
    dofs = np.asarray(dofs, np.int64)
    n, k = dofs.shape
    flat = np.asarray(mats, float).reshape(n, k * k)
    element, position = np.nonzero(flat)  # row-major, so element by element and row-major within one
    row, col = np.divmod(position, k)
    return Coo(dofs[element, row], dofs[element, col], flat[element, position])


def beam_element_dofs(node_w_dofs: np.ndarray) -> np.ndarray:
    """(n - 1, 4) element DOFs (w1, t1, w2, t2) of a beam whose nodes have the w-DOFs node_w_dofs (the
    rotation is the next DOF)."""
    d = np.asarray(node_w_dofs, np.int64)
    return np.stack([d[:-1], d[:-1] + 1, d[1:], d[1:] + 1], axis=1)


def spring_entries(a, b, k) -> Coo:
    """Entries of springs k between DOFs a and b (arrays or scalars); where b < 0 the spring ties a to the
    fixed frame (one diagonal entry). Grounded springs first, then (a, a), (b, b), (a, b), (b, a)."""
    a, b, k = (np.atleast_1d(np.asarray(z)) for z in (a, b, k))
    a, b = a.astype(np.int64), b.astype(np.int64)
    k = np.broadcast_to(k, a.shape).astype(float)
    g = b < 0
    t = ~g
    return Coo(np.concatenate([a[g], a[t], b[t], a[t], b[t]]), np.concatenate([a[g], a[t], b[t], b[t], a[t]]),
               np.concatenate([k[g], k[t], k[t], -k[t], -k[t]]))
