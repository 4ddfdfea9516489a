"""The numerical kernels under the FE models, against dense linear algebra (numpy) as the independent
computation: banded LDL^T, solve and selected inversion (padopt.fe.banded), chain condensation
(padopt.fe.condense), COO assembly (padopt.fe.assembly) and 1-D meshing (padopt.fe.mesh).

Symbols: A symmetric positive definite matrix, f[i, d] = A[i + d, i] its band (half-width p), Z = A^-1;
S = A_rr - A_rs A_ss^-1 A_sr the Schur complement onto the rail DOFs r of chains s. Tolerances: 1e-12
relative (round-off of well-conditioned systems of a few dozen unknowns)."""
import numpy as np
import pytest

from padopt.fe.assembly import Coo, element_entries, spring_entries
from padopt.fe.banded import band_solve, ldl_banded, ldl_banded_kept, ldl_banded_resume, selected_inverse
from padopt.fe.condense import SingularChain, condense
from padopt.fe.mesh import merge, subdivide


def random_band_spd(n: int, p: int, seed: int = 0) -> np.ndarray:
    """A dense SPD matrix with half-bandwidth p (diagonally dominant)."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, n))
    for d in range(1, p + 1):
        v = rng.uniform(-1, 1, n - d)
        a += np.diag(v, -d) + np.diag(v, d)
    return a + np.diag(2 * p + 1 + rng.uniform(0, 1, n))


def band_of(a: np.ndarray, p: int) -> np.ndarray:
    """f[i, d] = a[i + d, i], shape (n, p + 1)."""
    n = len(a)
    f = np.zeros((n, p + 1))
    for d in range(p + 1):
        f[: n - d, d] = np.diagonal(a, -d)
    return f


def test_ldl_and_band_solve_give_the_dense_solution():
    a = random_band_spd(40, 5)
    f = band_of(a, 5)
    assert ldl_banded(f) == 40
    b = np.random.default_rng(1).standard_normal(40)
    x = b.copy()
    band_solve(f, x, 0)
    assert np.abs(x - np.linalg.solve(a, b)).max() < 1e-12 * np.abs(x).max()


def test_band_solve_skips_the_leading_zeros_of_the_right_hand_side_exactly():
    a = random_band_spd(30, 4)
    f = band_of(a, 4)
    ldl_banded(f)
    b = np.zeros(30)
    b[12:] = np.random.default_rng(2).standard_normal(18)
    x_all, x_skip = b.copy(), b.copy()
    band_solve(f, x_all, 0)
    band_solve(f, x_skip, 12)
    assert np.array_equal(x_all, x_skip)


def test_ldl_reports_the_first_pivot_that_is_not_positive():
    a = random_band_spd(10, 2)
    a[6, 6] = -1.0
    assert ldl_banded(band_of(a, 2)) == -1 - 6


def test_ldl_kept_is_ldl_bit_for_bit_and_keeps_l_times_d():
    a = random_band_spd(40, 5, seed=4)
    f, kept = band_of(a, 5), band_of(a, 5)
    undivided = np.empty_like(kept)
    assert ldl_banded(f) == ldl_banded_kept(kept, undivided) == 40
    assert np.array_equal(f, kept)
    # the entries before their division by the pivot: L[j + i, j] D_j (up to the division's round-off)
    assert np.allclose(undivided[:, 0], f[:, 0], rtol=0, atol=0)
    assert np.abs(undivided[:, 1:] - f[:, 1:] * f[:, :1]).max() <= 1e-15 * np.abs(undivided).max()


@pytest.mark.parametrize("start", [0, 1, 4, 5, 17, 39, 40])
def test_ldl_resumed_after_the_unchanged_columns_is_the_whole_factor_bit_for_bit(start):
    # a matrix changed only in its rows and columns from `start` on: the factor resumed from the old
    # factor's first columns is the factor of the changed matrix, exactly
    p = 5
    a = random_band_spd(40, p, seed=5)
    old, old_undivided = band_of(a, p), np.empty((40, p + 1))
    ldl_banded_kept(old, old_undivided)
    b = a.copy()
    rng = np.random.default_rng(6)
    for i in range(start, 40):
        b[i, i] += rng.uniform(0, 2)
        for j in range(max(start, i - p), i):
            b[i, j] = b[j, i] = b[i, j] + rng.uniform(-0.3, 0.3)
    whole, resumed = band_of(b, p), band_of(b, p)
    ldl_banded(whole)
    resumed[:start] = old[:start]  # the old factor below `start`, the changed matrix from there on
    undivided = old_undivided.copy()
    assert ldl_banded_resume(resumed, undivided, start) == 40
    assert np.array_equal(resumed, whole)
    kept = np.empty_like(undivided)
    ldl_banded_kept(band_of(b, p), kept)
    assert np.array_equal(undivided, kept)  # ready for the next resume
    if start < 40:  # the changed matrix's own factor differs from the old one
        assert not np.array_equal(whole, old)


@pytest.mark.parametrize("width", [3, 7])
def test_selected_inversion_gives_the_band_of_the_dense_inverse(width):
    a = random_band_spd(35, 3)
    f = band_of(a, 3)
    ldl_banded(f)
    zt = selected_inverse(f, width)
    assert zt.shape == (35, width + 1)
    assert np.abs(zt - band_of(np.linalg.inv(a), width)).max() < 1e-12 * np.abs(zt).max()


def two_chains_on_a_rail():
    """A dense SPD matrix of 6 rail DOFs and two chains (DOFs 6-13 and 14-18) that couple to rail DOFs
    {1, 3} and {2, 4, 5} only, partitioned as condense takes it."""
    n_r, starts = 6, np.array([0, 8, 13])
    a = random_band_spd(n_r + 13, 2, seed=3)
    a[:n_r, n_r:] = a[n_r:, :n_r] = 0.0
    a[n_r + 8:, n_r:n_r + 8] = a[n_r:n_r + 8, n_r + 8:] = 0.0  # chains do not couple
    pairs = [(1, 0, -0.7), (3, 5, -0.4), (2, 8, -0.6), (4, 10, -0.3), (5, 12, -0.5)]  # rail dof, chain row
    for d, r, v in pairs:
        a[d, n_r + r] = a[n_r + r, d] = v
    ptr = np.array([0, 2, 5])
    dof = np.array([d for d, _, _ in pairs])
    row = np.array([r for _, r, _ in pairs])
    value = np.array([v for _, _, v in pairs])
    return a, n_r, starts, ptr, row, dof, value


def test_condensation_gives_the_dense_schur_complement_and_the_chain_columns():
    a, n_r, starts, ptr, row, dof, value = two_chains_on_a_rail()
    a_ss = a[n_r:, n_r:]
    cond = condense(band_of(a_ss, 7), starts, ptr, row, dof, value, band_of(a[:n_r, :n_r], 4))
    schur = a[:n_r, :n_r] - a[:n_r, n_r:] @ np.linalg.solve(a_ss, a[n_r:, :n_r])
    assert np.abs(cond.rail - band_of(schur, 4)).max() < 1e-12 * np.abs(schur).max()
    columns = np.linalg.solve(a_ss, a[n_r:, dof])  # A_ss^-1 A_sr e_c
    for c in range(len(dof)):
        lo, m = cond.x_start[c], cond.x_len[c]
        assert np.abs(cond.X[c, :m] - columns[lo:lo + m, c]).max() < 1e-12
        assert np.abs(np.delete(columns[:, c], np.arange(lo, lo + m))).max() == 0.0


def test_a_rail_diagonal_is_added_with_the_schur_term_of_its_coupling():
    a, n_r, starts, ptr, row, dof, value = two_chains_on_a_rail()
    rail_diag = np.linspace(1.0, 2.0, len(dof))
    plain = condense(band_of(a[n_r:, n_r:], 7), starts, ptr, row, dof, value, band_of(a[:n_r, :n_r], 4))
    with_diag = condense(band_of(a[n_r:, n_r:], 7), starts, ptr, row, dof, value, band_of(a[:n_r, :n_r], 4),
                         rail_diag)
    expected = plain.rail.copy()
    np.add.at(expected[:, 0], dof, rail_diag)
    assert np.abs(with_diag.rail - expected).max() < 1e-14 * np.abs(expected).max()


def test_a_singular_chain_is_named():
    a, n_r, starts, ptr, row, dof, value = two_chains_on_a_rail()
    chains = band_of(a[n_r:, n_r:], 7)
    chains[10, 0] = 0.0  # chain 1 (DOFs 8-12)
    with pytest.raises(SingularChain) as err:
        condense(chains, starts, ptr, row, dof, value, band_of(a[:n_r, :n_r], 4))
    assert err.value.chain == 1


def test_springs_and_elements_assemble_to_their_matrices():
    # a spring k = 3 between DOFs 0 and 2, one of 5 from DOF 1 to the fixed frame, and a 2x2 element on
    # DOFs (1, 2): duplicates add up
    K = Coo.join([spring_entries([0, 1], [2, -1], [3.0, 5.0]),
                  element_entries(np.array([[1, 2]]), np.array([[[1.0, 2.0], [2.0, 4.0]]]))]).csr(3).toarray()
    assert np.array_equal(K, [[3.0, 0.0, -3.0], [0.0, 6.0, 2.0], [-3.0, 2.0, 7.0]])


def test_a_lower_triangle_mirrored_is_the_symmetric_matrix():
    a = random_band_spd(6, 2)
    full = element_entries(np.arange(6)[None, :], a[None])
    assert np.array_equal(full.lower().mirrored().csr(6).toarray(), a)


def test_subdivided_stations_keep_every_key_and_no_element_is_longer_than_asked():
    key = merge([0.0, 1.0, 0.3, 1.0 + 1e-8, 2.05])
    assert np.array_equal(key, [0.0, 0.3, 1.0, 2.05])
    s = subdivide(key, np.array([0.1, 0.25, 0.5]))
    for k in key:
        assert np.min(np.abs(s - k)) < 1e-12
    steps = np.diff(s)
    assert np.all(steps > 0)
    limit = np.array([0.1, 0.25, 0.5])[np.searchsorted(key, s[1:] - 1e-9) - 1]
    assert np.all(steps <= limit + 1e-12)
    assert len(s) == 1 + 3 + 3 + 3  # ceil(0.3/0.1), ceil(0.7/0.25), ceil(1.05/0.5)


# ---- the incremental condensation of the compliance (RowCondensation) -----------------------------------
def _compliance_by_full_condensation(model, k):
    from padopt.fe.banded import selected_inverse
    return selected_inverse(model.factor(k).rail, model.rail_p)[model.out_band, 0]


def test_the_compliance_after_changing_a_few_pads_is_the_full_condensation_bit_for_bit(cn18_evaluator):
    """A local search changes a few plates at a time; only their chains are condensed again, and the
    rail band is summed in the same order, so the compliance is the full condensation's exactly."""
    model = cn18_evaluator.model
    assert model.distributed
    rng = np.random.default_rng(7)
    k = cn18_evaluator.k0.copy()
    for step in range(12):
        changed = rng.choice(len(k), size=int(rng.integers(1, 6)), replace=False)
        k = k.copy()
        k[changed] *= rng.uniform(0.5, 1.6, len(changed))
        assert np.array_equal(model.compliance(k), _compliance_by_full_condensation(model, k))
    assert np.array_equal(model.compliance(cn18_evaluator.k0), _compliance_by_full_condensation(model, cn18_evaluator.k0))


