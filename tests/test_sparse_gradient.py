"""The sparse adjoint gradient (padopt.fe.sparse_gradient): the same numbers as the previous dense algorithm,
a pattern that is exactly each plate's window, memory linear in the length, and Taylor tests.

Symbols: K track stiffness at the points (N/m), k pad moduli (N/m per m), x = k / 1e6 ((kN/mm)/m), c = 1/K
(m/N), h the step of a Taylor test along a direction d. Taylor tests: for a gradient g of f the first-order
remainder |f(x + h d) - f(x)| falls as h and the second-order remainder |f(x + h d) - f(x) - h g.d| as h^2;
the observed orders over halvings of h are asserted (a wrong gradient leaves the second order at 1)."""
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp
from taylor import assert_taylor

import padopt
from padopt.design.model import design_plates
from padopt.fe.evaluator import ClassMap, Evaluator
from padopt.optimise.classes import class_problem, continuous_problem, default_moduli, discretise
from padopt.optimise.problem import SCALE, Settings


def _design(ev: Evaluator, seed: int = 0) -> np.ndarray:
    """A generic design around the layout's own pads (N/m per m)."""
    return ev.k0 * np.random.default_rng(seed).uniform(0.7, 1.3, len(ev.k0))


def _six_classes(n_plates: int) -> ClassMap:
    """Six classes over consecutive plates, every plate in one."""
    cls = np.minimum(np.arange(n_plates) * 6 // n_plates, 5)
    matrix = sp.csr_matrix((np.ones(n_plates), (np.arange(n_plates), cls)), shape=(n_plates, 6))
    return ClassMap(matrix, np.zeros(n_plates), tuple(f"c{i}" for i in range(6)))


# ---- the same numbers ------------------------------------------------------------------------------------
def test_sparse_equals_the_previous_dense_algorithm_to_round_off_on_cn18(cn18_evaluator):
    """At every output and plate of cn18 (distributed seats): the same nonzero pattern, entries equal to
    round-off, the compliance bit for bit (it is evaluate's), the truncation certificate to round-off."""
    m = cn18_evaluator.model
    k = _design(cn18_evaluator)
    c_ref, g_ref, trunc_ref = m.compliance_gradient_reference(k)
    c, g = m.compliance_gradient_sparse(k, m.gradient_pattern())
    assert sp.issparse(g) and g.shape == g_ref.shape
    dense = g.toarray()
    assert np.array_equal(dense != 0.0, g_ref != 0.0)  # the pattern is exactly each plate's window
    assert np.max(np.abs(dense - g_ref)) <= 1e-13 * np.max(np.abs(g_ref))
    assert np.array_equal(c, c_ref) and np.array_equal(c, m.compliance(k))
    assert m.gradient_truncation == pytest.approx(trunc_ref, rel=1e-12)
    assert g.nnz < 0.25 * g.shape[0] * g.shape[1]


def test_sparse_equals_the_previous_dense_algorithm_with_point_pads_on_plain_track():
    lay = replace(padopt.plain_track(n_sleepers=60), rail_seat_length=0.0, slide_seat_length=0.0)
    m = Evaluator(lay).model
    k = m.k0 * np.random.default_rng(1).uniform(0.7, 1.3, m.n_plates)
    c_ref, g_ref, trunc_ref = m.compliance_gradient_reference(k)
    outputs = np.arange(0, len(m.out_band), 3)[::-1]  # a subset, in another order
    c, g = m.compliance_gradient_sparse(k, m.gradient_pattern(outputs))
    assert np.max(np.abs(g.toarray() - g_ref[outputs])) <= 1e-13 * np.max(np.abs(g_ref))
    assert np.array_equal(c, c_ref) and m.gradient_truncation == pytest.approx(trunc_ref, rel=1e-12)


def test_the_evaluators_sparse_dense_and_class_space_gradients_agree(cn18_evaluator):
    """sparse=True holds exactly the dense numbers; with a class map the class-space gradient (accumulated in
    the kernel) is the plates' sparse gradient times the class matrix to round-off, and sparse=True with
    the class map gives the same."""
    ev = cn18_evaluator
    k = _design(ev, 2)
    points = np.nonzero(ev.inside)[0]
    K, dense = ev.evaluate_with_gradient(k, points)
    K_s, sparse = ev.evaluate_with_gradient(k, points, sparse=True)
    assert isinstance(dense, np.ndarray) and sp.issparse(sparse)
    assert np.array_equal(K, K_s) and np.array_equal(sparse.toarray(), dense)
    assert np.array_equal(K, ev.evaluate(k, points))
    cmap = _six_classes(len(k))
    classes = ev.with_class_map(cmap)
    kc = np.linspace(60e6, 140e6, 6)
    _, dc = classes.evaluate_with_gradient(kc, points)
    _, dp = ev.evaluate_with_gradient(cmap.plate_moduli(kc), points, sparse=True)
    expected = (dp @ cmap.matrix).toarray()
    assert isinstance(dc, np.ndarray) and dc.shape == (len(points), 6)
    assert np.max(np.abs(dc - expected)) <= 1e-13 * np.max(np.abs(expected))
    _, dc_sparse = classes.evaluate_with_gradient(kc, points, sparse=True)
    assert np.max(np.abs(dc_sparse.toarray() - expected)) <= 1e-13 * np.max(np.abs(expected))


def test_a_class_map_reading_some_plates_only_gets_only_their_columns(cn18_evaluator):
    """The per-plate map of the optimiser (design plates only): the plates' pattern leaves the approach
    plates' columns empty, and the result is the full gradient's columns of the design plates."""
    ev = cn18_evaluator
    problem = continuous_problem(ev, Settings(continuous_variables="plate"))
    x = np.random.default_rng(3).uniform(60.0, 160.0, problem.n)
    dK = problem.evaluate(x, gradient=True, sparse=True, kept_only=False).dK
    k = problem.moduli(x)
    _, full = ev.evaluate_with_gradient(k, problem.points)
    plates = design_plates(ev.layout)
    assert sp.issparse(dK) and dK.shape == (len(problem.points), len(plates))
    assert np.array_equal(dK.toarray(), full[:, plates] * SCALE)
    assert problem.sparse_gradient


# ---- memory linear in length ----------------------------------------------------------------------------
def test_the_pattern_grows_linearly_with_the_number_of_sleepers():
    """Entries per sleeper are the same on 200 and 400 sleepers of plain track (the ends aside): each plate
    reaches only the points within its window."""
    sizes = {}
    for n in (200, 400):
        m = Evaluator(padopt.plain_track(n_sleepers=n)).model
        sizes[n] = m.gradient_pattern().size
    assert sizes[400] / sizes[200] == pytest.approx(2.0, rel=0.02)


# ---- Taylor tests ---------------------------------------------------------------------------------------
def test_the_sparse_per_plate_gradient_passes_the_taylor_test(cn18_evaluator):
    ev = cn18_evaluator
    points = np.nonzero(ev.inside)[0]
    rng = np.random.default_rng(4)
    x = ev.k0 / SCALE * rng.uniform(0.7, 1.3, len(ev.k0))
    d = rng.uniform(-1.0, 1.0, len(x))
    _, J = ev.evaluate_with_gradient(x * SCALE, points, sparse=True)
    assert_taylor(lambda z: ev.evaluate(z * SCALE, points), x, d, (J @ d) * SCALE, h0=1.0)


def test_the_class_space_gradient_passes_the_taylor_test(cn18_evaluator):
    lay = cn18_evaluator.layout
    x_plates = default_moduli(lay)[design_plates(lay)] / SCALE
    problem = class_problem(cn18_evaluator, Settings(), discretise(lay, 0.8 * x_plates, 6, 3))
    rng = np.random.default_rng(5)
    x, d = rng.uniform(60.0, 160.0, problem.n), rng.uniform(-1.0, 1.0, problem.n)
    dK = problem.evaluate(x, gradient=True).dK
    assert isinstance(dK, np.ndarray) and not problem.sparse_gradient
    assert_taylor(lambda z: problem.evaluate(z).K, x, d, dK @ d, h0=1.0)


# ---- the methods read it as they read the dense one --------------------------------------------------------
def test_the_methods_give_the_same_rows_and_aggregates_from_the_sparse_gradient(cn18_evaluator, monkeypatch):
    """SciPy's KS aggregates, the convex step rows and the IPOPT callback's entries from the sparse dK/dx
    equal those from the dense one (to round-off: only the order of the sums differs)."""
    from padopt.optimise import problem as problem_module
    from padopt.optimise.methods import entries_at, nonzero_pattern, smooth_aggregates, step_rows

    problem = continuous_problem(cn18_evaluator, Settings(continuous_variables="plate"))
    x = np.random.default_rng(6).uniform(60.0, 160.0, problem.n)
    sparse = problem.evaluate(x, gradient=True, sparse=True, kept_only=False)  # the whole window
    dense = problem.evaluate(x, gradient=True)
    a_sparse = smooth_aggregates(problem, x, 300.0)
    monkeypatch.setattr(problem_module, "SPARSE_FROM", 10**9)
    assert not problem.sparse_gradient
    a_dense = smooth_aggregates(problem, x, 300.0)
    for s, d in zip((a_sparse.objective, *a_sparse.constraints), (a_dense.objective, *a_dense.constraints)):
        assert isinstance(s.gradient, np.ndarray) and s.gradient.shape == (problem.n,)
        assert s.value == pytest.approx(d.value, rel=1e-13)
        assert np.max(np.abs(s.gradient - d.gradient)) <= 1e-12 * np.max(np.abs(d.gradient))
    rows_s = step_rows(problem, sparse.K, sparse.dK, x, 20.0, model_tolerance=0.0)
    rows_d = step_rows(problem, dense.K, dense.dK, x, 20.0, model_tolerance=0.0)
    assert rows_s.G.shape == rows_d.G.shape and np.array_equal(rows_s.h, rows_d.h)
    assert abs(rows_s.G - rows_d.G).max() == 0.0 and abs(rows_s.E - rows_d.E).max() == 0.0
    pattern = nonzero_pattern(sparse.dK)
    assert (pattern != nonzero_pattern(dense.dK)).nnz == 0
    rows, cols = pattern.indices, np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    assert np.array_equal(entries_at(sparse.dK, rows, cols), entries_at(dense.dK, rows, cols))


def test_the_ipopt_jacobian_callback_gathers_the_entries_that_entries_at_finds(cn18_evaluator):
    """The callback's permutation, found once per CSR pattern, gives entries_at's numbers at a second design
    with the same (kept) pattern, and is found again for a different pattern (the whole window)."""
    from padopt.optimise.methods import K_SCALE, _StiffnessJacobian, entries_at, nonzero_pattern, rows_divided
    from padopt.optimise.methods import stiffness_callback

    problem = continuous_problem(cn18_evaluator, Settings())
    rng = np.random.default_rng(8)
    xs = [rng.uniform(60.0, 160.0, problem.n) for _ in range(2)]
    window = rows_divided(problem.evaluate(xs[0], gradient=True, sparse=True, kept_only=False).dK, K_SCALE)
    callback = stiffness_callback(problem, nonzero_pattern(window))
    jacobian = _StiffnessJacobian("j", problem, callback.sparsity, callback.rows, callback.cols)
    for x in xs:
        kept = rows_divided(problem.evaluate(x, gradient=True, sparse=True).dK, K_SCALE)
        assert np.array_equal(jacobian._entries(kept), entries_at(kept, callback.rows, callback.cols))
    assert np.array_equal(jacobian._entries(window), entries_at(window, callback.rows, callback.cols))
