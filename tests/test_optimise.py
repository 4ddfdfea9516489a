"""The optimiser: its gradients, its methods on a problem with a known optimum, the stages of the study.

Symbols: x pad moduli ((kN/mm)/m), K track stiffness at the problem's points (N/m), dev = K / K_plain - 1,
h the step of a Taylor test along a direction d.

Known optimum: plain track with one over-stiff plate pad. Every other pad already gives plain-track
stiffness, so the only design with zero deviation from plain track softens exactly that pad back to the
plain value k_plain = 66.67 kN/mm / plate length (the 50 kN/mm fastener with the 200 kN/mm rail pad).

Taylor tests: for a gradient g of f, the first-order remainder |f(x + h d) - f(x)| falls as h and the
second-order remainder |f(x + h d) - f(x) - h g.d| as h^2; the observed orders over halvings of h are
asserted. A wrong gradient leaves the second order at 1."""
import json
import subprocess
import sys
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp
from taylor import assert_taylor

from padopt.design.model import design_plates
from padopt.fe.evaluator import Evaluator
from padopt.layout.export import layout_to_toml
from padopt.optimise.classes import class_problem, continuous_problem, default_moduli, discretise
from padopt.optimise.methods import (
    K_SCALE,
    METHODS,
    epigraph_rows,
    row_jacobian,
    row_values,
    smooth_aggregates,
    solve_scipy,
    step_rows,
    stiffness_callback,
)
from padopt.optimise.problem import (
    FEASIBILITY_TOL,
    NEVER_BINDS,
    SCALE,
    Problem,
    Regularisation,
    Settings,
    feasible,
    misses,
    violation,
)
from padopt.optimise.run import (
    ClassValues,
    confirm_limits_with_full_model,
    optimise,
    rounded_limits,
    verification,
)
from padopt.optimise.search import UNPLACED, MeritCache, Placement, merged_runs, plate_vector_key, search_runs
from padopt.workflows.optimise import optimise_to_folder

STIFF_SLEEPER = 20
OBJECTIVES = ("maxdev", "rms", "ratio")


@pytest.fixture(scope="module")
def stiff_layout(one_stiff_pad):
    assert one_stiff_pad[0].plates[one_stiff_pad[1]].sleeper == STIFF_SLEEPER
    return one_stiff_pad


@pytest.fixture(scope="module")
def stiff_evaluator(stiff_layout):
    return Evaluator(stiff_layout[0])


@pytest.fixture(scope="module")
def stiff_problem(stiff_layout, stiff_evaluator):
    lay, j = stiff_layout
    return Problem(stiff_evaluator, Settings(band=0.10)), lay, j


def _x_and_direction(n: int, seed: int = 0):
    """A generic point ((kN/mm)/m) and a unit-size direction."""
    rng = np.random.default_rng(seed)
    return rng.uniform(60.0, 160.0, n), rng.uniform(-1.0, 1.0, n)


# ---- gradients ----------------------------------------------------------------------------------------
def test_the_problem_stiffness_gradient_per_plate_passes_the_taylor_test(stiff_problem):
    problem = stiff_problem[0]
    x, d = _x_and_direction(problem.n)
    dK = problem.evaluate(x, gradient=True).dK
    assert_taylor(lambda z: problem.evaluate(z).K, x, d, dK @ d, h0=1.0)


def test_the_problem_stiffness_gradient_per_class_passes_the_taylor_test(cn18_evaluator):
    lay = cn18_evaluator.layout
    x_plates = default_moduli(lay)[design_plates(lay)] / SCALE
    problem = class_problem(cn18_evaluator, Settings(band=0.10), discretise(lay, 0.8 * x_plates, 4, 3))
    x, d = _x_and_direction(problem.n, seed=1)
    dK = problem.evaluate(x, gradient=True).dK
    assert_taylor(lambda z: problem.evaluate(z).K, x, d, dK @ d, h0=1.0)


def test_the_regularisation_gradient_passes_the_taylor_test(stiff_problem):
    base = stiff_problem[0]
    x, d = _x_and_direction(base.n, seed=2)
    problem = Problem(base.evaluator, base.settings, regularisation=Regularisation(0.01, np.full(base.n, 100.0)))
    assert_taylor(lambda z: problem.regularisation_term(z)[0], x, d, problem.regularisation_term(x)[1] @ d, h0=4.0)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_the_smooth_objective_and_every_constraint_aggregate_pass_the_taylor_test(stiff_problem, objective):
    problem = Problem(stiff_problem[0].evaluator, Settings(band=0.10, objective=objective))
    x, d = _x_and_direction(problem.n, seed=3)
    rho = 300.0
    at = smooth_aggregates(problem, x, rho)
    assert len(at.constraints) == 1 + len(problem.rails) + 1  # band, each rail's variation, inner/stock
    # a step of h0 changes dev by about 1e-4, where rho * change << 1 (KS is smooth on that scale)
    assert_taylor(lambda z: smooth_aggregates(problem, z, rho).objective.value, x, d, at.objective.gradient @ d,
                  h0=0.02)
    for i, c in enumerate(at.constraints):
        assert_taylor(lambda z, i=i: smooth_aggregates(problem, z, rho).constraints[i].value, x, d,
                      c.gradient @ d, h0=0.02)


def test_the_ipopt_stiffness_callback_jacobian_passes_the_taylor_test(stiff_problem):
    problem = stiff_problem[0]
    x, d = _x_and_direction(problem.n, seed=4)
    callback = stiffness_callback(problem, sp.csc_matrix(problem.evaluate(x, gradient=True).dK != 0.0))
    z = ca.MX.sym("x", problem.n)
    f = ca.Function("f", [z], [callback(z), ca.jacobian(callback(z), z)])
    J = np.array(f(x)[1])
    assert_taylor(lambda y: np.array(f(y)[0]).ravel(), x, d, J @ d, h0=1.0)
    assert np.allclose(J, problem.evaluate(x, gradient=True).dK / K_SCALE, rtol=0, atol=0)


