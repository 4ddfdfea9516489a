"""The convex method's step problem: its conic data against its cvxpy statement, and row generation against
one solve of every row (padopt.optimise.methods: step_conic_data, solve_step_rows).

Units: dx in (kN/mm)/m; rows and values are deviations, logs of ratios or the merit (dimensionless)."""
import numpy as np
import pytest

import padopt.optimise.methods as methods
from padopt.errors import InputError
from padopt.optimise.classes import continuous_problem, continuous_start
from padopt.optimise.methods import (
    CLARABEL_SETTINGS,
    ROW_GENERATION_TOL,
    solve_convex,
    solve_step_clarabel,
    solve_step_cvxpy,
    solve_step_rows,
    step_conic_data,
    step_problem_cvxpy,
    step_rows,
)
from padopt.optimise.problem import Settings


@pytest.fixture(scope="module", params=("maxdev", "rms", "ratio"))
def cn18_step(request, cn18_evaluator):
    """(problem, x, evaluation) at the continuous start on cn18, for each objective."""
    settings = Settings(objective=request.param)
    problem = continuous_problem(cn18_evaluator, settings)
    x = continuous_start(cn18_evaluator, settings)
    return problem, x, problem.evaluate(x, gradient=True, sparse=True)


# Clarabel meets the rows it holds to its feasibility tolerance (1e-6, relative to the data's scale, whose
# largest entries here are the trust region's 20-80 (kN/mm)/m): measured at most 3.4e-10 on these steps.
HELD_ROWS_TOL = ROW_GENERATION_TOL  # what the rows left out are held to; the held ones do better


def _two_solves_apart(value: float) -> float:
    """How far two solves of one step problem may end apart: each ends within Clarabel's gap tolerances
    (absolute and relative), and a row left out within ROW_GENERATION_TOL moves the value by at most the
    multipliers (at most 11: 1 for t, 10 for the slack) times it."""
    each = CLARABEL_SETTINGS["tol_gap_abs"] + CLARABEL_SETTINGS["tol_gap_rel"] * abs(value)
    return 2 * each + 11 * ROW_GENERATION_TOL


def test_the_conic_data_is_the_cvxpy_statement_at_any_point(cn18_step):
    """At random z (feasible or not) the conic objective 1/2 z'Pz + q'z + c equals cvxpy's objective, and
    b - A z is (-E z, h - G z, z - lb, ub - z, and for rms the cone's (u, W y - r)): no solver involved."""
    problem, x, e = cn18_step
    step = step_rows(problem, e.K, e.dK, x, 20.0)
    P, q, A, b, cones, constant = step_conic_data(step, x, problem.regularisation)
    cvx = step_problem_cvxpy(step, x, problem.regularisation)
    z_var = cvx.variables()[0]
    rng = np.random.default_rng(3)
    for _ in range(3):
        z = rng.normal(size=len(step.c))
        z_var.value = z
        if step.lsq is None:
            zc = z
        else:  # the epigraph u at the norm it bounds
            lsq = step.lsq
            u = np.linalg.norm(lsq.weight * z[lsq.first:lsq.first + lsq.count] - lsq.target)
            zc = np.append(z, u)
        conic = 0.5 * zc @ (P @ zc) + q @ zc + constant
        assert conic == pytest.approx(cvx.objective.value, rel=1e-12)
        slack = b - A @ zc
        fl, fu = np.isfinite(step.lb), np.isfinite(step.ub)
        expected = np.concatenate([-(step.E @ z), step.h - step.G @ z, z[fl] - step.lb[fl], step.ub[fu] - z[fu]])
        assert np.allclose(slack[:len(expected)], expected, rtol=1e-13, atol=1e-12)
        if step.lsq is not None:
            assert slack[len(expected)] == pytest.approx(u, rel=1e-13)
            assert np.allclose(slack[len(expected) + 1:], lsq.weight * z[lsq.first:lsq.first + lsq.count] - lsq.target,
                               rtol=1e-13, atol=1e-13)
    assert [type(c).__name__ for c in cones][:2] == ["ZeroConeT", "NonnegativeConeT"]


def test_clarabel_on_the_conic_data_ends_where_clarabel_through_cvxpy_ends(cn18_step):
    problem, x, e = cn18_step
    step = step_rows(problem, e.K, e.dK, x, 20.0)
    direct = solve_step_clarabel(step, x, problem.regularisation)
    through = solve_step_cvxpy(step, x, problem.regularisation)
    assert direct.status == through.status == "optimal"
    assert abs(direct.value - through.value) <= _two_solves_apart(direct.value)


