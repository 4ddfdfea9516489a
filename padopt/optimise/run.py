"""The optimisation study end to end: continuous pads per plate -> at most N classes (exact segmentation)
-> class values re-optimised with the ranges fixed -> values on the manufacturing grid -> a local search over
the class ranges and values on the exact objective -> every constraint re-checked with the full-resolution
model at its binding points; if the limits cannot be met, the tightest limits that can. Writes design.json,
summary.json, pad_table.csv and a figure. Units: (kN/mm)/m at the edges, SI inside.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from padopt.design.model import Assignment, Design, PadClass, design_plates, plate_moduli, save_design
from padopt.layout.plain import plate_pad_stiffness_for_fastener
from padopt.optimise.methods import METHODS, MethodResult, penalised, solve_global
from padopt.optimise.problem import SCALE, Problem, Settings
from padopt.optimise.segment import allocate_with_default, segment_with_default, snap_to_grid


REGULARISATION = 0.01  # weight of the pull towards the ordinary pad in the continuous stage


def default_moduli(layout) -> np.ndarray:
    """Pads of plates in no class: the ordinary-track fastener (50 kN/mm with the 200 kN/mm rail pad),
    per plate, as the reference's Table 2 does for its unnamed plates (N/m per m)."""
    per_plate = plate_pad_stiffness_for_fastener()
    return np.array([per_plate / p.length for p in layout.plates])


def sequences(layout, x_plates: np.ndarray, plates: np.ndarray, default: np.ndarray):
    """Per plate kind, maximal runs of consecutive sleepers: (kind, sleepers, target, weight, default)."""
    kinds = layout.plate_kinds()
    by_kind: dict[str, dict[int, list[int]]] = {}
    for col, j in enumerate(plates):
        by_kind.setdefault(kinds[j], {}).setdefault(layout.plates[j].sleeper, []).append(col)
    out = []
    for kind, sl in sorted(by_kind.items()):
        nums = sorted(sl)
        start = 0
        for i in range(1, len(nums) + 1):
            if i == len(nums) or nums[i] != nums[i - 1] + 1:
                run = nums[start:i]
                target = np.array([np.mean(x_plates[sl[n]]) for n in run])
                weight = np.array([float(len(sl[n])) for n in run])
                dflt = np.array([np.mean(default[plates[sl[n]]]) / SCALE for n in run])
                out.append((kind, np.array(run), target, weight, dflt, [sl[n] for n in run]))
                start = i
    return out


def discretise(layout, x_plates, plates, max_classes, min_run):
    """Exact segmentation into at most max_classes class runs; the rest takes the default pad.
    Returns a list of runs (kind, first, last, mean value, plate columns)."""
    default = default_moduli(layout)
    seqs = sequences(layout, x_plates, plates, default)
    tables = [segment_with_default(t, w, d, max_classes, min_run) for _, _, t, w, d, _ in seqs]
    picks = allocate_with_default(tables, max_classes)
    runs = []
    for (kind, nums, _, _, _, cols), tab, k in zip(seqs, tables, picks):
        for a, b, value in tab.runs(k):
            if value is not None:
                members = [c for group in cols[a:b] for c in group]
                runs.append((kind, int(nums[a]), int(nums[b - 1]), float(value), members))
    return runs


def class_problem(ev, settings, layout, plates, runs):
    """The Problem over class values: plates of run r take x_r; other design plates the default."""
    n = ev.model.n_plates
    rows, cols = [], []
    for r, (_, _, _, _, members) in enumerate(runs):
        rows += [int(plates[c]) for c in members]
        cols += [r] * len(members)
    P = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, max(len(runs), 1)))
    fixed = ev.k0.copy()
    fixed[plates] = default_moduli(layout)[plates]
    names = tuple(f"{kind} {a}-{b}" for kind, a, b, _, _ in runs)
    return Problem(ev, settings, P, fixed, names)