def test_a_change_near_the_end_of_the_track_refactors_only_the_rail_band_from_its_first_dof(cn18_evaluator):
    # the plates of the last sleeper's chain: the rail band's columns before that chain's first DOF are the
    # last factor's, so the factor resumes there; the compliance is the full condensation's bit for bit
    model = cn18_evaluator.model
    k = cn18_evaluator.k0.copy()
    model.compliance(k)
    rows = model._row_condensation()
    chains_of = [rows.plate_chain[rows.plate_chain_ptr[j]:rows.plate_chain_ptr[j + 1]] for j in range(len(k))]
    first_dof = [rows.chain_first_dof[chains].min() for chains in chains_of]
    plate = int(np.argmax(first_dof))
    k = k.copy()
    k[plate] *= 1.3
    c = model.compliance(k)
    n = model.rail_base.shape[0]
    assert rows.first_changed == first_dof[plate] > 0.9 * n
    assert np.array_equal(c, _compliance_by_full_condensation(model, k))


def test_a_new_rail_base_factors_the_whole_rail_band(cn18_evaluator):
    # a model on another support (padopt.fe.support) shares the chains but not the rail base: no resume
    model = cn18_evaluator.model
    k = cn18_evaluator.k0.copy()
    model.compliance(k)
    rows = model._row_condensation()
    k = k.copy()
    k[-1] *= 1.2
    rows.factored_rail(model._design(k), model.rail_base.copy())
    assert rows.first_changed == 0
    model.compliance(k)  # back on the model's own rail base: the whole band again, then resumes
    assert rows.first_changed == 0


def test_each_thread_remembers_its_own_last_pads(cn18_evaluator):
    from concurrent.futures import ThreadPoolExecutor
    model = cn18_evaluator.model
    rng = np.random.default_rng(8)
    ks = [cn18_evaluator.k0 * rng.uniform(0.7, 1.3, len(cn18_evaluator.k0)) for _ in range(6)]
    with ThreadPoolExecutor(3) as pool:
        got = list(pool.map(model.compliance, ks))
    for k, c in zip(ks, got):
        assert np.array_equal(c, _compliance_by_full_condensation(model, k))
