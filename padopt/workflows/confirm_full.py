"""`padopt confirm ... --model full`: the designs run with the full vehicle-turnout model (the 31-DOF CRH2 on
real wheel and rail profiles with FASTSIM creep, padopt.dynamics.full_model), one run per (design, seed,
operating case) plus the 'uniform' reference, in parallel (joblib), resumable by content key: the runs, their
names, the operating cases, the seeds and the resume key are the vertical confirmation's
(padopt.workflows.confirm), with the model's name and options added to the key. Supported: the main route,
the diverging route, facing, trailing or both, one or several speeds, smooth rails or an irregularity (a spectrum with seeds, or a
measured profile), the track flexible vertically and laterally (docs/full_dynamics.md); the diverging route
(or both) at its permitted speed, on its own rail-pair tables and with its curve (docs/full_dynamics.md).

Outputs (out_dir; every file written whole, summary.json rewritten as each run finishes, so an interrupted
run keeps its finished runs and a re-run skips them): summary.json (`model`: "full", per run its design,
seed, operating case and per-panel maxima: vertical and lateral wheel force, Y/Q, wheelset lateral
displacement, car-body lateral acceleration; its evaluation, the vertical confirmation's (P1/P2, filtered
forces, unloading rates, car-body vertical metrics, padopt.dynamics.evaluation) and the lateral quantities
(padopt.dynamics.full_evaluation); per design the statistics over its seeds; the ranking), per run
`timeseries_<run>.csv` (the leading wheelset's position (m) and each wheel's Q and Y (kN) against time) and,
with a spectrum, the profile of each seed `irregularity_s<seed>.csv`.
Units: km/h and kN at the edges, SI inside.
"""
from __future__ import annotations

import hashlib
import os
import time
from dataclasses import asdict
from importlib import resources
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed, parallel_config
from tqdm import tqdm

from padopt._version import __version__
from padopt.dynamics.contact import load_rail_geometry
from padopt.dynamics.evaluation import load_evaluation
from padopt.dynamics.full_contact import ContactParameters
from padopt.dynamics.full_evaluation import NOT_AVAILABLE, evaluate_full
from padopt.dynamics.full_evaluation import metric_names as full_metric_names
from padopt.dynamics.full_model import TOL_M, panel_summary, run_full_case
from padopt.dynamics.integrator import blas_threads
from padopt.dynamics.irregularity import irregularity_source
from padopt.dynamics.operating import parse_directions
from padopt.dynamics.track import load_track_dynamics
from padopt.dynamics.vehicle import load_vehicle
from padopt.errors import InputError
from padopt.files import atomic_path
from padopt.io.atomic import check_writable_folder
from padopt.io.confirm_outputs import write_irregularity_csv, write_json_atomic
from padopt.layout.load import load_layout
from padopt.workflows.confirm import (
    DEFAULT_RAIL_GEOMETRY,
    DEFAULT_RANK_BY,
    RANK_PANELS,
    CaseRun,
    RunSettings,
    by_operating_case,
    case_key,
    case_runs,
    check_arguments,
    check_irregularity,
    check_rank_by,
    confirm_cases,
    design_statistics,
    fingerprint,
    inputs_digest,
    ordered_summary,
    ranking,
    reusable_cases,
    seed_numbers,
    summary_ranges,
    wheel_span,
)

FULL_ROUTES = ("main", "diverging", "both")  # the diverging route: its own rail-pair tables and its curve (FC3, FC4)
SCHEDULE_VEHICLE = "crh2"  # the vertical car whose wheel positions and contact schedule the full model uses
FULL_VEHICLE = "crh2_full"
FULL_DATA = ("vehicles/crh2_full.toml", "dynamics/track_lateral.toml", "profiles")  # read by the full model only


def check_full_options(route: str, direction: str, irregularity, seeds) -> tuple:
    """Refuse, naming the option, what the full model does not support: a route other than 'main',
    'diverging' or 'both' (the rail pairs of other routes have no sections in data/profiles). Returns
    (directions, the irregularity source or None, the seed list as the vertical confirmation's: [None] for
    smooth rails or a measured profile, else the seeds)."""
    if route not in FULL_ROUTES:
        raise InputError(f"the full model runs the routes {', '.join(FULL_ROUTES)}, got {route!r} (only their "
                         "rail pairs have sections in padopt/data/profiles); run it with --model vertical",
                         entry="route")
    directions = parse_directions(direction)
    irr = irregularity_source(irregularity)
    return directions, irr, seed_numbers(seeds, irr)


