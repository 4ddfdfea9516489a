"""Time stepping of the full (31-DOF) car: Newmark average acceleration with the wheel-rail forces of every
wheelset (padopt.dynamics.full_contact.wheelset_forces) solved implicitly in each step by a modified Newton
iteration on the vehicle's DOFs (a constant tangent: the effective matrix plus the linearised Hertz and creep
terms), with the rails' vertical displacement under the contacts coupled through the track's dynamic
compliance G (z = z* + G P). The suspension beyond K and C: the yaw dampers as Maxwell elements (a damper in
series with a spring; their force is an internal state advanced by the trapezoidal rule, the scheme of the
car, and linear in the new step's DOFs) and the lateral bump stops (piecewise linear with clearance, in the
Newton iteration with their tangent). numba kernels; SI units (m, N, s, rad).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from padopt.dynamics.full_contact import N_SLOT_OUT, OUT_FY, OUT_Q, OUT_YRAIL, RAIL_CURVATURE, wheelset_forces

__all__ = [
    "RAIL_AXIS_FROM_GAUGE_M",
    "STEP_MAX_ITERATIONS",
    "LoopSuspension",
    "StepSystem",
    "contact_forces",
    "march_rigid_curved",
    "march_rigid_loaded",
    "maxwell_coefficients",
    "solve_step",
    "static_solve",
    "step_system",
    "stop_forces",
    "vehicle_advance",
    "vehicle_history",
    "vehicle_start",
    "without_elements",
]

STEP_MAX_ITERATIONS = 60
RAIL_AXIS_FROM_GAUGE_M = 0.0365  # the rail head's centre from its gauge line, field side (CN60: 73 mm / 2)


@dataclass(frozen=True)
class LoopSuspension:
    """The suspension elements the time loop carries beyond the linear K and C: maxwell, the yaw dampers as
    Maxwell elements (False: plain dampers in C, their series stiffness left out); bump_stops, the lateral
    bump stops (FullVehicle.bump_stop_rows, clearance and stiffness of the vehicle file). The anti-roll bar
    is linear and always in K."""

    maxwell: bool = True
    bump_stops: bool = True


class StepSystem(NamedTuple):
    """The vehicle's arrays for the loop: M, C (31, 31; C without the Maxwell dampers), the effective matrix
    A = K + a0 M + a1 C + R_m^T diag(kappa) R_m, the inverse of the iteration's tangent J = A + K_c + a1 C_c,
    gravity F_g (31,), ws_dofs (4, 4): (lateral, bounce, roll, yaw) of each wheelset; contact data: tables
    (n, nq, nu, nphi), grid (5,), the Hertz ratio table, prm (see wheelset_forces); the suspension: K (31, 31),
    the Maxwell elements' deflection rows R_m (n_m, 31), their step coefficients (2, n_m) = (kappa (N/m),
    beta) of f_new = beta f + kappa (d_new - d) (maxwell_coefficients), their state (2, n_m) = (force f (N),
    deflection d (m)) at the start of the step (mutable: vehicle_start, vehicle_advance); the bump stops'
    rows (n_b, 31) and (3, n_b) = (clearance (m), stiffness (N/m), deflection offset (m): 0 on straight track,
    the neutral deflection on a curve, mutable))."""

    mass: np.ndarray
    damping: np.ndarray
    effective: np.ndarray
    tangent_inverse: np.ndarray
    gravity: np.ndarray
    ws_dofs: np.ndarray
    tables: np.ndarray
    grid: np.ndarray
    hertz: np.ndarray
    prm: np.ndarray
    stiffness: np.ndarray
    maxwell_rows: np.ndarray
    maxwell_coef: np.ndarray
    maxwell_state: np.ndarray
    stop_rows: np.ndarray
    stop_prm: np.ndarray


def maxwell_coefficients(series_stiffness: np.ndarray, damping: np.ndarray, dt: float) -> np.ndarray:
    """(2, n): (kappa (N/m), beta) of the trapezoidal step of Maxwell elements f' = k_s (d' - f / c), series
    stiffness k_s (N/m), damping c (N s/m), step dt (s): f_new = beta f + kappa (d_new - d) with
    alpha = k_s dt / (2 c), kappa = k_s / (1 + alpha), beta = (1 - alpha) / (1 + alpha). The step's work
    (f + f_new) / 2 (d_new - d) exceeds the spring energy's change (f_new^2 - f^2) / (2 k_s) by
    dt ((f + f_new) / 2)^2 / c >= 0: the discrete element dissipates, never creates energy."""
    alpha = series_stiffness * dt / (2.0 * damping)
    return np.array([series_stiffness / (1.0 + alpha), (1.0 - alpha) / (1.0 + alpha)]).reshape(2, -1)


def step_system(car, nm, contact_tangent: np.ndarray, tables, hertz: np.ndarray, prm: np.ndarray,
                suspension: LoopSuspension | None = None) -> StepSystem:
    """The step system of car (vehicle_full.FullVehicle) for Newmark coefficients nm (a0, a1, dt), the
    contact's tangent K_c + a1 C_c (31, 31), the contact tables (full_contact.TableSet), the Hertz ratio
    table and the contact parameter vector; suspension: the elements beyond K and C (default all)."""
    sus = suspension or LoopSuspension()
    table = car.elements()
    maxwell = table.is_maxwell if sus.maxwell else np.zeros(len(table.elements), bool)
    M, K = car.mass_matrix(), car.stiffness_matrix()
    C = car.damping_matrix(include_maxwell=not sus.maxwell)
    rows = np.ascontiguousarray(table.deflection_matrix[maxwell])
    coef = maxwell_coefficients(table.series_stiffness[maxwell], table.damping[maxwell], nm.dt)
    A = K + nm.a0 * M + nm.a1 * C + rows.T @ (coef[0][:, None] * rows)
    p = car.parameters
    stop_rows = car.bump_stop_rows() if sus.bump_stops else np.zeros((0, M.shape[0]))
    stop_prm = np.array([[p.lateral_bump_stop_clearance_m] * len(stop_rows),
                         [p.lateral_bump_stop_stiffness_N_per_m] * len(stop_rows),
                         [0.0] * len(stop_rows)]).reshape(3, -1)
    ws = np.array([[d[m] for m in ("lateral", "bounce", "roll", "yaw")] for d in car.wheelset_dofs().values()],
                  np.int64)
    return StepSystem(M, C, A, np.linalg.inv(A + contact_tangent), car.gravity_force(), ws, tables.data,
                      tables.grid, hertz, prm, K, rows, coef, np.zeros((2, len(rows))),
                      np.ascontiguousarray(stop_rows), stop_prm)


def without_elements(sy: StepSystem) -> StepSystem:
    """The same step system without suspension: no K, no Maxwell elements, no bump stops (the caller sets
    damping, effective and tangent_inverse to match)."""
    n = sy.mass.shape[0]
    return sy._replace(stiffness=np.zeros((n, n)), maxwell_rows=np.zeros((0, n)), maxwell_coef=np.zeros((2, 0)),
                       maxwell_state=np.zeros((2, 0)), stop_rows=np.zeros((0, n)), stop_prm=np.zeros((3, 0)))


@njit(cache=True)
def vehicle_start(sy, q):
    """Reset the Maxwell elements' state to the car at rest in q (31,): no force, deflection R_m q. Every
    march calls it once before its first step."""
    for e in range(sy.maxwell_rows.shape[0]):
        sy.maxwell_state[0, e] = 0.0
        sy.maxwell_state[1, e] = sy.maxwell_rows[e] @ q


@njit(cache=True)
def maxwell_advance(sy, q_new):
    """The Maxwell elements' state (force N, deflection m) to the step's end at DOFs q_new (31,)."""
    st, cf = sy.maxwell_state, sy.maxwell_coef
    for e in range(sy.maxwell_rows.shape[0]):
        d = sy.maxwell_rows[e] @ q_new
        st[0, e] = cf[1, e] * st[0, e] + cf[0, e] * (d - st[1, e])
        st[1, e] = d


@njit(cache=True)
def stop_forces(sy, q, s, k):
    """The bump stops' forces s (n_b,) (N, along their deflection d = rows q - offset: k (|d| - clearance)
    sign(d) beyond the clearance, else 0; the generalised force on the car is -rows^T s) and tangents k (N/m).
    The offset (stop_prm[2], m; 0 on straight track) is the deflection rows q0 of the car's neutral position
    on a curve (full_model.curve_terms)."""
    for e in range(sy.stop_rows.shape[0]):
        d = sy.stop_rows[e] @ q - sy.stop_prm[2, e]
        excess = abs(d) - sy.stop_prm[0, e]
        if excess > 0.0:
            k[e] = sy.stop_prm[1, e]
            s[e] = k[e] * excess * (1.0 if d > 0.0 else -1.0)
        else:
            k[e] = 0.0
            s[e] = 0.0


@njit(cache=True)
def newton_step(sy, tangent_inverse, q, residual):
    """The Newton step dq = (J + R_b^T D R_b)^-1 (residual + R_b^T s), J^-1 given, s and D = diag(k) the
    engaged bump stops' forces and tangents at q (Woodbury: J^-1 - U (I + D S)^-1 D R_b J^-1, U = J^-1 R_b^T,
    S = R_b U)."""
    nb = sy.stop_rows.shape[0]
    s, k = np.zeros(nb), np.zeros(nb)
    stop_forces(sy, q, s, k)
    r = residual.copy()
    for e in range(nb):
        if s[e] != 0.0:
            r += s[e] * sy.stop_rows[e]
    dq = tangent_inverse @ r
    on = np.nonzero(k > 0.0)[0]
    if on.shape[0] == 0:
        return dq
    R = np.ascontiguousarray(sy.stop_rows[on])
    U = tangent_inverse @ R.T
    D = k[on]
    system = np.eye(on.shape[0]) + D[:, None] * (R @ U)
    z = np.linalg.solve(system, D * (R @ dq))
    return dq - U @ z


@njit(cache=True)
def vehicle_history(sy, a0, a1, a2, q, qd, qdd):
    """Right-hand side b (31,) of A q_new = b + Q: F_g + M (a0 q + a2 q' + q'') + C (a1 q + q') less the
    Maxwell elements' part known at the step's start, R_m^T (beta f - kappa d) (their force at the step's
    end is beta f + kappa (R_m q_new - d); the kappa R_m q_new part is in A)."""
    x = a0 * q + a2 * qd + qdd
    y = a1 * q + qd
    b = sy.gravity + sy.mass @ x + sy.damping @ y
    st, cf = sy.maxwell_state, sy.maxwell_coef
    for e in range(sy.maxwell_rows.shape[0]):
        b -= (cf[1, e] * st[0, e] - cf[0, e] * st[1, e]) * sy.maxwell_rows[e]
    return b


@njit(cache=True)
def vehicle_advance(sy, a0, a2, dt, q, qd, qdd, q_new, neutral):
    """The car to the step's end: the Maxwell elements' state at the deflection of q_new from the neutral
    position `neutral` (31,; zeros on straight track, a curve's q0: full_model.CurveTerms), then q, q', q''
    (in place) by Newmark."""
    maxwell_advance(sy, q_new - neutral)
    newmark_update(a0, a2, dt, q, qd, qdd, q_new)


@njit(cache=True)
def internal_force(sy, q, qd):
    """The suspension's force on the DOFs (31,) (N, N m; on the left-hand side): K q + C q' + R_m^T f + the
    bump stops' R_b^T s, with the Maxwell forces f of the state."""
    f = sy.stiffness @ q + sy.damping @ qd
    for e in range(sy.maxwell_rows.shape[0]):
        f += sy.maxwell_state[0, e] * sy.maxwell_rows[e]
    nb = sy.stop_rows.shape[0]
    s, k = np.zeros(nb), np.zeros(nb)
    stop_forces(sy, q, s, k)
    for e in range(nb):
        f += s[e] * sy.stop_rows[e]
    return f


@njit(cache=True)
def contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out):
    """Generalised wheel-rail forces Q (31,) for DOFs q and rates qd; per slot (16) the tables ta, tb, tt and
    the rail's motion rail (16, 4); out (16, N_SLOT_OUT) per slot (full_contact.wheelset_forces)."""
    st = np.empty(8)
    gen = np.empty(4)
    for i in range(Q.shape[0]):
        Q[i] = 0.0
    for w in range(4):
        d = sy.ws_dofs[w]
        for k in range(4):
            st[k] = q[d[k]]
            st[4 + k] = qd[d[k]]
        s0 = 4 * w
        wheelset_forces(sy.tables, sy.grid, sy.hertz, sy.prm, st, ta[s0:s0 + 4], tb[s0:s0 + 4],
                        tt[s0:s0 + 4], rail[s0:s0 + 4], gen, out[s0:s0 + 4])
        for k in range(4):
            Q[d[k]] += gen[k]


