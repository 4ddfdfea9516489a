"""The full car on the flexible track: the vertical dynamic track of padopt.dynamics.coupled.prepare (its
contact schedule, Craig-Bampton chains and envelope factor, driven by the kernels of
padopt.dynamics.envelope) and the lateral track of padopt.dynamics.track_lateral (Newmark, sparse LU),
coupled to the 31-DOF car through the contact forces at the moving contact points.

Vertical: implicit, z_rail = z* + G P inside the step's iteration (G: the rail inverse's band within a
wheelset plus the local compliance, as march.py), then the exact windowed rail solve and a correction until
the contact approaches agree to 1e-11 m. Lateral and roll: implicit too, y_rail = y* - G_L F_y - H_L M inside
the same iteration with the lateral track's exact step compliances (padopt.dynamics.full_lateral).
SI units (m, N, s, rad); vehicle frame x forward, y right, z down; the track frames y left, z up.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from padopt.dynamics.envelope import chains_advance, envelope_solve_window, track_predict
from padopt.dynamics.full_contact import OUT_FY, OUT_Q, OUT_YRAIL, RAIL_CURVATURE
from padopt.dynamics.full_march import (
    RAIL_AXIS_FROM_GAUGE_M,
    newmark_update,
    solve_step,
    vehicle_advance,
    vehicle_history,
    vehicle_start,
)

__all__ = [
    "RAIL_AXIS_FROM_GAUGE_M",
    "G_contact",
    "lateral_slot_points",
    "march_flexible",
    "slot_irregularity",
    "slot_tables",
]

CORRECTIONS_MAX = 10


def slot_tables(paths: dict, wheel_x: np.ndarray, rail: np.ndarray, tables) -> tuple:
    """(ta, tb, tt) (n, 16): per step and slot the bracketing tables and blend fraction, from each side's
    contact segments (contact_path): plain-track tables outside the rail pairs, the pair's section tables
    at s = x - s0 inside; -1 where the schedule has no rail (rail < 0)."""
    n = wheel_x.shape[0]
    ta, tb, tt = np.full((n, 16), -1, np.int64), np.full((n, 16), -1, np.int64), np.zeros((n, 16))
    for wheel in range(8):
        side = "left" if wheel % 2 == 0 else "right"
        plain = tables.plain[1] if side == "left" else tables.plain[0]
        x = wheel_x[:, wheel]
        for seg in paths[side]:
            on = (x >= seg.x_from) & (x < seg.x_to)
            if seg.pair is None or seg.pair not in tables.pairs:
                ta[on, 2 * wheel] = tb[on, 2 * wheel] = plain
                continue
            s_m, main, second = tables.pairs[seg.pair]
            s = x[on] - seg.s0
            k = np.clip(np.searchsorted(s_m, s, side="right") - 1, 0, len(s_m) - 2)
            f = np.clip((s - s_m[k]) / (s_m[k + 1] - s_m[k]), 0.0, 1.0)
            for slot, idx in ((2 * wheel, main), (2 * wheel + 1, second)):
                ta[on, slot], tb[on, slot], tt[on, slot] = idx[k], idx[k + 1], f
    absent = rail < 0
    ta[absent], tb[absent] = -1, -1
    return ta, tb, tt


def slot_irregularity(wheel_irregularity: np.ndarray | None, dt: float, n: int) -> tuple | None:
    """(offset, rate) (n, 16) per step and slot: the vertical irregularity under each wheel (n, 8) (m,
    positive down; the vertical model's schedule.irregularity) on both of the wheel's slots, and its rate
    along the wheel's path (m/s; second-order differences over the steps, dt (s) apart), which enters the
    contact's vertical relative velocity as a moving rail top would. None (smooth rails) gives None."""
    if wheel_irregularity is None:
        return None
    z = np.repeat(np.asarray(wheel_irregularity, float), 2, axis=1)
    rate = np.gradient(z, dt, axis=0, edge_order=2) if n > 2 else np.zeros_like(z)
    return z, rate


def lateral_slot_points(lt, layout, rail: np.ndarray, wheel_x: np.ndarray) -> tuple:
    """(dofs (n, 16, 6), lateral weights, roll weights (n, 16, 6)) of the lateral track at the rail top under each slot
    (track_lateral.rail_points; zero weights where the slot has no rail)."""
    n = rail.shape[0]
    dofs, wts, rolls = np.zeros((n, 16, 6), np.int64), np.zeros((n, 16, 6)), np.zeros((n, 16, 6))
    wx = np.repeat(wheel_x, 2, axis=1)
    for r_index, r in enumerate(layout.rails):
        on = rail == r_index
        if not on.any():
            continue
        pts = lt.rail_points(r.name, wx[on])
        dofs[on], wts[on], rolls[on] = pts.dofs, pts.lateral, pts.roll
    return dofs, wts, rolls


@njit(cache=True)
def G_contact(zb, band, dofs, shape, c_local, active):
    """The rails' vertical dynamic compliance between the slots (16, 16) (m/N): N_c Z N_d within one
    wheelset (4 slots), c_local on the diagonal; zero rows for inactive slots."""
    ns = dofs.shape[0]
    G = np.zeros((ns, ns))
    for c in range(ns):
        if not active[c]:
            continue
        for d in range(ns):
            if not active[d] or c // 4 != d // 4:
                continue
            g = 0.0
            for i in range(4):
                for j in range(4):
                    a, b = dofs[c, i], dofs[d, j]
                    lo, hi = min(a, b), max(a, b)
                    if hi - lo <= band:
                        g += shape[c, i] * shape[d, j] * zb[hi - lo, lo]
            G[c, d] = g + (c_local[c] if c == d else 0.0)
    return G


@njit(cache=True)
def _slot_z(dofs, shape, u, active, out):
    for c in range(dofs.shape[0]):
        out[c] = 0.0
        if active[c]:
            for k in range(4):
                out[c] += shape[c, k] * u[dofs[c, k]]


@njit(cache=True)
def _rail_load(dofs, shape, P, active, dr):
    """dr = N^T P (N) on the rail DOFs; returns the loaded range (lo, hi)."""
    dr[:] = 0.0
    lo, hi = dr.shape[0], 0
    for c in range(dofs.shape[0]):
        if active[c]:
            for k in range(4):
                dr[dofs[c, k]] += shape[c, k] * P[c]
                lo, hi = min(lo, dofs[c, k]), max(hi, dofs[c, k] + 1)
    return lo, hi


@njit(cache=True)
def vertical_step(env, sy, nmc, b, q, qd, q0, ta, tb, tt, rail, dofs, shape, c_local, active, b_r, dr,
                  window, tol, lat, GL, HL, irr):
    """One step's contact solve on the vertical track: (q_new, slot outputs, iterations); b_r (the free rail
    response) is left holding the final rail displacement. irr (16,): the vertical irregularity under each
    slot (m, positive down), added to the rail top's position rail[:, 1] the contacts see (so rail[:, 1] =
    track displacement + irregularity)."""
    ns = rail.shape[0]
    zstar, z_exact = np.zeros(ns), np.zeros(ns)
    _slot_z(dofs, shape, b_r, active, zstar)
    for c in range(ns):
        zstar[c] += irr[c]
    G = G_contact(env.rail_inverse_band, env.band, dofs, shape, c_local, active)
    for c in range(ns):
        rail[c, 1] = zstar[c]
    total = 0
    for _ in range(CORRECTIONS_MAX):
        qn, out, it = solve_step(sy, nmc[1], b, q, qd, q0, ta, tb, tt, rail, zstar, G, 0.1 * tol, lat, GL, HL)
        total += it
        P = out[:, OUT_Q].copy()
        lo, hi = _rail_load(dofs, shape, P, active, dr)
        if hi > lo:
            envelope_solve_window(env, dr, lo, hi, window, 1e-13)
        _slot_z(dofs, shape, b_r + dr, active, z_exact)
        err = 0.0
        for c in range(ns):
            e = z_exact[c] + irr[c] + c_local[c] * P[c] - rail[c, 1]
            err = max(err, abs(e))
            zstar[c] += e
        q0 = qn
        if err < 10.0 * tol:
            break
    b_r += dr
    return qn, out, total


def lateral_forces(out: np.ndarray, active: np.ndarray, dofs: np.ndarray, wts: np.ndarray, rolls: np.ndarray,
                   n: int) -> np.ndarray:
    """Generalised force (n,) of the contact forces on the lateral track (its frame: y left): the lateral
    force on each rail at its top (the wheel's F_y with the vehicle's y right), and the roll moment of the
    vertical force off the rail's axis, M_x = side (y_rail - axis) Q, taken on the rail's roll DOFs."""
    f = np.zeros(n)
    side = np.tile([-1.0, -1.0, 1.0, 1.0], 4)
    on = active & (out[:, OUT_Q] > 0.0)
    lat = out[on, OUT_FY][:, None] * wts[on]
    np.add.at(f, dofs[on], lat)
    moment = side[on] * (out[on, OUT_YRAIL] - RAIL_AXIS_FROM_GAUGE_M) * out[on, OUT_Q]
    np.add.at(f, dofs[on], moment[:, None] * rolls[on])
    return f


def march_flexible(sy, env, nm, sched, tabs, lat, start, rec, window=400, tol=1e-12, irr=None, curve=None):
    """The coupled loop over the schedule's steps (Python over steps, numba inside each step); lat: the
    lateral track (full_lateral.WindowedLateral, or RigidLateral); irr: (offset, rate) (n, 16) of the
    vertical irregularity under each slot (m, positive down; m/s along the wheel's path), slot_irregularity;
    None: smooth rails. curve: the route's curve terms per step (full_model.CurveTerms: the load beyond
    gravity, the neutral position q0 whose deflection the Maxwell elements and the bump stops subtract, the
    curvature under each slot; sy must own its stop_prm, which is set per step); None: straight track."""
    ta, tb, tt = tabs
    if irr is None:
        irr = (np.zeros(ta.shape), np.zeros(ta.shape))
    irr_z, irr_rate = irr
    nmc = np.array([nm.a0, nm.a1, nm.a2, nm.dt])
    nr = env.rail_diag.shape[0]
    u_r, v_r, a_r = start.u[:nr].copy(), np.zeros(nr), np.zeros(nr)
    u_c, v_c = start.u[nr:].copy(), np.zeros(start.u.shape[0] - nr)
    xh, yh, b_r, dr, yc = np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros_like(u_c)
    w = np.zeros(max(1, int(np.max(np.diff(env.chain_offset)))))
    e = np.zeros(max(1, int(np.max(env.chain_seats))))
    q, qd, qdd = start.q.copy(), np.zeros(31), start.qdd.copy()
    # the Maxwell elements' deflection is measured from the neutral position (CurveTerms; zeros when straight)
    neutral = np.zeros((len(ta), 31)) if curve is None else curve.neutral
    vehicle_start(sy, q - neutral[0])  # the Maxwell yaw dampers at rest
    rail = np.zeros((16, RAIL_CURVATURE + 1))
    zd = np.zeros(16)
    for step in range(1, len(ta)):
        active = ta[step] >= 0
        b = vehicle_history(sy, nm.a0, nm.a1, nm.a2, q, qd, qdd)
        if curve is not None:
            b += curve.load[step]
            sy.stop_prm[2] = curve.stop_offset[step]
            rail[:, RAIL_CURVATURE] = curve.slot_curvature[step]
        q0 = q + nm.dt * qd + 0.5 * nm.dt ** 2 * qdd
        track_predict(env, nm, u_r, v_r, a_r, u_c, v_c, xh, yh, b_r, yc, w)
        d, s = sched.dofs[step], sched.shape[step]
        _slot_z(d, s, v_r, active, zd)
        lat_c, GL, HL = lat.begin(step, active)
        rail[:, 0], rail[:, 2], rail[:, 3] = lat_c[0], lat_c[2], zd + irr_rate[step]
        qn, out, it = vertical_step(env, sy, nmc, b, q, qd, q0, ta[step], tb[step], tt[step], rail, d, s,
                                    sched.c_local[step], active, b_r, dr, window, tol, lat_c, GL, HL,
                                    irr_z[step])
        chains_advance(env, nm.a1, yc, b_r, u_c, v_c, e)
        newmark_update(nm.a0, nm.a2, nm.dt, u_r, v_r, a_r, b_r)
        vehicle_advance(sy, nm.a0, nm.a2, nm.dt, q, qd, qdd, qn, neutral[step])
        lat.finish(step, out, active, OUT_Q, OUT_FY, OUT_YRAIL)
        rec.q[step], rec.qdd[step], rec.slots[step], rec.iterations[step] = q, qdd, out, it
        rec.rail_lateral[step] = rail[:, 0]