def merged_runs(state, keep: int, free: int):
    """Run `keep` stretched over the span of itself and run `free` (both in one sequence), and run `free`
    taken out (sequence -1) to be placed again; None if they lie in different sequences, if keep == free, or
    if the joined span would cover a third run. A state is a list of [sequence, first, last] per run."""
    (q1, i1, j1), (q2, i2, j2) = state[keep], state[free]
    if keep == free or q1 != q2 or q1 < 0:
        return None
    i, j = min(i1, i2), max(j1, j2)
    if any(k not in (keep, free) and q == q1 and a <= j and i <= b for k, (q, a, b) in enumerate(state)):
        return None
    st = [list(t) for t in state]
    st[keep] = [q1, i, j]
    st[free] = [-1, 0, -1]
    return st


def search_runs(ev, settings: Settings, layout, plates, runs, x, max_evaluations: int = 3000,
                x_continuous=None, free_runs: int = 0):
    """Local search over the class runs and values together on the exact penalised objective (feasibility
    first): move a run's first or last sleeper by one (a run stays inside its plate kind's sequence, keeps
    at least min_run sleepers and does not overlap another run), or step its value by one or two grid steps.
    The segmentation fits the continuous optimum in least squares, which is only a proxy: where a stiffness
    peak sits on one or two sleepers (the tied crossing rails at the point heel), which sleepers a class
    covers decides feasibility. When no such move helps, a relocation: a run is moved to any free window of
    min_run sleepers of any plate kind (valued at the grid value nearest the continuous optimum's mean
    there, or its old value) that lies within 1.5 m of where the band or variation constraint binds, and the
    moves start again. When no relocation helps either, a merge: two runs of one plate kind are joined into
    one spanning both (at either value or their grid mean) and the freed class is relocated as above; this
    frees a class where the segmentation split one kind in two. free_runs more classes start unplaced and
    are placed by the relocation step where that helps (a warm start from a design with fewer classes);
    one that helps nowhere stays unused. Returns (runs, values), unused classes left out."""
    s = settings
    default = default_moduli(layout)
    seqs = sequences(layout, np.zeros(len(plates)), plates, default)
    where = {}  # (kind, sleeper) -> (sequence index, position in it)
    for q, (kind, nums, _, _, _, _) in enumerate(seqs):
        for i, n in enumerate(nums):
            where[(kind, int(n))] = (q, i)
    # state: per run (sequence, first index, last index inclusive) and value
    state = [list(where[(kind, a)]) + [where[(kind, b)][1]] for kind, a, b, _, _ in runs]
    state += [[-1, 0, -1] for _ in range(free_runs)]  # unplaced: in no sequence
    start_value = float(snap_to_grid(np.mean(x) if len(x) else 0.5 * (s.grid_lo + s.grid_hi), s.grid_step,
                                     s.grid_lo, s.grid_hi))
    values = np.concatenate([np.asarray(x, float), np.full(free_runs, start_value)])
    per_plate = Problem(ev, s)
    x_default = default[plates] / SCALE

    def plate_vector(st, vals):
        xp = x_default.copy()
        for (q, i, j), v in zip(st, vals):
            if q < 0:
                continue  # a run taken out (merged_runs): its plates keep the default pad
            for group in seqs[q][5][i:j + 1]:
                xp[group] = v
        return xp

    def valid(st, r):
        q, i, j = st[r]
        if q < 0 or i < 0 or j >= len(seqs[q][1]) or j - i + 1 < s.min_run:
            return False
        return all(not (q2 == q and i2 <= j and i <= j2) for k, (q2, i2, j2) in enumerate(st) if k != r)

    def grid(v):
        return float(snap_to_grid(v, s.grid_step, s.grid_lo, s.grid_hi))

    best = penalised(per_plate, plate_vector(state, values))
    n_eval = 1

    def local(state, values, best, n_eval):
        improved = True
        while improved and n_eval < max_evaluations:
            improved = False
            for r in range(len(state)):
                if state[r][0] < 0:
                    continue  # unplaced: only the relocation step places it
                for what, d in (("i", -1), ("i", 1), ("j", -1), ("j", 1), ("v", -1), ("v", 1), ("v", -2), ("v", 2)):
                    st = [list(t) for t in state]
                    vals = values.copy()
                    if what == "v":
                        vals[r] = grid(vals[r] + d * s.grid_step)
                        if vals[r] == values[r]:
                            continue
                    else:
                        st[r][1 if what == "i" else 2] += d
                        if not valid(st, r):
                            continue
                    v = penalised(per_plate, plate_vector(st, vals))
                    n_eval += 1
                    if v < best - 1e-12:
                        state, values, best, improved = st, vals, v, True
        return state, values, best, n_eval

    def window_value(q, i, j):
        if x_continuous is None:
            return None
        cols = [c for group in seqs[q][5][i:j + 1] for c in group]
        return grid(float(np.mean(np.asarray(x_continuous)[cols])))

    def binding_x(st, vals):  # where the band and variation constraints bind (m)
        m = per_plate.margins(per_plate.evaluate(plate_vector(st, vals)).K)
        return [m["band"]["where"]["x_m"], m["variation"]["where"]["x_max_m"], m["variation"]["where"]["x_min_m"]]

    sleeper_x = layout.sleeper_x

    def best_relocation(st0, vals0, r, near, n_eval):
        """The best placement of run r (any free window of min_run sleepers within 1.5 m of a binding point,
        at its value or the continuous optimum's there) given the other runs of st0: (value, st, vals) or
        None, and the evaluation count."""
        cand = None
        for q, seq in enumerate(seqs):
            for i in range(len(seq[1]) - s.min_run + 1):
                j = i + s.min_run - 1
                xs = [sleeper_x[int(n)] for n in seq[1][i:j + 1]]
                if not any(min(xs) - 1.5 <= x <= max(xs) + 1.5 for x in near):
                    continue  # only windows at the binding points
                st = [list(t) for t in st0]
                st[r] = [q, i, j]
                if st[r] == st0[r] or not valid(st, r):
                    continue
                for value in {vals0[r], window_value(q, i, j)} - {None}:
                    vals = vals0.copy()
                    vals[r] = value
                    v = penalised(per_plate, plate_vector(st, vals))
                    n_eval += 1
                    if cand is None or v < cand[0]:
                        cand = (v, st, vals)
        return cand, n_eval

    def merges(st0, vals0, near, n_eval, n_relocated: int = 2):
        """Two runs of one plate kind joined into one that spans both (at either value or their grid mean),
        the freed run placed by best_relocation. Every join is scored with the freed run left out; only the
        n_relocated best joins are relocated. The best (value, st, vals), or None."""
        joins = []
        for r1 in range(len(st0)):
            for r2 in range(len(st0)):
                st = merged_runs(st0, r1, r2)
                if st is None:
                    continue
                for value in {vals0[r1], vals0[r2], grid(0.5 * (vals0[r1] + vals0[r2]))}:
                    vals = vals0.copy()
                    vals[r1] = value
                    joins.append((penalised(per_plate, plate_vector(st, vals)), r2, st, vals))
                    n_eval += 1
        cand = None
        for _, r2, st, vals in sorted(joins, key=lambda t: t[0])[:n_relocated]:
            found, n_eval = best_relocation(st, vals, r2, near, n_eval)
            if found is not None and (cand is None or found[0] < cand[0]):
                cand = found
        return cand, n_eval

    state, values, best, n_eval = local(state, values, best, n_eval)
    moved = True
    while moved and n_eval < max_evaluations:
        moved = False
        near = binding_x(state, values)
        for r in range(len(state)):
            cand, n_eval = best_relocation(state, values, r, near, n_eval)
            if cand is not None and cand[0] < best - 1e-12:
                best, state, values = cand
                state, values, best, n_eval = local(state, values, best, n_eval)
                moved = True
        if not moved and n_eval < max_evaluations:
            cand, n_eval = merges(state, values, near, n_eval)
            if cand is not None and cand[0] < best - 1e-12:
                best, state, values = cand
                state, values, best, n_eval = local(state, values, best, n_eval)
                moved = True
    out = []
    for (q, i, j), v in zip(state, values):
        if q < 0:
            continue  # a class that helped nowhere
        kind, nums, _, _, _, cols = seqs[q]
        members = [c for group in cols[i:j + 1] for c in group]
        out.append((kind, int(nums[i]), int(nums[j]), float(v), members))
    return out, np.array([v for (q, _, _), v in zip(state, values) if q >= 0])


