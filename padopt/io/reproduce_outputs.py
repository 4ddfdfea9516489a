"""The files of `padopt reproduce table2`: summary.json (the metrics per design), stiffness.csv (every
profile point per design, kN/mm) and the figures laid out as the reference's Figures 4 and 5."""
from __future__ import annotations

import csv
import json
from pathlib import Path

from padopt.fe.profile import Profile
from padopt.io.figures import plot_profiles
from padopt.layout.model import Layout

PROFILE_COLUMNS = ["design", "route", "rail", "x_m", "stiffness_kN_per_mm"]


def write_profiles_csv(profiles: dict[str, Profile], path: Path) -> Path:
    """Long format, one row per design and profile point: design,route,rail,x_m,stiffness_kN_per_mm."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(PROFILE_COLUMNS)
        for name, prof in profiles.items():
            for route, side, x, k in prof.rows():
                w.writerow([name, route, side, f"{x:.4f}", f"{k:.5f}"])
    return path


def write_reproduction(out: Path, layout: Layout, summary: dict, profiles: dict[str, Profile]) -> None:
    """summary.json, stiffness.csv and the figures (original, table2 and both) in folder `out`."""
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    write_profiles_csv(profiles, out / "stiffness.csv")
    panels = layout.panel_ranges_m()
    plot_profiles({"original": profiles["original"]}, out / "figure4_original.png", panels,
                  title=f"{layout.name}: original design (reference Figure 4)")
    plot_profiles({"table2": profiles["table2"]}, out / "figure5_table2.png", panels,
                  title=f"{layout.name}: Table 2 design (reference Figure 5)")
    plot_profiles(profiles, out / "original_vs_table2.png", panels, title=f"{layout.name}: original and Table 2")
