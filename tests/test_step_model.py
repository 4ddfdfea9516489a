"""The convex method's truncated step model (step_model_jacobian) and IPOPT's elastic class problem."""
import numpy as np
import pytest
import scipy.sparse as sp

from padopt.optimise.classes import class_problem, class_run, continuous_problem, continuous_start, discretise
from padopt.optimise.methods import (
    STEP_MODEL_TOLERANCE,
    solve_step_clarabel,
    solve_casadi,
    solve_convex,
    step_model_jacobian,
    step_rows,
)
from padopt.optimise.problem import Settings, violation


@pytest.fixture(scope="module")
def cn18_gradient(cn18_evaluator):
    """(problem, x, evaluation with the kept sparse dK/dx) at the convex start on cn18."""
    s = Settings()
    problem = continuous_problem(cn18_evaluator, s)
    x = continuous_start(cn18_evaluator, s)
    return problem, x, problem.evaluate(x, gradient=True, sparse=True)


def _reach(problem, x, radius):
    return np.maximum(np.minimum(radius, problem.hi - x), np.minimum(radius, x - problem.lo))


def _row_influence(J, K, reach):
    """Per row, sum_j |J_ij| reach_j / K_i (dense, independent of the truncation's sorting)."""
    return np.asarray(abs(sp.csr_matrix(J)) @ reach).ravel() / K


@pytest.mark.parametrize("radius", (100.0, 20.0, 2.0))
def test_the_step_model_leaves_out_at_most_its_tolerance_of_each_stiffness_over_the_trust_region(cn18_gradient, radius):
    problem, x, e = cn18_gradient
    reach = _reach(problem, x, radius)
    J = sp.csr_matrix(e.dK)
    model = step_model_jacobian(J, e.K, reach)
    left_out = _row_influence(J - model, e.K, reach)
    assert left_out.max() <= STEP_MODEL_TOLERANCE * (1 + 1e-12)
    # and the worst move in the box of what is left out, at the corner that adds every entry's sign
    corner = np.sign(np.asarray((J - model).todense())) * reach[None, :]
    worst = np.abs(np.asarray((J - model).multiply(corner).sum(axis=1)).ravel()) / e.K
    assert worst.max() <= STEP_MODEL_TOLERANCE * (1 + 1e-12)


def test_the_step_model_keeps_the_largest_entries_of_each_row(cn18_gradient):
    """Adding back the largest entry left out of a row would exceed the tolerance: nothing more is dropped
    than the bound allows, and every kept entry is at least as large as every dropped one."""
    problem, x, e = cn18_gradient
    reach = _reach(problem, x, 20.0)
    J = sp.csr_matrix(e.dK)
    model = step_model_jacobian(J, e.K, reach)
    A = sp.csr_matrix(abs(J).multiply(reach[None, :]).multiply(1.0 / e.K[:, None]))
    kept = sp.csr_matrix(abs(model).multiply(reach[None, :]).multiply(1.0 / e.K[:, None]))
    dropped = A - kept
    for i in np.flatnonzero(np.diff(dropped.indptr) > 0)[::50]:
        d = dropped.data[dropped.indptr[i]:dropped.indptr[i + 1]]
        k = kept.data[kept.indptr[i]:kept.indptr[i + 1]]
        assert d.max() <= k.min()
        if len(k):
            assert d.sum() + k.min() > STEP_MODEL_TOLERANCE


def test_the_step_model_needs_fewer_entries_in_a_smaller_trust_region(cn18_gradient):
    problem, x, e = cn18_gradient
    counts = [step_model_jacobian(e.dK, e.K, _reach(problem, x, r)).nnz for r in (2.0, 20.0, 100.0)]
    assert counts[0] < counts[1] <= counts[2] < sp.csr_matrix(e.dK).nnz


def test_a_tolerance_of_zero_keeps_every_entry(cn18_gradient):
    problem, x, e = cn18_gradient
    model = step_model_jacobian(e.dK, e.K, _reach(problem, x, 20.0), 0.0)
    assert abs(model - sp.csr_matrix(e.dK)).max() == 0.0


@pytest.mark.parametrize("radius", (20.0, 2.0))
def test_the_truncated_step_problem_has_the_whole_models_optimal_value_within_the_tolerance(cn18_gradient, radius):
    """Each row moves by at most tol * K_i / Kp_i in deviation units (tol * (1 + tol) in log units); the
    epigraph rows' multipliers sum to the cost of t (1) and the constraint rows' to at most the slack's
    cost (10), so by LP duality the optimal value moves by at most 11 * tol * max(K / Kp)."""
    problem, x, e = cn18_gradient
    whole = solve_step_clarabel(step_rows(problem, e.K, e.dK, x, radius, model_tolerance=0.0), x, problem.regularisation)
    cut = solve_step_clarabel(step_rows(problem, e.K, e.dK, x, radius), x, problem.regularisation)
    bound = 11 * STEP_MODEL_TOLERANCE * float(np.max(e.K / problem.K_plain)) + 1e-6  # + Clarabel's gap tolerance
    assert abs(cut.value - whole.value) <= bound