def design_classes(ev, settings: Settings, layout, plates, x_continuous, method: str = "convex", say=None,
                   global_search: bool = False):
    """From a continuous optimum (one value per design plate) to at most settings.max_classes classes: exact
    segmentation, class values with the ranges fixed (by `method`), grid values, and the local search over
    ranges and values. Returns (runs, values, class Problem, iterations, evaluations)."""
    say = say or (lambda msg: None)
    solve = METHODS[method]
    say(f"{method}: segmenting into at most {settings.max_classes} classes")
    runs = discretise(layout, x_continuous, plates, settings.max_classes, settings.min_run)
    if not runs:
        return runs, np.zeros(0), class_problem(ev, settings, layout, plates, []), {}, 0
    cls = class_problem(ev, settings, layout, plates, runs)
    xc0 = np.clip([v for _, _, _, v, _ in runs], settings.grid_lo, settings.grid_hi)
    say(f"{method}: class values with the ranges fixed ({len(runs)} classes)")
    # few variables: SciPy needs no continuation in the aggregation parameter there
    extra = {"rho": (300.0,)} if method == "scipy" else {}
    r2 = solve_global(cls, xc0, progress=say) if global_search and method == "scipy" else solve(
        cls, xc0, progress=say, **extra)
    # an infeasible class problem can stall a local solver away from its start: keep the better of the two
    x2 = r2.x if penalised(cls, r2.x) <= penalised(cls, xc0) else xc0
    say(f"{method}: values on the {settings.grid_step} (kN/mm)/m grid, local search over ranges and values")
    x_grid = snap_to_grid(x2, settings.grid_step, settings.grid_lo, settings.grid_hi)
    runs, xg = search_runs(ev, settings, layout, plates, runs, x_grid, x_continuous=x_continuous)
    evaluations = cls.n_evaluations
    return runs, xg, class_problem(ev, settings, layout, plates, runs), {"classes": r2.iterations}, evaluations


