"""The suspension elements of the 31-DOF car in the full model's time loop (padopt.dynamics.full_march): the
anti-roll bar (linear, in K), the yaw dampers as Maxwell elements (damper c in series with a spring k_s, a
force state advanced by the trapezoidal rule) and the lateral bump stops (piecewise linear with clearance,
in the Newton iteration with their tangent).

References and tolerances:
- anti-roll bar: K with the bar minus K without it is 2 k_arb on the car body's roll (exact); a
  self-equilibrated roll-moment pair (car body +M, each bogie -M/2) rolls the car body by K_cc^-1 f_c
  (K_cc the car body's block of K: the bogies and wheelsets see no net load and stay put) to 1e-6, and the
  loop started there stays there (drift < 1e-10 rad over 0.1 s);
- bump stops: a self-equilibrated lateral pair at the stops (car body +F/2 at each, each bogie -F/2) deflects
  each stop by d = g F/2 inside the clearance and d = g (F/2 + k c0) / (1 + g k) beyond it
  (g = r K_cc^-1 (r_1 + r_2), the piecewise-linear spring on the linear car body), to 1e-6 relative; the loop
  started there stays there, and without the stops it does not;
- Maxwell yaw dampers: in a forced harmonic response of the free car in the loop (a yaw-moment pair between
  car body and bogie 1), the element's force over its deflection equals the complex stiffness
  k_s c i w / (k_s + c i w) to 1e-3 (trapezoidal frequency warping (w dt)^2 / 12 < 1e-4), close to the damper
  i w c at 0.5 Hz and to the spring k_s at 50 Hz (within 1 %); the motion equals the frequency response of
  M, C, K with that stiffness to 1e-3; in free vibration the car's energy (kinetic, springs, the Maxwell
  springs f^2 / 2 k_s) never grows and falls per step by exactly the dissipation of the average-
  acceleration scheme, dt (v_m^T C v_m + sum f_m^2 / c) (1e-9 of the start energy).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from padopt.dynamics.full_march import (
    LoopSuspension,
    internal_force,
    march_rigid_loaded,
    solve_step,
    vehicle_advance,
    vehicle_history,
)
from padopt.dynamics.full_model import TOL_M, full_setup, rigid_plain_schedule, static_rigid
from padopt.dynamics.integrator import Newmark
from padopt.dynamics.vehicle_full import full_dof_index, load_full_vehicle

V = 250 / 3.6
CAR = load_full_vehicle("crh2_full")
CARBODY = [full_dof_index(f"carbody_{m}") for m in ("lateral", "bounce", "roll", "pitch", "yaw")]


def _with(**values):
    return dataclasses.replace(CAR, parameters=dataclasses.replace(CAR.parameters, **values))


def _loaded(setup, load):
    """The setup with a constant external load (31,) added to gravity (for the static solve)."""
    return dataclasses.replace(setup, system=setup.system._replace(gravity=setup.system.gravity + load))


def _march(setup, q0, steps, load):
    n = steps + 1
    ta, tb, tt = rigid_plain_schedule(n, setup.tables)
    nm = Newmark(setup.dt)
    rec_q, rec_qdd = np.zeros((n, 31)), np.zeros((n, 31))
    rec_out, iters = np.zeros((n, 16, 9)), np.zeros(n, np.int64)
    march_rigid_loaded(setup.system, np.array([nm.a0, nm.a1, nm.a2, setup.dt]), q0, np.zeros(31), ta, tb, tt,
                       TOL_M, np.atleast_2d(load), rec_q, rec_qdd, rec_out, iters)
    return rec_q


def _static(setup, load):
    ta, tb, tt = rigid_plain_schedule(1, setup.tables)
    return static_rigid(_loaded(setup, load), ta[0], tb[0], tt[0])[0]


# --------------------------------------------------------------------------------------------------------
# Anti-roll bar
# --------------------------------------------------------------------------------------------------------

def test_anti_roll_bar_rolls_the_car_body_as_the_assembled_stiffness_in_the_loop():
    k_arb = 2.5e6                                       # N m/rad per bogie, a typical high-speed value
    car = _with(anti_roll_bar_stiffness_N_m_per_rad=k_arb)
    K, K0 = car.stiffness_matrix(), CAR.stiffness_matrix()
    roll = full_dof_index("carbody_roll")
    bogie_rolls = [full_dof_index("bogie1_roll"), full_dof_index("bogie2_roll")]
    expected = np.zeros((31, 31))
    for b in bogie_rolls:                                # the bar's row: car-body roll minus bogie roll
        r = np.zeros(31)
        r[roll], r[b] = 1.0, -1.0
        expected += k_arb * np.outer(r, r)
    assert np.abs(K - K0 - expected).max() < 1e-9 * k_arb
    moment = 5e4                                         # N m
    pair = np.zeros(31)
    pair[roll], pair[bogie_rolls] = moment, -0.5 * moment
    st = full_setup(V, 1e-4, car=car)
    q_g, q_m = _static(st, 0.0 * pair), _static(st, pair)
    u = np.linalg.solve(K[np.ix_(CARBODY, CARBODY)], pair[CARBODY])
    dq = q_m - q_g
    u0 = np.linalg.solve(K0[np.ix_(CARBODY, CARBODY)], pair[CARBODY])
    print(f"anti-roll bar {k_arb:.2g} N m/rad: car-body roll {dq[roll] * 1e3:.4f} mrad (K_cc: {u[2] * 1e3:.4f}; "
          f"without the bar {u0[2] * 1e3:.4f})")
    assert np.abs(dq[CARBODY] - u).max() < 1e-6 * np.abs(u).max()
    others = np.setdiff1d(np.arange(31), CARBODY)
    assert np.abs(dq[others]).max() < 1e-6 * np.abs(u).max()
    assert u0[2] > 1.2 * u[2]                            # the bar matters: the test can tell
    q = _march(st, q_m, 1000, pair)                      # the loop carries the bar: it stays in equilibrium
    assert np.abs(q[:, roll] - q_m[roll]).max() < 1e-10


# --------------------------------------------------------------------------------------------------------
# Lateral bump stops
# --------------------------------------------------------------------------------------------------------

def _stop_pair(car, force):
    """The generalised load of F/2 laterally on the car body at each stop and -F/2 on each bogie there."""
    return 0.5 * force * car.bump_stop_rows().sum(axis=0)


def _stop_prediction(force):
    """The stops' deflection (m) for the pair `force` (N): bogies held, the car body on K_cc with two
    piecewise-linear springs (clearance c0, stiffness k beyond)."""
    p = CAR.parameters
    r = CAR.bump_stop_rows()[:, CARBODY]
    Kcc = CAR.stiffness_matrix()[np.ix_(CARBODY, CARBODY)]
    g = float(r[0] @ np.linalg.solve(Kcc, r.sum(axis=0)))
    c0, k = p.lateral_bump_stop_clearance_m, p.lateral_bump_stop_stiffness_N_per_m
    d = g * 0.5 * force
    return d if d <= c0 else g * (0.5 * force + k * c0) / (1.0 + g * k)


@pytest.mark.parametrize("force", [1.0e4, 3.0e4, 6.0e4])
def test_bump_stops_give_the_piecewise_linear_displacement_under_a_quasi_static_lateral_load(force):
    st = full_setup(V, 1e-4)
    pair = _stop_pair(CAR, force)
    dq = _static(st, pair) - _static(st, 0.0 * pair)
    d = CAR.bump_stop_rows() @ dq
    expected = _stop_prediction(force)
    c0 = CAR.parameters.lateral_bump_stop_clearance_m
    print(f"F = {force / 1e3:.0f} kN: stop deflection {d * 1e3} mm, piecewise linear {expected * 1e3:.4f} mm")
    assert np.abs(d / expected - 1.0).max() < 1e-6
    assert np.abs(CAR.bump_stop_forces(dq)).max() == (0.0 if expected <= c0 else pytest.approx(
        CAR.parameters.lateral_bump_stop_stiffness_N_per_m * (expected - c0), rel=1e-5))


def test_the_loop_holds_the_bump_stops_equilibrium_and_without_them_it_moves():
    force = 6.0e4
    st = full_setup(V, 1e-4)
    pair = _stop_pair(CAR, force)
    q_s = _static(st, pair)
    assert (CAR.bump_stop_rows() @ q_s).min() > CAR.parameters.lateral_bump_stop_clearance_m  # engaged
    q = _march(st, q_s, 1000, pair)
    assert np.abs(q[:, 0] - q_s[0]).max() < 1e-9
    free = full_setup(V, 1e-4, suspension=LoopSuspension(bump_stops=False))
    q = _march(free, q_s, 1000, pair)
    assert np.abs(q[:, 0] - q_s[0]).max() > 1e-5         # the stops' force was what held it


# --------------------------------------------------------------------------------------------------------
# Maxwell yaw dampers
# --------------------------------------------------------------------------------------------------------

def _free_car(dt):
    """The car in the air (no rails under any wheel), without gravity, tangent = the effective matrix."""
    st = full_setup(V, dt)
    sy = st.system
    sy = sy._replace(gravity=np.zeros(31), tangent_inverse=np.linalg.inv(sy.effective))
    return dataclasses.replace(st, system=sy)


def _yaw_pair(moment):
    f = np.zeros(31)
    f[full_dof_index("bogie1_yaw")], f[full_dof_index("carbody_yaw")] = moment, -moment
    return f


def _frequency_response(omega, force):
    """Complex amplitude X (31,) of M x'' + C x' + K x + R^T f = Im(force e^{i w t}), f = K*(w) R x."""
    table = CAR.elements()
    mx = table.is_maxwell
    R, ks, c = table.deflection_matrix[mx], table.series_stiffness[mx], table.damping[mx]
    kstar = ks * c * 1j * omega / (ks + c * 1j * omega)
    D = (CAR.stiffness_matrix() - omega ** 2 * CAR.mass_matrix() + 1j * omega * CAR.damping_matrix(False)
         + R.T @ (kstar[:, None] * R))
    return np.linalg.solve(D, force), kstar, R


