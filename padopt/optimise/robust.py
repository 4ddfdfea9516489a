"""Robust class values: a design that stays within its limits under its pads' tolerance and the support's
scatter, by scenario approximation (issue 17).

The nominal optimum sits on its limits (the ratio binds), so about half of the pads actually laid miss them.
Here the class ranges of a design stay as they are and its class values move to minimise the robust merit

    q(maxdev) + PENALTY * max(0, q(ratio) - ratio_max) [+ PENALTY * max(0, q(maxdev) - band)]

over S training scenarios, q the `quantile` (0.95) over the scenarios of each design quantity, maxdev the
largest |K / K_plain - 1| and ratio the worse of the largest variation ratio and the largest inner/stock
ratio: the nominal optimiser's merit (objective plus ten times the violation, padopt.optimise.problem) with
every quantity replaced by its quantile. A scenario is a sample of the study model
(padopt.design.scatter.ScatterModel): a factor on every pad, a ballast field and hanging sleepers, each put on
the nominal evaluator as a view (Evaluator.with_support, no rebuild). The quantile of a finite sample is not
smooth, and there are at most a few classes: Nelder-Mead from the nominal values, then the grid (a
coordinate search over one grid step). The check draws fresh samples (another seed) and evaluates the nominal
and the robust design on the same ones: the quantile of the max deviation and the probability that a limit is
missed. Units: pad moduli in (kN/mm)/m (x), SI inside.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from padopt.design.model import Design
from padopt.design.scatter import (
    ScatterModel,
    dimensions,
    drivers,
    pad_factors,
    pad_groups,
    pad_offsets,
    pad_tolerances,
    sample_support,
    scenarios,
    support_moduli,
)
from padopt.errors import InputError
from padopt.fe.evaluator import Evaluator
from padopt.layout.model import Layout
from padopt.optimise.classes import Run, class_problem, class_run, to_design
from padopt.optimise.problem import PENALTY, SCALE, Problem, Settings

CHECK_SEED_OFFSET = 1_000_003  # the check's samples: the model's seed plus this, never the training ones


@dataclass(frozen=True, eq=False)
class Sample:
    """One scenario: the evaluator on its support and the factor on every plate's pad modulus."""

    evaluator: Evaluator
    pad_factors: np.ndarray


@dataclass(frozen=True)
class SampleStatistics:
    """A design over samples: the quantile of its max deviation (%) and of its worse ratio, and the share of
    samples that miss each limit (band only with a band limit)."""

    quantile: float
    max_deviation_pct: float
    ratio: float
    mean_max_deviation_pct: float
    probability_missed: dict


@dataclass(frozen=True, eq=False)
class RobustResult:
    design: Design
    values: np.ndarray  # (kN/mm)/m, one per class
    nominal_values: np.ndarray
    train: dict  # {"nominal": SampleStatistics, "robust": SampleStatistics} on the training scenarios
    check: dict  # the same on fresh samples
    evaluations: int
    wall_s: float


def runs_of(design: Design, layout: Layout) -> list[Run]:
    """The class runs of a one-kind-per-assignment design (the optimiser's own designs) on `layout`, each with
    its plates as positions in design_plates(layout)."""
    values = {c.id: c.pad_modulus / SCALE for c in design.classes}
    runs = []
    for a in design.assignments:
        if len(a.kinds) != 1:
            raise InputError("a robust design needs one plate kind per assignment (an optimised design)",
                             entry=f"assignment {a.class_id}")
        runs.append(class_run(layout, a.kinds[0], a.first_sleeper, a.last_sleeper, values[a.class_id]))
    return runs


def draw_samples(evaluator: Evaluator, design: Design, model: ScatterModel, n: int, seed: int) -> list[Sample]:
    """n samples of `model` with `seed` (each from (seed, i) alone, as in a study) for the pads of `design`;
    scenarios (ballast levels, hanging sets) in turn."""
    if n < 1:
        raise InputError(f"needs at least one sample, got {n}", entry="samples")
    lay = evaluator.layout
    sampling = replace(model.sampling, samples=n, seed=seed)
    dims = dimensions(model, lay, [design])
    tolerances, groups = pad_tolerances(design, lay, model.pads), pad_groups(design, lay)
    cases = scenarios(model)
    out = []
    for i in range(n):
        u = drivers(sampling, dims, i)
        support = sample_support(model, cases[i % len(cases)], u, lay)
        view = evaluator
        if not support.nominal:
            ballast, young = support_moduli(lay, support)
            view = evaluator.with_support(ballast, young)
        out.append(Sample(view, pad_factors(pad_offsets(u["pads"], model.pads), tolerances, groups, model.pads.per)))
    return out


def sample_quantities(problem: Problem, x, samples: list[Sample]) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: the max deviation (fraction) and the worse of the largest variation and inner/stock ratios
    of class values x ((kN/mm)/m)."""
    moduli = problem.moduli(x)
    dev, ratio = np.empty(len(samples)), np.empty(len(samples))
    for i, s in enumerate(samples):
        K = s.evaluator.evaluate(moduli * s.pad_factors, problem.points)
        m = problem.margins(K)
        dev[i] = m["band"]["worst"]
        ratio[i] = max(m["variation"]["worst"], m["inner_to_stock"]["worst"])
    return dev, ratio


def robust_merit(dev: np.ndarray, ratio: np.ndarray, settings: Settings, quantile: float) -> float:
    """q(maxdev) + PENALTY * the quantiles' excess over the limits (see the module docstring)."""
    q_dev, q_ratio = np.quantile(dev, quantile), np.quantile(ratio, quantile)
    excess = max(0.0, q_ratio - settings.ratio_max)
    if settings.band is not None:
        excess = max(excess, q_dev - settings.band)
    return float(q_dev + PENALTY * excess)


