"""Study: the best objective against the number of pad classes (1 to 10) on cn18, as a Pareto curve: with
the default posing (padopt.optimise.problem.Settings: no band limit, ratio <= 1.25) the smallest max deviation
from ordinary track that N classes reach under the ratio limit.

    python studies/pareto_classes.py [--out runs/pareto] [--method convex] [--max 10]

The continuous optimum is computed once; for each N the exact segmentation, class values and grid follow
(the same stages as `padopt optimise`: `continuous_stage`, `design_classes`). For N >= 2 a second start is tried as well: the
design found for N - 1 with one more class placed by the local search's relocation step (`search_runs` with
free_runs=1), and the better of the two is kept by the optimiser's merit (`Problem.penalised`: the objective plus
ten times the worst constraint violation), so that a class more never makes the design worse by that merit.
The "best with at most N" column follows the same merit. Results are appended to OUT/pareto.jsonl as each N finishes and a
finished N is skipped on a rerun (resume). OUT/pareto.png plots max deviation and variation ratio.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from padopt.fe.evaluator import Evaluator
from padopt.layout.load import load_layout
from padopt.optimise.classes import Run, class_problem
from padopt.optimise.methods import METHODS
from padopt.optimise.problem import Settings, feasible
from padopt.optimise.run import continuous_stage, design_classes
from padopt.optimise.search import MeritCache, search_runs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/pareto")
    ap.add_argument("--method", default="convex", choices=list(METHODS))
    ap.add_argument("--max", type=int, default=10)
    ap.add_argument("--layout", default="cn18")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "pareto.jsonl"
    done = {json.loads(line)["max_classes"]: json.loads(line) for line in log.read_text().splitlines()} \
        if log.exists() else {}
    ev = Evaluator(load_layout(a.layout))
    lay = ev.layout
    base = Settings()
    cont_file = out / "continuous.npy"
    if cont_file.exists():
        x_cont = np.load(cont_file)
    else:
        x_cont = continuous_stage(ev, base, a.method).x_plates
        np.save(cont_file, x_cont)
    cache = MeritCache(ev, base)  # every N has the same posing: a design scored for one N is not scored again
    for n in range(1, a.max + 1):
        if n in done:
            continue
        row = best_with(ev, replace(base, max_classes=n), x_cont, a.method, done.get(n - 1), cache)
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        done[n] = row
        print(f"N = {n}: max deviation {row['max_deviation_pct']:.2f} %, variation {row['max_variation_ratio']:.3f}, "
              f"{'feasible' if row['feasible'] else 'infeasible'} ({row['start']})", flush=True)
    ns = sorted(done)
    # a design with fewer classes is admissible for more classes: the front is the best with at most N, by the
    # optimiser's own merit (feasible first, then the penalised objective), reported by its max deviation
    best, front = (True, np.inf, np.inf), []
    for n in ns:
        best = min(best, (not done[n]["feasible"], done[n]["penalised"], done[n]["max_deviation_pct"]))
        front.append(best[2])
    (out / "pareto.md").write_text("| N | classes used | max deviation (%) | variation | feasible | best with at most N (%) "
                                   "| start |\n|---|---|---|---|---|---|---|\n" + "".join(
        f"| {n} | {done[n]['classes']} | {done[n]['max_deviation_pct']:.2f} | {done[n]['max_variation_ratio']:.3f} | "
        f"{done[n]['feasible']} | {f:.2f} | {done[n].get('start', 'segmentation')} |\n" for n, f in zip(ns, front)))
    plot(out / "pareto.png", done, front, base, f"{lay.name}: best design against the number of pad classes ({a.method})")

def best_with(ev, s: Settings, x_cont, method: str, prev: dict | None, cache: MeritCache | None = None) -> dict:
    """The pareto.jsonl row for at most s.max_classes classes: the segmentation's design, or the warm start
    from the previous row's design with one free class if that is better by the optimiser's merit. cache: the
    merits scored for other N (the same rows with or without it)."""
    d = design_classes(ev, s, x_cont, method, merit_cache=cache)
    runs, x, pb = d.runs, d.values, d.problem
    start = "segmentation"
    if prev is not None:  # warm start: the N - 1 design plus one class placed where it helps most
        prev_runs = [Run(k, a_, b, v, ()) for (k, a_, b), v in zip(prev["runs"], prev["values_kN_per_mm_per_m"])]
        warm = search_runs(ev, s, prev_runs, np.array(prev["values_kN_per_mm_per_m"]), x_continuous=x_cont,
                           free_runs=1, merit_cache=cache)
        pb_w = class_problem(ev, s, warm.runs)
        if pb_w.penalised(warm.values) < pb.penalised(x) - 1e-12:
            runs, x, pb, start = warm.runs, warm.values, pb_w, f"warm from N = {prev['max_classes']}"
    K = pb.evaluate(x).K
    m = pb.margins(K)
    return {"max_classes": s.max_classes, "classes": len(runs),
            "max_deviation_pct": float(np.abs(pb.deviation(K)).max() * 100),
            "max_variation_ratio": float(max(pb.variation(K).values())),
            "max_inner_to_stock": m["inner_to_stock"]["worst"], "feasible": feasible(m),
            "values_kN_per_mm_per_m": [float(v) for v in x],
            "runs": [(r.kind, r.first_sleeper, r.last_sleeper) for r in runs], "start": start,
            "penalised": pb.penalised(x)}


def plot(path: Path, done: dict, front: list, base: Settings, title: str) -> None:
    """Max deviation (per N and the best with at most N) and max variation ratio against N."""
    ns = sorted(done)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].plot(ns, [done[n]["max_deviation_pct"] for n in ns], "o-", label="segmentation with N classes")
    ax[0].step(ns, front, where="post", color="k", lw=1.0, label="best with at most N")
    if base.band is not None:  # the default posing has no band: the max deviation is what is minimised
        ax[0].axhline(base.band * 100, color="r", ls="--", lw=0.8, label=f"band ({base.band * 100:g} %)")
    ax[0].set_ylabel("max deviation from plain track (%)")
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    ax[1].plot(ns, [done[n]["max_variation_ratio"] for n in ns], "s-", color="tab:green")
    ax[1].axhline(base.ratio_max, color="r", ls="--", lw=0.8, label=f"ratio limit ({base.ratio_max:g})")
    ax[1].set_ylabel("max variation ratio (-)")
    ax[1].set_xlabel("number of pad classes N")
    ax[1].legend()
    ax[1].grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)



if __name__ == "__main__":
    main()
