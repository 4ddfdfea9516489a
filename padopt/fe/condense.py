"""Static condensation of sleeper chains onto the rails: the one kernel behind the static evaluator
(padopt.fe.reduced) and the dynamics' solvers (padopt.dynamics.integrator).

A symmetric matrix [[A_rr, A_rs], [A_sr, A_ss]] whose chain part A_ss is block diagonal (chain k: DOFs
starts[k]..starts[k+1], no coupling between chains) and whose couplings A[dof[c], n_r + row[c]] = value[c]
are sorted by chain (ptr[k]..ptr[k+1]: chain k's) is reduced to the rail band
    S = A_rr + D - A_rs A_ss^-1 A_sr,
with D an optional diagonal (rail_diag per coupling, on its rail DOF) for couplings whose rail-side
diagonal is not in A_rr yet. The columns X_c = A_kk^-1 A_kr e_c are kept for the recovery of the chains
(u_s = y - X u_r) and for gradients. Bands as in padopt.fe.banded; units are the matrix's.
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
    info = ldl_banded(chain_band)
    if info < 0:
        j = -1 - info
        raise SingularChain(int(np.searchsorted(starts, j, side="right") - 1), j)
    width = int(np.diff(starts).max(initial=1))
    X = np.zeros((len(row), width))
    x_start = np.zeros(len(row), np.int64)
    x_len = np.zeros(len(row), np.int64)
    diag = np.zeros(len(row)) if rail_diag is None else rail_diag
    _condense_chains(chain_band, starts, ptr, row, dof, value, diag, rail_band, X, x_start, x_len)
    return Condensation(chain_band, rail_band, X, x_start, x_len)


@njit(cache=True)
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
