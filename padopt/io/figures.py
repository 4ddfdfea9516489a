"""Figures laid out as the reference's Figures 4 and 5: per route the stiffness of the stock and inner
rail, the inner/stock ratio and the variation ratio, for one or several designs. kN/mm on the axes."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from padopt.fe.profile import Profile  # noqa: E402

ROUTE_TITLES = {"main": "main line", "diverging": "diverging line"}


def _finish(ax, ylabel: str, title: str, panels_m: dict | None) -> None:
    """Label, legend, grid and the panel boundaries (dashed) of one subplot."""
    ax.set_ylabel(ylabel)
    ax.set_title(title, loc="left", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    for a, b in (panels_m or {}).values():
        ax.axvline(a, color="0.6", lw=0.6, ls="--")
        ax.axvline(b, color="0.6", lw=0.6, ls="--")


def plot_profiles(profiles: dict[str, Profile], path: "str | Path", panels_m: dict | None = None,
                  x_range: tuple[float, float] | None = None, title: str = "") -> Path:
    """Figure 4 layout: (a) main line stiffness, (b) diverging line stiffness, (c) inner/stock ratio,
    (d) variation ratio of the inner and stock rail; one line style per design. kN/mm, m."""
    first = next(iter(profiles.values()))
    routes = list(first.routes)
    x_range = x_range or (first.front - 5.0, first.rear + 11.0)
    fig, axes = plt.subplots(len(routes) + 2, 1, figsize=(11, 3.0 * (len(routes) + 2)), sharex=True)
    axes = np.atleast_1d(axes)
    styles = ["-", "--", "-.", ":"]
    colours = {"stock": "tab:blue", "inner": "tab:red"}
    for i, route in enumerate(routes):
        for d, (name, prof) in enumerate(profiles.items()):
            for side in ("stock", "inner"):
                p = prof.routes[route][side]
                axes[i].plot(p.x, p.stiffness / 1e6, styles[d % 4], color=colours[side], lw=1.0,
                             label=f"{name}: {side} rail")
        _finish(axes[i], "stiffness (kN/mm)", f"({chr(97 + i)}) {ROUTE_TITLES.get(route, route)}: track stiffness",
                panels_m)
    ax = axes[len(routes)]
    for d, (name, prof) in enumerate(profiles.items()):
        for route in routes:
            ax.plot(prof.routes[route]["stock"].x, prof.ratio_inner_to_stock(route), styles[d % 4], lw=1.0,
                    label=f"{name}: {route}")
    _finish(ax, "inner / stock (-)", f"({chr(97 + len(routes))}) stiffness difference: inner rail / stock rail",
            panels_m)
    ax = axes[len(routes) + 1]
    for d, (name, prof) in enumerate(profiles.items()):
        for route in routes:
            for side in ("stock", "inner"):
                ax.plot(prof.routes[route][side].x, prof.variation_ratio(route, side), styles[d % 4], lw=1.0,
                        label=f"{name}: {route} {side}")
    _finish(ax, "variation ratio (-)", f"({chr(98 + len(routes))}) variation ratio: stiffness / minimum of the rail",
            panels_m)
    ax.set_xlim(*x_range)
    ax.set_xlabel("distance from the front of the turnout (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
