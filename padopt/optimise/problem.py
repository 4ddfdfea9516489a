"""The pad-class optimisation problem, stated once for every method.

Variables x: pad moduli in (kN/mm)/m (scaled SI), either one per design plate or one per class through a
class map; plates outside the variables keep fixed moduli. At every output point i inside the turnout,
on the stock and inner rail of both routes, with dev_i = K_i / K_plain_i - 1, three constraint families:

    band:            |dev_i| <= band
    variation:       max K / min K <= ratio_max on every rail
    inner_to_stock:  K_inner(x) / K_stock(x) <= ratio_max at every position

The objective is the worst value of one family (maxdev: the band's max |dev_i|; ratio: the variation's
largest max K / min K) or the rms of dev_i (`OBJECTIVES`). Every method reads these definitions; they
differ only in how they represent them (smooth aggregates, every row, linearised rows). A constraint is
met when its margin (limit - worst) is at least -FEASIBILITY_TOL (`feasible`, `misses`).

Everything is computed from one Evaluator (exact adjoint gradients, the evaluator's class map).
"""
from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from padopt.design.metrics import plain_stiffness_at
from padopt.design.model import design_plates
from padopt.errors import InputError
from padopt.fe.evaluator import ClassMap, Evaluator
from padopt.fe.profile import SIDES

SCALE = 1e6  # x is in (kN/mm)/m = 1e6 N/m per m
FAMILIES = ("band", "variation", "inner_to_stock")
# a margin (limit - worst, in the limit's units) >= -FEASIBILITY_TOL meets the constraint: the round-off of
# the stiffness and ratios, far below the 0.5 % / 0.01 steps in which limits are reported
FEASIBILITY_TOL = 1e-9
PENALTY = 10.0  # weight of the worst constraint violation in the penalised objective


@dataclass(frozen=True)
class Objective:
    """What is minimised: the worst value of a constraint family, or (family None) the rms deviation."""

    name: str
    family: str | None


OBJECTIVES = {"maxdev": Objective("maxdev", "band"), "rms": Objective("rms", None),
              "ratio": Objective("ratio", "variation")}


CONTINUOUS_VARIABLES = ("plate", "sleeper")
NEVER_BINDS = 10.0  # a band or ratio limit that no design reaches (1000 %)
# from this many variables on (one per plate) the methods read dK/dx as a sparse matrix: each pad reaches only
# the points within the gradient window, so the matrix is banded and its memory linear in the track length
SPARSE_FROM = 50
# a sparse dK/dx leaves out the entries whose influence on the point's stiffness is below this even when the
# pad crosses its whole range, |dK_i/dx_j| (grid_hi - grid_lo) / K_i < GRADIENT_TOLERANCE, at the first design
# the Problem differentiates and with every pad at either end of the grid (the softest pads reach furthest).
# On cn18 this keeps 45,100 of the window's 173,400 entries; over the continuous stage the worst row's sum of
# left-out influences stays about 1e-4 (the linear prediction of K_i over the whole range is off by at most
# that fraction): the continuous optimum is the whole window's to 1e-7 in the objective, and IPOPT and Clarabel
# factor a quarter of the entries. The values and the exact K are never truncated; only the derivative the
# methods linearise with (docs/optimisation.md, "The kept gradient").
GRADIENT_TOLERANCE = 1e-5


_POOLS = threading.local()  # per calling thread: its evaluation threads (penalised_many)


def evaluation_pool(workers: int) -> ThreadPoolExecutor:
    """The calling thread's own pool of `workers` threads for penalised_many, kept from call to call: each
    of its threads keeps the evaluator's memory of its last call (RowCondensation), so a search's batches
    are evaluated from the states of its earlier batches, not condensed and factored whole on new threads
    (a pool per call did that: on cn18 the first evaluation on a thread costs 6.4 ms instead of 2.5). A
    calling thread's pool is its own, so two searches side by side do not mix their states. The pool's
    threads end when the calling thread has ended and its pool is collected."""
    pool = getattr(_POOLS, "pool", None)
    if pool is None or _POOLS.workers != workers:
        if pool is not None:
            pool.shutdown(wait=False)
        _POOLS.pool, _POOLS.workers = ThreadPoolExecutor(workers, thread_name_prefix="padopt-evaluation"), workers
    return _POOLS.pool


