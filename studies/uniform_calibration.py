"""Calibration of the `uniform` case against the reference's stiffness-neglected values: how far the two
rail-geometry assumptions of the contact data can move the results (the only values the issue lets us tune).

Swept, one at a time from the data file's values:
- `main_rail_shift_factor` of both pairs (switch and crossing): 0.8, 0.9, 1.0, 1.1;
- `reference_contact_y_mm` of the tread (the plain-rail contact point): 3, 6, 9 mm.

One more row is a sensitivity, not a tuning (the issue allows only the rail geometry): the car at the published
CRH2 maximum axle load of 14 t instead of the proxy table's 12.58 t (assumption V22: the table does not say
whether its car is tare or loaded), by raising the car-body mass.

For each variant it prints the leading right wheel's force peak over the switch and crossing panels (kN, at x)
and the car-body centre acceleration maxima there (m/s^2), beside the reference (xu2016-model.md section 6).
Each variant is one `uniform` run (about 11 s); they run in parallel with joblib.

    python studies/uniform_calibration.py [--n-jobs 2]
"""
from __future__ import annotations

import argparse
import re
import tempfile
import tomllib
from pathlib import Path

from joblib import Parallel, delayed

from padopt.dynamics.cases import UNIFORM, Case, case_track
from padopt.dynamics.contact import read_rail_geometry_file
from padopt.dynamics.coupled import simulate
from padopt.dynamics.integrator import blas_threads
from padopt.dynamics.vehicle import vehicle_file

REFERENCE = {"switch": (84.0, 6.77, 0.05), "crossing": (132.0, 56.0, 0.23)}  # kN, m, m/s^2
SHIFT_FACTORS = (0.8, 0.9, 1.0, 1.1)
CONTACT_Y_MM = (3.0, 6.0, 9.0)
AXLE_LOAD_MAX_T = 14.0  # t, published CRH2 maximum axle load (docs/vehicle.md, zh.wikipedia "CRH2")


def geometry_variant(text: str, shift_factor: float | None = None, contact_y_mm: float | None = None) -> str:
    """The rail-geometry TOML text with the shift factor of every pair and/or the tread's reference contact
    point replaced (each key must occur in the text)."""
    if shift_factor is not None:
        text, n = re.subn(r"(?m)^main_rail_shift_factor = .*$", f"main_rail_shift_factor = {shift_factor}", text)
        if n != 2:
            raise ValueError(f"expected 2 main_rail_shift_factor keys, found {n}")
    if contact_y_mm is not None:
        text, n = re.subn(r"(?m)^reference_contact_y_mm = .*$", f"reference_contact_y_mm = {contact_y_mm}", text)
        if n != 1:
            raise ValueError(f"expected 1 reference_contact_y_mm key, found {n}")
    return text


def heavier_car_text(text: str, axle_load_t: float) -> str:
    """The vehicle TOML text with the car-body mass raised so that every axle carries axle_load_t (t)."""
    v = tomllib.loads(text)
    unsprung_and_bogies = 2 * v["bogie_frame_mass_kg"] + 4 * v["wheelset_mass_kg"]
    carbody = 4 * axle_load_t * 1000.0 - unsprung_and_bogies
    text, n = re.subn(r"(?m)^carbody_mass_kg = [0-9.]+", f"carbody_mass_kg = {carbody:.1f}", text)
    if n != 1:
        raise ValueError("expected one carbody_mass_kg key")
    return text


def run_variant(label: str, geometry_path: str, vehicle_path: str = "crh2") -> tuple[str, dict]:
    with blas_threads(1):
        track = case_track(Case(UNIFORM))
        result = simulate(track, geometry=geometry_path, vehicle=vehicle_path)
    return label, result.panel_summary(track.layout.panel_ranges_m())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-jobs", type=int, default=2)
    a = ap.parse_args(argv)
    source, raw = read_rail_geometry_file("cn18_rail_geometry")
    base = raw.decode()
    variants = [(f"shift factor {f:g}", geometry_variant(base, shift_factor=f)) for f in SHIFT_FACTORS]
    variants += [(f"y_ref {y:g} mm", geometry_variant(base, contact_y_mm=y)) for y in CONTACT_Y_MM if y != 6.0]
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []
        for i, (label, text) in enumerate(variants):
            path = Path(tmp) / f"variant{i}.toml"
            path.write_text(text)
            jobs.append((label, str(path), "crh2"))
        base_path = Path(tmp) / "base.toml"
        base_path.write_text(base)
        car = Path(tmp) / "crh2_14t.toml"
        car.write_text(heavier_car_text(vehicle_file("crh2").read_text(), AXLE_LOAD_MAX_T))
        heavy = f"axle load {AXLE_LOAD_MAX_T:g} t"
        jobs.append((heavy, str(base_path), str(car)))
        variants.append((heavy, base))
        results = dict(Parallel(n_jobs=a.n_jobs)(delayed(run_variant)(*job) for job in jobs))
    print(f"uniform case, geometry data {Path(source).name}; data-file values: shift factor 1.0, y_ref 6 mm")
    print("(the last row is a sensitivity to the load state, not a tuning)")
    print(f"{'variant':18s} {'switch force (kN at m)':>23s} {'acc (m/s2)':>11s} {'crossing force (kN at m)':>25s} "
          f"{'acc (m/s2)':>11s}")
    ref_s, ref_c = REFERENCE["switch"], REFERENCE["crossing"]
    print(f"{'reference':18s} {ref_s[0]:14.1f} at {ref_s[1]:5.2f} {ref_s[2]:11.3f} {ref_c[0]:16.1f} at {ref_c[1]:5.2f} "
          f"{ref_c[2]:11.3f}")
    for label, _ in variants:
        s, c = results[label]["switch"], results[label]["crossing"]
        print(f"{label:18s} {s['wheel_force_max_kN']:14.1f} at {s['wheel_force_max_at_m']:5.2f} "
              f"{s['carbody_acc_max_m_s2']:11.4f} {c['wheel_force_max_kN']:16.1f} at {c['wheel_force_max_at_m']:5.2f} "
              f"{c['carbody_acc_max_m_s2']:11.4f}")


if __name__ == "__main__":
    main()