def _fit(t, x, omega):
    """Complex amplitude A of x(t) ~ Im(A e^{i w t}) + const (least squares)."""
    B = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)])
    coef = np.linalg.lstsq(B, x, rcond=None)[0]
    return coef[0] + 1j * coef[1]


@pytest.mark.parametrize("freq_hz, dt, cycles", [(0.5, 1e-3, 3), (50.0, 1e-4, 12)])
def test_maxwell_yaw_damper_has_the_complex_stiffness_in_a_forced_harmonic_response(freq_hz, dt, cycles):
    omega = 2.0 * math.pi * freq_hz
    st = _free_car(dt)
    sy, nm = st.system, Newmark(dt)
    force = _yaw_pair(2e3)
    X, kstar, R = _frequency_response(omega, force)
    # start on the steady state: q = Im(X), q' = Im(i w X), Maxwell force Im(K* R X)
    q, qd = X.imag.copy(), np.ascontiguousarray((1j * omega * X).imag)
    sy.maxwell_state[0], sy.maxwell_state[1] = (kstar * (R @ X)).imag, R @ q
    qdd = np.linalg.solve(sy.mass, -internal_force(sy, q, qd))
    n = round(cycles / freq_hz / dt)
    ta = np.full(16, -1, np.int64)
    tt, rail, z16 = np.zeros(16), np.zeros((16, 4)), np.zeros(16)
    z1616, z416 = np.zeros((16, 16)), np.zeros((4, 16))
    f_rec, d_rec, q_rec = np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 31))
    for step in range(1, n + 1):
        b = vehicle_history(sy, nm.a0, nm.a1, nm.a2, q, qd, qdd) + force * math.sin(omega * step * dt)
        qn, _, _ = solve_step(sy, nm.a1, b, q, qd, q + dt * qd, ta, ta, tt, rail, z16, z1616, 1e-15, z416, z1616,
                              z1616)
        vehicle_advance(sy, nm.a0, nm.a2, dt, q, qd, qdd, qn, np.zeros(31))
        f_rec[step - 1], d_rec[step - 1], q_rec[step - 1] = sy.maxwell_state[0], sy.maxwell_state[1], q
    t = dt * np.arange(1, n + 1)
    last = t > t[-1] - 2.0 / freq_hz                          # the last two cycles
    ks, c = CAR.parameters.yaw_damper_series_stiffness_N_per_m, CAR.parameters.yaw_damper_damping_N_s_per_m
    analytic = ks * c * 1j * omega / (ks + c * 1j * omega)
    for e in range(4):
        measured = _fit(t[last], f_rec[last, e], omega) / _fit(t[last], d_rec[last, e], omega)
        assert abs(measured / analytic - 1.0) < 1e-3
    print(f"{freq_hz} Hz: K* measured {measured / 1e6:.4f} MN/m, analytic {analytic / 1e6:.4f}; "
          f"i w c = {omega * c / 1e6:.3f}i, k_s = {ks / 1e6:.1f}")
    if freq_hz < 1.0:
        assert abs(abs(measured) / (omega * c) - 1.0) < 0.01 and abs(np.angle(measured) - math.pi / 2) < 0.1
    else:
        assert abs(abs(measured) / ks - 1.0) < 0.01 and abs(np.angle(measured)) < 0.11
    yaw = full_dof_index("bogie1_yaw")
    x = _fit(t[last], q_rec[last, yaw], omega)
    assert abs(x / X[yaw] - 1.0) < 1e-3                       # the loop's motion: the frequency response