@dataclass(frozen=True)
class Settings:
    """The limits and the class and grid rules of a study. band None: no band limit, the deviation from
    ordinary track is what the maxdev objective minimises (the main job's posing, docs/optimisation.md)."""

    band: float | None = None
    ratio_max: float = 1.25
    max_classes: int = 6
    grid_step: float = 2.0  # (kN/mm)/m
    grid_lo: float = 20.0  # (kN/mm)/m
    grid_hi: float = 200.0  # (kN/mm)/m
    min_run: int = 3
    objective: str = "maxdev"
    # the continuous stage's variables: "plate", one per design plate, or "sleeper", one per plate kind and
    # sleeper (the class designs' own freedom; padopt.optimise.classes.continuous_problem, assumption O4);
    # None: the method's own (methods.DEFAULT_CONTINUOUS_VARIABLES: sleeper for scipy), "plate" without a method
    continuous_variables: str | None = None

    def __post_init__(self):
        checks = [("band", self.band is None or self.band > 0), ("ratio_max", self.ratio_max > 1), ("max_classes", self.max_classes >= 0),
                  ("grid", 0 < self.grid_step and 0 < self.grid_lo < self.grid_hi), ("min_run", self.min_run >= 1),
                  ("objective", self.objective in OBJECTIVES),
                  ("continuous_variables", self.continuous_variables in (None, *CONTINUOUS_VARIABLES))]
        for name, ok in checks:
            if not ok:
                raise InputError(f"invalid value ({getattr(self, name, None) if name != 'grid' else 'step/lo/hi'})",
                                 entry=f"--{name.replace('_', '-')}")

    @property
    def band_limit(self) -> float:
        """The band as a number: NEVER_BINDS when there is no band limit."""
        return NEVER_BINDS if self.band is None else self.band


@dataclass(frozen=True)
class Regularisation:
    """weight * sum_i share_i ((x_i - x_ref_i)/x_ref_i)^2: a pull towards reference pads (x_ref in (kN/mm)/m).
    share: each variable's part of the pull (None: 1/n each; a variable that sets the pads of several plates
    takes their part, so that every plate is pulled alike: classes.continuous_problem)."""

    weight: float
    x_ref: np.ndarray
    share: np.ndarray | None = None

    def shares(self) -> np.ndarray:
        """share, or 1/n for each of the n variables."""
        n = len(self.x_ref)
        return np.full(n, 1.0 / n) if self.share is None else np.asarray(self.share, float)

    def term(self, x) -> tuple[float, np.ndarray]:
        """(value, gradient) at x ((kN/mm)/m)."""
        if self.weight == 0.0:
            return 0.0, np.zeros(len(self.x_ref))
        share = self.shares()
        r = (np.asarray(x, float) - self.x_ref) / self.x_ref
        return float(self.weight * np.sum(share * r**2)), 2.0 * self.weight * share * r / self.x_ref

    def curvature(self) -> np.ndarray:
        """The Hessian's diagonal (the Hessian is diagonal and constant)."""
        return 2.0 * self.weight * self.shares() / self.x_ref**2


@dataclass(frozen=True)
class KeptEntries:
    """The entries of the sparse dK/dx kept at the tolerance: a CSR pattern over the FE window's pattern."""

    indptr: np.ndarray
    indices: np.ndarray
    window_indptr: np.ndarray  # the FE window pattern it was chosen from (the fast path when it recurs)
    window_indices: np.ndarray
    order: np.ndarray  # int: the window pattern's entries kept, in the kept pattern's (row-sorted) order


def kept_entries(gradients, span: float, tolerance: float) -> KeptEntries:
    """The entries of the window pattern that reach |dK_ij| span / K_i >= tolerance in any of `gradients`,
    pairs (dK in N/m per (kN/mm)/m as CSR, K in N/m) on one window pattern (span in (kN/mm)/m); a pair on
    another pattern than the first's is not read."""
    dK, _ = gradients[0]
    rows = np.repeat(np.arange(dK.shape[0]), np.diff(dK.indptr))
    keep = np.zeros(dK.nnz, bool)
    for J, K in gradients:
        if np.array_equal(J.indptr, dK.indptr) and np.array_equal(J.indices, dK.indices):
            keep |= np.abs(J.data) * span / K[rows] >= tolerance
    # the kept entries in the order that sorts each row's columns (the matrices handed out have sorted indices)
    order = np.flatnonzero(keep)[np.lexsort((dK.indices[keep], rows[keep]))]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[keep], minlength=dK.shape[0]))]).astype(dK.indptr.dtype)
    return KeptEntries(indptr, dK.indices[order], dK.indptr.copy(), dK.indices.copy(), order)


