"""What the merge move of the local search over class runs costs and gains, per method, on cn18.

For each method: its own continuous optimum (computed once), then the discrete step (segmentation, class
values, grid, local search) with and without the merge move, alternating, `--repeats` times each. Prints the
discrete-stage wall times (median), their ratio, and the max deviation of each design (%).

    python benchmarks/bench_merge_move.py [--methods scipy casadi convex] [--repeats 1]
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time

from padopt.fe.evaluator import Evaluator
from padopt.layout.load import load_layout
from padopt.optimise import search
from padopt.optimise.problem import Settings
from padopt.optimise.run import continuous_stage, design_classes


def discrete(ev, settings, x_continuous, method, merges: bool):
    """(wall s, max deviation) of the discrete step with or without the merge move."""
    original = search.merged_runs
    if not merges:
        search.merged_runs = lambda *args: None
    try:
        t0 = time.perf_counter()
        d = design_classes(ev, settings, x_continuous, method)
        wall = time.perf_counter() - t0
    finally:
        search.merged_runs = original
    return wall, d.problem.objective_value(d.problem.evaluate(d.values).K)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["scipy", "casadi", "convex"])
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    ev = Evaluator(load_layout("cn18"))
    settings = Settings()
    print("| method | discrete stage without merges (s) | with merges (s) | ratio | max dev. without (%) | with (%) |")
    print("|---|---|---|---|---|---|")
    for method in a.methods:
        x_continuous = continuous_stage(ev, settings, method).x_plates
        times = {False: [], True: []}
        dev = {}
        for _ in range(a.repeats):
            for merges in (False, True):
                wall, dev[merges] = discrete(ev, settings, x_continuous, method, merges)
                times[merges].append(wall)
        t_off, t_on = statistics.median(times[False]), statistics.median(times[True])
        print(f"| {method} | {t_off:.1f} | {t_on:.1f} | {t_on / t_off:.2f} | {100 * dev[False]:.2f} | "
              f"{100 * dev[True]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
