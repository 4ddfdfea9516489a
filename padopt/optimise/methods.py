"""Three searches over one Problem: SciPy (SLSQP on Kreisselmeier-Steinhauser aggregates, and
differential evolution over class values), CasADi/IPOPT (every constraint, the evaluator as a Callback
with its exact Jacobian) and sequential convex programming with cvxpy + Clarabel.

Each reads the Problem's constraint families and objective (`problem.FAMILIES`, `Problem.objective`) and
differs only in how it represents them: smooth aggregates (SciPy), every row with epigraph variables
(IPOPT), rows linearised at the current point (convex). All take a Problem and a start x ((kN/mm)/m),
report progress through an optional callback and return a MethodResult; none changes the Problem.
"""
from __future__ import annotations

import math
import os
import threading
import time
import warnings
from dataclasses import dataclass, replace

import casadi as ca
import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.optimize import differential_evolution, linprog, minimize

from padopt.errors import InputError
from padopt.optimise.blas import CASADI_BLAS, NUMPY_BLAS, one_blas_thread
from padopt.optimise.problem import (
    FAMILIES,
    FEASIBILITY_TOL,
    NEVER_BINDS,
    PENALTY,
    Problem,
    Regularisation,
    violation,
)

K_SCALE = 1e8  # N/m: stiffness values are O(1) after division
X_SCALE = 100.0  # (kN/mm)/m: pad moduli are O(1) after division (IPOPT's quasi-Newton model)


@dataclass(frozen=True)
class MethodResult:
    x: np.ndarray  # (kN/mm)/m
    iterations: int
    message: str
    wall_s: float
    history: tuple[float, ...]  # objective (or merit) after each iteration


# ---- smooth aggregates (SciPy) ----------------------------------------------------------------------------
def ks(g: np.ndarray, rho: float) -> tuple[float, np.ndarray]:
    """Kreisselmeier-Steinhauser upper bound of max(g) (>= max, <= max + log(len)/rho) and its gradient."""
    m = g.max()
    e = np.exp(rho * (g - m))
    s = e.sum()
    return float(m + np.log(s) / rho), e / s


@dataclass(frozen=True)
class Aggregate:
    """A smooth bound of a worst value (<= 0 when the constraint is met) and its gradient over x."""

    value: float
    gradient: np.ndarray


@dataclass(frozen=True)
class SmoothProblem:
    objective: Aggregate
    constraints: tuple[Aggregate, ...]  # in FAMILIES order; variation one per rail


@dataclass(frozen=True)
class _Terms:
    """What the aggregates are made of at one x: dev, log K and their x-derivatives (points x variables,
    dense or scipy.sparse CSR as the Problem gives dK)."""

    dev: np.ndarray
    ddev: np.ndarray | sp.csr_matrix
    logK: np.ndarray
    dlog: np.ndarray | sp.csr_matrix


def rows_divided(J, s):
    """J[i, :] / s[i] for every row i (s an array) or J / s (a number), J a dense array or a scipy.sparse
    matrix (then CSR), the same numbers either way (scipy would multiply by 1/s)."""
    if not sp.issparse(J):
        return J / (s[:, None] if np.ndim(s) else s)
    J = sp.csr_matrix(J)
    by = np.repeat(s, np.diff(J.indptr)) if np.ndim(s) else s
    return sp.csr_matrix((J.data / by, J.indices, J.indptr), shape=J.shape)


def _band(problem: Problem, t: _Terms, limit: float, rho: float) -> list[Aggregate]:
    v, w = ks(np.concatenate([t.dev - limit, -t.dev - limit]), rho)
    n = len(t.dev)
    return [Aggregate(v, w[:n] @ t.ddev - w[n:] @ t.ddev)]


def _variation(problem: Problem, t: _Terms, limit: float, rho: float) -> list[Aggregate]:
    """Per rail, in log form: KS(log K) + KS(-log K) - limit."""
    out = []
    for idx in problem.rails.values():
        vmax, wmax = ks(t.logK[idx], rho)
        vmin, wmin = ks(-t.logK[idx], rho)
        out.append(Aggregate(vmax + vmin - limit, wmax @ t.dlog[idx] - wmin @ t.dlog[idx]))
    return out


def _inner_to_stock(problem: Problem, t: _Terms, limit: float, rho: float) -> list[Aggregate]:
    if not len(problem.pairs):
        return []
    i, j = problem.pairs[:, 0], problem.pairs[:, 1]
    v, w = ks(t.logK[i] - t.logK[j] - limit, rho)
    return [Aggregate(v, w @ (t.dlog[i] - t.dlog[j]))]


SMOOTH_FAMILIES = {"band": _band, "variation": _variation, "inner_to_stock": _inner_to_stock}


def _smooth_limit(problem: Problem, family: str) -> float:
    """The limit in the aggregates' form: the band, or the log of the ratio limit."""
    return problem.limit(family) if family == "band" else np.log(problem.limit(family))


def _worst(aggregates: list[Aggregate], rho: float) -> Aggregate:
    if len(aggregates) == 1:
        return aggregates[0]
    f, w = ks(np.array([a.value for a in aggregates]), rho)
    return Aggregate(f, w @ np.array([a.gradient for a in aggregates]))


def smooth_aggregates(problem: Problem, x, rho: float) -> SmoothProblem:
    """The objective and every constraint family as smooth aggregates (constraints <= 0) with x-gradients;
    the objective is its family's aggregate at limit 0 (or the rms deviation)."""
    e = problem.evaluate(x, gradient=True, sparse=problem.sparse_gradient, kept_only=False)
    t = _Terms(problem.deviation(e.K), rows_divided(e.dK, problem.K_plain), np.log(e.K), rows_divided(e.dK, e.K))
    constraints = tuple(a for family in FAMILIES
                        for a in SMOOTH_FAMILIES[family](problem, t, _smooth_limit(problem, family), rho))
    family = problem.objective.family
    if family is None:  # rms
        f = float(np.sqrt(np.mean(t.dev**2)))
        objective = Aggregate(f, (t.dev @ t.ddev) / (len(t.dev) * f))
    else:
        objective = _worst(SMOOTH_FAMILIES[family](problem, t, 0.0, rho), rho)
    return SmoothProblem(objective, constraints)


# ---- SciPy ----------------------------------------------------------------------------------------------
STALL_ITERATIONS = 5  # SLSQP iterations without any change of the point or the objective before it is stopped


class _SlsqpFunctions:
    """SLSQP's objective and constraint callbacks at one aggregation parameter (memoised per point)."""

    def __init__(self, problem: Problem, rho: float):
        self.problem, self.rho = problem, rho
        self._last: tuple[bytes, SmoothProblem] | None = None

    def at(self, z) -> SmoothProblem:
        key = np.asarray(z, float).tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, smooth_aggregates(self.problem, z, self.rho))
        return self._last[1]

    def objective(self, z):
        f = self.at(z).objective
        rv, rg = self.problem.regularisation_term(z)
        return f.value + rv, f.gradient + rg

    def constraints(self, z):
        return -np.array([a.value for a in self.at(z).constraints])

    def jacobian(self, z):
        return -np.array([a.gradient for a in self.at(z).constraints])


class _StallStop:
    """SLSQP callback: records the objective, reports it, and stops SLSQP when neither the point nor the
    objective changed for STALL_ITERATIONS iterations (e.g. an incompatible linearisation). to_x: SLSQP's
    point to the Problem's x (the identity, or the x part of an epigraph point)."""

    def __init__(self, problem: Problem, history: list, progress, label: str, to_x=None):
        self.problem, self.history, self.progress, self.label = problem, history, progress, label
        self.to_x = to_x or (lambda z: z)
        self.last_point = None

    def __call__(self, z):
        self.history.append(self.problem.objective_value(self.problem.evaluate(self.to_x(z)).K))
        if self.progress:
            self.progress(f"{self.label}: objective {self.history[-1]:.4f}")
        last = self.history[-STALL_ITERATIONS:]
        if len(last) == STALL_ITERATIONS and np.ptp(last) <= 1e-9 * max(abs(last[-1]), 1e-12) \
                and np.allclose(z, self.last_point if self.last_point is not None else np.nan, rtol=1e-9, atol=0.0):
            raise StopIteration  # SLSQP stuck: stop, keep the point
        self.last_point = np.array(z, copy=True)


@dataclass(frozen=True)
class EpigraphRows:
    """Every constraint and epigraph row of a Problem as g(x, a, t) <= 0, in one table (the rows IPOPT
    keeps, written as numbers for SLSQP's working set). Row r reads

        g_r = sign_r F_r(x)[point_r] - [pair_r] log K(x)[second_r] + a_coef_r a[rail_r] + t_coef_r t + const_r

    with F the deviation K/K_plain - 1 (`uses_log` False) or log K (True); a: one level per rail (the log of
    its minimum stiffness), t: the objective's worst value (max |dev|, or the log of the largest ratio)."""

    point: np.ndarray  # int, into the Problem's points
    uses_log: np.ndarray  # bool
    sign: np.ndarray  # +1 / -1
    second: np.ndarray  # int, the stock point of an inner/stock row, -1 otherwise
    rail: np.ndarray  # int, the rail level a row uses, -1 none
    a_coef: np.ndarray
    t_coef: np.ndarray
    const: np.ndarray
    family: np.ndarray  # int: index into FAMILIES, or len(FAMILIES) for the objective's epigraph rows

    def __len__(self) -> int:
        return len(self.point)