def restricted(dK: sp.csr_matrix, K: np.ndarray, span: float, kept: KeptEntries) -> tuple[sp.csr_matrix, float]:
    """(dK on the kept entries only, the certificate): the certificate is the largest row sum of the left-out
    relative influences, sum_j |dK_ij| span / K_i over the entries not kept (0: nothing left out)."""
    if not (np.array_equal(dK.indptr, kept.window_indptr) and np.array_equal(dK.indices, kept.window_indices)):
        # another structure (a product dropped an exact zero): the kept pattern as a mask
        mask = sp.csr_matrix((np.ones(len(kept.indices)), kept.indices, kept.indptr), shape=dK.shape)
        J = sp.csr_matrix(dK.multiply(mask))
        J.sort_indices()
        left = (np.asarray(abs(dK).sum(axis=1)).ravel() - np.asarray(abs(J).sum(axis=1)).ravel()) * span / K
        return J, float(left.max(initial=0.0))
    rows = np.repeat(np.arange(dK.shape[0]), np.diff(dK.indptr))
    left = np.abs(dK.data)
    left[kept.order] = 0.0
    left = np.bincount(rows, left, minlength=dK.shape[0]) * span / K
    # own index arrays, sorted: a consumer that sorts or changes them cannot change the kept pattern
    J = sp.csr_matrix((dK.data[kept.order], kept.indices.copy(), kept.indptr.copy()), shape=dK.shape)
    J.has_sorted_indices = True
    return J, float(left.max(initial=0.0))


@dataclass(frozen=True)
class Evaluation:
    x: np.ndarray  # (kN/mm)/m
    K: np.ndarray  # N/m at the problem's points
    dK: np.ndarray | sp.csr_matrix | None  # d K / d x (N/m per (kN/mm)/m): dense, or sparse if asked for


def feasible(margins: dict) -> bool:
    """Every constraint of a `Problem.margins` report met."""
    return not any(misses(m) for m in margins.values())


def misses(margin: dict) -> bool:
    """One constraint of a margins report not met."""
    return margin["margin"] < -FEASIBILITY_TOL


def violation(margins: dict, relative: bool = False) -> float:
    """The worst constraint violation (>= 0): -margin, or -margin / limit if relative."""
    return max(0.0, *(-m["margin"] / (m["limit"] if relative else 1.0) for m in margins.values()))


def per_plate_map(evaluator: Evaluator, fixed_moduli: np.ndarray | None = None) -> ClassMap:
    """One variable per design plate (in design_plates order); other plates keep their moduli (N/m per m)."""
    lay = evaluator.layout
    plates = design_plates(lay)
    matrix = sp.csr_matrix((np.ones(len(plates)), (plates, np.arange(len(plates)))),
                           shape=(evaluator.model.n_plates, len(plates)))
    names = tuple(f"plate {j} (sleeper {lay.plates[j].sleeper})" for j in plates)
    return variable_map(evaluator, matrix, fixed_moduli, names)


def variable_map(evaluator: Evaluator, matrix, fixed_moduli: np.ndarray | None, names: tuple[str, ...]) -> ClassMap:
    """The ClassMap of a plates x variables matrix: plates it covers take their variable, the others
    `fixed_moduli` (default: the layout's own pads)."""
    matrix = sp.csr_matrix(matrix)
    covered = np.asarray(matrix.sum(axis=1)).ravel() > 0
    base = evaluator.k0 if fixed_moduli is None else np.asarray(fixed_moduli, float)
    return ClassMap(matrix, np.where(covered, 0.0, base), names or tuple(f"x{i}" for i in range(matrix.shape[1])))


def rail_points(route_pts: np.ndarray, side_pts: np.ndarray, routes) -> dict[tuple[str, str], np.ndarray]:
    """(route, side) -> indices of that rail's points."""
    return {(route, side): np.nonzero((route_pts == route) & (side_pts == side))[0]
            for route in routes for side in SIDES}


def inner_stock_pairs(rails: dict, x_pts: np.ndarray, routes) -> np.ndarray:
    """(n, 2) indices (inner point, stock point) at equal positions of each route."""
    pairs = []
    for route in routes:
        st, inn = rails[(route, "stock")], rails[(route, "inner")]
        xs = {round(float(x_pts[i]), 9): i for i in st}
        for i in inn:
            j = xs.get(round(float(x_pts[i]), 9))
            if j is not None:
                pairs.append((i, j))
    return np.array(pairs, dtype=int).reshape(-1, 2)


