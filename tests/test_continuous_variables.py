"""The continuous stage's variables (Settings.continuous_variables, assumption O4): one pad per plate kind
and sleeper, the freedom of the class designs, or one per design plate; both the same physics."""
import subprocess
import sys

import numpy as np
import pytest
from taylor import assert_taylor

from padopt.design.model import design_plates
from padopt.errors import InputError
from padopt.fe.evaluator import Evaluator
from padopt.optimise.classes import (
    continuous_problem,
    continuous_start,
    design_plate_values,
    discretise,
    sleeper_groups,
)
from padopt.optimise.methods import METHODS
from padopt.optimise.problem import Problem, Regularisation, Settings
from padopt.optimise.run import continuous_stage, for_method

SLEEPER, PLATE = Settings(continuous_variables="sleeper"), Settings()


@pytest.fixture(scope="module")
def stiff_evaluator(one_stiff_pad):
    return Evaluator(one_stiff_pad[0])


@pytest.fixture(scope="module")
def both(cn18_evaluator):
    """(the continuous problem per plate kind and sleeper, the one per design plate) on cn18."""
    return continuous_problem(cn18_evaluator, SLEEPER), continuous_problem(cn18_evaluator, PLATE)


def _sleeper_point(problem, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(40.0, 180.0, problem.n)


def test_every_design_plate_is_in_one_group_of_one_plate_kind_on_one_sleeper(cn18_evaluator):
    lay = cn18_evaluator.layout
    plates, kinds = design_plates(lay), lay.plate_kinds()
    groups, names = sleeper_groups(lay, plates)
    assert groups.shape == (309, 164) and len(names) == 164
    assert np.array_equal(np.asarray(groups.sum(axis=1)).ravel(), np.ones(len(plates)))
    for g in range(groups.shape[1]):
        members = plates[groups[:, g].nonzero()[0]]
        assert len({kinds[j] for j in members}) == 1 and len({lay.plates[j].sleeper for j in members}) == 1


def test_a_problem_built_without_a_method_has_one_pad_per_design_plate(both, cn18_evaluator):
    sleeper, plate = both
    assert Settings().continuous_variables is None
    assert continuous_problem(cn18_evaluator, Settings()).n == plate.n == 309 and sleeper.n == 164


@pytest.mark.parametrize("method, variables", [("scipy", "sleeper"), ("casadi", "plate"), ("convex", "plate")])
def test_each_method_takes_its_own_variables_where_the_settings_name_none(method, variables):
    assert for_method(Settings(), method).continuous_variables == variables
    for named in ("plate", "sleeper"):
        assert for_method(Settings(continuous_variables=named), method).continuous_variables == named


def test_scipys_continuous_stage_has_one_pad_per_plate_kind_and_sleeper(stiff_evaluator):
    stage = continuous_stage(stiff_evaluator, Settings(band=0.10), "scipy")
    groups, _ = sleeper_groups(stiff_evaluator.layout, design_plates(stiff_evaluator.layout))
    assert stage.problem.n == groups.shape[1] < groups.shape[0]
    assert np.array_equal(stage.x_plates, groups @ stage.result.x)


def test_a_sleeper_pad_gives_each_of_its_plates_the_same_stiffness_as_the_plate_problem(both):
    """The same pads, bit for bit the same moduli, so the same stiffness at every point."""
    sleeper, plate = both
    x = _sleeper_point(sleeper, 1)
    x_plates = design_plate_values(sleeper, x)
    assert np.array_equal(sleeper.moduli(x), plate.moduli(x_plates))
    assert np.array_equal(sleeper.evaluate(x).K, plate.evaluate(x_plates).K)


def test_the_sleeper_gradient_is_the_plate_gradient_summed_over_each_groups_plates(both, cn18_evaluator):
    """The chain rule through the groups: dK/dx_g = sum of dK/dx_j over the plates j of group g."""
    sleeper, plate = both
    x = _sleeper_point(sleeper, 2)
    groups, _ = sleeper_groups(cn18_evaluator.layout, design_plates(cn18_evaluator.layout))
    J_sleeper = sleeper.evaluate(x, gradient=True, sparse=True, kept_only=False).dK
    J_plate = plate.evaluate(design_plate_values(sleeper, x), gradient=True, sparse=True, kept_only=False).dK
    expected = (J_plate @ groups).toarray()
    assert np.max(np.abs(J_sleeper.toarray() - expected)) <= 1e-13 * np.max(np.abs(expected))


def test_the_sleeper_gradient_passes_the_taylor_test(both):
    sleeper = both[0]
    x = _sleeper_point(sleeper, 3)
    d = np.random.default_rng(4).uniform(-1.0, 1.0, sleeper.n)
    dK = sleeper.evaluate(x, gradient=True, sparse=True, kept_only=False).dK
    assert_taylor(lambda z: sleeper.evaluate(z).K, x, d, dK @ d, h0=1.0)


def test_the_sleeper_regularisation_is_the_plate_regularisation_of_the_same_pads(both):
    """Every plate pulled alike: the gradient is the plate gradient summed over each group, and the value
    the plates' own up to one constant (the plates of a group differ a little in length, so in their
    reference pad: the constant is the spread that no common pad can pull away, 1.0e-10 on cn18)."""
    sleeper, plate = both
    groups = sleeper.class_map.matrix[design_plates(sleeper.layout)]
    gaps = []
    for seed in (5, 6):
        x = _sleeper_point(sleeper, seed)
        value, gradient = sleeper.regularisation_term(x)
        value_p, gradient_p = plate.regularisation_term(design_plate_values(sleeper, x))
        assert np.allclose(gradient, groups.T @ gradient_p, rtol=1e-12, atol=0.0)
        gaps.append(value_p - value)
    assert gaps[0] >= 0.0 and gaps[0] == pytest.approx(gaps[1], rel=1e-6, abs=1e-16)


def test_a_regularisation_with_unequal_shares_passes_the_taylor_test(cn18_evaluator):
    base = continuous_problem(cn18_evaluator, SLEEPER)
    rng = np.random.default_rng(6)
    share = rng.uniform(0.5, 4.0, base.n)
    reg = Regularisation(0.01, rng.uniform(60.0, 140.0, base.n), share / share.sum())
    problem = Problem(base.evaluator, base.settings, base.class_map, reg)
    x, d = _sleeper_point(problem, 7), rng.uniform(-1.0, 1.0, problem.n)
    assert_taylor(lambda z: problem.regularisation_term(z)[0], x, d, problem.regularisation_term(x)[1] @ d, h0=0.5)


def test_the_start_is_each_groups_mean_of_the_layouts_own_pads(both, cn18_evaluator):
    x_plates = continuous_start(cn18_evaluator, PLATE)
    x = continuous_start(cn18_evaluator, SLEEPER)
    groups, _ = sleeper_groups(cn18_evaluator.layout, design_plates(cn18_evaluator.layout))
    size = np.asarray(groups.sum(axis=0)).ravel()
    assert np.allclose(x * size, groups.T @ x_plates, rtol=1e-14, atol=0.0)


def test_the_three_methods_reach_one_continuous_optimum_and_one_segmentation_per_sleeper(cn18_evaluator):
    """SciPy, IPOPT and the convex method on the default posing: the objective within the convex method's
    stopping tolerance (1e-3 of the merit; on cn18 0.0469496, 0.0469497, 0.0469520) and the same class runs
    (per design plate the convex method's runs differ from the others')."""
    values, runs = {}, {}
    for method in ("scipy", "casadi", "convex"):
        problem = continuous_problem(cn18_evaluator, SLEEPER)
        x = METHODS[method](problem, continuous_start(cn18_evaluator, SLEEPER)).x
        values[method] = problem.objective_value(problem.evaluate(x).K) + problem.regularisation_term(x)[0]
        runs[method] = [(r.kind, r.first_sleeper, r.last_sleeper)
                        for r in discretise(cn18_evaluator.layout, design_plate_values(problem, x), 6, 3)]
    assert values["scipy"] == pytest.approx(values["casadi"], rel=1e-5)
    assert values["convex"] == pytest.approx(values["casadi"], rel=1e-3)
    assert runs["scipy"] == runs["casadi"] == runs["convex"]


def test_unknown_continuous_variables_are_refused_naming_the_option():
    with pytest.raises(InputError, match="continuous-variables"):
        Settings(continuous_variables="rails")


def test_the_cli_refuses_unknown_continuous_variables_with_exit_2(tmp_path):
    res = subprocess.run([sys.executable, "-m", "padopt.cli", "optimise", "--layout", "cn18", "--method", "convex",
                          "--continuous-variables", "rails", "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "continuous-variables" in res.stderr and "Traceback" not in res.stderr