def _class_rows(design: Design) -> list[dict]:
    """The summary's class table: id, plate kind, sleeper range, pad modulus ((kN/mm)/m)."""
    return [{"id": c.id, "kind": a.kinds[0], "sleepers": [a.first_sleeper, a.last_sleeper],
             "pad_modulus_kN_per_mm_per_m": c.pad_modulus / SCALE}
            for c, a in zip(design.classes, design.assignments)]


def _feasible(problem: Problem, x) -> tuple[bool, dict, np.ndarray]:
    K = problem.evaluate(x).K
    margins = problem.margins(K)
    return all(m["margin"] >= -1e-9 for m in margins.values()), margins, K


def _rounded_limits(problem: Problem, x, settings: Settings) -> tuple[float, float]:
    """(band, ratio) a design meets: its max deviation rounded up to 0.5 % and its worst variation or
    inner/stock ratio rounded up to 0.01, never tighter than the user's limits."""
    K = problem.evaluate(x).K
    m = problem.margins(K)
    band = max(settings.band, math.ceil(float(np.abs(problem.deviation(K)).max()) * 200 - 1e-9) / 200)
    ratio = max(settings.ratio_max,
                math.ceil(max(m["variation"]["worst"], m["inner_to_stock"]["worst"]) * 100 - 1e-9) / 100)
    return band, ratio


