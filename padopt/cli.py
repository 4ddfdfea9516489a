"""The padopt command line. Bad input prints one clear error (file, entry, what is wrong) and exits 2.

kN/mm and (kN/mm)/m at this edge only; everything below works in SI.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from padopt._version import __version__
from padopt.errors import InputError


# ---- helpers ----------------------------------------------------------------------------------------
def _out_dir(path: str) -> Path:
    d = Path(path)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder: {exc.strerror}", source=path) from None
    return d


def _writable(path: str) -> Path:
    p = Path(path)
    if p.parent and not p.parent.exists():
        raise InputError("its folder does not exist", source=path)
    return p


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
def cmd_layout_export(args) -> int:
    from padopt.layout.export import export_layout

    out = export_layout(args.layout, _writable(args.output))
    print(f"wrote {out}")
    return 0


def cmd_layout_check(args) -> int:
    from padopt.fe.reduced import ReducedModel
    from padopt.layout.load import load_layout

    lay = load_layout(args.file)
    ReducedModel(lay)  # every rail supported, every sleeper chain restrained
    print(f"{args.file}: ok ({len(lay.sleepers)} sleepers, {len(lay.rails)} rails, {len(lay.plates)} plates, "
          f"{len(lay.spacer_blocks)} spacer blocks)")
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

    out = plot_plan(load_layout(args.layout), _writable(args.output))
    print(f"wrote {out}")
    return 0


# ---- stiffness --------------------------------------------------------------------------------------
def cmd_stiffness(args) -> int:
    from padopt.design.evaluate import evaluate, evaluator
    from padopt.design.metrics import profile_metrics
    from padopt.io.figures import plot_profiles
    from padopt.io.profile_csv import write_profile_csv

    prof = evaluate(args.layout, _design(args.design, args), fidelity=args.fidelity)
    if args.out:
        write_profile_csv(prof, _writable(args.out))
    lay = evaluator(args.layout).layout
    if args.plot:
        plot_profiles({str(args.design or "layout pads"): prof}, _writable(args.plot), lay.panel_ranges_m())
    metrics = profile_metrics(prof, lay)
    if args.json:
        _print_json(metrics)
    else:
        for route in prof.routes:
            entry = metrics[route]
            for side in ("stock", "inner"):
                e = entry[side]
                print(f"{route:10s} {side:6s} min {e['min_kN_per_mm']:8.2f} kN/mm  max {e['max_kN_per_mm']:8.2f} "
                      f"kN/mm  variation {e['variation_ratio']:.3f}  deviation from ordinary track "
                      f"{e['max_deviation_from_plain_pct']:6.2f} % (ordinary track {e['plain_reference_kN_per_mm']:.2f} "
                      f"kN/mm)")
            print(f"{route:10s} max inner/stock {entry['max_inner_to_stock']:.3f}")
    return 0


def cmd_calibrate(args) -> int:
    from padopt.calibrate.fit import calibrate
    from padopt.calibrate.parameters import PARAMETERS
    from padopt.calibrate.targets import read_targets
    from padopt.layout.export import write_layout
    from padopt.layout.load import load_layout, resolve

    names = tuple(args.parameters or PARAMETERS)
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise InputError(f"unknown calibration parameter '{unknown[0]}' (one of {', '.join(PARAMETERS)})",
                         entry="--parameters")
    lay = load_layout(args.layout)
    targets = read_targets(args.target)
    result = calibrate(lay, targets, names=names)
    src = resolve(args.layout)
    out = str(src) if args.in_place else (args.output or f"{Path(str(src)).stem}_calibrated.toml")
    names = ", ".join(f"{k} = {v:.4g}" for k, v in result.parameters.items())
    provenance = (f"calibrated by `padopt calibrate` against {Path(args.target).name}: {names}; "
                  f"rms {result.rms_before_pct:.2f} % -> {result.rms_after_pct:.2f} % over the fitted targets")
    write_layout(result.layout, _writable(out), header=f"padopt layout '{lay.name}'\n{provenance}")
    print(f"{'route':10s} {'rail':6s} {'x (m)':>8s} {'target (kN/mm)':>15s} {'padopt (kN/mm)':>15s} {'diff (%)':>9s}")
    for t, m, r in zip(result.targets, result.model_kN_per_mm, result.residuals_pct):
        mark = "" if t.weight > 0 else "  (not fitted)"
        print(f"{t.route:10s} {t.rail:6s} {t.x:8.2f} {t.stiffness / 1e6:15.2f} {m:15.2f} {r:9.2f}{mark}")
    print(provenance)
    print(f"wrote {out}")
    return 0


# ---- designs ----------------------------------------------------------------------------------------
def _metrics_table(metrics: dict[str, dict]) -> str:
    rows = [("max deviation from plain track", "%", lambda m: m["max_deviation_from_plain_pct"]),
            ("RMS deviation from plain track", "%", lambda m: m["rms_deviation_from_plain_pct"]),
            ("max variation ratio", "-", lambda m: m["max_variation_ratio"]),
            ("max inner/stock ratio", "-", lambda m: m["max_inner_to_stock"])]
    first = next(iter(metrics.values()))
    routes = [r for r, v in first.items() if isinstance(v, dict) and "stock" in v]
    for route in routes:
        for side in ("stock", "inner"):
            for key, label, unit in (("min_kN_per_mm", "min", "kN/mm"), ("max_kN_per_mm", "max", "kN/mm"),
                                     ("mean_kN_per_mm", "mean", "kN/mm"), ("variation_ratio", "variation", "-")):
                rows.append((f"{route} {side} {label}", unit, lambda m, r=route, s=side, k=key: m[r][s][k]))
    rows += [("classes by row", "-", lambda m: m["classes_by_row"]),
             ("classes by value", "-", lambda m: m["classes_by_value"])]
    names = list(metrics)
    width = max(12, *(len(n) for n in names))
    out = [f"{'metric':34s} {'unit':6s} " + " ".join(f"{n:>{width}s}" for n in names)]
    for label, unit, get in rows:
        vals = []
        for n in names:
            v = get(metrics[n])
            vals.append(f"{v:>{width}d}" if isinstance(v, int) else f"{v:>{width}.3f}")
        out.append(f"{label:34s} {unit:6s} " + " ".join(vals))
    return "\n".join(out)


def cmd_compare(args) -> int:
    from padopt.design.evaluate import evaluator
    from padopt.design.metrics import design_metrics
    from padopt.design.model import plate_moduli
    from padopt.io.figures import plot_profiles

    ev = evaluator(args.layout)
    metrics = {}
    profiles = {}
    for d in args.designs:
        design = _design(d, args)
        name = design.name if design.name not in metrics else f"{design.name} ({d})"
        metrics[name] = design_metrics(ev.layout, design, evaluator=ev)
        profiles[name] = ev.profile(plate_moduli(design, ev.layout))
    if args.plot:
        plot_profiles(profiles, _writable(args.plot), ev.layout.panel_ranges_m())
    if args.json:
        _print_json(metrics)
    else:
        print(_metrics_table(metrics))
    return 0


def cmd_export(args) -> int:
    from padopt.io.pad_table import export_pad_table, plates_path
    from padopt.layout.load import load_layout

    lay = load_layout(args.layout)  # the pad table's plate_moduli checks the design's layout record
    out = export_pad_table(_design(args.design, args), lay, args.format, _writable(args.out))
    print(f"wrote {out}" + (f" and {plates_path(out)}" if args.format == "csv" else ""))
    return 0


def cmd_reproduce(args) -> int:
    from padopt.workflows.reproduce import reproduce_table2

    out = _out_dir(args.out)
    summary = reproduce_table2(args.layout, out)
    print(_metrics_table(summary))
    print(f"wrote {out}/summary.json, {out}/stiffness.csv and figures")
    return 0


def cmd_optimise(args) -> int:
    from padopt.io.progress import ProgressLine
    from padopt.optimise.problem import Settings
    from padopt.workflows.optimise import optimise_to_folder

    settings = Settings(band=args.band, ratio_max=args.ratio_max, max_classes=args.max_classes,
                        grid_step=args.grid, min_run=args.min_run, objective=args.objective)
    out = _out_dir(args.out)
    progress = None if args.quiet else ProgressLine()
    study = optimise_to_folder(args.layout, args.method, settings, out, full_check=not args.no_full_check,
                               global_search=args.global_search, progress=progress, relax=not args.no_relax)
    if progress is not None:
        progress.end()
    summary = study.summary
    state = "feasible" if summary["feasible"] else "INFEASIBLE (best compromise; see summary.json)"
    print(f"{args.method}: {settings.objective} = {summary['objective_value']:.4f}, {state}, "
          f"{len(summary['classes'])} classes, {summary['wall_s']:.1f} s")
    for name, m in summary["margins"].items():
        print(f"  {name:15s} worst {m['worst']:.4f}  limit {m['limit']:.4f}  margin {m['margin']:+.4f}")
    if "full_check" in summary:
        fc = summary["full_check"]
        print(f"  full-resolution re-check at {fc['points']} binding points: max difference "
              f"{fc['max_rel_difference_reduced_vs_full'] * 100:.3f} %, "
              f"{'feasible' if fc['feasible_full'] else 'INFEASIBLE'}")
    print(f"wrote {out}/design.json, summary.json, pad_table.csv, profiles.png")
    if "tightest_feasible" in summary:
        t = summary["tightest_feasible"]
        print(f"tightest limits these classes meet: band {t['band']:.3f}, ratio {t['ratio_max']:.2f} "
              f"({'feasible' if t['feasible'] else 'still INFEASIBLE'}; max deviation "
              f"{t['margins']['band']['worst'] * 100:.2f} %, variation {t['margins']['variation']['worst']:.3f}, "
              f"{len(t['classes'])} classes)")
        print(f"wrote {out}/relaxed/design.json, summary.json, pad_table.csv, profiles.png")
    return 0


def cmd_confirm(args) -> int:
    from padopt.workflows.confirm import confirm

    out = Path(args.out) if args.out else None  # created by confirm once its inputs are checked
    designs = [_design(d, args) for d in args.designs] if args.any_layout else args.designs
    summary = confirm(designs, layout=args.layout, speed_kmh=args.speed, route=args.route, out_dir=out,
                      n_jobs=args.jobs, dt=args.dt, progress=not args.quiet)
    if summary["reused"]:
        print(f"reused from an earlier run: {', '.join(summary['reused'])} (same inputs and padopt version)")
    print(f"{'case':12s} {'panel':9s} {'acc max (m/s2)':>15s} {'force max (kN)':>15s} {'force min (kN)':>15s} "
          f"{'unloading':>10s} {'rail disp (mm)':>15s}")
    for case, entry in summary["cases"].items():
        for panel in ("switch", "closure", "crossing"):
            m = entry["panels"][panel]
            print(f"{case:12s} {panel:9s} {m['carbody_acc_max_m_s2']:15.4f} {m['wheel_force_max_kN']:15.2f} "
                  f"{m['wheel_force_min_kN']:15.2f} {m['unloading_rate_max']:10.3f} {m['rail_displacement_max_mm']:15.3f}")
        print(f"{case:12s} wall time {entry['wall_s']:.1f} s")
    return 0


# ---- parser -----------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="padopt", description="Pad stiffness design for high-speed turnouts.")
    p.add_argument("--version", action="version", version=f"padopt {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    lay = sub.add_parser("layout", help="turnout layouts: export, check, show, plot")
    lsub = lay.add_subparsers(dest="layout_command", required=True)
    e = lsub.add_parser("export", help="copy a layout to a file to edit")
    e.add_argument("layout")
    e.add_argument("-o", "--output", required=True)
    e.set_defaults(func=cmd_layout_export)
    c = lsub.add_parser("check", help="validate a layout file (exit 2 on error)")
    c.add_argument("file")
    c.set_defaults(func=cmd_layout_check)
    s = lsub.add_parser("show", help="summary of a layout")
    s.add_argument("layout")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_layout_show)
    pl = lsub.add_parser("plot", help="plan view")
    pl.add_argument("layout")
    pl.add_argument("-o", "--output", required=True)
    pl.set_defaults(func=cmd_layout_plot)

    st = sub.add_parser("stiffness", help="track stiffness along every rail of both routes")
    st.add_argument("layout")
    st.add_argument("--design", default=None, help="built-in design name or file (default: the layout's pads)")
    st.add_argument("--fidelity", choices=("reduced", "full"), default="reduced")
    st.add_argument("--out", help="profile CSV: route,rail,x_m,stiffness_kN_per_mm")
    st.add_argument("--plot", help="figure laid out as the reference's Figure 4")
    st.add_argument("--json", action="store_true", help="print the summary as JSON")
    st.add_argument("--any-layout", action="store_true",
                    help="apply designs that record another layout anyway (their layout check is skipped)")
    st.set_defaults(func=cmd_stiffness)

    ca = sub.add_parser("calibrate", help="fit the layout's named assumptions to measured stiffness")
    ca.add_argument("layout")
    ca.add_argument("--target", required=True,
                    help="CSV: route,rail,x_m,stiffness_kN_per_mm[,weight,peak_within_m,note]")
    ca.add_argument("--parameters", nargs="+", metavar="NAME",
                    help="fit only these named assumptions (default: all of them)")
    ca.add_argument("-o", "--output", help="calibrated layout file (default: <layout>_calibrated.toml here)")
    ca.add_argument("--in-place", action="store_true", help="overwrite the layout file itself with the fit")
    ca.set_defaults(func=cmd_calibrate)

    rp = sub.add_parser("reproduce", help="reproduce the reference's results")
    rp.add_argument("what", choices=("table2",))
    rp.add_argument("--out", required=True)
    rp.add_argument("--layout", default="cn18")
    rp.set_defaults(func=cmd_reproduce)

    cp = sub.add_parser("compare", help="side-by-side metrics of pad designs")
    cp.add_argument("designs", nargs="+")
    cp.add_argument("--layout", default="cn18")
    cp.add_argument("--json", action="store_true")
    cp.add_argument("--plot")
    cp.add_argument("--any-layout", action="store_true",
                    help="apply designs that record another layout anyway (their layout check is skipped)")
    cp.set_defaults(func=cmd_compare)

    ex = sub.add_parser("export", help="pad table for manufacturing")
    ex.add_argument("design")
    ex.add_argument("--format", choices=("csv", "xlsx", "json"), required=True)
    ex.add_argument("--out", required=True)
    ex.add_argument("--layout", default="cn18")
    ex.add_argument("--any-layout", action="store_true",
                    help="apply designs that record another layout anyway (their layout check is skipped)")
    ex.set_defaults(func=cmd_export)

    op = sub.add_parser("optimise", help="optimise graded pad classes")
    op.add_argument("layout")
    op.add_argument("--method", choices=("scipy", "casadi", "convex"), required=True)
    op.add_argument("--max-classes", type=_ranged(int, 1, 200), default=6, help="at most this many pad classes (default 6)")
    op.add_argument("--band", type=_ranged(float, 0.0, 1.0, lo_open=True), default=0.10, help="allowed |K/K_plain - 1| (default 0.10)")
    op.add_argument("--ratio-max", type=_ranged(float, 1.0, 10.0, lo_open=True), default=1.25, help="max/min per rail and inner/stock (default 1.25)")
    op.add_argument("--grid", type=_ranged(float, 0.0, 50.0, lo_open=True, unit="(kN/mm)/m"), default=2.0, help="class value step, (kN/mm)/m (default 2)")
    op.add_argument("--min-run", type=_ranged(int, 1, 50), default=3, help="shortest sleeper range of a class (default 3)")
    op.add_argument("--objective", choices=("maxdev", "rms", "ratio"), default="maxdev")
    op.add_argument("--out", required=True)
    op.add_argument("--global", dest="global_search", action="store_true",
                    help="scipy: differential evolution over the class values")
    op.add_argument("--no-full-check", action="store_true", help="skip the full-resolution re-check")
    op.add_argument("--no-relax", action="store_true",
                    help="if infeasible, do not search the tightest feasible band and ratio")
    op.add_argument("--quiet", action="store_true", help="no progress line")
    op.set_defaults(func=cmd_optimise)

    cf = sub.add_parser("confirm", help="vehicle-turnout dynamics of designs (and the uniform case)")
    cf.add_argument("designs", nargs="+", help="built-in names or files")
    cf.add_argument("--layout", default="cn18")
    cf.add_argument("--speed", type=_ranged(float, 0.0, 400.0, lo_open=True, unit="km/h"), default=250.0, help="km/h (default 250)")
    cf.add_argument("--route", default="main")
    cf.add_argument("--out", default=None)
    cf.add_argument("--jobs", type=_ranged(int, 1, 256), default=None, help="parallel cases (default: CPU count)")
    cf.add_argument("--dt", type=_ranged(float, 0.0, 1e-3, lo_open=True, unit="s"), default=None, help="time step, s (default from the track data)")
    cf.add_argument("--quiet", action="store_true")
    cf.add_argument("--any-layout", action="store_true",
                    help="apply designs that record another layout anyway (their layout check is skipped)")
    cf.set_defaults(func=cmd_confirm)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"padopt: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"padopt: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        kept = {"confirm": "finished cases are kept and a re-run resumes them",
                "optimise": "nothing was written; an earlier run's folder is as it was",
                "reproduce": "nothing was written; an earlier run's folder is as it was"}
        print(f"padopt: interrupted; {kept.get(args.command, 'files already written are complete')}",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
