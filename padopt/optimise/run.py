"""The optimisation study as composable stages, each returning a frozen result:

    continuous_stage   pads per plate (or per plate kind and sleeper), by the chosen method, from the layout's own pads
    class_stage        at most N classes: exact segmentation, class values with the ranges fixed, the grid
    local_search       class ranges and values together on the exact objective (padopt.optimise.search)
    relaxation_stage   if the limits cannot be met: the tightest limits the classes can meet, and that design
    verification       every constraint re-checked with the full-resolution model at its binding points

`optimise` runs them and returns the designs with their summaries (the JSON reports); it writes no files
and prints nothing: progress goes to an optional callback. Units: (kN/mm)/m at the edges, SI inside.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, replace

import numpy as np

from padopt.design.metrics import design_metrics
from padopt.design.model import Design
from padopt.errors import InputError
from padopt.fe.evaluator import Evaluator
from padopt.fe.full import FullModel
from padopt.optimise.classes import (
    Run,
    class_problem,
    continuous_problem,
    continuous_start,
    design_plate_values,
    discretise,
    to_design,
)
from padopt.optimise.methods import DEFAULT_CONTINUOUS_VARIABLES, METHODS, MethodResult, solve_global
from padopt.optimise.problem import NEVER_BINDS, SCALE, Problem, Settings, feasible, misses
import padopt.optimise.search as search_module
from padopt.optimise.search import MeritCache, SearchResult, search_runs
from padopt.optimise.segment import snap_to_grid

BAND_STEP = 0.005  # relaxed band limits are multiples of this (0.5 %)
RATIO_STEP = 0.01  # relaxed ratio limits are multiples of this


def _quiet(message: str) -> None:
    """The progress callback when none is given."""


# ---- stage results ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ContinuousResult:
    problem: Problem  # the continuous problem (classes.continuous_problem), regularised
    result: MethodResult
    wall_s: float

    @property
    def x_plates(self) -> np.ndarray:
        """The continuous optimum per design plate ((kN/mm)/m, design_plates order), what the discrete step
        reads, whatever the problem's variables."""
        return design_plate_values(self.problem, self.result.x)


@dataclass(frozen=True, eq=False)
class ClassValues:
    """Class runs with values on the grid, before the local search."""

    runs: tuple[Run, ...]
    values: np.ndarray  # (kN/mm)/m
    iterations: dict  # {"classes": iterations of the class-value solve}, {} without classes
    evaluations: int  # evaluations of the class-value solve


@dataclass(frozen=True, eq=False)
class ClassDesign:
    """Class runs with their values and the Problem over those values."""

    runs: tuple[Run, ...]
    values: np.ndarray  # (kN/mm)/m
    problem: Problem
    iterations: dict
    evaluations: int


@dataclass(frozen=True)
class FullCheck:
    """The constraints recomputed with the full-resolution model at the binding points."""

    points: int
    max_rel_difference_reduced_vs_full: float
    margins_full: dict
    feasible_full: bool
    full_n_dof: int
    wall_s: float


@dataclass(frozen=True, eq=False)
class Relaxation:
    """The tightest limits (in `settings`) these classes meet, and the design that meets them."""

    settings: Settings
    design: ClassDesign
    feasible: bool
    full_check: FullCheck | None = None  # the full model's re-check at those limits
    loosened_for_full_model: int = 0  # steps the limits were loosened for the full model


@dataclass(frozen=True)
class OptimisedDesign:
    design: Design
    summary: dict  # the JSON report (summary.json)


@dataclass(frozen=True)
class Study:
    """The optimised design and, if the limits could not be met, the design at the tightest limits."""

    summary: dict
    design: Design
    relaxed: OptimisedDesign | None


# ---- stages ----------------------------------------------------------------------------------------------
def for_method(settings: Settings, method: str) -> Settings:
    """settings with the method's own continuous-stage variables (DEFAULT_CONTINUOUS_VARIABLES) if they name none."""
    if settings.continuous_variables is not None or method not in DEFAULT_CONTINUOUS_VARIABLES:
        return settings
    return replace(settings, continuous_variables=DEFAULT_CONTINUOUS_VARIABLES[method])


