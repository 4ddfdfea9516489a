"""The padopt command line. Bad input prints one clear error (file, entry, what is wrong) and exits 2.

kN/mm and (kN/mm)/m at this edge only; everything below works in SI.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from padopt._version import __version__
from padopt.errors import InputError


# ---- helpers ----------------------------------------------------------------------------------------
def _out_dir(path: str) -> Path:
    """An output folder, checked before any work starts: it, or the parent it would be made in, takes files."""
    from padopt.io.atomic import check_writable_folder

    check_writable_folder(path)
    return Path(path)


def _writable(path: str | None) -> Path | None:
    """An output file, checked before any work starts (its folder exists and takes files); None passes."""
    from padopt.io.atomic import check_writable_file

    return None if path is None else check_writable_file(path)


def _resolve_layout(args) -> None:
    """One layout from the positional LAYOUT or --layout (the same thing; default cn18) into args.layout."""
    if not hasattr(args, "layout"):
        return
    positional = getattr(args, "layout_positional", None)
    if positional is not None and args.layout is not None and positional != args.layout:
        raise InputError(f"two layouts given ({positional} and --layout {args.layout}); give one", entry="--layout")
    args.layout = positional or args.layout or "cn18"


def _design(name_or_file, args):
    """The design named on the command line; with --any-layout, its layout record is cleared (the engineer
    applies it to another layout on purpose)."""
    from padopt.design.model import for_any_layout, load_design

    if name_or_file is None:
        return None
    design = load_design(name_or_file)
    return for_any_layout(design) if getattr(args, "any_layout", False) else design


def _ranged(kind, lo: float, hi: float, *, lo_open: bool = False, unit: str = ""):
    """An argparse type: a finite number of `kind` within [lo, hi] ((lo, hi] with lo_open), checked before
    any work starts; argparse prints the option's name and exits 2."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        below = value <= lo if lo_open else value < lo
        if not math.isfinite(value) or below or value > hi:
            span = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"must lie in {span}{' ' + unit if unit else ''}, got {text}")
        return value
    return parse


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=2))


# ---- layout -----------------------------------------------------------------------------------------
def _wrote(args, *paths) -> None:
    """The files a command wrote: one line, or {"wrote": [...]} with --json."""
    names = [str(p) for p in paths]
    if args.json:
        _print_json({"wrote": names})
    else:
        print("wrote " + " and ".join(names))


def cmd_layout_export(args) -> int:
    from padopt.layout.export import export_layout

    _wrote(args, export_layout(args.layout, _writable(args.out)))
    return 0


def cmd_layout_check(args) -> int:
    from padopt.fe.reduced import ReducedModel
    from padopt.layout.load import load_layout

    lay = load_layout(args.layout)
    ReducedModel(lay)  # every rail supported, every sleeper chain restrained
    counts = {"sleepers": len(lay.sleepers), "rails": len(lay.rails), "plates": len(lay.plates),
              "spacer_blocks": len(lay.spacer_blocks)}
    if args.json:
        _print_json({"layout": args.layout, "name": lay.name, "ok": True, **counts})
    else:
        listed = ", ".join(f"{n} {kind.replace('_', ' ')}" for kind, n in counts.items())
        print(f"{args.layout}: ok ({listed})")
    return 0


def cmd_layout_show(args) -> int:
    from padopt.io.layout_report import format_summary, layout_summary
    from padopt.layout.load import load_layout

    lay = load_layout(args.layout)
    if args.json:
        _print_json(layout_summary(lay))
    else:
        print(format_summary(lay))
    return 0


def cmd_layout_plot(args) -> int:
    from padopt.io.plan import plot_plan
    from padopt.layout.load import load_layout

    out = _writable(args.out)
    _wrote(args, plot_plan(load_layout(args.layout), out))
    return 0


