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
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from padopt.dynamics import full_lateral, full_track
from padopt.dynamics.cases import Case, case_track, design_case
from padopt.dynamics.contact_geometry import QUANTITIES
from padopt.dynamics.coupled import prepare
from padopt.dynamics.full_contact import (
    N_SLOT_OUT,
    OUT_FY,
    OUT_Q,
    OUT_YC,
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
    march_rigid,
    static_solve,
    step_system,
    without_elements,
)
from padopt.dynamics.integrator import Newmark
from padopt.dynamics.irregularity import RailProfile
from padopt.dynamics.march import newmark_coefficients
from padopt.dynamics.track_lateral import lateral_track
from padopt.dynamics.vehicle_full import FullVehicle, linear_creep, load_full_vehicle
from padopt.layout.load import load_layout

__all__ = [
    "FullResult",
    "FullSetup",
    "free_wheelsets",
    "full_setup",
    "panel_summary",
    "plain_tables",
    "rigid_plain_schedule",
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


def static_rigid(setup: FullSetup, ta, tb, tt, rail=None) -> tuple[np.ndarray, np.ndarray]:
    """(q (31,), slot outputs (16, N_SLOT_OUT)) of the car at rest on its rails (rail (16, 4): the rails'
    displacement under each slot; default rigid and at rest)."""
    car = setup.car
    q0, _ = car.static_equilibrium()
    g = setup.tables.data[0, 0, setup.tables.data.shape[2] // 2, setup.tables.data.shape[3] // 2]
    bounce = np.array([n.endswith("_bounce") for n in car.dof_names], float)
    q0 = q0 + (g + 1e-4) * bounce
    rail = np.zeros((16, 4)) if rail is None else np.asarray(rail, float)
    return static_solve(setup.system, setup.stiffness, setup.static_tangent_inverse, q0, ta, tb, tt,
                        rail, 1e-14)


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
              wheelsets: tuple = (0, 1, 2, 3), setup: FullSetup | None = None, start=None) -> FullResult:
    """The car on rigid plain track from its static equilibrium, the given wheelsets (0-3) shifted laterally
    by lateral_m (m) at the start (the rest of the car as at rest); start: (q, qd) to use instead."""
    st = setup or full_setup(speed_m_s, dt)
    n = math.ceil(distance_m / (speed_m_s * dt)) + 1
    ta, tb, tt = rigid_plain_schedule(n, st.tables)
    if start is None:
        q, _ = static_rigid(st, ta[0], tb[0], tt[0])
        for w in wheelsets:
            q[st.system.ws_dofs[w, 0]] += lateral_m
        qd = np.zeros(31)
    else:
        q, qd = (np.asarray(a, float) for a in start)
    rec_q, rec_qdd = np.zeros((n, 31)), np.zeros((n, 31))
    rec_out, iters = np.zeros((n, 16, N_SLOT_OUT)), np.zeros(n, np.int64)
    nm = Newmark(dt)
    march_rigid(st.system, np.array([nm.a0, nm.a1, nm.a2, dt]), q, qd, ta, tb, tt, TOL_M, rec_q, rec_qdd,
                rec_out, iters)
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
    pairs = tuple(sorted({seg.pair for p in model.paths.values() for seg in p if seg.pair}))
    tables = plain_tables(pairs)
    timing["contact_tables_s"] = time.perf_counter() - t0
    sched = model.schedule
    tabs = full_track.slot_tables(model.paths, sched.wheel_x, sched.rail, tables)
    lat_pts = full_track.lateral_slot_points(lt, track.layout, sched.rail, sched.wheel_x)
    return model, lt, tables, tabs, lat_pts, timing


def run_full_case(layout="cn18", design="original", speed_kmh: float = 250.0, route: str = "main", *,
                  dt: float = 1e-4, lead_start_m: float | None = None,
                  lead_end_m: float | None = None, lateral_flexible: bool = True, direction: str = "facing",
                  irregularity: RailProfile | None = None, suspension: LoopSuspension | None = None,
                  contact: ContactParameters | None = None) -> FullResult:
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
    (full_setup; defaults: Maxwell yaw dampers and bump stops, Hertz)."""
    lay = load_layout(layout) if isinstance(layout, str) else layout
    model, lt, tables, tabs, lat_pts, timing = _flexible_parts(lay, design, speed_kmh, route, dt,
                                                               lead_start_m, lead_end_m, direction, irregularity)
    setup = full_setup(speed_kmh / 3.6, dt, tables=tables, contact=contact, suspension=suspension)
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
                            irr0=None if irr is None else irr[0][0])
    rec = _Records(np.zeros((n, 31)), np.zeros((n, 31)), np.zeros((n, 16, N_SLOT_OUT)), np.zeros((n, 16)),
                   np.zeros(n, np.int64))
    rec.q[0], rec.slots[0], rec.rail_lateral[0] = start.q, start.slots, start.rail_lateral
    full_track.march_flexible(setup.system, model.track_solver.envelope, nm, model.schedule, tabs, lat, start,
                              rec, irr=irr)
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
                    irr0=None) -> _Start:
    """The car at rest on the track's static state of the vertical model at step 0 (irr0 (16,): the
    vertical irregularity under the slots, m, positive down, added to the rail top); with a lateral track
    lat, that track at rest under the car's static forces too (lat.u = K^-1 f, the car re-solved on the
    displaced rails, `passes` times)."""
    init = model.initial_state()
    s = model.schedule
    nr = model.track.n_rail_dof
    z = np.einsum("ij,ij->i", s.shape[0], init.u[:nr][s.dofs[0]]) + s.c_local[0] * init.P
    rail = np.zeros((16, 4))
    active = tabs[0][0] >= 0
    rail[:, 1] = np.where(active, z + (0.0 if irr0 is None else irr0), 0.0)
    q, out = static_rigid(setup, tabs[0][0], tabs[1][0], tabs[2][0], rail)
    for _ in range(passes if lat is not None else 0):
        d, w, r = (p[0] for p in lat_pts)
        lat.static_start(full_track.lateral_forces(out, active, d, w, r, lat.u.shape[0]))
        rail[:, 0] = np.where(active, -np.einsum("ij,ij->i", w, lat.u[d]), 0.0)
        q, out = static_rigid(setup, tabs[0][0], tabs[1][0], tabs[2][0], rail)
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