def _full_inputs_digest() -> str:
    """A digest of the data files only the full model reads (its car, the lateral track, the profiles)."""
    root = Path(str(resources.files("padopt") / "data"))
    h = hashlib.sha1()
    for entry in FULL_DATA:
        path = root / entry
        for f in sorted(path.rglob("*")) if path.is_dir() else [path]:
            if f.is_file():
                h.update(f.relative_to(root).as_posix().encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _full_meta(layout_label: str, settings: RunSettings, seeds: list, lateral_flexible: bool,
               rank_by: tuple[str, ...]) -> dict:
    """The summary's meta: the first operating case's set-up, the full model's options (in the key), the
    evaluation file and the ranking criteria."""
    p, irr = settings.params, settings.irregularity
    return {"model": "full", "layout": layout_label, "route": settings.route, "speed_kmh": settings.speed_kmh,
            "direction": settings.direction, "vehicle": FULL_VEHICLE, "schedule_vehicle": SCHEDULE_VEHICLE,
            "rail_geometry": DEFAULT_RAIL_GEOMETRY, "track_dynamics": p.source, "dt_s": settings.dt,
            "lead_start_m": p.lead_start_m if settings.lead_start_m is None else settings.lead_start_m,
            "lead_end_m": p.lead_end_m if settings.lead_end_m is None else settings.lead_end_m,
            "lateral_flexible": lateral_flexible, "contact": asdict(ContactParameters()), "tolerance_m": TOL_M,
            "irregularity": irr.describe() if irr is not None else None, "seeds": seeds, "padopt": __version__,
            "x_measure": "position of the leading wheelset from the turnout front (m)",
            "wheel": "lead_right_*: the right wheel of the leading wheelset (the switch-rail side; trailing: the "
                     "mirror image of the car, assumption FC2); else over all wheels",
            "evaluation_wheels": "evaluation: the four right (switch-rail side) wheels, each while it is in the "
                                 "panel; other_side_*: the left wheels; wheelset lateral by each wheelset's x; car "
                                 "body (vertical and lateral) by the leading wheelset's x",
            "evaluation_file": settings.evaluation.source, "rank_by": list(rank_by),
            "not_evaluated": NOT_AVAILABLE}


def _write_case_csv(path: Path, series: np.ndarray) -> None:
    wheels = range(1, 9)
    header = ",".join(["x_lead_m"] + [f"wheel{i}_Q_kN" for i in wheels] + [f"wheel{i}_Y_kN" for i in wheels])
    with atomic_path(path) as tmp:
        np.savetxt(tmp, series, delimiter=",", header=header, comments="", fmt="%.6g")


def run_full(run: CaseRun, settings: RunSettings, lateral_flexible: bool = True,
             out_dir: Path | None = None) -> tuple[str, dict]:
    """One run of the full model (a worker): (its name, its summary entry: design, seed, operating case,
    panels (the maxima of full_model.panel_summary over the vertical confirmation's ranges), wall_s,
    timing_s, iterations per step, evaluation: full_evaluation.evaluate_full, the vertical confirmation's
    evaluation keys and the lateral ones); with out_dir its time series timeseries_<name>.csv, written whole."""
    s = run.settings(settings)
    profile = s.irregularity.realise(run.seed) if s.irregularity is not None else None
    t0 = time.perf_counter()
    with blas_threads(1):
        r = run_full_case(s.layout, run.case, s.speed_kmh, s.route, dt=s.dt, lead_start_m=s.lead_start_m,
                          lead_end_m=s.lead_end_m, lateral_flexible=lateral_flexible, direction=s.direction,
                          irregularity=profile)
    entry = {"design": run.case.name, "seed": run.seed,
             "operating": {"route": s.route, "direction": s.direction, "speed_kmh": s.speed_kmh},
             "wall_s": time.perf_counter() - t0, "timing_s": dict(r.timing),
             "iterations_per_step": float(r.iterations[1:].mean()) if len(r.t) > 1 else 0.0,
             "panels": panel_summary(r, summary_ranges(s.layout, s.direction))}
    t1 = time.perf_counter()
    entry["evaluation"] = evaluate_full(r, summary_ranges(s.layout, s.direction), s.vehicle, s.direction,
                                        s.evaluation)
    entry["timing_s"]["evaluation_s"] = time.perf_counter() - t1
    if out_dir is not None:
        w = r.wheels()
        _write_case_csv(out_dir / f"timeseries_{run.name}.csv",
                        np.column_stack([r.x_lead, w["Q_N"] / 1e3, w["Y_N"] / 1e3]))
    return run.name, entry


def _execute(todo: list[CaseRun], keys: dict, summary: dict, runs, settings: RunSettings, out: Path | None,
             n_jobs: int | None, lateral_flexible: bool, progress: bool) -> None:
    """The runs not yet done, in parallel (loky, one BLAS thread each); summary.json rewritten as each ends."""
    jobs = n_jobs or min(len(todo), 2, os.cpu_count() or 1)
    with parallel_config(backend="loky", inner_max_num_threads=1):
        results = Parallel(n_jobs=jobs, return_as="generator_unordered")(
            delayed(run_full)(r, settings, lateral_flexible, out) for r in todo)
        for name, entry in tqdm(results, total=len(todo), desc="full dynamics", disable=not progress):
            entry["key"] = keys[name]
            summary["cases"][name] = entry
            if out is not None:
                write_json_atomic(out / "summary.json", {"model": "full", **ordered_summary(summary, runs)})


def rank_panels(layout) -> tuple[str, ...]:
    """The panels the designs are ranked on: the turnout's (switch, closure, crossing) or, on a layout
    without panels (plain track), the whole 'turnout' range."""
    present = tuple(p for p in RANK_PANELS if p in layout.panel_ranges_m())
    return present or ("turnout",)


def confirm_full(designs, layout="cn18", speeds_kmh=(250.0,), route: str = "main", direction: str = "facing",
                 out_dir=None, n_jobs: int | None = None, dt: float = 1e-4, irregularity=None, seeds=1, *,
                 lateral_flexible: bool = True, lead_start_m: float | None = None,
                 lead_end_m: float | None = None, progress: bool = False, rank_by=DEFAULT_RANK_BY,
                 evaluation: str | Path | None = None, diverging_speed_kmh: float | None = None) -> dict:
    """Every design and 'uniform' on every seed in every operating case (speeds in km/h, direction 'facing',
    'trailing' or 'both'; route 'main', 'diverging' or 'both', the diverging route at diverging_speed_kmh,
    default its permitted speed in the track data, as the vertical confirmation) with the full model; the
    summary (and, with out_dir, its files):

        {"model": "full", "meta": {...}, "cases": {run: {"design", "seed", "operating", "wall_s", "timing_s",
         "iterations_per_step", "key", "panels": {panel: {"wheel_force_max_kN", ..., }},
         "evaluation": {panel: {"P1_kN", "P2_kN", "Q20_max_kN", ..., "derailment_coefficient_max", ...}}}},
         "reused": [...],
         "designs": {design: {"cases", "panels": {panel: {metric: {n, mean, std, p95, min, max}}}}},
         "maxima": (the same of the runs' "panels"), "ranking": {"criteria", "panels": {panel: {"order", "rows"}}},
         "operating_cases": {label: {"route", "direction", "speed_kmh", "lead_start_m", "lead_end_m", "tag",
                                     "cases", "designs", "maxima", "ranking"}}}

    "evaluation", "designs" and "ranking" are the vertical confirmation's (padopt.dynamics.evaluation on the
    full model's wheel forces, padopt.dynamics.full_evaluation) with the lateral quantities added
    (full_evaluation.LATERAL_METRICS; rankable); rank_by: metrics of full_evaluation.metric_names (default
    P2, then the weighted car-body vertical acceleration), ranked on the turnout's panels (rank_panels);
    evaluation: the evaluation data file (default padopt/data/evaluation/default.toml; its digest is in the
    key).

    Runs are named as the vertical confirmation's, <design>[_<label>][_s<seed>], and resumed by the same
    content key (padopt.workflows.confirm._case_key) with the model ('full') and its options (dt,
    lateral_flexible, contact parameters, tolerance) and the full model's data files in it. irregularity:
    as padopt.workflows.confirm.confirm (seed k is the same rail profile as the vertical model's seed k);
    lead_start_m, lead_end_m: the facing span of the leading wheelset (m; default the track data's)."""
    _, irr, seed_list = check_full_options(route, direction, irregularity, seeds)
    ev = load_evaluation(evaluation)
    rank_by = check_rank_by(rank_by, ev, full_metric_names(ev))
    base = load_layout(layout)  # a Layout is returned as is
    params = load_track_dynamics()
    # speeds, routes, directions, the diverging speed, dt and n_jobs as the vertical confirmation checks them
    ops = check_arguments(base, speeds_kmh, route, direction, diverging_speed_kmh, dt, n_jobs, params)
    settings = RunSettings(base, params, load_vehicle(SCHEDULE_VEHICLE), load_rail_geometry(DEFAULT_RAIL_GEOMETRY),
                           ops[0].route, ops[0].speed_kmh, dt, lead_start_m, lead_end_m, irr, ev, ops[0].direction)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        check_writable_folder(out)
    runs = case_runs(confirm_cases(designs, base), seed_list, ops)
    irregularity_files = check_irregularity(settings, seed_list, out or Path("."), ops)
    label = base.name if not isinstance(layout, (str, Path)) else str(layout)
    meta = _full_meta(label, settings, [s for s in seed_list if s is not None], lateral_flexible, rank_by)
    inputs = fingerprint([inputs_digest(base, SCHEDULE_VEHICLE, None, params.source), _full_inputs_digest(),
                           irr.describe() if irr is not None else None, ev.digest])
    keys = {r.name: case_key(r, meta, inputs, settings) for r in runs}
    summary = {"meta": meta, "cases": {}}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)  # only once every input has been read and checked
        for path, seed in zip(irregularity_files, seed_list):
            write_irregularity_csv(irr.realise(seed), path, *wheel_span(settings, ops))
        summary["cases"] = reusable_cases(out / "summary.json", keys)
    todo = [r for r in runs if r.name not in summary["cases"]]
    if todo:
        _execute(todo, keys, summary, runs, settings, out, n_jobs, lateral_flexible, progress)
    first = [r for r in runs if r.op == ops[0]]
    summary = {"model": "full", **ordered_summary(summary, runs), "reused": [r.name for r in runs if r not in todo]}
    summary["designs"] = design_statistics(summary["cases"], first)
    summary["maxima"] = design_statistics(summary["cases"], first, field="panels")
    summary["ranking"] = ranking(summary["cases"], first, rank_by, rank_panels(base))
    summary["operating_cases"] = by_operating_case(summary, runs, ops, settings, rank_by, rank_panels(settings.layout),
                                                  maxima=True)
    if out is not None:
        write_json_atomic(out / "summary.json", summary)
    return summary


