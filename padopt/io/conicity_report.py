"""`padopt profiles conicity`: the text, the JSON and the Delta r plot of a Conicity (mm at the edges)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from padopt.dynamics.conicity import Conicity
from padopt.files import atomic_path


def conicity_text(c: Conicity) -> str:
    head = (f"equivalent conicity of {c.wheel} on {c.rail} (cant 1:{1 / c.inclination:.0f}, gauge "
            f"{c.gauge_m * 1e3:.0f} mm, back-to-back {c.back_to_back_m * 1e3:.0f} mm) at an amplitude of "
            f"{c.amplitude_m * 1e3:g} mm:")
    en = (f"  EN 15302 (the cone of the same kinematic wavelength): {c.en15302:.4f}  (wavelength "
          f"{c.wavelength_m:.2f} m for r0 {c.r0_m:.3f} m, e {c.half_span_m:.4f} m)")
    return "\n".join([head, en, f"  harmonic linearisation: {c.harmonic:.4f};  secant Delta r(A) / 2A: {c.secant:.4f}"])


def conicity_json(c: Conicity) -> dict:
    return {"wheel": c.wheel, "rail": c.rail, "amplitude_mm": c.amplitude_m * 1e3, "gauge_mm": c.gauge_m * 1e3,
            "back_to_back_mm": c.back_to_back_m * 1e3, "inclination": c.inclination,
            "conicity_en15302": c.en15302, "conicity_harmonic": c.harmonic, "conicity_secant": c.secant,
            "wavelength_m": c.wavelength_m, "y_mm": (c.y_m * 1e3).round(4).tolist(),
            "delta_r_mm": (c.delta_r_m * 1e3).round(6).tolist()}


def plot_delta_r(c: Conicity, path: str | Path) -> Path:
    """Delta r(y) with the equivalent cone's 2 lambda y and the amplitude marked; written atomically."""
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ymm = c.y_m * 1e3
    ax.plot(ymm, c.delta_r_m * 1e3, color="C0", label=f"{c.wheel} on {c.rail}")
    ax.plot(ymm, 2 * c.en15302 * ymm, color="C1", ls="--", label=f"cone, EN 15302 conicity {c.en15302:.4f}")
    for s in (-1, 1):
        ax.axvline(s * c.amplitude_m * 1e3, color="0.6", lw=0.8)
    near = np.abs(c.y_m) <= c.amplitude_m + 2e-3  # the flange's steep rise would hide the tread's curve
    top = 1.3 * float(np.abs(c.delta_r_m[near]).max()) * 1e3 or 1.0
    ax.set_ylim(-top, top)
    ax.set_xlabel("wheelset lateral shift y (mm)")
    ax.set_ylabel("rolling-radius difference r_right - r_left (mm)")
    ax.set_title(f"amplitude {c.amplitude_m * 1e3:g} mm, gauge {c.gauge_m * 1e3:.0f} mm")
    ax.grid(alpha=0.3)
    ax.legend()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=150)
    return path