def continuous_stage(evaluator: Evaluator, settings: Settings, method: str, progress=None,
                     problem: Problem | None = None) -> ContinuousResult:
    """The continuous optimum (regularised towards the ordinary pad; one pad per plate kind and sleeper, or per
    design plate: settings.continuous_variables), from the layout's own pads.
    problem: the continuous problem, if already built (continuous_problem(evaluator, settings))."""
    say = progress or _quiet
    t0 = time.perf_counter()
    settings = for_method(settings, method)
    problem = continuous_problem(evaluator, settings) if problem is None else problem
    pads = "pads per plate kind and sleeper" if settings.continuous_variables == "sleeper" else "plate pads"
    say(f"{method}: continuous problem, {problem.n} {pads}, {len(problem.points)} points")
    result = METHODS[method](problem, continuous_start(evaluator, settings), progress=say)
    return ContinuousResult(problem, result, time.perf_counter() - t0)


def class_stage(evaluator: Evaluator, settings: Settings, x_continuous, method: str, progress=None,
                global_search: bool = False) -> ClassValues:
    """At most settings.max_classes class runs by exact segmentation of x_continuous, their values with the
    ranges fixed (by `method`, or differential evolution for scipy with global_search), on the grid."""
    say = progress or _quiet
    say(f"{method}: segmenting into at most {settings.max_classes} classes")
    runs = tuple(discretise(evaluator.layout, x_continuous, settings.max_classes, settings.min_run))
    if not runs:
        return ClassValues(runs, np.zeros(0), {}, 0)
    problem = class_problem(evaluator, settings, runs)
    x0 = np.clip([run.value for run in runs], settings.grid_lo, settings.grid_hi)
    say(f"{method}: class values with the ranges fixed ({len(runs)} classes)")
    if global_search and method == "scipy":
        result = solve_global(problem, x0, progress=say)
    else:
        result = METHODS[method](problem, x0, progress=say)
    # an infeasible class problem can stall a local solver away from its start: keep the better of the two
    x = result.x if problem.penalised(result.x) <= problem.penalised(x0) else x0
    say(f"{method}: values on the {settings.grid_step} (kN/mm)/m grid, local search over ranges and values")
    values = snap_to_grid(x, settings.grid_step, settings.grid_lo, settings.grid_hi)
    return ClassValues(runs, values, {"classes": result.iterations}, problem.n_evaluations)


def local_search(evaluator: Evaluator, settings: Settings, start: ClassValues, x_continuous,
                 merit_cache: MeritCache | None = None) -> ClassDesign:
    """The local search over class ranges and values from `start` (see padopt.optimise.search)."""
    if not start.runs:
        return ClassDesign((), start.values, class_problem(evaluator, settings, ()), start.iterations, 0)
    found = search_runs(evaluator, settings, start.runs, start.values, x_continuous=x_continuous,
                        merit_cache=merit_cache)
    return ClassDesign(found.runs, found.values, class_problem(evaluator, settings, found.runs), start.iterations,
                       start.evaluations)


def design_classes(evaluator: Evaluator, settings: Settings, x_continuous, method: str = "convex", progress=None,
                   global_search: bool = False, second_start: bool = False,
                   merit_cache: MeritCache | None = None) -> ClassDesign:
    """The discrete step: class_stage then local_search. With second_start (and more than one class): also
    the design for one class fewer with one more class placed by the local search's relocation step (the
    warm start of studies/pareto_classes.py); the better of the two by the merit (Problem.penalised).
    merit_cache: merits scored before for this evaluator and posing (search.MeritCache), for the search."""
    def first_start() -> ClassDesign:
        start = class_stage(evaluator, settings, x_continuous, method, progress, global_search)
        return local_search(evaluator, settings, start, x_continuous, merit_cache)

    if not second_start or settings.max_classes < 2:
        return first_start()

    def warm_start() -> tuple[ClassDesign, SearchResult]:
        # both searches of this start share their merits: the second starts where the first ended
        cache = MeritCache(evaluator, settings)
        fewer = design_classes(evaluator, replace(settings, max_classes=settings.max_classes - 1), x_continuous,
                               method, None, global_search, merit_cache=cache)
        return fewer, search_runs(evaluator, settings, fewer.runs, fewer.values, x_continuous=x_continuous,
                                  free_runs=1, merit_cache=cache)

    (progress or _quiet)(f"{method}: second start from {settings.max_classes - 1} classes and one placed freely")
    if search_module.SEARCH_WORKERS > 1:
        # the two starts side by side (search.SEARCH_WORKERS sets every thread of the discrete step): each is
        # a chain of evaluations with its own Problem, and the evaluator's kernels release the GIL; each
        # start's path does not depend on the other (tested). The class-value solvers allow it: SciPy's SLSQP
        # keeps its state per call since its C rewrite (scipy PR 22524), Clarabel per solver, and IPOPT's
        # solves hold methods.IPOPT_LOCK (two at once are not safe), so one start's IPOPT runs beside the
        # other's search
        with ThreadPoolExecutor(2) as pool:
            second = pool.submit(warm_start)
            best = first_start()
            fewer, found = second.result()
    else:
        best = first_start()
        fewer, found = warm_start()
    warm = ClassDesign(found.runs, found.values, class_problem(evaluator, settings, found.runs), best.iterations,
                       best.evaluations + fewer.evaluations)
    return warm if warm.problem.penalised(warm.values) < best.problem.penalised(best.values) - 1e-12 else best


