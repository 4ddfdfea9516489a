"""Exact segmentation of a continuous pad-modulus target into class runs, and the manufacturing grid.

Per sleeper sequence (consecutive sleepers of one plate kind) the continuous optimiser gives a target
modulus t_s per sleeper. A segmentation splits the sequence into class runs (each at least min_run
sleepers, valued at its weighted mean, counted against the class budget) and default stretches (any
length, each sleeper at its default modulus d_s, not counted). Its cost is the weighted squared error

    sum over class runs  sum_s w_s (t_s - mean_run)^2  +  sum over default sleepers  w_s (t_s - d_s)^2.

`segment_with_default` finds the least cost for every number of class runs 0..K exactly (dynamic
programming over O(1) prefix-sum run costs, `segment_costs`); `allocate_with_default` spreads at most N
class runs over the sequences exactly (a knapsack over those tables); `snap_to_grid` rounds values to the
grid. Units: the target's (here (kN/mm)/m) throughout; weights only matter in ratio.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


class SegmentationError(ValueError):
    """No segmentation meets the request (too few sleepers for the runs asked for)."""


def _as_target_weight(target, weight) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(target, dtype=float)
    w = np.asarray(weight, dtype=float)
    if t.ndim != 1 or w.shape != t.shape:
        raise ValueError(f"target and weight must be 1-D of equal length, got {t.shape} and {w.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("target contains non-finite values")
    if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise ValueError("weight must be finite and strictly positive")
    return t, w


# ---- O(1) run costs from prefix sums -------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SegmentCosts:
    """O(1) weighted least-squares cost and mean of ``target[i:j]`` (stop exclusive).

    The target is centred on its weighted mean and scaled to [-1, 1] before the prefix sums W, S1, S2 are
    formed (each n + 1 long, leading 0), which keeps the cancellation in S2 - S1^2 / W small; costs
    below the prefix sums' round-off (`zero_tol`) are exactly 0, so a constant run costs exactly 0."""

    n: int
    centre: float
    scale: float
    W: np.ndarray
    S1: np.ndarray
    S2: np.ndarray
    zero_tol: float

    def cost(self, i, j) -> np.ndarray:
        """sum_{s in [i, j)} w_s (t_s - mean)^2 ([weight] x [target]^2), inf where j <= i."""
        i = np.asarray(i, dtype=np.intp)
        j = np.asarray(j, dtype=np.intp)
        w = self.W[j] - self.W[i]
        s1 = self.S1[j] - self.S1[i]
        s2 = self.S2[j] - self.S2[i]
        nonempty = j > i
        c = s2 - s1 * s1 / np.where(nonempty, w, 1.0)
        c = np.where(c <= self.zero_tol, 0.0, c)
        return np.where(nonempty, c * self.scale**2, np.inf)

    def mean(self, i, j) -> np.ndarray:
        """Weighted mean of ``target[i:j]`` ([target]), nan where j <= i."""
        i = np.asarray(i, dtype=np.intp)
        j = np.asarray(j, dtype=np.intp)
        nonempty = j > i
        w = np.where(nonempty, self.W[j] - self.W[i], 1.0)
        return np.where(nonempty, self.centre + self.scale * (self.S1[j] - self.S1[i]) / w, np.nan)


def segment_costs(target, weight) -> SegmentCosts:
    """The prefix sums of `target` (n,) with positive `weight` (n,); O(n)."""
    t, w = _as_target_weight(target, weight)
    n = t.size
    centre, scale = 0.0, 1.0
    if n:
        centre = float(np.sum(w * t) / np.sum(w))
        scale = float(np.max(np.abs(t - centre))) or 1.0
    tn = (t - centre) / scale
    zero = np.zeros(1)
    W = np.concatenate([zero, np.cumsum(w)])
    S1 = np.concatenate([zero, np.cumsum(w * tn)])
    S2 = np.concatenate([zero, np.cumsum(w * tn * tn)])
    # round-off of S2[j] - S2[i] - (S1[j]-S1[i])^2 / W: a few (n+1) eps times the total normalised energy
    zero_tol = 8.0 * (n + 1) * np.finfo(float).eps * float(W[-1])
    return SegmentCosts(n=n, centre=centre, scale=scale, W=W, S1=S1, S2=S2, zero_tol=zero_tol)


# ---- segmentation with a default modulus ---------------------------------------------------------------
@dataclass(frozen=True)
class Piece:
    """Sleepers start..stop-1 of a sequence: a class run at `value`, or (value None) the default pad."""

    start: int
    stop: int
    value: float | None