# ---- profiles ---------------------------------------------------------------------------------------
def cmd_profiles_conicity(args) -> int:
    from padopt.dynamics.conicity import conicity
    from padopt.io.conicity_report import conicity_json, conicity_text, plot_delta_r

    plot = _writable(args.plot)
    c = conicity(args.wheel, args.rail, amplitude_m=args.amplitude_mm * 1e-3, gauge_m=args.gauge_mm * 1e-3,
                 back_to_back_m=args.back_to_back_mm * 1e-3, inclination=1.0 / args.cant)
    wrote = [str(plot_delta_r(c, plot))] if plot is not None else []
    if args.json:
        _print_json({**conicity_json(c), "wrote": wrote})
    else:
        print(conicity_text(c))
        if wrote:
            print("wrote " + wrote[0])
    return 0


# ---- stiffness --------------------------------------------------------------------------------------
def cmd_stiffness(args) -> int:
    from padopt.design.evaluate import evaluate, evaluator
    from padopt.design.metrics import profile_metrics
    from padopt.io.figures import plot_profiles
    from padopt.io.profile_csv import write_profile_csv
    from padopt.io.progress import ProgressLine

    csv_out, plot_out = _writable(args.out), _writable(args.plot)
    design = _design(args.design, args)
    progress = ProgressLine() if args.fidelity == "full" and not args.quiet else None
    prof = evaluate(args.layout, design, fidelity=args.fidelity, progress=progress)
    if progress is not None:
        progress.end()
    if csv_out:
        write_profile_csv(prof, csv_out)
    lay = evaluator(args.layout).layout
    if plot_out:
        plot_profiles({str(args.design or "layout pads"): prof}, plot_out, layout=lay, class_design=design)
    metrics = profile_metrics(prof, lay)
    if args.json:
        _print_json(metrics)
        return 0
    print(f"layout {lay.name}, design {args.design or 'the layout pads'}, {args.fidelity} model; "
          f"stiffness in kN/mm, deviation = stiffness / ordinary track - 1 (the layout's own approach track)")
    print(f"{'route':10s} {'rail':6s} {'min':>8s} {'max':>8s} {'max/min':>8s} {'ordinary':>9s} {'max |deviation|':>16s}")
    for route in prof.routes:
        entry = metrics[route]
        for side in ("stock", "inner"):
            e = entry[side]
            print(f"{route:10s} {side:6s} {e['min_kN_per_mm']:8.2f} {e['max_kN_per_mm']:8.2f} "
                  f"{e['variation_ratio']:8.3f} {e['plain_reference_kN_per_mm']:9.2f} "
                  f"{e['max_deviation_from_plain_pct']:14.2f} %")
        print(f"{route:10s} max inner/stock stiffness ratio {entry['max_inner_to_stock']:.3f}")
    return 0


def cmd_calibrate(args) -> int:
    from padopt.calibrate.fit import calibrate
    from padopt.calibrate.parameters import PARAMETERS
    from padopt.calibrate.targets import read_target_sets
    from padopt.io.calibration_report import calibration_report, calibration_summary, report_paths, \
        write_calibration_report
    from padopt.layout.export import write_layout
    from padopt.layout.load import load_layout, resolve

    names = tuple(args.parameters or PARAMETERS)
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise InputError(f"unknown calibration parameter '{unknown[0]}' (one of {', '.join(PARAMETERS)})",
                         entry="--parameters")
    lay = load_layout(args.layout)
    src = resolve(args.layout)
    out = str(src) if args.in_place else (args.out or f"{Path(str(src)).stem}_calibrated.toml")
    for path in (out, *report_paths(out)):
        _writable(str(path))
    targets = read_target_sets(args.target)
    result = calibrate(lay, targets, names=names)
    report = calibration_report(result, args.target, lay.name)
    fitted = ", ".join(f"{k} = {v:.4g}" for k, v in result.parameters.items())
    provenance = (f"calibrated by `padopt calibrate` against {', '.join(Path(t).name for t in args.target)}: {fitted}; "
                  f"rms {result.rms_before_pct:.2f} % -> {result.rms_after_pct:.2f} % over the fitted targets")
    write_layout(result.layout, Path(out), header=f"padopt layout '{lay.name}'\n{provenance}")
    js, md = write_calibration_report(report, out)
    if args.json:
        _print_json({**report, "wrote": [out, str(js), str(md)]})
        return 0
    print(calibration_summary(report))
    print(f"wrote {out}, {js} and {md}")
    return 0