def full_model_points(problem: Problem, which=slice(None)) -> list[tuple[str, float]]:
    """(rail name, x in m) of the problem's points `which` (default: all): the full model's mesh nodes."""
    o = problem.evaluator.model.outputs
    return [(o.rail_names[o.rail[i]], float(o.x[i])) for i in problem.evaluator.point_output[problem.points[which]]]


class StudyFullModel:
    """The full-resolution model of one study, built on first use with every point of the problem as a
    mesh node, so that each re-check of the study (the relaxed design's, its loosened limits', the final
    design's) reads its binding points from one model (the construction is most of a re-check's time).
    prefetch() builds it on a thread of its own while the optimiser runs: the model depends on the layout
    and the points only, and its construction (numpy and scipy, which release the GIL) overlaps the
    continuous stage, whose solvers keep one core busy."""

    def __init__(self, problem: Problem):
        self.layout = problem.layout
        self.points = full_model_points(problem)
        self._model: FullModel | None = None
        self._building: Future | None = None

    def prefetch(self) -> StudyFullModel:
        """Start building the model on a background thread (model() then waits for it); returns self."""
        if self._model is None and self._building is None:
            pool = ThreadPoolExecutor(1, thread_name_prefix="full-model")
            self._building = pool.submit(FullModel, self.layout, points=self.points)
            pool.shutdown(wait=False)
        return self

    def serves(self, problem: Problem) -> bool:
        """Whether the model's nodes are the points of `problem` (the study's other Problems share them)."""
        return full_model_points(problem) == self.points and problem.layout is self.layout

    def model(self) -> FullModel:
        if self._model is None:
            if self._building is not None:
                self._model = self._building.result()  # a failed build raises here, in the caller's thread
                self._building = None
            else:
                self._model = FullModel(self.layout, points=self.points)
        return self._model


def verification(problem: Problem, x, n_band: int = 40, n_pairs: int = 10,
                 full_model: StudyFullModel | None = None) -> FullCheck:
    """Recompute the constraints with the full-resolution model at the binding points: the worst band
    points, each rail's max and min, the worst inner/stock pairs. full_model: the study's shared model
    (its points must be the problem's); without it a model with the binding points as nodes is built."""
    t0 = time.perf_counter()
    K = problem.evaluate(x).K.copy()
    pick = set(np.argsort(-np.abs(problem.deviation(K)))[:n_band].tolist())
    for idx in problem.rails.values():
        pick |= {int(idx[np.argmax(K[idx])]), int(idx[np.argmin(K[idx])])}
    if len(problem.pairs):
        for q in np.argsort(-problem.inner_to_stock(K))[:n_pairs]:
            pick |= {int(problem.pairs[q, 0]), int(problem.pairs[q, 1])}
    pick = sorted(pick)
    points = full_model_points(problem, pick)
    full = FullModel(problem.layout, points=points) if full_model is None else full_model.model()
    K_full = K.copy()
    K_full[pick] = 1.0 / np.asarray(full.compliance(problem.moduli(x), points))
    margins = problem.margins(K_full)
    return FullCheck(len(pick), float(np.abs(K_full[pick] / K[pick] - 1.0).max()), margins, feasible(margins),
                     int(full.n_dof), time.perf_counter() - t0)


