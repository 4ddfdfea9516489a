"""Same run: scipy's discrete stage on cn18 with the SLSQP stall stop (5 iterations) and without it.

    python benchmarks/bench_scipy_stall.py   (about 3 min; results in benchmarks/RESULTS.md)
"""
import time

import numpy as np

import padopt.optimise.methods as M
from padopt.fe.evaluator import Evaluator
from padopt.layout.load import load_layout
from padopt.optimise.problem import Settings
from padopt.optimise.run import continuous_stage, design_classes


def main() -> None:
    ev = Evaluator(load_layout("cn18"))
    s = Settings()
    x = continuous_stage(ev, s, "scipy").x_plates
    for stall in (10**9, 5, 10**9, 5):
        M.STALL_ITERATIONS = stall
        t = time.perf_counter()
        d = design_classes(ev, s, x, "scipy")
        dev = np.abs(d.problem.deviation(d.problem.evaluate(d.values).K)).max()
        print(f"stall stop {'off' if stall > 100 else stall}: discrete stage {time.perf_counter() - t:.1f} s, "
              f"class iterations {d.iterations['classes']}, max deviation {dev * 100:.2f} %")


if __name__ == "__main__":
    main()
