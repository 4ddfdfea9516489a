"""Evaluator speed on cn18 against baselines measured in the same run (medians; ratios).

    python benchmarks/bench_evaluator.py            # full run, prints a Markdown table, writes results.json
    python benchmarks/bench_evaluator.py --quick    # CI smoke: fewer repetitions, small scaling table
    python benchmarks/bench_evaluator.py --full-model   # also time the full-resolution 3-D model

Baselines: (1) naive: the same uncondensed matrix assembled once, one scipy.sparse.linalg.spsolve per load
position (timed on a sample of positions, multiplied by the number of positions); (2) the full-resolution
model (factor once, one solve per position, likewise sampled).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

import padopt
from padopt.files import write_text_atomic
from padopt.fe.evaluator import Evaluator
from padopt.fe.full import FullModel
from machine_info import machine


def median_ms(f, n):
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def bench(quick: bool, full_model: bool) -> dict:
    reps = 5 if quick else 30
    out = {"machine": machine()}
    t = time.perf_counter()
    ev = Evaluator(padopt.load_layout("cn18"))
    out["build_ms"] = (time.perf_counter() - t) * 1e3
    k = ev.k0
    ev.evaluate(k)
    ev.evaluate_with_gradient(k)  # compile
    m = ev.model
    inside = ev.inside
    loads = sorted({(int(m.outputs.rail[i]), float(m.outputs.x[i])) for i in ev.point_output[inside]})
    out["n_rail_dof"] = int(m.n_rail_dof)
    out["n_points"] = int(len(ev.point_x))
    out["n_load_positions_in_turnout"] = len(loads)
    out["evaluate_ms"] = median_ms(lambda: ev.evaluate(k), reps)
    out["evaluate_with_gradient_ms"] = median_ms(lambda: ev.evaluate_with_gradient(k), max(3, reps // 3))
    out["n_plates"] = int(m.n_plates)
    # naive baseline: assemble once, spsolve one load at a time
    K, _ = m.assemble_sparse(k)
    K = K.tocsc()
    out["n_dof_uncondensed"] = int(K.shape[0])
    dof_of = {(int(r), round(float(x), 9)): int(d) for r, x, d in zip(m.outputs.rail, m.outputs.x, m.outputs.dof)}
    rng = np.random.default_rng(0)
    sample = [loads[i] for i in rng.choice(len(loads), size=5 if quick else 30, replace=False)]

    def naive_one(load):
        f = np.zeros(K.shape[0])
        f[dof_of[(load[0], round(load[1], 9))]] = 1.0
        return spla.spsolve(K, f)

    per = [median_ms(lambda ld=ld: naive_one(ld), 1) for ld in sample]
    out["naive_per_load_ms"] = float(np.median(per))
    out["naive_all_loads_ms"] = out["naive_per_load_ms"] * len(loads)
    out["ratio_naive_to_reduced"] = out["naive_all_loads_ms"] / out["evaluate_ms"]
    if full_model:
        names = m.outputs.rail_names
        pts = [(names[r], x) for r, x in sample]
        t = time.perf_counter()
        fm = FullModel(ev.layout, points=pts)
        c = fm.compliance(k, pts[:2])  # build, factor and the first solves
        out["full_build_and_factor_s"] = time.perf_counter() - t
        t = time.perf_counter()
        fm.compliance(k, pts)
        per_full = (time.perf_counter() - t) / len(pts)
        out["full_n_dof"] = int(fm.n_dof)
        out["full_per_load_ms"] = per_full * 1e3
        out["full_all_loads_s"] = out["full_build_and_factor_s"] + per_full * len(loads)
        out["ratio_full_to_reduced"] = out["full_all_loads_s"] * 1e3 / out["evaluate_ms"]
        del c
    # scaling: track length (plain track) and mesh density (cn18)
    scaling = []
    for n in ((50, 100, 200) if quick else (50, 100, 200, 400, 800, 1600)):
        e = Evaluator(padopt.plain_track(n_sleepers=n))
        e.evaluate(e.k0)
        scaling.append({"case": f"plain {n} sleepers", "length_m": n * 0.6, "rail_dof": int(e.model.n_rail_dof),
                        "evaluate_ms": median_ms(lambda e=e: e.evaluate(e.k0), reps),
                        "gradient_ms": median_ms(lambda e=e: e.evaluate_with_gradient(e.k0), 3)})
    for spacing in ((0.15, 0.075) if quick else (0.15, 0.075, 0.0375)):
        e = Evaluator(padopt.load_layout("cn18"), output_spacing=spacing)
        e.evaluate(e.k0)
        scaling.append({"case": f"cn18 output spacing {spacing} m", "length_m": 99.0,
                        "rail_dof": int(e.model.n_rail_dof),
                        "evaluate_ms": median_ms(lambda e=e: e.evaluate(e.k0), reps),
                        "gradient_ms": median_ms(lambda e=e: e.evaluate_with_gradient(e.k0), 3)})
    out["scaling"] = scaling
    return out


def markdown(r: dict) -> str:
    lines = [f"machine: nproc {r['machine']['nproc']}, {r['machine']['cpu']}, Python {r['machine']['python']}",
             "", "| quantity | value |", "|---|---|"]
    for key in ("n_rail_dof", "n_dof_uncondensed", "n_plates", "n_points", "n_load_positions_in_turnout",
                "build_ms", "evaluate_ms", "evaluate_with_gradient_ms", "naive_per_load_ms", "naive_all_loads_ms",
                "ratio_naive_to_reduced", "full_n_dof", "full_build_and_factor_s", "full_per_load_ms",
                "full_all_loads_s", "ratio_full_to_reduced"):
        if key in r:
            v = r[key]
            lines.append(f"| {key} | {v:.4g} |" if isinstance(v, float) else f"| {key} | {v} |")
    lines += ["", "| case | length (m) | rail DOF | evaluate (ms) | with gradient (ms) |", "|---|---|---|---|---|"]
    for s in r["scaling"]:
        lines.append(f"| {s['case']} | {s['length_m']:.0f} | {s['rail_dof']} | {s['evaluate_ms']:.2f} | "
                     f"{s['gradient_ms']:.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--full-model", action="store_true")
    ap.add_argument("--json", default=None, help="write the results here (default: benchmarks/results.json)")
    a = ap.parse_args()
    res = bench(a.quick, a.full_model)
    print(markdown(res))
    if not a.quick:
        write_text_atomic(a.json or Path(__file__).with_name("results.json"), json.dumps(res, indent=2) + "\n")
