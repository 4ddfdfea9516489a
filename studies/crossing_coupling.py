"""How the crossing panel's stiffness peaks depend on the two coupling assumptions of the cn18 layout: the
slide-plate contact stiffness (A15) and the point-heel block stiffness (A8), and, as a what-if outside the
calibration, on longer wing+point plates (each side extended). Prints the main inner rail's peaks near 54,
63 and 67 m, the max inner/stock ratio and the inner variation ratio for each value, the others held at the
calibrated layout's values (docs/validation.md, section 1).

    python studies/crossing_coupling.py [--layout cn18]
"""
from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from padopt.calibrate.parameters import apply_parameters
from padopt.fe.evaluator import Evaluator
from padopt.layout.load import load_layout

PEAKS = ((54.0, 1.0), (63.0, 1.0), (67.0, 1.0))  # (x, +- window) in m, as the Figure 4 targets
PAPER = (154.03, 199.46, 179.78)  # kN/mm, printed on the reference's Figure 4 (main line)


def crossing_peaks(layout) -> tuple[list[tuple[float, float]], float, float]:
    """([(x m, stiffness kN/mm) of each peak], max inner/stock, inner variation ratio) on the main line."""
    ev = Evaluator(layout)
    prof = ev.profile(ev.k0)
    inner = prof.routes["main"]["inner"]
    out = []
    for x, w in PEAKS:
        near = np.nonzero(np.abs(inner.x - x) <= w + 1e-9)[0]
        j = near[np.argmax(inner.stiffness[near])]
        out.append((float(inner.x[j]), float(inner.stiffness[j] / 1e6)))
    s = prof.summary()["main"]
    return out, s["max_inner_to_stock"], s["inner"]["variation_ratio"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layout", default="cn18")
    args = ap.parse_args(argv)
    base = load_layout(args.layout)
    print(f"paper: peaks {PAPER[0]} / {PAPER[1]} / {PAPER[2]} kN/mm, inner/stock 2.29, inner variation 2.16")
    print(f"{'parameter':38s} {'value':>8s}  {'54 m':>7s} {'63 m':>7s} {'67 m':>7s}  {'in/st':>6s} {'var':>6s}")
    sweeps = {"slide_contact_stiffness_kN_per_mm": (200.0, 1000.0, 5000.0, 20000.0),
              "heel_block_stiffness_kN_per_mm": (10.0, 50.0, 100.0, 219.2, 300.0, 5000.0)}
    for name, values in sweeps.items():
        for v in values:
            peaks, ratio, variation = crossing_peaks(apply_parameters(base, {name: v}))
            ks = " ".join(f"{k:7.1f}" for _, k in peaks)
            print(f"{name:38s} {v:8.1f}  {ks}  {ratio:6.3f} {variation:6.3f}")
    kinds = base.plate_kinds()
    for extra in (0.1, 0.2, 0.3):  # m added on each side of every wing+point plate
        plates = tuple(replace(p, y_min=p.y_min - extra, y_max=p.y_max + extra) if kinds[j] == "wing+point" else p
                       for j, p in enumerate(base.plates))
        peaks, ratio, variation = crossing_peaks(replace(base, plates=plates))
        ks = " ".join(f"{k:7.1f}" for _, k in peaks)
        print(f"{'wing+point plates longer, each side (m)':38s} {extra:8.1f}  {ks}  {ratio:6.3f} {variation:6.3f}")


if __name__ == "__main__":
    main()
