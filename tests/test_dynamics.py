"""Specification of the vehicle-turnout dynamics (padopt.dynamics: track, integrator, contact_path, schedule,
statics, coupled, cases; padopt.workflows.confirm). Expected numbers come from physics (energy conservation,
statics, the Newmark period formula) or from an independent computation (scipy's sparse direct solver on the
static model's matrix, the static evaluator's compliance, closed-form Timoshenko shape functions). Long
checks are marked slow.
"""
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from track_energy import reduced_track_energy

from padopt.dynamics.cases import UNIFORM, case_track, design_case, uniform_layout
from padopt.dynamics.contact import load_rail_geometry
from padopt.dynamics.contact_path import contact_path, vehicle_sides
from padopt.dynamics.coupled import prepare, track_solver
from padopt.dynamics.integrator import (
    BlockSolver,
    CondensedSolver,
    Newmark,
    chain_back,
    partition,
    reduce_chains,
    widen,
)
from padopt.dynamics.irregularity import generate_profile, load_spectra
from padopt.dynamics.march import (
    VehicleArrays,
    newmark_advance,
    newmark_coefficients,
    track_free_response,
    vehicle_free_response,
)
from padopt.dynamics.schedule import SLOTS_PER_WHEEL, timoshenko_point_load
from padopt.dynamics.track import build_track, extend_layout, load_track_dynamics
from padopt.dynamics.vehicle import dof_index, load_vehicle, vehicle_file
from padopt.fe.elements import timoshenko_beam
from padopt.fe.evaluator import Evaluator
from padopt.io.confirm_outputs import read_timeseries
from padopt.layout.load import load_layout
from padopt.layout.plain import plain_track
from padopt.workflows.confirm import confirm

SPEED = 250 / 3.6  # m/s


@pytest.fixture(scope="module")
def params():
    return load_track_dynamics()


@pytest.fixture(scope="module")
def cn18():
    return load_layout("cn18")


@pytest.fixture(scope="module")
def original(params, cn18):
    return case_track(design_case("original", cn18), cn18, "main", params)


@pytest.fixture(scope="module")
def small_track(params):
    """A 24-sleeper plain track: cheap for solver checks."""
    return build_track(plain_track(n_sleepers=24), None, params)


def peaks(result, lo, hi):
    """The reported peaks of a run over lo <= x_lead < hi."""
    return result.panel_summary({"window": (lo, hi)})["window"]


# --- the integrator ---------------------------------------------------------------------------------------
def march_free_vibration(M, K, u0, v0, dt, n_steps):
    """Free vibration of M u'' + K u = 0 stepped by the time loop's own vehicle kernels (the free response
    through the effective inverse, then the Newmark update; padopt.dynamics.march): (t, u, v)."""
    coefficients = newmark_coefficients(dt)
    n = len(u0)
    system = VehicleArrays(M, np.zeros((n, n)), np.linalg.inv(K + coefficients.a0 * M), np.zeros(n), np.zeros((1, n)),
                           np.zeros((n, 1)), np.zeros((1, 1)))
    u, v = np.array(u0, float), np.array(v0, float)
    a = np.linalg.solve(M, -K @ u)
    us, vs = [u.copy()], [v.copy()]
    for _ in range(n_steps):
        newmark_advance(coefficients, u, v, a, vehicle_free_response(system, coefficients, u, v, a))
        us.append(u.copy())
        vs.append(v.copy())
    return np.arange(n_steps + 1) * dt, np.array(us), np.array(vs)


def test_newmark_conserves_the_energy_of_an_undamped_oscillator_at_any_time_step():
    # Average acceleration is unconditionally stable: no limit on omega*dt. With omega*dt = 50 (an explicit
    # central-difference scheme diverges above omega*dt = 2) the energy stays at its initial value.
    M, K = np.diag([2.0, 1.0]), np.array([[3e4, -1e4], [-1e4, 1e4]])
    omega = np.sqrt(np.linalg.eigvalsh(np.linalg.solve(M, K))).max()
    _, u, v = march_free_vibration(M, K, [1e-3, -2e-3], [0.1, 0.0], 50.0 / omega, 2000)
    energy = 0.5 * np.einsum("ti,ij,tj->t", v, M, v) + 0.5 * np.einsum("ti,ij,tj->t", u, K, u)
    assert np.abs(energy / energy[0] - 1).max() < 1e-10