@pytest.mark.parametrize("radius", (20.0, 80.0))
def test_row_generation_ends_at_an_optimum_of_the_whole_step_problem(cn18_step, radius):
    """Every row holds at the row-generation step (to Clarabel's feasibility tolerance on the rows it held,
    ROW_GENERATION_TOL on the rest), its value is the whole problem's, from a fraction of the rows."""
    problem, x, e = cn18_step
    step = step_rows(problem, e.K, e.dK, x, radius)
    whole = solve_step_clarabel(step, x, problem.regularisation)
    generated = solve_step_rows(step, x, problem.regularisation)
    assert generated.status == "optimal"
    assert abs(generated.value - whole.value) <= _two_solves_apart(whole.value)
    assert generated.rows < 0.4 * len(step.h)
    assert np.max(step.G @ generated.z - step.h) <= HELD_ROWS_TOL
    assert np.allclose(step.E @ generated.z, 0.0, rtol=0, atol=1e-15)  # every y is J dx
    assert np.all(step.lb - HELD_ROWS_TOL <= generated.z) and np.all(generated.z <= step.ub + HELD_ROWS_TOL)


def test_the_rows_a_step_starts_from_change_its_cost_not_its_value(cn18_step):
    problem, x, e = cn18_step
    step = step_rows(problem, e.K, e.dK, x, 20.0)
    plain = solve_step_rows(step, x, problem.regularisation)
    rng = np.random.default_rng(0)
    for start in (plain.carried, rng.choice(step.key, len(step.key) // 2, replace=False), np.array([-5, 10**12])):
        started = solve_step_rows(step, x, problem.regularisation, start)
        assert abs(started.value - plain.value) <= _two_solves_apart(plain.value)


@pytest.fixture(scope="module")
def maxdev_step(cn18_evaluator):
    settings = Settings()
    problem = continuous_problem(cn18_evaluator, settings)
    x = continuous_start(cn18_evaluator, settings)
    e = problem.evaluate(x, gradient=True, sparse=True)
    return problem, x, step_rows(problem, e.K, e.dK, x, 20.0)


def test_after_its_solve_limit_row_generation_solves_the_whole_problem(maxdev_step, monkeypatch):
    """Started from the rows bounding the levels only, one restricted solve violates rows left out; with a
    limit of one solve the whole problem is solved next."""
    problem, x, step = maxdev_step
    levels_only = methods._first_rows(step, problem.n) & ~(step.h < 0)
    monkeypatch.setattr(methods, "_first_rows", lambda step, n: levels_only.copy())
    monkeypatch.setattr(methods, "ROW_GENERATION_SOLVES", 1)
    first = solve_step_rows(step, x, problem.regularisation)
    assert (first.solves, first.rows) == (2, len(step.h))
    whole = solve_step_clarabel(step, x, problem.regularisation)
    assert first.value == pytest.approx(whole.value, rel=1e-14)


def test_a_restricted_problem_without_a_solution_hands_over_to_the_whole_problem(maxdev_step, monkeypatch):
    """Without a row the objective's level t has no lower bound: Clarabel finds the relaxation unbounded,
    and the whole problem is solved instead."""
    problem, x, step = maxdev_step
    monkeypatch.setattr(methods, "_first_rows", lambda step, n: np.zeros(len(step.h), bool))
    solution = solve_step_rows(step, x, problem.regularisation)
    assert (solution.solves, solution.rows, solution.status) == (2, len(step.h), "optimal")
    assert solution.value == pytest.approx(solve_step_clarabel(step, x, problem.regularisation).value, rel=1e-14)


def test_each_row_key_names_one_constraint_at_every_point(cn18_evaluator):
    """Keys are unique, the same at two points of one Problem, and a screened step's rows are the rows of
    the unscreened step with the same keys."""
    settings = Settings()
    problem = continuous_problem(cn18_evaluator, settings)
    x0 = continuous_start(cn18_evaluator, settings)
    x1 = np.clip(x0 + 7.0, problem.lo, problem.hi)
    e0, e1 = (problem.evaluate(x, gradient=True, sparse=True) for x in (x0, x1))
    full0, full1 = (step_rows(problem, e.K, e.dK, x, 20.0, screen=False) for e, x in ((e0, x0), (e1, x1)))
    assert len(np.unique(full0.key)) == len(full0.key)
    assert np.array_equal(full0.key, full1.key)
    screened = step_rows(problem, e0.K, e0.dK, x0, 20.0)
    row_of = {int(k): i for i, k in enumerate(full0.key)}
    where = np.array([row_of[int(k)] for k in screened.key])
    assert np.array_equal(full0.h[where], screened.h)


def test_the_convex_stage_ends_at_the_same_optimum_with_either_step_solver(cn18_evaluator):
    settings = Settings()
    ends = {}
    for solver in ("clarabel", "cvxpy"):
        problem = continuous_problem(cn18_evaluator, settings)
        result = solve_convex(problem, continuous_start(cn18_evaluator, settings), step_solver=solver)
        assert result.message.startswith("converged")
        ends[solver] = problem.objective_value(problem.evaluate(result.x).K)
    # both stop on a predicted improvement below 1e-3 of the merit
    assert ends["clarabel"] == pytest.approx(ends["cvxpy"], rel=1e-3)


def test_an_unknown_step_solver_is_refused(cn18_step):
    problem, x, _ = cn18_step
    with pytest.raises(InputError, match="step solver 'mosek'"):
        solve_convex(problem, x, step_solver="mosek")
