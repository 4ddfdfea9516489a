"""One convention for the command line: every command names its layout with --layout (default cn18; the
commands whose first argument is the layout also take it positionally), its output with --out (also -o,
--output) and prints JSON with --json; a conflict or an unusable output is an exit-2 error before any work."""
import argparse
import json
import os
import subprocess
import sys
import time

import pytest

from padopt.cli import build_parser, main
from padopt.layout.plain import plain_track
from padopt.layout.export import layout_to_toml

COMMANDS_WITH_OUTPUT = {"layout export", "layout plot", "stiffness", "calibrate", "reproduce", "export", "optimise",
                        "confirm", "sensitivity"}


def _subcommands(parser, prefix=""):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _subcommands(sub, f"{prefix}{name} ")
            return
    yield prefix.strip(), parser


def _options(parser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


def _run(*args):
    return subprocess.run([sys.executable, "-m", "padopt.cli", *map(str, args)], capture_output=True, text=True,
                          check=False)


@pytest.fixture(scope="module")
def small_plain(tmp_path_factory):
    path = tmp_path_factory.mktemp("lay") / "small.toml"
    path.write_text(layout_to_toml(plain_track(n_sleepers=30)))
    return path


NO_LAYOUT = {"profiles conicity"}  # a wheel on a rail: reads no turnout


def test_every_command_takes_the_layout_as_an_option():
    missing = [name for name, p in _subcommands(build_parser())
               if "--layout" not in _options(p) and name not in NO_LAYOUT]
    assert missing == []


def test_every_command_prints_json_on_request():
    missing = [name for name, p in _subcommands(build_parser()) if "--json" not in _options(p)]
    assert missing == []


def test_every_command_that_writes_names_its_output_out_o_and_output():
    commands = dict(_subcommands(build_parser()))
    assert set(commands) >= COMMANDS_WITH_OUTPUT
    missing = [n for n in COMMANDS_WITH_OUTPUT if not {"--out", "-o", "--output"} <= _options(commands[n])]
    assert missing == []


def test_the_positional_layout_and_the_option_are_the_same(small_plain):
    by_position = json.loads(_run("stiffness", small_plain, "--json").stdout)
    by_option = json.loads(_run("stiffness", "--layout", small_plain, "--json").stdout)
    assert by_position == by_option


def test_two_different_layouts_are_refused(small_plain, capsys):
    assert main(["stiffness", str(small_plain), "--layout", "cn18"]) == 2
    assert "two layouts given" in capsys.readouterr().err


def test_layout_check_reports_counts_as_json(small_plain):
    res = _run("layout", "check", "--layout", small_plain, "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["ok"] is True and report["sleepers"] == 30 and report["rails"] == 2


def test_layout_export_takes_out_and_reports_the_file_as_json(tmp_path):
    res = _run("layout", "export", "plain", "--out", tmp_path / "p.toml", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {"wrote": [str(tmp_path / "p.toml")]}
    assert (tmp_path / "p.toml").read_text().startswith("#")


def test_export_reports_both_pad_table_files_as_json(tmp_path):
    res = _run("export", "table2", "--format", "csv", "--out", tmp_path / "pads.csv", "--json")
    assert res.returncode == 0, res.stderr
    wrote = json.loads(res.stdout)["wrote"]
    assert len(wrote) == 3 and all(os.path.exists(p) for p in wrote)


# ---- outputs checked before any work --------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["optimise", "cn18", "--method", "convex", "--out", "{blocked}/run"],
    ["reproduce", "table2", "--out", "{blocked}/rep"],
    ["confirm", "original", "--out", "{blocked}/dyn"],
    ["stiffness", "cn18", "--out", "{blocked}/k.csv"],
    ["stiffness", "cn18", "--plot", "{blocked}/k.png"],
    ["compare", "original", "--plot", "{blocked}/c.png"],
    ["calibrate", "cn18", "--target", "xu2016_figure4", "--out", "{blocked}/c.toml"],
    ["export", "table2", "--format", "csv", "--out", "{blocked}/pads.csv"],
    ["layout", "export", "cn18", "--out", "{blocked}/l.toml"],
    ["layout", "plot", "cn18", "--out", "{blocked}/l.png"],
])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(tmp_path, argv):
    blocked = tmp_path / "a_file"  # a file where a folder is needed: nothing can be created below it
    blocked.write_text("")
    start = time.perf_counter()
    res = _run(*(a.format(blocked=blocked) for a in argv))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert str(blocked) in res.stderr
    assert time.perf_counter() - start < 8.0  # no study, calibration or simulation was started


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused_before_the_optimiser_starts(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        res = _run("optimise", "cn18", "--method", "convex", "--out", ro / "run")
    finally:
        ro.chmod(0o700)
    assert res.returncode == 2 and "cannot write the output folder" in res.stderr


def test_a_file_given_as_the_output_folder_is_refused(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("")
    assert main(["reproduce", "table2", "--out", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_the_full_model_reports_its_progress():
    from padopt.design.evaluate import evaluate

    heard = []
    evaluate(plain_track(n_sleepers=16), None, fidelity="full", progress=heard.append)
    assert heard[0].startswith("full model: assembling")
    assert heard[-1].endswith("/".join([heard[-1].split()[-1].split("/")[1]] * 2))  # last: all unit loads solved


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc, where nobody can create files")
@pytest.mark.parametrize("argv", [["optimise", "cn18", "--method", "convex", "--out", "/proc/padopt-run"],
                                  ["stiffness", "cn18", "--out", "/proc/padopt-k.csv"]])
def test_a_folder_that_takes_no_files_is_refused_by_name(argv):
    res = _run(*argv)
    assert res.returncode == 2 and "cannot write" in res.stderr and argv[-1] in res.stderr


def test_confirm_refuses_an_unknown_irregularity_before_any_work(tmp_path):
    out = tmp_path / "dyn"
    start = time.perf_counter()
    res = _run("confirm", "original", "--irregularity", "no_such_spectrum", "--seeds", "3", "--out", out)
    assert res.returncode == 2 and "Traceback" not in res.stderr and "no_such_spectrum" in res.stderr
    assert not out.exists() and time.perf_counter() - start < 8.0
