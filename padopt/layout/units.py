"""Units at the file edge: a key carries its unit as a suffix (``x_m``, ``pad_modulus_kN_per_mm_per_m``).

Every suffix maps to a dimension and a factor to SI; the loader converts on reading and the writer
back on writing, so the code inside works in N, m, kg, s only.
"""
from __future__ import annotations

# suffix -> (dimension, factor to SI)
UNITS: dict[str, tuple[str, float]] = {
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 1e-2),
    "m2": ("area", 1.0),
    "cm2": ("area", 1e-4),
    "mm2": ("area", 1e-6),
    "m4": ("second_moment", 1.0),
    "cm4": ("second_moment", 1e-8),
    "mm4": ("second_moment", 1e-12),
    "N_per_m": ("stiffness", 1.0),
    "kN_per_mm": ("stiffness", 1e6),
    "MN_per_m": ("stiffness", 1e6),
    "N_per_m_per_m": ("modulus", 1.0),
    "kN_per_mm_per_m": ("modulus", 1e6),
    "MN_per_m_per_m": ("modulus", 1e6),
    "Pa": ("pressure", 1.0),
    "MPa": ("pressure", 1e6),
    "GPa": ("pressure", 1e9),
    "kg_per_m": ("linear_mass", 1.0),
    "kg_per_m3": ("density", 1.0),
    "kg": ("mass", 1.0),
    "pct": ("ratio", 1e-2),
    "1": ("ratio", 1.0),
    "": ("ratio", 1.0),
}

# the unit each dimension is written in
PREFERRED: dict[str, str] = {
    "length": "m",
    "area": "cm2",
    "second_moment": "cm4",
    "stiffness": "kN_per_mm",
    "modulus": "kN_per_mm_per_m",
    "pressure": "GPa",
    "linear_mass": "kg_per_m",
    "density": "kg_per_m3",
    "mass": "kg",
    "ratio": "1",
}


def split_unit(key: str, base: str) -> str | None:
    """The unit suffix of ``key`` for quantity ``base`` (``"x_m"``, ``"x"`` -> ``"m"``); None if not that quantity."""
    if key == base:
        return ""
    if key.startswith(base + "_"):
        return key[len(base) + 1 :]
    return None


def to_si(value: float, unit: str, dimension: str) -> float:
    """Convert ``value`` in ``unit`` to SI; raises KeyError / ValueError for unknown or wrong units."""
    if unit not in UNITS:
        raise KeyError(unit)
    dim, factor = UNITS[unit]
    if unit == "" and dimension != "ratio":
        raise ValueError(f"needs a unit suffix (a {dimension})")
    if dim != dimension:
        raise ValueError(f"unit '{unit}' is a {dim}, expected a {dimension}")
    return value * factor


def from_si(value: float, dimension: str) -> tuple[str, float]:
    """(preferred unit, value in it) for an SI ``value`` of ``dimension``."""
    unit = PREFERRED[dimension]
    return unit, value / UNITS[unit][1]
