"""The continuous stage's variables on cn18 (issue 14, assumption O4): one pad per design plate against one per
plate kind and sleeper (Settings.continuous_variables), for each method, alternating in one run.

For each method and each choice, the continuous stage from the continuous start (run.continuous_stage): wall,
time in the evaluator, their ratio (the issue's goal: within 3), evaluations, iterations, the objective and
merit reached; then, unless --stage-only, the class design the discrete step makes from it (run.design_classes,
second start on) and its max deviation, so that a faster stage is seen beside what it leads to.

    python benchmarks/bench_continuous_variables.py [--repeats 3] [--methods scipy,casadi,convex] [--json FILE]
    python benchmarks/bench_continuous_variables.py --quick     # CI smoke: scipy's stage once in each

Prints medians, the ratio plate / sleeper of the stage's wall time, and the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace

from padopt.fe.evaluator import Evaluator
from padopt.files import write_text_atomic
from padopt.layout.load import load_layout
from padopt.optimise.problem import CONTINUOUS_VARIABLES, Settings
from padopt.optimise.run import continuous_stage, design_classes
from machine_info import machine


def run_once(ev, settings: Settings, method: str, variables: str, discrete: bool) -> dict:
    """One continuous stage (and the discrete step from it) with the given variables."""
    s = replace(settings, continuous_variables=variables)
    t = time.perf_counter()
    stage = continuous_stage(ev, s, method)
    wall = time.perf_counter() - t
    p = stage.problem
    out = {"wall_s": wall, "evaluation_s": p.evaluation_s, "ratio_to_evaluations": wall / p.evaluation_s,
           "evaluations": p.n_evaluations, "iterations": stage.result.iterations, "variables": p.n,
           "objective": p.objective_value(p.evaluate(stage.result.x).K), "penalised": p.penalised(stage.result.x)}
    if discrete:
        t = time.perf_counter()
        d = design_classes(ev, s, stage.x_plates, method, second_start=True)
        out["discrete_s"] = time.perf_counter() - t
        out["class_design_penalised"] = d.problem.penalised(d.values)
        out["class_design_objective"] = d.problem.objective_value(d.problem.evaluate(d.values).K)
    return out


def compare(ev, settings: Settings, methods, repeats: int, discrete: bool) -> dict:
    """Each method in both variable choices, alternating, `repeats` times: medians and the ratio."""
    out = {}
    for method in methods:
        runs = {v: [] for v in CONTINUOUS_VARIABLES}
        for _ in range(repeats):
            for v in CONTINUOUS_VARIABLES:
                runs[v].append(run_once(ev, settings, method, v, discrete))
        timed = ("wall_s", "evaluation_s", "ratio_to_evaluations") + (("discrete_s",) if discrete else ())
        med = {v: {k: statistics.median(r[k] for r in runs[v]) for k in timed}
               | {k: val for k, val in runs[v][-1].items() if k not in timed} for v in CONTINUOUS_VARIABLES}
        med["plate_over_sleeper_wall"] = med["plate"]["wall_s"] / med["sleeper"]["wall_s"]
        out[method] = med
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--methods", default="scipy,casadi,convex")
    ap.add_argument("--stage-only", action="store_true", help="the continuous stage only, not the discrete step")
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true", help="CI's smoke: scipy's stage once in each choice")
    a = ap.parse_args()
    ev = Evaluator(load_layout("cn18"))
    run_once(ev, Settings(), "convex", "plate", False)  # warm-up: numba's cache, the evaluator's first factor
    methods = ("scipy",) if a.quick else tuple(a.methods.split(","))
    repeats = 1 if a.quick else a.repeats
    result = compare(ev, Settings(), methods, repeats, discrete=not (a.quick or a.stage_only))
    out = {"machine": machine(), "repeats": repeats, "methods": result}
    out["machine_end"] = machine()["load"]
    m = out["machine"]
    print(f"machine: nproc {m['nproc']}, {m['cpu']}, load {m['load']}")
    print(f"continuous stage on cn18 per design plate and per plate kind and sleeper, {repeats} alternating "
          f"run(s), medians")
    for method, med in result.items():
        for v in CONTINUOUS_VARIABLES:
            r = med[v]
            line = (f"  {method:7s} {v:8s} {r['variables']:4d} pads: {r['wall_s']:6.2f} s, evaluator "
                    f"{r['evaluation_s']:.2f} s, ratio {r['ratio_to_evaluations']:.2f}; {r['evaluations']} "
                    f"evaluations, {r['iterations']} iterations; objective {r['objective']:.7f}")
            if "discrete_s" in r:
                line += (f"; discrete step {r['discrete_s']:.2f} s to max deviation "
                         f"{100 * r['class_design_objective']:.4f} %")
            print(line)
        print(f"  {method:7s} stage wall, plate / sleeper: {med['plate_over_sleeper_wall']:.2f}")
    if a.json:
        write_text_atomic(a.json, json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