def epigraph_rows(problem: Problem) -> EpigraphRows:
    """The Problem's rows (its FAMILIES at their limits, then the objective's epigraph rows)."""
    parts = []
    m = len(problem.points)
    pts = np.arange(m)
    band = problem.settings.band_limit
    log_r = float(np.log(problem.settings.ratio_max))

    def add(point, uses_log, sign, const, family, second=None, rail=None, a_coef=0.0, t_coef=0.0):
        k = len(point)
        parts.append((np.asarray(point, int), np.full(k, uses_log), np.full(k, float(sign)),
                      np.full(k, -1) if second is None else np.asarray(second, int),
                      np.full(k, -1) if rail is None else np.full(k, rail), np.full(k, float(a_coef)),
                      np.full(k, float(t_coef)), np.full(k, float(const)), np.full(k, family)))

    add(pts, False, 1.0, -band, 0)  # dev <= band
    add(pts, False, -1.0, -band, 0)  # -dev <= band
    for r, idx in enumerate(problem.rails.values()):
        add(idx, True, -1.0, 0.0, 1, rail=r, a_coef=1.0)  # a_r <= log K
        add(idx, True, 1.0, -log_r, 1, rail=r, a_coef=-1.0)  # log K <= a_r + log r
    if len(problem.pairs):
        add(problem.pairs[:, 0], True, 1.0, -log_r, 2, second=problem.pairs[:, 1])
    family = problem.objective.family
    if family == "band":
        add(pts, False, 1.0, 0.0, 3, t_coef=-1.0)
        add(pts, False, -1.0, 0.0, 3, t_coef=-1.0)
    elif family == "variation":
        for r, idx in enumerate(problem.rails.values()):
            add(idx, True, 1.0, 0.0, 3, rail=r, a_coef=-1.0, t_coef=-1.0)
    return EpigraphRows(*(np.concatenate(col) for col in zip(*parts)))


def row_values(rows: EpigraphRows, dev: np.ndarray, logK: np.ndarray, a: np.ndarray, t: float) -> np.ndarray:
    """g of every row (<= 0: met) from the deviation and log K at the points, the rail levels a and t."""
    f = np.where(rows.uses_log, logK[rows.point], dev[rows.point]) * rows.sign
    f = f - np.where(rows.second >= 0, logK[np.maximum(rows.second, 0)], 0.0)
    return f + rows.a_coef * np.where(rows.rail >= 0, a[np.maximum(rows.rail, 0)], 0.0) + rows.t_coef * t + rows.const


def row_jacobian(rows: EpigraphRows, which: np.ndarray, ddev, dlog, n_rails: int) -> np.ndarray:
    """dg/d(x, a, t) (len(which) x (n + n_rails + 1), dense) of the rows `which`; ddev, dlog: the points'
    dev and log K derivatives over x (dense or CSR)."""
    p = rows.point[which]
    log_rows = rows.uses_log[which]

    def take(D, idx):
        return D[idx].toarray() if sp.issparse(D) else np.asarray(D[idx])

    Jx = np.zeros((len(which), ddev.shape[1]))
    if (~log_rows).any():
        Jx[~log_rows] = take(ddev, p[~log_rows])
    if log_rows.any():
        Jx[log_rows] = take(dlog, p[log_rows])
    Jx *= rows.sign[which][:, None]
    paired = rows.second[which] >= 0
    if paired.any():
        Jx[paired] -= take(dlog, rows.second[which][paired])
    Ja = np.zeros((len(which), n_rails))
    has_a = rows.rail[which] >= 0
    Ja[np.flatnonzero(has_a), rows.rail[which][has_a]] = rows.a_coef[which][has_a]
    return np.hstack([Jx, Ja, rows.t_coef[which][:, None]])


WORKING_MARGIN = 1e-3  # rows within this of binding (a deviation, or the log of a ratio: 0.1 %) form the working set
WORKING_ROUNDS = 8  # SLSQP solves on a growing working set, at most
WORKING_FTOL = 1e-6  # SLSQP's objective tolerance (absolute, on the scaled objective) on a working set
# SLSQP stops on an absolute change of its objective; the regularisation (O2) is about 1/100 of the max
# deviation, so without a scale SLSQP stopped with the pads that bind nothing up to 33 (kN/mm)/m from the
# regularised optimum (and their segmentation missed the ratio by 5 %). Scaled by 100: within 6 (kN/mm)/m of
# the convex method's optimum and the regularised objective within 3e-6 of it on cn18, in 66 iterations.
OBJECTIVE_SCALE = 100.0
# a working-set solve that ends with a relative violation above this is repeated in elastic mode (SLSQP meets
# its rows to about its tolerance, so a feasible problem ends far below it)
ELASTIC_RETRY_VIOLATION = 1e-6
# SLSQP's exits that say its linearised rows cannot be met (4: "Inequality constraints incompatible", 8:
# "Positive directional derivative for linesearch"): a round without slack that ends so, violating the
# constraints, ends the attempt and the elastic mode follows at once. Further rounds only repeated it: on cn18
# with 4 classes and ratio 1.40 five rounds took 3.5 s before the elastic mode's 0.3 s found the design.
SLSQP_CANNOT_MEET = (4, 8)
# the same test before a round after the first without slack: when its rows, linearised at its start, cannot
# be met within the bounds (linearised_violation above this), SLSQP would relax its subproblems and crawl (on
# cn18 at band 0.03 and ratio 1.10, per sleeper, one such round took 22 iterations and 20 s, 0.9 s an
# iteration against 70 ms where the limits can be met), so the elastic mode follows at once. Where the limits
# can be met, the rounds after the first start at 0 on cn18 (the first, far from them, does not: not tested)
INCOMPATIBLE_ROWS_TOL = 1e-6


def linearised_violation(g: np.ndarray, J: np.ndarray, relaxed: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The least s >= 0 for which some step d, lo <= d <= hi, meets g + J d <= s on the rows `relaxed` (bool)
    and g + J d <= 0 on the others (a linear programme, scipy.optimize.linprog with HiGHS): 0 when the
    linearised rows can be met within the bounds; inf when not even the others can."""
    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.hstack([J, -np.asarray(relaxed, float)[:, None]]), b_ub=-g,
                  bounds=np.column_stack([np.r_[lo, 0.0], np.r_[hi, np.inf]]), method="highs")
    return float(res.x[-1]) if res.status == 0 else math.inf


class _WorkingSetFunctions:
    """SLSQP's callbacks over z = [x / X_SCALE, a, t, s] for the rows of one working set (memoised per
    point). s >= 0 is the elastic slack: every constraint row reads g_r <= s and the objective pays
    PENALTY * s, so the problem always has a feasible point (an infeasible class problem stalled SLSQP
    on a positive directional derivative); where the constraints can be met and PENALTY exceeds their
    multipliers, s = 0 at the optimum (the exact penalty)."""

    def __init__(self, problem: Problem, rows: EpigraphRows, working: np.ndarray, elastic: bool):
        self.problem, self.rows, self.working, self.elastic = problem, rows, working, elastic
        self.n_rails = len(problem.rails)
        self.objective_scale = OBJECTIVE_SCALE
        self.on_slack = (rows.family[working] < len(FAMILIES)).astype(float)  # constraint rows, not epigraph
        self._last = None

    def split(self, z):
        """(x ((kN/mm)/m), a, t, s) of an SLSQP point (without the elastic mode z holds no s: s = 0)."""
        n, nr = self.problem.n, self.n_rails
        return z[:n] * X_SCALE, z[n:n + nr], float(z[n + nr]), float(z[n + nr + 1]) if self.elastic else 0.0

    def at(self, z):
        key = np.asarray(z, float).tobytes()
        if self._last is None or self._last[0] != key:
            p = self.problem
            x, a, t, slack = self.split(np.asarray(z, float))
            # every entry of the window: SLSQP's rows are dense, fewer entries would not make them cheaper
            e = p.evaluate(x, gradient=True, sparse=p.sparse_gradient, kept_only=False)
            dev, logK = p.deviation(e.K), np.log(e.K)
            ddev, dlog = rows_divided(e.dK, p.K_plain), rows_divided(e.dK, e.K)
            g = row_values(self.rows, dev, logK, a, t)[self.working] - self.on_slack * slack
            J = row_jacobian(self.rows, self.working, ddev, dlog, self.n_rails)
            J[:, :p.n] *= X_SCALE
            f, fg = self._objective(x, t, dev, ddev)
            if self.elastic:
                J = np.hstack([J, -self.on_slack[:, None]])
                f, fg = f + PENALTY * slack, np.append(fg, PENALTY)
            self._last = (key, f, fg, g, J)
        return self._last[1:]

    def _objective(self, x, t, dev, ddev):
        p = self.problem
        rv, rg = p.regularisation_term(x)
        grad = np.zeros(p.n + self.n_rails + 1)
        if p.objective.family is None:  # rms
            f = float(np.sqrt(np.mean(dev**2)))
            grad[:p.n] = np.asarray(dev @ ddev).ravel() / (len(dev) * max(f, 1e-300))
        else:
            f = t
            grad[-1] = 1.0
        grad[:p.n] = (grad[:p.n] + rg) * X_SCALE
        return f + rv, grad

    def objective(self, z):
        f, fg, _, _ = self.at(z)
        return f * self.objective_scale, fg * self.objective_scale

    def constraints(self, z):
        return -self.at(z)[2]

    def jacobian(self, z):
        return -self.at(z)[3]


def _epigraph_start(problem: Problem, x) -> tuple[np.ndarray, np.ndarray, float]:
    """(dev, a, t) at x: each rail level at its minimum log K, t the objective's worst value."""
    K = problem.evaluate(x).K
    a = np.array([np.log(K[idx]).min() for idx in problem.rails.values()])
    t = problem.objective_value(K)
    return problem.deviation(K), a, float(np.log(t)) if problem.objective.family == "variation" else float(t)


