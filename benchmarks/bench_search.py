"""The discrete step's costs on cn18 (issue 14), each against its baseline in the same run:

1. one evaluation after a change of a few plates (what the local search asks): the compliance through the
   incremental condensation (ReducedModel.compliance, RowCondensation) against the full condensation
   (ReducedModel.factor + selected inversion), interleaved, every result checked bit for bit;
2. the discrete step (design_classes, convex, second start, from the convex continuous optimum) with the
   relocation candidates on 1 thread against SEARCH_WORKERS threads, alternating, the designs checked equal.

    python benchmarks/bench_search.py [--calls 200] [--repeats 2] [--json FILE]

Prints medians and ratios (baseline / new) and the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import padopt.optimise.search as search
from padopt.fe.banded import selected_inverse
from padopt.fe.evaluator import Evaluator
from padopt.files import write_text_atomic
from padopt.layout.load import load_layout
from padopt.optimise.classes import continuous_problem, continuous_start
from padopt.optimise.methods import solve_convex
from padopt.optimise.problem import Settings
from padopt.optimise.run import design_classes
from machine_info import machine


def search_like_moduli(k0: np.ndarray, calls: int, seed: int = 0) -> list[np.ndarray]:
    """A walk of pad moduli (N/m per m) changing 1-6 plates a step, as the local search's moves do."""
    rng = np.random.default_rng(seed)
    ks, k = [], k0.copy()
    for _ in range(calls):
        k = k.copy()
        idx = rng.choice(len(k), size=int(rng.integers(1, 7)), replace=False)
        k[idx] = k0[idx] * rng.uniform(0.4, 1.6, len(idx))
        ks.append(k)
    return ks


def evaluation_times(ev: Evaluator, calls: int) -> dict:
    model = ev.model
    ks = search_like_moduli(ev.k0, calls)
    inc, full = [], []
    for k in ks:
        t = time.perf_counter()
        a = model.compliance(k)
        inc.append(time.perf_counter() - t)
        t = time.perf_counter()
        b = selected_inverse(model.factor(k).rail, model.rail_p)[model.out_band, 0]
        full.append(time.perf_counter() - t)
        assert np.array_equal(a, b)
    m_inc, m_full = statistics.median(inc), statistics.median(full)
    return {"calls": calls, "incremental_ms": m_inc * 1e3, "full_condensation_ms": m_full * 1e3,
            "ratio": m_full / m_inc}


def discrete_times(ev: Evaluator, repeats: int) -> dict:
    s = Settings()
    p = continuous_problem(ev, s)
    x = solve_convex(p, continuous_start(ev, s)).x
    threads = search.SEARCH_WORKERS
    walls = {1: [], threads: []}
    designs = {}
    for _ in range(repeats):
        for w in (1, threads):
            search.SEARCH_WORKERS = w
            t = time.perf_counter()
            d = design_classes(ev, s, x, "convex", second_start=True)
            walls[w].append(time.perf_counter() - t)
            designs[w] = (tuple(d.runs), tuple(d.values))
    search.SEARCH_WORKERS = threads
    assert designs[1] == designs[threads]
    one, many = statistics.median(walls[1]), statistics.median(walls[threads])
    maxdev = d.problem.objective_value(d.problem.evaluate(d.values).K)
    return {"threads": threads, "one_thread_s": one, "threads_s": many, "ratio": one / many,
            "max_deviation_pct": 100 * maxdev, "repeats": repeats}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    ev = Evaluator(load_layout("cn18"))
    out = {"machine": machine(), "evaluation": evaluation_times(ev, a.calls),
           "discrete": discrete_times(ev, a.repeats)}
    out["machine_end"] = machine()["load"]
    e, d = out["evaluation"], out["discrete"]
    print(f"machine: nproc {out['machine']['nproc']}, {out['machine']['cpu']}, load {out['machine']['load']}")
    print(f"evaluation after a few plates change ({e['calls']} calls, medians): incremental "
          f"{e['incremental_ms']:.2f} ms, full condensation {e['full_condensation_ms']:.2f} ms, ratio {e['ratio']:.2f}")
    print(f"discrete step (convex, second start; {d['repeats']} alternating runs, medians): 1 thread "
          f"{d['one_thread_s']:.1f} s, {d['threads']} threads {d['threads_s']:.1f} s, ratio {d['ratio']:.2f}; "
          f"same design, max deviation {d['max_deviation_pct']:.2f} %")
    if a.json:
        write_text_atomic(a.json, json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