def statistics(dev: np.ndarray, ratio: np.ndarray, settings: Settings, quantile: float) -> SampleStatistics:
    """The quantiles and the probabilities of missing each limit over the samples."""
    missed = {"ratio": float(np.mean(ratio > settings.ratio_max))}
    any_missed = ratio > settings.ratio_max
    if settings.band is not None:
        missed["band"] = float(np.mean(dev > settings.band))
        any_missed = any_missed | (dev > settings.band)
    missed["any"] = float(np.mean(any_missed))
    return SampleStatistics(quantile, float(np.quantile(dev, quantile) * 100), float(np.quantile(ratio, quantile)),
                            float(np.mean(dev) * 100), missed)


def _grid_search(merit, x: np.ndarray, settings: Settings, sweeps: int = 3) -> np.ndarray:
    """Values on the grid, then one grid step up or down per class while the merit falls (at most `sweeps`)."""
    step, lo, hi = settings.grid_step, settings.grid_lo, settings.grid_hi
    x = np.clip(np.round(x / step) * step, lo, hi)
    best = merit(x)
    for _ in range(sweeps):
        improved = False
        for j in range(len(x)):
            for d in (-step, step):
                y = x.copy()
                y[j] = np.clip(y[j] + d, lo, hi)
                f = merit(y)
                if f < best - 1e-12:
                    x, best, improved = y, f, True
        if not improved:
            break
    return x


def remembered_quantities(problem: Problem, samples: list[Sample]):
    """sample_quantities(problem, x, samples) as a function of x that evaluates each x once (the searches
    revisit points: Nelder-Mead its start, the grid search the neighbours of an unchanged point); its
    `seen` dict holds every x evaluated (bytes of the float array)."""
    seen: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def quantities(x):
        key = np.asarray(x, float).tobytes()
        if key not in seen:
            seen[key] = sample_quantities(problem, x, samples)
        return seen[key]

    quantities.seen = seen
    return quantities


def robust_values(problem: Problem, x0, samples: list[Sample], settings: Settings, quantile: float,
                  max_evaluations: int = 300, quantities=None) -> tuple[np.ndarray, int]:
    """The class values ((kN/mm)/m, on the grid) that minimise the robust merit over `samples`, from x0;
    and the number of distinct class-value sets evaluated. quantities: a remembered_quantities of the same
    problem and samples to share (default: a new one)."""
    quantities = quantities or remembered_quantities(problem, samples)

    def merit(x):
        return robust_merit(*quantities(np.clip(np.asarray(x, float), settings.grid_lo, settings.grid_hi)),
                            settings, quantile)

    x0 = np.asarray(x0, float)
    simplex = np.vstack([x0] + [x0 + np.eye(len(x0))[j] * 4 * settings.grid_step for j in range(len(x0))])
    res = minimize(merit, x0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "maxfev": max_evaluations, "xatol": settings.grid_step / 4,
                            "fatol": 1e-5})
    start = merit(x0)
    x = _grid_search(merit, res.x if res.fun < start else x0, settings)
    return (x if merit(x) <= start else x0), len(quantities.seen)  # never worse than where it started


def robust_design(evaluator: Evaluator, design: Design, settings: Settings, model: ScatterModel,
                  train_samples: int = 40, check_samples: int = 200, quantile: float = 0.95,
                  progress=None) -> RobustResult:
    """Robust class values for the class ranges of `design` (an optimised design, one plate kind per class)
    under the scatter `model`, trained on `train_samples` scenarios and checked on `check_samples` fresh
    ones (module docstring)."""
    if not 0.5 <= quantile < 1.0:
        raise InputError(f"must lie in [0.5, 1), got {quantile}", entry="quantile")
    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    runs = runs_of(design, evaluator.layout)
    problem = class_problem(evaluator, settings, runs)
    x_nominal = np.array([r.value for r in runs])
    train = draw_samples(evaluator, design, model, train_samples, model.sampling.seed)
    say(f"robust: {len(runs)} class values over {train_samples} scenarios, the {quantile:.0%} quantile")
    quantities = remembered_quantities(problem, train)
    x, evaluations = robust_values(problem, x_nominal, train, settings, quantile, quantities=quantities)
    check = draw_samples(evaluator, design, model, check_samples, model.sampling.seed + CHECK_SEED_OFFSET)
    say(f"robust: checking the nominal and the robust design on {check_samples} fresh samples")
    on_check = remembered_quantities(problem, check)
    designs = (("nominal", x_nominal), ("robust", x))
    stats = {name: {which: statistics(*q(v), settings, quantile) for which, v in designs}
             for name, q in (("train", quantities), ("check", on_check))}
    robust = to_design([replace(r, value=float(v)) for r, v in zip(runs, x)], x, f"{design.name}-robust", settings)
    return RobustResult(robust, x, x_nominal, stats["train"], stats["check"], evaluations, time.perf_counter() - t0)
