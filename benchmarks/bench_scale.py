"""How the evaluator and its gradient scale with the track length (issue 14): cn18 with longer and longer
approaches, up to 1,600 sleepers, and plain track of 1,600 sleepers (the 330 MB dense Jacobian of issue 14).

    python benchmarks/bench_scale.py              # cn18, +100 m and +200 m approaches a side, cn18 with 742
                                                  # approach sleepers a side (1,599 sleepers), plain 1,600;
                                                  # medians of 5 repeats; the continuous stage 5 times per cn18 case
    python benchmarks/bench_scale.py --quick      # CI size: cn18 and plain 200 / 400, 3 repeats, 1 stage run
    python benchmarks/bench_scale.py --repeats 7 --stage-repeats 1 --json results_scale.json

Per case, medians over the repeats (wall time, perf_counter; CPU time, process_time, in the JSON):
build (Evaluator(layout)), evaluate (every point), and evaluate with gradient at every point and plate:
`previous` (the previous algorithm, ReducedModel.compliance_gradient_reference: the whole window band of
K^-1 and a dense matrix, at every model output), `dense` (evaluate_with_gradient(k): the new kernel, dense
result), `sparse` (sparse=True); `class` (a 6-class map from the segmentation of 0.8 x the ordinary pads, at
the optimiser's points inside the turnout, dense points x classes: what the class stage asks for); the peak
memory of each call (tracemalloc, numba's allocations included, after a first call that builds the pattern;
`first` is that first sparse call) and the continuous stage (padopt.optimise.run.continuous_stage with
Settings(), the convex method; cn18 cases only: its 298 plates and 1,856 points stay the same, only the
track grows). The table gives time and memory per sleeper too; the same-run ratios previous/sparse and
dense/sparse.
"""
from __future__ import annotations

import argparse
import json
import os
import time
import tracemalloc
from dataclasses import dataclass

import numpy as np

import padopt
from padopt.files import write_text_atomic
from padopt.design.model import design_plates
from padopt.fe.evaluator import Evaluator
from padopt.layout.cn18 import build
from padopt.optimise.classes import class_problem, default_moduli, discretise
from padopt.optimise.problem import SCALE, Settings
from padopt.optimise.run import continuous_stage
from machine_info import machine

MB = 1e6
PREVIOUS_LIMIT_MB = 1500.0  # the previous algorithm is skipped where its band and dense matrix would exceed this


@dataclass(frozen=True)
class Case:
    """A layout to time: its label, how to build it, and whether the continuous stage runs on it."""

    label: str
    make: object
    stage: bool


def cases(quick: bool) -> tuple[Case, ...]:
    if quick:
        return (Case("cn18", lambda: padopt.load_layout("cn18"), True),
                Case("plain 200 sleepers", lambda: padopt.plain_track(n_sleepers=200), False),
                Case("plain 400 sleepers", lambda: padopt.plain_track(n_sleepers=400), False))
    return (Case("cn18", lambda: padopt.load_layout("cn18"), True),
            Case("cn18, 100 m approaches", lambda: build(approach_sleepers=167), True),
            Case("cn18_long_approaches (200 m)", lambda: padopt.load_layout("cn18_long_approaches"), True),
            Case("cn18, 742 approach sleepers a side", lambda: build(approach_sleepers=742), True),
            Case("plain 1,600 sleepers", lambda: padopt.plain_track(n_sleepers=1600), False))


def timed(f, repeats: int) -> dict:
    """Medians (ms) of wall and CPU time of f over the repeats."""
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        f()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {"ms": float(np.median(wall) * 1e3), "cpu_ms": float(np.median(cpu) * 1e3)}


def peak_mb(f) -> float:
    """Peak memory (MB) that f allocates above what is held before it (tracemalloc)."""
    tracemalloc.start()
    try:
        f()
        return tracemalloc.get_traced_memory()[1] / MB
    finally:
        tracemalloc.stop()