@njit(cache=True)
def lateral_target(lat, GL, HL, out, c):
    """The rail's lateral displacement (m, vehicle frame) under slot c for the slots' forces out: the free
    response lat[0, c] less the track's step compliance to the lateral forces F_y (GL, m/N) and to the roll
    moments side (y_rail - axis) Q of the vertical forces off the rail's axis (HL, m/(N m))."""
    y = lat[0, c]
    for d in range(out.shape[0]):
        if GL[c, d] != 0.0 or HL[c, d] != 0.0:
            side = -1.0 if (d % 4) < 2 else 1.0
            moment = side * (out[d, OUT_YRAIL] - RAIL_AXIS_FROM_GAUGE_M) * out[d, OUT_Q]
            y -= GL[c, d] * out[d, OUT_FY] + HL[c, d] * moment
    return y


@njit(cache=True)
def solve_step(sy, a1, b, q_n, qd_n, q0, ta, tb, tt, rail, zstar, G, tol, lat, GL, HL):
    """The vehicle's DOFs at the new step (returned with the iteration count): modified Newton on
    A q - b - Q(q, q'(q)) = 0, q' = a1 (q - q_n) - q'_n, from q0; the rails' vertical displacement under
    the slots follows z = z* + G P (rail[:, 1]); their lateral displacement (rail[:, 0]) the implicit
    Newmark step of the lateral track, y = y* - GL F_y - HL M (lateral_target), lat (4, 16) = (y*, y_n,
    y'_n, k) (m, m, m/s, N/m; k the creep's d F_y / d y_rail, a1 f22 / V, in the local Newton update
    y += (target - y) / (1 + GL_cc k)), and its rate by Newmark (rail[:, 2]), so the creep force sees the
    rail velocity of the new step (trapezoidal, implicit in the creep damper).
    out (16, N_SLOT_OUT) holds the slots' forces at the end."""
    n = q_n.shape[0]
    q = q0.copy()
    Q = np.zeros(n)
    out = np.zeros((rail.shape[0], N_SLOT_OUT))
    it = 0
    for it in range(1, STEP_MAX_ITERATIONS + 1):
        qd = a1 * (q - q_n) - qd_n
        contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out)
        dq = newton_step(sy, sy.tangent_inverse, q, sy.effective @ q - b - Q)
        q -= dq
        dz = 0.0
        for c in range(rail.shape[0]):
            z = zstar[c]
            for d in range(rail.shape[0]):
                z += G[c, d] * out[d, OUT_Q]
            dz = max(dz, abs(z - rail[c, 1]))
            rail[c, 1] = z
            if GL[c, c] == 0.0:
                continue
            y = lateral_target(lat, GL, HL, out, c)
            y = rail[c, 0] + (y - rail[c, 0]) / (1.0 + GL[c, c] * lat[3, c])
            dz = max(dz, abs(y - rail[c, 0]))
            rail[c, 0] = y
            rail[c, 2] = a1 * (y - lat[1, c]) - lat[2, c]
        if np.max(np.abs(dq)) < tol and dz < tol:
            break
    qd = a1 * (q - q_n) - qd_n
    contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out)
    return q, out, it


