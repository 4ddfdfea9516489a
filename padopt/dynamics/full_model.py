"""The full vehicle-turnout model (issue 16): the 31-DOF CRH2 car (padopt.dynamics.vehicle_full) on rigid
rails or on the turnout's flexible track, vertical (padopt.dynamics.track) and lateral
(padopt.dynamics.track_lateral), with the contact found on the wheel and rail profiles
(padopt.dynamics.contact_geometry tables), Hertz normal forces per contact point and FASTSIM creep forces.

Set-up and results here; the time stepping is padopt.dynamics.full_march, the contact kernel
padopt.dynamics.full_contact, the flexible-track loop padopt.dynamics.full_track. SI units inside.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from padopt.dynamics import full_lateral, full_track
from padopt.dynamics.cases import Case, case_track, design_case
from padopt.dynamics.contact_geometry import QUANTITIES
from padopt.dynamics.contact_path import RouteCurvature, route_curvature, section_paths
from padopt.dynamics.coupled import DIRECTIONS, prepare, running_sides
from padopt.dynamics.full_contact import (
    N_SLOT_OUT,
    OUT_FY,
    OUT_Q,
    OUT_YC,
    RAIL_CURVATURE,
    ContactParameters,
    TableSet,
    build_table_set,
    contact_prm,
    hertz_at,
    hertz_ratio_table,
    normal_tables,
)
from padopt.dynamics.full_march import (
    LoopSuspension,
    StepSystem,
    contact_forces,
    march_rigid_curved,
    newton_step,
    static_solve,
    step_system,
    without_elements,
)
from padopt.dynamics.integrator import Newmark
from padopt.dynamics.irregularity import RailProfile
from padopt.dynamics.march import newmark_coefficients
from padopt.dynamics.track_lateral import lateral_track
from padopt.dynamics.vehicle_full import FULL_DOF_NAMES, FullVehicle, linear_creep, load_full_vehicle
from padopt.layout.load import load_layout

__all__ = [
    "CurveTerms",
    "FullResult",
    "FullSetup",
    "body_positions",
    "curve_terms",
    "free_wheelsets",
    "full_setup",
    "neutral_position",
    "panel_summary",
    "plain_tables",
    "rigid_plain_schedule",
    "route_curve_terms",
    "run_full_case",
    "run_rigid",
    "static_rigid",
    "wheel_outputs",
]

N_QUANTITIES = len(QUANTITIES)  # the tables' geometric quantities; a semi-Hertz set appends its law
TOL_M = 1e-12  # modified-Newton tolerance on the DOFs (m, rad) and the rail displacement under a contact


@lru_cache(maxsize=4)
def plain_tables(pairs: tuple = ()) -> TableSet:
    """The LMA-on-CN60 tables (plain track) and the named rail pairs' tables, built once per process."""
    return build_table_set(pairs=pairs)


@dataclass(frozen=True, eq=False)
class FullSetup:
    """The car, its tables and the step system at one speed (m/s) and time step (s)."""

    car: FullVehicle
    tables: TableSet
    system: StepSystem
    stiffness: np.ndarray
    speed_m_s: float
    dt: float
    contact: ContactParameters
    static_tangent_inverse: np.ndarray


