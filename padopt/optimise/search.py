"""The local search over class runs and values together, on the exact penalised objective.

Moves (each scored by one evaluation of the per-plate problem): a run's first or last sleeper by one (a run
stays inside its sequence, keeps at least min_run sleepers and overlaps no other run), its value by one or
two grid steps. When no move helps, a relocation: a run moved to any free window of min_run sleepers
within RELOCATION_REACH of where the band or variation constraint binds. When no relocation helps
either, a merge: two runs of one sequence joined into one and the freed run relocated. Why: the
segmentation fits the continuous optimum in least squares, a proxy; where a stiffness peak sits on one or
two sleepers, which sleepers a class covers decides feasibility. Values in (kN/mm)/m, positions in m.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, replace

import numpy as np

from padopt.design.model import design_plates
from padopt.fe.evaluator import Evaluator
from padopt.optimise.classes import Run, SleeperSequence, default_moduli, sleeper_sequences
from padopt.optimise.problem import SCALE, Problem, Settings
from padopt.optimise.segment import snap_to_grid

RELOCATION_REACH = 1.5  # m: a relocated run lies within this of a binding point
IMPROVEMENT = 1e-12  # a move is taken when it lowers the merit by more than this
# threads that score a relocation's or a merge's candidates side by side (the evaluator's kernels release the
# GIL); the search's result does not depend on it
SEARCH_WORKERS = min(4, os.cpu_count() or 1)
MOVES = (("first", -1), ("first", 1), ("last", -1), ("last", 1), ("value", -1), ("value", 1), ("value", -2),
         ("value", 2))


@dataclass(frozen=True)
class Placement:
    """Where a run lies: positions first..last (inclusive) of sequence `sequence` (-1: not placed)."""

    sequence: int
    first: int
    last: int


UNPLACED = Placement(-1, 0, -1)


@dataclass(frozen=True, eq=False)
class Candidate:
    """A state of the search: every run's placement and value, and its merit."""

    merit: float
    placements: tuple[Placement, ...]
    values: np.ndarray  # (kN/mm)/m


@dataclass(frozen=True, eq=False)
class SearchResult:
    runs: tuple[Run, ...]  # unused classes left out
    values: np.ndarray  # (kN/mm)/m, per run
    merit: float


def merged_runs(placements: tuple[Placement, ...], keep: int, free: int) -> tuple[Placement, ...] | None:
    """Run `keep` stretched over the span of itself and run `free` (both in one sequence), and run `free`
    taken out (UNPLACED) to be placed again; None if they lie in different sequences, if keep == free, or
    if the joined span would cover a third run."""
    a, b = placements[keep], placements[free]
    if keep == free or a.sequence != b.sequence or a.sequence < 0:
        return None
    first, last = min(a.first, b.first), max(a.last, b.last)
    if any(k not in (keep, free) and p.sequence == a.sequence and p.first <= last and first <= p.last
           for k, p in enumerate(placements)):
        return None
    out = list(placements)
    out[keep] = Placement(a.sequence, first, last)
    out[free] = UNPLACED
    return tuple(out)


def _with(placements: tuple[Placement, ...], r: int, placement: Placement) -> tuple[Placement, ...]:
    return placements[:r] + (placement,) + placements[r + 1:]


class MeritCache:
    """The merits of the plate vectors already scored, for searches that share one evaluator and one posing
    (band, ratio limit, objective: what the per-plate merit depends on; the class count and the grid do not
    enter it). The discrete step's second start searches twice, the second time from the first search's
    result, whose neighbourhood the first search has just scored: on cn18 a third of the second search's
    states. A merit is one evaluation of the plate vector, which does not depend on what was evaluated
    before it (RowCondensation), so a search with a shared cache takes the same path. One thread at a time."""

    def __init__(self, evaluator: Evaluator, settings: Settings):
        self.evaluator = evaluator
        self.posing = _posing(settings)
        self.merits: dict[bytes, float] = {}  # plate_vector_key -> merit

    def serves(self, evaluator: Evaluator, settings: Settings) -> bool:
        return evaluator is self.evaluator and _posing(settings) == self.posing


def plate_vector_key(x: np.ndarray) -> bytes:
    """The key of a plate vector in a MeritCache: the 128-bit BLAKE2b digest of its float64 bytes, 16 bytes
    instead of the vector's 8 a plate (2.5 kB on cn18's 309 plates: the discrete step's 970 cached vectors
    took 2.43 MB of keys, their digests 0.05 MB). Two different vectors share a key with probability 2^-128,
    about 1e-30 over the pairs of 20,000 vectors, the size of a Pareto scan's cache."""
    return hashlib.blake2b(np.ascontiguousarray(x, np.float64).tobytes(), digest_size=16).digest()