def test_maxwell_dampers_dissipate_energy_and_never_create_it():
    dt, n = 1e-4, 4000
    st = _free_car(dt)
    sy = st.system
    qd0 = np.zeros(31)
    qd0[full_dof_index("bogie1_yaw")], qd0[full_dof_index("bogie2_lateral")] = 0.05, 0.02
    qd0[full_dof_index("carbody_roll")] = 0.01
    ta = np.full((n, 16), -1, np.int64)
    nm = Newmark(dt)
    rec_q, rec_qdd = np.zeros((n, 31)), np.zeros((n, 31))
    march_rigid_loaded(sy, np.array([nm.a0, nm.a1, nm.a2, dt]), np.zeros(31), qd0, ta, ta, np.zeros((n, 16)),
                       1e-15, np.zeros((1, 31)), rec_q, rec_qdd, np.zeros((n, 16, 9)), np.zeros(n, np.int64))
    table = CAR.elements()
    mx = table.is_maxwell
    R, ks, c = table.deflection_matrix[mx], table.series_stiffness[mx], table.damping[mx]
    alpha = ks * dt / (2.0 * c)
    d = rec_q @ R.T
    f = np.zeros_like(d)
    for i in range(1, n):                 # the Maxwell ODE f' = k_s (d' - f / c) by the trapezoidal rule
        f[i] = ((1.0 - alpha) * f[i - 1] + ks * (d[i] - d[i - 1])) / (1.0 + alpha)
    assert np.abs(f[-1] - sy.maxwell_state[0]).max() < 1e-9 * np.abs(f).max()
    v = np.zeros_like(rec_q)              # Newmark velocities from the displacements (trapezoidal)
    v[0] = qd0
    for i in range(1, n):
        v[i] = 2.0 / dt * (rec_q[i] - rec_q[i - 1]) - v[i - 1]
    M, K, C = CAR.mass_matrix(), CAR.stiffness_matrix(), CAR.damping_matrix(False)
    E = 0.5 * (np.einsum("ij,jk,ik->i", v, M, v) + np.einsum("ij,jk,ik->i", rec_q, K, rec_q)
               + (f ** 2 / ks).sum(axis=1))
    vm, fm = 0.5 * (v[1:] + v[:-1]), 0.5 * (f[1:] + f[:-1])
    loss = dt * (np.einsum("ij,jk,ik->i", vm, C, vm) + (fm ** 2 / c).sum(axis=1))
    print(f"energy {E[0]:.4f} J -> {E[-1]:.4f} J; Maxwell share of the loss "
          f"{(dt * (fm ** 2 / c).sum()) / loss.sum():.3f}")
    assert np.diff(E).max() < 1e-12 * E[0]                             # never created
    assert np.abs(np.diff(E) + loss).max() < 1e-9 * E[0]                # lost exactly as dissipated
    assert (dt * (fm ** 2 / c).sum()) > 0.1 * loss.sum()                # the yaw dampers take part