def tightest_limits(ev, settings: Settings, layout, plates, x_continuous, method: str = "convex", say=None,
                    best=None, max_tries: int = 6):
    """When the limits cannot be met: the tightest band (then ratio) these classes can meet, with a design
    that meets them. Candidates: (a) the best compromise `best` = (runs, values, Problem) itself, at its own
    rounded limits (`_rounded_limits`); (b) a search: the smallest variation ratio reachable with the band
    free (objective ratio), then the smallest max deviation with that ratio (objective maxdev), then the
    design under both limits with the user's objective (loosened by one rounding step at a time if the re-run
    misses them). The candidate with the smaller band wins (then the smaller ratio).
    Returns (relaxed Settings, runs, values, class Problem, feasible)."""
    free = 10.0  # a limit that never binds
    s_ratio = replace(settings, band=free, ratio_max=free, objective="ratio")
    _, x, pb, _, _ = design_classes(ev, s_ratio, layout, plates, x_continuous, method, say)
    ratio = _rounded_limits(pb, x, settings)[1]
    s_band = replace(settings, band=free, ratio_max=ratio, objective="maxdev")
    _, x, pb, _, _ = design_classes(ev, s_band, layout, plates, x_continuous, method, say)
    band = _rounded_limits(pb, x, replace(settings, ratio_max=ratio))[0]
    for _ in range(max_tries):
        relaxed = replace(settings, band=band, ratio_max=ratio)
        runs, x, pb, _, _ = design_classes(ev, relaxed, layout, plates, x_continuous, method, say)
        ok = _feasible(pb, x)[0]
        if ok:
            break
        band, ratio = band + 0.005, ratio + 0.01
    candidates = [(band, ratio, ok, relaxed, runs, x)]
    if best is not None:
        runs_b, x_b, pb_b = best
        band_b, ratio_b = _rounded_limits(pb_b, x_b, settings)
        relaxed_b = replace(settings, band=band_b, ratio_max=ratio_b)
        ok_b = _feasible(class_problem(ev, relaxed_b, layout, plates, runs_b), x_b)[0]
        candidates.append((band_b, ratio_b, ok_b, relaxed_b, runs_b, x_b))
    band, ratio, ok, relaxed, runs, x = min(candidates, key=lambda c: (not c[2], c[0], c[1]))
    return relaxed, runs, x, class_problem(ev, relaxed, layout, plates, runs), ok


def confirm_limits_with_full_model(problem: Problem, x, settings: Settings, max_steps: int = 3):
    """Re-check a design at its (rounded) limits with the full-resolution model; where the full model misses
    a limit (by the reduced model's error, about 0.1 %), loosen that limit by one rounding step (band 0.5 %,
    ratio 0.01) with the design unchanged, at most max_steps times. Returns (full re-check report, the
    confirmed Settings, number of steps taken)."""
    check = full_recheck(problem, x)
    steps = 0
    while not check["feasible_full"] and steps < max_steps:
        m = check["margins_full"]
        band_short = m["band"]["margin"] < -1e-9
        ratio_short = min(m["variation"]["margin"], m["inner_to_stock"]["margin"]) < -1e-9
        settings = replace(settings, band=round(settings.band + 0.005 * band_short, 6),
                           ratio_max=round(settings.ratio_max + 0.01 * ratio_short, 6))
        problem = Problem(problem.ev, settings, problem.P, problem.fixed, problem.names)
        check = full_recheck(problem, x)
        steps += 1
    return check, settings, steps


def full_recheck(problem: Problem, x, n_band: int = 40, n_pairs: int = 10):
    """Recompute the constraints with the full-resolution model at the binding points: the worst band
    points, each rail's max and min, the worst inner/stock pairs. Returns the report dict."""
    from padopt.fe.full import FullModel

    t0 = time.perf_counter()
    e = problem.evaluate(x)
    K = e.K.copy()
    dev = problem.deviation(K)
    pick = set(np.argsort(-np.abs(dev))[:n_band].tolist())
    for idx in problem.rails.values():
        pick |= {int(idx[np.argmax(K[idx])]), int(idx[np.argmin(K[idx])])}
    if len(problem.pairs):
        ratio = problem.inner_to_stock(K)
        for q in np.argsort(-ratio)[:n_pairs]:
            pick |= {int(problem.pairs[q, 0]), int(problem.pairs[q, 1])}
    pick = sorted(pick)
    ev = problem.ev
    o = ev.model.outputs
    out_idx = ev.point_output[problem.points[pick]]
    points = [(o.rail_names[o.rail[i]], float(o.x[i])) for i in out_idx]
    full = FullModel(problem.layout, points=points)
    c_full = full.compliance(problem.moduli(x), points)
    K_full = K.copy()
    K_full[pick] = 1.0 / np.asarray(c_full)
    rel = np.abs(K_full[pick] / K[pick] - 1.0)
    margins = problem.margins(K_full)
    return {"points": len(pick), "max_rel_difference_reduced_vs_full": float(rel.max()),
            "margins_full": margins, "feasible_full": all(m["margin"] >= -1e-9 for m in margins.values()),
            "full_n_dof": int(full.n_dof), "wall_s": time.perf_counter() - t0}