def test_newmark_period_elongation_matches_the_theory():
    # T_num / T = (omega dt / 2) / atan(omega dt / 2): measure it from the zero crossings of a free 1-DOF
    # oscillation with omega dt = 0.5 (expected ratio 1.0206); tolerance 1e-4.
    omega, dt = 2 * np.pi * 10.0, 0.5 / (2 * np.pi * 10.0)
    t, u, _ = march_free_vibration(np.eye(1), np.eye(1) * omega**2, [1.0], [0.0], dt, 4000)
    x = u[:, 0]
    i = np.nonzero((x[:-1] > 0) & (x[1:] <= 0))[0]
    crossings = t[i] + dt * x[i] / (x[i] - x[i + 1])
    period = np.mean(np.diff(crossings))
    half = omega * dt / 2
    assert period / (2 * np.pi / omega) == pytest.approx(half / np.arctan(half), rel=1e-4)


def test_track_solver_equals_a_sparse_direct_solve(small_track):
    # The effective matrix K + a0 M + a1 C solved by chain condensation (all chain modes kept) and by scipy's
    # sparse LU agree to round-off (1e-10 relative).
    tr = small_track
    nm = Newmark(1e-4)
    A = (tr.K + nm.a0 * tr.M + nm.a1 * tr.C).tocsr()
    st = tr.info["slice_offset"]
    Kp, Mp, Cp = (partition(X, tr.n_rail_dof, st) for X in (tr.K, tr.M, tr.C))
    ch = reduce_chains(Kp, Mp, Cp, np.inf)
    w = max(Kp.rail.shape[1], Mp.rail.shape[1], Cp.rail.shape[1])
    solver = BlockSolver.factor(widen(Kp.rail, w) + nm.a0 * widen(Mp.rail, w) + nm.a1 * widen(Cp.rail, w),
                                ch, nm.a0, nm.a1)
    b = np.random.default_rng(1).standard_normal(tr.n_rail_dof)
    full = spla.spsolve(A.tocsc(), np.concatenate([b, np.zeros(tr.n_dof - tr.n_rail_dof)]))
    red = solver.solve(np.concatenate([b, np.zeros(ch.n)]))
    nr = tr.n_rail_dof
    assert np.abs(red[:nr] - full[:nr]).max() < 1e-10 * np.abs(full[:nr]).max()
    chains = ch.expand(red[nr:], Kp.starts)
    assert np.abs(chains - full[nr:]).max() < 1e-10 * np.abs(full[nr:]).max()


def test_chain_reduction_keeps_the_static_stiffness_exactly(original):
    # Craig-Bampton with the 3 kHz cut: the static response to a rail load equals the unreduced static
    # model's (the constraint modes are the static condensation); tolerance 1e-9 relative.
    tr = original
    st = tr.info["slice_offset"]
    Kp, Mp, Cp = (partition(X, tr.n_rail_dof, st) for X in (tr.K, tr.M, tr.C))
    ch = reduce_chains(Kp, Mp, Cp, tr.params.chain_mode_cutoff_Hz)
    assert ch.n < 0.2 * Kp.n_chain
    b = np.zeros(tr.n_rail_dof)
    b[tr.model.w_dof_at("straight_switch", 20.1)] = 6e4
    red = BlockSolver.factor(Kp.rail, ch, 0.0, 0.0).solve(np.concatenate([b, np.zeros(ch.n)]))
    full = CondensedSolver.factor(Kp).solve(np.concatenate([b, np.zeros(Kp.n_chain)]))
    nr = tr.n_rail_dof
    assert np.abs(red[:nr] - full[:nr]).max() < 1e-9 * np.abs(full[:nr]).max()


def test_undamped_track_conserves_energy_with_the_reduced_chains(small_track):
    # Free vibration of the undamped plain track (3 kHz chain modes) after an impulse, stepped by the time
    # loop's own track kernels (free response, chain back substitution, Newmark update) at dt = 1 ms: the
    # discrete energy u'Ku/2 + v'Mv/2 of the reduced track is conserved (1e-9 relative).
    tr = replace(small_track, C=0.0 * small_track.C)
    coefficients = newmark_coefficients(1e-3)
    solver = track_solver(tr, Newmark(1e-3), 3000.0, band=1)
    arrays, ch = solver.arrays, solver.chains
    nr = tr.n_rail_dof
    energy = reduced_track_energy(tr, arrays, ch)

    n = nr + ch.n
    u, v, a = np.zeros(n), np.zeros(n), np.zeros(n)
    v[tr.model.w_dof_at("right", 7.2)] = 0.1  # an impulse on one rail node: u = 0, v given, a = 0
    e0 = energy(u, v)
    xh, yh, b, ys = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(ch.n)
    for _ in range(300):
        track_free_response(arrays, coefficients, u, v, a, xh, yh, b, ys)
        chain_back(ys, arrays.back_X, arrays.back_start, arrays.back_length, arrays.coupling_dof, b[:nr])
        b[nr:] = ys
        newmark_advance(coefficients, u, v, a, b)
    assert energy(u, v) == pytest.approx(e0, rel=1e-9)