def class_evaluator(ev: Evaluator):
    """(evaluator with a 6-class map, its points): the class stage's view of the layout."""
    lay = ev.layout
    x_plates = default_moduli(lay)[design_plates(lay)] / SCALE
    problem = class_problem(ev, Settings(), discretise(lay, 0.8 * x_plates, 6, 3))
    return problem.evaluator, problem.points, np.full(problem.n, 100.0) * SCALE


def sizes(ev: Evaluator) -> dict:
    m = ev.model
    w, p = m.window_dofs(), m.rail_p
    return {"sleepers": len(ev.layout.sleepers), "plates": m.n_plates, "points": len(ev.point_x),
            "outputs": len(m.out_band), "band_dof": m.n_band, "window_dof": w, "half_width": p,
            "window_band_MB": m.n_band * (w + 1) * 8 / MB, "ring_MB": (p + 1) * (w + 1) * 8 / MB,
            "dense_MB": len(ev.point_x) * m.n_plates * 8 / MB,
            "previous_MB": (m.n_band * (w + 1) + len(m.out_band) * m.n_plates) * 8 / MB}


def gradient_runs(ev: Evaluator, repeats: int) -> dict:
    """Timings and peak memory of every gradient variant (see the module docstring)."""
    k = ev.k0
    r = {}
    ev._patterns.clear()
    t = time.perf_counter()
    r["first_MB"] = peak_mb(lambda: ev.evaluate_with_gradient(k, sparse=True))
    r["first_ms"] = (time.perf_counter() - t) * 1e3
    _, S = ev.evaluate_with_gradient(k, sparse=True)
    r["nnz"], r["sparse_result_MB"] = int(S.nnz), (S.data.nbytes + S.indices.nbytes + S.indptr.nbytes) / MB
    r["pattern_MB"] = sum(p.nbytes for p in ev._patterns.values()) / MB
    r["sparse"] = {**timed(lambda: ev.evaluate_with_gradient(k, sparse=True), repeats),
                   "MB": peak_mb(lambda: ev.evaluate_with_gradient(k, sparse=True))}
    r["dense"] = {**timed(lambda: ev.evaluate_with_gradient(k), repeats),
                  "MB": peak_mb(lambda: ev.evaluate_with_gradient(k))}
    ce, points, kc = class_evaluator(ev)
    ce.evaluate_with_gradient(kc, points)
    r["class"] = {**timed(lambda: ce.evaluate_with_gradient(kc, points), repeats),
                  "MB": peak_mb(lambda: ce.evaluate_with_gradient(kc, points)), "points": len(points),
                  "classes": int(kc.size)}
    if sizes(ev)["previous_MB"] <= PREVIOUS_LIMIT_MB:
        m = ev.model
        m.compliance_gradient_reference(k)
        r["previous"] = {**timed(lambda: m.compliance_gradient_reference(k), repeats),
                         "MB": peak_mb(lambda: m.compliance_gradient_reference(k))}
    return r


def run_case(case: Case, repeats: int, stage_repeats: int, progress) -> dict:
    lay = case.make()
    progress(f"{case.label}: build")
    out = {"label": case.label, "build": timed(lambda: Evaluator(lay), repeats)}
    ev = Evaluator(lay)
    out["sizes"] = sizes(ev)
    ev.evaluate(ev.k0)
    out["evaluate"] = {**timed(lambda: ev.evaluate(ev.k0), repeats), "MB": peak_mb(lambda: ev.evaluate(ev.k0))}
    progress(f"{case.label}: gradients")
    out["gradient"] = gradient_runs(ev, repeats)
    if case.stage and stage_repeats:
        progress(f"{case.label}: continuous stage x {stage_repeats}")
        runs = [continuous_stage(ev, Settings(), "convex") for _ in range(stage_repeats)]
        out["stage"] = {"s": float(np.median([r.wall_s for r in runs])), "runs_s": [r.wall_s for r in runs],
                        "iterations": runs[-1].result.iterations, "message": runs[-1].result.message,
                        "plates": runs[-1].problem.n, "points": len(runs[-1].problem.points)}
    return out


