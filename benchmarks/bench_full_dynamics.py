"""Timing of the full (31-DOF) model: one car at 250 km/h over cn18 and its approaches (the vertical model's
default span), the rails vertically and laterally flexible (the default); --rigid-lateral: laterally rigid
rails. --quick: plain track, 20 m. --compare N: N rounds alternating the full model (lateral flexible), the
full model laterally rigid and the vertical model (padopt confirm's engine) on the same cn18 case; medians and
the same-run ratios against the vertical model.

--elements: the same cn18 case with the yaw dampers as Maxwell elements and the bump stops in the loop (the
default) and without them (plain yaw dampers, no stops), one after the other: per-panel maxima and wall
times. --normal: the same with the Hertz and the semi-Hertz normal contact.

    python benchmarks/bench_full_dynamics.py [--quick] [--rigid-lateral] [--compare 3] [--elements] [--normal]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import padopt
from padopt.dynamics.full_contact import ContactParameters, wheelset_forces
from padopt.dynamics.full_march import LoopSuspension
from padopt.dynamics.full_model import full_setup, rigid_plain_schedule, run_full_case, static_rigid


def kernel_timing(n: int = 20000) -> dict:
    """Per call (us): one wheelset's contact (4 table lookups, Hertz, FASTSIM on the 2 loaded points)."""
    st = full_setup(250 / 3.6)
    ta, tb, tt = rigid_plain_schedule(1, st.tables)
    q, _ = static_rigid(st, ta[0], tb[0], tt[0])
    sy = st.system
    s = np.concatenate([q[sy.ws_dofs[0]], np.zeros(4)])
    gen, out, rail = np.zeros(4), np.zeros((4, 9)), np.zeros((4, 4))
    wheelset_forces(sy.tables, sy.grid, sy.hertz, sy.prm, s, ta[0, :4], tb[0, :4], tt[0, :4], rail, gen, out)
    t0 = time.perf_counter()
    for _ in range(n):
        wheelset_forces(sy.tables, sy.grid, sy.hertz, sy.prm, s, ta[0, :4], tb[0, :4], tt[0, :4], rail, gen, out)
    return {"wheelset_contact_us": (time.perf_counter() - t0) / n * 1e6}


def vertical_case_s() -> float:
    """Wall time (s) of the vertical model's cn18 case as a confirm worker runs it (track, prepare, run)."""
    from padopt.dynamics.cases import case_track, design_case
    from padopt.dynamics.coupled import prepare
    from padopt.layout.load import load_layout

    lay = load_layout("cn18")
    t0 = time.perf_counter()
    prepare(case_track(design_case("original", lay), lay), speed_kmh=250.0).run()
    return time.perf_counter() - t0


def compare(rounds: int) -> None:
    """Alternate the three runs `rounds` times; print each, the medians and the ratios to the vertical model."""
    runs = {"full, lateral flexible": lambda: run_full_case("cn18", "original", 250.0, lateral_flexible=True),
            "full, laterally rigid": lambda: run_full_case("cn18", "original", 250.0, lateral_flexible=False),
            "vertical model": vertical_case_s}
    times = {k: [] for k in runs}
    for i in range(rounds):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
            print(f"round {i + 1} {name}: {times[name][-1]:.1f} s", flush=True)
    base = statistics.median(times["vertical model"])
    for name, t in times.items():
        print(f"{name}: median {statistics.median(t):.1f} s, ratio to the vertical model "
              f"{statistics.median(t) / base:.2f}")


PANEL_KEYS = ("wheelset_lateral_max_mm", "carbody_lateral_acc_max_m_s2", "derailment_coefficient_max",
              "lateral_force_max_kN", "wheel_force_max_kN")


def variants(runs: dict) -> None:
    """Run each variant (name -> run_full_case keywords) on cn18 in turn; print per-panel maxima, wall times."""
    results = {}
    for name, kw in runs.items():
        t0 = time.perf_counter()
        r = run_full_case("cn18", "original", 250.0, **kw)
        results[name] = (r, time.perf_counter() - t0)
        print(f"{name}: wall {results[name][1]:.1f} s, integration {r.timing['integration_s']:.1f} s, "
              f"iterations per step {r.iterations[1:].mean():.2f}", flush=True)
    for panel in ("switch", "closure", "crossing", "all"):
        for key in PANEL_KEYS:
            vals = "  ".join(f"{name} {r.panels[panel][key]:.4f}" for name, (r, _) in results.items())
            print(f"{panel:9s} {key:32s} {vals}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rigid-lateral", action="store_true")
    ap.add_argument("--compare", type=int, default=0, metavar="N")
    ap.add_argument("--elements", action="store_true")
    ap.add_argument("--normal", action="store_true")
    a = ap.parse_args()
    if a.elements:
        variants({"Maxwell + stops": {}, "plain dampers": {"suspension": LoopSuspension(False, False)}})
        return
    if a.normal:
        variants({"hertz": {}, "semi_hertz": {"contact": ContactParameters(normal="semi_hertz")}})
        return
    if a.compare:
        compare(a.compare)
        return
    flex = not a.rigid_lateral
    print(kernel_timing())
    t0 = time.perf_counter()
    if a.quick:
        r = run_full_case(padopt.plain_track(), "original", 250.0, lead_start_m=-10.0, lead_end_m=10.0,
                         lateral_flexible=flex)
    else:
        r = run_full_case("cn18", "original", 250.0, lateral_flexible=flex)
    wall = time.perf_counter() - t0
    print(f"lateral {'flexible' if flex else 'rigid'}: max rail lateral {abs(r.rail_lateral).max() * 1e6:.1f} um")
    print(f"steps {len(r.t) - 1}, iterations per step {r.iterations[1:].mean():.1f}, wall {wall:.1f} s")
    print({k: round(v, 2) for k, v in r.timing.items()})


if __name__ == "__main__":
    main()
