"""The optimiser's stages on cn18 (issue 14), each against its baseline in the same run, alternating:

1. kept gradient: the continuous stage (convex and casadi) with the sparse dK/dx kept at GRADIENT_TOLERANCE
   against every entry of the 8 m window (gradient_tolerance 0): wall, time in the evaluator, iterations, the
   objective and the largest pad difference between the two optima, the entries and the certificate;
2. Clarabel's step tolerance: the convex continuous stage with CLARABEL_SETTINGS against Clarabel's defaults
   (QDLDL only), both on the kept gradient: wall and interior-point iterations per step;
3. the step model truncated at STEP_MODEL_TOLERANCE (every entry of the kept gradient as the baseline),
   Clarabel's iterative refinement off (on as the baseline), MUMPS' QAMD ordering for IPOPT (MUMPS'
   automatic choice as the baseline, the casadi continuous stage) and IPOPT's elastic class problem (hard
   rows as the baseline), each on cn18;
4. the full-resolution re-check's compliance at the binding points: the loaded block and one forward sweep
   per point (FullModel.compliance) against the whole stiffness factored and SuperLU's solves of the unit
   loads (the previous path), on one model; and the model's construction with the beams' exact zeros left
   out against the assembly that keeps them (the previous element_entries), results checked to 1e-10.

    python benchmarks/bench_optimiser_stages.py [--repeats 3] [--json FILE]
    python benchmarks/bench_optimiser_stages.py --quick     # CI's smoke: one run of each (kept gradient: convex only)

Prints medians and ratios (baseline / new) and the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from functools import partial
from unittest import mock

import numpy as np

import padopt.fe.full as full_module
import padopt.optimise.methods as methods
from padopt.fe.assembly import element_entries
from padopt.fe.evaluator import Evaluator
from padopt.files import write_text_atomic
from padopt.fe.full import FullModel, superlu_inverse_diagonal, W
from padopt.layout.load import load_layout
from padopt.optimise.classes import class_problem, continuous_problem, continuous_start, discretise
from padopt.optimise.problem import GRADIENT_TOLERANCE, Settings, violation
from padopt.optimise.run import StudyFullModel, continuous_stage, verification
from machine_info import machine


def _continuous(ev, method: str, tolerance: float) -> dict:
    s = Settings()
    p = continuous_problem(ev, s)
    p.gradient_tolerance = tolerance
    t = time.perf_counter()
    r = methods.METHODS[method](p, continuous_start(ev, s))
    wall = time.perf_counter() - t
    K = p.evaluate(r.x).K
    return {"wall_s": wall, "evaluation_s": p.evaluation_s, "iterations": r.iterations, "x": r.x,
            "objective": p.objective_value(K), "entries": p.gradient_entries, "certificate": p.gradient_truncation}


def kept_gradient(ev, repeats: int, methods_run=("convex", "casadi")) -> dict:
    out = {}
    for method in methods_run:
        runs = {0.0: [], GRADIENT_TOLERANCE: []}
        for _ in range(repeats):
            for tol in runs:
                runs[tol].append(_continuous(ev, method, tol))
        whole, kept = runs[0.0][-1], runs[GRADIENT_TOLERANCE][-1]
        med = {tol: statistics.median(r["wall_s"] for r in rs) for tol, rs in runs.items()}
        out[method] = {"window_s": med[0.0], "kept_s": med[GRADIENT_TOLERANCE], "ratio": med[0.0] / med[GRADIENT_TOLERANCE],
                       "window_evaluation_s": statistics.median(r["evaluation_s"] for r in runs[0.0]),
                       "kept_evaluation_s": statistics.median(r["evaluation_s"] for r in runs[GRADIENT_TOLERANCE]),
                       "iterations": [whole["iterations"], kept["iterations"]],
                       "objective_difference": abs(kept["objective"] - whole["objective"]),
                       "max_pad_difference": float(np.abs(kept["x"] - whole["x"]).max()),
                       "entries": kept["entries"], "certificate": kept["certificate"]}
    return out


def clarabel_tolerance(ev, repeats: int) -> dict:
    settings = dict(methods.CLARABEL_SETTINGS)
    iterations: dict = {}
    original = methods.STEP_SOLVERS["clarabel"]

    def counted(label):
        def solve(step, x, reg):
            solved = original(step, x, reg)
            iterations.setdefault(label, []).append(solved.iterations)
            return solved
        return solve

    walls: dict = {"default": [], "step": []}
    objective = {}
    try:
        for _ in range(repeats):
            for label, chosen in (("default", {"direct_solve_method": "qdldl"}), ("step", settings)):
                methods.CLARABEL_SETTINGS = chosen
                iterations[label] = []
                methods.STEP_SOLVERS["clarabel"] = counted(label)
                r = _continuous(ev, "convex", GRADIENT_TOLERANCE)
                walls[label].append(r["wall_s"])
                objective[label] = r["objective"]
    finally:
        methods.CLARABEL_SETTINGS, methods.STEP_SOLVERS["clarabel"] = settings, original
    d, s = statistics.median(walls["default"]), statistics.median(walls["step"])
    return {"default_s": d, "step_s": s, "ratio": d / s, "ipm_iterations": iterations,
            "objective_difference": abs(objective["step"] - objective["default"])}


def _alternate(repeats: int, variants: dict, run) -> dict:
    """run(label) for each label of variants (label -> setter) in turn, `repeats` times: label -> runs."""
    runs = {label: [] for label in variants}
    for _ in range(repeats):
        for label, setter in variants.items():
            with setter():
                runs[label].append(run(label))
    return runs


def _setting(module, name, value):
    """A fresh context (unittest.mock.patch.object) that sets module.name to value and restores it."""
    return partial(mock.patch.object, module, name, value)


def step_model(ev, repeats: int) -> dict:
    """The convex continuous stage with the step model truncated at STEP_MODEL_TOLERANCE against every
    entry of the kept gradient in the step problem (tolerance 0), with CLARABEL_SETTINGS as they are."""
    entries: dict = {}
    original = methods.step_model_jacobian

    def counted(label):
        def model(J, K, reach, tolerance=None):
            out = original(J, K, reach, tolerance)
            entries.setdefault(label, []).append(out.nnz)
            return out
        return model

    variants = {"whole": _setting(methods, "STEP_MODEL_TOLERANCE", 0.0),
                "truncated": _setting(methods, "STEP_MODEL_TOLERANCE", methods.STEP_MODEL_TOLERANCE)}

    def run(label):
        entries[label] = []
        with mock.patch.object(methods, "step_model_jacobian", counted(label)):
            return _continuous(ev, "convex", GRADIENT_TOLERANCE)

    runs = _alternate(repeats, variants, run)
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    w, c = runs["whole"][-1], runs["truncated"][-1]
    return {"whole_s": med["whole"], "truncated_s": med["truncated"], "ratio": med["whole"] / med["truncated"],
            "evaluation_s": statistics.median(r["evaluation_s"] for r in runs["truncated"]),
            "iterations": [w["iterations"], c["iterations"]], "objective_difference": abs(c["objective"] - w["objective"]),
            "max_pad_difference": float(np.abs(c["x"] - w["x"]).max()),
            "entries_per_step": {k: [int(v) for v in e] for k, e in entries.items()}}


def refinement(ev, repeats: int) -> dict:
    """The convex continuous stage with Clarabel's iterative refinement (its default) against without it
    (CLARABEL_SETTINGS), the step model truncated in both."""
    off = dict(methods.CLARABEL_SETTINGS)
    on = {**off, "iterative_refinement_enable": True}
    variants = {"refined": _setting(methods, "CLARABEL_SETTINGS", on), "unrefined": _setting(methods, "CLARABEL_SETTINGS", off)}
    runs = _alternate(repeats, variants, lambda label: _continuous(ev, "convex", GRADIENT_TOLERANCE))
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    a, b = runs["refined"][-1], runs["unrefined"][-1]
    return {"refined_s": med["refined"], "unrefined_s": med["unrefined"], "ratio": med["refined"] / med["unrefined"],
            "iterations": [a["iterations"], b["iterations"]], "objective_difference": abs(a["objective"] - b["objective"])}


def mumps_ordering(ev, repeats: int) -> dict:
    """The casadi continuous stage with MUMPS' automatic ordering (mumps_pivot_order 7, IPOPT's default)
    against IPOPT_LINEAR_SOLVER (QAMD): wall, time in the evaluator, the stage / evaluations ratio, iterations."""
    qamd = dict(methods.IPOPT_LINEAR_SOLVER)
    auto = {**qamd, "ipopt.mumps_pivot_order": 7}
    variants = {"automatic": _setting(methods, "IPOPT_LINEAR_SOLVER", auto),
                "qamd": _setting(methods, "IPOPT_LINEAR_SOLVER", qamd)}
    runs = _alternate(repeats, variants, lambda label: _continuous(ev, "casadi", GRADIENT_TOLERANCE))
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    stage_ratio = {k: statistics.median(r["wall_s"] / r["evaluation_s"] for r in v) for k, v in runs.items()}
    a, b = runs["automatic"][-1], runs["qamd"][-1]
    return {"automatic_s": med["automatic"], "qamd_s": med["qamd"], "ratio": med["automatic"] / med["qamd"],
            "stage_over_evaluations": stage_ratio, "iterations": [a["iterations"], b["iterations"]],
            "objective_difference": abs(a["objective"] - b["objective"])}


def elastic_classes(ev, repeats: int) -> dict:
    """IPOPT on cn18's 6-class problem (the segmentation of the convex continuous optimum; the default ratio
    limit cannot be met): hard rows (elastic=False, before this change) against the elastic formulation."""
    s = Settings()
    x_continuous = continuous_stage(ev, s, "convex").x_plates
    runs = tuple(discretise(ev.layout, x_continuous, s.max_classes, s.min_run))
    x0 = np.clip([r.value for r in runs], s.grid_lo, s.grid_hi)
    out = {True: [], False: []}
    for _ in range(repeats):
        for elastic in (False, True):
            p = class_problem(ev, s, runs)
            t = time.perf_counter()
            r = methods.solve_casadi(p, x0, elastic=elastic)
            wall = time.perf_counter() - t
            K = p.evaluate(r.x).K
            out[elastic].append({"wall_s": wall, "iterations": r.iterations, "status": r.message,
                                 "evaluations": p.n_evaluations, "objective": p.objective_value(K),
                                 "violation": violation(p.margins(K), relative=True), "penalised": p.penalised(r.x)})
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in out.items()}
    return {"hard_s": med[False], "elastic_s": med[True], "ratio": med[False] / med[True],
            "hard": out[False][-1], "elastic": out[True][-1]}


def full_recheck(ev, repeats: int) -> dict:
    p = continuous_problem(ev, Settings())
    x = continuous_start(ev, Settings())
    k = p.moduli(x)
    shared = StudyFullModel(p)
    check = verification(p, x, full_model=shared)  # builds the model; its binding points:
    K = p.evaluate(x).K
    pick = np.argsort(-np.abs(p.deviation(K)))[:check.points]
    points = [shared.points[i] for i in pick]
    model = shared.model()
    dofs = np.array([6 * model.node_of(n, xx) + W for n, xx in points], np.int64)
    solve = {"whole": [], "block": []}
    build = {"zeros_kept": [], "zeros_dropped": []}
    for _ in range(repeats):
        t = time.perf_counter()
        whole = superlu_inverse_diagonal(model.factor(k), dofs)
        solve["whole"].append(time.perf_counter() - t)
        t = time.perf_counter()
        block = model.compliance(k, points)
        solve["block"].append(time.perf_counter() - t)
        assert np.abs(block / whole - 1).max() <= 1e-10
        dropped = full_module.nonzero_element_entries
        try:
            full_module.nonzero_element_entries = element_entries
            t = time.perf_counter()
            kept_model = FullModel(p.layout, points=points)
            build["zeros_kept"].append(time.perf_counter() - t)
        finally:
            full_module.nonzero_element_entries = dropped
        t = time.perf_counter()
        dropped_model = FullModel(p.layout, points=points)
        build["zeros_dropped"].append(time.perf_counter() - t)
        assert abs(kept_model.stiffness(k) - dropped_model.stiffness(k)).max() <= 1e-14 * abs(dropped_model.stiffness(k)).max()
    med = {key: statistics.median(v) for key, v in {**solve, **build}.items()}
    return {"points": len(points), "n_dof": model.n_dof, "whole_solve_s": med["whole"], "block_solve_s": med["block"],
            "solve_ratio": med["whole"] / med["block"], "build_zeros_kept_s": med["zeros_kept"],
            "build_zeros_dropped_s": med["zeros_dropped"], "build_ratio": med["zeros_kept"] / med["zeros_dropped"]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true", help="one run of each; the kept-gradient comparison for the convex method only (CI)")
    a = ap.parse_args()
    if a.quick:
        a.repeats = 1
    ev = Evaluator(load_layout("cn18"))
    continuous_problem(ev, Settings()).evaluate(continuous_start(ev, Settings()), gradient=True, sparse=True)  # compile
    out = {"machine": machine(), "kept_gradient": kept_gradient(ev, a.repeats, ("convex",) if a.quick else ("convex", "casadi")),
           "clarabel": clarabel_tolerance(ev, a.repeats), "step_model": step_model(ev, a.repeats),
           "refinement": refinement(ev, a.repeats), "mumps_ordering": mumps_ordering(ev, a.repeats),
           "elastic_classes": elastic_classes(ev, a.repeats),
           "full_recheck": full_recheck(ev, a.repeats)}
    out["machine_end"] = machine()["load"]
    m = out["machine"]
    print(f"machine: nproc {m['nproc']}, {m['cpu']}, load {m['load']} -> {out['machine_end']}; {a.repeats} alternating runs, medians")
    for method, r in out["kept_gradient"].items():
        print(f"kept gradient, {method} continuous stage: window {r['window_s']:.2f} s, kept {r['kept_s']:.2f} s, "
              f"ratio {r['ratio']:.2f}; in the evaluator {r['window_evaluation_s']:.2f} / {r['kept_evaluation_s']:.2f} s; "
              f"iterations {r['iterations']}; objective difference {r['objective_difference']:.1e}, pads within "
              f"{r['max_pad_difference']:.2f} (kN/mm)/m; {r['entries']} entries kept, certificate {r['certificate']:.1e}")
    c = out["clarabel"]
    print(f"Clarabel step tolerance, convex continuous stage: defaults {c['default_s']:.2f} s, CLARABEL_SETTINGS "
          f"{c['step_s']:.2f} s, ratio {c['ratio']:.2f}; interior-point iterations per step {c['ipm_iterations']}; "
          f"objective difference {c['objective_difference']:.1e}")
    c = out["step_model"]
    print(f"step model truncated at STEP_MODEL_TOLERANCE, convex continuous stage: every entry {c['whole_s']:.2f} s, "
          f"truncated {c['truncated_s']:.2f} s, ratio {c['ratio']:.2f} (in the evaluator {c['evaluation_s']:.2f} s); "
          f"iterations {c['iterations']}; objective difference {c['objective_difference']:.1e}, pads within "
          f"{c['max_pad_difference']:.2f} (kN/mm)/m; step entries {c['entries_per_step']}")
    c = out["refinement"]
    print(f"Clarabel's iterative refinement, convex continuous stage: on {c['refined_s']:.2f} s, off {c['unrefined_s']:.2f} s, "
          f"ratio {c['ratio']:.2f}; iterations {c['iterations']}; objective difference {c['objective_difference']:.1e}")
    c = out["mumps_ordering"]
    print(f"MUMPS ordering, casadi continuous stage: automatic {c['automatic_s']:.2f} s, QAMD {c['qamd_s']:.2f} s, "
          f"ratio {c['ratio']:.2f}; stage / its evaluations {c['stage_over_evaluations']['automatic']:.2f} -> "
          f"{c['stage_over_evaluations']['qamd']:.2f}; iterations {c['iterations']}; objective difference "
          f"{c['objective_difference']:.1e}")
    c = out["elastic_classes"]
    for label in ("hard", "elastic"):
        r = c[label]
        print(f"IPOPT, cn18 6-class problem, {label} rows: {r['wall_s']:.2f} s, {r['iterations']} iterations, "
              f"{r['evaluations']} evaluations, {r['status']}; objective {r['objective']:.6f}, relative violation "
              f"{r['violation']:.3e}, penalised {r['penalised']:.6f}")
    print(f"  ratio (hard / elastic, medians) {c['ratio']:.2f}")
    f = out["full_recheck"]
    print(f"full re-check ({f['points']} points, {f['n_dof']} DOFs): whole factor + SuperLU solves {f['whole_solve_s']:.2f} s, "
          f"loaded block + forward sweeps {f['block_solve_s']:.2f} s, ratio {f['solve_ratio']:.2f}; construction with "
          f"the zeros {f['build_zeros_kept_s']:.2f} s, without {f['build_zeros_dropped_s']:.2f} s, ratio {f['build_ratio']:.2f}")
    if a.json:
        write_text_atomic(a.json, json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
