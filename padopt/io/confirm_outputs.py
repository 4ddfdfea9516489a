"""The files of `padopt confirm`: the time series of each case (CSV, units in the headers), the summary
(JSON, written atomically) and the figures laid out as the reference's Figures 9-11."""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from padopt.dynamics.results import SimulationResult

FIGURES = {"carbody": "fig_carbody_acceleration.png", "force": "fig_wheel_force.png",
           "displacement": "fig_rail_displacement.png"}


def write_json_atomic(path: Path, data: dict) -> None:
    """data as JSON at path, written to a temporary file beside it and renamed into place."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------------------------------------
# Time series files
# ----------------------------------------------------------------------------------------------------------
def write_timeseries(result: SimulationResult, path: str | Path, every: int = 1) -> Path:
    """The run's tabulated columns (SimulationResult.columns, units in the headers) as CSV, every `every`-th
    step, 7 significant digits."""
    path = Path(path)
    cols = result.columns()
    names = list(cols)
    data = np.column_stack([cols[k] for k in names])[::every]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in data:
            w.writerow([f"{v:.7g}" for v in row])
    return path


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """A timeseries CSV as {column: array}."""
    path = Path(path)
    with path.open() as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


FIGURE_SERIES = {
    "carbody": ("car-body vertical acceleration (m/s$^2$)",
                [("carbody_front_acc_m_s2", "above the front bogie", "tab:grey", 0.7),
                 ("carbody_acc_m_s2", "centre", "k", 1.0)]),
    "force": ("wheel-rail vertical force (kN)",
              [("ws1_right_main_force_kN", "on stock / wing rail", "tab:blue", 0.7),
               ("ws1_right_second_force_kN", "on switch / point rail", "tab:orange", 0.7),
               ("ws1_right_force_kN", "switch-rail side wheel (sum)", "k", 1.0)]),
    "displacement": ("vertical rail displacement under the wheel (mm)",
                     [("ws1_right_rail_disp_mm", "switch-rail side wheel", "k", 1.0),
                      ("ws1_left_rail_disp_mm", "other side", "tab:grey", 0.6)]),
}


def _plot_case(ax, name: str, d: dict, key: str, series, panels: dict, x_range) -> None:
    """One case's subplot: the panels shaded, the series of figure `key` over x_range (m)."""
    x = d["x_lead_m"]
    sel = (x >= x_range[0]) & (x <= x_range[1])
    for i, (pname, (a, b)) in enumerate(panels.items()):
        ax.axvspan(a, b, color=("0.93", "0.86")[i % 2], zorder=0)
        ax.text(0.5 * (a + b), 1.0, pname, transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                fontsize=7, color="0.4")
    for col, label, color, lw in series:
        if col in d:
            y = d[col]
            if key == "force" and col != "ws1_right_force_kN":
                # the two contacts only where the wheel can bear on two rails
                y = np.where(np.isfinite(d["ws1_right_second_rail_disp_mm"]), y, np.nan)
            ax.plot(x[sel], y[sel], color=color, lw=lw, label=label)
    ax.set_title(name, loc="left", fontsize=9)
    ax.grid(alpha=0.3)


def plot_cases(out_dir: str | Path, names: list[str], layout, x_range=(-5.0, 95.0)) -> list[Path]:
    """The three figures (one subplot per case, stacked) from the timeseries CSVs in out_dir."""
    out_dir = Path(out_dir)
    data = {n: read_timeseries(out_dir / f"timeseries_{n}.csv") for n in names
            if (out_dir / f"timeseries_{n}.csv").exists()}
    panels = layout.panel_ranges_m()
    paths = []
    for key, (ylabel, series) in FIGURE_SERIES.items():
        fig = Figure(figsize=(10, 2.3 * len(data) + 0.6))
        axes = fig.subplots(len(data), 1, sharex=True, squeeze=False)
        for ax, (name, d) in zip(axes[:, 0], data.items()):
            _plot_case(ax, name, d, key, series, panels, x_range)
        axes[0, 0].legend(fontsize=7, loc="upper left", ncol=3)
        axes[-1, 0].set_xlabel("distance of the leading wheelset from the turnout front (m)")
        fig.supylabel(ylabel, fontsize=9)
        fig.tight_layout()
        path = out_dir / FIGURES[key]
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths
