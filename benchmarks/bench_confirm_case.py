"""One `padopt confirm` case against the time loop it replaced, measured in the same run (medians; ratio).

    python benchmarks/bench_confirm_case.py            # 3 alternating repetitions of each loop, 115 m
    python benchmarks/bench_confirm_case.py --quick    # CI smoke: 1 repetition, 10 m of travel
    python benchmarks/bench_confirm_case.py --repeats 5 --profile   # also cProfile one new case
    python benchmarks/bench_confirm_case.py --kernels   # the per-step kernels of both loops, in isolation

The case is the one of docs/dynamics.md: design `original` on cn18, one seed (smooth rails), CRH2 at
250 km/h on the main line, facing, the leading wheelset from -20 to 95 m (115 m of travel, 16 560 steps of
0.1 ms). Each repetition builds the case's track (`case_track`), prepares it (`prepare`: contact schedule,
Craig-Bampton chains, factors, the envelope arrays), runs the time loop and evaluates the result, as a
confirm worker does (`padopt.workflows.confirm.run_case`), once with the envelope loop (`march_envelope`,
the default) and once with the band loop it replaced (`march`, `CoupledModel.run(legacy=True)`),
alternating new, old, new, old, ... so that both see the same machine load. The old case's set-up time is
taken without the envelope arrays (timed separately and subtracted). Both loops' results are compared.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from types import SimpleNamespace

import numpy as np
from machine_info import machine

from padopt.dynamics.cases import case_track, design_case
from padopt.dynamics.coupled import prepare
from padopt.dynamics.envelope import (
    chains_advance,
    chains_predict,
    envelope_solve,
    envelope_solve_window,
    envelope_track_arrays,
    rail_history,
    track_predict,
)
from padopt.dynamics.evaluation import evaluate, load_evaluation
from padopt.dynamics.integrator import (
    band_solve_window,
    blas_threads,
    blocks_forward,
    blocks_matvec2,
    chain_back,
    sym_band_matvec2,
)
from padopt.dynamics.march import newmark_coefficients, track_free_response
from padopt.fe.banded import band_solve
from padopt.layout.load import load_layout
from padopt.workflows.confirm import summary_ranges

PARTS = ("track_s", "prepare_s", "envelope_arrays_s", "integration_s", "loop_track_s", "loop_contact_s",
         "loop_vehicle_s", "evaluation_s", "case_s")


def envelope_build_s(model) -> float:
    """The time to build the envelope arrays of a prepared model (s): what the old set-up did not do."""
    a = model.track_solver.arrays
    solver = SimpleNamespace(inv=a.chain_inverse, rail_factor=a.rail_factor, value=a.coupling_value)
    t0 = time.perf_counter()
    envelope_track_arrays(solver, model.track_solver.chains, a.rail_mass, a.rail_damping, a.rail_inverse_band,
                          a.band, 2.0 / model.dt, 4.0 / model.dt)
    return time.perf_counter() - t0


def one_case(layout, legacy: bool, lead_end_m: float, profile_loop: bool) -> tuple[dict, object]:
    """One case as run_case does it; its times (s) and result."""
    with blas_threads(1):
        t0 = time.perf_counter()
        track = case_track(design_case("original", layout), layout)
        t1 = time.perf_counter()
        model = prepare(track, speed_kmh=250.0, lead_end_m=lead_end_m)
        t2 = time.perf_counter()
        result = model.run(profile=profile_loop, legacy=legacy)
        t3 = time.perf_counter()
        evaluate(result, summary_ranges(track.layout), load_evaluation())
        t4 = time.perf_counter()
        env = envelope_build_s(model)
    prep = (t2 - t1) - (env if legacy else 0.0)
    times = {"track_s": t1 - t0, "prepare_s": prep, "envelope_arrays_s": 0.0 if legacy else env,
             "integration_s": result.timing["integration_s"], "evaluation_s": t4 - t3,
             "case_s": (t4 - t0) - (env if legacy else 0.0)}
    for key in ("loop_track_s", "loop_contact_s", "loop_vehicle_s"):
        times[key] = result.timing.get(key, float("nan"))
    return times, result


def compare(new, old) -> dict:
    """Largest differences new - old relative to the old run's largest value."""
    out = {}
    for name in ("P", "z_rail", "q", "qdd"):
        a, b = getattr(new, name), getattr(old, name)
        out[name] = float(np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(b)))
    return out


def report(runs: dict, mach: dict, args, diff: dict) -> str:
    med = {k: {p: float(np.median([r[p] for r in v])) for p in PARTS} for k, v in runs.items()}
    command = (f"python benchmarks/bench_confirm_case.py{' --quick' if args.quick else ''} --repeats {args.repeats}"
               f"{' --profile-loop' if args.profile_loop else ''}")
    lines = [f"command: {command}",
             f"nproc {mach['nproc']}, CPU {mach['cpu']}, load average at start {mach['load'][0]:.2f}",
             f"travel {args.lead_end + 20.0:g} m, {args.repeats} alternating repetitions, medians (s)", "",
             "| part | old (band loop) | new (envelope loop) | old / new |", "|---|---|---|---|"]
    for p in PARTS:
        o, n = med["old"][p], med["new"][p]
        ratio = f"{o / n:.2f}" if n > 0 and np.isfinite(o) and np.isfinite(n) else "-"
        lines.append(f"| {p} | {o:.3f} | {n:.3f} | {ratio} |")
    lines += ["", "all repetitions (case_s): old " + ", ".join(f"{r['case_s']:.2f}" for r in runs["old"])
              + "; new " + ", ".join(f"{r['case_s']:.2f}" for r in runs["new"]),
              "largest difference new - old, relative: " + ", ".join(f"{k} {v:.1e}" for k, v in diff.items())]
    return "\n".join(lines)


def best_ms(f, calls: int = 300, rounds: int = 7) -> float:
    """The fastest of `rounds` means over `calls` calls (ms): the kernel's cost with the least interference."""
    f()
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            f()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e3


def kernels(layout) -> str:
    """Per-step kernels of the band loop (old) and the envelope loop (new) on cn18's original case, each
    timed alone on random vectors (ms per call)."""
    with blas_threads(1):
        model = prepare(case_track(design_case("original", layout), layout), lead_end_m=-19.0)
    a, e = model.track_solver.arrays, model.track_solver.envelope
    nm = newmark_coefficients(model.dt)
    nr, nc = a.rail_factor.shape[0], int(a.chain_offset[-1])
    rng = np.random.default_rng(0)
    u, v, acc, b = (rng.standard_normal(nr + nc) for _ in range(4))
    xh, yh, out, ys, w, sc = np.zeros(nr + nc), np.zeros(nr + nc), np.zeros(nr + nc), np.zeros(nc), np.zeros(64), np.zeros(16)
    win = np.zeros(nr)
    win[3000:3008] = 1.0
    rows = [
        ("rail history M x + C y", lambda: sym_band_matvec2(a.rail_mass, u[:nr], a.rail_damping, v[:nr], out[:nr]),
         lambda: rail_history(e, u[:nr], v[:nr], out[:nr])),
        ("chain history and solve (old: M x + C y, then A^-1; new: A^-1 w)",
         lambda: (blocks_matvec2(a.chain_mass, u[nr:], a.chain_damping, v[nr:], a.chain_offset, a.chain_pointer,
                                 out[nr:]),
                  blocks_forward(a.chain_inverse, a.chain_offset, a.chain_pointer, b[nr:], ys, a.coupling_row,
                                 a.coupling_dof, a.coupling_value, out[:nr])),
         lambda: chains_predict(e, nm.a1, u[nr:], v[nr:], u[:nr], ys, out[:nr], w)),
        ("rail solve, whole rail", lambda: band_solve(a.rail_factor, b[:nr].copy(), 0),
         lambda: envelope_solve(e, b[:nr].copy(), 0, nr, 0)),
        ("rail solve, contact window (+-400 DOFs)", lambda: band_solve_window(a.rail_factor, win.copy(), 3000, 3008, 400, 1e-13),
         lambda: envelope_solve_window(e, win.copy(), 3000, 3008, 400, 1e-13)),
        ("chain back substitution", lambda: chain_back(ys, a.back_X, a.back_start, a.back_length, a.coupling_dof, b[:nr]),
         lambda: chains_advance(e, nm.a1, ys.copy(), b[:nr], u[nr:].copy(), v[nr:].copy(), sc)),
        ("free response of the track (the above, old: track_free_response; new: track_predict)",
         lambda: track_free_response(a, nm, u, v, acc, xh, yh, out, ys),
         lambda: track_predict(e, nm, u[:nr].copy(), v[:nr], acc[:nr], u[nr:], v[nr:], xh[:nr], yh[:nr], out[:nr],
                               ys, w)),
    ]
    lines = ["| kernel (ms per step, fastest of 7 x 300 calls) | old | new | old / new |", "|---|---|---|---|"]
    for name, old, new in rows:
        o, n = best_ms(old), best_ms(new)
        lines.append(f"| {name} | {o:.3f} | {n:.3f} | {o / n:.2f} |")
    lines.append(f"rail band: {nr} DOFs, half-bandwidth {a.rail_factor.shape[1] - 1}, envelope "
                 f"{e.rail_val.size / nr:.1f} entries per column; rail M, C: {e.hist_offset.size} entries below "
                 f"the diagonal (widened band {nr * (a.rail_mass.shape[1] - 1)}); chains: {len(a.chain_offset) - 1}, "
                 f"{nc} DOFs, {e.chain_inverse.size} of {a.chain_inverse.size} inverse entries stored (identical "
                 "chains shared)")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 repetition of 10 m (CI smoke)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="also cProfile one new case")
    ap.add_argument("--profile-loop", action="store_true", help="time the loop's parts (clock calls in the loop)")
    ap.add_argument("--kernels", action="store_true", help="only the per-step kernels of both loops")
    args = ap.parse_args()
    if args.kernels:
        mach = machine()
        print(f"nproc {mach['nproc']}, CPU {mach['cpu']}, load average {mach['load'][0]:.2f}")
        print(kernels(load_layout("cn18")))
        return
    if args.quick:
        args.repeats = 1
    args.lead_end = -10.0 if args.quick else 95.0
    mach = machine()
    layout = load_layout("cn18")
    one_case(layout, False, -19.0, False)  # compile / load the numba caches of both loops
    one_case(layout, True, -19.0, False)
    runs, last = {"new": [], "old": []}, {}
    for _ in range(args.repeats):
        for key, legacy in (("new", False), ("old", True)):
            times, last[key] = one_case(layout, legacy, args.lead_end, args.profile_loop)
            runs[key].append(times)
            print(key, {k: round(v, 3) for k, v in times.items()}, flush=True)
    print()
    print(report(runs, mach, args, compare(last["new"], last["old"])))
    if args.profile:
        pr = cProfile.Profile()
        pr.enable()
        one_case(layout, False, args.lead_end, False)
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("cumulative").print_stats(20)
        print(s.getvalue())


if __name__ == "__main__":
    main()
