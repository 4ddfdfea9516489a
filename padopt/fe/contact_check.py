"""Compression-only slide contacts: an active-set solve of the reduced model, to check the bilateral springs
of assumption A15 (docs/assumptions.md). Units: N, m.

The evaluator couples an unfastened switch or point rail to its slide plate with a linear spring that also
carries tension. `SlideContactCheck.stiffness` solves the same matrix with those springs compression-only: the
rails' own weight first, then a wheel load at a rail point; a slide contact in tension is opened (its spring
removed) and the solve repeated until the set of open contacts settles.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from padopt.fe.assembly import spring_entries

G = 9.80665  # m/s^2


def slide_seats(model, info):
    """(rail DOF, plate DOF, stiffness N/m) of every seat of an unfastened rail (slide contact)."""
    L = model.layout
    unfastened = {(r.name, n) for r in L.rails for n, f in zip(r.seat_sleepers, r.seat_fastened) if not f}
    out = []
    for off, chain in zip(info["slice_offset"], model.chains):
        for row, dof, k in zip(chain.seat_rows, chain.seat_dofs, chain.seat_k):
            rail = L.rails[info["rail"][dof]].name
            if (rail, chain.sleeper) in unfastened:
                out.append((int(dof), int(row) + int(off), float(k)))
    return np.array([s[0] for s in out]), np.array([s[1] for s in out]), np.array([s[2] for s in out])


def rail_weight(model, info) -> np.ndarray:
    """Lumped self-weight of every rail on its vertical DOFs (N, positive down).

    Each element weighs its section's mass per length (kg/m, the layout's `mass_kg_per_m`) times the rail's
    area factor at the element's midpoint, so a planed switch or point rail is lighter near its tip; half of
    it goes to each end node.
    """
    L = model.layout
    f = np.zeros(len(info["kind"]))
    for rail, d in zip(L.rails, model.dof_w):
        x = info["x"][d]
        area_factor, _ = rail.section_factors(0.5 * (x[:-1] + x[1:]))
        half_weight = L.rail_sections[rail.section].mass_per_length * area_factor * G * np.diff(x) / 2
        np.add.at(f, d[:-1], half_weight)
        np.add.at(f, d[1:], half_weight)
    return f


def solve_compression_only(K, f, rail_dof, plate_dof, k, max_iterations: int = 30):
    """u for K u = f with the slide springs (rail_dof, plate_dof, k) compression-only. Returns (u, open)."""
    is_open = np.zeros(len(k), bool)
    n = K.shape[0]
    for _ in range(max_iterations):
        removed = spring_entries(rail_dof, plate_dof, -np.where(is_open, k, 0.0))
        Ka = (K + removed.csr(n)).tocsc()
        u = spla.spsolve(Ka, f)
        gap = u[rail_dof] - u[plate_dof]  # > 0: the rail presses on the plate (w positive down)
        new_open = gap < 0  # open where the rail would pull on the plate; a closed one where it presses
        if np.array_equal(new_open, is_open):
            return u, is_open
        is_open = new_open
    raise RuntimeError("active set did not settle")


class SlideContactCheck:
    """The reduced model's full matrix with its slide contacts and the rails' weight, built once."""

    def __init__(self, model):
        self.model = model
        self.K, self.info = model.assemble_sparse()
        self.rail_dof, self.plate_dof, self.k = slide_seats(model, self.info)
        self.f_weight = rail_weight(model, self.info)
        self.u_weight, self.open_weight = solve_compression_only(self.K, self.f_weight, self.rail_dof,
                                                                 self.plate_dof, self.k)

    def stiffness(self, rail: str, x: float, load: float) -> tuple[float, float, int]:
        """(bilateral K, compression-only K (N/m), open contacts) for a load (N) on `rail` at x (m): the
        compression-only K is the load over the extra deflection under it from the weight-only state."""
        dof = self.model.w_dof_at(rail, x)
        f = self.f_weight.copy()
        f[dof] += load
        u, is_open = solve_compression_only(self.K, f, self.rail_dof, self.plate_dof, self.k)
        e = np.zeros(len(f))
        e[dof] = 1.0
        k_bilateral = 1.0 / spla.spsolve(self.K.tocsc(), e)[dof]
        return float(k_bilateral), float(load / (u[dof] - self.u_weight[dof])), int(is_open.sum())
