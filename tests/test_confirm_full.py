"""`padopt confirm --model full`: the full vehicle-turnout model behind the confirm command. What it cannot
run yet is refused up front, naming the option; a run writes its summary and one time series per case."""
import json
import subprocess
import sys

import pytest

from padopt.errors import InputError
from padopt.workflows.confirm_full import check_full_options


def cli(*args):
    return subprocess.run([sys.executable, "-m", "padopt.cli", "confirm", *args], check=False, capture_output=True,
                          text=True)


@pytest.mark.parametrize("option, value, entry", [("route", "sideways", "route"),
                                                  ("direction", "sideways", "direction"),
                                                  ("irregularity", "no_such_spectrum", "irregularity"),
                                                  ("seeds", 3, "seeds")])
def test_what_the_full_model_cannot_run_is_refused_by_name(option, value, entry):
    kwargs = {"route": "main", "direction": "facing", "irregularity": None, "seeds": 1, option: value}
    with pytest.raises(InputError) as exc:
        check_full_options(**kwargs)
    assert exc.value.entry == entry


@pytest.mark.parametrize("route", ["main", "diverging", "both"])
def test_the_full_model_accepts_the_main_and_the_diverging_route(route):
    assert check_full_options(route, "facing", None, 1)[0] == ("facing",)


def test_the_full_model_accepts_trailing_and_seeds_of_a_spectrum():
    directions, irr, seeds = check_full_options("main", "both", "german_low", 3)
    assert directions == ("facing", "trailing") and irr.is_random and seeds == [1, 2, 3]


@pytest.mark.parametrize("argv, option", [(["--route", "sideways"], "--route"),
                                          (["--rank-by", "no_such_metric"], "--rank-by"),
                                          (["--route", "diverging", "--diverging-speed", "0"], "--diverging-speed"),
                                          (["--seeds", "2"], "--seeds")])
def test_the_cli_refuses_what_the_full_model_cannot_run_with_exit_2_before_any_work(tmp_path, argv, option):
    res = cli("original", "--model", "full", *argv, "--out", str(tmp_path / "run"))
    assert res.returncode == 2 and option in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_full_run_writes_the_panels_and_a_time_series_per_case(tmp_path):
    out = tmp_path / "full"
    res = cli("original", "--model", "full", "--out", str(out), "--quiet", "--jobs", "1")
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    p = s["cases"]["original"]["panels"]["crossing"]
    assert s["model"] == "full" and p["wheel_force_max_kN"] > 61.7 > p["wheel_force_min_kN"]  # about W/8
    assert 0 <= p["derailment_coefficient_max"] < 0.8 and (out / "timeseries_original.csv").is_file()
    assert list(s["cases"]) == ["uniform", "original"]  # the same case set as the vertical confirmation
