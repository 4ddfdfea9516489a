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

from padopt.fe.banded import band_solve, ldl_banded, ldl_banded_kept, ldl_banded_resume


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
def _chain_rows_schur(block, row, c0, m, lo, Y, S):
    """One chain (its factor `block`, rows row[c0:c0 + m]): Y_a = A_kk^-1 e_row(a) into Y[:m], and the
    Schur complement on its rows S[:m, :m] = G^-1, G[a, b] = Y_b[row(a)] (symmetrised)."""
    n = block.shape[0]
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


@njit(cache=True, nogil=True)
def _add_schur(S, m, dof, c0, rail, start=0):
    """rail[db, da - db] += (S[a, b] + S[b, a]) / 2 for the rows' band DOFs da >= db >= start."""
    for a in range(m):
        da = dof[c0 + a]
        for b in range(m):
            db = dof[c0 + b]
            if da >= db >= start:
                rail[db, da - db] += 0.5 * (S[a, b] + S[b, a])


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
        _chain_rows_schur(chain_factor[lo:hi], row, c0, m, lo, Y, S)
        for a in range(m):
            x = X[c0 + a, :n]
            for b in range(m):
                s = S[b, a]
                for i in range(n):
                    x[i] += s * Y[b, i]
            x_start[c0 + a] = lo
            x_len[c0 + a] = n
        _add_schur(S, m, dof, c0, rail)


@njit(cache=True, nogil=True)
def _update_rows_schur(chains, starts, ptr, row, which, schur, schur_ptr, width):
    """The chains `which` (their rows of the unfactored band `chains`, copied) factored and their Schur
    complements written to schur[schur_ptr[k]:] (m_k x m_k, row-major); returns -1 - j for a zero pivot at
    chain DOF j, else 0."""
    m_max = 1
    for k in range(starts.shape[0] - 1):
        m_max = max(m_max, ptr[k + 1] - ptr[k])
    Y = np.zeros((m_max, width))
    S = np.zeros((m_max, m_max))
    for k in which:
        lo, hi = starts[k], starts[k + 1]
        c0 = ptr[k]
        m = ptr[k + 1] - c0
        block = chains[lo:hi].copy()
        info = ldl_banded(block)
        if info < 0:
            return -1 - (lo + (-1 - info))
        if m == 0:
            continue
        _chain_rows_schur(block, row, c0, m, lo, Y, S)
        s0 = schur_ptr[k]
        for a in range(m):
            for b in range(m):
                schur[s0 + a * m + b] = S[a, b]
    return 0


@njit(cache=True, nogil=True)
def _add_all_schur(schur, schur_ptr, ptr, dof, rail, start):
    """Every chain's Schur complement added to the rail band's columns from `start` on, chain by chain (the
    order of _condense_rows)."""
    m_max = 1
    for k in range(ptr.shape[0] - 1):
        m_max = max(m_max, ptr[k + 1] - ptr[k])
    S = np.zeros((m_max, m_max))
    for k in range(ptr.shape[0] - 1):
        c0 = ptr[k]
        m = ptr[k + 1] - c0
        s0 = schur_ptr[k]
        for a in range(m):
            for b in range(m):
                S[a, b] = schur[s0 + a * m + b]
        _add_schur(S, m, dof, c0, rail, start)


@njit(cache=True, nogil=True)
def _chain_rows_matvec(indptr, indices, data, k, base, starts, width, which, out):
    """out[r] = base[r] + sum_e data[e] k[indices[e]] over the flat band entries r of the chains `which`
    (rows starts[c] * width .. starts[c + 1] * width of a CSR matrix), in CSR order (scipy's products)."""
    for c in which:
        for r in range(starts[c] * width, starts[c + 1] * width):
            s = 0.0
            for e in range(indptr[r], indptr[r + 1]):
                s += data[e] * k[indices[e]]
            out[r] = s + base[r]


