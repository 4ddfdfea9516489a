"""Static condensation of sleeper chains onto the rails: the one kernel behind the static evaluator
(padopt.fe.reduced) and the dynamics' solvers (padopt.dynamics.integrator).

A symmetric matrix [[A_rr, A_rs], [A_sr, A_ss]] whose chain part A_ss is block diagonal (chain k: DOFs
starts[k]..starts[k+1], no coupling between chains) and whose couplings A[dof[c], n_r + row[c]] = value[c]
are sorted by chain (ptr[k]..ptr[k+1]: chain k's) is reduced to the rail band
    S = A_rr + D - A_rs A_ss^-1 A_sr,
with D an optional diagonal (rail_diag per coupling, on its rail DOF) for couplings whose rail-side
diagonal is not in A_rr yet. The columns X_c = A_kk^-1 A_kr e_c are kept for the recovery of the chains
(u_s = y - X u_r) and for gradients. Bands as in padopt.fe.banded; units are the matrix's.

`condense_onto_rows` is the variant for couplings that are not springs to one rail DOF each (the distributed
rail seats of padopt.fe.seats): there the chain's seat rows are themselves DOFs of the rail band, the chain's
other DOFs are eliminated, and S_k = (A_kk^-1 [rows, rows])^-1 lands on the rows' band DOFs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from padopt.fe.banded import band_solve, ldl_banded


class SingularChain(ValueError):
    """A chain block is not positive definite (`chain`: its index, `dof`: the failing chain DOF)."""

    def __init__(self, chain: int, dof: int):
        super().__init__(f"sleeper chain {chain} is not positive definite at chain DOF {dof}")
        self.chain = chain
        self.dof = dof


@dataclass(frozen=True, eq=False)
class Condensation:
    """chain_factor: LDL^T factor of A_ss (band); rail: the condensed rail band S (not factored);
    X[c, :x_len[c]]: the column X_c over its chain's DOFs x_start[c]..x_start[c] + x_len[c]."""

    chain_factor: np.ndarray
    rail: np.ndarray
    X: np.ndarray
    x_start: np.ndarray
    x_len: np.ndarray


def condense(chain_band: np.ndarray, starts: np.ndarray, ptr: np.ndarray, row: np.ndarray, dof: np.ndarray,
             value: np.ndarray, rail_band: np.ndarray, rail_diag: np.ndarray | None = None) -> Condensation:
    """Factor the chains and condense them onto the rail. chain_band (n_s, p_s + 1) is factored in place
    and rail_band (n_r, p_r + 1) receives S in place; its half-width must cover every pair of coupled rail
    DOFs of one chain. Raises SingularChain."""
    X, x_start, x_len = _factor_chains(chain_band, starts, len(row))
    diag = np.zeros(len(row)) if rail_diag is None else rail_diag
    _condense_chains(chain_band, starts, ptr, row, dof, value, diag, rail_band, X, x_start, x_len)
    return Condensation(chain_band, rail_band, X, x_start, x_len)


def _factor_chains(chain_band: np.ndarray, starts: np.ndarray, n_rows: int):
    """Factor the chains' band in place (LDL^T) and allocate the condensation's X buffers; SingularChain names
    the chain of a zero pivot."""
    info = ldl_banded(chain_band)
    if info < 0:
        j = -1 - info
        raise SingularChain(int(np.searchsorted(starts, j, side="right") - 1), j)
    width = int(np.diff(starts).max(initial=1))
    return np.zeros((n_rows, width)), np.zeros(n_rows, np.int64), np.zeros(n_rows, np.int64)