# ---- relaxation --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Limits:
    band: float
    ratio_max: float


@dataclass(frozen=True, eq=False)
class _Candidate:
    """A relaxed design with the limits it is ranked by (feasible first, then the smaller band and ratio)."""

    limits: Limits
    relaxation: Relaxation

    def rank(self) -> tuple:
        return not self.relaxation.feasible, self.limits.band, self.limits.ratio_max


def _round_up(value: float, step: float) -> float:
    per_unit = round(1 / step)
    return math.ceil(value * per_unit - 1e-9) / per_unit  # 1e-9: a value on a step stays there


def rounded_limits(problem: Problem, x, settings: Settings) -> Limits:
    """The limits a design meets: its max deviation rounded up to BAND_STEP and its worst variation or
    inner/stock ratio rounded up to RATIO_STEP, never tighter than the limits in `settings`."""
    K = problem.evaluate(x).K
    m = problem.margins(K)
    band = max(settings.band or 0.0, _round_up(float(np.abs(problem.deviation(K)).max()), BAND_STEP))
    ratio = max(settings.ratio_max, _round_up(max(m["variation"]["worst"], m["inner_to_stock"]["worst"]), RATIO_STEP))
    return Limits(band, ratio)


def _meets(d: ClassDesign) -> bool:
    return feasible(d.problem.margins(d.problem.evaluate(d.values).K))


def _searched_limits(evaluator, settings, x_continuous, method, say, max_tries) -> _Candidate:
    """The search: the smallest variation ratio with the band free, the smallest max deviation with that
    ratio, then the design under both limits (loosened by one step at a time if the re-run misses them).
    Without a band limit (settings.band None) only the ratio is relaxed, and the band stays free."""
    free = replace(settings, band=None, ratio_max=NEVER_BINDS, objective="ratio")
    d = design_classes(evaluator, free, x_continuous, method, say)
    ratio = rounded_limits(d.problem, d.values, settings).ratio_max
    d = design_classes(evaluator, replace(settings, band=None, ratio_max=ratio, objective="maxdev"),
                       x_continuous, method, say)
    band = rounded_limits(d.problem, d.values, replace(settings, ratio_max=ratio)).band
    if settings.objective == "maxdev" and _meets(d):
        # the design just found minimises the max deviation under that ratio: it is the design at these limits
        # (a band limit at its own rounded-up max deviation does not bind), so no re-run
        limits = replace(settings, band=None if settings.band is None else band, ratio_max=ratio)
        return _Candidate(Limits(band, ratio), Relaxation(limits, d, True))
    for _ in range(max_tries):
        relaxed = replace(settings, band=None if settings.band is None else band, ratio_max=ratio)
        d = design_classes(evaluator, relaxed, x_continuous, method, say)
        ok = _meets(d)
        if ok:
            band = rounded_limits(d.problem, d.values, relaxed).band
            break
        band, ratio = band + BAND_STEP, ratio + RATIO_STEP
    return _Candidate(Limits(band, ratio), Relaxation(relaxed, d, ok))


def tightest_limits(evaluator: Evaluator, settings: Settings, x_continuous, method: str = "convex", progress=None,
                    best: ClassDesign | None = None, max_tries: int = 6) -> Relaxation:
    """When the limits cannot be met: the tightest band (then ratio) these classes can meet, with a design
    that meets them. Candidates: the search (`_searched_limits`) and the best compromise `best` itself at
    its own rounded limits. The feasible candidate with the smaller band wins (then the smaller ratio);
    its design carries the Problem at those limits."""
    candidates = [_searched_limits(evaluator, settings, x_continuous, method, progress or _quiet, max_tries)]
    if best is not None:
        limits = rounded_limits(best.problem, best.values, settings)
        relaxed = replace(settings, band=None if settings.band is None else limits.band, ratio_max=limits.ratio_max)
        ok = feasible(class_problem(evaluator, relaxed, best.runs).margins(best.problem.evaluate(best.values).K))
        candidates.append(_Candidate(limits, Relaxation(relaxed, best, ok)))
    r = min(candidates, key=_Candidate.rank).relaxation
    return replace(r, design=replace(r.design, problem=class_problem(evaluator, r.settings, r.design.runs)))


