"""The equivalent conicity of a wheel profile on a rail profile (`padopt profiles conicity`): the rigid
wheelset's rolling-radius difference Delta r(y) on plain track (padopt.dynamics.contact_geometry), and from it
the equivalent conicity at an amplitude by the EN 15302 definition (the cone with the same kinematic
wavelength), beside the harmonic-linearisation and secant values. SI inside (m); mm at the edges."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padopt.dynamics.contact_geometry import (
    Wheelset,
    en15302_conicity,
    equivalent_conicity,
    kinematic_wavelength_m,
    plain_track,
    rolling_radius_difference,
)
from padopt.dynamics.profiles import load_profile
from padopt.errors import InputError

Y_STEP_M = 0.25e-3  # the Delta r curve's lateral step (m)
Y_MARGIN_M = 2e-3  # the curve reaches this beyond the amplitude (m), and at least Y_MIN_REACH_M
Y_MIN_REACH_M = 10e-3


@dataclass(frozen=True)
class Conicity:
    """The equivalent conicity of a wheel on a rail at one amplitude, and the Delta r curve it came from."""

    wheel: str
    rail: str
    amplitude_m: float
    gauge_m: float
    back_to_back_m: float
    inclination: float  # rail cant (rad, as tan), e.g. 1/40
    y_m: np.ndarray
    delta_r_m: np.ndarray
    en15302: float  # the cone with the same kinematic wavelength
    harmonic: float  # describing-function linearisation
    secant: float  # Delta r(A) / (2 A)
    wavelength_m: float  # the kinematic wavelength at the amplitude (r0, e below)
    r0_m: float
    half_span_m: float


def conicity(wheel: str, rail: str, amplitude_m: float = 3e-3, gauge_m: float = 1.435, back_to_back_m: float = 1.353,
             inclination: float = 1.0 / 40.0, r0_m: float = 0.43) -> Conicity:
    """The equivalent conicity of profile `wheel` on rail `rail` (packaged names or CSV files,
    docs/profiles.md) at the lateral amplitude (m), track gauge and wheelset back-to-back (m), rail cant."""
    checks = (("amplitude_m", amplitude_m, 0.0 < amplitude_m <= 0.012, "(0, 0.012] m"),
              ("gauge_m", gauge_m, 1.38 <= gauge_m <= 1.50, "[1.38, 1.50] m"),
              ("back_to_back_m", back_to_back_m, 1.30 <= back_to_back_m <= 1.40, "[1.30, 1.40] m"),
              ("inclination", inclination, 0.0 <= inclination <= 0.1, "[0, 0.1] (tan)"))
    for name, value, ok, span in checks:  # NaN fails every comparison, so it is refused by its own name
        if not ok:
            raise InputError(f"must lie in {span}, got {value!r}", entry=name)
    ws = Wheelset(load_profile(wheel, kind="wheel"), back_to_back_m=back_to_back_m, nominal_radius_m=r0_m)
    track = plain_track(load_profile(rail, kind="rail"), inclination=inclination, gauge_m=gauge_m)
    reach = max(Y_MIN_REACH_M, amplitude_m + Y_MARGIN_M)
    y = np.arange(-round(reach / Y_STEP_M), round(reach / Y_STEP_M) + 1) * Y_STEP_M
    dr = rolling_radius_difference(ws, track, y)
    e = ws.taping_half_span_m
    return Conicity(str(wheel), str(rail), amplitude_m, gauge_m, back_to_back_m, inclination, y, dr,
                    en15302_conicity(y, dr, amplitude_m, r0_m, e), equivalent_conicity(y, dr, amplitude_m),
                    equivalent_conicity(y, dr, amplitude_m, "secant"),
                    kinematic_wavelength_m(y, dr, amplitude_m, r0_m, e), r0_m, e)