class RowCondensation:
    """The condensed rail band of `condense_onto_rows`, factored, for the compliance only, remembering the
    last call: its pad moduli, chain band, each chain's Schur complement and the factor. A call rebuilds and
    refactors only the chains whose pads changed (a local search changes a few plates at a time); the rail
    band's columns before the first rail DOF those chains touch are the last factor's, so the band is
    rebuilt (every chain's complement added in chain order) and factored from that column on, in the last
    factor's memory (ldl_banded_resume): the factor of condense_onto_rows's rail band bit for bit. One
    instance per thread. pad_map: the CSR map from the plates' moduli to the flat chain band (N/m per m to
    the band's units), chain_base its fixed part."""

    def __init__(self, starts: np.ndarray, ptr: np.ndarray, row: np.ndarray, dof: np.ndarray, width: int,
                 pad_map, chain_base: np.ndarray):
        self.starts, self.ptr, self.row, self.dof, self.width = starts, ptr, row, dof, width
        self.pad_map, self.chain_base = pad_map, chain_base
        m = np.diff(ptr)
        self.schur_ptr = np.concatenate([[0], np.cumsum(m * m)]).astype(np.int64)
        self.schur = np.zeros(int(self.schur_ptr[-1]))
        self.longest_chain = int(np.diff(starts).max(initial=1))
        entry_chain = np.searchsorted(starts, np.arange(pad_map.shape[0]) // width, side="right") - 1
        by_plate = pad_map.tocsc()
        self.plate_chain_ptr = by_plate.indptr
        self.plate_chain = entry_chain[by_plate.indices]  # the chain of each of a plate's band entries
        self.k_before: np.ndarray | None = None
        self.band: np.ndarray | None = None  # the flat chain band (unfactored) of k_before
        # the lowest rail DOF of each chain's rows (a chain without rows touches none)
        rows_of = m > 0
        self.chain_first_dof = np.full(len(m), np.iinfo(np.int64).max, dtype=np.int64)
        if rows_of.any():
            self.chain_first_dof[rows_of] = np.minimum.reduceat(np.asarray(dof, np.int64), ptr[:-1][rows_of])
        # the factor of k_before's rail band on the rail base `factored_on` (None: none), its columns before
        # their division by the pivots, and the first column the last call factored (0: all of them)
        self.factor: np.ndarray | None = None
        self.undivided: np.ndarray | None = None
        self.factored_on: np.ndarray | None = None
        self.first_changed = 0

    def _changed_chains(self, k: np.ndarray) -> np.ndarray:
        plates = np.flatnonzero(k != self.k_before)
        if not len(plates):
            return np.zeros(0, np.int64)
        p = self.plate_chain_ptr
        return np.unique(np.concatenate([self.plate_chain[p[j]:p[j + 1]] for j in plates])).astype(np.int64)

    def factored_rail(self, k: np.ndarray, rail_base: np.ndarray) -> tuple[np.ndarray, int]:
        """The condensed rail band for pad moduli k (checked by the caller) and ldl_banded's result on it:
        (the factor, the number of rows), or (-, -1 - j) for a pivot j that is not positive. The factor
        stays this object's until the next call. Raises SingularChain."""
        if self.k_before is None:  # the first call builds every chain's rows
            band, which = np.empty(self.pad_map.shape[0]), np.arange(len(self.starts) - 1, dtype=np.int64)
        else:
            band, which = self.band, self._changed_chains(k)
        # the factor resumes where the band first differs from the factored one (a factor exists only after a
        # call that succeeded, on the same rail base)
        resume = self.factor is not None and self.factored_on is rail_base
        start = int(self.chain_first_dof[which].min(initial=rail_base.shape[0])) if resume else 0
        previous = (self.factor, self.undivided)
        _chain_rows_matvec(self.pad_map.indptr, self.pad_map.indices, self.pad_map.data, k, self.chain_base,
                           self.starts, self.width, which, band)
        self.k_before, self.factor, self.factored_on = None, None, None  # until this call succeeds
        info = _update_rows_schur(band.reshape(-1, self.width), self.starts, self.ptr, self.row, which, self.schur,
                                  self.schur_ptr, self.longest_chain)
        if info < 0:
            j = -1 - info
            raise SingularChain(int(np.searchsorted(self.starts, j, side="right") - 1), j)
        self.k_before, self.band = np.array(k, float), band
        if start > 0:  # the columns below `start` hold the last factor: the rest rebuilt and factored on
            rail, undivided = previous
            rail[start:] = rail_base[start:]
            _add_all_schur(self.schur, self.schur_ptr, self.ptr, self.dof, rail, start)
            info = ldl_banded_resume(rail, undivided, start)
        else:
            rail, undivided = rail_base.copy(), np.empty_like(rail_base)
            _add_all_schur(self.schur, self.schur_ptr, self.ptr, self.dof, rail, 0)
            info = ldl_banded_kept(rail, undivided)
        self.first_changed = start
        if info >= 0:  # (a factor that failed is not resumed from: the next call factors the whole band)
            self.factor, self.undivided, self.factored_on = rail, undivided, rail_base
        return rail, info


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