def to_design(runs, x, name: str, settings: Settings) -> Design:
    classes, assignments = [], []
    for r, ((kind, a, b, _, _), v) in enumerate(zip(runs, x)):
        cid = f"C{r + 1}"
        classes.append(PadClass(cid, float(v) * SCALE))
        assignments.append(Assignment(cid, a, b, (kind,)))
    per_plate = plate_pad_stiffness_for_fastener()
    return Design(name=name, classes=tuple(classes), assignments=tuple(assignments), default_plate_pad=per_plate,
                  description=f"optimised: {settings.objective}, band {settings.band}, ratio {settings.ratio_max}, "
                              f"at most {settings.max_classes} classes, min run {settings.min_run}",
                  manufacturable=(settings.grid_lo * SCALE, settings.grid_hi * SCALE))


def _progress(enabled: bool):
    """A progress line: rewritten in place on a terminal, one line every 5 s (and per stage) in a log."""
    start = time.perf_counter()
    tty = sys.stderr.isatty()
    last = [-1e9, ""]

    def say(msg: str):
        if not enabled:
            return
        now = time.perf_counter() - start
        if tty:
            sys.stderr.write(f"\r[{now:6.1f} s] {msg[:100]:100s}")
        elif now - last[0] >= 5.0 or msg.split(":")[0:2] != last[1].split(":")[0:2] and "step" not in msg \
                and "SLSQP" not in msg:
            sys.stderr.write(f"[{now:6.1f} s] {msg}\n")
            last[0], last[1] = now, msg
        sys.stderr.flush()

    return say


