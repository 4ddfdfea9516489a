"""Record, and later check, the outputs that matter, so that a restructuring is shown to change no result.

    python benchmarks/regression_outputs.py record OUT.json [--quick]   # run every command, store the numbers
    python benchmarks/regression_outputs.py check BASE.json NEW.json    # compare two records

What is recorded (the numbers of docs/validation.md sections 1 and 4-6 come from these commands):
- `padopt stiffness cn18 --json` and `--design table2 --json`, and the whole cn18 profile CSV (every route,
  rail and point) for both designs;
- `padopt reproduce table2` (its summary.json);
- `padopt compare original table2 --json`;
- `padopt optimise cn18 --method scipy|casadi|convex` with the defaults (summary.json and design.json, wall
  times dropped);
- `padopt confirm original table2 <the convex design>` (summary.json, wall times dropped).

`check` compares every number with a relative tolerance of 1e-6 (the printed digits are 3-4 significant; car-body
accelerations also within 1e-7 m/s^2 absolute, their round-off level) and every string and integer exactly, and
prints each difference; it exits 1 if any differ. `--ignore key track_dynamics` leaves out the confirm resume keys
and data-file paths, which name the tree they were run in.
`--quick` skips optimise and confirm (the slow parts) for a fast local check.
`benchmarks/regression_record.json` is the record after issue 11 (the outputs before it, reproduced); a change
that means to keep every result checks against it.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMING_KEYS = {"wall_s", "wall_s_by_stage", "timing_s", "time_s", "stage_times_s", "timings_s", "elapsed_s", "breakdown_s"}


def padopt(*args: str, cwd: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-m", "padopt.cli", *args], cwd=cwd, env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"padopt {' '.join(args)} failed ({res.returncode}):\n{res.stderr}")
    return res.stdout


def drop_timing(obj):
    if isinstance(obj, dict):
        return {k: drop_timing(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [drop_timing(v) for v in obj]
    return obj


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: _num(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _num(v: str):
    try:
        return float(v)
    except ValueError:
        return v


def record(out: Path, quick: bool) -> None:
    rec: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        for design in ("original", "table2"):
            rec[f"stiffness_{design}"] = json.loads(
                padopt("stiffness", "cn18", "--design", design, "--json", "--out", str(t / f"{design}.csv"), cwd=t))
            rec[f"profile_{design}"] = read_csv(t / f"{design}.csv")
        padopt("reproduce", "table2", "--out", str(t / "table2"), cwd=t)
        rec["reproduce_table2"] = drop_timing(json.loads((t / "table2" / "summary.json").read_text()))
        rec["compare"] = json.loads(padopt("compare", "original", "table2", "--json", cwd=t))
        if not quick:
            for method in ("scipy", "casadi", "convex"):
                d = t / method
                padopt("optimise", "cn18", "--method", method, "--out", str(d), "--quiet", cwd=t)
                rec[f"optimise_{method}"] = drop_timing(json.loads((d / "summary.json").read_text()))
                rec[f"design_{method}"] = drop_timing(json.loads((d / "design.json").read_text()))
                if (d / "relaxed" / "summary.json").exists():
                    rec[f"optimise_{method}_relaxed"] = drop_timing(
                        json.loads((d / "relaxed" / "summary.json").read_text()))
            padopt("confirm", "original", "table2", str(t / "convex" / "design.json"), "--out", str(t / "confirm"),
                   "--quiet", cwd=t)
            rec["confirm"] = drop_timing(json.loads((t / "confirm" / "summary.json").read_text()))
    out.write_text(json.dumps(rec, indent=1, sort_keys=True))
    print(f"wrote {out}")


ABS_TOL = {"acc": 1e-7}  # key substring -> absolute tolerance: car-body accelerations (m/s^2) are a0 (q_new - q_old)
# with a0 = 4/dt^2 = 4e8 1/s^2, so one rounding step of a displacement moves them by ~1e-8 m/s^2


def differences(a, b, path="", rtol=1e-6):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                yield f"{path}/{k}: only in {'new' if k in b else 'base'}"
            else:
                yield from differences(a[k], b[k], f"{path}/{k}", rtol)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{path}: length {len(a)} -> {len(b)}"
        else:
            for i, (x, y) in enumerate(zip(a, b)):
                yield from differences(x, y, f"{path}[{i}]", rtol)
    elif isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
        atol = max([t for k, t in ABS_TOL.items() if k in path.rsplit("/", 1)[-1]], default=1e-12)
        if not (math.isclose(a, b, rel_tol=rtol, abs_tol=atol) or (math.isnan(a) and math.isnan(b))):
            yield f"{path}: {a!r} -> {b!r}"
    elif a != b:
        yield f"{path}: {a!r} -> {b!r}"


def check(base: Path, new: Path, ignore: list[str]) -> int:
    a, b = json.loads(base.read_text()), json.loads(new.read_text())
    diffs = [d for d in differences(a, b) if not any(s in d for s in ignore)]
    for d in diffs[:200]:
        print(d)
    print(f"{len(diffs)} differences ({len(a)} outputs compared)")
    return 1 if diffs else 0


def main() -> int:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--quick", action="store_true")
    c = sub.add_parser("check")
    c.add_argument("base", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--ignore", nargs="*", default=[], help="substrings of keys to leave out (e.g. source paths)")
    args = p.parse_args()
    if args.cmd == "record":
        record(args.out, args.quick)
        return 0
    return check(args.base, args.new, args.ignore)


if __name__ == "__main__":
    sys.exit(main())
