"""Where the car-body acceleration is lost: wheel -> bogie -> car body in the `uniform` case, and what the
reference's car-body acceleration would need from the secondary suspension.

For each panel this prints, over the leading wheelset's passage (attributed like `padopt confirm`):
- the largest change of the leading wheelset's and the front bogie's vertical position from their value on the
  plain approach (mm), and of the front bogie's vertical velocity (m/s);
- the largest dynamic force of the secondary suspension on the car body (its spring and damper forces minus
  their static value, N), and the car-body centre acceleration it implies (force / car-body mass), next to the
  simulated one (a balance check: the two must agree);
- what the reference's car-body acceleration needs: the force m_c * a_ref, and the travel of one bogie's air
  springs (m_c a_ref / (2 k_s), mm) or the relative speed of its dampers (m_c a_ref / (2 c_s), m/s) that would
  give that force on its own.

    python studies/carbody_transmission.py [--vehicle crh2] [--dt 1e-4]
"""
from __future__ import annotations

import argparse

import numpy as np

from padopt.dynamics.cases import UNIFORM, Case, case_track
from padopt.dynamics.coupled import simulate
from padopt.dynamics.integrator import blas_threads
from padopt.dynamics.vehicle import dof_index, load_vehicle

REFERENCE_CARBODY_ACC = {"switch": 0.05, "crossing": 0.23}  # m/s^2, xu2016-model.md section 6 (uniform case)


def secondary_dynamic_force(vehicle, q: np.ndarray, dt: float) -> np.ndarray:
    """Dynamic vertical force of the air springs and their dampers on the car body (N, upward positive) per
    step, relative to the first step (rates by central differences of q)."""
    total = vehicle.suspension_forces(q, np.gradient(q, dt, axis=0), stage="secondary").sum(axis=1)
    return -(total - total[0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="crh2")
    ap.add_argument("--dt", type=float, default=None)
    a = ap.parse_args(argv)
    vehicle = load_vehicle(a.vehicle)
    p = vehicle.parameters
    with blas_threads(1):
        track = case_track(Case(UNIFORM))
        r = simulate(track, vehicle=vehicle, dt=a.dt)
    dt = float(np.median(np.diff(r.t)))
    F = secondary_dynamic_force(vehicle, r.q, dt)
    acc_centre = r.qdd[:, dof_index("carbody_bounce")]
    z_wheel = r.q[:, dof_index("wheelset1_bounce")]
    z_bogie = r.q[:, dof_index("bogie1_bounce")]
    v_bogie = np.gradient(z_bogie, dt)
    m_c = p.carbody_mass_kg
    k_s, c_s = p.secondary_vertical_stiffness_N_per_m, p.secondary_vertical_damping_N_s_per_m
    approach = (r.x_lead > -15.0) & (r.x_lead < -5.0)
    print(f"uniform case, {vehicle.name}, car body {m_c:.0f} kg, air spring {k_s / 1e6:.3f} MN/m and "
          f"{c_s / 1e3:.1f} kN s/m each (2 per bogie)")
    print(f"{'panel':9s} {'wheel dz':>9s} {'bogie dz':>9s} {'bogie v':>8s} {'F_sec':>7s} {'F/m_c':>8s} "
          f"{'acc sim':>8s} | {'a_ref':>5s} {'m_c a_ref':>9s} {'spring':>7s} {'damper':>7s}")
    print(f"{'':9s} {'(mm)':>9s} {'(mm)':>9s} {'(m/s)':>8s} {'(N)':>7s} {'(m/s2)':>8s} {'(m/s2)':>8s} | "
          f"{'':5s} {'(N)':>9s} {'(mm)':>7s} {'(m/s)':>7s}")
    for panel, (x0, x1) in track.layout.panel_ranges_m().items():
        w = (r.x_lead >= x0) & (r.x_lead <= x1)
        dz_w = np.max(np.abs(z_wheel[w] - np.median(z_wheel[approach]))) * 1e3
        dz_b = np.max(np.abs(z_bogie[w] - np.median(z_bogie[approach]))) * 1e3
        vb = np.max(np.abs(v_bogie[w]))
        f = np.max(np.abs(F[w]))
        acc = np.max(np.abs(acc_centre[w]))
        line = (f"{panel:9s} {dz_w:9.3f} {dz_b:9.3f} {vb:8.4f} {f:7.0f} {f / m_c:8.4f} {acc:8.4f} |")
        if panel in REFERENCE_CARBODY_ACC:
            a_ref = REFERENCE_CARBODY_ACC[panel]
            need = m_c * a_ref
            line += f" {a_ref:5.2f} {need:9.0f} {need / (2 * k_s) * 1e3:7.1f} {need / (2 * c_s):7.2f}"
        print(line)


if __name__ == "__main__":
    main()