def _row(r: dict) -> str:
    s, g = r["sizes"], r["gradient"]
    prev = g.get("previous")
    n = s["sleepers"]
    stage = f"{r['stage']['s']:.1f}" if "stage" in r else "-"
    prev_cell = f"{prev['ms']:.1f} / {prev['MB']:.0f}" if prev else f"skipped ({s['previous_MB']:.0f} MB)"
    ratio = f"{prev['ms'] / g['sparse']['ms']:.1f} / {prev['MB'] / g['sparse']['MB']:.1f}" if prev else "-"
    return (f"| {r['label']} | {n} | {s['points']} x {s['plates']} | {r['build']['ms'] / 1e3:.2f} | "
            f"{r['evaluate']['ms']:.1f} | {prev_cell} | {g['dense']['ms']:.1f} / {g['dense']['MB']:.0f} | "
            f"{g['sparse']['ms']:.1f} / {g['sparse']['MB']:.1f} | {g['class']['ms']:.1f} / {g['class']['MB']:.1f} | "
            f"{g['dense']['ms'] / g['sparse']['ms']:.2f} | {ratio} | {stage} |")


def _per_sleeper_row(r: dict) -> str:
    s, g = r["sizes"], r["gradient"]
    n = s["sleepers"]
    return (f"| {r['label']} | {r['build']['ms'] / n:.2f} | {r['evaluate']['ms'] * 1e3 / n:.1f} | "
            f"{g['sparse']['ms'] * 1e3 / n:.1f} | {g['sparse']['MB'] * 1e3 / n:.1f} | "
            f"{g['nnz'] / n:.0f} | {s['window_band_MB']:.1f} | {s['ring_MB'] * 1e3:.0f} | "
            f"{g['first_ms']:.0f} / {g['first_MB']:.1f} | {g['pattern_MB']:.1f} | {r['evaluate']['MB']:.1f} |")


def markdown(res: dict) -> str:
    m = res["machine"]
    head = (f"nproc {m['nproc']}, {m['cpu']}, Python {m['python']}, load average {m['load'][0]:.2f} at "
            f"the start, {res['load_end'][0]:.2f} at the end; medians of {res['repeats']} repeats (wall)")
    times = ("| case | sleepers | points x plates | build (s) | evaluate (ms) | previous gradient (ms / MB) | "
             "dense (ms / MB) | sparse (ms / MB) | class space (ms / MB) | dense / sparse time | previous / "
             "sparse (time / memory) | continuous stage (s) |")
    growth = ("| case | build (ms / sleeper) | evaluate (us / sleeper) | sparse gradient (us / sleeper) | "
              "its peak (kB / sleeper) | entries / sleeper | window band the previous kept (MB) | ring (kB) | "
              "first call with the pattern (ms / MB) | pattern kept (MB) | evaluate's peak (MB) |")
    lines = [head, "", times, "|---" * 12 + "|"]
    lines += [_row(r) for r in res["cases"]]
    lines += ["", growth, "|---" * 11 + "|"]
    lines += [_per_sleeper_row(r) for r in res["cases"]]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="CI size: cn18, plain 200 and 400; 3 repeats")
    ap.add_argument("--repeats", type=int, help="repeats per timing (default 5; quick 3)")
    ap.add_argument("--stage-repeats", type=int, help="continuous stage runs per cn18 case (default 5; quick 1)")
    ap.add_argument("--json", help="write the results to this file too")
    a = ap.parse_args()
    repeats = a.repeats or (3 if a.quick else 5)
    stage_repeats = a.stage_repeats if a.stage_repeats is not None else (1 if a.quick else 5)
    res = {"machine": machine(), "repeats": repeats, "stage_repeats": stage_repeats,
           "command": "python benchmarks/bench_scale.py" + (" --quick" if a.quick else "")}
    res["cases"] = [run_case(c, repeats, stage_repeats, lambda s: print(f"[bench_scale] {s}", flush=True))
                    for c in cases(a.quick)]
    res["load_end"] = os.getloadavg()
    print(markdown(res))
    if a.json:
        write_text_atomic(a.json, json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