@dataclass(frozen=True)
class ConfirmedLimits:
    check: FullCheck
    settings: Settings  # the limits, loosened where the full model missed them
    steps: int


def confirm_limits_with_full_model(problem: Problem, x, settings: Settings, max_steps: int = 3,
                                   full_model: StudyFullModel | None = None) -> ConfirmedLimits:
    """Re-check a design at its (rounded) limits with the full-resolution model; where the full model misses
    a limit (by the reduced model's error, about 0.1 %), loosen that limit by one step (BAND_STEP,
    RATIO_STEP) with the design unchanged, at most max_steps times."""
    full_model = full_model or StudyFullModel(problem)
    check = verification(problem, x, full_model=full_model)
    steps = 0
    while not check.feasible_full and steps < max_steps:
        m = check.margins_full
        band_short = misses(m["band"])
        ratio_short = misses(m["variation"]) or misses(m["inner_to_stock"])
        band = None if settings.band is None else round(settings.band + BAND_STEP * band_short, 6)
        settings = replace(settings, band=band, ratio_max=round(settings.ratio_max + RATIO_STEP * ratio_short, 6))
        problem = problem.with_settings(settings)
        check = verification(problem, x, full_model=full_model)
        steps += 1
    return ConfirmedLimits(check, settings, steps)


def relaxation_stage(evaluator: Evaluator, settings: Settings, x_continuous, method: str, best: ClassDesign,
                     full_check: bool = True, progress=None, full_model: StudyFullModel | None = None) -> Relaxation:
    """The tightest limits and their design, confirmed (and loosened where needed) by the full model if
    full_check (full_model: the study's shared full model)."""
    r = tightest_limits(evaluator, settings, x_continuous, method, progress, best=best)
    if full_check:
        confirmed = confirm_limits_with_full_model(r.design.problem, r.design.values, r.settings,
                                                   full_model=full_model)
        d = r.design
        if confirmed.steps:
            d = replace(d, problem=class_problem(evaluator, confirmed.settings, d.runs))
        r = Relaxation(confirmed.settings, d, r.feasible, confirmed.check, confirmed.steps)
    return replace(r, feasible=_meets(r.design))


# ---- the study -------------------------------------------------------------------------------------------
def _class_rows(design: Design) -> list[dict]:
    """The summary's class table: id, plate kind, sleeper range, pad modulus ((kN/mm)/m)."""
    return [{"id": c.id, "kind": a.kinds[0], "sleepers": [a.first_sleeper, a.last_sleeper],
             "pad_modulus_kN_per_mm_per_m": c.pad_modulus / SCALE}
            for c, a in zip(design.classes, design.assignments)]


def _design_report(evaluator: Evaluator, d: ClassDesign, design: Design) -> dict:
    """objective_value, feasible, margins and classes of a class design (the summary's head)."""
    K = d.problem.evaluate(d.values).K
    margins = d.problem.margins(K)
    return {"objective_value": d.problem.objective_value(K), "feasible": feasible(margins), "margins": margins,
            "classes": _class_rows(design)}


def _with_metrics(report: dict, evaluator: Evaluator, design: Design) -> dict:
    """The report with every design metric it does not hold yet."""
    metrics = design_metrics(evaluator.layout, design, evaluator=evaluator)
    return {**report, **{k: v for k, v in metrics.items() if k not in report}}


def _infeasible_report(margins: dict) -> dict:
    binding = [f"{k}: {m['worst']:.4g} against {m['limit']:.4g} at {m['where']}" for k, m in margins.items()
               if misses(m)]
    return {"binding": binding, "note": "the best compromise found is returned"}


def _relaxed_entry(evaluator: Evaluator, r: Relaxation, design: Design) -> dict:
    """The summary's `tightest_feasible` entry."""
    head = _design_report(evaluator, r.design, design)
    entry = {"band": r.settings.band, "ratio_max": r.settings.ratio_max, "feasible": r.feasible,
             "objective_value": head["objective_value"], "margins": head["margins"], "classes": head["classes"],
             "dir": "relaxed"}
    if r.full_check is not None:
        entry["full_check"] = asdict(r.full_check)
        entry["loosened_for_full_model"] = r.loosened_for_full_model
    return _with_metrics(entry, evaluator, design)


