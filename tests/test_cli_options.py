"""The command line checks its numeric options before any work starts (exit 2, the option named, no
traceback), reports its version, and never overwrites a calibrated layout's source unless asked."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from padopt import __version__
from padopt.calibrate.parameters import apply_parameters
from padopt.cli import main
from padopt.fe.evaluator import Evaluator
from padopt.layout.export import layout_to_toml
from padopt.layout.plain import plain_track


@pytest.mark.parametrize("argv, option", [
    (["optimise", "cn18", "--method", "convex", "--out", "o", "--max-classes", "0"], "--max-classes"),
    (["optimise", "cn18", "--method", "convex", "--out", "o", "--band", "nan"], "--band"),
    (["optimise", "cn18", "--method", "convex", "--out", "o", "--ratio-max", "0.9"], "--ratio-max"),
    (["optimise", "cn18", "--method", "convex", "--out", "o", "--grid", "0"], "--grid"),
    (["optimise", "cn18", "--method", "convex", "--out", "o", "--min-run", "500"], "--min-run"),
    (["confirm", "original", "--dt", "-1"], "--dt"),
    (["confirm", "original", "--dt", "0"], "--dt"),
    (["confirm", "original", "--speed", "5000"], "--speed"),
    (["confirm", "original", "--jobs", "0"], "--jobs"),
    (["confirm", "original", "--jobs", "-1"], "--jobs"),
])
def test_meaningless_option_exits_2_naming_it_before_any_work(argv, option, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err and "Traceback" not in err


def test_version_is_printed(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"padopt {__version__}"


def test_calibrate_without_output_writes_a_new_file_and_keeps_its_input(tmp_path):
    lay = apply_parameters(plain_track(n_sleepers=40), {"sleeper_height_m": 0.20})
    src = tmp_path / "track.toml"
    src.write_text(layout_to_toml(lay))
    before = src.read_text()
    ev = Evaluator(lay)
    rp = ev.profile(ev.k0).routes["main"]["stock"]
    rows = "".join(f"main,stock,{x},{0.98 * np.interp(x, rp.x, rp.stiffness) / 1e6:.6f}\n" for x in (9.3, 11.1))
    target = tmp_path / "measured.csv"
    target.write_text("route,rail,x_m,stiffness_kN_per_mm\n" + rows)
    run = subprocess.run([sys.executable, "-m", "padopt.cli", "calibrate", str(src), "--target", str(target),
                          "--parameters", "sleeper_height_m"], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert src.read_text() == before
    assert (tmp_path / "track_calibrated.toml").exists()


def test_calibration_targets_are_found_by_built_in_name():
    from padopt.calibrate.targets import read_targets, resolve_targets

    path = resolve_targets("xu2016_figure4")
    assert path.name == "xu2016_figure4.csv" and path.parent.name == "targets"
    rows = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(read_targets("xu2016_figure4")) == len(rows) - 1  # every data row below the header
