"""The sparse dK/dx that the convex and IPOPT methods linearise with holds only the entries whose influence
reaches GRADIENT_TOLERANCE (padopt.optimise.problem.kept_entries): the left-out influence is certified, the
pattern is fixed for the run, and the optimum is the one of the whole window."""
import numpy as np
import pytest
from taylor import assert_taylor

from padopt.optimise.classes import continuous_problem, continuous_start
from padopt.optimise.methods import solve_casadi
from padopt.optimise.problem import GRADIENT_TOLERANCE, Settings


@pytest.fixture(scope="module")
def problem_and_points(cn18_evaluator):
    problem = continuous_problem(cn18_evaluator, Settings())
    rng = np.random.default_rng(11)
    x0 = rng.uniform(60.0, 160.0, problem.n)
    x1 = np.clip(x0 + rng.uniform(-40.0, 40.0, problem.n), 20.0, 200.0)
    return problem, x0, x1


@pytest.mark.parametrize("variables, share", [("plate", 0.30), ("sleeper", 0.50)])
def test_the_kept_gradient_holds_a_fraction_of_the_window(cn18_evaluator, variables, share):
    """On cn18: 45,100 of 173,400 entries per design plate (26 %), 39,100 of 88,800 per plate kind and
    sleeper (44 %: a pad over several plates reaches more points above the tolerance)."""
    problem = continuous_problem(cn18_evaluator, Settings(continuous_variables=variables))
    x0 = np.random.default_rng(11).uniform(60.0, 160.0, problem.n)
    kept = problem.evaluate(x0, gradient=True, sparse=True).dK
    window = problem.evaluate(x0, gradient=True, sparse=True, kept_only=False).dK
    assert kept.nnz <= share * window.nnz


def _influence(problem, x):
    """|dK_ij| (grid_hi - grid_lo) / K_i over the whole window at x (dense)."""
    window = problem.evaluate(x, gradient=True, sparse=True, kept_only=False).dK.toarray()
    span = problem.settings.grid_hi - problem.settings.grid_lo
    return np.abs(window) * span / problem.evaluate(x).K[:, None], window


def test_the_kept_entries_are_those_reaching_the_tolerance_at_the_first_design_or_either_end_of_the_grid(
        problem_and_points):
    problem, x0, _ = problem_and_points
    kept = problem.evaluate(x0, gradient=True, sparse=True).dK.toarray()
    at_x0, window = _influence(problem, x0)
    at_lo, _ = _influence(problem, np.full(problem.n, problem.settings.grid_lo))
    at_hi, _ = _influence(problem, np.full(problem.n, problem.settings.grid_hi))
    reaches = (np.maximum(np.maximum(at_x0, at_lo), at_hi) >= GRADIENT_TOLERANCE) & (window != 0.0)
    assert np.array_equal(kept != 0.0, reaches)
    assert np.array_equal(kept[reaches], window[reaches])


def test_the_certificate_is_the_worst_linear_error_over_the_pads_whole_range(cn18_evaluator):
    """At another design than the one that chose the entries: the largest relative change of any K_i that
    the left-out entries could predict with every pad moved across the grid, from the whole window."""
    problem = continuous_problem(cn18_evaluator, Settings())
    rng = np.random.default_rng(12)
    x0 = rng.uniform(60.0, 160.0, problem.n)
    x1 = np.clip(x0 + rng.uniform(-40.0, 40.0, problem.n), 20.0, 200.0)
    problem.evaluate(x0, gradient=True, sparse=True)
    certificate_at_x0 = problem.gradient_truncation
    kept = problem.evaluate(x1, gradient=True, sparse=True).dK.toarray()
    window = problem.evaluate(x1, gradient=True, sparse=True, kept_only=False).dK.toarray()
    K = problem.evaluate(x1).K
    span = problem.settings.grid_hi - problem.settings.grid_lo
    worst = float((np.abs(window - kept).sum(axis=1) * span / K).max())
    assert problem.gradient_truncation == pytest.approx(max(worst, certificate_at_x0), rel=1e-12)
    assert 0.0 < worst < 3e-4  # 2.1e-4 here: a design 40 (kN/mm)/m from the choosing one at random