# ---- designs ----------------------------------------------------------------------------------------
def cmd_compare(args) -> int:
    from padopt.design.evaluate import evaluator
    from padopt.design.metrics import design_metrics
    from padopt.design.model import plate_moduli
    from padopt.io.figures import plot_profiles
    from padopt.io.reports import metrics_table

    plot_out = _writable(args.plot)
    designs = [_design(d, args) for d in args.designs]
    ev = evaluator(args.layout)
    metrics = {}
    profiles = {}
    for d, design in zip(args.designs, designs):
        name = design.name if design.name not in metrics else f"{design.name} ({d})"
        metrics[name] = design_metrics(ev.layout, design, evaluator=ev)
        profiles[name] = ev.profile(plate_moduli(design, ev.layout))
    if plot_out:
        classes = next((d for d in reversed(designs) if d.classes), None)  # the class strip: the last graded design
        plot_profiles(profiles, plot_out, layout=ev.layout, class_design=classes)
    if args.json:
        _print_json(metrics)
    else:
        print(metrics_table(metrics))
    return 0


def cmd_export(args) -> int:
    from padopt.design.schedule import load_schedule_settings
    from padopt.io.pad_table import csv_paths, export_pad_table
    from padopt.layout.load import load_layout

    out = _writable(args.out)
    paths = csv_paths(out) if args.format == "csv" else [out]
    for path in paths:
        _writable(str(path))
    settings = load_schedule_settings(args.schedule)
    lay = load_layout(args.layout)  # the pad table's plate_moduli checks the design's layout record
    export_pad_table(_design(args.design, args), lay, args.format, out, settings)
    _wrote(args, *paths)
    return 0


def cmd_reproduce(args) -> int:
    from padopt.io.reports import metrics_table
    from padopt.workflows.reproduce import reproduce_table2

    out = _out_dir(args.out)
    summary = reproduce_table2(args.layout, out)
    if args.json:
        _print_json({**summary, "wrote": str(out)})
        return 0
    print(metrics_table(summary))
    print(f"wrote {out}/summary.json, {out}/stiffness.csv and figures")
    return 0


def cmd_optimise(args) -> int:
    from padopt.io.reports import format_study
    from padopt.io.progress import ProgressLine
    from padopt.optimise.problem import Settings
    from padopt.workflows.optimise import optimise_to_folder

    from padopt.workflows.optimise import robust_request

    settings = Settings(band=args.band, ratio_max=args.ratio_max, max_classes=args.max_classes,
                        grid_step=args.grid, min_run=args.min_run, objective=args.objective,
                        continuous_variables=args.continuous_variables)
    robust = None if args.robust is None else robust_request(args.robust, args.layout, args.robust_train,
                                                             args.robust_check, args.robust_quantile)
    out = _out_dir(args.out)
    progress = None if args.quiet else ProgressLine()
    study = optimise_to_folder(args.layout, args.method, settings, out, full_check=not args.no_full_check,
                               global_search=args.global_search, progress=progress, relax=not args.no_relax,
                               robust=robust)
    if progress is not None:
        progress.end()
    if args.json:
        _print_json({**study.summary, "wrote": str(out)})
    else:
        print(format_study(study.summary, str(out)))
    return 0


def _speed_list(text: str) -> tuple[float, ...]:
    """An argparse type: one speed or a comma-separated list (km/h), each in (0, 400], none twice."""
    from padopt.dynamics.operating import parse_speeds

    try:
        return parse_speeds(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.reason) from None


RANK_BY_DEFAULT = "P2_kN,carbody_acc_weighted_max_m_s2"
CONFIRM_OPTIONS = {"speed_kmh": "--speed", "route": "--route", "direction": "--direction",
                   "diverging_speed_kmh": "--diverging-speed", "n_jobs": "--jobs", "dt": "--dt", "seeds": "--seeds",
                   "rank_by": "--rank-by"}


