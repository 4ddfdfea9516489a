"""The discrete step's costs on cn18 (issue 14), each against its baseline in the same run:

1. one evaluation after a change of a few plates (what the local search asks): the compliance through the
   incremental condensation (ReducedModel.compliance, RowCondensation) against the full condensation
   (ReducedModel.factor + selected inversion), interleaved, every result checked bit for bit;
2. the plate vectors a real search scores (the first start's search from the convex continuous optimum,
   recorded, then replayed): the rail band rebuilt and factored from the first column a change touches
   (RowCondensation.factored_rail, ldl_banded_resume) against the whole band, alternating, bit for bit;
3. the discrete step (design_classes, convex, second start, from the convex continuous optimum) with the
   relocation candidates on 1 thread against SEARCH_WORKERS threads, alternating, the designs checked equal;
4. the same discrete step with the second start's two searches sharing their merits (search.MeritCache) and
   the resumed factor, against neither (the path before them), each alone as well, alternating: wall,
   plate vectors evaluated, the designs checked equal.

    python benchmarks/bench_search.py [--calls 200] [--repeats 2] [--json FILE]
    python benchmarks/bench_search.py --quick     # CI smoke: one run of each; the discrete step with both changes and without

Prints medians and ratios (baseline / new) and the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

from contextlib import ExitStack
from unittest import mock

import numpy as np

import padopt.optimise.run as run
import padopt.optimise.search as search
from padopt.fe.banded import selected_inverse
from padopt.fe.condense import RowCondensation
from padopt.fe.evaluator import Evaluator
from padopt.files import write_text_atomic
from padopt.layout.load import load_layout
from padopt.optimise.problem import SCALE, Problem, Settings
from padopt.optimise.run import continuous_stage, design_classes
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


_FACTORED_RAIL = RowCondensation.factored_rail


def _whole_factor(self, k, rail_base):
    """RowCondensation.factored_rail without the resume: the whole rail band built and factored (the path
    before it)."""
    self.factor = None
    return _FACTORED_RAIL(self, k, rail_base)


def _scored(ev: Evaluator, x_continuous) -> tuple[Evaluator, np.ndarray, list[np.ndarray]]:
    """(the search's evaluator, its points, the plate vectors ((kN/mm)/m) it scores, in order) of the first
    start's search."""
    xs: list[np.ndarray] = []
    where = []
    real = Problem.penalised_many

    def record(self, batch, workers=1):
        where[:] = [self.evaluator, self.points]
        xs.extend(np.array(x, float) for x in batch)
        return real(self, batch, workers)

    s = Settings()
    start = run.class_stage(ev, s, x_continuous, "convex")
    with mock.patch.object(Problem, "penalised_many", record):
        run.local_search(ev, s, start, x_continuous)
    return where[0], where[1], xs


def resumed_factor_times(ev: Evaluator, x_continuous, repeats: int) -> dict:
    ev, points, xs = _scored(ev, x_continuous)
    walls: dict[str, list[float]] = {"whole": [], "resumed": []}
    results = {}
    for _ in range(repeats):
        for label in walls:
            with ExitStack() as stack:
                if label == "whole":
                    stack.enter_context(mock.patch.object(RowCondensation, "factored_rail", _whole_factor))
                ev.evaluate(np.full_like(xs[0], 60.0) * SCALE, points)  # the same state before each replay
                times, out = [], []
                for x in xs:
                    t = time.perf_counter()
                    out.append(ev.evaluate(x * SCALE, points))
                    times.append(time.perf_counter() - t)
            walls[label].append(statistics.median(times))
            results[label] = out
    assert all(np.array_equal(a, b) for a, b in zip(results["whole"], results["resumed"]))
    whole, resumed = statistics.median(walls["whole"]), statistics.median(walls["resumed"])
    return {"evaluations": len(xs), "whole_ms": whole * 1e3, "resumed_ms": resumed * 1e3, "ratio": whole / resumed}


def _variant(cache: bool, resume: bool) -> ExitStack:
    stack = ExitStack()
    if not cache:  # every search with merits of its own
        stack.enter_context(mock.patch.object(run, "MeritCache", lambda evaluator, settings: None))
    if not resume:
        stack.enter_context(mock.patch.object(RowCondensation, "factored_rail", _whole_factor))
    return stack


def cache_and_resume_times(ev: Evaluator, x_continuous, repeats: int, quick: bool = False) -> dict:
    s = Settings()
    variants = {"neither": (False, False), "cache": (True, False), "resume": (False, True), "both": (True, True)}
    if quick:
        variants = {"neither": variants["neither"], "both": variants["both"]}
    walls: dict[str, list[float]] = {v: [] for v in variants}
    evaluations, designs = {}, {}
    real = Problem.penalised_many
    for _ in range(repeats):
        for label, (cache, resume) in variants.items():
            count = [0]

            def counted(self, xs, workers=1):
                count[0] += len(xs)
                return real(self, xs, workers)

            with _variant(cache, resume), mock.patch.object(Problem, "penalised_many", counted):
                t = time.perf_counter()
                d = design_classes(ev, s, x_continuous, "convex", second_start=True)
                walls[label].append(time.perf_counter() - t)
            evaluations[label] = count[0]
            designs[label] = (tuple((r.kind, r.first_sleeper, r.last_sleeper) for r in d.runs), tuple(d.values))
    assert len(set(designs.values())) == 1, designs
    med = {v: statistics.median(w) for v, w in walls.items()}
    return {"repeats": repeats, "wall_s": med, "evaluations": evaluations,
            **{f"ratio_{v}": med["neither"] / med[v] for v in variants if v != "neither"}}


def discrete_times(ev: Evaluator, repeats: int, x) -> dict:
    s = Settings()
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
    ap.add_argument("--quick", action="store_true",
                    help="CI's smoke: 20 calls, one replay, the discrete step once with and without both changes")
    a = ap.parse_args()
    ev = Evaluator(load_layout("cn18"))
    s = Settings()
    x = continuous_stage(ev, s, "convex").x_plates
    calls, repeats = (20, 1) if a.quick else (a.calls, a.repeats)
    out = {"machine": machine(), "evaluation": evaluation_times(ev, calls),
           "resumed_factor": resumed_factor_times(ev, x, 1 if a.quick else max(repeats, 3))}
    if not a.quick:
        out["discrete"] = discrete_times(ev, repeats, x)
    out["cache_and_resume"] = cache_and_resume_times(ev, x, repeats, a.quick)
    out["machine_end"] = machine()["load"]
    e, r, c = out["evaluation"], out["resumed_factor"], out["cache_and_resume"]
    print(f"machine: nproc {out['machine']['nproc']}, {out['machine']['cpu']}, load {out['machine']['load']}")
    print(f"evaluation after a few plates change ({e['calls']} calls, medians): incremental "
          f"{e['incremental_ms']:.2f} ms, full condensation {e['full_condensation_ms']:.2f} ms, ratio {e['ratio']:.2f}")
    if "discrete" in out:
        d = out["discrete"]
        print(f"discrete step (convex, second start; {d['repeats']} alternating runs, medians): 1 thread "
              f"{d['one_thread_s']:.1f} s, {d['threads']} threads {d['threads_s']:.1f} s, ratio {d['ratio']:.2f}; "
              f"same design, max deviation {d['max_deviation_pct']:.2f} %")
    print(f"the search's own plate vectors ({r['evaluations']} evaluations replayed, medians): whole factor "
          f"{r['whole_ms']:.2f} ms, resumed {r['resumed_ms']:.2f} ms, ratio {r['ratio']:.2f}; bit for bit")
    w, n = c["wall_s"], c["evaluations"]
    names = {"cache": "merit cache", "resume": "resumed factor", "both": "both"}
    timed = ", ".join(f"{names[v]} {w[v]:.2f} s ({n[v]}, ratio {c['ratio_' + v]:.2f})" for v in w if v != "neither")
    print(f"discrete step (convex, second start; {c['repeats']} alternating run(s), medians): neither "
          f"{w['neither']:.2f} s ({n['neither']} evaluations), {timed}; the same design")
    if a.json:
        write_text_atomic(a.json, json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
