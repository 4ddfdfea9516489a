"""Median time of one evaluate and one evaluate-with-gradient on cn18, for an A/B between two trees run as
alternating processes (this machine is noisy: compare medians and ratios of the same run).

    for i in 1 2 3; do PYTHONPATH=OLD_TREE python benchmarks/bench_gradient.py old; \
                       PYTHONPATH=NEW_TREE python benchmarks/bench_gradient.py new; done
"""
import sys

from bench_evaluator import median_ms  # the same timer as the evaluator benchmark (this folder)

import padopt


if __name__ == "__main__":
    ev = padopt.evaluator("cn18")
    k = ev.k0
    ev.evaluate_with_gradient(k)
    ev.evaluate(k)
    label = sys.argv[1] if len(sys.argv) > 1 else ""
    print(f"{label} evaluate with gradient {median_ms(lambda: ev.evaluate_with_gradient(k), 40):.2f} ms, "
          f"evaluate {median_ms(lambda: ev.evaluate(k), 100):.3f} ms")
