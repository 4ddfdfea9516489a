"""Study: the three optimisation methods on cn18 with the default constraints, against table2.

    python studies/compare_methods.py [--out runs/compare_methods] [--methods scipy casadi convex]

Each method's results go to OUT/<method>/ as soon as it finishes; a method whose summary.json exists is
skipped (resume). OUT/comparison.json and OUT/comparison.md collect the numbers.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from padopt.design.metrics import design_metrics
from padopt.io.progress import ProgressLine
from padopt.layout.load import load_layout
from padopt.optimise.problem import Settings
from padopt.workflows.optimise import optimise_to_folder


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/compare_methods")
    ap.add_argument("--methods", nargs="+", default=["scipy", "casadi", "convex"])
    ap.add_argument("--layout", default="cn18")
    ap.add_argument("--band", type=float, default=None,
                    help="a band limit (the posing before issue 14: 0.10); default none, the deviation is minimised")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for method in a.methods:
        d = out / method
        if not (d / "summary.json").exists():
            progress = ProgressLine()
            optimise_to_folder(a.layout, method, Settings(band=a.band), d, progress=progress)
            progress.end()
        rows[method] = json.loads((d / "summary.json").read_text())
    t2 = design_metrics(load_layout(a.layout), "table2")
    keys = [("max deviation from plain (%)", lambda s: s["max_deviation_from_plain_pct"]),
            ("RMS deviation from plain (%)", lambda s: s["rms_deviation_from_plain_pct"]),
            ("max variation ratio (-)", lambda s: s["max_variation_ratio"]),
            ("max inner/stock (-)", lambda s: s["max_inner_to_stock"]),
            ("classes by row / by value", lambda s: f"{s['classes_by_row']} / {s['classes_by_value']}")]
    lines = ["| metric | table2 | " + " | ".join(rows) + " |", "|---|---|" + "---|" * len(rows)]
    for label, get in keys:
        cells = [get(t2)] + [get(s) for s in rows.values()]
        lines.append(f"| {label} | " + " | ".join(f"{c:.3f}" if isinstance(c, float) else str(c) for c in cells) + " |")
    lines.append("| feasible (reduced / full re-check) | - | " + " | ".join(
        f"{s['feasible']} / {s['full_check']['feasible_full']}" for s in rows.values()) + " |")
    lines.append("| reduced vs full at the binding points (%) | - | " + " | ".join(
        f"{s['full_check']['max_rel_difference_reduced_vs_full'] * 100:.3f}" for s in rows.values()) + " |")
    lines.append("| iterations (continuous / classes) | - | " + " | ".join(
        f"{s['iterations']['continuous']} / {s['iterations'].get('classes', 0)}" for s in rows.values()) + " |")
    lines.append("| evaluations | - | " + " | ".join(str(s["evaluations"]) for s in rows.values()) + " |")
    lines.append("| continuous stage: wall / in the evaluator (s), ratio | - | " + " | ".join(
        f"{c['wall_s']:.1f} / {c['evaluation_s']:.1f}, {c['wall_s'] / c['evaluation_s']:.1f}"
        if "evaluation_s" in c else "-" for c in (s["continuous"] for s in rows.values())) + " |")
    lines.append("| wall time (s) by stage | - | " + " | ".join(
        ", ".join(f"{k} {v:.1f}" for k, v in s["wall_s_by_stage"].items()) for s in rows.values()) + " |")
    lines.append("| wall time (s): whole run | - | " + " | ".join(f"{s['wall_s']:.1f}" for s in rows.values()) + " |")
    lines.append("| wall time (s): continuous + discrete + re-check | - | " + " | ".join(
        f"{sum(v for k, v in s['wall_s_by_stage'].items() if k != 'tightest_feasible'):.1f}" for s in rows.values())
        + " |")
    if any("tightest_feasible" in s for s in rows.values()):
        def tight(s):
            t = s.get("tightest_feasible")
            if t is None:
                return "-"
            return (f"{'free' if t['band'] is None else format(t['band'], '.3f')} / {t['ratio_max']:.2f} ({'feasible' if t['feasible'] else 'infeasible'}, "
                    f"full {'yes' if t.get('full_check', {}).get('feasible_full') else 'no'})")
        lines.append("| tightest feasible band / ratio | - | " + " | ".join(tight(s) for s in rows.values()) + " |")
    (out / "comparison.md").write_text("\n".join(lines) + "\n")
    (out / "comparison.json").write_text(json.dumps({"table2": t2, **rows}, indent=2, default=float) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