# ---- IPOPT's class problem in elastic mode -------------------------------------------------------------
# cn18's 6 classes from the convex continuous optimum over the design plates (the sixth session's code), as
# data: (plate kind, first sleeper, last sleeper, value (kN/mm)/m). The default ratio limit cannot be met.
INFEASIBLE_CLASSES = (("closure+closure", 89, 91, 40.9), ("single", 60, 78, 130.1), ("stock+switch", 13, 58, 93.1),
                      ("wing+point", 98, 103, 47.9), ("wing+point", 104, 106, 23.4), ("wing+point", 111, 113, 30.1))


@pytest.fixture(scope="module")
def infeasible_class_problem(cn18_evaluator):
    """cn18's 6-class problem of INFEASIBLE_CLASSES, started at their values."""
    s = Settings()
    runs = tuple(class_run(cn18_evaluator.layout, *row) for row in INFEASIBLE_CLASSES)
    x0 = np.array([row[3] for row in INFEASIBLE_CLASSES])
    return (lambda: class_problem(cn18_evaluator, s, runs)), x0


def test_ipopt_ends_an_infeasible_class_problem_at_a_least_violation_point_of_the_convex_merit(infeasible_class_problem):
    """The elastic slack turns infeasibility into a least-violation optimum (IPOPT succeeds instead of
    detecting infeasibility). The convex method's exact-merit trust region, started there, finds nothing
    better, and from IPOPT's start it ends within its stopping tolerance (1e-3 of the merit) of IPOPT's
    merit. The class problem is not convex (the ratio rows are in log K): on these classes the two end 1.9e-4
    apart at neighbouring least-violation points (0.222751 and 0.222709), 3.8e-4 apart in the violation."""
    make, x0 = infeasible_class_problem
    ipopt_problem, convex_problem, polish_problem = make(), make(), make()
    ipopt = solve_casadi(ipopt_problem, x0)
    assert ipopt.message == "Solve_Succeeded"
    K_i = ipopt_problem.evaluate(ipopt.x).K
    assert violation(ipopt_problem.margins(K_i), relative=True) > 1e-3  # infeasible indeed
    merit = ipopt_problem.penalised(ipopt.x)
    polished = solve_convex(polish_problem, ipopt.x)
    assert polish_problem.penalised(polished.x) >= merit * (1 - 1e-3)
    convex = solve_convex(convex_problem, x0)
    K_c = convex_problem.evaluate(convex.x).K
    assert convex_problem.penalised(convex.x) == pytest.approx(merit, rel=1e-3)
    assert violation(convex_problem.margins(K_c), relative=True) == pytest.approx(
        violation(ipopt_problem.margins(K_i), relative=True), rel=1e-3)


@pytest.mark.parametrize("objective", ("maxdev", "rms", "ratio"))
def test_elastic_ipopt_meets_the_convex_merit_on_limits_no_class_design_can_meet(one_stiff_pad, objective):
    """Every objective's elastic rows (the band as t <= band + s or as |dev| <= band + s, the variation's
    epigraph beside the ratio rows): with a band of 1 % and a ratio of 1.01 out of reach of 3 classes,
    IPOPT succeeds and its penalised merit is no worse than the convex method's."""
    from padopt.design.model import design_plates
    from padopt.fe.evaluator import Evaluator

    layout = one_stiff_pad[0]
    evaluator = Evaluator(layout)
    s = Settings(band=0.01, ratio_max=1.01, objective=objective, max_classes=3, min_run=1)
    x = np.random.default_rng(3).uniform(60.0, 160.0, len(design_plates(layout)))
    runs = tuple(discretise(layout, x, 3, 1))
    x0 = np.array([run.value for run in runs])
    ipopt_problem, convex_problem = class_problem(evaluator, s, runs), class_problem(evaluator, s, runs)
    ipopt = solve_casadi(ipopt_problem, x0)
    convex = solve_convex(convex_problem, x0)
    assert ipopt.message == "Solve_Succeeded"
    assert violation(ipopt_problem.margins(ipopt_problem.evaluate(ipopt.x).K), relative=True) > 1e-3
    assert ipopt_problem.penalised(ipopt.x) <= convex_problem.penalised(convex.x) + 1e-4