def _working(g: np.ndarray, rows: EpigraphRows, held: np.ndarray) -> np.ndarray:
    """The working set: the rows held, every row within WORKING_MARGIN of binding, and each family's
    binding row (so each level a_r and t stays bounded)."""
    keep = held | (g >= -WORKING_MARGIN)
    for fam in np.unique(rows.family):
        on = np.flatnonzero(rows.family == fam)
        keep[on[np.argmax(g[on])]] = True
    for r in np.unique(rows.rail[rows.rail >= 0]):
        for coef in (1.0, -1.0):
            on = np.flatnonzero((rows.rail == r) & (rows.a_coef == coef))
            keep[on[np.argmax(g[on])]] = True
    return keep


def solve_scipy(problem: Problem, x0, max_iterations: int = 100, ftol: float | None = None, progress=None,
                aggregation: str = "working_set", rho=(60.0, 300.0)) -> MethodResult:
    """SLSQP with exact gradients.

    aggregation "working_set" (the default): the epigraph rows that IPOPT keeps (`epigraph_rows`), but only
    those within WORKING_MARGIN of binding; after each solve every row is evaluated, the rows that came
    near or past binding join the set and SLSQP starts again from its last point, until no row outside the
    set is violated (at most WORKING_ROUNDS solves). "ks": one Kreisselmeier-Steinhauser aggregate per
    constraint family with a continuation in rho (the method of before issue 14; conservative by up to
    log(rows)/rho, and it stopped at its iteration limit on cn18)."""
    if aggregation not in ("working_set", "ks"):
        raise InputError(f"unknown aggregation '{aggregation}' (working_set or ks)", entry="aggregation")
    with one_blas_thread(NUMPY_BLAS):  # SLSQP's small dense subproblems (padopt.optimise.blas)
        if aggregation == "ks":
            return _solve_scipy_ks(problem, x0, max_iterations, rho, 1e-9 if ftol is None else ftol, progress)
        return _solve_scipy_working_set(problem, x0, max_iterations, WORKING_FTOL if ftol is None else ftol, progress)


def _solve_scipy_working_set(problem: Problem, x0, max_iterations: int, ftol: float, progress) -> MethodResult:
    """SLSQP on a growing working set (_working_set_slsqp), again in elastic mode if it ends violating (at
    once when a round finds its rows incompatible, SLSQP_CANNOT_MEET)."""
    t0 = time.perf_counter()
    x = np.clip(np.asarray(x0, float), problem.lo, problem.hi)
    found = _working_set_slsqp(problem, x, False, max_iterations, ftol, progress)
    if violation(problem.margins(problem.evaluate(found.x).K), relative=True) > ELASTIC_RETRY_VIOLATION:
        # SLSQP stalls on constraints it cannot meet: again in elastic mode, the better by the merit kept
        elastic = _working_set_slsqp(problem, x, True, max_iterations, ftol, progress)
        if problem.penalised(elastic.x) < problem.penalised(found.x):
            found = replace(elastic, iterations=elastic.iterations + found.iterations,
                            message=f"elastic: {elastic.message}", history=found.history + elastic.history)
    return replace(found, wall_s=time.perf_counter() - t0)


def _working_set_slsqp(problem: Problem, x, elastic: bool, max_iterations: int, ftol: float,
                       progress) -> MethodResult:
    """SLSQP on a growing working set of the epigraph rows from x; elastic: with the slack s (see
    _WorkingSetFunctions), else s is held at 0."""
    t0 = time.perf_counter()
    rows = epigraph_rows(problem)
    dev, a, t = _epigraph_start(problem, x)
    K = problem.evaluate(x).K
    g = row_values(rows, dev, np.log(K), a, t)
    held = _working(g, rows, np.zeros(len(rows), bool))
    extra = [max(0.0, float(g[rows.family < len(FAMILIES)].max()))] if elastic else []  # the slack s
    lo = np.concatenate([problem.lo / X_SCALE, a - 5.0, [0.0] * (1 + len(extra))])
    hi = np.concatenate([problem.hi / X_SCALE, a + 5.0, [NEVER_BINDS] * (1 + len(extra))])
    z = np.concatenate([x / X_SCALE, a, [t], extra])
    history: list[float] = []
    iterations, message = 0, ""
    for round_ in range(WORKING_ROUNDS):
        working = np.flatnonzero(held)
        fns = _WorkingSetFunctions(problem, rows, working, elastic)
        if round_ and not elastic:  # (the round's first evaluation, which SLSQP then reads from fns)
            short = linearised_violation(-fns.constraints(z), -fns.jacobian(z), fns.on_slack > 0, lo - z, hi - z)
            if short > INCOMPATIBLE_ROWS_TOL:
                message = (f"the rows of working set {round_ + 1}, linearised, cannot be met within the bounds "
                           f"(short by {short:.3g}): elastic mode next")
                break
        res = minimize(fns.objective, z, jac=True, method="SLSQP", bounds=list(zip(lo, hi)),
                       constraints=[{"type": "ineq", "fun": fns.constraints, "jac": fns.jacobian}],
                       callback=_StallStop(problem, history, progress, f"scipy SLSQP, {len(working)} rows",
                                           lambda zz: zz[:problem.n] * X_SCALE),
                       options={"maxiter": max_iterations, "ftol": ftol})
        z = np.clip(res.x, lo, hi)
        iterations += int(res.nit)
        message = f"{res.message} ({round_ + 1} working set(s), {len(working)} of {len(rows)} rows)"
        x, a, t, slack = fns.split(z)
        K = problem.evaluate(x).K
        g = row_values(rows, problem.deviation(K), np.log(K), a, t) - (rows.family < len(FAMILIES)) * slack
        if not elastic and res.status in SLSQP_CANNOT_MEET and \
                violation(problem.margins(K), relative=True) > ELASTIC_RETRY_VIOLATION:
            message = f"{res.message}, constraints violated: elastic mode next ({round_ + 1} working set(s))"
            break  # SLSQP found its linearised rows incompatible: more rounds only repeat it
        if not (g[~held] > FEASIBILITY_TOL).any():
            break
        held = _working(g, rows, held & (g >= -FEASIBILITY_TOL))  # the previous set's active rows stay
    return MethodResult(np.clip(x, problem.lo, problem.hi), iterations, message, time.perf_counter() - t0,
                        tuple(history))


def _solve_scipy_ks(problem: Problem, x0, max_iterations: int, rho, ftol: float, progress) -> MethodResult:
    """SLSQP with exact gradients on KS aggregates, with a continuation in the aggregation parameter."""
    t0 = time.perf_counter()
    x = np.clip(np.asarray(x0, float), problem.lo, problem.hi)
    iterations = 0
    history: list[float] = []
    message = ""
    for r in rho:
        fns = _SlsqpFunctions(problem, r)
        res = minimize(fns.objective, x, jac=True, method="SLSQP", bounds=list(zip(problem.lo, problem.hi)),
                       constraints=[{"type": "ineq", "fun": fns.constraints, "jac": fns.jacobian}],
                       callback=_StallStop(problem, history, progress, f"scipy SLSQP rho={r:g}"),
                       options={"maxiter": max_iterations, "ftol": ftol})
        x = np.clip(res.x, problem.lo, problem.hi)
        iterations += int(res.nit)
        message = str(res.message)
    return MethodResult(x, iterations, message, time.perf_counter() - t0, tuple(history))


def solve_global(problem: Problem, x0, max_iterations: int = 30, seed: int = 0, progress=None) -> MethodResult:
    """scipy.optimize.differential_evolution over the variables (class values), exact penalised objective,
    polished by SLSQP from the best member."""
    t0 = time.perf_counter()
    history = []

    def record(xk, convergence=None):
        history.append(problem.penalised(xk))
        if progress:
            progress(f"scipy differential evolution: {history[-1]:.4f}")

    res = differential_evolution(problem.penalised, list(zip(problem.lo, problem.hi)), maxiter=max_iterations,
                                 popsize=8, seed=seed, x0=np.clip(x0, problem.lo, problem.hi), tol=1e-6,
                                 polish=False, callback=record)
    polished = solve_scipy(problem, res.x, max_iterations=30)
    x = polished.x if problem.penalised(polished.x) <= res.fun else res.x
    return MethodResult(x, int(res.nit) + polished.iterations, f"{res.message}; polished: {polished.message}",
                        time.perf_counter() - t0, tuple(history) + polished.history)


# ---- CasADi / IPOPT ---------------------------------------------------------------------------------------
# two IPOPT solves at once in one process are not safe (MUMPS' Fortran state: "array already allocated",
# casadi issue 3456), so every solve holds this lock; threads may still run IPOPT beside other work
IPOPT_LOCK = threading.Lock()
# MUMPS' fill-reducing ordering for IPOPT's KKT systems: QAMD (mumps_pivot_order 6) instead of MUMPS' automatic
# choice (7). On cn18's continuous stage (2,170 variables, 1,856 equalities, 6,496 inequalities, 60,000
# Jacobian entries; the limited-memory Hessian's low-rank update adds solves with each factor) QAMD takes the
# stage from 2.12 to 1.55 s with the same 26 iterations and optimum (benchmarks/bench_optimiser_stages.py,
# "MUMPS ordering"). Measured on the same stage: AMD (0) as fast as QAMD; METIS (5) and PORD (4) as slow as
# the automatic choice; AMF (2) 5.1-5.4 s.
IPOPT_LINEAR_SOLVER = {"ipopt.linear_solver": "mumps", "ipopt.mumps_pivot_order": 6}