FULL_COLUMNS = (("wheel force max (kN)", "wheel_force_max_kN", "{:.1f}"),
                ("wheel force min (kN)", "wheel_force_min_kN", "{:.1f}"),
                ("lateral force max (kN)", "lateral_force_max_kN", "{:.2f}"),
                ("Y/Q max", "derailment_coefficient_max", "{:.3f}"),
                ("wheelset lateral max (mm)", "wheelset_lateral_max_mm", "{:.2f}"),
                ("car-body lateral acc max (m/s2)", "carbody_lateral_acc_max_m_s2", "{:.3f}"))


def full_table(summary: dict) -> str:
    """The full model's per-panel maxima, one row per run and panel; with several seeds, per design the
    mean and standard deviation over its seeds."""
    width = max([22] + [len(n) for n in summary["cases"]])
    cols = " ".join(f"{label:>{max(len(label), 9)}s}" for label, _, _ in FULL_COLUMNS)
    lines = [f"{'case':{width}s} {'panel':10s} " + cols]
    for name, c in summary["cases"].items():
        for panel in _panels(c["panels"]):
            if panel in c["panels"]:
                p = c["panels"][panel]
                lines.append(f"{name:{width}s} {panel:10s} " + " ".join(
                    f"{fmt.format(p[key]):>{max(len(label), 9)}s}" for label, key, fmt in FULL_COLUMNS))
        lines.append(f"{name:{width}s} wall time {c['wall_s']:.1f} s")
    seeds = summary.get("meta", {}).get("seeds") or []
    if len(seeds) > 1:
        lines.append(f"over seeds {', '.join(map(str, seeds))} (mean ± standard deviation):")
        for design, d in summary.get("maxima", {}).items():
            for panel in _panels(d["panels"]):
                st = d["panels"].get(panel)
                if st:
                    lines.append(f"{design:{width}s} {panel:10s} " + " ".join(
                        f"{_mean_std(st[key], fmt):>{max(len(label), 9)}s}" for label, key, fmt in FULL_COLUMNS))
    m = summary.get("meta", {})
    irr = (m.get("irregularity") or {}).get("spectrum") or (m.get("irregularity") or {}).get("file") or "smooth rails"
    lines.append("(full model: 31-DOF CRH2, real profiles, FASTSIM; the track flexible vertically and laterally; "
                 f"{m.get('route', 'main')} route, {m.get('direction', 'facing')} first, {irr}; docs/full_dynamics.md)")
    return "\n".join(lines)


def _panels(panels: dict) -> tuple:
    """The turnout's panels, or 'all' on a track without them (plain track)."""
    names = tuple(p for p in ("switch", "closure", "crossing") if p in panels)
    return names or ("all",)


def _mean_std(st: dict, fmt: str) -> str:
    if st.get("mean") is None:
        return "-"
    return f"{fmt.format(st['mean'])}±{fmt.format(st['std'])}"