def test_the_pattern_is_the_one_chosen_first(problem_and_points, cn18_evaluator):
    """IPOPT declares the Jacobian's sparsity once: every later gradient has the first one's pattern."""
    problem = continuous_problem(cn18_evaluator, Settings())
    _, x0, x1 = problem_and_points
    first = problem.evaluate(x0, gradient=True, sparse=True).dK
    later = problem.evaluate(x1, gradient=True, sparse=True).dK
    assert np.array_equal(first.indptr, later.indptr) and np.array_equal(first.indices, later.indices)


def test_changing_a_handed_out_gradient_leaves_the_next_one_right(cn18_evaluator, problem_and_points):
    """The matrices handed out own their index arrays: a consumer that sorts or overwrites them cannot
    corrupt the kept pattern (IPOPT's and Clarabel's inputs are built from these)."""
    _, x0, x1 = problem_and_points
    problem = continuous_problem(cn18_evaluator, Settings())
    reference = continuous_problem(cn18_evaluator, Settings())
    reference.evaluate(x0, gradient=True, sparse=True)
    expected = reference.evaluate(x1, gradient=True, sparse=True).dK.toarray()
    handed = problem.evaluate(x0, gradient=True, sparse=True).dK
    handed.indices[:] = handed.indices[::-1]
    handed.indptr[1:-1] = 0
    assert np.array_equal(problem.evaluate(x1, gradient=True, sparse=True).dK.toarray(), expected)


def test_the_kept_gradient_passes_the_taylor_test(problem_and_points, cn18_evaluator):
    """Second order down to h = 1/4 (kN/mm)/m: the left-out influence (below 1e-4 of the curvature term
    there) does not show."""
    _, x0, x1 = problem_and_points
    problem = continuous_problem(cn18_evaluator, Settings())
    problem.evaluate(x0, gradient=True, sparse=True)
    d = np.random.default_rng(13).uniform(-1.0, 1.0, problem.n)
    dK = problem.evaluate(x1, gradient=True, sparse=True).dK
    assert_taylor(lambda z: problem.evaluate(z).K, x1, d, dK @ d, h0=4.0)


def test_ipopt_reaches_the_whole_windows_optimum_with_the_kept_entries(cn18_evaluator):
    """The continuous stage on cn18 by IPOPT: the same objective to 1e-6 and pads within 0.5 (kN/mm)/m
    (a quarter of the 2 (kN/mm)/m grid step) as with every entry of the window, and the certificate over the
    whole stage below 2e-4 (1.1e-4)."""
    settings = Settings()
    x_start = continuous_start(cn18_evaluator, settings)
    kept = continuous_problem(cn18_evaluator, settings)
    whole = continuous_problem(cn18_evaluator, settings)
    whole.gradient_tolerance = 0.0
    a, b = solve_casadi(kept, x_start), solve_casadi(whole, x_start)
    Ka, Kb = kept.evaluate(a.x).K, whole.evaluate(b.x).K
    assert kept.objective_value(Ka) == pytest.approx(whole.objective_value(Kb), abs=1e-6)
    assert np.abs(a.x - b.x).max() <= 0.5
    assert kept.gradient_truncation < 2e-4


def test_a_gradient_on_another_structure_is_restricted_to_the_kept_entries_as_a_mask():
    """restricted() on a matrix whose stored entries differ from the window pattern the entries were chosen
    on (a product that dropped an exact zero): the kept entries and the certificate equal a dense
    computation."""
    import scipy.sparse as sp

    from padopt.optimise.problem import kept_entries, restricted

    rng = np.random.default_rng(14)
    window = sp.random(30, 12, density=0.4, random_state=15, format="csr")
    window.data = rng.lognormal(0.0, 3.0, window.nnz)
    K = rng.uniform(1.0, 2.0, 30)
    kept = kept_entries([(window, K)], 10.0, 1.0)
    other = window.copy()
    other.data[::7] = 0.0
    other.eliminate_zeros()  # another structure
    J, certificate = restricted(other, K, 10.0, kept)
    mask = sp.csr_matrix((np.ones(len(kept.indices)), kept.indices, kept.indptr), shape=window.shape).toarray() > 0
    dense = other.toarray()
    assert np.array_equal(J.toarray(), np.where(mask, dense, 0.0))
    assert certificate == pytest.approx((np.abs(np.where(mask, 0.0, dense)).sum(axis=1) * 10.0 / K).max(), rel=1e-12)
