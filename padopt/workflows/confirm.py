"""Confirm pad designs by vehicle-turnout dynamics: one run per design (and per irregularity seed, and per
operating case: speed, route, direction; padopt.dynamics.operating) plus the 'uniform' case, in parallel,
resumable, with summary.json (raw panel maxima, the evaluation of padopt.dynamics.evaluation per case, its
statistics over the seeds per design, and the ranking, per operating case), one time-series CSV per case and
figures laid out as the reference's Figures 9-11 (car-body acceleration, wheel-rail force, rail displacement
against distance, cases stacked).

The inputs (layout, track dynamics, car, rail geometry, design moduli) are read once here and handed to the
workers; the physics is padopt.dynamics. Units: SI inside; the files carry kN, mm and m/s^2 (named in the
keys and column headers).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed, parallel_config
from tqdm import tqdm

from padopt._version import __version__
from padopt.dynamics.cases import UNIFORM, Case, case_track, design_case
from padopt.dynamics.contact import TurnoutRailGeometry, load_rail_geometry, read_rail_geometry_file
from padopt.dynamics.coupled import run_span, simulate
from padopt.dynamics.evaluation import (
    EvaluationSettings,
    evaluate,
    load_evaluation,
    metric_names,
    rank_designs,
    seed_statistics,
)
from padopt.dynamics.integrator import blas_threads
from padopt.dynamics.irregularity import IrregularitySource, irregularity_source
from padopt.dynamics.operating import (
    OperatingCase,
    diverging_speed,
    operating_cases,
    parse_directions,
    parse_routes,
    parse_speeds,
)
from padopt.dynamics.results import SimulationResult
from padopt.dynamics.track import TrackDynamicsParameters, load_track_dynamics
from padopt.dynamics.vehicle import Vehicle, load_vehicle, vehicle_file
from padopt.errors import InputError
from padopt.io.atomic import check_writable_folder
from padopt.io.confirm_outputs import plot_cases, write_irregularity_csv, write_json_atomic, write_timeseries
from padopt.layout.load import load_layout
from padopt.layout.model import Layout

DEFAULT_RAIL_GEOMETRY = "cn18_rail_geometry"
DEFAULT_RANK_BY = ("P2_kN", "carbody_acc_weighted_max_m_s2")  # the crossing's P2, then the car body
RANK_PANELS = ("switch", "closure", "crossing")
MAX_SEEDS = 1000


@dataclass(frozen=True, eq=False)
class RunSettings:
    """What every case of a confirmation shares, loaded once: the base layout, the track dynamics, the car,
    the rail geometry, the route, the speed (km/h), the time step (s; None: the track data's), the span of
    the leading wheelset (m, facing; None: the track data's), the irregularity (None: smooth rails), the
    evaluation settings (None: the packaged file) and the direction of travel ('facing' / 'trailing'). An
    operating case sets route, speed and direction (CaseRun.settings)."""

    layout: Layout
    params: TrackDynamicsParameters
    vehicle: Vehicle
    geometry: TurnoutRailGeometry
    route: str
    speed_kmh: float
    dt: float | None = None
    lead_start_m: float | None = None
    lead_end_m: float | None = None
    irregularity: IrregularitySource | None = None
    evaluation: EvaluationSettings | None = None
    direction: str = "facing"


@dataclass(frozen=True, eq=False)
class CaseRun:
    """One run of a confirmation: a case (design) on the irregularity of `seed` (None: smooth rails or the
    measured profile) in an operating case (None: the settings' own). Named by the design, plus _<label> for
    every operating case but the first, plus _s<seed> for a seed."""

    case: Case
    seed: int | None = None
    op: OperatingCase | None = None

    @property
    def name(self) -> str:
        tag = f"_{self.op.tag}" if self.op is not None and self.op.tag else ""
        return f"{self.case.name}{tag}" + ("" if self.seed is None else f"_s{self.seed}")

    def settings(self, settings: RunSettings) -> RunSettings:
        """The shared settings with this run's route, speed and direction."""
        op = self.op
        return settings if op is None else replace(settings, route=op.route, speed_kmh=op.speed_kmh,
                                                   direction=op.direction)


def summary_ranges(layout, direction: str = "facing") -> dict[str, tuple[float, float]]:
    """x ranges of the leading wheelset (m) for the summary: the panels, the whole turnout and the 15 m of
    plain track before it in the direction of travel (the steady state the car enters from: in front of the
    turnout facing, behind its rear trailing)."""
    ranges = dict(layout.panel_ranges_m())
    ranges["turnout"] = (layout.turnout_front, layout.turnout_rear)
    ranges["plain_before"] = ((layout.turnout_front - 15.0, layout.turnout_front) if direction == "facing"
                              else (layout.turnout_rear, layout.turnout_rear + 15.0))
    return ranges


def fingerprint(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def inputs_digest(base: Layout, vehicle: str, geometry: str | None, params_source: str) -> str:
    """A digest of the contents of every input a run reads (layout, vehicle, rail geometry, track dynamics)
    and the padopt version, so that a resumed study re-runs a case whenever one of those files changed."""
    h = hashlib.sha1(__version__.encode())
    layout_file = Path(base.source) if base.source else None
    has_file = layout_file is not None and layout_file.is_file()
    h.update(layout_file.read_bytes() if has_file else repr(base).encode())
    h.update(vehicle_file(vehicle).read_bytes())
    h.update(read_rail_geometry_file(geometry or DEFAULT_RAIL_GEOMETRY)[1])
    h.update(Path(params_source).read_bytes())
    return h.hexdigest()[:16]


# ----------------------------------------------------------------------------------------------------------
# One case (a worker)
# ----------------------------------------------------------------------------------------------------------
def run_case(case: Case, settings: RunSettings, seed: int | None = None) -> tuple[SimulationResult, dict]:
    """One simulation: build the case's track, run the car on the irregularity of `seed`; (the result, its
    summary entry: design, seed, panels (raw maxima), evaluation, wall_s (s, track and run), timing_s,
    stats)."""
    with blas_threads(1):
        t0 = time.perf_counter()
        track = case_track(case, settings.layout, settings.route, settings.params)
        profile = settings.irregularity.realise(seed) if settings.irregularity is not None else None
        t_track = time.perf_counter() - t0
        result = simulate(track, route=settings.route, speed_kmh=settings.speed_kmh, vehicle=settings.vehicle,
                          geometry=settings.geometry, dt=settings.dt, lead_start_m=settings.lead_start_m,
                          lead_end_m=settings.lead_end_m, irregularity=profile, direction=settings.direction)
        t_eval = time.perf_counter()
        ranges = summary_ranges(track.layout, settings.direction)
        evaluation = evaluate(result, ranges, settings.evaluation)
        wall = time.perf_counter() - t0
    entry = {"design": case.name, "seed": seed,
             "operating": {"route": settings.route, "direction": settings.direction, "speed_kmh": settings.speed_kmh},
             "wall_s": wall,
             "timing_s": {"track_assembly_s": t_track, **result.timing, "evaluation_s": wall - (t_eval - t0)},
             "stats": result.stats, "panels": result.panel_summary(ranges), "evaluation": evaluation}
    return result, entry


def _run_and_write(run: CaseRun, settings: RunSettings, out_dir: Path, csv_every: int) -> tuple[str, dict]:
    result, entry = run_case(run.case, run.settings(settings), run.seed)
    write_timeseries(result, out_dir / f"timeseries_{run.name}.csv", every=csv_every)
    return run.name, entry


# ----------------------------------------------------------------------------------------------------------
# The study
# ----------------------------------------------------------------------------------------------------------
def confirm_cases(designs, base: Layout) -> list[Case]:
    """'uniform' first, then one case per design (its moduli resolved once); names must be unique."""
    cases = [Case(UNIFORM)]
    for d in designs:
        case = design_case(d, base)
        if case.name == UNIFORM or any(c.name == case.name for c in cases):
            raise InputError(f"design name '{case.name}' used twice (or reserved)")
        cases.append(case)
    return cases


def case_runs(cases: list[Case], seeds: list[int | None], ops=(None,)) -> list[CaseRun]:
    """Every case on every seed in every operating case: operating-case-major, then seed-major per design
    (uniform first)."""
    return [CaseRun(c, s, op) for op in ops for c in cases for s in seeds]


# the set-up entries of meta that an operating case sets: the key takes the run's own instead
_OPERATING_META = ("seeds", "rank_by", "route", "speed_kmh", "direction", "lead_start_m", "lead_end_m")


def _operating_key(op: OperatingCase | None, settings: RunSettings) -> dict:
    """What of an operating case enters the resume key: route, direction, speed (km/h) and the facing span
    of the leading wheelset (m)."""
    p = settings.params
    route, direction, speed = ((settings.route, settings.direction, settings.speed_kmh) if op is None
                               else (op.route, op.direction, op.speed_kmh))
    return {"route": route, "direction": direction, "speed_kmh": speed,
            "lead_start_m": p.lead_start_m if settings.lead_start_m is None else settings.lead_start_m,
            "lead_end_m": p.lead_end_m if settings.lead_end_m is None else settings.lead_end_m}


def case_key(run: CaseRun, meta: dict, inputs: str, settings: RunSettings | None = None) -> str:
    """The resume key of a run: the set-up (meta without the list of seeds, the ranking and the operating
    entries), its operating case (route, direction, speed, span), its plate moduli (rounded to 1e-3 N/m per
    m), its seed and the inputs' digest (files, irregularity, evaluation)."""
    case = run.case
    design = "uniform" if case.name == UNIFORM else case.moduli.round(3).tolist()
    if case.dynamic_ratios is not None and not np.all(np.isnan(case.dynamic_ratios)):
        design = {"moduli": design, "dynamic_ratios": np.nan_to_num(case.dynamic_ratios, nan=0.0).round(6).tolist()}
    setup = {k: v for k, v in meta.items() if k not in _OPERATING_META}
    operating = _operating_key(run.op, settings) if settings is not None else None
    return fingerprint({"meta": setup, "operating": operating, "design": design, "inputs": inputs,
                         "seed": run.seed})


def reusable_cases(summary_path: Path, keys: dict[str, str]) -> dict:
    """The cases of an earlier summary in the same folder with the same key and their time series present;
    a case found under another name (an operating case listed in another order) is taken over with a copy of
    its time series."""
    if not summary_path.exists():
        return {}
    try:
        old = json.loads(summary_path.read_text()).get("cases", {})
        by_key = {e.get("key"): n for n, e in old.items() if isinstance(e, dict)}
    except (json.JSONDecodeError, AttributeError):
        return {}
    folder, out = summary_path.parent, {}
    for name, key in keys.items():
        found = name if old.get(name, {}).get("key") == key else by_key.get(key)
        if found is None or not (folder / f"timeseries_{found}.csv").exists():
            continue
        if found != name:
            shutil.copyfile(folder / f"timeseries_{found}.csv", folder / f"timeseries_{name}.csv")
        out[name] = old[found]
    return out


def ordered_summary(summary: dict, runs) -> dict:
    return {"meta": summary["meta"],
            "cases": {r.name: summary["cases"][r.name] for r in runs if r.name in summary["cases"]}}


def _numeric(entry: dict) -> dict:
    return {k: v for k, v in entry.items() if isinstance(v, int | float) and not isinstance(v, bool)}


def design_statistics(cases: dict, runs: list[CaseRun], field: str = "evaluation") -> dict:
    """Per design and panel, seed_statistics (n, mean, std, p95, min, max) of every metric of each run's
    `field` ({panel: {metric: value}}; the evaluation, or the full model's panel maxima) over the design's
    runs; the runs' names."""
    out = {}
    for run in runs:
        d = out.setdefault(run.case.name, {"cases": [], "panels": {}})
        d["cases"].append(run.name)
    for d in out.values():
        entries = [cases[n][field] for n in d["cases"] if n in cases]
        for panel in entries[0] if entries else {}:
            metrics = _numeric(entries[0][panel]) | {k: None for e in entries for k in _numeric(e.get(panel, {}))}
            d["panels"][panel] = {k: seed_statistics([e.get(panel, {}).get(k) for e in entries]) for k in metrics}
    return out


def ranking(cases: dict, runs: list[CaseRun], criteria: tuple[str, ...], panels=RANK_PANELS) -> dict:
    """Per panel, the designs (not 'uniform') ranked by `criteria` over their seeds (evaluation.rank_designs)."""
    out = {"criteria": list(criteria), "panels": {}}
    for panel in panels:
        values: dict[str, dict] = {}
        for run in runs:
            if run.case.name == UNIFORM or run.name not in cases:
                continue
            e = cases[run.name]["evaluation"].get(panel)
            if e is not None:
                values.setdefault(run.case.name, {})[run.seed if run.seed is not None else 0] = e
        if values:
            out["panels"][panel] = rank_designs(values, criteria)
    return out


def _meta(layout_label: str, settings: RunSettings, vehicle: str, geometry: str | None, seeds: list,
          rank_by: tuple[str, ...]) -> dict:
    """The summary's meta: the set-up of the first operating case (route, speed, direction, the facing span
    of the leading wheelset) and what every case shares."""
    p = settings.params
    irr = settings.irregularity
    return {"layout": layout_label, "route": settings.route, "speed_kmh": settings.speed_kmh,
            "direction": settings.direction, "vehicle": vehicle,
            "rail_geometry": geometry or DEFAULT_RAIL_GEOMETRY, "track_dynamics": p.source,
            "time_step_s": settings.dt or p.time_step_s,
            "lead_start_m": p.lead_start_m if settings.lead_start_m is None else settings.lead_start_m,
            "lead_end_m": p.lead_end_m if settings.lead_end_m is None else settings.lead_end_m,
            "x_measure": "position of the leading wheelset from the turnout front (m)",
            "wheel": "right wheel of the leading wheelset (switch-rail side); other_side_*: its left wheel",
            "evaluation_wheels": "evaluation: the four right (switch-rail side) wheels, each while it is in the "
                                 "panel; other_side_*: the left wheels; car body by the leading wheelset's x",
            "irregularity": irr.describe() if irr is not None else None, "seeds": seeds,
            "evaluation_file": settings.evaluation.source, "rank_by": list(rank_by)}


def seed_numbers(seeds, irregularity: IrregularitySource | None) -> list[int | None]:
    """seeds (a count N: 1..N, or a list of whole numbers >= 0) for a spectrum; [None] otherwise (1 only)."""
    if isinstance(seeds, bool) or not isinstance(seeds, int | list | tuple):
        raise InputError(f"must be a whole number or a list of them, got {seeds!r}", entry="seeds")
    values = list(range(1, seeds + 1)) if isinstance(seeds, int) else list(seeds)
    if isinstance(seeds, int) and not 1 <= seeds <= MAX_SEEDS:
        raise InputError(f"must lie in 1..{MAX_SEEDS}, got {seeds}", entry="seeds")
    if not values or any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in values) \
            or len(set(values)) != len(values):
        raise InputError(f"must be distinct whole numbers >= 0, got {seeds!r}", entry="seeds")
    if irregularity is None or not irregularity.is_random:
        if values != [1]:
            raise InputError("seeds need an irregularity generated from a spectrum (--irregularity SPECTRUM)",
                             entry="seeds")
        return [None]
    return values


def check_rank_by(rank_by, settings: EvaluationSettings, names: list[str] | None = None) -> tuple[str, ...]:
    """rank_by (a metric name or several) checked against `names` (default: the metrics evaluate() reports
    under `settings`); InputError naming rank_by otherwise."""
    names = metric_names(settings) if names is None else names
    rank_by = tuple([rank_by] if isinstance(rank_by, str) else rank_by)
    bad = [c for c in rank_by if c not in names]
    if not rank_by or bad:
        raise InputError(f"unknown metric {', '.join(bad) or '(none)'}; one of {', '.join(names)}", entry="rank_by")
    return rank_by


def check_arguments(layout, speed_kmh, route, direction, diverging_speed_kmh, dt: float | None,
                    n_jobs: int | None, params) -> tuple[OperatingCase, ...]:
    """The run's arguments, before any work: speeds in (0, 400] km/h (one, a list or '200,250'), a route of
    the layout or 'both', a direction ('facing', 'trailing', 'both'), the diverging route's speed (given or
    the track data's), dt in (0, 1 ms] s, n_jobs >= 1; InputError naming the argument otherwise. Returns the
    operating cases."""
    speeds = parse_speeds(speed_kmh)
    routes = parse_routes(route, layout.routes, layout.name)
    directions = parse_directions(direction)
    div = diverging_speed(diverging_speed_kmh, params) if "diverging" in routes else None
    if dt is not None and not (isinstance(dt, int | float) and math.isfinite(dt) and 0 < dt <= 1e-3):
        raise InputError(f"must lie in (0, 0.001] s, got {dt!r}", entry="dt")
    if n_jobs is not None and not (isinstance(n_jobs, int) and n_jobs >= 1):
        raise InputError(f"must be a whole number >= 1, got {n_jobs!r}", entry="n_jobs")
    return operating_cases(routes, directions, speeds, div)


def wheel_span(settings: RunSettings, ops=(None,)) -> tuple[float, float]:
    """x range (m) the wheels cover in the runs of the operating cases `ops`: from the rear wheelset's
    furthest position to the leading wheelset's, whichever the direction."""
    p = settings.params
    start = p.lead_start_m if settings.lead_start_m is None else settings.lead_start_m
    end = p.lead_end_m if settings.lead_end_m is None else settings.lead_end_m
    offs = settings.vehicle.wheel_offsets_m()
    behind = float((offs - offs[0]).min())  # <= 0: the rear wheelset's distance behind the leading one
    lo, hi = math.inf, -math.inf
    for op in ops:
        direction = settings.direction if op is None else op.direction
        x0, x1 = run_span(settings.layout, direction, start, end)
        sign = 1.0 if direction == "facing" else -1.0
        xs = (x0, x1, x0 + sign * behind, x1 + sign * behind)
        lo, hi = min(lo, *xs), max(hi, *xs)
    return lo, hi


def check_irregularity(settings: RunSettings, seeds: list[int | None], out: Path, ops=(None,)) -> list[Path]:
    """Before any run: the irregularity covers the wheels' span (realised for the first seed); the files
    irregularity_s<seed>.csv to write (the generated profile of each seed, the same for every design)."""
    irr = settings.irregularity
    if irr is None:
        return []
    x0, x1 = wheel_span(settings, ops)
    irr.realise(seeds[0]).at("left", np.array([x0, x1]))
    return [out / f"irregularity_s{s}.csv" for s in seeds] if irr.is_random else []


def by_operating_case(summary: dict, runs: list[CaseRun], ops, settings: RunSettings, rank_by,
                      panels=RANK_PANELS, maxima: bool = False) -> dict:
    """Per operating case (by label): its route, direction, speed (km/h), where the leading wheelset starts
    and ends (m, in the direction of travel), its runs, the design statistics and the ranking on `panels`;
    with maxima (the full model) also the statistics of every panel maximum ("maxima")."""
    p = settings.params
    start = p.lead_start_m if settings.lead_start_m is None else settings.lead_start_m
    end = p.lead_end_m if settings.lead_end_m is None else settings.lead_end_m
    out = {}
    for op in ops:
        mine = [r for r in runs if r.op == op]
        x0, x1 = run_span(settings.layout, op.direction, start, end)
        out[op.label] = {"route": op.route, "direction": op.direction, "speed_kmh": op.speed_kmh,
                         "lead_start_m": x0, "lead_end_m": x1, "tag": op.tag,
                         "cases": [r.name for r in mine if r.name in summary["cases"]],
                         "designs": design_statistics(summary["cases"], mine),
                         **({"maxima": design_statistics(summary["cases"], mine, field="panels")} if maxima else {}),
                         "ranking": ranking(summary["cases"], mine, rank_by, panels)}
    return out


def _execute(todo: list[CaseRun], keys: dict, summary: dict, runs, settings: RunSettings, out: Path,
             n_jobs: int | None, csv_every: int, progress: bool) -> None:
    """Run the cases not yet done in parallel (loky, one BLAS thread each); each is written as it finishes."""
    jobs = n_jobs or min(len(todo), os.cpu_count() or 1)
    summary_path = out / "summary.json"
    with parallel_config(backend="loky", inner_max_num_threads=1):
        runner = Parallel(n_jobs=jobs, return_as="generator_unordered")
        results = runner(delayed(_run_and_write)(r, settings, out, csv_every) for r in todo)
        for name, entry in tqdm(results, total=len(todo), desc="dynamics", disable=not progress):
            entry["key"] = keys[name]
            summary["cases"][name] = entry
            write_json_atomic(summary_path, ordered_summary(summary, runs))


def _default_folder(base: Layout, route, speeds, direction) -> Path:
    """dynamics_<layout>_<route>_<speeds>kmh[_<direction>] (the speeds joined by '-')."""
    tail = "" if direction == "facing" else f"_{direction}"
    return Path(f"dynamics_{base.name}_{route}_{'-'.join(f'{v:g}' for v in speeds)}kmh{tail}")


def _write_figures(out: Path, runs: list[CaseRun], ops, seed, base: Layout) -> None:
    """The three figures of each operating case (its runs on the first seed): the first case's under the
    plain names, every other's with _<label>."""
    for op in ops:
        names = [r.name for r in runs if r.op == op and r.seed == seed]
        plot_cases(out, names, base, route=op.route, speed_kmh=op.speed_kmh, direction=op.direction,
                   suffix=f"_{op.tag}" if op.tag else "")


def confirm(designs=("original", "table2"), layout="cn18", speed_kmh=250.0, route: str = "main",
            out_dir: str | Path | None = None, n_jobs: int | None = None, *, dt: float | None = None,
            vehicle: str = "crh2", geometry: str | None = None, params: str | None = None,
            lead_start_m: float | None = None, lead_end_m: float | None = None, figures: bool = True,
            progress: bool = True, csv_every: int = 1, irregularity=None, seeds=1,
            rank_by=DEFAULT_RANK_BY, evaluation: str | Path | None = None, direction: str = "facing",
            diverging_speed_kmh: float | None = None) -> dict:
    """Run the dynamic confirmation of `designs` (each None / "original" / "table2" / a design file) and the
    'uniform' case on `layout` in every operating case; returns the summary dict (also written to
    out_dir/summary.json):

        {"meta": {...}, "cases": {case: {"design", "seed", "operating", "wall_s", "timing_s", "stats", "key",
                                        "panels": {panel: {"carbody_acc_max_m_s2", "wheel_force_max_kN",
                                                           "wheel_force_min_kN", "unloading_rate_max",
                                                           "rail_displacement_max_mm", "other_side_...",
                                                           ...}},
                                        "evaluation": {panel: {"P1_kN", "P2_kN", "Q20_max_kN", ...}}}},
         "reused": [...], "designs": {design: {"cases", "panels": {panel: {metric: {n, mean, std, p95,
         min, max}}}}}, "ranking": {"criteria", "panels": {panel: {"order", "rows"}}},
         "operating_cases": {label: {"route", "direction", "speed_kmh", "lead_start_m", "lead_end_m", "tag",
                                     "cases", "designs", "ranking"}}}

    Operating cases (padopt.dynamics.operating): speed_kmh one speed or several (a list, or '200,250,300');
    route a route of the layout or 'both' (main and diverging); direction 'facing' (front to rear), 'trailing'
    (rear to front; the run is the mirror image of the facing one about the turnout's centre) or 'both'. The
    diverging route runs at diverging_speed_kmh (default: its permitted speed in the track data, assumption
    R1), every other route at each speed. Every (design, seed, operating case) is a run; the first operating
    case's runs keep the plain names and fill "meta", "designs" and "ranking" as before, every other's are
    named <design>_<label>[_s<seed>] with label route_direction_<speed>kmh; "operating_cases" holds each
    case's statistics and ranking.

    irregularity: None (smooth rails), a spectrum name of padopt/data/irregularity/spectra.toml with an
    optional band ('german_low', 'german_low:1-120'), or a measured profile CSV (x_m,left_mm,right_mm, positive
    down); seeds: with a spectrum, a count N (seeds 1..N) or a list; each (design, seed) is a case named
    <design>_s<seed>, every design on the same irregularity per seed. rank_by: the evaluation metrics that rank
    the designs per panel (default the P2, then the weighted car-body acceleration); evaluation: the
    evaluation data file (default padopt/data/evaluation/default.toml). lead_start_m, lead_end_m: the facing
    span of the leading wheelset (m; default the track data's).

    Panels of "panels" are attributed by the x of the leading wheelset (its right wheel; see the meta). Cases
    whose results exist in out_dir with the same set-up are skipped (resume by content: set-up, operating
    case, moduli, seed, input files); finished cases are written as they come. n_jobs: parallel processes
    (default: one per case, at most the CPU count); each worker runs BLAS single-threaded. "reused" lists the
    cases this run took from an earlier run's summary."""
    base = load_layout(layout)
    track_params = load_track_dynamics(params)
    ops = check_arguments(base, speed_kmh, route, direction, diverging_speed_kmh, dt, n_jobs, track_params)
    layout_label = base.name if not isinstance(layout, (str, Path)) else str(layout)
    out = Path(out_dir) if out_dir is not None else _default_folder(base, route, parse_speeds(speed_kmh), direction)
    check_writable_folder(out)
    irr, ev = irregularity_source(irregularity), load_evaluation(evaluation)
    settings = RunSettings(base, track_params, load_vehicle(vehicle),
                           load_rail_geometry(geometry or DEFAULT_RAIL_GEOMETRY), ops[0].route, ops[0].speed_kmh,
                           dt, lead_start_m, lead_end_m, irr, ev, ops[0].direction)
    seed_list, rank_by = seed_numbers(seeds, irr), check_rank_by(rank_by, ev)
    meta = _meta(layout_label, settings, vehicle, geometry, [s for s in seed_list if s is not None], rank_by)
    inputs = fingerprint([inputs_digest(base, vehicle, geometry, track_params.source), ev.digest,
                           irr.describe() if irr is not None else None])
    runs = case_runs(confirm_cases(designs, base), seed_list, ops)
    irregularity_files = check_irregularity(settings, seed_list, out, ops)
    out.mkdir(parents=True, exist_ok=True)  # only once every input has been read and checked
    for path, seed in zip(irregularity_files, seed_list):
        write_irregularity_csv(irr.realise(seed), path, *wheel_span(settings, ops))
    keys = {r.name: case_key(r, meta, inputs, settings) for r in runs}
    summary = {"meta": meta, "cases": reusable_cases(out / "summary.json", keys)}
    todo = [r for r in runs if r.name not in summary["cases"]]
    if todo:
        _execute(todo, keys, summary, runs, settings, out, n_jobs, csv_every, progress)
    first = [r for r in runs if r.op == ops[0]]
    summary = {**ordered_summary(summary, runs), "reused": [r.name for r in runs if r not in todo]}
    summary["designs"] = design_statistics(summary["cases"], first)
    summary["ranking"] = ranking(summary["cases"], first, rank_by)
    summary["operating_cases"] = by_operating_case(summary, runs, ops, settings, rank_by)
    write_json_atomic(out / "summary.json", summary)
    if figures:
        _write_figures(out, runs, ops, seed_list[0], base)
    return summary