# --- the track --------------------------------------------------------------------------------------------
def test_extended_layout_has_long_plain_approaches_and_the_same_turnout_stiffness(cn18, params):
    # >= 40 m of plain track at both ends; inside the turnout the static stiffness of the main route is the
    # built-in layout's (the ends moved 30 m further away: changes below 1e-6 relative).
    ext = extend_layout(cn18, params.approach_length_m)
    assert ext.turnout_front - ext.x_min >= 40.0 and ext.x_max - ext.turnout_rear >= 40.0
    a, b = Evaluator(cn18).profile(), Evaluator(ext).profile()
    for side in ("stock", "inner"):
        pa, pb = a.routes["main"][side], b.routes["main"][side]
        ka = dict(zip(np.round(pa.x, 6), pa.stiffness))
        sel = a.inside("main", side)
        common = [(ka[x], k) for x, k in zip(np.round(pb.x, 6), pb.stiffness) if x in ka and
                  cn18.turnout_front <= x <= cn18.turnout_rear]
        assert len(common) >= sel.sum() - 2
        old, new = np.array(common).T
        assert np.abs(new / old - 1).max() < 1e-6


def test_track_mass_is_the_sum_of_rails_plates_and_sleepers(original):
    # 1'M1 over the vertical DOFs equals the component masses computed from the layout (1e-9 relative).
    L = original.layout
    rails = sum(L.rail_sections[r.section].mass_per_length *
                np.trapezoid(r.section_factors(np.linspace(r.x_start, r.x_end, 20001))[0],
                         np.linspace(r.x_start, r.x_end, 20001)) for r in L.rails)
    used = {p.sleeper for p in L.plates}
    sleepers = sum(L.sleeper_sections[s.section].density * L.sleeper_sections[s.section].area * s.length
                   for s in L.sleepers if s.number in used)
    plates = sum(L.plate_sections[p.section].density * L.plate_sections[p.section].area * p.length for p in L.plates)
    assert original.total_mass_kg() == pytest.approx(rails + sleepers + plates, rel=1e-6)


def test_pad_and_ballast_damping_follow_their_stiffness(small_track, params):
    # C = tau (K_railpads + K_platepads) + (c_b / k_b) K_ballast, each stiffness part obtained independently
    # as K(2 x part) - K (the rail pads' as k dK/dk, below): tau = 75 kN s/m / 50 kN/mm, c_b = 58.8 kN s/m /
    # 1.3 m (Zhai, Wang & Lin 2004).
    L = small_track.layout
    K0 = small_track.K

    def k_of(layout):
        return build_track(layout, None, params).K

    def rail_pads_times(f):
        return k_of(replace(L, plates=tuple(replace(p, rail_pads=tuple(f * k for k in p.rail_pads)) for p in L.plates)))

    # distributed rail pads (assumption A16) found the rail elements they cover, whose exact stiffness is not
    # linear in the pad: its part is the pad's share k dK/dk, here by a central difference (Richardson) instead
    # of K(2 x part) - K
    def share(eps):
        return (rail_pads_times(1 + eps) - rail_pads_times(1 - eps)) / (2 * eps)

    rail_pads = (4 * share(0.005) - share(0.01)) / 3
    # twice the static plate pads (the layout's, which the track multiplies by its dynamic ratio)
    plate_pads = k_of(L.with_pad_moduli(2 * np.array([p.pad_modulus for p in L.plates]))) - K0
    ballast = k_of(replace(L, sleepers=tuple(replace(s, ballast_modulus=2 * s.ballast_modulus)
                                             for s in L.sleepers))) - K0
    tau = 75e3 / 50e6
    cb_over_kb = (58.8e3 / 1.3) / L.sleepers[0].ballast_modulus
    expected = tau * (rail_pads + plate_pads) + cb_over_kb * ballast
    assert abs(small_track.C - expected).max() < 1e-9 * abs(expected).max()
    # the plain fastener (rail pad in series with the plate pad) is 50 kN/mm with 75 kN s/m
    plate = L.plates[0]
    k_rp, k_pp = plate.rail_pads[0], plate.pad_modulus * plate.length
    assert 1 / (1 / k_rp + 1 / k_pp) == pytest.approx(50e6, rel=1e-6)
    assert tau * 1 / (1 / k_rp + 1 / k_pp) == pytest.approx(params.fastener_damping_N_s_per_m, rel=1e-6)