@njit(cache=True)
def static_solve(sy, stiffness, tangent_inverse, q0, ta, tb, tt, rail, tol):
    """Static equilibrium K q + R_b^T s(q) = F_g + Q(q, 0) from q0 by modified Newton on the tangent's
    inverse given (the bump stops' tangent added where they are engaged); the Maxwell elements carry no
    force at rest."""
    q = q0.copy()
    Q = np.zeros(q.shape[0])
    qd = np.zeros(q.shape[0])
    out = np.zeros((rail.shape[0], N_SLOT_OUT))
    for _ in range(500):
        contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out)
        dq = newton_step(sy, tangent_inverse, q, stiffness @ q - sy.gravity - Q)
        q -= dq
        if np.max(np.abs(dq)) < tol:
            break
    contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out)
    return q, out


@njit(cache=True)
def newmark_update(a0, a2, dt, x, xd, xdd, x_new):
    """x, x', x'' (in place) to the new step (average acceleration)."""
    for i in range(x.shape[0]):
        an = a0 * (x_new[i] - x[i]) - a2 * xd[i] - xdd[i]
        xd[i] += 0.5 * dt * (xdd[i] + an)
        xdd[i] = an
        x[i] = x_new[i]


@njit(cache=True)
def march_rigid_loaded(sy, nmc, q_start, qd_start, ta, tb, tt, tol, load, rec_q, rec_qdd, rec_out, iters):
    """march_rigid_curved on straight track (no curvature under the slots)."""
    march_rigid_curved(sy, nmc, q_start, qd_start, ta, tb, tt, tol, load, np.zeros(ta.shape[1]), rec_q, rec_qdd,
                       rec_out, iters)