def test_ipopt_is_told_the_window_sparsity_of_the_stiffness_jacobian(cn18_evaluator):
    """casadi takes a black box's Jacobian as dense unless told: the callback declares its pattern, so
    the Jacobian IPOPT factors has the window's entries only (a third of points x plates on cn18)."""
    from padopt.optimise.classes import continuous_problem
    problem = continuous_problem(cn18_evaluator, Settings())
    x = np.full(problem.n, 60.0)
    pattern = sp.csc_matrix(problem.evaluate(x, gradient=True, sparse=True).dK != 0.0)
    z = ca.MX.sym("x", problem.n)
    callback = stiffness_callback(problem, pattern)  # held: casadi keeps no reference to a Python callback
    jac = ca.jacobian(callback(z), z)
    assert jac.sparsity().nnz() == pattern.nnz < 0.5 * problem.n * len(problem.points)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_the_convex_step_rows_are_the_first_order_model_of_their_constraints(stiff_problem, objective):
    """Each row G z <= h at x (epigraph and slack variables at 0) reads -h(x) + G_y y <= 0 with y = J dx /
    K_SCALE: the rows' values at x + dx are -h(x + dx), and G_y y must be their first-order change."""
    problem = Problem(stiff_problem[0].evaluator, Settings(band=0.10, objective=objective))
    x, d = _x_and_direction(problem.n, seed=5)
    e = problem.evaluate(x, gradient=True)
    rows = step_rows(problem, e.K, e.dK, x, radius=20.0, screen=False, model_tolerance=0.0)
    n, m = problem.n, len(e.K)
    y = rows.E[:, :n] @ d  # the equality rows E z = 0 define y from dx
    assert np.allclose(y, e.dK @ d / K_SCALE, rtol=1e-12, atol=0)
    change = rows.G[:, n:n + m] @ y

    def row_values(z):
        f = problem.evaluate(z).K
        return -step_rows(problem, f, np.zeros_like(e.dK), z, 20.0, screen=False, model_tolerance=0.0).h

    assert_taylor(row_values, x, d, change, h0=1.0)
    if objective == "rms":  # the least-squares term is the linearised deviation
        q = rows.lsq
        assert_taylor(lambda z: problem.deviation(problem.evaluate(z).K), x, d, q.weight * y, h0=1.0)
        assert np.allclose(-q.target, problem.deviation(e.K), rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("objective", ("maxdev", "ratio"))
@pytest.mark.parametrize("radius", (20.0, 2.0))
def test_screened_step_rows_leave_out_only_rows_that_cannot_bind(cn18_evaluator, objective, radius):
    """The screened step problem is smaller, and every row it leaves out holds at its solution: the step is a
    solution of the whole problem (same optimal value)."""
    from padopt.optimise.classes import continuous_problem, continuous_start
    from padopt.optimise.methods import solve_step_clarabel

    settings = Settings(band=0.10, objective=objective)
    problem = continuous_problem(cn18_evaluator, settings)
    x = continuous_start(cn18_evaluator, settings)
    e = problem.evaluate(x, gradient=True)
    full = step_rows(problem, e.K, e.dK, x, radius, screen=False)
    screened = step_rows(problem, e.K, e.dK, x, radius, screen=True)
    assert screened.G.shape[0] < 0.8 * full.G.shape[0]
    solved_s = solve_step_clarabel(screened, x, problem.regularisation)
    solved_f = solve_step_clarabel(full, x, problem.regularisation)
    n, m = problem.n, len(e.K)
    tail = solved_s.z[screened.G.shape[1] - full.G.shape[1] + n + m:]  # a (per rail), t, slack
    z_full = np.concatenate([solved_s.z[:n], e.dK @ solved_s.z[:n] / K_SCALE, tail])
    assert np.max(full.G @ z_full - full.h) <= 1e-6  # no left-out row is violated
    assert solved_s.value == pytest.approx(solved_f.value, rel=1e-5, abs=1e-7)


# ---- the constraint set ----------------------------------------------------------------------------
def test_a_margin_short_by_less_than_the_tolerance_is_met_and_by_more_is_missed():
    margins = {"band": {"margin": -0.5 * FEASIBILITY_TOL}, "variation": {"margin": 0.2}}
    assert feasible(margins) and not misses(margins["band"])
    margins["band"]["margin"] = -2.0 * FEASIBILITY_TOL
    assert not feasible(margins) and misses(margins["band"])


def test_the_objective_is_the_worst_value_of_its_constraint_family(stiff_problem):
    problem = stiff_problem[0]
    K = problem.evaluate(np.full(problem.n, 90.0)).K
    m = problem.margins(K)
    dev = problem.deviation(K)
    assert Problem(problem.evaluator, Settings(band=0.10, objective="maxdev")).objective_value(K) == np.abs(dev).max()
    assert Problem(problem.evaluator, Settings(band=0.10, objective="ratio")).objective_value(K) == m["variation"]["worst"]
    assert m["variation"]["worst"] == max(K[i].max() / K[i].min() for i in problem.rails.values())
    assert Problem(problem.evaluator, Settings(band=0.10, objective="rms")).objective_value(K) == np.sqrt(np.mean(dev**2))


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_the_epigraph_rows_and_their_jacobian_pass_the_taylor_test(stiff_problem, objective):
    problem = Problem(stiff_problem[0].evaluator, Settings(band=0.10, objective=objective))
    rows = epigraph_rows(problem)
    n, nr = problem.n, len(problem.rails)
    x, dx = _x_and_direction(n, seed=4)
    rng = np.random.default_rng(5)
    z, d = np.concatenate([x, rng.uniform(17.0, 19.0, nr), [0.1]]), np.concatenate([dx, rng.uniform(-1, 1, nr + 1)])

    def g(zz):
        K = problem.evaluate(zz[:n]).K
        return row_values(rows, problem.deviation(K), np.log(K), zz[n:n + nr], zz[-1])

    e = problem.evaluate(x, gradient=True)
    J = row_jacobian(rows, np.arange(len(rows)), e.dK / problem.K_plain[:, None], e.dK / e.K[:, None], nr)
    assert_taylor(g, z, d, J @ d, h0=1.0)


def test_the_worst_epigraph_row_of_each_family_is_the_problem_margin(stiff_problem):
    problem = Problem(stiff_problem[0].evaluator, Settings(band=0.10, ratio_max=1.01))
    rows = epigraph_rows(problem)
    x = _x_and_direction(problem.n, seed=6)[0]
    K = problem.evaluate(x).K
    a = np.array([np.log(K[idx]).min() for idx in problem.rails.values()])  # each rail level at its minimum
    t = problem.objective_value(K)
    g = row_values(rows, problem.deviation(K), np.log(K), a, t)
    m = problem.margins(K)
    assert g[rows.family == 0].max() == pytest.approx(-m["band"]["margin"], abs=1e-12)
    worst_log_ratio = np.log(m["variation"]["worst"]) - np.log(1.01)
    assert g[rows.family == 1].max() == pytest.approx(worst_log_ratio, abs=1e-12)
    assert g[rows.family == 2].max() == pytest.approx(np.log(m["inner_to_stock"]["worst"]) - np.log(1.01), abs=1e-12)
    assert g[rows.family == 3].max() == pytest.approx(0.0, abs=1e-12)  # t is the objective's worst value


# ---- the methods on a known optimum --------------------------------------------------------------------
# What each method reaches (objective: max |dev|; the pad and the others relative to k_plain). SLSQP on the
# working set of epigraph rows stops at its tolerance (1e-6 on the scaled objective: the pads to about 1e-6);
# on KS aggregates (an upper bound within log(n)/rho of the max) it stops well above the optimum; IPOPT
# stops at its tolerance 1e-5; the convex method on a certified step.
# what each method reaches at its own stopping tolerance: IPOPT may stop at its acceptable level
# (ipopt.acceptable_tol 1e-4 held for 5 iterations), so within twice that of the exact value (2-4e-5 on the
# plain track of the one-state calibration, 1e-4 on that of the ten-parameter one); the pad's largest
# elasticity d ln K / d ln k is 0.20 and its neighbours share the correction, so that objective leaves the pads
# within about 1e-3 (measured 1.2e-3 on the stiff pad)
# (measured: working set 8.7e-8, pad 1.4e-6, others 1.5e-6; KS 1.8e-3, 2.2e-2, 2.4e-2)
REACHED = {"scipy": (1e-6, 1e-5, 1e-5), "scipy_ks": (0.005, 0.07, 0.07), "casadi": (2e-4, 2e-3, 2e-3),
           "convex": (1e-6, 1e-6, 5e-6)}


@pytest.mark.parametrize("method", ["scipy", "scipy_ks", "casadi", "convex"])
def test_every_method_softens_exactly_the_over_stiff_pad_back_to_plain(stiff_problem, method):
    problem, lay, j = stiff_problem
    plates = design_plates(lay)
    col = int(np.nonzero(plates == j)[0][0])
    k_plain = lay.plates[0].pad_modulus / SCALE
    x0 = np.array([lay.plates[p].pad_modulus / SCALE for p in plates])
    if method == "scipy_ks":
        res = solve_scipy(problem, x0, aggregation="ks")
    else:
        res = METHODS[method](problem, x0)
    objective, pad, others = REACHED[method]
    assert problem.objective_value(problem.evaluate(res.x).K) < objective
    assert res.x[col] == pytest.approx(k_plain, rel=pad)  # softened from 3 k_plain
    assert np.max(np.abs(np.delete(res.x, col) / k_plain - 1)) < others


def test_scipy_on_limits_it_cannot_meet_falls_back_to_its_elastic_mode_and_reaches_the_convex_merit(stiff_problem):
    """The ratio 1.0005 is out of reach: SLSQP on the plain working set stalls (merit 0.51-0.55 on this
    track), in elastic mode it reaches the exact penalty's minimum, which the convex method's merit
    (the same penalty, PENALTY times the violation) also reaches (0.2163 both; convex's own stop 3e-5 above)."""
    problem, lay, _ = stiff_problem
    problem = Problem(problem.evaluator, Settings(band=0.0001, ratio_max=1.0005))
    x0 = np.array([lay.plates[p].pad_modulus / SCALE for p in design_plates(lay)])
    res = METHODS["scipy"](problem, x0)
    assert res.message.startswith("elastic")
    reference = problem.penalised(METHODS["convex"](problem, x0).x)
    assert problem.penalised(res.x) == pytest.approx(reference, rel=1e-3)


def test_a_slsqp_round_that_finds_its_rows_incompatible_hands_over_to_the_elastic_mode(cn18_evaluator, monkeypatch):
    """cn18's 4-class problem at ratio 1.40 (the classes of the convex continuous optimum over the design
    plates, as data) cannot meet its limits: the first round without slack ends "Inequality constraints
    incompatible" violating them, and the elastic mode follows at once, from the same start, to the design
    it reached after five rounds before."""
    import padopt.optimise.methods as methods
    from padopt.optimise.classes import class_problem, class_run

    s = Settings(max_classes=4, ratio_max=1.4)
    table = (("closure+closure", 89, 91, 40.9), ("stock+switch", 13, 58, 93.1), ("wing+point", 98, 103, 47.9),
             ("wing+point", 104, 106, 23.4))
    runs = tuple(class_run(cn18_evaluator.layout, *row) for row in table)
    x0 = np.array([row[3] for row in table])
    statuses = []
    real = methods.minimize
    monkeypatch.setattr(methods, "minimize", lambda *a, **k: statuses.append(real(*a, **k)) or statuses[-1])
    problem = class_problem(cn18_evaluator, s, runs)
    res = METHODS["scipy"](problem, x0)
    rounds_in_all = len(statuses)
    assert res.message.startswith("elastic")
    assert statuses[0].status in methods.SLSQP_CANNOT_MEET
    with_slack = class_problem(cn18_evaluator, s, runs)
    with methods.one_blas_thread(methods.NUMPY_BLAS):  # as solve_scipy runs it
        alone = methods._working_set_slsqp(with_slack, np.clip(x0, with_slack.lo, with_slack.hi), True, 100,
                                           methods.WORKING_FTOL, None)
    elastic_rounds = len(statuses) - rounds_in_all
    assert rounds_in_all == 1 + elastic_rounds  # one round without slack, then the elastic mode's own
    assert problem.penalised(res.x) == with_slack.penalised(alone.x)
    assert violation(problem.margins(problem.evaluate(res.x).K), relative=True) > 1e-3  # infeasible indeed


def test_the_over_stiff_plate_violates_the_band_before_optimisation(stiff_problem):
    problem, lay, _ = stiff_problem
    x0 = np.array([lay.plates[p].pad_modulus / SCALE for p in design_plates(lay)])
    m = problem.margins(problem.evaluate(x0).K)
    assert m["band"]["worst"] > 0.10
    assert m["band"]["where"]["x_m"] == pytest.approx(lay.sleeper(STIFF_SLEEPER).x, abs=0.16)


# ---- the study ------------------------------------------------------------------------------------------
def test_the_whole_study_finds_one_class_on_the_stiff_plate(stiff_evaluator):
    study = optimise(stiff_evaluator, "convex", Settings(band=0.10, max_classes=2, min_run=1), full_check=False)
    assert study.summary["feasible"]
    assert study.summary["objective_value"] < 0.01
    assert any(a.first_sleeper <= STIFF_SLEEPER <= a.last_sleeper for a in study.design.assignments) or \
        study.summary["objective_value"] < 0.005


def test_an_infeasible_problem_is_reported_with_the_binding_constraint(stiff_evaluator):
    # pads may only be 20-30 (kN/mm)/m: far softer than plain track needs, so the band cannot hold
    s = Settings(band=0.10, max_classes=1, min_run=1, grid_lo=20.0, grid_hi=30.0)
    study = optimise(stiff_evaluator, "convex", s, full_check=False, relax=False)
    summary = study.summary
    assert summary["feasible"] is False
    assert any(line.startswith("band") for line in summary["infeasible_report"]["binding"])
    assert summary["margins"]["band"]["margin"] < 0
    assert "tightest_feasible" not in summary and study.relaxed is None


def test_an_infeasible_problem_gets_the_tightest_band_it_can_meet(stiff_evaluator):
    """Same pads as above (20-30 (kN/mm)/m): the relaxed band is the smallest 0.5 % step at or above the
    relaxed design's own max deviation, that design meets it, and the ratio limit is never tightened."""
    s = Settings(band=0.10, max_classes=1, min_run=1, grid_lo=20.0, grid_hi=30.0)
    study = optimise(stiff_evaluator, "convex", s, full_check=False)
    t = study.summary["tightest_feasible"]
    assert t["feasible"] is True
    worst = t["margins"]["band"]["worst"]
    assert s.band < t["band"] and worst <= t["band"] < worst + 0.005 + 1e-12
    assert t["ratio_max"] >= s.ratio_max
    assert feasible(t["margins"])
    assert study.relaxed.summary["settings"]["band"] == t["band"]


def test_with_a_band_limit_the_tightest_limits_take_two_class_designs(stiff_evaluator, monkeypatch):
    """Minimising the max deviation under the smallest ratio gives the design at the relaxed limits itself
    (its band is its own max deviation rounded up): the search is the ratio's design and the band's, with
    no third design under both limits, and the relaxed design carries the band limit and meets it."""
    from padopt.optimise import run

    calls = []
    design = run.design_classes
    monkeypatch.setattr(run, "design_classes", lambda ev, st, *a, **k: calls.append(st.objective) or design(ev, st, *a, **k))
    s = Settings(band=0.10, max_classes=1, min_run=1, grid_lo=20.0, grid_hi=30.0)
    r = run.tightest_limits(stiff_evaluator, s, np.full(len(design_plates(stiff_evaluator.layout)), 25.0), "convex")
    assert calls == ["ratio", "maxdev"]
    assert r.feasible and r.settings.band is not None and r.settings.band > s.band
    assert feasible(r.design.problem.margins(r.design.problem.evaluate(r.design.values).K))


def test_the_study_s_shared_full_model_re_checks_as_a_model_of_the_binding_points_alone(stiff_problem):
    """One full model with every point of the problem as a node serves each re-check of a study: its
    margins at the binding points equal those of a model meshed for those points only, to the meshes'
    difference (1e-8), for two designs, and it is built once."""
    from padopt.optimise.run import StudyFullModel

    problem = stiff_problem[0]
    shared = StudyFullModel(problem)
    for x in (np.full(problem.n, 60.0), np.full(problem.n, 90.0)):
        alone, read = verification(problem, x), verification(problem, x, full_model=shared)
        for family, margin in alone.margins_full.items():
            assert read.margins_full[family]["worst"] == pytest.approx(margin["worst"], rel=1e-8)
    assert shared.model() is shared.model()


def test_the_full_model_built_beside_the_optimiser_is_the_model_built_in_turn(stiff_problem):
    """StudyFullModel.prefetch builds on a thread of its own: the model it hands over has the stiffness
    matrix of one built in the caller's thread, bit for bit, and is built once."""
    from padopt.optimise.run import StudyFullModel

    problem = stiff_problem[0]
    prefetched = StudyFullModel(problem).prefetch()
    in_turn = StudyFullModel(problem).model()
    k = problem.moduli(np.full(problem.n, 75.0))
    model = prefetched.model()
    assert model is prefetched.model() and prefetched.prefetch().model() is model
    assert abs(model.stiffness(k) - in_turn.stiffness(k)).max() == 0.0


def test_a_full_model_that_fails_to_build_beside_the_optimiser_raises_where_it_is_read(stiff_problem, monkeypatch):
    from padopt.optimise import run

    def broken(*args, **kwargs):
        raise MemoryError("full model: out of memory (test)")

    monkeypatch.setattr(run, "FullModel", broken)
    shared = run.StudyFullModel(stiff_problem[0]).prefetch()
    with pytest.raises(MemoryError, match="test"):
        shared.model()


def test_the_prefetched_full_model_serves_the_study_s_class_problems_only(stiff_problem, cn18_evaluator):
    from padopt.optimise.run import StudyFullModel

    problem, lay, _ = stiff_problem
    shared = StudyFullModel(problem)
    runs = discretise(lay, np.random.default_rng(3).uniform(60.0, 160.0, problem.n), 3, 1)
    assert shared.serves(class_problem(problem.evaluator, problem.settings, runs))
    assert not shared.serves(continuous_problem(cn18_evaluator, Settings()))


@pytest.mark.parametrize("method", ["convex", "casadi"])
def test_the_two_starts_side_by_side_give_the_design_of_one_after_the_other(stiff_evaluator, monkeypatch, method):
    """design_classes runs its second start (one class fewer, one placed freely) on a second thread (IPOPT's
    solves one at a time, methods.IPOPT_LOCK): the runs and values are those of the two starts run one after
    the other."""
    from padopt.optimise import run, search

    s = Settings(band=0.10, max_classes=2, min_run=1)
    x = np.full(len(design_plates(stiff_evaluator.layout)), 90.0)
    monkeypatch.setattr(search, "SEARCH_WORKERS", 2)  # on a second thread even on one core
    side_by_side = run.design_classes(stiff_evaluator, s, x, method, second_start=True)
    monkeypatch.setattr(search, "SEARCH_WORKERS", 1)
    in_turn = run.design_classes(stiff_evaluator, s, x, method, second_start=True)
    assert len(side_by_side.runs) == len(in_turn.runs)
    assert [(r.kind, r.first_sleeper, r.last_sleeper) for r in side_by_side.runs] == \
        [(r.kind, r.first_sleeper, r.last_sleeper) for r in in_turn.runs]
    assert np.array_equal(side_by_side.values, in_turn.values)


def test_the_workflow_writes_every_file_of_the_design_and_the_relaxed_design(tmp_path, stiff_layout):
    s = Settings(band=0.10, max_classes=1, min_run=1, grid_lo=20.0, grid_hi=30.0)
    study = optimise_to_folder(stiff_layout[0], "convex", s, tmp_path, full_check=False)
    for folder in (tmp_path, tmp_path / "relaxed"):
        assert {p.name for p in folder.iterdir()} >= {"design.json", "summary.json", "pad_table.csv", "profiles.png"}
    assert json.loads((tmp_path / "summary.json").read_text())["objective_value"] == study.summary["objective_value"]
    assert json.loads((tmp_path / "relaxed" / "summary.json").read_text())["band"] == \
        study.summary["tightest_feasible"]["band"]


def test_optimise_cli_writes_a_design_usable_elsewhere(tmp_path, stiff_layout):
    lay, _ = stiff_layout
    path = tmp_path / "stiff.toml"
    path.write_text(layout_to_toml(lay))
    out = tmp_path / "opt"
    res = subprocess.run([sys.executable, "-m", "padopt.cli", "optimise", str(path), "--method", "convex",
                          "--max-classes", "2", "--min-run", "1", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""  # --quiet: no progress line
    s = json.loads((out / "summary.json").read_text())
    for key in ("method", "objective", "feasible", "margins", "iterations", "evaluations", "wall_s",
                "max_deviation_from_plain_pct", "classes_by_row", "classes_by_value", "full_check"):
        assert key in s
    assert s["full_check"]["max_rel_difference_reduced_vs_full"] < 0.005
    assert (out / "pad_table.csv").exists() and (out / "profiles.png").exists()
    assert "reference_designs" in s and "original" in s["reference_designs"]
    res = subprocess.run([sys.executable, "-m", "padopt.cli", "compare", str(out / "design.json"), "--layout",
                          str(path), "--json"], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr


def test_the_report_names_the_worst_point_and_explains_its_terms(stiff_evaluator):
    from padopt.io.reports import format_study
    from padopt.workflows.optimise import reference_designs

    study = optimise(stiff_evaluator, "convex", Settings(band=0.10, max_classes=2, min_run=1), full_check=False, relax=False)
    summary = {**study.summary, "reference_designs": reference_designs(stiff_evaluator), "layout": {"name": "stiff"}}
    text = format_study(summary, "out")
    w = summary["margins"]["band"]["where"]
    route = {"main": "main line", "diverging": "diverging line"}[w["route"]]
    assert f"deviation {w['deviation_pct']:+.2f} % at {route}, {w['rail']} rail, x = {w['x_m']:.2f} m" in text
    assert f"{summary['max_deviation_from_plain_pct']:.2f}" in text  # the deviation in %, as the limit
    assert "maxdev" not in text and "Terms: deviation = stiffness / ordinary-track stiffness - 1" in text
    assert ("does NOT meet the limits" in text) is (not summary["feasible"])


def test_bad_optimise_settings_exit_2(tmp_path):
    res = subprocess.run([sys.executable, "-m", "padopt.cli", "optimise", "plain", "--method", "convex",
                          "--band", "-1", "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "--band" in res.stderr and "Traceback" not in res.stderr


def test_the_progress_callback_hears_every_stage(stiff_evaluator):
    heard = []
    optimise(stiff_evaluator, "convex", Settings(band=0.10, max_classes=2, min_run=1), full_check=False, progress=heard.append)
    stages = ("continuous problem", "segmenting", "class values", "grid", "done")
    assert all(any(stage in line for line in heard) for stage in stages)


# ---- the local search -------------------------------------------------------------------------------
def _segmented(evaluator, settings, scale, seed=None):
    """Runs and grid values of an exact segmentation of scaled (optionally randomly perturbed) default pads."""
    lay = evaluator.layout
    x_plates = default_moduli(lay)[design_plates(lay)] / SCALE * scale
    if seed is not None:
        x_plates = np.clip(x_plates * np.random.default_rng(seed).uniform(0.6, 1.0, len(x_plates)), 20, 200)
    runs = tuple(discretise(lay, x_plates, settings.max_classes, settings.min_run))
    return ClassValues(runs, np.round(np.array([r.value for r in runs]) / 2.0) * 2.0, {}, 0)


def _assert_manufacturable(lay, runs, min_run):
    plates, kinds = design_plates(lay), lay.plate_kinds()
    for run in runs:
        assert run.last_sleeper - run.first_sleeper + 1 >= min_run
        assert {kinds[int(plates[c])] for c in run.columns} == {run.kind}
        assert {lay.plates[int(plates[c])].sleeper for c in run.columns} == \
            set(range(run.first_sleeper, run.last_sleeper + 1))
    for i, a in enumerate(runs):
        for b in runs[i + 1:]:
            assert a.kind != b.kind or a.last_sleeper < b.first_sleeper or b.last_sleeper < a.first_sleeper


def test_range_search_never_worsens_and_keeps_runs_manufacturable(cn18_evaluator):
    """From an exact segmentation of a perturbed continuous design: a penalised objective no worse than the
    start, every run of at least min_run sleepers inside one plate kind, no two runs of a kind
    overlapping, values on the grid; the reported merit is the class problem's penalised objective."""
    s = Settings(band=0.10, max_classes=4, min_run=3)
    start = _segmented(cn18_evaluator, s, 1.0, seed=1)
    before = class_problem(cn18_evaluator, s, start.runs).penalised(start.values)
    found = search_runs(cn18_evaluator, s, start.runs, start.values, max_evaluations=150)
    after = class_problem(cn18_evaluator, s, found.runs).penalised(found.values)
    assert after <= before + 1e-12 and after == pytest.approx(found.merit, rel=1e-12)
    _assert_manufacturable(cn18_evaluator.layout, found.runs, s.min_run)
    assert np.allclose(found.values, np.round(found.values / 2.0) * 2.0)


def test_penalised_many_gives_each_penalised_value_in_order_whatever_the_threads(stiff_problem):
    problem = stiff_problem[0]
    xs = [_x_and_direction(problem.n, seed=s)[0] for s in range(5)]
    one_by_one = [problem.penalised(x) for x in xs]
    assert problem.penalised_many(xs, workers=1) == one_by_one
    assert problem.penalised_many(xs, workers=3) == one_by_one


def test_each_calling_thread_keeps_its_own_evaluation_threads(stiff_problem, monkeypatch):
    # the threads of penalised_many remember the evaluator's last state (RowCondensation): they are kept
    # from call to call, and a search on another thread gets threads of its own
    import threading
    from concurrent.futures import ThreadPoolExecutor

    problem = stiff_problem[0]
    xs = [_x_and_direction(problem.n, seed=s)[0] for s in range(6)]
    seen = []
    evaluate = problem.evaluator.evaluate

    def noted(*args, **kwargs):
        seen.append(threading.current_thread())
        return evaluate(*args, **kwargs)

    monkeypatch.setattr(problem.evaluator, "evaluate", noted)

    def threads_of_one_call():
        seen.clear()
        problem.penalised_many(xs, workers=2)
        return set(seen)

    first, again = threads_of_one_call(), threads_of_one_call()
    with ThreadPoolExecutor(1) as other:
        elsewhere = other.submit(threads_of_one_call).result()
    assert again <= first  # no new threads (under load one thread may take every state of a call)
    assert not elsewhere & (first | again)


def test_a_relocation_finds_the_same_candidate_with_one_or_several_threads(cn18_evaluator, monkeypatch):
    import padopt.optimise.search as search
    s = Settings(band=0.10, max_classes=4, min_run=3)
    start = _segmented(cn18_evaluator, s, 1.0, seed=1)
    x_plates = np.full(len(design_plates(cn18_evaluator.layout)), 60.0)
    placements = search_runs(cn18_evaluator, s, start.runs, start.values, max_evaluations=1).runs
    found = {}
    for workers in (1, 2):
        monkeypatch.setattr(search, "SEARCH_WORKERS", workers)
        srch = search._Search(cn18_evaluator, s, x_plates, 100)
        where = {(seq.kind, n): (q, i) for q, seq in enumerate(srch.sequences) for i, n in enumerate(seq.sleepers)}
        ps = tuple(Placement(*where[(r.kind, r.first_sleeper)], where[(r.kind, r.last_sleeper)][1]) for r in placements)
        c = search.Candidate(srch.merit(ps, start.values), ps, start.values)
        found[workers] = (srch.best_relocation(ps, start.values, 0, srch.binding_x(c)), srch.evaluations)
    (one, n_one), (two, n_two) = found[1], found[2]
    assert n_one == n_two > 10  # a batch of candidates was scored
    assert one.merit == two.merit and one.placements == two.placements and np.array_equal(one.values, two.values)


def test_a_free_run_is_placed_only_where_it_helps_and_otherwise_left_out(cn18_evaluator):
    # Warm start with one unplaced class: at most one run more than given, never a worse penalised
    # objective, and every returned run a real placed run (min_run sleepers, one kind).
    s = Settings(band=0.10, max_classes=3, min_run=3)
    start = _segmented(cn18_evaluator, replace(s, max_classes=2), 0.8)
    before = class_problem(cn18_evaluator, s, start.runs).penalised(start.values)
    found = search_runs(cn18_evaluator, s, start.runs, start.values, max_evaluations=200, free_runs=1)
    assert len(start.runs) <= len(found.runs) <= len(start.runs) + 1 and len(found.values) == len(found.runs)
    assert class_problem(cn18_evaluator, s, found.runs).penalised(found.values) <= before + 1e-12
    _assert_manufacturable(cn18_evaluator.layout, found.runs, s.min_run)


def test_a_warm_search_with_the_first_searchs_merits_takes_the_same_path_and_evaluates_less(cn18_evaluator,
                                                                                             monkeypatch):
    # The second start's pattern: a search, then a search with one free class from where it ended. With the
    # first search's merits shared, the second finds the same runs, values and merit, and evaluates fewer
    # plate vectors (it starts in the neighbourhood the first search has just scored).
    s = Settings(band=0.10, max_classes=3, min_run=3)
    start = _segmented(cn18_evaluator, replace(s, max_classes=2), 0.8)
    evaluated = []
    real = Problem.penalised_many
    monkeypatch.setattr(Problem, "penalised_many", lambda self, xs, workers=1: evaluated.append(len(xs)) or
                        real(self, xs, workers))

    def both(cache):
        first = search_runs(cn18_evaluator, replace(s, max_classes=2), start.runs, start.values,
                            max_evaluations=120, merit_cache=cache)
        evaluated.clear()
        warm = search_runs(cn18_evaluator, s, first.runs, first.values, max_evaluations=120, free_runs=1,
                           merit_cache=cache)
        return warm, sum(evaluated)

    alone, n_alone = both(None)
    cache = MeritCache(cn18_evaluator, s)
    shared, n_shared = both(cache)
    assert shared.runs == alone.runs and np.array_equal(shared.values, alone.values)
    assert shared.merit == alone.merit
    assert n_shared < n_alone
    assert {len(key) for key in cache.merits} == {16}  # a digest a vector, not its 2.5 kB


def test_a_plate_vectors_key_is_its_value_to_the_last_bit():
    x = np.linspace(20.0, 200.0, 309)
    key = plate_vector_key(x)
    assert plate_vector_key(x.copy()) == key
    assert plate_vector_key(np.repeat(x, 2)[::2]) == key  # a strided view of the same values
    one_ulp = x.copy()
    one_ulp[100] = np.nextafter(one_ulp[100], np.inf)
    assert plate_vector_key(one_ulp) != key


def test_a_merit_cache_refuses_another_posing(cn18_evaluator):
    # the merit depends on the band, the ratio limit and the objective (not on the class count)
    cache = MeritCache(cn18_evaluator, Settings(band=0.10))
    assert cache.serves(cn18_evaluator, Settings(band=0.10, max_classes=2))
    start = _segmented(cn18_evaluator, Settings(band=0.10, max_classes=2), 0.8)
    with pytest.raises(ValueError, match="another evaluator or posing"):
        search_runs(cn18_evaluator, Settings(band=0.12), start.runs, start.values, max_evaluations=5,
                    merit_cache=cache)


def test_merged_runs_spans_both_runs_and_frees_the_other():
    state = (Placement(0, 2, 5), Placement(0, 9, 12), Placement(1, 0, 4))
    assert merged_runs(state, 0, 1) == (Placement(0, 2, 12), UNPLACED, Placement(1, 0, 4))
    assert merged_runs(state, 1, 0) == (UNPLACED, Placement(0, 2, 12), Placement(1, 0, 4))


def test_merged_runs_refuses_other_kinds_itself_and_covering_a_third_run():
    state = (Placement(0, 2, 5), Placement(0, 20, 24), Placement(0, 9, 12), Placement(1, 0, 4))
    assert merged_runs(state, 0, 3) is None  # different plate kinds (sequences)
    assert merged_runs(state, 0, 0) is None
    assert merged_runs(state, 0, 1) is None  # 2..24 would cover run 2 (9..12)
    assert merged_runs(state, 0, 2) == (Placement(0, 2, 12), Placement(0, 20, 24), UNPLACED, Placement(1, 0, 4))


# ---- relaxation and verification ------------------------------------------------------------------------
def test_rounded_limits_are_the_next_steps_at_or_above_the_design_and_never_tighter(cn18_evaluator):
    plates = design_plates(cn18_evaluator.layout)
    x = cn18_evaluator.k0[plates] / SCALE
    problem = Problem(cn18_evaluator, Settings(band=10.0, ratio_max=10.0))
    m = problem.margins(problem.evaluate(x).K)
    limits = rounded_limits(problem, x, Settings(band=0.01, ratio_max=1.01))
    assert m["band"]["worst"] <= limits.band < m["band"]["worst"] + 0.005
    assert round(limits.band / 0.005, 9) == round(limits.band / 0.005)
    worst_ratio = max(m["variation"]["worst"], m["inner_to_stock"]["worst"])
    assert worst_ratio <= limits.ratio_max < worst_ratio + 0.01
    assert rounded_limits(problem, x, Settings(band=5.0, ratio_max=5.0)) == type(limits)(5.0, 5.0)


def test_limits_the_full_model_misses_are_loosened_one_step_and_the_others_kept(cn18_evaluator):
    # The original cn18 design at a band 0.1 % tighter than its full-model max deviation: the full re-check
    # fails on the band only, so the band is loosened by one 0.5 % step and the (loose) ratio is kept.
    plates = design_plates(cn18_evaluator.layout)
    x = cn18_evaluator.k0[plates] / SCALE
    loose = Settings(band=10.0, ratio_max=10.0)
    worst_full = verification(Problem(cn18_evaluator, loose), x).margins_full["band"]["worst"]
    tight = replace(loose, band=worst_full - 0.001)
    confirmed = confirm_limits_with_full_model(Problem(cn18_evaluator, tight), x, tight)
    assert confirmed.steps == 1 and confirmed.check.feasible_full
    assert confirmed.settings.band == pytest.approx(tight.band + 0.005) and confirmed.settings.ratio_max == 10.0


# ---- the default posing: no band limit, the deviation minimised under the ratio limit (issue 14) ------------
def test_by_default_there_is_no_band_limit_and_its_rows_never_bind(stiff_evaluator):
    problem = Problem(stiff_evaluator, Settings())
    K = problem.evaluate(problem.evaluator.k0 / SCALE if problem.n == len(problem.evaluator.k0) else
                         np.full(problem.n, 66.0)).K
    band = problem.margins(K)["band"]
    assert Settings().band is None and band["limit"] == NEVER_BINDS and not misses(band)


def test_without_a_band_the_study_minimises_the_deviation_and_meets_the_ratio(stiff_evaluator):
    """The same one-stiff-pad track as above: with no band limit the study still finds the plain pad (the
    smallest max deviation, as with a band), and it is feasible because only the ratio limits it."""
    study = optimise(stiff_evaluator, "convex", Settings(max_classes=2, min_run=1), full_check=False)
    s = study.summary
    assert s["settings"]["band"] is None and s["feasible"] and study.relaxed is None
    assert s["objective_value"] == pytest.approx(s["margins"]["band"]["worst"]) and s["objective_value"] < 0.01


def test_without_a_band_an_unreachable_ratio_is_relaxed_and_the_band_stays_free(stiff_evaluator):
    """Pads only 20-30 (kN/mm)/m and a ratio limit of 1.0001 that no pad can meet: the relaxation loosens the
    ratio alone; the relaxed design states no band and meets its ratio."""
    s = Settings(max_classes=1, min_run=1, grid_lo=20.0, grid_hi=30.0, ratio_max=1.0001)
    study = optimise(stiff_evaluator, "convex", s, full_check=False)
    t = study.summary["tightest_feasible"]
    assert t["band"] is None and t["ratio_max"] > s.ratio_max and t["feasible"]
    assert study.relaxed.summary["settings"]["band"] is None


# ---- the linearised rows of a working set -----------------------------------------------------------------
def test_the_linearised_violation_is_the_least_uniform_shortfall_within_the_bounds():
    """Rows 1 + d <= s and 0.5 - d <= s: the least s is min over the bounds of max(1 + d, 0.5 - d), 1 at
    d = 0 for 0 <= d <= 2, and 0.75 at d = -0.25 where d may be negative."""
    from padopt.optimise.methods import linearised_violation

    J = np.array([[1.0], [-1.0]])
    g = np.array([1.0, 0.5])
    assert linearised_violation(g, J, np.array([True, True]), np.array([0.0]), np.array([2.0])) == pytest.approx(1.0)
    # without the lower bound the two rows meet at d = -0.25, short by 0.75 each
    assert linearised_violation(g, J, np.array([True, True]), np.array([-5.0]), np.array([2.0])) == pytest.approx(0.75)
    # rows that a step within the bounds meets: no shortfall
    assert linearised_violation(np.array([1.0]), np.array([[-1.0]]), np.array([True]), np.array([-2.0]),
                                np.array([2.0])) == pytest.approx(0.0, abs=1e-12)
    # a row without relaxation that no step within the bounds meets
    assert linearised_violation(np.array([3.0]), np.array([[-1.0]]), np.array([False]), np.array([-2.0]),
                                np.array([2.0])) == np.inf


def test_a_round_whose_linearised_rows_cannot_be_met_hands_over_to_the_elastic_mode_before_slsqp(cn18_evaluator,
                                                                                                 monkeypatch):
    """cn18 per plate kind and sleeper at band 0.03 and ratio 1.10 (limits no design meets): the second
    working set, linearised at its start, cannot be met within the bounds, so the attempt without slack ends
    there (one SLSQP run), and the elastic mode's result is the one it reaches alone from the same start."""
    import padopt.optimise.methods as methods
    from padopt.optimise.classes import continuous_problem, continuous_start

    s = Settings(band=0.03, ratio_max=1.10, continuous_variables="sleeper")
    problem = continuous_problem(cn18_evaluator, s)
    x0 = continuous_start(cn18_evaluator, s)
    runs = []
    real = methods.minimize
    monkeypatch.setattr(methods, "minimize", lambda *a, **k: runs.append(real(*a, **k)) or runs[-1])
    with methods.one_blas_thread(methods.NUMPY_BLAS):
        hard = methods._working_set_slsqp(problem, x0, False, 100, methods.WORKING_FTOL, None)
    assert len(runs) == 1 and "cannot be met within the bounds" in hard.message
    res = METHODS["scipy"](problem, x0)
    assert res.message.startswith("elastic")
    alone = continuous_problem(cn18_evaluator, s)
    with methods.one_blas_thread(methods.NUMPY_BLAS):
        elastic = methods._working_set_slsqp(alone, x0, True, 100, methods.WORKING_FTOL, None)
    assert problem.penalised(res.x) == alone.penalised(elastic.x)