def _hertz_stiffness(tables: TableSet, ht: np.ndarray, load_N: float, cp: ContactParameters) -> float:
    """Linearised vertical Hertz stiffness (N/m) of a centred plain-track contact at load_N."""
    d = tables.data[0]
    g = tables.data[0, :, d.shape[1] // 2, d.shape[2] // 2]
    A = math.cos(g[4]) / (2.0 * g[3])
    B = max(0.5 * (g[5] + g[6]), cp.min_lateral_curvature_per_m)
    C_H = hertz_at(ht, A, B)[0]
    if cp.normal == "semi_hertz":  # the entry's semi-Hertzian law (full_contact.normal_tables): n N / delta
        return float(g[N_QUANTITIES + 2] * g[N_QUANTITIES] / g[N_QUANTITIES + 1])
    return 1.5 * C_H ** (2.0 / 3.0) * load_N ** (1.0 / 3.0)


def _contact_tangent(car: FullVehicle, tables: TableSet, ht, speed: float, a1: float, cp) -> np.ndarray:
    """K_c + a1 C_c (31, 31): Hertz in bounce and roll, linear creep in lateral and yaw per wheelset."""
    p = car.parameters
    load = car.total_weight_N() / 8.0
    k_h = _hertz_stiffness(tables, ht, load, cp)
    creep = linear_creep(load, p.wheel_radius_m)
    b0 = p.wheel_contact_half_distance_m
    T = np.zeros((31, 31))
    for d in car.wheelset_dofs().values():
        T[d["bounce"], d["bounce"]] += 2.0 * k_h
        T[d["roll"], d["roll"]] += 2.0 * k_h * b0 ** 2
        T[d["lateral"], d["lateral"]] += a1 * 2.0 * creep.f22_N / speed
        T[d["lateral"], d["yaw"]] += -2.0 * creep.f22_N
        T[d["yaw"], d["yaw"]] += a1 * 2.0 * creep.f11_N * b0 ** 2 / speed
    return T


def full_setup(speed_m_s: float, dt: float = 1e-4, car: FullVehicle | str = "crh2_full",
               tables: TableSet | None = None, contact: ContactParameters | None = None,
               suspension: LoopSuspension | None = None) -> FullSetup:
    """The step system of the car at speed_m_s (> 0) with time step dt (s); suspension: the Maxwell yaw
    dampers and bump stops in the loop (full_march.LoopSuspension, default both)."""
    car = load_full_vehicle(car) if isinstance(car, str) else car
    tables = tables or plain_tables()
    cp = contact or ContactParameters()
    tables = normal_tables(tables, cp, car.total_weight_N() / 8.0)
    ht = hertz_ratio_table(cp.youngs_modulus_Pa, cp.poisson)
    nm = Newmark(dt)
    T = _contact_tangent(car, tables, ht, speed_m_s, nm.a1, cp)
    Ts = T  # statics: the step's tangent (its creep terms hold the car's free lateral and yaw)
    sy = step_system(car, nm, T, tables, ht, contact_prm(speed_m_s, tables.r_roll, cp), suspension)
    return FullSetup(car, tables, sy, sy.stiffness, speed_m_s, dt, cp, np.linalg.inv(sy.stiffness + Ts))


def rigid_plain_schedule(n: int, tables: TableSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ta, tb, tt) (n, 16) of plain track: the left and right wheels on their plain tables, no second rail."""
    ta = np.full((n, 16), -1, np.int64)
    right, left = tables.plain
    for w in range(4):
        ta[:, 4 * w] = left
        ta[:, 4 * w + 2] = right
    return ta, ta.copy(), np.zeros((n, 16))


def static_rigid(setup: FullSetup, ta, tb, tt, rail=None, load=None, neutral=None) -> tuple[np.ndarray, np.ndarray]:
    """(q (31,), slot outputs (16, N_SLOT_OUT)) of the car at rest on its rails (rail (16, 4) or (16, 5): the
    rails' displacement under each slot and the curvature there; default rigid, at rest, straight). On a
    curve (a curvature in rail, load (31,) and neutral (31,) of its CurveTerms at this step: the generalised
    force beyond gravity, N, N m, and the neutral position q0) it is the car's quasi-static curving at the
    setup's speed, the creep forces of the rolling wheelsets holding it (_curving_solve)."""
    car = setup.car
    q0, _ = car.static_equilibrium()
    g = setup.tables.data[0, 0, setup.tables.data.shape[2] // 2, setup.tables.data.shape[3] // 2]
    bounce = np.array([n.endswith("_bounce") for n in car.dof_names], float)
    q0 = q0 + (g + 1e-4) * bounce
    rail = np.zeros((16, 4)) if rail is None else np.asarray(rail, float)
    curved = rail.shape[1] > RAIL_CURVATURE and np.any(rail[:, RAIL_CURVATURE] != 0.0)
    straight = rail.copy()
    if curved:
        straight[:, RAIL_CURVATURE] = 0.0
    sy = setup.system if load is None or curved else setup.system._replace(gravity=setup.system.gravity + load)
    q, out = static_solve(sy, setup.stiffness, setup.static_tangent_inverse, q0, ta, tb, tt, straight, 1e-14)
    if curved:
        sy = setup.system._replace(gravity=setup.system.gravity + (0.0 if load is None else load))
        q, out = _curving_solve(sy, setup.stiffness, _curving_guess(car, q, neutral), ta, tb, tt, rail)
    return q, out


def _curving_guess(car: FullVehicle, q: np.ndarray, neutral) -> np.ndarray:
    """The start of the curving solve: q with the wheelsets and bogies centred and radial on the track and the
    car body on the chord of its bogies (its lateral and yaw the bogies' neutral values' mean, negated)."""
    q = q.copy()
    if neutral is None:
        return q
    lat, yaw = _body_dofs(car, "lateral"), _body_dofs(car, "yaw")
    q[lat[1:]], q[yaw[1:]] = 0.0, 0.0
    q[lat[0]] = neutral[lat[0]] - neutral[lat[1:3]].mean()
    q[yaw[0]] = neutral[yaw[0]] - neutral[yaw[1:3]].mean()
    return q


CURVING_STEP = 5e-4  # m or rad: the largest change of a lateral or yaw DOF in one step of _curving_solve
CURVING_ITERATIONS = 400


def _curving_solve(sy: StepSystem, stiffness: np.ndarray, q, ta, tb, tt, rail) -> tuple[np.ndarray, np.ndarray]:
    """The quasi-static curving from q: Newton on the full tangent (_static_jacobian, updated every step; the
    straight solve's constant tangent holds lateral and yaw by the creep's a1-scaled terms and barely moves
    them), each step scaled so that no wheelset's lateral or yaw DOF moves by more than CURVING_STEP (the
    rolling-radius difference grows steeply toward the flange); to 1e-13 m (rad). RuntimeError if it does
    not converge."""
    n = len(q)
    lat_yaw = np.array([i for i, name in enumerate(FULL_DOF_NAMES)
                        if name.startswith("wheelset") and name.endswith(("_lateral", "_yaw"))])
    Q, out, qd = np.zeros(n), np.zeros((16, N_SLOT_OUT)), np.zeros(n)
    q = q.copy()
    for _ in range(CURVING_ITERATIONS):
        contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out)
        inv = np.linalg.inv(_static_jacobian(sy, stiffness, q, ta, tb, tt, rail))
        dq = newton_step(sy, inv, q, stiffness @ q - sy.gravity - Q)
        big = np.abs(dq[lat_yaw]).max()
        q -= dq * min(1.0, CURVING_STEP / big) if big > 0.0 else dq
        if np.abs(dq).max() < 1e-13:
            contact_forces(sy, q, qd, ta, tb, tt, rail, Q, out)
            return q, out.copy()
    raise RuntimeError("the quasi-static curving did not converge")


def _static_jacobian(sy: StepSystem, stiffness: np.ndarray, q, ta, tb, tt, rail, h: float = 1e-8) -> np.ndarray:
    """K - dQ/dq (31, 31) at q at rest (Q the contact forces at the system's speed, central differences of
    step h, m or rad); a DOF that nothing holds (free wheelsets' bodies) gets 1 on its diagonal."""
    n = len(q)
    J = np.array(stiffness, float)
    Q, out, qd = np.zeros(n), np.zeros((16, N_SLOT_OUT)), np.zeros(n)
    for j in range(n):
        col = []
        for sign in (1.0, -1.0):
            qq = q.copy()
            qq[j] += sign * h
            contact_forces(sy, qq, qd, ta, tb, tt, rail, Q, out)
            col.append(Q.copy())
        J[:, j] -= (col[0] - col[1]) / (2.0 * h)
    free = ~np.any(J != 0.0, axis=0)
    J[free, free] = 1.0
    return J


# --------------------------------------------------------------------------------------------------------
# A curve: the quasi-static terms of the track's plan curvature (docs/full_dynamics.md, "The diverging route")
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CurveTerms:
    """A curve's terms per step (n steps): load (n, 31), the generalised force beyond gravity (N, N m) of the
    step's equation: the centrifugal force on every body and the suspension's reaction to the neutral
    position, (K + K_m) q0 + C q0' (K_m the Maxwell elements' step stiffness); static_load (31,), the same at
    rest at step 0 (centrifugal + K q0); neutral (n, 31), q0: the car's bodies on the straight line tangent to
    the track at the car body (no element deflected) in the track-following DOFs, y = -offset of the track
    from that tangent, psi = -the track's heading change; stop_offset (n, n_b), the bump stops' deflection
    rows q0; slot_curvature (n, 16), the curvature under each slot (1/m, vehicle frame: > 0 curving to the
    right)."""

    load: np.ndarray
    static_load: np.ndarray
    neutral: np.ndarray
    stop_offset: np.ndarray
    slot_curvature: np.ndarray


def body_positions(wheel_x: np.ndarray) -> np.ndarray:
    """x (m) of the seven bodies (n, 7; car body, bogies 1-2, wheelsets 1-4) from the wheels' x (n, 8) of the
    schedule: a wheelset at its wheels, a bogie midway between its wheelsets, the car body between its bogies."""
    ws = np.asarray(wheel_x, float)[:, 0::2]
    bogies = np.stack([0.5 * (ws[:, 0] + ws[:, 1]), 0.5 * (ws[:, 2] + ws[:, 3])], axis=1)
    return np.column_stack([bogies.mean(axis=1), bogies, ws])


def _body_dofs(car: FullVehicle, motion: str) -> np.ndarray:
    return np.array([car.dof_names.index(f"{b.name}_{motion}") for b in car.bodies], np.int64)


def neutral_position(car: FullVehicle, curve: RouteCurvature, x_bodies: np.ndarray, side_sign: float = 1.0,
                     direction_sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(q0 (n, 31), kappa (n, 7)): the car's neutral position on the track of plan curvature `curve` (layout
    frame, 1/m) with its bodies at x_bodies (n, 7) (m), and each body's curvature in the vehicle frame (1/m,
    > 0 curving to the right). side_sign: +1 if the vehicle's right wheels run on the rail of larger layout y
    (then the vehicle's right is the layout's +y), else -1; direction_sign: +1 running +x, -1 running -x.
    With theta, Y the curvature's integrals (contact_path.RouteCurvature.integrals) the track lies
    side_sign (Y_i - Y_c - theta_c (x_i - x_c)) to the right of the tangent at the car body (c), and has turned
    by direction_sign side_sign (theta_i - theta_c) to the right: q0 is minus both (small angles)."""
    theta, Y = curve.integrals(x_bodies)
    dx = x_bodies - x_bodies[:, :1]
    q0 = np.zeros((len(x_bodies), len(car.dof_names)))
    q0[:, _body_dofs(car, "lateral")] = -side_sign * (Y - Y[:, :1] - theta[:, :1] * dx)
    q0[:, _body_dofs(car, "yaw")] = -direction_sign * side_sign * (theta - theta[:, :1])
    return q0, side_sign * curve.at(x_bodies)


def curve_terms(car: FullVehicle, system: StepSystem, q0: np.ndarray, kappa: np.ndarray, slot_curvature,
                speed_m_s: float, dt: float) -> CurveTerms:
    """The curve's terms (CurveTerms) of the car's step system at speed_m_s (m/s), step dt (s), for the
    neutral position q0 (n, 31) and the bodies' curvature kappa (n, 7) (neutral_position): the centrifugal
    force -V^2 kappa F_g / g on the lateral DOF of every body that gravity F_g loads (the system's gravity,
    so free wheelsets carry their axle load's), no cant. Each suspension element's deflection on the curve
    is R (q - q0) (R its straight-track row): the constant part K q0 goes to the right-hand side, and with
    the Maxwell elements' state kept relative to q0 (full_track.march_flexible) so does K_m q0 + C q0'."""
    n = len(q0)
    g = car.parameters.gravity_m_per_s2
    load = np.zeros_like(q0)
    weight = system.gravity[_body_dofs(car, "bounce")]
    load[:, _body_dofs(car, "lateral")] = -speed_m_s ** 2 * kappa * weight / g
    static = load[0] + system.stiffness @ q0[0]
    rows, coef = system.maxwell_rows, system.maxwell_coef
    k_total = system.stiffness + rows.T @ (coef[0][:, None] * rows)
    rate = np.gradient(q0, dt, axis=0) if n > 2 else np.zeros_like(q0)
    load = load + q0 @ k_total.T + rate @ system.damping.T
    return CurveTerms(load, static, q0, q0 @ system.stop_rows.T, np.asarray(slot_curvature, float))


def _right_side_sign(layout, route: str) -> float:
    """+1 if the rail under the vehicle's right wheels (coupled.running_sides) lies at the larger layout y."""
    sides, x = running_sides(layout, route), layout.turnout_front
    y = {v: float(layout.rail(layout.routes[route].rail_at(sides[v], x)).y_at(x, layout.sleeper_x))
         for v in ("left", "right")}
    return 1.0 if y["right"] > y["left"] else -1.0


def route_curve_terms(car: FullVehicle, system: StepSystem, layout, route: str, wheel_x: np.ndarray,
                      speed_m_s: float, dt: float, direction: str = "facing") -> CurveTerms | None:
    """The curve terms of a run along `route` of `layout` with the wheels at wheel_x (n, 8) (m), its plan
    curvature from the layout's rails (contact_path.route_curvature, assumption FC3); None on a straight
    route (then the model is the straight-track model exactly)."""
    curve = route_curvature(layout, route)
    if curve.straight:
        return None
    side = _right_side_sign(layout, route)
    q0, kappa = neutral_position(car, curve, body_positions(wheel_x), side, DIRECTIONS[direction])
    slots = side * curve.at(np.repeat(np.asarray(wheel_x, float), 2, axis=1))
    return curve_terms(car, system, q0, kappa, slots, speed_m_s, dt)


@dataclass(frozen=True, eq=False)
class FullResult:
    """A run of the full model: per step t (s), x_lead (m), q, qdd (31 DOFs), slot outputs (n, 16,
    N_SLOT_OUT; full_contact.OUT_*), rail lateral displacement under each slot (n, 16) (m, vehicle frame,
    right > 0), iterations per step; summary arrays per wheel come from wheel_outputs; timing (s)."""

    t: np.ndarray
    x_lead: np.ndarray
    q: np.ndarray
    qdd: np.ndarray
    slots: np.ndarray
    rail_lateral: np.ndarray
    iterations: np.ndarray
    static_wheel_load_N: float
    timing: dict = field(default_factory=dict)
    panels: dict = field(default_factory=dict)

    def wheels(self) -> dict[str, np.ndarray]:
        """Per wheel (n, 8): see wheel_outputs."""
        return wheel_outputs(self)


def wheel_outputs(r: FullResult) -> dict[str, np.ndarray]:
    """Per step and wheel (n, 8; wheel order ws1 left, ws1 right, ...): vertical force Q (N), lateral force
    on the rail Y (N, toward the rail's field side > 0), Y/Q, and per wheelset (n, 4) the lateral
    displacement relative to the track (m, right > 0)."""
    s = r.slots.reshape(r.slots.shape[0], 8, 2, -1)
    Q = s[:, :, :, OUT_Q].sum(axis=2)
    side = np.tile([-1.0, 1.0], 4)
    Y = -side[None, :] * s[:, :, :, OUT_FY].sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        yq = np.where(Q > 0.0, Y / Q, np.nan)
    lat = r.q[:, 15::4]
    rail = 0.5 * (r.rail_lateral[:, 0::4] + r.rail_lateral[:, 2::4])
    return {"Q_N": Q, "Y_N": Y, "Y_over_Q": yq, "wheelset_lateral_m": lat - rail,
            "contact_y_m": s[:, :, :, OUT_YC]}


def run_rigid(speed_m_s: float, distance_m: float, dt: float = 1e-4, *, lateral_m: float = 0.0,
              wheelsets: tuple = (0, 1, 2, 3), setup: FullSetup | None = None, start=None,
              curvature_per_m: float = 0.0) -> FullResult:
    """The car on rigid plain track from its static equilibrium, the given wheelsets (0-3) shifted laterally
    by lateral_m (m) at the start (the rest of the car as at rest); start: (q, qd) to use instead.
    curvature_per_m: a curve of constant plan curvature (1/m, > 0 curving to the right; no cant): the start
    is the car's quasi-static curving (static_rigid with the curve's load) and the march carries the curve's
    constant terms (curve_terms; with q0 constant the Maxwell elements need no offset)."""
    st = setup or full_setup(speed_m_s, dt)
    n = math.ceil(distance_m / (speed_m_s * dt)) + 1
    ta, tb, tt = rigid_plain_schedule(n, st.tables)
    load, rail, neutral = np.zeros((1, 31)), np.zeros((16, RAIL_CURVATURE + 1)), None
    if curvature_per_m != 0.0:
        x = np.array([[b.x_m for b in st.car.bodies]])
        span = RouteCurvature(np.array([x.min() - 1.0]), np.array([x.max() + 1.0]), np.array([curvature_per_m]))
        q0, kappa = neutral_position(st.car, span, x)
        ct = curve_terms(st.car, st.system, q0, kappa, np.full((1, 16), curvature_per_m), speed_m_s, dt)
        st = replace(st, system=st.system._replace(stop_prm=st.system.stop_prm.copy()))
        st.system.stop_prm[2] = ct.stop_offset[0]
        load, rail[:, RAIL_CURVATURE], neutral = ct.static_load[None, :], curvature_per_m, q0[0]
    if start is None:
        q, _ = static_rigid(st, ta[0], tb[0], tt[0], rail, load[0], neutral)
        for w in wheelsets:
            q[st.system.ws_dofs[w, 0]] += lateral_m
        qd = np.zeros(31)
    else:
        q, qd = (np.asarray(a, float) for a in start)
    rec_q, rec_qdd = np.zeros((n, 31)), np.zeros((n, 31))
    rec_out, iters = np.zeros((n, 16, N_SLOT_OUT)), np.zeros(n, np.int64)
    nm = Newmark(dt)
    march_rigid_curved(st.system, np.array([nm.a0, nm.a1, nm.a2, dt]), q, qd, ta, tb, tt, TOL_M, load,
                       rail[:, RAIL_CURVATURE].copy(), rec_q, rec_qdd, rec_out, iters)
    t = dt * np.arange(n)
    return FullResult(t, speed_m_s * t, rec_q, rec_qdd, rec_out, np.zeros((n, 16)), iters,
                      st.car.total_weight_N() / 8.0)


def free_wheelsets(setup: FullSetup) -> FullSetup:
    """The same four wheelsets without suspension (K = C = 0 on every DOF), each loaded at its axle by the
    static axle load as a constant force (car body and bogies unloaded, at rest): free wheelsets on the rails
    for the kinematic-oscillation check."""
    car, sy = setup.car, setup.system
    nm = Newmark(setup.dt)
    M = sy.mass
    load = np.zeros(31)
    load[sy.ws_dofs[:, 1]] = car.total_weight_N() / 4.0
    zero = np.zeros((31, 31))
    A = nm.a0 * M
    tangent = A + _contact_tangent(car, setup.tables, sy.hertz, setup.speed_m_s, nm.a1, setup.contact)
    free = without_elements(sy)._replace(damping=zero, effective=A, tangent_inverse=np.linalg.inv(tangent),
                                         gravity=load)
    static_t = _contact_tangent(car, setup.tables, sy.hertz, setup.speed_m_s, nm.a1, setup.contact)
    body = np.ones(31)
    body[sy.ws_dofs.ravel()] = 0.0
    static_t = static_t + np.diag(body)
    return FullSetup(car, setup.tables, free, zero, setup.speed_m_s, setup.dt, setup.contact,
                     np.linalg.inv(static_t))


# --------------------------------------------------------------------------------------------------------
# The car on the flexible track (vertical + lateral) of a layout and design
# --------------------------------------------------------------------------------------------------------
@dataclass
class _Records:
    q: np.ndarray
    qdd: np.ndarray
    slots: np.ndarray
    rail_lateral: np.ndarray
    iterations: np.ndarray


def _flexible_parts(layout, design, speed_kmh: float, route: str, dt: float, lead_start_m, lead_end_m,
                    direction: str = "facing", irregularity=None):
    """(vertical CoupledModel, lateral track, tables, slot tables, lateral slot points); timing (s).
    design: a design (see run_full_case) or a cases.Case ('uniform' included)."""
    timing = {}
    t0 = time.perf_counter()
    case = design if isinstance(design, Case) else design_case(design, layout)
    track = case_track(case, layout, route)
    model = prepare(track, vehicle="crh2", route=route, speed_kmh=speed_kmh, dt=dt, lead_start_m=lead_start_m,
                    lead_end_m=lead_end_m, irregularity=irregularity, direction=direction)
    lt = lateral_track(track.layout, design=track.moduli, dynamic_ratios=np.ones(len(track.moduli)),
                       route=route)
    timing["track_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    paths = section_paths(model.paths, route)
    pairs = tuple(sorted({seg.pair for p in paths.values() for seg in p if seg.pair}))
    tables = plain_tables(pairs)
    timing["contact_tables_s"] = time.perf_counter() - t0
    sched = model.schedule
    tabs = full_track.slot_tables(paths, sched.wheel_x, sched.rail, tables)
    lat_pts = full_track.lateral_slot_points(lt, track.layout, sched.rail, sched.wheel_x)
    return model, lt, tables, tabs, lat_pts, timing


def run_full_case(layout="cn18", design="original", speed_kmh: float = 250.0, route: str = "main", *,
                  dt: float = 1e-4, lead_start_m: float | None = None,
                  lead_end_m: float | None = None, lateral_flexible: bool = True, direction: str = "facing",
                  irregularity: RailProfile | None = None, suspension: LoopSuspension | None = None,
                  contact: ContactParameters | None = None, curvature: bool = True) -> FullResult:
    """One run of the full model: the 31-DOF car at speed_kmh (km/h) over the flexible track of `layout` (a
    Layout or name) under `design` (a design name, file, 'original', or a cases.Case such as Case('uniform')),
    with the vertical model's default span of the leading wheelset (track_dynamics.toml) unless given (m,
    the facing span). lateral_flexible: the lateral-torsional track coupled implicitly
    (padopt.dynamics.full_lateral; docs/full_dynamics.md); False: the rails vertically flexible, laterally
    rigid. direction: 'facing' (+x) or 'trailing' (-x, the facing span mirrored about the turnout's centre,
    coupled.run_span; the car's right wheels stay on the route's inner side, the mirror image of the car,
    as in the vertical model). irregularity: the vertical irregularity of the rails (irregularity.RailProfile,
    positive down; None: smooth), under the wheels exactly as the vertical model (schedule.irregularity),
    entering each contact's vertical gap and, by its rate, the vertical relative velocity (assumption FC1:
    no lateral alignment). suspension, contact: the car's loop elements and the contact settings
    (full_setup; defaults: Maxwell yaw dampers and bump stops, Hertz). route: 'main' or 'diverging' (its rail
    pairs on the sections 'switch_diverging', 'crossing_diverging' of data/profiles, FC4); curvature: the
    route's plan curvature from the layout (route_curve_terms, FC3: on cn18's diverging route the lead curve,
    R about 1100 m, no cant) with its quasi-static terms; False (or a straight route): straight track."""
    lay = load_layout(layout) if isinstance(layout, str) else layout
    model, lt, tables, tabs, lat_pts, timing = _flexible_parts(lay, design, speed_kmh, route, dt,
                                                               lead_start_m, lead_end_m, direction, irregularity)
    setup = full_setup(speed_kmh / 3.6, dt, tables=tables, contact=contact, suspension=suspension)
    curve = route_curve_terms(setup.car, setup.system, model.track.layout, route, model.schedule.wheel_x,
                              setup.speed_m_s, dt, direction) if curvature else None
    if curve is not None:  # the bump stops' offsets are set per step: a system of its own
        setup = replace(setup, system=setup.system._replace(stop_prm=setup.system.stop_prm.copy()))
        setup.system.stop_prm[2] = curve.stop_offset[0]
    t0 = time.perf_counter()
    nm = newmark_coefficients(dt)
    if lateral_flexible:
        creep = linear_creep(setup.car.total_weight_N() / 8.0, setup.car.parameters.wheel_radius_m).f22_N
        lat = full_lateral.WindowedLateral(lt, nm, lat_pts, model.schedule.wheel_x, nm.a1 * creep / setup.speed_m_s)
    else:
        lat = full_lateral.RigidLateral()
    timing["lateral_setup_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n = len(model.t)
    irr = full_track.slot_irregularity(model.schedule.irregularity, dt, n)
    start = _flexible_start(model, setup, tabs, lat if lateral_flexible else None, lat_pts,
                            irr0=None if irr is None else irr[0][0], curve=curve)
    rec = _Records(np.zeros((n, 31)), np.zeros((n, 31)), np.zeros((n, 16, N_SLOT_OUT)), np.zeros((n, 16)),
                   np.zeros(n, np.int64))
    rec.q[0], rec.slots[0], rec.rail_lateral[0] = start.q, start.slots, start.rail_lateral
    full_track.march_flexible(setup.system, model.track_solver.envelope, nm, model.schedule, tabs, lat, start,
                              rec, irr=irr, curve=curve)
    timing["integration_s"] = time.perf_counter() - t0
    res = FullResult(model.t, model.schedule.x_lead, rec.q, rec.qdd, rec.slots, rec.rail_lateral,
                     rec.iterations, setup.car.total_weight_N() / 8.0, timing)
    return FullResult(**{**res.__dict__, "panels": panel_summary(res, model.track.layout.panel_ranges_m())})


@dataclass(frozen=True, eq=False)
class _Start:
    u: np.ndarray
    q: np.ndarray
    qdd: np.ndarray
    slots: np.ndarray
    rail_lateral: np.ndarray


def _flexible_start(model, setup: FullSetup, tabs, lat=None, lat_pts=None, passes: int = 4,
                    irr0=None, curve: CurveTerms | None = None) -> _Start:
    """The car at rest on the track's static state of the vertical model at step 0 (irr0 (16,): the
    vertical irregularity under the slots, m, positive down, added to the rail top); with a lateral track
    lat, that track at rest under the car's static forces too (lat.u = K^-1 f, the car re-solved on the
    displaced rails, `passes` times); curve: on a curve, its curvature and static load at step 0."""
    init = model.initial_state()
    s = model.schedule
    nr = model.track.n_rail_dof
    z = np.einsum("ij,ij->i", s.shape[0], init.u[:nr][s.dofs[0]]) + s.c_local[0] * init.P
    rail = np.zeros((16, RAIL_CURVATURE + 1))
    active = tabs[0][0] >= 0
    rail[:, 1] = np.where(active, z + (0.0 if irr0 is None else irr0), 0.0)
    load = neutral = None
    if curve is not None:
        rail[:, RAIL_CURVATURE], load, neutral = curve.slot_curvature[0], curve.static_load, curve.neutral[0]
    q, out = static_rigid(setup, tabs[0][0], tabs[1][0], tabs[2][0], rail, load, neutral)
    for _ in range(passes if lat is not None else 0):
        d, w, r = (p[0] for p in lat_pts)
        lat.static_start(full_track.lateral_forces(out, active, d, w, r, lat.u.shape[0]))
        rail[:, 0] = np.where(active, -np.einsum("ij,ij->i", w, lat.u[d]), 0.0)
        q, out = static_rigid(setup, tabs[0][0], tabs[1][0], tabs[2][0], rail, load, neutral)
    return _Start(init.u, q, np.zeros(31), out, rail[:, 0].copy())


def panel_summary(r: FullResult, panels: dict) -> dict:
    """Per panel (x of the leading wheelset in its range) the maxima of the full model's outputs, in the
    units of the vertical model's summary: wheel force max / min (kN), lateral force max |Y| (kN), Y/Q max,
    wheelset lateral displacement relative to the rails max |.| (mm), car-body lateral acceleration max |.|
    (m/s^2); 'lead_right_*': the leading wheelset's right wheel (the switch-rail side), else all wheels."""
    w = wheel_outputs(r)
    out = {}
    for name, (a, b) in {**panels, "all": (-np.inf, np.inf)}.items():
        on = (r.x_lead >= a) & (r.x_lead <= b)
        on[0] = False
        if not on.any():
            continue
        Q, Y, yq = w["Q_N"][on], w["Y_N"][on], w["Y_over_Q"][on]
        out[name] = {"wheel_force_max_kN": float(Q.max() / 1e3), "wheel_force_min_kN": float(Q.min() / 1e3),
                     "lead_right_force_max_kN": float(Q[:, 1].max() / 1e3),
                     "lead_right_force_min_kN": float(Q[:, 1].min() / 1e3),
                     "lateral_force_max_kN": float(np.abs(Y).max() / 1e3),
                     "derailment_coefficient_max": float(np.nanmax(yq)),
                     "wheelset_lateral_max_mm": float(np.abs(w["wheelset_lateral_m"][on]).max() * 1e3),
                     "carbody_lateral_acc_max_m_s2": float(np.abs(r.qdd[on, 0]).max())}
    return out
