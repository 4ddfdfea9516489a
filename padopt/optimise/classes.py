"""Pad classes on a layout: where class runs may lie (sequences of consecutive sleepers of one plate kind),
the exact segmentation of a continuous optimum into runs, the Problem over the runs' values, and the Design
they make. Values in (kN/mm)/m, moduli in N/m per m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from padopt.design.model import Assignment, Design, PadClass, design_plates
from padopt.fe.evaluator import Evaluator
from padopt.layout.model import Layout
from padopt.layout.plain import plate_pad_stiffness_for_fastener
from padopt.optimise.problem import SCALE, Problem, Regularisation, Settings, variable_map
from padopt.optimise.segment import allocate_with_default, segment_with_default

REGULARISATION = 0.01  # weight of the pull towards the ordinary pad in the continuous stage


@dataclass(frozen=True)
class Run:
    """One pad class: `value` on sleepers first..last (inclusive) of one plate kind."""

    kind: str
    first_sleeper: int
    last_sleeper: int
    value: float  # (kN/mm)/m
    columns: tuple[int, ...]  # the plates it covers, as positions in design_plates(layout)


@dataclass(frozen=True)
class SleeperSequence:
    """A maximal run of consecutive sleepers of one plate kind (a class run never spans a gap)."""

    kind: str
    sleepers: tuple[int, ...]
    columns: tuple[tuple[int, ...], ...]  # per sleeper, its plates as positions in design_plates(layout)

    def columns_of(self, first: int, last: int) -> tuple[int, ...]:
        """The plate columns of positions first..last (inclusive) of the sequence."""
        return tuple(c for group in self.columns[first:last + 1] for c in group)


def class_run(layout: Layout, kind: str, first_sleeper: int, last_sleeper: int, value: float) -> Run:
    """The Run of `value` ((kN/mm)/m) on the plates of `kind` on sleepers first..last (inclusive) among the
    design plates."""
    plates, kinds = design_plates(layout), layout.plate_kinds()
    columns = tuple(c for c, j in enumerate(plates)
                    if kinds[j] == kind and first_sleeper <= layout.plates[j].sleeper <= last_sleeper)
    return Run(kind, first_sleeper, last_sleeper, float(value), columns)


def default_moduli(layout: Layout) -> np.ndarray:
    """Pads of plates in no class: the ordinary-track fastener (50 kN/mm with the 200 kN/mm rail pad),
    per plate, as the reference's Table 2 does for its unnamed plates (N/m per m)."""
    per_plate = plate_pad_stiffness_for_fastener()
    return np.array([per_plate / p.length for p in layout.plates])


def sleeper_sequences(layout: Layout, plates: np.ndarray) -> list[SleeperSequence]:
    """Per plate kind (sorted by name), its maximal runs of consecutive sleepers among `plates`."""
    kinds = layout.plate_kinds()
    by_kind: dict[str, dict[int, list[int]]] = {}
    for col, j in enumerate(plates):
        by_kind.setdefault(kinds[j], {}).setdefault(layout.plates[j].sleeper, []).append(col)
    out = []
    for kind, on_sleeper in sorted(by_kind.items()):
        nums = sorted(on_sleeper)
        start = 0
        for i in range(1, len(nums) + 1):
            if i == len(nums) or nums[i] != nums[i - 1] + 1:
                run = nums[start:i]
                out.append(SleeperSequence(kind, tuple(run), tuple(tuple(on_sleeper[n]) for n in run)))
                start = i
    return out


def sleeper_groups(layout: Layout, plates: np.ndarray) -> tuple[sp.csr_matrix, tuple[str, ...]]:
    """(the len(plates) x groups 0/1 matrix, the groups' names): one group per plate kind and sleeper, the
    plates of that kind on that sleeper (in sleeper_sequences order). Every class design is uniform on
    each group: a class run covers all the plates of its kind on each of its sleepers."""
    columns, names = [], []
    for seq in sleeper_sequences(layout, plates):
        columns += [list(c) for c in seq.columns]
        names += [f"{seq.kind} sleeper {n}" for n in seq.sleepers]
    sizes = [len(c) for c in columns]
    matrix = sp.csr_matrix((np.ones(sum(sizes)), (np.concatenate(columns), np.repeat(np.arange(len(columns)), sizes))),
                           shape=(len(plates), len(columns)))
    return matrix, tuple(names)