class _StiffnessJacobian(ca.Callback):
    """(x, K) -> dK/dx / K_SCALE in a fixed sparsity."""

    def __init__(self, name, problem: Problem, sparsity, rows, cols, opts=None):
        ca.Callback.__init__(self)
        self.problem, self.sparsity, self.rows, self.cols = problem, sparsity, rows, cols
        self._last = None  # (x bytes, the Jacobian as a DM) of the last call
        self._order = None  # (indptr, indices, order): a CSR pattern and where casadi's entries sit in its data
        self.construct(name, opts or {})

    def _entries(self, J) -> np.ndarray:
        """J's entries in casadi's storage order. The Problem's kept dK/dx has one CSR pattern for the whole
        solve, so its permutation onto the callback's pattern is found once (entries_at) and then reused
        while the pattern recurs: a gather instead of a search per call."""
        if not sp.issparse(J):
            return entries_at(J, self.rows, self.cols)
        J = sp.csr_matrix(J)
        o = self._order
        if o is None or not (np.array_equal(o[0], J.indptr) and np.array_equal(o[1], J.indices)):
            position = sp.csr_matrix((np.arange(1, J.nnz + 1, dtype=float), J.indices, J.indptr), shape=J.shape)
            at = entries_at(position, self.rows, self.cols).astype(np.int64) - 1  # -1: J stores nothing there
            o = self._order = (J.indptr.copy(), J.indices.copy(), at)
        at = o[2]
        return np.where(at >= 0, J.data[np.maximum(at, 0)], 0.0)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.problem.n, 1) if i == 0 else ca.Sparsity.dense(len(self.problem.points), 1)

    def get_sparsity_out(self, i):
        return self.sparsity

    def eval(self, arg):
        p = self.problem
        x = np.array(arg[0]).ravel()
        key = x.tobytes()
        if self._last is None or self._last[0] != key:  # casadi asks up to three times per IPOPT iteration
            J = rows_divided(p.evaluate(x, gradient=True, sparse=p.sparse_gradient).dK, K_SCALE)
            self._last = (key, ca.DM(self.sparsity, self._entries(J)))
        return [self._last[1]]