def cmd_confirm(args) -> int:
    from padopt.io.reports import confirm_table
    from padopt.workflows.confirm import confirm

    out = _out_dir(args.out) if args.out else None  # created by confirm once its inputs are checked
    designs = [_design(d, args) for d in args.designs] if args.any_layout else args.designs
    from padopt.io.confirm_report import ranking_table

    rank_by = tuple(s.strip() for s in args.rank_by.split(",") if s.strip())
    if args.model == "full":
        return _confirm_full(args, designs, out, rank_by)
    try:
        summary = confirm(designs, layout=args.layout, speed_kmh=list(args.speed), route=args.route,
                          direction=args.direction, diverging_speed_kmh=args.diverging_speed, out_dir=out,
                          n_jobs=args.jobs, dt=args.dt, progress=not args.quiet, irregularity=args.irregularity,
                          seeds=args.seeds, rank_by=rank_by, evaluation=args.evaluation)
    except InputError as exc:  # name the command-line option, not the Python argument
        if exc.entry in CONFIRM_OPTIONS and not exc.source:
            raise InputError(exc.reason, entry=CONFIRM_OPTIONS[exc.entry]) from None
        raise
    if args.json:
        _print_json(summary)
        return 0
    if summary["reused"]:
        print(f"reused from an earlier run: {', '.join(summary['reused'])} (same inputs and padopt version)")
    seeds = summary.get("meta", {}).get("seeds") or [None]
    first = {k: v for k, v in summary["cases"].items() if v.get("seed") in (None, seeds[0])}
    print(confirm_table({**summary, "cases": first}))
    if summary.get("ranking"):
        print()
        print(ranking_table(summary))
    return 0


def _confirm_full(args, designs, out, rank_by) -> int:
    """`padopt confirm --model full`: the designs with the full vehicle-turnout model, evaluated and ranked
    as the vertical model's (plus the lateral quantities)."""
    from padopt.io.confirm_report import ranking_table
    from padopt.workflows.confirm_full import confirm_full, full_table

    dt = args.dt if args.dt is not None else 1e-4
    try:
        summary = confirm_full(designs, layout=args.layout, speeds_kmh=list(args.speed), route=args.route,
                               direction=args.direction, out_dir=out, n_jobs=args.jobs, dt=dt,
                               irregularity=args.irregularity, seeds=args.seeds, progress=not args.quiet,
                               rank_by=rank_by, evaluation=args.evaluation,
                               diverging_speed_kmh=args.diverging_speed)
    except InputError as exc:
        entry = {"irregularity": "--irregularity", **CONFIRM_OPTIONS}.get(exc.entry)
        if entry and not exc.source:
            raise InputError(exc.reason, entry=entry) from None
        raise
    if args.json:
        _print_json({**summary, "wrote": str(out) if out is not None else None})
    else:
        print(full_table(summary))
        if summary.get("ranking"):
            print()
            print(ranking_table(summary))
    return 0


def cmd_sensitivity(args) -> int:
    from padopt.io.sensitivity_outputs import format_sensitivity
    from padopt.workflows.sensitivity import run_sensitivity, sensitivity_to_folder

    out = _out_dir(args.out) if args.out else None
    design = _design(args.design, args)
    if out is not None:
        summary = sensitivity_to_folder(args.layout, design, args.by, out)
    else:
        summary = run_sensitivity(args.layout, design, args.by)[1]
    if args.json:
        _print_json({**summary, "wrote": str(out) if out is not None else None})
        return 0
    print(format_sensitivity(summary))
    if out is not None:
        print(f"wrote {out}/sensitivity.csv, {out}/sensitivity.png and {out}/summary.json")
    return 0