class Problem:
    """Constraints, objective and their derivatives as functions of x, through one evaluator."""

    def __init__(self, evaluator: Evaluator, settings: Settings, class_map: ClassMap | None = None,
                 regularisation: Regularisation | None = None, gradient_tolerance: float = GRADIENT_TOLERANCE):
        self.class_map = class_map or per_plate_map(evaluator)
        self.evaluator = evaluator.with_class_map(self.class_map)
        self.settings = settings
        self.objective = OBJECTIVES[settings.objective]
        self.layout = lay = evaluator.layout
        self.names = self.class_map.names
        self.n = self.class_map.matrix.shape[1]
        self.lo = np.full(self.n, settings.grid_lo)
        self.hi = np.full(self.n, settings.grid_hi)
        # regularisation towards reference pads (the ordinary-track pad); it makes the continuous optimum
        # unique where pads hardly matter (see docs/optimisation.md)
        self.regularisation = regularisation or Regularisation(0.0, np.ones(self.n))
        self.points = np.nonzero(evaluator.inside)[0]  # indices into the evaluator's points
        self.x_pts = evaluator.point_x[self.points]
        self.route_pts = evaluator.point_route[self.points]
        self.side_pts = evaluator.point_side[self.points]
        self.K_plain = plain_stiffness_at(lay, self.x_pts)
        self.rails = rail_points(self.route_pts, self.side_pts, lay.routes)  # into self.points order
        self.pairs = inner_stock_pairs(self.rails, self.x_pts, lay.routes)
        # the sparse dK/dx's kept entries (KeptEntries), chosen at the first sparse gradient and kept, so the
        # pattern is fixed for the run (IPOPT declares it up front); gradient_truncation: the largest
        # certificate of any sparse gradient since (see `restricted`)
        self.gradient_tolerance = gradient_tolerance
        self._kept: KeptEntries | None = None
        self.gradient_truncation = 0.0
        self.n_evaluations = 0
        self.evaluation_s = 0.0  # wall time spent in the evaluator (s), for the stage-versus-evaluations ratio
        self._cache: dict = {}

    def with_settings(self, settings: Settings) -> Problem:
        """The same variables and points under other limits or another objective."""
        return Problem(self.evaluator, settings, self.class_map, self.regularisation, self.gradient_tolerance)

    def regularisation_term(self, x) -> tuple[float, np.ndarray]:
        """(value, gradient) of the regularisation term."""
        return self.regularisation.term(x)

    # ---- evaluation ---------------------------------------------------------------------------------
    def moduli(self, x) -> np.ndarray:
        """Plate moduli (N/m per m) for variables x ((kN/mm)/m)."""
        return self.evaluator.plate_moduli(np.asarray(x, float) * SCALE)

    @property
    def sparse_gradient(self) -> bool:
        """Whether the methods ask for dK/dx as a sparse matrix (SPARSE_FROM variables or more)."""
        return self.n >= SPARSE_FROM

    def evaluate(self, x, gradient: bool = False, sparse: bool = False, kept_only: bool = True) -> Evaluation:
        """Stiffness at the points (and dK/dx: a dense ndarray, or a scipy.sparse CSR matrix with sparse=True),
        cached for the last few x. A sparse dK/dx holds only the entries kept at gradient_tolerance
        (GRADIENT_TOLERANCE), unless kept_only is False (then every entry of the FE gradient window: the
        dense methods, which gain nothing from fewer entries)."""
        key = np.asarray(x, float).tobytes()
        kept_only = kept_only and sparse and self.gradient_tolerance > 0
        kind = ("kept" if kept_only else "sparse" if sparse else "dense") if gradient else "value"
        if (key, kind) in self._cache:
            return self._cache[(key, kind)]
        if not gradient:  # a gradient evaluation holds K as well
            for held in ("dense", "sparse", "kept"):
                if (key, held) in self._cache:
                    return self._cache[(key, held)]
        self.n_evaluations += 1
        t0 = time.perf_counter()
        k = np.asarray(x, float) * SCALE
        if gradient:
            K, dK_dk = self.evaluator.evaluate_with_gradient(k, self.points, sparse=sparse)
            dK = dK_dk * SCALE
            if kept_only:
                dK = self._kept_only(sp.csr_matrix(dK), K)
            e = Evaluation(np.array(x, float), K, dK)
        else:
            e = Evaluation(np.array(x, float), self.evaluator.evaluate(k, self.points), None)
        self.evaluation_s += time.perf_counter() - t0
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[(key, kind)] = e
        return e

    @property
    def gradient_entries(self) -> int | None:
        """Entries of the sparse dK/dx kept at gradient_tolerance (None before the first sparse gradient)."""
        return None if self._kept is None else len(self._kept.indices)

    def _kept_only(self, dK: sp.csr_matrix, K: np.ndarray) -> sp.csr_matrix:
        """dK on the entries kept at gradient_tolerance, the certificate recorded. The entries are chosen at
        the first call: those that reach the tolerance at this design or with every pad at grid_lo or at
        grid_hi (two more gradient evaluations, once)."""
        span = self.settings.grid_hi - self.settings.grid_lo
        if self._kept is None:
            ends = [self.evaluator.evaluate_with_gradient(np.full(self.n, v * SCALE), self.points, sparse=True)
                    for v in (self.settings.grid_lo, self.settings.grid_hi)]
            self.n_evaluations += len(ends)
            self._kept = kept_entries([(dK, K)] + [(sp.csr_matrix(J * SCALE), Ke) for Ke, J in ends], span,
                                      self.gradient_tolerance)
        J, left = restricted(dK, K, span, self._kept)
        self.gradient_truncation = max(self.gradient_truncation, left)
        return J

    # ---- measures (exact) ------------------------------------------------------------------------------
    def deviation(self, K) -> np.ndarray:
        return K / self.K_plain - 1.0

    def variation(self, K) -> dict:
        return {r: float(K[idx].max() / K[idx].min()) for r, idx in self.rails.items()}

    def inner_to_stock(self, K) -> np.ndarray:
        return K[self.pairs[:, 0]] / K[self.pairs[:, 1]]

    def limit(self, family: str) -> float:
        """The limit of a constraint family: the band, or the ratio limit."""
        return self.settings.band_limit if family == "band" else self.settings.ratio_max

    def objective_value(self, K, margins: dict | None = None) -> float:
        """The exact objective: the worst value of its family, or the rms deviation."""
        if self.objective.family is None:
            return float(np.sqrt(np.mean(self.deviation(K)**2)))
        return (margins or self.margins(K))[self.objective.family]["worst"]

    def penalised(self, x) -> float:
        """Exact objective plus PENALTY times the worst constraint violation (the merit of the searches)."""
        return self.penalised_at(self.evaluate(x).K)

    def penalised_at(self, K) -> float:
        """`penalised` of the stiffness K (N/m) at the points."""
        margins = self.margins(K)
        return self.objective_value(K, margins) + PENALTY * violation(margins)

    def penalised_many(self, xs, workers: int = 1) -> list[float]:
        """`penalised` of every x in xs, the evaluations spread over `workers` threads (the evaluator's
        kernels release the GIL); the same numbers, in the same order, as one call after another."""
        xs = [np.asarray(x, float) for x in xs]
        t0 = time.perf_counter()
        if workers > 1 and len(xs) > 1:
            Ks = list(evaluation_pool(workers).map(lambda x: self.evaluator.evaluate(x * SCALE, self.points), xs))
        else:
            Ks = [self.evaluator.evaluate(x * SCALE, self.points) for x in xs]
        self.n_evaluations += len(xs)
        self.evaluation_s += time.perf_counter() - t0
        return [self.penalised_at(K) for K in Ks]

    def margins(self, K) -> dict:
        """Per constraint family: the limit, the worst value, margin = limit - worst (>= 0 met) and where."""
        return {"band": self._band_margin(K), "variation": self._variation_margin(K),
                "inner_to_stock": self._inner_to_stock_margin(K)}

    def _band_margin(self, K) -> dict:
        dev = self.deviation(K)
        i = int(np.argmax(np.abs(dev)))
        limit = self.limit("band")
        return {"limit": limit, "worst": float(abs(dev[i])), "margin": float(limit - abs(dev[i])),
                "where": {"route": str(self.route_pts[i]), "rail": str(self.side_pts[i]),
                          "x_m": float(self.x_pts[i]), "deviation_pct": float(dev[i] * 100)}}

    def _variation_margin(self, K) -> dict:
        var = self.variation(K)
        worst_rail = max(var, key=var.get)
        idx = self.rails[worst_rail]
        limit = self.limit("variation")
        return {"limit": limit, "worst": var[worst_rail], "margin": float(limit - var[worst_rail]),
                "where": {"route": worst_rail[0], "rail": worst_rail[1],
                          "x_max_m": float(self.x_pts[idx[np.argmax(K[idx])]]),
                          "x_min_m": float(self.x_pts[idx[np.argmin(K[idx])]])}}

    def _inner_to_stock_margin(self, K) -> dict:
        ratio = self.inner_to_stock(K)
        limit = self.limit("inner_to_stock")
        if not len(ratio):
            return {"limit": limit, "worst": 1.0, "margin": float(limit - 1.0), "where": {"route": "", "x_m": 0.0}}
        j = int(np.argmax(ratio))
        return {"limit": limit, "worst": float(ratio[j]), "margin": float(limit - ratio[j]),
                "where": {"route": str(self.route_pts[self.pairs[j, 0]]), "x_m": float(self.x_pts[self.pairs[j, 0]])}}