def optimise(layout="cn18", method: str = "convex", settings: Settings | None = None, out_dir=None,
             full_check: bool = True, global_search: bool = False, progress: bool = False, name: str | None = None,
             relax: bool = True):
    """Run the whole study; returns the summary dict (and writes the files if out_dir is given).

    If the limits cannot be met and relax is True, the summary also holds `tightest_feasible`: the tightest
    band and ratio the classes can meet and that design (written to OUT/relaxed/)."""
    from padopt.api import evaluator
    from padopt.design.metrics import design_metrics
    from padopt.errors import InputError

    if method not in METHODS:
        raise InputError(f"unknown method '{method}' (one of {', '.join(METHODS)})", entry="--method")
    settings = settings or Settings()
    say = _progress(progress)
    t0 = time.perf_counter()
    ev = evaluator(layout)
    lay = ev.layout
    plates = design_plates(lay)
    solve = METHODS[method]
    # 1. continuous, one variable per design plate, from the original design
    cont = Problem(ev, settings)
    cont.reg_weight = REGULARISATION
    cont.x_ref = np.clip(default_moduli(lay)[plates] / SCALE, settings.grid_lo, settings.grid_hi)
    x0 = np.clip(ev.k0[plates] / SCALE, settings.grid_lo, settings.grid_hi)
    say(f"{method}: continuous problem, {cont.n} plate pads, {len(cont.points)} points")
    stages = {}
    t_stage = time.perf_counter()
    r1: MethodResult = solve(cont, x0, progress=say)
    K1 = cont.evaluate(r1.x).K
    stages["continuous"] = time.perf_counter() - t_stage
    t_stage = time.perf_counter()
    # 2. discrete: at most N classes of contiguous sleeper ranges of one plate kind
    runs, x_final, final_problem, it2, ev2 = design_classes(ev, settings, lay, plates, r1.x, method, say,
                                                            global_search)
    evaluations = cont.n_evaluations + ev2
    iterations = {"continuous": r1.iterations, **it2}
    stages["discrete"] = time.perf_counter() - t_stage
    design = to_design(runs, x_final, name or f"optimised-{method}", settings)
    feasible, margins, K = _feasible(final_problem, x_final)
    summary = {"method": method, "objective": settings.objective, "settings": asdict(settings),
               "objective_value": final_problem.objective_value(K), "feasible": feasible, "margins": margins,
               "continuous": {"objective_value": cont.objective_value(K1), "margins": cont.margins(K1),
                              "message": r1.message},
               "iterations": iterations, "evaluations": evaluations,
               "classes": _class_rows(design)}
    relaxed_out = None
    if not feasible:
        binding = [f"{k}: {m['worst']:.4g} against {m['limit']:.4g} at {m['where']}" for k, m in margins.items()
                   if m["margin"] < 0]
        summary["infeasible_report"] = {"binding": binding, "note": "the best compromise found is returned"}
        if relax:
            say(f"{method}: infeasible; searching the tightest feasible band and ratio")
            t_stage = time.perf_counter()
            s_rel, runs_r, x_r, pb_r, ok = tightest_limits(ev, settings, lay, plates, r1.x, method, say,
                                                           best=(runs, x_final, final_problem))
            check_r, loosened = None, 0
            if full_check:
                check_r, s_rel, loosened = confirm_limits_with_full_model(pb_r, x_r, s_rel)
                if loosened:
                    pb_r = class_problem(ev, s_rel, lay, plates, runs_r)
            design_r = to_design(runs_r, x_r, f"{design.name}-relaxed", s_rel)
            ok, m_r, K_r = _feasible(pb_r, x_r)
            entry = {"band": s_rel.band, "ratio_max": s_rel.ratio_max, "feasible": ok,
                     "objective_value": pb_r.objective_value(K_r), "margins": m_r,
                     "classes": _class_rows(design_r),
                     "dir": "relaxed"}
            if check_r is not None:
                entry["full_check"] = check_r
                entry["loosened_for_full_model"] = loosened
            entry.update({k: v for k, v in design_metrics(lay, design_r, evaluator=ev).items() if k not in entry})
            stages["tightest_feasible"] = time.perf_counter() - t_stage
            summary["tightest_feasible"] = entry
            relaxed_out = (design_r, {"method": method, "settings": asdict(s_rel), **entry})
    if full_check:
        say(f"{method}: re-checking the binding points with the full-resolution model")
        summary["full_check"] = full_recheck(final_problem, x_final)
        stages["full_check"] = summary["full_check"]["wall_s"]
    summary["wall_s"] = time.perf_counter() - t0
    summary["wall_s_by_stage"] = stages
    metrics = design_metrics(lay, design, evaluator=ev)
    summary.update({k: v for k, v in metrics.items() if k not in summary})
    say(f"{method}: done in {summary['wall_s']:.1f} s, objective {summary['objective_value']:.4f}, "
        f"{'feasible' if feasible else 'infeasible'}")
    if progress:
        sys.stderr.write("\n")
    if out_dir is not None:
        write_outputs(Path(out_dir), lay, design, summary, ev)
        if relaxed_out is not None:
            write_outputs(Path(out_dir) / "relaxed", lay, relaxed_out[0], relaxed_out[1], ev)
    return summary, design


def write_outputs(out: Path, lay, design: Design, summary: dict, ev) -> None:
    from padopt.io.figures import plot_profiles
    from padopt.io.pad_table import export_pad_table

    out.mkdir(parents=True, exist_ok=True)
    save_design(design, out / "design.json")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    export_pad_table(design, lay, "csv", out / "pad_table.csv")
    from padopt.errors import InputError

    profiles = {}
    for name in ("original", "table2"):
        try:  # table2 names cn18's sleepers; on other layouts it does not apply
            profiles[name] = ev.profile(plate_moduli(name, lay))
        except InputError:
            pass
    profiles[design.name] = ev.profile(plate_moduli(design, lay))
    plot_profiles(profiles, out / "profiles.png", lay.panel_ranges_m(),
                  title=f"{lay.name}: original, table2 and {design.name}")
