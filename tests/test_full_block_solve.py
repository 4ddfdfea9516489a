"""Tests of the full model's fast compliance path (padopt.fe.full): zero entries dropped from the beam
matrices, the factor of only the block coupled to the loads, the diagonal of the inverse by sparse forward
sweeps.

References and tolerances:
- compliance: a direct `scipy.sparse.linalg.splu` of the whole stiffness (partial pivoting, its own column
  order) and dense solves of the unit loads, 1e-10 relative (both are LU round-off, ~1e-12 apart on cn18);
- assembly: the same model assembled from the complete element matrices, zeros included; the same
  nonzero pattern and values to 1e-14 relative (only the order of summation differs, ~1e-15 measured);
- diagonal of the inverse of small matrices: numpy's dense inverse, 1e-12 relative.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from padopt.fe import full
from padopt.fe.assembly import element_entries, nonzero_element_entries
from padopt.fe.full import FullModel, W, coupled_dofs, inverse_diagonal


def rail_points(layout, fractions=(0.2, 0.5, 0.8)):
    """(rail name, x m) at the given fractions of every rail's extent."""
    return [(r.name, r.x_start + f * (r.x_end - r.x_start)) for r in layout.rails for f in fractions]


def pad_design(layout, seed=0):
    """Random pad moduli (N/m per m), one per plate, within 20-200 MN/m per m."""
    return np.random.default_rng(seed).uniform(20e6, 200e6, len(layout.plates))


@pytest.fixture(scope="module")
def cn18_model(cn18):
    points = rail_points(cn18)
    return FullModel(cn18, points), points


def test_nonzero_element_entries_are_the_element_entries_without_their_zeros():
    rng = np.random.default_rng(1)
    mats = rng.normal(size=(5, 4, 4)) * (rng.random((5, 4, 4)) < 0.5)
    dofs = rng.permutation(40)[:20].reshape(5, 4)
    every, kept = element_entries(dofs, mats), nonzero_element_entries(dofs, mats)
    nonzero = every.values != 0
    assert 0 < nonzero.sum() < len(every)
    assert np.array_equal(kept.rows, every.rows[nonzero])
    assert np.array_equal(kept.cols, every.cols[nonzero])
    assert np.array_equal(kept.values, every.values[nonzero])


def test_dropping_zero_entries_leaves_the_cn18_stiffness_unchanged(cn18, cn18_model):
    model, points = cn18_model
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(full, "nonzero_element_entries", element_entries)  # complete 12 x 12 matrices
        dense = FullModel(cn18, points)
    assert model.k_fixed.nnz < dense.k_fixed.nnz  # the zeros were there to drop
    k = pad_design(cn18)
    a, b = model.stiffness(k), dense.stiffness(k)
    a.sort_indices()
    b.sort_indices()
    assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
    assert np.abs(a.data / b.data - 1).max() < 1e-14


def test_loaded_block_holds_the_loads_and_is_decoupled_from_the_rest(cn18, cn18_model):
    model, points = cn18_model
    K = model.stiffness(pad_design(cn18))
    dofs = np.array([6 * model.node_of(n, x) + W for n, x in points])
    block = coupled_dofs(K, dofs)
    rest = np.setdiff1d(np.arange(model.n_dof), block)
    assert np.isin(dofs, block).all()
    assert 0 < len(block) < model.n_dof / 2  # in-plane DOFs and the members' torsion left out
    assert K[block][:, rest].nnz == 0


def test_block_compliance_matches_a_whole_matrix_solve_on_every_rail(cn18, cn18_model):
    model, points = cn18_model
    assert {n for n, _ in points} == {r.name for r in cn18.rails}
    k = pad_design(cn18)
    fast = model.compliance(k, points)
    lu = spla.splu(model.stiffness(k))  # the whole matrix, SuperLU's defaults
    dofs = np.array([6 * model.node_of(n, x) + W for n, x in points])
    whole = np.concatenate([full.superlu_inverse_diagonal(lu, d) for d in np.array_split(dofs, 3)])
    assert np.abs(fast / whole - 1).max() < 1e-10


def _spd_matrix(n=120, seed=2):
    """A sparse symmetric positive definite matrix: a random graph Laplacian plus a positive diagonal."""
    rng = np.random.default_rng(seed)
    a = sp.random(n, n, density=0.05, random_state=rng)
    a = a + a.T
    return (sp.diags(np.asarray(abs(a).sum(axis=1)).ravel() + rng.uniform(0.1, 1.0, n)) - a).tocsc()


def test_inverse_diagonal_of_a_symmetric_factor_matches_the_dense_inverse():
    A = _spd_matrix()
    lu = spla.splu(A, permc_spec="COLAMD", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    assert np.array_equal(lu.perm_r, lu.perm_c)  # the sparse-sweep branch
    dofs = np.array([0, 7, 50, 119, 7])
    seen = []
    got = inverse_diagonal(lu, dofs, True, 2, lambda done, total: seen.append(done))
    assert seen == [2, 4, 5]
    assert np.abs(got / np.diag(np.linalg.inv(A.toarray()))[dofs] - 1).max() < 1e-12


def test_inverse_diagonal_without_symmetric_pivots_uses_the_solves():
    # a zero diagonal entry forces an off-diagonal pivot, so U is not D L^T
    A = sp.csc_matrix(np.array([[0.0, 2.0, 0.0], [2.0, 1.0, 1.0], [0.0, 1.0, 3.0]]))
    lu = spla.splu(A, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    assert not np.array_equal(lu.perm_r, lu.perm_c)
    dofs = np.arange(3)
    got = inverse_diagonal(lu, dofs, True, 256)
    assert np.allclose(got, np.diag(np.linalg.inv(A.toarray())), rtol=1e-12, atol=0)