def _posing(settings: Settings) -> tuple:
    return settings.band, settings.ratio_max, settings.objective


class _Search:
    """The search's fixed data (sequences, the per-plate problem, the grid) and its evaluation count."""

    def __init__(self, evaluator: Evaluator, settings: Settings, x_continuous, max_evaluations: int,
                 cache: MeritCache | None = None):
        if cache is not None and not cache.serves(evaluator, settings):
            raise ValueError("the merit cache was made for another evaluator or posing (band, ratio, objective)")
        self.settings = settings
        layout = evaluator.layout
        plates = design_plates(layout)
        self.sequences: list[SleeperSequence] = sleeper_sequences(layout, plates)
        self.problem = Problem(evaluator, settings)
        self.x_default = default_moduli(layout)[plates] / SCALE
        self.x_continuous = None if x_continuous is None else np.asarray(x_continuous)
        self.sleeper_x = layout.sleeper_x
        self.max_evaluations = max_evaluations
        self.evaluations = 0  # states scored (the budget), repeats included
        self._scored = (cache or MeritCache(evaluator, settings)).merits  # plate_vector_key -> merit

    def budget_left(self) -> bool:
        return self.evaluations < self.max_evaluations

    def grid(self, v) -> float:
        s = self.settings
        return float(snap_to_grid(v, s.grid_step, s.grid_lo, s.grid_hi))

    def plate_vector(self, placements, values) -> np.ndarray:
        """Per design plate: its run's value, or the default pad."""
        xp = self.x_default.copy()
        for p, v in zip(placements, values):
            if p.sequence >= 0:
                xp[list(self.sequences[p.sequence].columns_of(p.first, p.last))] = v
        return xp

    def merit(self, placements, values) -> float:
        return self.merits([(placements, values)])[0]

    def merits(self, states) -> list[float]:
        """merit of every (placements, values) in states, evaluated side by side (SEARCH_WORKERS threads).
        A plate vector scored before is not evaluated again (a quarter of the search's states on cn18 are
        repeats); the budget counts every state as before, so the search takes the same path."""
        self.evaluations += len(states)
        vectors = [self.plate_vector(p, v) for p, v in states]
        keys = [plate_vector_key(x) for x in vectors]
        new = {key: x for key, x in zip(keys, vectors) if key not in self._scored}
        for key, value in zip(new, self.problem.penalised_many(list(new.values()), SEARCH_WORKERS)):
            self._scored[key] = value
        return [self._scored[key] for key in keys]

    def valid(self, placements, r: int) -> bool:
        """Run r placed inside its sequence, at least min_run long, overlapping no other run."""
        p = placements[r]
        if p.sequence < 0 or p.first < 0 or p.last >= len(self.sequences[p.sequence].sleepers) \
                or p.last - p.first + 1 < self.settings.min_run:
            return False
        return all(not (o.sequence == p.sequence and o.first <= p.last and p.first <= o.last)
                   for k, o in enumerate(placements) if k != r)

    def window_value(self, q: int, first: int, last: int) -> float | None:
        """The grid value nearest the continuous optimum's mean over a window (None without one)."""
        if self.x_continuous is None:
            return None
        cols = list(self.sequences[q].columns_of(first, last))
        return self.grid(float(np.mean(self.x_continuous[cols])))

    def binding_x(self, c: Candidate) -> list[float]:
        """Where the band and variation constraints bind (m)."""
        m = self.problem.margins(self.problem.evaluate(self.plate_vector(c.placements, c.values)).K)
        return [m["band"]["where"]["x_m"], m["variation"]["where"]["x_max_m"], m["variation"]["where"]["x_min_m"]]

    def moved(self, c: Candidate, r: int, what: str, d: int) -> Candidate | None:
        """Candidate c with one move of run r applied and scored; None if the move is not allowed."""
        placements, values = c.placements, c.values.copy()
        if what == "value":
            values[r] = self.grid(values[r] + d * self.settings.grid_step)
            if values[r] == c.values[r]:
                return None
        else:
            p = placements[r]
            placements = _with(placements, r, replace(p, first=p.first + d) if what == "first"
                               else replace(p, last=p.last + d))
            if not self.valid(placements, r):
                return None
        return Candidate(self.merit(placements, values), placements, values)

    def local(self, c: Candidate) -> Candidate:
        """Every move of every placed run, taken when it improves, until none does (or the budget ends)."""
        improved = True
        while improved and self.budget_left():
            improved = False
            for r in range(len(c.placements)):
                if c.placements[r].sequence < 0:
                    continue  # unplaced: only the relocation step places it
                for what, d in MOVES:
                    new = self.moved(c, r, what, d)
                    if new is not None and new.merit < c.merit - IMPROVEMENT:
                        c, improved = new, True
        return c

    def best_relocation(self, placements, values, r: int, near) -> Candidate | None:
        """The best placement of run r in a free window of min_run sleepers near a binding point, at its
        value or the continuous optimum's there, the other runs as they are; None if there is none."""
        states = []
        min_run = self.settings.min_run
        for q, seq in enumerate(self.sequences):
            for i in range(len(seq.sleepers) - min_run + 1):
                j = i + min_run - 1
                xs = [self.sleeper_x[int(n)] for n in seq.sleepers[i:j + 1]]
                if not any(min(xs) - RELOCATION_REACH <= x <= max(xs) + RELOCATION_REACH for x in near):
                    continue
                moved = _with(placements, r, Placement(q, i, j))
                if moved[r] == placements[r] or not self.valid(moved, r):
                    continue
                for value in {values[r], self.window_value(q, i, j)} - {None}:
                    vals = values.copy()
                    vals[r] = value
                    states.append((moved, vals))
        best = None
        for (moved, vals), v in zip(states, self.merits(states)):  # the first of equal merits, as in order
            if best is None or v < best.merit:
                best = Candidate(v, moved, vals)
        return best

    def best_merge(self, c: Candidate, near, n_relocated: int = 2) -> Candidate | None:
        """Two runs of one sequence joined (at either value or their grid mean), the freed run placed by
        best_relocation. Every join is scored with the freed run left out; only the n_relocated best are
        relocated."""
        tried = []
        for r1 in range(len(c.placements)):
            for r2 in range(len(c.placements)):
                placements = merged_runs(c.placements, r1, r2)
                if placements is None:
                    continue
                for value in {c.values[r1], c.values[r2], self.grid(0.5 * (c.values[r1] + c.values[r2]))}:
                    vals = c.values.copy()
                    vals[r1] = value
                    tried.append((r2, placements, vals))
        merits = self.merits([(placements, vals) for _, placements, vals in tried])
        joins = [(v, r2, placements, vals) for v, (r2, placements, vals) in zip(merits, tried)]
        best = None
        for _, r2, placements, vals in sorted(joins, key=lambda join: join[0])[:n_relocated]:
            found = self.best_relocation(placements, vals, r2, near)
            if found is not None and (best is None or found.merit < best.merit):
                best = found
        return best

    def relocations(self, c: Candidate, near) -> tuple[Candidate, bool]:
        """Each run relocated where that improves, each followed by the local moves."""
        moved = False
        for r in range(len(c.placements)):
            found = self.best_relocation(c.placements, c.values, r, near)
            if found is not None and found.merit < c.merit - IMPROVEMENT:
                c, moved = self.local(found), True
        return c, moved

    def result(self, c: Candidate) -> SearchResult:
        runs = []
        for p, v in zip(c.placements, c.values):
            if p.sequence >= 0:  # a class that helped nowhere is left out
                seq = self.sequences[p.sequence]
                runs.append(Run(seq.kind, seq.sleepers[p.first], seq.sleepers[p.last], float(v),
                                seq.columns_of(p.first, p.last)))
        values = np.array([v for p, v in zip(c.placements, c.values) if p.sequence >= 0])
        return SearchResult(tuple(runs), values, c.merit)