def optimise(evaluator: Evaluator, method: str = "convex", settings: Settings | None = None, full_check: bool = True,
             global_search: bool = False, progress=None, name: str | None = None, relax: bool = True,
             second_start: bool = True, prefetch_full_model: bool = True) -> Study:
    """Run the whole study on the evaluator's layout; progress(message) reports each stage and step.

    If the limits cannot be met and relax is True, the summary also holds `tightest_feasible`: the tightest
    band and ratio the classes can meet, and `Study.relaxed` that design. second_start: the discrete step also
    starts from one class fewer (design_classes). prefetch_full_model: build the re-check's full model on a
    thread of its own from the start (StudyFullModel.prefetch), else at the first re-check."""
    if method not in METHODS:
        raise InputError(f"unknown method '{method}' (one of {', '.join(METHODS)})", entry="--method")
    settings = for_method(settings or Settings(), method)
    say = progress or _quiet
    t0 = time.perf_counter()
    problem = continuous_problem(evaluator, settings)
    prefetched = StudyFullModel(problem).prefetch() if full_check and prefetch_full_model else None
    cont = continuous_stage(evaluator, settings, method, say, problem)
    stages = {"continuous": cont.wall_s}
    t_stage = time.perf_counter()
    final = design_classes(evaluator, settings, cont.x_plates, method, say, global_search, second_start)
    stages["discrete"] = time.perf_counter() - t_stage
    design = to_design(final.runs, final.values, name or f"optimised-{method}", settings)
    head = _design_report(evaluator, final, design)
    K1 = cont.problem.evaluate(cont.result.x).K
    summary = {"method": method, "objective": settings.objective, "settings": asdict(settings),
               "objective_value": head["objective_value"], "feasible": head["feasible"], "margins": head["margins"],
               "continuous": {"objective_value": cont.problem.objective_value(K1), "margins": cont.problem.margins(K1),
                              "message": cont.result.message, "evaluations": cont.problem.n_evaluations,
                              "evaluation_s": cont.problem.evaluation_s, "wall_s": cont.wall_s,
                              "gradient_entries": cont.problem.gradient_entries,
                              "gradient_truncation": cont.problem.gradient_truncation},
               "iterations": {"continuous": cont.result.iterations, **final.iterations},
               "evaluations": cont.problem.n_evaluations + final.evaluations, "classes": head["classes"]}
    relaxed = None
    # one model for every re-check of the study, built beside the optimiser (or at the first re-check)
    shared = prefetched if prefetched is not None and prefetched.serves(final.problem) else StudyFullModel(final.problem)
    if not head["feasible"]:
        summary["infeasible_report"] = _infeasible_report(head["margins"])
        if relax:
            say(f"{method}: infeasible; searching the tightest feasible band and ratio")
            t_stage = time.perf_counter()
            r = relaxation_stage(evaluator, settings, cont.x_plates, method, final, full_check, say, shared)
            design_r = to_design(r.design.runs, r.design.values, f"{design.name}-relaxed", r.settings)
            summary["tightest_feasible"] = entry = _relaxed_entry(evaluator, r, design_r)
            relaxed = OptimisedDesign(design_r, {"method": method, "settings": asdict(r.settings), **entry})
            stages["tightest_feasible"] = time.perf_counter() - t_stage
    if full_check:
        say(f"{method}: re-checking the binding points with the full-resolution model")
        summary["full_check"] = asdict(verification(final.problem, final.values, full_model=shared))
        stages["full_check"] = summary["full_check"]["wall_s"]
    summary["wall_s"] = time.perf_counter() - t0
    summary["wall_s_by_stage"] = stages
    summary = _with_metrics(summary, evaluator, design)
    say(f"{method}: done in {summary['wall_s']:.1f} s, objective {summary['objective_value']:.4f}, "
        f"{'feasible' if head['feasible'] else 'infeasible'}")
    return Study(summary, design, relaxed)