def condense_onto_rows(chain_band: np.ndarray, starts: np.ndarray, ptr: np.ndarray, row: np.ndarray,
                       dof: np.ndarray, rail_band: np.ndarray) -> Condensation:
    """Factor the chains and condense each onto its rows row[ptr[k]:ptr[k+1]] (distinct chain DOFs), which are
    the rail-band DOFs dof[...]: rail_band[db, da - db] += S_k[a, b] for da >= db, S_k the Schur complement of
    chain k on its rows (the inverse of its rows' flexibility). X_c is the chain's displacement for a unit
    displacement of row c with the chain's other rows held. Raises SingularChain."""
    X, x_start, x_len = _factor_chains(chain_band, starts, len(row))
    _condense_rows(chain_band, starts, ptr, row, dof, rail_band, X, x_start, x_len)
    return Condensation(chain_band, rail_band, X, x_start, x_len)


@njit(cache=True, nogil=True)
def _spd_inverse(G, m):
    """Inverse of the SPD m x m matrix G[:m, :m] in place (Gauss-Jordan; the pivots of an SPD matrix are
    positive, so no pivoting)."""
    for j in range(m):
        d = 1.0 / G[j, j]
        G[j, j] = 1.0
        for c in range(m):
            G[j, c] *= d
        for i in range(m):
            if i != j:
                f = G[i, j]
                if f != 0.0:
                    G[i, j] = 0.0
                    for c in range(m):
                        G[i, c] -= f * G[j, c]


@njit(cache=True, nogil=True)
def _condense_rows(chain_factor, starts, ptr, row, dof, rail, X, x_start, x_len):
    """Per chain k: Y_a = A_kk^-1 e_row(a), G[a, b] = Y_b[row(a)], S = G^-1, X_a = sum_b S[b, a] Y_b, and
    S added to the rail band at the rows' DOFs."""
    nk = starts.shape[0] - 1
    m_max = 1
    for k in range(nk):
        m_max = max(m_max, ptr[k + 1] - ptr[k])
    Y = np.zeros((m_max, X.shape[1]))
    S = np.zeros((m_max, m_max))
    for k in range(nk):
        lo, hi = starts[k], starts[k + 1]
        n = hi - lo
        c0, c1 = ptr[k], ptr[k + 1]
        m = c1 - c0
        if m == 0:
            continue
        block = chain_factor[lo:hi]
        for a in range(m):
            y = Y[a, :n]
            y[:] = 0.0
            r = row[c0 + a] - lo
            y[r] = 1.0
            band_solve(block, y, r)
        for a in range(m):
            for b in range(m):
                S[a, b] = 0.5 * (Y[b, row[c0 + a] - lo] + Y[a, row[c0 + b] - lo])
        _spd_inverse(S, m)
        for a in range(m):
            x = X[c0 + a, :n]
            for b in range(m):
                s = S[b, a]
                for i in range(n):
                    x[i] += s * Y[b, i]
            x_start[c0 + a] = lo
            x_len[c0 + a] = n
            da = dof[c0 + a]
            for b in range(m):
                db = dof[c0 + b]
                if da >= db:
                    rail[db, da - db] += 0.5 * (S[a, b] + S[b, a])


@njit(cache=True, nogil=True)
def _condense_chains(chain_factor, starts, ptr, row, dof, value, rail_diag, rail, X, x_start, x_len):
    """Per chain k: X_c = A_kk^-1 e_row(c) value(c) for its couplings c, and
    rail[db, da - db] += rail_diag(a) [a = b] - value(a) X_b[row(a)] for coupled rail DOFs da >= db."""
    nk = starts.shape[0] - 1
    for k in range(nk):
        lo, hi = starts[k], starts[k + 1]
        n = hi - lo
        c0, c1 = ptr[k], ptr[k + 1]
        block = chain_factor[lo:hi]
        for c in range(c0, c1):
            x = X[c, :n]
            r = row[c] - lo
            x[r] = value[c]
            band_solve(block, x, r)
            x_start[c] = lo
            x_len[c] = n
        for a in range(c0, c1):
            da = dof[a]
            ra = row[a] - lo
            for b in range(c0, c1):
                db = dof[b]
                if da >= db:
                    s = -value[a] * X[b, ra]
                    if a == b:
                        s += rail_diag[a]
                    rail[db, da - db] += s