class _Stiffness(ca.Callback):
    """x ((kN/mm)/m) -> K / K_SCALE at every point of the problem, with the exact Jacobian."""

    def __init__(self, name, problem: Problem, pattern, opts=None):
        ca.Callback.__init__(self)
        self.problem = problem
        self.sparsity = ca.Sparsity(len(problem.points), problem.n, pattern.indptr.tolist(), pattern.indices.tolist())
        self.rows, self.cols = _csc_entries(pattern)
        self.construct(name, opts or {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.problem.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(len(self.problem.points), 1)

    def eval(self, arg):
        # the gradient with the value: IPOPT asks for the Jacobian at almost every point whose values it asks
        # for, and one gradient evaluation (which holds K) costs less than a value and a gradient apart
        p = self.problem
        return [p.evaluate(np.array(arg[0]).ravel(), gradient=True, sparse=p.sparse_gradient).K / K_SCALE]

    def has_jacobian(self):
        return True

    # the Jacobian's sparsity declared: without it casadi takes a black box's Jacobian as dense, and IPOPT
    # then factors a KKT system with every point x plate entry (575,360 instead of 175,000 on cn18)
    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.sparsity

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _StiffnessJacobian(name, self.problem, self.sparsity, self.rows, self.cols, opts)
        return self._jacobian  # keep a reference alive


def stiffness_callback(problem: Problem, pattern: sp.csc_matrix) -> ca.Callback:
    """x ((kN/mm)/m) -> K / K_SCALE at every point, with the exact adjoint Jacobian in the fixed sparsity
    `pattern` (scipy csc: a pad's influence vanishes beyond the gradient window)."""
    return _Stiffness("stiffness", problem, pattern)


def _csc_entries(pattern):
    """(row, col) of every stored entry of a csc matrix, in storage order."""
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    return pattern.indices, cols


def nonzero_pattern(J) -> sp.csc_matrix:
    """The csc pattern of J's nonzero entries (dense array or scipy.sparse matrix)."""
    if sp.issparse(J):
        P = sp.csc_matrix(J, copy=True)
        P.eliminate_zeros()
        P.data = np.ones(P.nnz, bool)
        return P
    return sp.csc_matrix(J != 0.0)


def entries_at(J, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """J[rows, cols] of a dense array or a scipy.sparse matrix (0 where a sparse J stores nothing)."""
    if not sp.issparse(J):
        return J[rows, cols]
    J = sp.csc_matrix(J)
    if J.nnz == 0:
        return np.zeros(len(rows))
    J.sort_indices()
    m = J.shape[0]
    stored = np.repeat(np.arange(J.shape[1], dtype=np.int64), np.diff(J.indptr)) * m + J.indices
    wanted = np.asarray(cols, np.int64) * m + np.asarray(rows, np.int64)
    at = np.minimum(np.searchsorted(stored, wanted), len(stored) - 1)
    return np.where(stored[at] == wanted, J.data[at], 0.0)


@dataclass(frozen=True)
class _Nlp:
    """IPOPT's problem: variables z = [x / X_SCALE, (K / K_SCALE), a, t, (s)], objective f, rows lbg <= g <= ubg;
    s >= 0 the elastic slack of the few-variable formulation."""

    z: ca.MX
    f: ca.MX
    g: ca.MX
    lbg: np.ndarray
    ubg: np.ndarray
    n_rails: int


def _casadi_objective(problem: Problem, x, dev, t):
    """The objective (rms of dev, or the epigraph variable t of its family's worst value) plus the
    regularisation, x in (kN/mm)/m."""
    f = ca.sqrt(ca.sumsqr(dev) / dev.numel() + 1e-12) if problem.objective.family is None else t
    reg = problem.regularisation
    if reg.weight:
        r = (x - ca.DM(reg.x_ref)) / ca.DM(reg.x_ref)
        f = f + reg.weight * ca.dot(ca.DM(reg.shares()), r * r)
    return f


@dataclass(frozen=True)
class _Symbols:
    """IPOPT's variables and the expressions every formulation builds its rows from."""

    xs: ca.MX  # pad moduli / X_SCALE: O(1) for the quasi-Newton model
    x: ca.MX  # pad moduli ((kN/mm)/m)
    Kv: ca.MX  # stiffness / K_SCALE at every point: variables (use_k) or the callback's values
    a: ca.MX  # per rail, the log of its minimum stiffness
    t: ca.MX  # the objective family's worst value
    dev: ca.MX  # K / K_plain - 1
    logK: ca.MX
    rails: list


def _casadi_symbols(problem: Problem, f_K, use_k: bool) -> _Symbols:
    xs = ca.MX.sym("x", problem.n)
    x = xs * X_SCALE
    Kv = ca.MX.sym("K", len(problem.points)) if use_k else f_K(x)
    rails = list(problem.rails.values())
    K = Kv * K_SCALE
    return _Symbols(xs, x, Kv, ca.MX.sym("a", len(rails)), ca.MX.sym("t"), K / ca.DM(problem.K_plain) - 1,
                    ca.log(K), rails)


def _casadi_nlp(problem: Problem, f_K, use_k: bool, elastic: bool = True) -> _Nlp:
    """Every constraint row; epigraph variables a (log of each rail's minimum stiffness) and t (the
    objective's family worst value). use_k: the K variables (many plates); else the rows in x, elastic
    unless `elastic` is False (then hard rows, as before issue 14's elastic class stage)."""
    if not use_k and elastic:
        return _casadi_elastic_nlp(problem, f_K)
    s = problem.settings
    family = problem.objective.family
    m = len(problem.points)
    v = _casadi_symbols(problem, f_K, use_k)
    xs_, x, Kv, a, t, dev, logK, rails = v.xs, v.x, v.Kv, v.a, v.t, v.dev, v.logK, v.rails
    if use_k:
        g, lbg, ubg = [Kv - f_K(x)], [0.0] * m, [0.0] * m  # the band is a bound on the K variables
    else:
        g, lbg, ubg = [dev], [-s.band_limit] * m, [s.band_limit] * m
    log_r = float(np.log(s.ratio_max))
    for r, idx in enumerate(rails):
        li = logK[idx.tolist()]
        g.append(li - a[r])  # a_r <= log K_i <= a_r + log(limit)
        lbg += [0.0] * len(idx)
        ubg += [log_r] * len(idx)
        if family == "variation":
            g.append(li - a[r] - t)
            lbg += [-np.inf] * len(idx)
            ubg += [0.0] * len(idx)
    if len(problem.pairs):
        g.append(logK[problem.pairs[:, 0].tolist()] - logK[problem.pairs[:, 1].tolist()])
        lbg += [-np.inf] * len(problem.pairs)
        ubg += [log_r] * len(problem.pairs)
    if family == "band":
        g += [dev - t, -dev - t]
        lbg += [-np.inf] * (2 * m)
        ubg += [0.0] * (2 * m)
    f = _casadi_objective(problem, x, dev, t)
    z = ca.vertcat(xs_, Kv, a, t) if use_k else ca.vertcat(xs_, a, t)
    return _Nlp(z, f, ca.vertcat(*g), np.array(lbg, float), np.array(ubg, float), len(rails))


def _casadi_elastic_nlp(problem: Problem, f_K) -> _Nlp:
    """The few-variable (class) formulation in elastic mode: every constraint row reads g_r <= limit + s with
    one slack s >= 0 that the objective pays PENALTY * s for (the exact l1 penalty of the convex method's
    merit and SciPy's elastic mode), so an infeasible class problem (6 classes cannot meet cn18's default
    limits) ends at its least violation instead of IPOPT's infeasibility exit after its restoration phase.
    Rows: band |dev| <= band + s (for the maxdev objective t <= band + s, t already bounding |dev|), each
    rail's ratio log K - a_r in [0, log r + s], inner/stock log ratios <= log r + s."""
    st = problem.settings
    family = problem.objective.family
    m = len(problem.points)
    v = _casadi_symbols(problem, f_K, use_k=False)
    xs_, x, a, t, dev, logK, rails = v.xs, v.x, v.a, v.t, v.dev, v.logK, v.rails
    slack = ca.MX.sym("s")
    log_r = float(np.log(st.ratio_max))
    g, lbg, ubg = [], [], []

    def rows(expr, lower, upper, count):
        g.append(expr)
        lbg.extend([lower] * count)
        ubg.extend([upper] * count)

    if family == "band":
        rows(ca.vertcat(dev - t, -dev - t), -np.inf, 0.0, 2 * m)
        rows(t - slack, -np.inf, st.band_limit, 1)
    else:
        rows(ca.vertcat(dev - slack, -dev - slack), -np.inf, st.band_limit, 2 * m)
    for r, idx in enumerate(rails):
        li = logK[idx.tolist()]
        rows(li - a[r], 0.0, np.inf, len(idx))  # a_r: the rail's minimum log K
        rows(li - a[r] - slack, -np.inf, log_r, len(idx))
        if family == "variation":
            rows(li - a[r] - t, -np.inf, 0.0, len(idx))
    if len(problem.pairs):
        rows(logK[problem.pairs[:, 0].tolist()] - logK[problem.pairs[:, 1].tolist()] - slack, -np.inf, log_r,
             len(problem.pairs))
    f = _casadi_objective(problem, x, dev, t)
    f = f + PENALTY * slack
    return _Nlp(ca.vertcat(xs_, a, t, slack), f, ca.vertcat(*g), np.array(lbg, float), np.array(ubg, float),
                len(rails))


def _casadi_start(problem: Problem, x_start, e0, use_k: bool, elastic: bool = True):
    """(z0, lower bounds, upper bounds) of IPOPT's variables from the start x and its evaluation e0."""
    s = problem.settings
    rails = list(problem.rails.values())
    logK0 = np.log(e0.K)
    a0 = [logK0[idx].min() for idx in rails]
    t_start = problem.objective_value(e0.K)
    if problem.objective.family == "variation":
        t_start = float(np.log(t_start))
    free = [-np.inf] * len(rails), [np.inf] * len(rails)
    if use_k:
        band_lo = problem.K_plain * (1 - s.band_limit) / K_SCALE
        band_hi = problem.K_plain * (1 + s.band_limit) / K_SCALE
        z0 = np.concatenate([x_start / X_SCALE, np.clip(e0.K / K_SCALE, band_lo, band_hi), a0, [t_start]])
        lbz = np.concatenate([problem.lo / X_SCALE, band_lo, free[0], [0.0]])
        ubz = np.concatenate([problem.hi / X_SCALE, band_hi, free[1], [np.inf]])
    else:
        z0 = np.concatenate([x_start / X_SCALE, a0, [t_start]])
        lbz = np.concatenate([problem.lo / X_SCALE, free[0], [0.0]])
        ubz = np.concatenate([problem.hi / X_SCALE, free[1], [np.inf]])
        if elastic:  # the slack s >= 0 starts at the start's worst violation (in the rows' units)
            margins = problem.margins(e0.K)
            s0 = max([0.0, -margins["band"]["margin"]]
                     + [np.log(m["worst"] / m["limit"]) for m in (margins["variation"], margins["inner_to_stock"])])
            z0, lbz, ubz = np.append(z0, s0), np.append(lbz, 0.0), np.append(ubz, np.inf)
    return z0, lbz, ubz


def solve_casadi(problem: Problem, x0, max_iterations: int = 150, progress=None,
                 stiffness_variables: bool | None = None, elastic: bool = True) -> MethodResult:
    """IPOPT on the full constraint set, the evaluator as a casadi.Callback with the exact adjoint Jacobian;
    epigraph variables carry the max and min; limited-memory Hessian.

    Many variables (per plate): the stiffness at every point is a variable tied to the evaluator by an
    equality, so the Jacobian stays sparse and the band is a bound. Few variables (per class): the
    constraints are written in x directly (a small dense Jacobian), in elastic mode (_casadi_elastic_nlp)
    unless `elastic` is False."""
    t0 = time.perf_counter()
    x_start = np.clip(np.asarray(x0, float), problem.lo, problem.hi)
    e0 = problem.evaluate(x_start, gradient=True, sparse=problem.sparse_gradient)
    f_K = stiffness_callback(problem, nonzero_pattern(e0.dK))
    use_k = problem.n > 50 if stiffness_variables is None else stiffness_variables
    nlp = _casadi_nlp(problem, f_K, use_k, elastic)
    log = bool(os.environ.get("PADOPT_IPOPT_LOG"))
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": max_iterations,
            "ipopt.print_level": 5 if log else 0, "print_time": False,
            "ipopt.tol": 1e-5, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
            "ipopt.mu_strategy": "adaptive", "ipopt.sb": "yes", **IPOPT_LINEAR_SOLVER,
            **({"ipopt.print_timing_statistics": "yes"} if log else {})}
    solver = ca.nlpsol("pads", "ipopt", {"x": nlp.z, "f": nlp.f, "g": nlp.g}, opts)
    z0, lbz, ubz = _casadi_start(problem, x_start, e0, use_k, elastic)
    # one IPOPT solve at a time in the process (see IPOPT_LOCK); MUMPS' BLAS on one thread (padopt.optimise.blas)
    with IPOPT_LOCK, one_blas_thread(CASADI_BLAS):
        sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=nlp.lbg, ubg=nlp.ubg)
    stats = solver.stats()
    xs = np.clip(np.array(sol["x"]).ravel()[: problem.n] * X_SCALE, problem.lo, problem.hi)
    history = (problem.objective_value(problem.evaluate(xs).K),)
    if progress:
        progress(f"casadi IPOPT: {stats.get('return_status')}, objective {history[-1]:.4f}")
    return MethodResult(xs, int(stats.get("iter_count", 0)), str(stats.get("return_status")),
                        time.perf_counter() - t0, history)


# ---- sequential convex programming ------------------------------------------------------------------------
STEP_VIOLATION_TOL = 1e-6  # relative constraint violation under which a small step certifies convergence
# The step model leaves out, in each point's row of dK/dx, the smallest entries whose summed influence over the
# trust region is within this fraction of K (step_model_jacobian): the linear model of each K_i moves by at
# most 1e-5 of K_i, which is below the stopping test's resolution (tol = 1e-3 of a merit of about 0.045, i.e.
# 4.5e-5 in the deviation). Over a trust region of 4 (kN/mm)/m on cn18 it keeps 20,600 of the 45,093 entries.
STEP_MODEL_TOLERANCE = 1e-5
# Clarabel on the step problems. QDLDL: measured 5x faster than the supernodal default (2 cores). Gap and
# feasibility tolerances 1e-6 (default 1e-8) and no equilibration: the step is only a proposal that the exact
# merit test accepts or not, and the method stops on a predicted improvement of 1e-3 of the merit, so a step
# solved to 1e-6 is 1000 times finer than it needs. On cn18's continuous stage this takes the interior-point
# iterations per step from 32-67 to 14-25 (total 2.5 -> 1.3 s) and the optimum moves by 3e-7 in the objective
# (0.0451772 -> 0.0451775, within the stopping tolerance of 4.5e-5); equilibration on, the same tolerances
# took 21-33 iterations.
# Iterative refinement off: refining each KKT solve to 1e-13 took 37 % of Clarabel's time on cn18 (1.63 -> 1.03 s
# over the continuous stage's 8 steps), and without it a step takes 1-3 more interior-point iterations; the
# optimum moves by 2e-7 in the objective (the stage: 1.69 -> 1.30 s, benchmarks/bench_optimiser_stages.py).
CLARABEL_SETTINGS = {"direct_solve_method": "qdldl", "equilibrate_enable": False, "tol_gap_abs": 1e-6,
                     "tol_gap_rel": 1e-6, "tol_feas": 1e-6, "iterative_refinement_enable": False}
# The rms objective's step has a second-order cone over every point's y: without iterative refinement Clarabel
# ended 5 of its 6 steps on cn18 "almost solved" and, on a restricted problem of row generation, without progress;
# with it, each solved (refinement alone did it; equilibration took 50-66 iterations).
CLARABEL_SETTINGS_SOC = {**CLARABEL_SETTINGS, "iterative_refinement_enable": True}


def clarabel_settings(step: "StepRows") -> dict:
    """Clarabel's settings for a step problem: CLARABEL_SETTINGS, or CLARABEL_SETTINGS_SOC with an rms term."""
    return CLARABEL_SETTINGS if step.lsq is None else CLARABEL_SETTINGS_SOC


@dataclass(frozen=True)
class LeastSquares:
    """The rms objective's linearised deviation: ||weight * y - target|| / sqrt(count), y = z[first:]."""

    weight: np.ndarray
    target: np.ndarray
    first: int
    count: int


@dataclass(frozen=True)
class StepRows:
    """The linearised step over z = [dx (n), y (m) = J dx / K_SCALE, a (one per rail), t, slack]:
    inequalities G z <= h, equality E z = 0, bounds lb <= z <= ub, cost c.z (+ lsq for rms). key: one
    integer per row of G naming the constraint it models (its family block and point or pair), the same at
    every step of one Problem, so that a later step can start from the rows that bound an earlier one."""

    G: sp.csr_matrix
    h: np.ndarray
    E: sp.csr_matrix
    c: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    lsq: LeastSquares | None
    key: np.ndarray


class _RowBuilder:
    """Collects rows ycoef*y[pts] (+ ycoef2*y[pts2]) + a_coef*a[a_idx] + t_coef*t + s_coef*slack <= rhs.
    Each call to add is one block of rows; a row's key is block * key_stride + its element (the point, or
    the pair for rows over two points)."""

    def __init__(self, iy: int, ia: int, it: int, isl: int, key_stride: int):
        self.iy, self.ia, self.it, self.isl = iy, ia, it, isl
        self.rows, self.cols, self.vals, self.h, self.keys = [], [], [], [], []
        self.count = 0
        self.blocks, self.key_stride = 0, key_stride

    def add(self, pts, ycoef, rhs, a_idx=None, a_coef=0.0, t_coef=0.0, s_coef=-1.0, pts2=None, ycoef2=None,
            element=None):
        k = len(pts)
        self.keys.append(self.blocks * self.key_stride + np.asarray(pts if element is None else element, np.int64))
        self.blocks += 1
        r = self.count + np.arange(k)
        parts = [(r, self.iy + pts, np.asarray(ycoef) * K_SCALE)]  # y is in units of K_SCALE (N/m)
        if pts2 is not None:
            parts.append((r, self.iy + pts2, np.asarray(ycoef2) * K_SCALE))
        if a_idx is not None:
            parts.append((r, self.ia + a_idx, np.full(k, a_coef)))
        if t_coef:
            parts.append((r, np.full(k, self.it), np.full(k, t_coef)))
        if s_coef:
            parts.append((r, np.full(k, self.isl), np.full(k, s_coef)))
        for rr, cc, vv in parts:
            self.rows.append(rr)
            self.cols.append(cc)
            self.vals.append(np.broadcast_to(vv, (k,)).astype(float))
        self.h.append(np.broadcast_to(rhs, (k,)).astype(float))
        self.count += k

    def matrix(self, n_columns: int) -> sp.csr_matrix:
        return sp.csr_matrix((np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
                             shape=(self.count, n_columns))


@dataclass(frozen=True)
class _Screen:
    """Which rows of each family can bind anywhere in the trust region (sound screening, see step_rows)."""

    lower: np.ndarray  # bool per point
    upper: np.ndarray
    rail_min: list  # per rail: bool over its points
    rail_max: list
    pairs: np.ndarray  # bool per inner/stock pair
    band_plus: np.ndarray
    band_minus: np.ndarray


def trust_reach(problem: Problem, x, radius) -> np.ndarray:
    """|dx_j|max: the most each pad can move in the box |dx| <= radius within its bounds ((kN/mm)/m)."""
    return np.maximum(np.minimum(radius, problem.hi - x), np.minimum(radius, x - problem.lo))


def _screen(problem: Problem, K, J, reach, k0, L, log_r) -> _Screen:
    """Rows that cannot bind in the box |dx_j| <= reach_j (trust_reach) are left out: over the box the
    linearised relative change of K_i is at most rho_i = sum_j |J_ij| reach_j / K_i, so a row is kept only
    if it can be violated, or (for the rows sharing a free level a_r or t) if it can be the binding one of
    its family. The step problem's solution is the same with and without them."""
    st = problem.settings
    absJ = abs(J)
    rho = np.asarray(absJ @ reach).ravel() / K
    drho = k0 * rho  # bound on the change of K/Kp
    rails = list(problem.rails.values())
    rail_min = [L[i] - rho[i] <= np.min(L[i] + rho[i]) for i in rails]
    rail_max = [L[i] + rho[i] >= np.max(L[i] - rho[i]) for i in rails]
    if len(problem.pairs):
        i, j = problem.pairs[:, 0], problem.pairs[:, 1]
        pairs = L[i] - L[j] + rho[i] + rho[j] >= log_r
    else:
        pairs = np.zeros(0, bool)
    dev = np.abs(k0 - 1.0)
    floor = np.max(dev - drho)  # the band objective t is at least this anywhere in the box
    return _Screen(k0 - drho <= 1 - st.band_limit, 1.0 - K / (problem.K_plain * (1 + st.band_limit)) <= rho, rail_min, rail_max,
                   pairs, k0 - 1 + drho >= floor, 1 - k0 + drho >= floor)


def _all_rows(problem: Problem, m: int) -> _Screen:
    full = np.ones(m, bool)
    return _Screen(full, full, [np.ones(len(i), bool) for i in problem.rails.values()],
                   [np.ones(len(i), bool) for i in problem.rails.values()], np.ones(len(problem.pairs), bool), full, full)


def step_rows(problem: Problem, K, J, x, radius, screen: bool = True, model_tolerance: float | None = None) -> StepRows:
    """The step problem at x (stiffness K, Jacobian J = dK/dx) in a box trust region of `radius`: each row
    is the first-order model of one constraint (or epigraph) row, with slack on the constraints. Upper
    band rows are linearised in the compliance 1/K (conservative), all ratios in log K. J: a dense array or a
    scipy.sparse matrix (the Problem's sparse dK/dx for many variables); it enters the step sparsely.
    screen: leave out the rows that cannot bind in the trust region (_screen); the solution is unchanged.
    model_tolerance: the step model's truncation of J (step_model_jacobian; None: STEP_MODEL_TOLERANCE,
    0: every entry of J)."""
    st = problem.settings
    family = problem.objective.family
    n, m = problem.n, len(K)
    rails = list(problem.rails.values())
    nr = len(rails)
    iy, ia, it, isl = n, n + m, n + m + nr, n + m + nr + 1
    rows = _RowBuilder(iy, ia, it, isl, key_stride=max(m, len(problem.pairs)) + 1)
    Kp = problem.K_plain
    k0 = K / Kp
    L = np.log(K)
    log_r = np.log(st.ratio_max)
    reach = trust_reach(problem, x, radius)
    keep = _screen(problem, K, J, reach, k0, L, log_r) if screen else _all_rows(problem, m)
    p = np.flatnonzero(keep.lower)
    rows.add(p, -1.0 / Kp[p], k0[p] - (1 - st.band_limit))  # lower band: K + y >= (1 - band) Kp
    U = Kp * (1 + st.band_limit)
    # upper band on the compliance c = 1/K (convex in the pads): (c - y/K^2) U >= 1, conservative
    p = np.flatnonzero(keep.upper)
    rows.add(p, U[p] / K[p]**2, U[p] / K[p] - 1.0)
    for r, idx in enumerate(rails):
        lo_i, hi_i = idx[keep.rail_min[r]], idx[keep.rail_max[r]]
        rows.add(lo_i, -1.0 / K[lo_i], L[lo_i], np.full(len(lo_i), r), 1.0)  # a_r <= L + y/K
        rows.add(hi_i, 1.0 / K[hi_i], log_r - L[hi_i], np.full(len(hi_i), r), -1.0)  # L + y/K <= a_r + log r
        if family == "variation":
            rows.add(hi_i, 1.0 / K[hi_i], -L[hi_i], np.full(len(hi_i), r), -1.0, t_coef=-1.0, s_coef=0.0)
    if len(problem.pairs):
        i, j = problem.pairs[keep.pairs, 0], problem.pairs[keep.pairs, 1]
        rows.add(i, 1.0 / K[i], log_r - (L[i] - L[j]), pts2=j, ycoef2=-1.0 / K[j], element=np.flatnonzero(keep.pairs))
    if family == "band":
        p, q = np.flatnonzero(keep.band_plus), np.flatnonzero(keep.band_minus)
        rows.add(p, 1.0 / Kp[p], 1.0 - k0[p], t_coef=-1.0, s_coef=0.0)
        rows.add(q, -1.0 / Kp[q], k0[q] - 1.0, t_coef=-1.0, s_coef=0.0)
    nz = isl + 1
    J_model = step_model_jacobian(J, K, reach, model_tolerance)
    E = sp.hstack([rows_divided(J_model, K_SCALE), -sp.identity(m), sp.csr_matrix((m, nr + 2))]).tocsr()
    c = np.zeros(nz)
    c[isl] = 10.0
    if family is not None:
        c[it] = 1.0
    lb = np.concatenate([np.maximum(-radius, problem.lo - x), np.full(m + nr + 1, -np.inf), [0.0]])
    ub = np.concatenate([np.minimum(radius, problem.hi - x), np.full(m + nr + 2, np.inf)])
    lsq = LeastSquares(K_SCALE / Kp, 1.0 - k0, iy, m) if family is None else None
    step = StepRows(rows.matrix(nz), np.concatenate(rows.h), E, c, lb, ub, lsq, np.concatenate(rows.keys))
    return _used_points_only(step, n, m) if screen and lsq is None else step


def step_model_jacobian(J, K, reach, tolerance: float | None = None) -> sp.csr_matrix:
    """The step model's dK/dx: J (dense or sparse, N/m per (kN/mm)/m) without, in each row i, the smallest
    entries whose summed influence over the trust region, sum_j |J_ij| reach_j / K_i, stays within
    `tolerance` (STEP_MODEL_TOLERANCE). The linear model of every K_i over the box |dx_j| <= reach_j then
    differs from the untruncated one by at most tolerance * K_i: a bound, not an estimate. The step
    problem's cost falls with the entries (each point's entries couple the pads of its row in Clarabel's
    factor), and a small trust region needs few. reach in (kN/mm)/m, K in N/m."""
    tolerance = STEP_MODEL_TOLERANCE if tolerance is None else tolerance
    J = sp.csr_matrix(J)
    if tolerance <= 0 or J.nnz == 0:
        return J
    rows = np.repeat(np.arange(J.shape[0]), np.diff(J.indptr))
    influence = np.abs(J.data) * reach[J.indices] / K[rows]
    dropped = _smallest_within(J.indptr.astype(np.int64), influence, float(tolerance))
    data = np.where(dropped, 0.0, J.data)
    out = sp.csr_matrix((data, J.indices.copy(), J.indptr.copy()), shape=J.shape)
    out.eliminate_zeros()
    return out


@njit(cache=True, nogil=True)
def _smallest_within(indptr, influence, tolerance):
    """Per CSR row, the entries taken smallest first (ties in storage order) while their running sum of
    influence stays within tolerance. The running sum is carried over the rows and the row's start
    subtracted, as a cumulative sum over the rows' sorted entries would give it."""
    dropped = np.zeros(len(influence), np.bool_)
    total = 0.0
    for i in range(len(indptr) - 1):
        lo, hi = indptr[i], indptr[i + 1]
        start = total
        order = np.argsort(influence[lo:hi], kind="mergesort")
        for k in order:
            total += influence[lo + k]
            dropped[lo + k] = total - start <= tolerance
    return dropped


def _used_points_only(step: StepRows, n: int, m: int) -> StepRows:
    """The step problem without the y variables (and their defining rows E) of points that no row uses."""
    used = np.flatnonzero(np.diff(step.G[:, n:n + m].tocsc().indptr) > 0)
    cols = np.concatenate([np.arange(n), n + used, np.arange(n + m, step.G.shape[1])])
    G = step.G.tocsc()[:, cols].tocsr()
    E = step.E[used][:, cols]
    return StepRows(G, step.h, E, step.c[cols], step.lb[cols], step.ub[cols], None, step.key)


@dataclass(frozen=True)
class SolvedStep:
    """One solve of a step problem: z (None: no solution), the optimal value of c.z + the regularisation
    (+ the rms term), the status in cvxpy's words (optimal, optimal_inaccurate, infeasible, ...) and
    Clarabel's interior-point iterations."""

    z: np.ndarray | None
    value: float
    status: str
    iterations: int


def _regularisation_quadratic(x, reg: Regularisation, n_z: int):
    """The regularisation w sum_i share_i ((x + dx - x_ref)/x_ref)_i^2 over z = [dx, ...] as
    1/2 z'Pz + q'z + constant."""
    n = len(x)
    weight = np.zeros(n_z)
    q = np.zeros(n_z)
    if not reg.weight:
        return sp.csc_matrix((n_z, n_z)), q, 0.0
    value, q[:n] = reg.term(x)  # the quadratic's value and gradient at dx = 0
    weight[:n] = reg.curvature()
    return sp.diags(weight, format="csc"), q, value


def step_problem_cvxpy(step: StepRows, x, reg: Regularisation) -> cp.Problem:
    """The step problem at x stated in cvxpy: minimise c.z (+ the rms term, + the regularisation
    w sum_i share_i ((x + dx - x_ref)/x_ref)_i^2) s.t. G z <= h, E z = 0, lb <= z <= ub. The statement that
    solve_step_clarabel's conic data must equal (tests/test_step_rows.py); solve_convex(step_solver="cvxpy")
    solves it."""
    z = cp.Variable(len(step.c), name="z")
    obj = step.c @ z
    if reg.weight:
        n = len(x)
        obj = obj + reg.weight * cp.sum_squares(cp.multiply(np.sqrt(reg.shares()) / reg.x_ref, x + z[:n] - reg.x_ref))
    if step.lsq is not None:  # rms of the linearised deviation: ||(K + y)/Kp - 1|| / sqrt(m)
        q = step.lsq
        obj = obj + cp.norm(cp.multiply(q.weight, z[q.first:q.first + q.count]) - q.target, 2) / np.sqrt(q.count)
    lb, ub = step.lb, step.ub
    fl, fu = np.isfinite(lb), np.isfinite(ub)
    cons = [step.G @ z <= step.h, step.E @ z == 0, z[np.nonzero(fl)[0]] >= lb[fl], z[np.nonzero(fu)[0]] <= ub[fu]]
    return cp.Problem(cp.Minimize(obj), cons)


def solve_step_cvxpy(step: StepRows, x, reg: Regularisation) -> SolvedStep:
    """The step problem solved by Clarabel through cvxpy (step_problem_cvxpy). A failure of Clarabel is
    returned as its status with z None, as solve_step_clarabel does."""
    prob = step_problem_cvxpy(step, x, reg)
    # An inaccurate solve (cvxpy warns, status optimal_inaccurate) is not an error here: the caller keeps a step only if
    # the exact merit improves; the status is counted and reported instead of printed.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        try:
            prob.solve(solver=cp.CLARABEL, **clarabel_settings(step))
        except cp.error.SolverError as exc:
            return SolvedStep(None, np.nan, f"solver_error: {exc}", 0)
    z = prob.variables()[0].value
    return SolvedStep(None if z is None else np.asarray(z), float(prob.value) if z is not None else np.nan,
                      prob.status, int(prob.solver_stats.num_iters or 0))


# Clarabel's statuses in cvxpy's words (cvxpy's Clarabel interface); a solution is read only for the first two.
_CLARABEL_STATUS = {"Solved": cp.OPTIMAL, "AlmostSolved": cp.OPTIMAL_INACCURATE, "PrimalInfeasible": cp.INFEASIBLE,
                    "DualInfeasible": cp.UNBOUNDED, "AlmostPrimalInfeasible": cp.INFEASIBLE_INACCURATE,
                    "AlmostDualInfeasible": cp.UNBOUNDED_INACCURATE, "MaxIterations": cp.USER_LIMIT,
                    "MaxTime": cp.USER_LIMIT}


def step_conic_data(step: StepRows, x, reg: Regularisation):
    """The step problem as Clarabel's data (P, q, A, b, cones, constant): minimise 1/2 z'Pz + q'z + constant
    s.t. A z + s = b, s in the cones, over z = [the step's z (, u)]: the zero cone for E z = 0, the
    nonnegative cone for G z <= h and the finite bounds, and for the rms term an epigraph u >= ||W y - r||
    (the second-order cone, cost 1/sqrt(m)). The same problem as step_problem_cvxpy, without cvxpy's
    compilation (about 10 ms a solve on cn18, as much as Clarabel's own solve of a row-generation round)."""
    n_step = len(step.c)
    lsq = step.lsq
    n_z = n_step + (lsq is not None)
    P, q, constant = _regularisation_quadratic(x, reg, n_z)
    q[:n_step] += step.c
    fl, fu = np.flatnonzero(np.isfinite(step.lb)), np.flatnonzero(np.isfinite(step.ub))
    identity = sp.identity(n_z, format="csr")
    widen = (lambda M: sp.hstack([M, sp.csr_matrix((M.shape[0], 1))])) if lsq is not None else (lambda M: M)
    blocks = [widen(step.E), widen(step.G), -identity[fl], identity[fu]]
    b = [np.zeros(step.E.shape[0]), step.h, -step.lb[fl], step.ub[fu]]
    cones = [clarabel.ZeroConeT(step.E.shape[0]), clarabel.NonnegativeConeT(len(step.h) + len(fl) + len(fu))]
    if lsq is not None:  # s = [u; W y - r] in the second-order cone: A = [-e_u; -W at y], b = [0; -r]
        rows = np.arange(lsq.count + 1)
        cols = np.concatenate([[n_step], lsq.first + np.arange(lsq.count)])
        blocks.append(sp.csr_matrix((-np.concatenate([[1.0], lsq.weight]), (rows, cols)), shape=(lsq.count + 1, n_z)))
        b.append(np.concatenate([[0.0], -lsq.target]))
        cones.append(clarabel.SecondOrderConeT(lsq.count + 1))
        q[n_step] = 1.0 / np.sqrt(lsq.count)
    return P, q, sp.vstack(blocks, format="csc"), np.concatenate(b), cones, constant


def solve_step_clarabel(step: StepRows, x, reg: Regularisation) -> SolvedStep:
    """The step problem solved by Clarabel on its conic data (step_conic_data), with clarabel_settings."""
    P, q, A, b, cones, constant = step_conic_data(step, x, reg)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for name, value in clarabel_settings(step).items():
        setattr(settings, name, value)
    result = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    status = _CLARABEL_STATUS.get(str(result.status), f"solver_error: {result.status}")
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return SolvedStep(None, np.nan, status, int(result.iterations))
    z = np.asarray(result.x)[:len(step.c)]
    return SolvedStep(z, float(result.obj_val) + constant, status, int(result.iterations))


STEP_SOLVERS = {"clarabel": solve_step_clarabel, "cvxpy": solve_step_cvxpy}


@dataclass(frozen=True)
class StepSolution:
    """One step problem solved (solve_step_rows): the pads' change dx ((kN/mm)/m; None: no solution), the
    step model's optimal value, the status of the last solve, the solves, the rows of the last one, the
    keys (StepRows.key) of the rows to start the next step from (_carried), Clarabel's interior-point
    iterations over the solves, and z."""

    dx: np.ndarray | None
    value: float
    status: str
    solves: int
    rows: int
    carried: np.ndarray
    interior_point_iterations: int
    z: np.ndarray | None  # the whole step problem's variables at the solution (dx, every y, the levels, slack)


# Row generation on the step problem (solve_step_rows). A row left out and violated by more than this at the
# restricted solution joins the working set: Clarabel meets the rows it holds to its feasibility tolerance
# (CLARABEL_SETTINGS, 1e-6), and a row is a deviation or the log of a ratio, so 1e-6 is 1e-4 %.
ROW_GENERATION_TOL = 1e-6
# Rows within this of binding at one step's solution start the next step's working set (measured on cn18:
# 1e-4 holds 120-140 rows, 1e-3 about 300, of 8,400 after screening).
BINDING_MARGIN = 1e-3
# ... and the rows of its working set within this of binding: a row a step needed to hold its solution in
# place tends to be needed again (cn18: the later steps then take one or two solves instead of two or three).
KEPT_MARGIN = 1e-2
ROW_GENERATION_SOLVES = 12  # restricted solves per step, at most; then the whole step problem is solved


def _carried(residual: np.ndarray, working: np.ndarray) -> np.ndarray:
    """The rows a step hands to the next (by key): within BINDING_MARGIN of binding, or in its working set
    and within KEPT_MARGIN. residual: G z - h at the step's solution."""
    return (residual >= -BINDING_MARGIN) | (working & (residual >= -KEPT_MARGIN))


def _restricted(step: StepRows, keep: np.ndarray, n: int) -> StepRows:
    """The step problem with only the rows `keep` (and, without an rms term, only the y they use)."""
    sub = StepRows(step.G[keep], step.h[keep], step.E, step.c, step.lb, step.ub, step.lsq, step.key[keep])
    return sub if step.lsq is not None else _used_points_only(sub, n, step.E.shape[0])


def _whole_point(step: StepRows, n: int, z_restricted: np.ndarray) -> np.ndarray:
    """z of the whole step problem at a restricted solution: its dx and levels, and every y = J dx (E z = 0)."""
    tail = len(step.c) - n - step.E.shape[0]  # the rail levels a, t and the slack
    dx = z_restricted[:n]
    return np.concatenate([dx, step.E[:, :n] @ dx, z_restricted[len(z_restricted) - tail:]])


def _first_rows(step: StepRows, n: int) -> np.ndarray:
    """The rows a working set starts from without an earlier step: every constraint row without a level
    that dx = 0 violates (h < 0), and for each free level (a rail's a_r, the objective's t) and each sign
    of its coefficient the row that bounds it most at dx = 0 (the least h), so every level is bounded."""
    G = step.G.tocsc()
    levels = range(n + step.E.shape[0], len(step.c) - 1)  # every column after the y but the slack
    keep = np.zeros(G.shape[0], bool)
    has_level = np.zeros(G.shape[0], bool)
    for j in levels:
        r, v = G.indices[G.indptr[j]:G.indptr[j + 1]], G.data[G.indptr[j]:G.indptr[j + 1]]
        has_level[r] = True
        for side in (v > 0, v < 0):
            if side.any():
                keep[r[side][np.argmin(step.h[r[side]])]] = True
    return keep | (~has_level & (step.h < 0))


def solve_step_rows(step: StepRows, x, reg: Regularisation, start=None, solver: str = "clarabel") -> StepSolution:
    """The step problem by row generation. It is solved on a working set of its rows (_first_rows, and the
    rows whose keys are in `start`: those an earlier step handed on, _carried); every row left out is then
    evaluated at the solution, the violated ones join the set, and it is solved again, until none is.
    The restricted problem is a relaxation of the whole, so its optimum, once it meets every row, is an
    optimum of the whole problem: the same optimal value as one solve of every row within Clarabel's
    tolerances, though not always the same dx (the regularisation is strictly convex in dx but too weak to
    fix it to that accuracy), from a few small solves (on cn18 190-4,100 rows, median 680, of 2,900-8,500). After
    ROW_GENERATION_SOLVES restricted solves, or one without a solution (a relaxation can be unbounded),
    the whole problem is solved. solver: a key of STEP_SOLVERS."""
    solve = STEP_SOLVERS[solver]
    n = len(x)
    keep = _first_rows(step, n)
    if start is not None:
        keep |= np.isin(step.key, start)
    iterations, solves = 0, 0
    while solves < ROW_GENERATION_SOLVES and not keep.all():
        solved = solve(_restricted(step, keep, n), x, reg)
        solves += 1
        iterations += solved.iterations
        if solved.z is None:
            break
        whole = _whole_point(step, n, solved.z)
        residual = step.G @ whole - step.h
        violated = (residual > ROW_GENERATION_TOL) & ~keep
        if not violated.any():
            return StepSolution(whole[:n], solved.value, solved.status, solves, int(keep.sum()),
                                step.key[_carried(residual, keep)], iterations, whole)
        keep |= violated
    solved = solve(step, x, reg)
    iterations += solved.iterations
    if solved.z is None:
        return StepSolution(None, np.nan, solved.status, solves + 1, len(step.h), np.zeros(0, np.int64), iterations,
                            None)
    residual = step.G @ solved.z - step.h
    return StepSolution(solved.z[:n], solved.value, solved.status, solves + 1, len(step.h),
                        step.key[_carried(residual, np.ones(len(residual), bool))], iterations, solved.z)


class _Merit:
    """The convex method's exact merit: objective + regularisation + mu * relative violation."""

    def __init__(self, problem: Problem, mu: float = 10.0):
        self.problem, self.mu = problem, mu

    def __call__(self, z) -> tuple[float, float]:
        K = self.problem.evaluate(z).K
        margins = self.problem.margins(K)
        viol = violation(margins, relative=True)
        return self.problem.objective_value(K, margins) + self.problem.regularisation_term(z)[0] + self.mu * viol, viol


def _stop_message(viol: float, predicted: float, phi: float, radius: float, tol: float) -> str | None:
    if viol <= STEP_VIOLATION_TOL and predicted <= tol * max(abs(phi), 1e-12):
        return "converged: certified step (predicted improvement below tolerance, constraints met)"
    if radius < tol:
        return "stopped: trust region below tolerance" + ("" if viol <= STEP_VIOLATION_TOL else
                                                          ", constraints still violated")
    return None


def solve_convex(problem: Problem, x0, max_iterations: int = 40, radius: float = 20.0, tol: float = 1e-3,
                 progress=None, step_solver: str = "clarabel") -> MethodResult:
    """Sequential convex programming: at each step a QP (an SOCP for rms; an LP plus the regularisation)
    stated in cvxpy (step_problem_cvxpy) and solved by Clarabel, by row generation (solve_step_rows).
    step_solver "clarabel" (the default) hands Clarabel the problem's conic data directly
    (step_conic_data), "cvxpy" through cvxpy's compilation: the same problem, 10 ms more a solve.

    Upper stiffness bounds (K <= U) are imposed on the linearised compliance c = 1/K, which is convex in
    the pad moduli (K(k) is affine in k), so the linearisation under-estimates c and the step can only
    satisfy them conservatively; lower bounds and the ratio constraints (log form) are linearised, and a
    box trust region with an exact merit test keeps the steps honest. Stops on a small certified step:
    the predicted improvement below `tol` (relative) with the true constraints met, or the trust region
    below `tol` ((kN/mm)/m)."""
    if step_solver not in STEP_SOLVERS:
        raise InputError(f"unknown step solver '{step_solver}' ({' or '.join(STEP_SOLVERS)})", entry="step_solver")
    t0 = time.perf_counter()
    x = np.clip(np.asarray(x0, float), problem.lo, problem.hi)
    merit = _Merit(problem)
    phi, viol = merit(x)
    history = [phi]
    iterations = 0
    inaccurate = 0
    carried = None  # the rows the last step handed on (by key): the next step's working set starts from them
    message = "iteration limit"
    for it in range(max_iterations):
        iterations = it + 1
        e = problem.evaluate(x, gradient=True, sparse=problem.sparse_gradient)
        solution = solve_step_rows(step_rows(problem, e.K, e.dK, x, radius), x, problem.regularisation, carried,
                                   step_solver)
        if solution.dx is None:  # Clarabel's failure is reported, not raised
            message = f"step problem {solution.status}"
            break
        carried = solution.carried
        inaccurate += solution.status == cp.OPTIMAL_INACCURATE
        step = np.clip(x + solution.dx, problem.lo, problem.hi) - x
        predicted = phi - solution.value
        phi_new, viol_new = merit(x + step)
        actual = phi - phi_new
        if actual > 0 and actual >= 0.1 * predicted:
            x = x + step
            phi, viol = phi_new, viol_new
            history.append(phi)
            if actual > 0.75 * predicted:
                radius = min(radius * 2.0, 100.0)
        else:
            radius *= 0.35
        if progress:
            progress(f"convex step {iterations}: objective {problem.objective_value(problem.evaluate(x).K):.4f}, "
                     f"violation {viol:.2e}, trust radius {radius:.3g}")
        stop = _stop_message(viol, predicted, phi, radius, tol)
        if stop:
            message = stop
            break
    if inaccurate:
        message += f"; {inaccurate} step problem(s) solved inaccurately (kept only where the exact merit improved)"
    return MethodResult(x, iterations, message, time.perf_counter() - t0, tuple(history))


METHODS = {"scipy": solve_scipy, "casadi": solve_casadi, "convex": solve_convex}
# each method's continuous-stage variables where the study names none (Settings.continuous_variables None,
# assumption O4): SLSQP's dense least-squares subproblem costs in proportion to its rows times its
# variables squared, so SciPy takes one pad per plate kind and sleeper (164 on cn18 instead of 309: its stage
# 1.4 times faster, to the same design on the default posing); IPOPT's and Clarabel's sparse factorisations
# gain nothing from fewer columns, and keep one pad per design plate (benchmarks/RESULTS.md, seventh session)
DEFAULT_CONTINUOUS_VARIABLES = {"scipy": "sleeper", "casadi": "plate", "convex": "plate"}