@dataclass(frozen=True, eq=False)
class DefaultTable:
    """Per number k of class runs (0..K) the least cost of one sequence (`costs[k]`, inf if impossible)
    and, by `pieces(k)`, the segmentation reaching it."""

    costs: np.ndarray  # (K + 1,)
    run_start: np.ndarray  # (K + 1, n + 1): start of the class run ending at j with k runs, -1: sleeper j-1 default
    segment_costs: SegmentCosts

    def pieces(self, k: int) -> list[Piece]:
        """The optimal segmentation with k class runs, in sleeper order, default stretches merged."""
        if not np.isfinite(self.costs[k]):
            raise SegmentationError(f"no segmentation with {k} class runs")
        out = []
        j = self.segment_costs.n
        while j > 0:
            i = int(self.run_start[k, j])
            if i < 0:
                out.append(Piece(j - 1, j, None))
                j -= 1
            else:
                out.append(Piece(i, j, float(self.segment_costs.mean(i, j))))
                j, k = i, k - 1
        merged: list[Piece] = []
        for p in reversed(out):
            if merged and p.value is None and merged[-1].value is None and merged[-1].stop == p.start:
                merged[-1] = Piece(merged[-1].start, p.stop, None)
            else:
                merged.append(p)
        return merged


def segment_with_default(target, weight, default, max_runs: int, min_run: int) -> DefaultTable:
    """Exact DP over the sleepers of one sequence: the least cost with k = 0..max_runs class runs (each
    >= min_run sleepers), the rest at `default` (scalar or per sleeper). Ties keep the default. O(K n^2)."""
    t, w = _as_target_weight(target, weight)
    d = np.broadcast_to(np.asarray(default, float), t.shape)
    n = len(t)
    sc = segment_costs(t, w)
    default_cost = w * (t - d) ** 2
    best = np.full((max_runs + 1, n + 1), np.inf)
    best[0, 0] = 0.0  # k > 0 class runs cannot fit in zero sleepers
    run_start = np.full((max_runs + 1, n + 1), -1, dtype=np.intp)
    for j in range(1, n + 1):
        best[:, j] = best[:, j - 1] + default_cost[j - 1]  # sleeper j-1 at the default
        if j < min_run:
            continue
        starts = np.arange(0, j - min_run + 1)
        run_cost = sc.cost(starts, np.full_like(starts, j))
        for k in range(1, max_runs + 1):
            cand = best[k - 1, starts] + run_cost
            a = int(np.argmin(cand))
            if cand[a] < best[k, j]:
                best[k, j] = cand[a]
                run_start[k, j] = starts[a]
    return DefaultTable(best[:, n].copy(), run_start, sc)


def allocate_with_default(tables: Sequence[DefaultTable], max_total: int) -> list[int]:
    """Exact allocation of class runs (>= 0 each, total <= max_total) minimising the summed cost; among
    equal costs the fewest runs."""
    inf = float("inf")
    best = {0: (0.0, [])}
    for tab in tables:
        nxt: dict[int, tuple[float, list[int]]] = {}
        for used, (cost, picks) in best.items():
            for k in range(min(len(tab.costs) - 1, max_total - used) + 1):
                c = cost + float(tab.costs[k])
                if c < nxt.get(used + k, (inf, None))[0]:
                    nxt[used + k] = (c, picks + [k])
        best = nxt
    _, (cost, picks) = min(best.items(), key=lambda kv: (kv[1][0], kv[0]))
    if not np.isfinite(cost):
        raise SegmentationError("no feasible allocation")
    return picks


# ---- the manufacturing grid ------------------------------------------------------------------------------
def snap_to_grid(values, grid_step: float, lo: float, hi: float) -> np.ndarray:
    """Round to the nearest grid value ``lo + m * grid_step`` and clip to ``[lo, hi]`` (halves round up;
    the top grid value is the largest one <= hi). Units those of ``values``."""
    v = np.asarray(values, dtype=float)
    if not (np.isfinite(grid_step) and grid_step > 0):
        raise ValueError(f"grid_step must be finite and > 0, got {grid_step!r}")
    if not (np.isfinite(lo) and np.isfinite(hi) and hi >= lo):
        raise ValueError(f"need finite lo <= hi, got lo={lo!r}, hi={hi!r}")
    if not np.all(np.isfinite(v)):
        raise ValueError("values contain non-finite entries")
    m_max = np.floor((hi - lo) / grid_step + 1e-9)
    m = np.clip(np.floor((v - lo) / grid_step + 0.5), 0.0, m_max)
    return lo + m * grid_step
