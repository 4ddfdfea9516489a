"""The envelope time loop (padopt.dynamics.envelope, march_envelope: the speed work of issue 15) against the band
loop it replaced (march, kept as the reference): the same results to the solver's round-off, the envelope solves
bit-identical to the band solves, and the undamped track's energy conserved by the new kernels."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from track_energy import reduced_track_energy

from padopt.dynamics.cases import case_track, design_case
from padopt.dynamics.coupled import prepare, track_solver
from padopt.dynamics.envelope import chains_advance, envelope_solve, envelope_solve_window, track_predict
from padopt.dynamics.integrator import (
    Newmark,
    band_solve_window,
)
from padopt.dynamics.march import newmark_advance, newmark_coefficients
from padopt.dynamics.track import build_track, load_track_dynamics
from padopt.fe.banded import band_solve
from padopt.layout.load import load_layout
from padopt.layout.plain import plain_track


@pytest.fixture(scope="module")
def crossing_model():
    lay = load_layout("cn18")
    track = case_track(design_case("original", lay), lay)
    return prepare(track, lead_start_m=56.0, lead_end_m=60.0)  # the wing-to-point transfer near 58.4 m


def test_the_envelope_loop_gives_the_band_loops_results_to_round_off(crossing_model):
    # Through the crossing at 250 km/h (wing-to-point transfer, P1 peak): contact forces, rail and wheel
    # displacements and the vehicle's DOFs agree to 1e-8 of their largest value (seen: 2e-10, i.e. 3e-5 N on
    # 140 kN, below the contact Newton's tolerance of 1e-12 m, about 1e-3 N); the accelerations, which Newmark
    # forms as 4/dt^2 times displacement differences, to 4/dt^2 times that displacement tolerance; the Newton
    # iterations are the same.
    new = crossing_model.run()
    old = crossing_model.run(legacy=True)
    for name in ("P", "z_rail", "z_wheel", "q"):
        a, b = getattr(new, name), getattr(old, name)
        assert np.nanmax(np.abs(a - b)) <= 1e-8 * np.nanmax(np.abs(b)), name
    a0 = 4.0 / crossing_model.dt**2
    assert np.abs(new.qdd - old.qdd).max() <= a0 * 1e-8 * np.abs(old.q).max()
    assert new.stats["newton_iterations"] == old.stats["newton_iterations"]
    assert new.stats["full_contact_solves"] == old.stats["full_contact_solves"] == 0


def test_the_envelope_solves_are_bit_identical_to_the_band_solves(crossing_model):
    ts = crossing_model.track_solver
    f, env = ts.arrays.rail_factor, ts.envelope
    n = f.shape[0]
    rng = np.random.default_rng(3)
    b = rng.standard_normal(n)
    x1, x2 = b.copy(), b.copy()
    band_solve(f, x1, 0)
    envelope_solve(env, x2, 0, n, 0)
    assert np.array_equal(x1, x2)
    for lo in (0, 2000, n - 8):  # a load on 8 DOFs, solved in a window of 400 DOFs each side
        y = np.zeros(n)
        y[lo:lo + 8] = rng.standard_normal(8)
        y1, y2 = y.copy(), y.copy()
        r1 = band_solve_window(f, y1, lo, lo + 8, 400, 1e-13)
        r2 = envelope_solve_window(env, y2, lo, lo + 8, 400, 1e-13)
        assert r1 == r2 and np.array_equal(y1, y2)
    # the envelope holds about a quarter of the band
    assert env.rail_val.size < 0.35 * n * (f.shape[1] - 1)


def test_undamped_track_conserves_energy_with_the_envelope_kernels():
    # Free vibration of the undamped plain track after an impulse on one rail node, stepped by the envelope
    # kernels (chains through their equilibrium form) at dt = 1 ms: the discrete energy u'Ku/2 + v'Mv/2 of
    # the reduced track is conserved (1e-9 relative), as with the band kernels.
    params = load_track_dynamics()
    small = build_track(plain_track(n_sleepers=24), None, params)
    tr = replace(small, C=0.0 * small.C)
    nm = newmark_coefficients(1e-3)
    solver = track_solver(tr, Newmark(1e-3), 3000.0, band=1)
    arrays, ch, env = solver.arrays, solver.chains, solver.envelope
    nr = tr.n_rail_dof
    energy = reduced_track_energy(tr, arrays, ch)

    u_r, v_r, a_r = np.zeros(nr), np.zeros(nr), np.zeros(nr)
    u_c, v_c, yc = np.zeros(ch.n), np.zeros(ch.n), np.zeros(ch.n)
    v_r[tr.model.w_dof_at("right", 7.2)] = 0.1
    e0 = energy(np.zeros(nr + ch.n), np.concatenate([v_r, v_c]))
    xh, yh, b = np.zeros(nr), np.zeros(nr), np.zeros(nr)
    w, e = np.zeros(int(np.diff(ch.off).max())), np.zeros(int(env.chain_seats.max()))
    for _ in range(300):
        track_predict(env, nm, u_r, v_r, a_r, u_c, v_c, xh, yh, b, yc, w)
        chains_advance(env, nm.a1, yc, b, u_c, v_c, e)
        newmark_advance(nm, u_r, v_r, a_r, b)
    assert energy(np.concatenate([u_r, u_c]), np.concatenate([v_r, v_c])) == pytest.approx(e0, rel=1e-9)
