"""Statics of the coupled system: the car at rest on the flexible track (static stiffness K), with Hertz
contacts; the initial state of a run and the quasi-static reference of the tests.

Units: m, rad, N.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padopt.dynamics.contact import hertz_approach, hertz_force_and_stiffness
from padopt.dynamics.integrator import CondensedSolver
from padopt.dynamics.vehicle import Vehicle
from padopt.fe.banded import band_solve


@dataclass(frozen=True, eq=False)
class StaticEquilibrium:
    """The car at rest on the track: vehicle DOFs q (17,) (m, rad), contact forces P (m,) (N) and the rail
    DOFs of the static model u_rail (n_r,) (m, rad)."""

    q: np.ndarray
    P: np.ndarray
    u_rail: np.ndarray


def rail_load(n_rail: int, dofs: np.ndarray, shape: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Consistent rail load vector (N, n_rail) of contact forces (m,) (N) on rail elements with DOFs dofs
    (m, 4) and shape functions shape (m, 4)."""
    b = np.zeros(n_rail)
    for c in range(len(forces)):
        np.add.at(b, dofs[c], shape[c] * forces[c])
    return b


def static_contact_compliance(solver: CondensedSolver, dofs: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """G[c, d] = n_c^T K^-1 n_d (m/N) for contacts with rail DOFs dofs (m, 4) and shapes (m, 4)."""
    nr = solver.part.n_rail
    m = len(dofs)
    cols = np.zeros((m, nr))
    for c in range(m):
        b = np.zeros(nr)
        np.add.at(b, dofs[c], shape[c])
        band_solve(solver.rail_factor, b, 0)
        cols[c] = b
    return np.array([[shape[d] @ cols[c][dofs[d]] for d in range(m)] for c in range(m)])


def _static_start(vehicle: Vehicle, G: np.ndarray, h: np.ndarray, wheel: np.ndarray, C_H: float):
    """Newton's start (q, P): the rigid-rail wheel loads shared equally by each wheel's contacts, every body
    lowered by the mean track deflection plus approach, and each wheelset placed on its own contacts (rails
    under one wheelset can deflect very differently, e.g. a stock rail beside stiffly tied crossing rails):
    wheel displacement = rail deflection + approach."""
    W_all = vehicle.wheel_matrix()
    q_rigid, P_rigid = vehicle.static_equilibrium()
    share = np.array([np.sum(wheel == wheel[c]) for c in range(len(wheel))], float)
    P = P_rigid[wheel] / share
    delta = np.array([hertz_approach(p, C_H) for p in P])
    need = G @ P + delta + h
    q = q_rigid + np.mean(need) * np.array([n.endswith("_bounce") for n in vehicle.dof_names], float)
    here = W_all @ q
    target = np.array([need[wheel == w].mean() if np.any(wheel == w) else here[w] for w in range(len(here))])
    ws = np.array([n.startswith("wheelset") for n in vehicle.dof_names])
    q[ws] += np.linalg.lstsq(W_all[:, ws], target - here, rcond=None)[0]
    return q, P


def static_equilibrium(vehicle: Vehicle, solver: CondensedSolver, dofs, shape, c_local, h, wheel, C_H,
                       tol: float = 1e-12, max_iter: int = 100) -> StaticEquilibrium:
    """Car at rest on the flexible track (static solver of K).

    Contacts m with rail DOFs/shapes (m, 4), c_local (m,) (m/N), offsets h (m,) (m) finite, wheel index (m,).
    Newton on (q, P): K_v q + W_c^T P = F_g and P = f(W_c q - (G + diag c_local) P - h), f the Hertz law."""
    Kv, Fg = vehicle.stiffness_matrix(), vehicle.gravity_force()
    W = vehicle.wheel_matrix()[wheel]
    G = static_contact_compliance(solver, dofs, shape) + np.diag(c_local)
    q, P = _static_start(vehicle, G, h, wheel, C_H)
    m = len(wheel)
    nv = len(q)

    def residual(q, P):
        f, fp = hertz_force_and_stiffness(W @ q - G @ P - h, C_H)
        return np.concatenate([Kv @ q + W.T @ P - Fg, P - f]), fp

    P_max = vehicle.static_wheel_loads().max()
    scale = np.full(nv + m, P_max)
    r, fp = residual(q, P)
    for _ in range(max_iter):
        J = np.block([[Kv, W.T], [-fp[:, None] * W, np.eye(m) + fp[:, None] * G]])
        step = np.linalg.solve(J, -r)
        # fraction to the boundary: a step may unload a closed contact by at most 99 % (a full Newton step can
        # open every contact of a wheel at once when two contacts stand on stiffly coupled rails, and with
        # all contacts open the vehicle's own stiffness is singular)
        closing = (fp > 0) & (step[nv:] < 0)
        lam = min(1.0, 0.99 * np.min(P[closing] / -step[nv:][closing], initial=np.inf))
        norm0 = np.linalg.norm(r / scale)
        while True:
            q1, P1 = q + lam * step[:nv], P + lam * step[nv:]
            r1, fp1 = residual(q1, P1)
            if np.linalg.norm(r1 / scale) < norm0 or lam < 1e-4:
                break
            lam *= 0.5
        q, P, r, fp = q1, P1, r1, fp1
        if np.abs(step[nv:]).max() < tol * P_max:
            break
    else:
        raise RuntimeError("static equilibrium: Newton did not converge")
    u_rail = rail_load(solver.part.n_rail, dofs, shape, P)
    band_solve(solver.rail_factor, u_rail, 0)
    return StaticEquilibrium(q, P, u_rail)