def continuous_problem(evaluator: Evaluator, settings: Settings) -> Problem:
    """The continuous stage's Problem, pulled (REGULARISATION) towards the ordinary pad, every plate alike.
    Its variables (settings.continuous_variables): "plate" (also for None), one per design plate; or
    "sleeper", one per plate kind and sleeper (sleeper_groups), the freedom of the class designs, so that
    the continuous optimum is their relaxation (assumption O4)."""
    plates = design_plates(evaluator.layout)
    x_ref = np.clip(default_moduli(evaluator.layout)[plates] / SCALE, settings.grid_lo, settings.grid_hi)
    if settings.continuous_variables != "sleeper":
        return Problem(evaluator, settings, regularisation=Regularisation(REGULARISATION, x_ref))
    groups, names = sleeper_groups(evaluator.layout, plates)
    placed = sp.csr_matrix((np.ones(len(plates)), (plates, np.arange(len(plates)))),
                           shape=(evaluator.model.n_plates, len(plates)))
    # the plates' own pull, sum over a group's plates j of ((x - r_j)/r_j)^2 / n_plates, is
    # share ((x - r)/r)^2 + a constant with r = B/A and share = B^2/(A n_plates), A = sum 1/r_j^2, B = sum 1/r_j
    A, B = groups.T @ x_ref**-2.0, groups.T @ (1.0 / x_ref)
    return Problem(evaluator, settings, variable_map(evaluator, placed @ groups, None, names),
                   regularisation=Regularisation(REGULARISATION, B / A, B**2 / (A * len(plates))))


def continuous_start(evaluator: Evaluator, settings: Settings) -> np.ndarray:
    """The layout's own pads ((kN/mm)/m, inside the grid's range) in the variables of continuous_problem:
    per design plate, or each group's mean."""
    plates = design_plates(evaluator.layout)
    x = np.clip(evaluator.k0[plates] / SCALE, settings.grid_lo, settings.grid_hi)
    if settings.continuous_variables != "sleeper":
        return x
    groups, _ = sleeper_groups(evaluator.layout, plates)
    return (groups.T @ x) / np.asarray(groups.sum(axis=0)).ravel()


def design_plate_values(problem: Problem, x) -> np.ndarray:
    """The pads ((kN/mm)/m) that x gives the design plates (design_plates order) of a Problem that covers
    every design plate (the continuous problem in either of its variables)."""
    plates = design_plates(problem.layout)
    return np.asarray(problem.class_map.matrix[plates] @ np.asarray(x, float)).ravel()


def discretise(layout: Layout, x_plates: np.ndarray, max_classes: int, min_run: int) -> list[Run]:
    """Exact segmentation of a per-plate design x_plates ((kN/mm)/m, design_plates order) into at most
    max_classes class runs, valued at their weighted means; the rest keeps the default pad."""
    plates = design_plates(layout)
    default = default_moduli(layout)
    seqs = sleeper_sequences(layout, plates)
    tables = []
    for seq in seqs:
        target = np.array([np.mean(x_plates[list(cols)]) for cols in seq.columns])
        weight = np.array([float(len(cols)) for cols in seq.columns])
        dflt = np.array([np.mean(default[plates[list(cols)]]) / SCALE for cols in seq.columns])
        tables.append(segment_with_default(target, weight, dflt, max_classes, min_run))
    runs = []
    for seq, table, k in zip(seqs, tables, allocate_with_default(tables, max_classes)):
        for p in table.pieces(k):
            if p.value is not None:
                runs.append(Run(seq.kind, seq.sleepers[p.start], seq.sleepers[p.stop - 1], p.value,
                                seq.columns_of(p.start, p.stop - 1)))
    return runs


def class_problem(evaluator: Evaluator, settings: Settings, runs) -> Problem:
    """The Problem over class values: plates of run r take x_r; other design plates the default pad."""
    plates = design_plates(evaluator.layout)
    rows, cols = [], []
    for r, run in enumerate(runs):
        rows += [int(plates[c]) for c in run.columns]
        cols += [r] * len(run.columns)
    matrix = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(evaluator.model.n_plates, max(len(runs), 1)))
    fixed = evaluator.k0.copy()
    fixed[plates] = default_moduli(evaluator.layout)[plates]
    names = tuple(f"{run.kind} {run.first_sleeper}-{run.last_sleeper}" for run in runs)
    return Problem(evaluator, settings, variable_map(evaluator, matrix, fixed, names))


def to_design(runs, values, name: str, settings: Settings) -> Design:
    """The Design of class runs with values ((kN/mm)/m); plates in no class take the ordinary pad."""
    classes, assignments = [], []
    for r, (run, v) in enumerate(zip(runs, values)):
        cid = f"C{r + 1}"
        classes.append(PadClass(cid, float(v) * SCALE))
        assignments.append(Assignment(cid, run.first_sleeper, run.last_sleeper, (run.kind,)))
    return Design(name=name, classes=tuple(classes), assignments=tuple(assignments),
                  default_plate_pad=plate_pad_stiffness_for_fastener(),
                  description=f"optimised: {settings.objective}, band {settings.band or 'free'}, ratio {settings.ratio_max}, "
                              f"at most {settings.max_classes} classes, min run {settings.min_run}",
                  manufacturable=(settings.grid_lo * SCALE, settings.grid_hi * SCALE))