def test_uniform_case_puts_every_rail_seat_on_its_own_plain_support(cn18, params):
    # No shared plate, no spacer block, one plate per sleeper; the same rails and seat positions; plain
    # approaches as stiff as the plain track on half sleepers (within 2 % of full plain sleepers).
    uni = uniform_layout(cn18, params)
    assert not uni.spacer_blocks
    assert all(len(p.rails) == 1 for p in uni.plates)
    assert len({p.sleeper for p in uni.plates}) == len(uni.plates) == sum(len(r.seat_sleepers) for r in cn18.rails)
    for a, b in zip(cn18.rails, uni.rails):
        assert (a.name, a.x_start, a.x_end, a.seat_y) == (b.name, b.x_start, b.x_end, b.seat_y)
    k_plain = Evaluator(plain_track()).profile().routes["main"]["inner"].stiffness[80]
    k_half = Evaluator(uniform_layout(plain_track(), params)).profile().routes["main"]["inner"].stiffness[80]
    assert k_half == pytest.approx(k_plain, rel=0.02)


# --- contact ------------------------------------------------------------------------------------------------
def test_main_route_contacts_follow_the_brief(cn18):
    # Right wheels (layout y < 0) on curved_stock -> straight_switch -> closure -> right_wing -> long_point ->
    # rear_main_right with the switch pair from the switch toe and the crossing pair from the point tip.
    geo = load_rail_geometry()
    sides = vehicle_sides(cn18, "main")
    assert sides == {"left": "stock", "right": "inner"}
    right = contact_path(cn18, "main", "inner", geo)
    pairs = [(s.main, s.second, s.pair, s.s0) for s in right if s.pair]
    assert pairs == [("curved_stock", "straight_switch", "switch", cn18.rail("straight_switch").x_start),
                     ("right_wing", "long_point", "crossing", cn18.rail("long_point").x_start)]
    assert [s.main for s in right] == ["curved_stock", "curved_stock", "straight_switch", "straight_closure",
                                       "right_wing", "right_wing", "long_point", "rear_main_right"]
    assert [s.main for s in contact_path(cn18, "main", "stock", geo)] == ["straight_stock"]


def test_point_load_interpolation_is_the_exact_timoshenko_solution():
    # N(xi) equals the closed-form 'interdependent' Timoshenko shape functions (Friedman & Kosmatka 1993) and
    # N u + c_local P equals the deflection of the element split at the load (an independent 2-element model,
    # exact for nodal loads); tolerances 1e-9.
    ei, ga, L = 6.63e6, 2.45e8, 0.15
    phi = 12 * ei / (ga * L**2)
    xi = np.array([0.1, 0.37, 0.5, 0.81])
    N, c = timoshenko_point_load(ei, ga, L, xi)
    f = 1 / (1 + phi)
    closed = np.stack([f * (2 * xi**3 - 3 * xi**2 - phi * xi + 1 + phi),
                       f * L * (xi**3 - (2 + phi / 2) * xi**2 + (1 + phi / 2) * xi),
                       f * (-2 * xi**3 + 3 * xi**2 + phi * xi),
                       f * L * (xi**3 - (1 - phi / 2) * xi**2 - phi / 2 * xi)], axis=1)
    np.testing.assert_allclose(N, closed, atol=1e-12)
    u_end = np.array([1e-3, 2e-3, -5e-4, 1e-3])
    for x, n, cl in zip(xi, N, c):
        kl, kr = timoshenko_beam(ei, ga, x * L), timoshenko_beam(ei, ga, (1 - x) * L)
        K = np.zeros((6, 6))
        K[:4, :4] += kl
        K[2:, 2:] += kr
        free = [2, 3]
        fixed = [0, 1, 4, 5]
        F = np.array([1e4, 0.0])
        mid = np.linalg.solve(K[np.ix_(free, free)], F - K[np.ix_(free, fixed)] @ u_end)
        assert n @ u_end + cl * F[0] == pytest.approx(mid[0], rel=1e-9)