@njit(cache=True)
def march_rigid_curved(sy, nmc, q_start, qd_start, ta, tb, tt, tol, load, curvature, rec_q, rec_qdd, rec_out,
                       iters):
    """Rigid track: steps 1..n-1 from (q_start, qd_start) with the Maxwell elements at rest; ta, tb, tt
    (n, 16) per step; nmc = (a0, a1, a2, dt); load (m, 31): external generalised forces (N, N m) per step
    beyond gravity (the last row repeated beyond m); curvature (16,): the track's constant plan curvature
    under each slot (1/m, full_contact.RAIL_CURVATURE; with a curve's load from full_model.curve_terms).
    Fills rec_q, rec_qdd (n, 31), rec_out (n, 16, N_SLOT_OUT), iters (n,)."""
    a0, a1, a2, dt = nmc[0], nmc[1], nmc[2], nmc[3]
    n, ns = ta.shape
    q, qd, qdd = q_start.copy(), qd_start.copy(), np.zeros(q_start.shape[0])
    rail = np.zeros((ns, RAIL_CURVATURE + 1))
    rail[:, RAIL_CURVATURE] = curvature
    zero_z, zero_G, zero_lat = np.zeros(ns), np.zeros((ns, ns)), np.zeros((4, ns))
    Q = np.zeros(q.shape[0])
    out = np.zeros((ns, N_SLOT_OUT))
    vehicle_start(sy, q)
    neutral = np.zeros(q.shape[0])  # a constant curve's q0 needs no offset: only the deflection's change counts
    contact_forces(sy, q, qd, ta[0], tb[0], tt[0], rail, Q, out)
    qdd[:] = np.linalg.solve(sy.mass, sy.gravity + load[0] + Q - internal_force(sy, q, qd))
    rec_q[0], rec_qdd[0], rec_out[0] = q, qdd, out
    for step in range(1, n):
        b = vehicle_history(sy, a0, a1, a2, q, qd, qdd) + load[min(step, load.shape[0] - 1)]
        q0 = q + dt * qd + 0.5 * dt * dt * qdd
        qn, out, it = solve_step(sy, a1, b, q, qd, q0, ta[step], tb[step], tt[step], rail, zero_z, zero_G, tol,
                                  zero_lat, zero_G, zero_G)
        vehicle_advance(sy, a0, a2, dt, q, qd, qdd, qn, neutral)
        rec_q[step], rec_qdd[step], rec_out[step] = q, qdd, out
        iters[step] = it