def search_runs(evaluator: Evaluator, settings: Settings, runs, values, max_evaluations: int = 3000,
                x_continuous=None, free_runs: int = 0, merit_cache: MeritCache | None = None) -> SearchResult:
    """Local search from class runs with values ((kN/mm)/m): moves, then relocations, then merges (see the
    module docstring), until nothing improves or max_evaluations is spent. free_runs more classes start
    unplaced and are placed by the relocation step where that helps (a warm start from a design with fewer
    classes); one that helps nowhere stays unused. merit_cache: the merits scored by earlier searches of the
    same evaluator and posing (MeritCache; the result is the same with or without it)."""
    s = _Search(evaluator, settings, x_continuous, max_evaluations, merit_cache)
    where = {(seq.kind, n): (q, i) for q, seq in enumerate(s.sequences) for i, n in enumerate(seq.sleepers)}
    placements = tuple(Placement(*where[(run.kind, run.first_sleeper)], where[(run.kind, run.last_sleeper)][1])
                       for run in runs) + (UNPLACED,) * free_runs
    start = s.grid(np.mean(values) if len(values) else 0.5 * (settings.grid_lo + settings.grid_hi))
    vals = np.concatenate([np.asarray(values, float), np.full(free_runs, start)])
    c = s.local(Candidate(s.merit(placements, vals), placements, vals))
    moved = True
    while moved and s.budget_left():
        near = s.binding_x(c)
        c, moved = s.relocations(c, near)
        if not moved and s.budget_left():
            found = s.best_merge(c, near)
            if found is not None and found.merit < c.merit - IMPROVEMENT:
                c, moved = s.local(found), True
    return s.result(c)