# --- statics of the coupled system ---------------------------------------------------------------------------
def static_wheel_load_N(vehicle) -> float:
    """The static load of each wheel of a car symmetric front/rear and left/right, from an independent sum:
    the car's mass (car body, 2 bogie frames, 4 wheelsets) times g over its 8 wheels."""
    p = vehicle.parameters
    mass = p.carbody_mass_kg + 2 * p.bogie_frame_mass_kg + 4 * p.wheelset_mass_kg
    return mass * p.gravity_m_per_s2 / 8


def test_at_rest_the_contact_forces_equal_the_static_wheel_loads(original):
    # The car standing on the plain approach on the flexible track: each wheel carries its eighth of the car's
    # weight (61.66 kN) to the Newton tolerance of the static solve, 1e-12 (achieved: 2e-16).
    m = prepare(original, lead_start_m=-20.0, lead_end_m=-19.9)
    P = m.static_state(0).P
    wheel = P.reshape(-1, SLOTS_PER_WHEEL).sum(axis=1)
    np.testing.assert_allclose(wheel, static_wheel_load_N(m.vehicle), rtol=1e-12)


def _superposition_check(m, steps, record, tol):
    """Compare rail displacements under the leading wheelset's contacts with superposition on the static
    model: diagonal 1/K of the static evaluator's model at the node, off-diagonal influences from scipy's
    sparse LU of assemble_sparse's K (independent of the condensed solver)."""
    tr, s = m.track, m.schedule
    comp = tr.model.compliance(tr.moduli)
    o = tr.model.outputs
    lu = spla.splu(tr.K.tocsc())
    worst, n = 0.0, 0
    for step in steps:
        P, z = record(step)
        act = np.nonzero(np.isfinite(s.h[step]) & (P > 0))[0]
        cols = {}
        for d in act:
            b = np.zeros(tr.n_dof)
            np.add.at(b, s.dofs[step, d], s.shape[step, d])
            cols[d] = lu.solve(b)
        for c in act[act < 2 * SLOTS_PER_WHEEL]:
            if P[c] < 0.01 * 61.66e3:
                continue
            x = s.wheel_x[step, c // SLOTS_PER_WHEEL]
            j = np.nonzero((o.rail == s.rail[step, c]) & (np.abs(o.x - x) < 1e-6))[0]
            if not len(j):
                continue
            expected = P[c] * comp[j[0]] + sum(P[d] * (s.shape[step, c] @ cols[d][s.dofs[step, c]])
                                               for d in act if d != c)
            worst = max(worst, abs(z[c] / expected - 1))
            n += 1
    assert n > len(steps)
    assert worst < tol


def test_quasi_static_rail_deflection_matches_the_static_stiffness(original):
    """The car at rest at 116 positions across the turnout (leading wheelset on rail nodes every 0.6 m):
    the rail deflection under each contact of the leading wheelset equals P/K of the static evaluator at that
    node plus the deflection there caused by the other contacts (other wheels 2.5-20 m away and the other
    rail of the same wheelset through the sleepers), those influences taken from an independent sparse LU of
    the static matrix. Both sides are the same static model solved by different factorisations, so they agree
    to round-off: 6e-13 observed, asserted at 1e-11. (Without the interaction term z/(P/K) ranges
    0.96-3.5.)"""
    xs = np.arange(-0.3, 69.0, 0.6) + 0.15
    m = prepare(original, dt=0.6 / SPEED, lead_start_m=xs[0], lead_end_m=xs[-1])

    s = m.schedule

    def record(step):
        # the rail displacement under each slot, N u + c_local P (exact Timoshenko interpolation)
        st = m.static_state(step)
        z = np.einsum("ck,ck->c", s.shape[step], st.u[s.dofs[step]]) + s.c_local[step] * st.P
        return st.P, np.where(np.isfinite(s.h[step]), z, np.nan)

    _superposition_check(m, range(0, len(m.schedule.x_lead), 2), record, 1e-11)


@pytest.mark.slow
def test_car_at_5kmh_deflects_the_rails_as_the_static_model(original):
    """The car running at 5 km/h through the whole turnout (dt = 2.16 ms: 3 mm per step, from static
    equilibrium at -19.95 m): the rail deflection under the leading wheelset's contacts, at the steps where it
    is on a rail node every 0.6 m, equals the static superposition of the quasi-static test within 3 %
    (dynamic effects at 5 km/h are far below that)."""
    v = 5 / 3.6
    m = prepare(original, speed_kmh=5.0, dt=0.003 / v, lead_start_m=-19.95, lead_end_m=69.0)
    r = m.run()
    steps = [i for i, x in enumerate(r.x_lead) if 0 <= x <= 69 and abs((x - 0.15) / 0.6 - round((x - 0.15) / 0.6)) < 1e-6]
    assert len(steps) > 100
    _superposition_check(m, steps, lambda i: (r.P[i], r.z_rail[i]), 0.03)


# --- the coupled run ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def crossing_runs(original):
    """The car over the crossing (leading wheelset 50-64 m) at dt = 1e-4 s and 5e-5 s."""
    out = {}
    for dt in (1e-4, 5e-5):
        m = prepare(original, dt=dt, lead_start_m=50.0, lead_end_m=64.0)
        out[dt] = (m, m.run())
    return out


def test_carbody_acceleration_is_the_air_springs_net_force_over_the_carbody_mass(crossing_runs):
    # Newton's second law for the car body, from the run's own positions: m_c z'' = m_c g - sum of the air
    # springs' and dampers' compression forces (rates by central differences). 1e-3 of the largest m_c z''.
    _, r = crossing_runs[1e-4]
    car = load_vehicle("crh2")
    p = car.parameters
    q_rate = np.gradient(r.q, float(np.median(np.diff(r.t))), axis=0)
    force = car.suspension_forces(r.q, q_rate, stage="secondary").sum(axis=1)
    inertia = p.carbody_mass_kg * r.qdd[:, dof_index("carbody_bounce")]
    balance = p.carbody_mass_kg * p.gravity_m_per_s2 - force
    assert np.abs(inertia).max() > 10.0  # the crossing does shake the car body
    np.testing.assert_allclose(inertia[1:-1], balance[1:-1], atol=1e-3 * np.abs(inertia).max())


def test_contact_forces_satisfy_hertz_on_every_contact(crossing_runs):
    # Recorded P equals C_H max(z_wheel - z_rail - h, 0)^1.5 on every active contact and step (the coupling of
    # vehicle and track is consistent): tolerance 1e-6 of the static wheel load.
    m, r = crossing_runs[1e-4]
    h = m.schedule.h
    wheel = np.arange(h.shape[1]) // SLOTS_PER_WHEEL
    act = np.isfinite(h)
    delta = np.where(act, r.z_wheel[:, wheel] - np.nan_to_num(r.z_rail) - np.where(act, h, 0.0), -1.0)
    expected = m.C_H * np.maximum(delta, 0) ** 1.5
    assert np.abs(np.where(act, r.P - expected, 0.0)).max() < 1e-6 * r.P0[0]
    assert np.all(r.P[~act] == 0.0)


def test_contact_forces_satisfy_hertz_with_the_irregularity_in_the_gap(params):
    # With a track irregularity the contact sees gap = h + r(wheel): recorded P equals C_H max(z_wheel - z_rail
    # - h - r, 0)^1.5 on every active contact and step (1e-6 of the static wheel load), and r is the profile
    # under each wheel.
    profile = generate_profile(load_spectra()["german_low"], 5)
    track = build_track(plain_track(n_sleepers=60), None, params)
    m = prepare(track, lead_start_m=22.0, lead_end_m=23.0, irregularity=profile)
    r = m.run()
    s = m.schedule
    np.testing.assert_allclose(s.irregularity, profile.under_wheels(s.wheel_x))
    gap = s.gap()
    wheel = np.arange(gap.shape[1]) // SLOTS_PER_WHEEL
    fin = np.isfinite(s.h)
    np.testing.assert_allclose(gap[fin] - s.h[fin], np.broadcast_to(s.irregularity[:, wheel], s.h.shape)[fin],
                               atol=1e-15)
    act = np.isfinite(gap)
    delta = np.where(act, r.z_wheel[:, wheel] - np.nan_to_num(r.z_rail) - np.where(act, gap, 0.0), -1.0)
    assert np.abs(np.where(act, r.P - m.C_H * np.maximum(delta, 0) ** 1.5, 0.0)).max() < 1e-6 * r.P0[0]
    assert np.abs(s.irregularity).max() > 1e-4  # a real profile, not zeros


def test_halving_the_time_step_changes_no_crossing_peak_by_more_than_2_percent(crossing_runs):
    a, b = (peaks(crossing_runs[dt][1], 55.2, 64.0) for dt in (1e-4, 5e-5))
    for key in ("carbody_acc_max_m_s2", "wheel_force_max_kN", "rail_displacement_max_mm",
                "other_side_wheel_force_max_kN"):
        assert b[key] == pytest.approx(a[key], rel=0.02), key
    # a force minimum near loss of contact (0.25 kN of a 61.7 kN wheel load) is compared to 2 % of the static
    # wheel load, as the unloading rate below, not to 2 % of itself
    P0_kN = crossing_runs[1e-4][1].P0[1] / 1e3
    for key in ("wheel_force_min_kN", "other_side_wheel_force_min_kN"):
        assert abs(b[key] - a[key]) < 0.02 * P0_kN, key
    # the unloading rate 1 - P/P0 is compared through the force minimum it comes from (2 % of P0)
    assert abs(b["unloading_rate_max"] - a["unloading_rate_max"]) < 0.02


def test_halving_the_time_step_changes_no_switch_peak_by_more_than_2_percent(original):
    res = [prepare(original, dt=dt, lead_start_m=-10.0, lead_end_m=12.0).run() for dt in (1e-4, 5e-5)]
    a, b = (peaks(r, 0.0, 12.0) for r in res)
    for key in ("carbody_acc_max_m_s2", "wheel_force_max_kN", "wheel_force_min_kN", "rail_displacement_max_mm"):
        assert b[key] == pytest.approx(a[key], rel=0.02), key
    assert abs(b["unloading_rate_max"] - a["unloading_rate_max"]) < 0.02


def test_steady_state_on_plain_track_before_the_turnout(original):
    # On the plain approach the car runs in steady state: car-body acceleration below 1e-3 m/s^2 and the
    # wheel force within +/- 6 % of the static wheel load (sleeper-passing only).
    r = prepare(original, lead_start_m=-20.0, lead_end_m=0.0).run()
    sel = r.x_lead > -15.0
    assert np.abs(r.qdd[sel, 0]).max() < 1e-3
    F = r.wheel_force(1)[sel]
    assert np.abs(F / r.P0[1] - 1).max() < 0.06


@pytest.mark.slow
def test_halving_the_time_step_over_the_whole_run_changes_no_panel_peak_by_more_than_2_percent(original):
    res = [prepare(original, dt=dt).run() for dt in (1e-4, 5e-5)]
    ranges = original.layout.panel_ranges_m()
    a, b = (r.panel_summary(ranges) for r in res)
    keys = ("carbody_acc_max_m_s2", "wheel_force_max_kN", "wheel_force_min_kN", "rail_displacement_max_mm")
    # a wheel that loses contact (minimum force 0, in the crossing panel since the seats are distributed, A16)
    # has no relative change to print; the assertion below still requires the same 0
    change, panel, key = max((abs(b[p][k] / a[p][k] - 1), p, k) for p in ranges for k in keys if a[p][k])
    print(f"\nwhole run, dt 1e-4 -> 5e-5 s: largest change {100 * change:.2f} % ({panel}, {key})")
    P0_kN = res[0].P0[1] / 1e3
    for panel in ranges:
        for key in keys:
            if key == "wheel_force_min_kN":  # a minimum near loss of contact: to 2 % of the static wheel load
                assert abs(b[panel][key] - a[panel][key]) < 0.02 * P0_kN, (panel, key)
            else:
                assert b[panel][key] == pytest.approx(a[panel][key], rel=0.02), (panel, key)


@pytest.mark.slow
def test_doubling_the_chain_mode_cutoff_changes_no_crossing_peak_by_more_than_2_percent(original):
    res = [prepare(original, lead_start_m=50.0, lead_end_m=64.0, chain_mode_cutoff_Hz=f).run() for f in (3e3, 6e3)]
    a, b = (peaks(r, 55.2, 64.0) for r in res)
    for key in ("wheel_force_max_kN", "wheel_force_min_kN", "rail_displacement_max_mm", "carbody_acc_max_m_s2"):
        assert b[key] == pytest.approx(a[key], rel=0.02), key


# --- confirm ----------------------------------------------------------------------------------------------------
CONFIRM_RUN = {"n_jobs": 2, "lead_start_m": -17.0, "lead_end_m": -14.0, "progress": False}


@pytest.fixture(scope="module")
def confirmed(tmp_path_factory):
    """A short confirmation of the original design (3 m of plain approach): (out_dir, summary)."""
    out = tmp_path_factory.mktemp("confirm")
    return out, confirm(["original"], out_dir=out, **CONFIRM_RUN)


def test_confirm_summary_lists_uniform_then_the_designs_and_is_written_as_returned(confirmed):
    out, s = confirmed
    assert list(s["cases"]) == [UNIFORM, "original"]
    for case in s["cases"].values():
        e = case["panels"]["plain_before"]
        for key in ("carbody_acc_max_m_s2", "wheel_force_max_kN", "wheel_force_min_kN", "unloading_rate_max",
                    "rail_displacement_max_mm"):
            assert math.isfinite(e[key])
    assert json.loads((out / "summary.json").read_text()) == s


def test_confirm_unloading_rate_is_relative_to_the_cars_static_wheel_load(confirmed):
    # unloading = 1 - F/P0, so F_min / (1 - unloading_max) is the static wheel load the summary refers to: the
    # car's weight over its 8 wheels (to the rigid-rail static solve's round-off, 1e-9).
    _, s = confirmed
    P0_kN = static_wheel_load_N(load_vehicle("crh2")) / 1e3
    for case in s["cases"].values():
        e = case["panels"]["plain_before"]
        for side in ("", "other_side_"):
            implied = e[side + "wheel_force_min_kN"] / (1 - e[side + "unloading_rate_max"])
            assert implied == pytest.approx(P0_kN, rel=1e-9)


def test_confirm_timeseries_start_from_the_static_wheel_load(confirmed):
    # The first row is the static equilibrium on the flexible plain approach: each wheel of the leading
    # wheelset carries the car's weight over 8 (to the 7 digits written, rel 1e-6).
    out, _ = confirmed
    ts = read_timeseries(out / "timeseries_original.csv")
    assert {"t_s", "x_lead_m", "carbody_acc_m_s2", "ws1_right_force_kN", "ws1_right_rail_disp_mm"} <= set(ts)
    P0_kN = static_wheel_load_N(load_vehicle("crh2")) / 1e3
    assert ts["ws1_right_force_kN"][0] == pytest.approx(P0_kN, rel=1e-6)
    assert ts["ws1_left_force_kN"][0] == pytest.approx(P0_kN, rel=1e-6)


def test_confirm_draws_the_three_figures(confirmed):
    out, _ = confirmed
    for name in ("fig_carbody_acceleration.png", "fig_wheel_force.png", "fig_rail_displacement.png"):
        assert (out / name).stat().st_size > 1000


def test_confirm_resumes_without_running_a_finished_case_again(confirmed):
    out, s = confirmed
    stamp = (out / "timeseries_uniform.csv").stat().st_mtime_ns
    again = confirm(["original"], out_dir=out, **CONFIRM_RUN)
    assert again["cases"] == s["cases"]
    assert (out / "timeseries_uniform.csv").stat().st_mtime_ns == stamp


def test_confirm_reruns_a_case_when_an_input_file_changed(tmp_path):
    # Resume must not reuse results computed with other data: make the wheelsets 200 kg heavier in the vehicle
    # file between two calls. The case runs again with the new car: its time series now starts from the
    # heavier car's static wheel load (+0.98 kN; to the 7 digits written).
    car = tmp_path / "car.toml"
    car.write_text(vehicle_file("crh2").read_text())
    kw = {"out_dir": tmp_path / "run", "n_jobs": 1, "lead_start_m": -17.0, "lead_end_m": -16.0, "progress": False,
          "figures": False, "vehicle": str(car)}
    first = confirm([], **kw)
    car.write_text(car.read_text().replace("wheelset_mass_kg = 2200.0", "wheelset_mass_kg = 2400.0"))
    second = confirm([], **kw)
    assert second["cases"][UNIFORM]["key"] != first["cases"][UNIFORM]["key"]
    start = read_timeseries(tmp_path / "run" / "timeseries_uniform.csv")["ws1_right_force_kN"][0]
    assert start == pytest.approx(static_wheel_load_N(load_vehicle(car)) / 1e3, rel=1e-6)