def cmd_study(args) -> int:
    if args.target == "report":
        return cmd_study_report(args)
    from padopt.workflows.study import load_study, run_study

    if args.folder is not None:
        raise InputError(f"unexpected argument {args.folder!r}: the study folder is --out DIR", entry="study")
    if args.out is None:
        raise InputError("needs --out DIR (the study folder: its store and report)", entry="--out")
    study = load_study(args.target, layout=args.study_layout)  # the whole file checked before any work
    out = _out_dir(args.out)
    summary = run_study(study, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    if args.json:
        _print_json(summary)
        return 0
    rate = f", {summary['cases_per_s']:.1f} cases/s" if summary["cases_per_s"] else ""
    print(f"study {summary['study']}: {summary['computed']} cases computed, {summary['reused']} taken from the "
          f"store ({summary['cases']} planned) in {summary['wall_s']:.1f} s{rate}; dynamic runs "
          f"{summary['dynamic_computed']} of {summary['dynamic']}")
    print(f"wrote {summary['store']}; report: padopt study report {out}")
    return 0


def cmd_study_report(args) -> int:
    from padopt.io.study_report import format_study_report, write_study_report

    if args.study_layout is not None:
        raise InputError("a report reads the layout's points from the study store; drop --layout", entry="--layout")
    if args.folder is not None and args.out is not None and args.folder != args.out:
        raise InputError(f"two study folders given ({args.folder} and --out {args.out}); give one", entry="--out")
    folder = args.folder or args.out
    if folder is None:
        raise InputError("needs the study folder: padopt study report DIR", entry="study report")
    summary = write_study_report(_out_dir(folder))
    if args.json:
        _print_json(summary)
    else:
        print(format_study_report(summary))
    return 0


# ---- parser -----------------------------------------------------------------------------------------
def _layout_options(p, *, positional: bool = True) -> None:
    """The layout, named the same way in every command: --layout NAME|FILE (default cn18); commands whose
    first argument is the layout also take it positionally."""
    if positional:
        p.add_argument("layout_positional", nargs="?", metavar="LAYOUT",
                       help="built-in layout name (cn18, plain) or TOML file; the same as --layout")
    p.add_argument("--layout", default=None, help="built-in layout name (cn18, plain) or TOML file (default cn18)")


def _out_option(p, help: str, *, required: bool = False) -> None:
    """The output, named the same way in every command: --out (also -o, --output)."""
    p.add_argument("--out", "-o", "--output", dest="out", required=required, help=help)


def _json_option(p) -> None:
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")


def _any_layout_option(p) -> None:
    p.add_argument("--any-layout", action="store_true",
                   help="apply designs that record another layout anyway (their layout check is skipped)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="padopt", description="Pad stiffness design for high-speed turnouts. "
                                "Every command takes the layout as --layout (default cn18), its output as --out "
                                "and prints JSON with --json.")
    p.add_argument("--version", action="version", version=f"padopt {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    lay = sub.add_parser("layout", help="turnout layouts: export, check, show, plot")
    lsub = lay.add_subparsers(dest="layout_command", required=True)
    e = lsub.add_parser("export", help="copy a layout to a file to edit")
    _layout_options(e)
    _out_option(e, "TOML file to write", required=True)
    _json_option(e)
    e.set_defaults(func=cmd_layout_export)
    c = lsub.add_parser("check", help="validate a layout file (exit 2 on error)")
    _layout_options(c)
    _json_option(c)
    c.set_defaults(func=cmd_layout_check)
    s = lsub.add_parser("show", help="summary of a layout")
    _layout_options(s)
    _json_option(s)
    s.set_defaults(func=cmd_layout_show)
    pl = lsub.add_parser("plot", help="plan view")
    _layout_options(pl)
    _out_option(pl, "figure file (.png, .pdf, .svg)", required=True)
    _json_option(pl)
    pl.set_defaults(func=cmd_layout_plot)

    pr = sub.add_parser("profiles", help="wheel and rail profiles: equivalent conicity")
    psub = pr.add_subparsers(dest="profiles_command", required=True)
    co = psub.add_parser("conicity", help="equivalent conicity of a wheel on a rail (EN 15302: the cone of the "
                                          "same kinematic wavelength), with the rolling-radius difference plot")
    co.add_argument("wheel", help="wheel profile: a packaged name (wheel_lma, wheel_s1002) or a CSV file")
    co.add_argument("rail", help="rail profile: a packaged name (rail_cn60, rail_uic60_mbench) or a CSV file")
    co.add_argument("--amplitude-mm", type=_ranged(float, 0.0, 12.0, lo_open=True, unit="mm"), default=3.0,
                    help="lateral amplitude of the wheelset (mm, default 3)")
    co.add_argument("--gauge-mm", type=_ranged(float, 1380.0, 1500.0, unit="mm"), default=1435.0,
                    help="track gauge (mm, default 1435)")
    co.add_argument("--back-to-back-mm", type=_ranged(float, 1300.0, 1400.0, unit="mm"), default=1353.0,
                    help="wheelset back-to-back distance (mm, default 1353, Chinese EMUs)")
    co.add_argument("--cant", type=_ranged(float, 10.0, 1e6, unit="(1:N)"), default=40.0,
                    help="rail cant 1:N (default 40)")
    co.add_argument("--plot", default=None, help="figure of the rolling-radius difference (.png, .pdf, .svg)")
    _json_option(co)
    co.set_defaults(func=cmd_profiles_conicity)

    st = sub.add_parser("stiffness", help="track stiffness along every rail of both routes")
    _layout_options(st)
    st.add_argument("--design", default=None, help="built-in design name or file (default: the layout's pads)")
    st.add_argument("--fidelity", choices=("reduced", "full"), default="reduced",
                    help="reduced (fast, default) or full (the 3-D yardstick: minutes and several GB for cn18)")
    _out_option(st, "profile CSV: route,rail,x_m,stiffness_kN_per_mm")
    st.add_argument("--plot", help="figure laid out as the reference's Figure 4")
    _json_option(st)
    st.add_argument("--quiet", action="store_true", help="no progress line (full fidelity)")
    _any_layout_option(st)
    st.set_defaults(func=cmd_stiffness)

    ca = sub.add_parser("calibrate", help="fit the layout's named assumptions to measured stiffness")
    _layout_options(ca)
    ca.add_argument("--target", required=True, nargs="+", metavar="TARGETS",
                    help="built-in target sets (xu2016_figure4, xu2016_table2) or CSV files, fitted at once: "
                         "route,rail,x_m,stiffness_kN_per_mm[,design,quantity,range,ratio,weight,uncertainty_pct,"
                         "peak_within_m,note] (see docs/calibration.md)")
    ca.add_argument("--parameters", nargs="+", metavar="NAME",
                    help="fit only these named assumptions (default: all of them)")
    _out_option(ca, "calibrated layout file (default: <layout>_calibrated.toml here)")
    ca.add_argument("--in-place", action="store_true", help="overwrite the layout file itself with the fit")
    _json_option(ca)
    ca.set_defaults(func=cmd_calibrate)

    rp = sub.add_parser("reproduce", help="reproduce the reference's results")
    rp.add_argument("what", choices=("table2",))
    _out_option(rp, "folder for summary.json, stiffness.csv and the figures", required=True)
    _layout_options(rp, positional=False)
    _json_option(rp)
    rp.set_defaults(func=cmd_reproduce)

    cp = sub.add_parser("compare", help="side-by-side metrics of pad designs")
    cp.add_argument("designs", nargs="+", help="built-in names (original, table2) or design files")
    _layout_options(cp, positional=False)
    _json_option(cp)
    cp.add_argument("--plot", help="figure of the designs' stiffness profiles")
    _any_layout_option(cp)
    cp.set_defaults(func=cmd_compare)

    ex = sub.add_parser("export", help="pad table for manufacturing")
    ex.add_argument("design", help="built-in name (original, table2) or design file")
    ex.add_argument("--format", choices=("csv", "xlsx", "json"), required=True)
    _out_option(ex, "pad schedule file (csv: also OUT_plates and OUT_classes beside it)", required=True)
    ex.add_argument("--schedule", default=None,
                    help="the schedule's stiffness test, load window, default tolerance and ratio limit "
                         "(TOML; default padopt/data/schedule/default.toml)")
    _layout_options(ex, positional=False)
    _json_option(ex)
    _any_layout_option(ex)
    ex.set_defaults(func=cmd_export)

    op = sub.add_parser("optimise", help="optimise graded pad classes")
    _layout_options(op)
    op.add_argument("--method", choices=("scipy", "casadi", "convex"), required=True)
    op.add_argument("--max-classes", type=_ranged(int, 1, 200), default=6, help="at most this many pad classes (default 6)")
    op.add_argument("--band", type=_ranged(float, 0.0, 1.0, lo_open=True), default=None, help="allowed |K/K_ordinary - 1|, a fraction (0.10: 10 %%); default: no band limit, "
                    "the largest deviation is minimised under the ratio limit")
    op.add_argument("--ratio-max", type=_ranged(float, 1.0, 10.0, lo_open=True), default=1.25, help="max/min per rail and inner/stock (default 1.25)")
    op.add_argument("--grid", type=_ranged(float, 0.0, 50.0, lo_open=True, unit="(kN/mm)/m"), default=2.0, help="class value step, (kN/mm)/m (default 2)")
    op.add_argument("--min-run", type=_ranged(int, 1, 50), default=3, help="shortest sleeper range of a class (default 3)")
    op.add_argument("--objective", choices=("maxdev", "rms", "ratio"), default="maxdev",
                    help="minimise the max deviation from ordinary track (maxdev), its rms, or the variation ratio")
    op.add_argument("--continuous-variables", choices=("plate", "sleeper"), default=None,
                    help="the continuous stage's pads: one per design plate (plate), or one per plate kind and "
                         "sleeper, as the classes have (sleeper); default: sleeper for scipy, plate otherwise")
    _out_option(op, "folder for design.json, summary.json, pad_table.csv, profiles.png", required=True)
    op.add_argument("--global", dest="global_search", action="store_true",
                    help="scipy: differential evolution over the class values")
    op.add_argument("--no-full-check", action="store_true", help="skip the full-resolution re-check")
    op.add_argument("--no-relax", action="store_true",
                    help="if infeasible, do not search the tightest feasible band and ratio")
    op.add_argument("--robust", metavar="TOLERANCE_SPEC", default=None,
                    help="also find robust class values under the pad tolerance and support scatter of a study file "
                         "(or built-in study, e.g. cn18_pad_tolerance): the 95th percentile of the max deviation "
                         "and ratio over training samples, checked on fresh ones; written to OUT/robust/")
    op.add_argument("--robust-train", type=_ranged(int, 1, 100000), default=40,
                    help="training scenarios of --robust (default 40)")
    op.add_argument("--robust-check", type=_ranged(int, 1, 100000), default=200,
                    help="fresh samples the nominal and robust designs are compared on (default 200)")
    op.add_argument("--robust-quantile", type=_ranged(float, 0.5, 0.999), default=0.95,
                    help="the quantile the robust design minimises (default 0.95)")
    op.add_argument("--quiet", action="store_true", help="no progress line")
    _json_option(op)
    op.set_defaults(func=cmd_optimise)

    se = sub.add_parser("sensitivity", help="elasticity d ln K / d ln k of the stiffness along every rail to each "
                        "pad class or plate")
    _layout_options(se)
    se.add_argument("--design", default=None, help="built-in design name or file (default: the layout's pads)")
    se.add_argument("--by", choices=("class", "plate"), default="class",
                    help="variables: the design's pad classes (default) or every plate")
    _out_option(se, "folder for sensitivity.csv, sensitivity.png and summary.json (default: report only)")
    _json_option(se)
    _any_layout_option(se)
    se.set_defaults(func=cmd_sensitivity)

    sy = sub.add_parser("study", help="design study: pad tolerance and support scatter over many samples, resumable, "
                        "local or on a Dask cluster (docs/studies.md); `padopt study report DIR` reports it")
    sy.add_argument("target", metavar="STUDY.toml|report", help="the study file to run, or 'report'")
    sy.add_argument("folder", nargs="?", metavar="DIR", help="with 'report': the study folder")
    _out_option(sy, "the study folder: study.sqlite (the store, resumed if present) and report/")
    sy.add_argument("--workers", type=_ranged(int, 1, 4096), default=None,
                    help="parallel processes (default: the CPU count; with --scheduler: every core of the cluster)")
    sy.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on a Dask cluster (tcp://host:8786) through joblib's dask backend; needs padopt[dask]")
    sy.add_argument("--layout", dest="study_layout", default=None, metavar="LAYOUT",
                    help="built-in layout name or TOML file replacing the study file's study.layout")
    sy.add_argument("--quiet", action="store_true", help="no progress bar")
    _json_option(sy)
    sy.set_defaults(func=cmd_study)

    cf = sub.add_parser("confirm", help="vehicle-turnout dynamics of designs (and the uniform case)")
    cf.add_argument("designs", nargs="+", help="built-in names or files")
    _layout_options(cf, positional=False)
    cf.add_argument("--speed", type=_speed_list, default=(250.0,), metavar="KMH[,KMH...]",
                    help="speed(s) on the main line, km/h, comma-separated (default 250); each is an operating case")
    cf.add_argument("--route", default="main", metavar="main|diverging|both",
                    help="route (or another route of the layout); the diverging route runs at --diverging-speed")
    cf.add_argument("--direction", choices=("facing", "trailing", "both"), default="facing",
                    help="facing: from the turnout front to its rear (default); trailing: rear to front")
    cf.add_argument("--diverging-speed", type=_ranged(float, 0.0, 400.0, lo_open=True, unit="km/h"), default=None,
                    metavar="KMH", help="speed on the diverging route, km/h (default: its permitted speed in the "
                                        "track data, 80 for cn18)")
    _out_option(cf, "folder for summary.json, time series and figures (default dynamics_<layout>_<route>_<speed>kmh)")
    cf.add_argument("--jobs", type=_ranged(int, 1, 256), default=None, help="parallel cases (default: CPU count)")
    cf.add_argument("--dt", type=_ranged(float, 0.0, 1e-3, lo_open=True, unit="s"), default=None, help="time step, s (default from the track data)")
    cf.add_argument("--irregularity", default=None, metavar="FILE|SPECTRUM",
                    help="track irregularity: measured CSV (x_m,left_mm,right_mm; mm, positive down) or a spectrum "
                         "(german_low, german_high, chinese_ballastless), optional band in m and :nocross, "
                         "e.g. german_low:1-120")
    cf.add_argument("--seeds", type=_ranged(int, 1, 1000), default=1, help="realisations of a spectrum (seeds 1..N)")
    cf.add_argument("--rank-by", default=RANK_BY_DEFAULT,
                    help="comma-separated evaluation metrics ranking the designs per panel (the first decides); "
                         "--model full adds lateral_force_max_kN, derailment_coefficient_max, "
                         "wheelset_lateral_max_mm, carbody_lateral_acc_max_m_s2 and others")
    cf.add_argument("--evaluation", default=None, metavar="FILE",
                    help="evaluation data file (filters, limits; default padopt/data/evaluation/default.toml)")
    cf.add_argument("--model", choices=("vertical", "full"), default="full",
                    help="full (default): the 31-DOF car on real profiles with FASTSIM creep, the track flexible "
                         "vertically and laterally (about 25 s a case on 2 cores); vertical: the 17-DOF car on the "
                         "vertical track (about 9 s a case, for fast screening)")
    cf.add_argument("--quiet", action="store_true")
    _json_option(cf)
    _any_layout_option(cf)
    cf.set_defaults(func=cmd_confirm)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _resolve_layout(args)
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"padopt: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError) as exc:
        print(f"padopt: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output piped into `head` or the like, which stopped reading: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        kept = {"confirm": "finished cases are kept and a re-run resumes them",
                "optimise": "nothing was written; an earlier run's folder is as it was",
                "reproduce": "nothing was written; an earlier run's folder is as it was",
                "sensitivity": "nothing was written; an earlier run's folder is as it was",
                "study": "finished cases are kept in the store; a re-run computes only the missing ones"}
        print(f"padopt: interrupted; {kept.get(args.command, 'files already written are complete')}",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
