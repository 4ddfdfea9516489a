"""Benchmark: the README's main job (convex, at most 6 classes, the default posing) end to end, with and
without the discrete step's second start, alternating in one run so that both see the same machine load;
with --prefetch, instead with and without the full model built beside the optimiser (the default) against
built at the re-check.

    python studies/main_job_timing.py [--repeats 3] [--layout cn18] [--prefetch]

Prints per run the wall time by stage, the largest deviation and whether the limits are met, then the
medians and their ratio (second start / single start, or at the re-check / beside the optimiser)."""
from __future__ import annotations

import argparse
import statistics

from padopt.fe.evaluator import Evaluator
from padopt.layout.load import load_layout
from padopt.optimise.problem import Settings
from padopt.optimise.run import optimise


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--layout", default="cn18")
    ap.add_argument("--prefetch", action="store_true", help="compare the full model built beside the optimiser "
                    "(the default) with built at the re-check, both with the second start")
    a = ap.parse_args()
    ev = Evaluator(load_layout(a.layout))
    option = "prefetch_full_model" if a.prefetch else "second_start"
    times = {True: [], False: []}
    for i in range(a.repeats):
        for on in (True, False):
            s = optimise(ev, "convex", Settings(), **{option: on}).summary
            times[on].append(s["wall_s"])
            stages = ", ".join(f"{k} {v:.1f}" for k, v in s["wall_s_by_stage"].items())
            print(f"run {i + 1} {option}={on}: {s['wall_s']:.1f} s ({stages}); max deviation "
                  f"{s['max_deviation_from_plain_pct']:.2f} %, feasible {s['feasible']}", flush=True)
    with_, without = statistics.median(times[True]), statistics.median(times[False])
    if a.prefetch:
        print(f"median {with_:.1f} s with the full model built beside the optimiser, {without:.1f} s at the "
              f"re-check; ratio {without / with_:.2f}")
    else:
        print(f"median {with_:.1f} s with the second start, {without:.1f} s without; ratio {with_ / without:.2f}")


if __name__ == "__main__":
    main()
