"""The convex method's step problems on cn18 (issue 14): row generation (methods.solve_step_rows) and
Clarabel on the conic data (methods.step_conic_data), against one solve of every row through cvxpy (the path
before them), each variant alone as well, alternating in one run.

For each posing (the default maxdev; the ratio objective; rms; limits no design meets, band 0.03 and
ratio 1.10) and each variant, the continuous stage from the continuous start: wall, time in the evaluator,
their ratio (the issue's goal: within 3), steps, step-problem solves, rows per solve, Clarabel's
interior-point iterations, and the objective reached.

    python benchmarks/bench_step_rows.py [--repeats 3] [--json FILE]
    python benchmarks/bench_step_rows.py --quick     # CI smoke: the default posing, once, new and old path

Prints medians and ratios (baseline / new) and the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from unittest import mock

import numpy as np

import padopt.optimise.methods as methods
from padopt.fe.evaluator import Evaluator
from padopt.files import write_text_atomic
from padopt.layout.load import load_layout
from padopt.optimise.classes import continuous_problem, continuous_start
from padopt.optimise.problem import Settings
from machine_info import machine

POSINGS = {"maxdev": Settings(), "ratio": Settings(objective="ratio"), "rms": Settings(objective="rms"),
           "infeasible": Settings(band=0.03, ratio_max=1.10)}
VARIANTS = ("whole_cvxpy", "whole_clarabel", "rows_cvxpy", "rows_clarabel")  # the first: the path before


def stage(ev, settings: Settings, variant: str) -> dict:
    """The convex continuous stage in one variant: wall, evaluation time, steps, solves, rows, iterations."""
    rows_or_whole, solver = variant.split("_")
    solves, rows, iterations = [], [], []
    inner = methods.solve_step_rows
    # "whole": no restricted solve, so every step is one solve of every row (the path before row generation,
    # plus the few milliseconds a stage of choosing the first rows and the rows to hand on)
    limit = methods.ROW_GENERATION_SOLVES if rows_or_whole == "rows" else 0

    def counted(step, x, reg, start=None, step_solver="clarabel"):
        solution = inner(step, x, reg, start, step_solver)
        solves.append(solution.solves)
        rows.append(solution.rows)
        iterations.append(solution.interior_point_iterations)
        return solution

    problem = continuous_problem(ev, settings)
    x0 = continuous_start(ev, settings)
    with mock.patch.object(methods, "solve_step_rows", counted), \
            mock.patch.object(methods, "ROW_GENERATION_SOLVES", limit):
        t = time.perf_counter()
        result = methods.solve_convex(problem, x0, step_solver=solver)
        wall = time.perf_counter() - t
    K = problem.evaluate(result.x).K
    return {"wall_s": wall, "evaluation_s": problem.evaluation_s, "ratio_to_evaluations": wall / problem.evaluation_s,
            "steps": result.iterations, "solves": int(sum(solves)), "rows_last_solve_median": float(np.median(rows)),
            "interior_point_iterations": int(sum(iterations)), "objective": problem.objective_value(K),
            "penalised": problem.penalised(result.x), "message": result.message}


def compare(ev, posings: dict, variants, repeats: int) -> dict:
    """Every variant of every posing, alternating, `repeats` times: medians, and ratios to whole_cvxpy."""
    out = {}
    for name, settings in posings.items():
        runs = {v: [] for v in variants}
        for _ in range(repeats):
            for v in variants:
                runs[v].append(stage(ev, settings, v))
        med = {v: {k: statistics.median(r[k] for r in runs[v]) for k in ("wall_s", "evaluation_s", "ratio_to_evaluations")}
               | {k: runs[v][-1][k] for k in ("steps", "solves", "rows_last_solve_median", "interior_point_iterations",
                                               "objective", "penalised", "message")} for v in variants}
        base = med[variants[0]]["wall_s"]
        for v in variants:
            med[v]["speedup_vs_whole_cvxpy"] = base / med[v]["wall_s"]
        out[name] = med
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true", help="CI's smoke: the default posing once, new and old path")
    a = ap.parse_args()
    ev = Evaluator(load_layout("cn18"))
    stage(ev, Settings(), "rows_clarabel")  # warm-up: numba's cache, the evaluator's first factor
    if a.quick:
        result = compare(ev, {"maxdev": POSINGS["maxdev"]}, ("whole_cvxpy", "rows_clarabel"), 1)
    else:
        result = compare(ev, POSINGS, VARIANTS, a.repeats)
    out = {"machine": machine(), "repeats": 1 if a.quick else a.repeats, "posings": result}
    out["machine_end"] = machine()["load"]
    m = out["machine"]
    print(f"machine: nproc {m['nproc']}, {m['cpu']}, load {m['load']}")
    print(f"convex continuous stage on cn18, {out['repeats']} alternating run(s), medians")
    for name, med in result.items():
        for v, r in med.items():
            print(f"  {name:10s} {v:15s} {r['wall_s']:6.2f} s, evaluator {r['evaluation_s']:.2f} s, "
                  f"ratio {r['ratio_to_evaluations']:.2f}; {r['steps']} steps, {r['solves']} solves, "
                  f"{r['rows_last_solve_median']:.0f} rows, {r['interior_point_iterations']} IP iterations; "
                  f"objective {r['objective']:.7f}; speed-up {r['speedup_vs_whole_cvxpy']:.2f}")
    if a.json:
        write_text_atomic(a.json, json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
