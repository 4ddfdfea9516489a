"""The evaluation and ranking of `padopt confirm --model full` (issue 16 with issue 11's evaluation).

Glossary: Q the wheel's vertical force (N, sum over its two contact slots), Y its lateral force on the rail
(N), W/8 the static wheel load, fs the sampling frequency (Hz), P2 the maximum of Q after the P2 low-pass.

References: the evaluation of a full run (padopt.dynamics.full_evaluation.evaluate_full) is checked against
a second computation that applies padopt.dynamics.evaluation's filters directly to the full model's Q, Y
and car-body accelerations, each wheel placed by the car's wheel offsets (x_lead minus its distance behind
the leading wheelset) and cut to the panel after filtering the whole record. Both sum the same floating-point
numbers in the same order apart from the maximum's search, so they agree to rounding (rel 1e-12). The
ranking is checked against the order of the designs' own evaluated numbers (1 seed: the means decide).
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from padopt.design.model import Design
from padopt.dynamics.evaluation import (
    load_evaluation,
    lowpass_sos,
    weighted,
    weighting_sos,
    zero_phase,
)
from padopt.dynamics.full_evaluation import LATERAL_METRICS, evaluate_full, metric_names
from padopt.dynamics.full_model import run_full_case
from padopt.dynamics.irregularity import irregularity_source
from padopt.dynamics.vehicle import load_vehicle
from padopt.dynamics.vehicle_full import FULL_DOF_NAMES
from padopt.layout.load import load_layout
from padopt.workflows.confirm import summary_ranges
from padopt.workflows.confirm_full import confirm_full

RANGES = {"turnout": (6.0, 54.0), "plain_before": (-9.0, 6.0)}  # summary_ranges of the plain layout (m)


@pytest.fixture(scope="module")
def plain():
    return load_layout("plain")


@pytest.fixture(scope="module")
def run(plain):
    """The full model on plain track over seed 3 of german_low (cross level: lateral forces), leading
    wheelset 25-28 m, so the rear wheelset (20 m behind) crosses from plain_before into turnout."""
    return run_full_case(plain, "original", 250.0, irregularity=irregularity_source("german_low").realise(3),
                         lead_start_m=25.0, lead_end_m=28.0)


@pytest.fixture(scope="module")
def evaluated(run):
    return evaluate_full(run, RANGES, load_vehicle("crh2"))


def _wheel_x(r) -> np.ndarray:
    """(n, 8) x of every wheel (m): the leading wheelset's x less each wheelset's distance behind it."""
    offsets = load_vehicle("crh2").wheel_offsets_m()
    return np.repeat(r.x_lead[:, None] - (offsets[0] - offsets)[None, :], 2, axis=1)


def _side_max(signal: np.ndarray, wx: np.ndarray, wheels, a: float, b: float) -> float:
    return max(signal[(wx[:, w] >= a) & (wx[:, w] < b), w].max() for w in wheels
               if ((wx[:, w] >= a) & (wx[:, w] < b)).any())


def test_ranges_are_those_of_the_confirmation(plain):
    assert summary_ranges(plain) == RANGES


def test_full_evaluation_of_the_wheel_forces_equals_the_filters_applied_to_them_directly(run, evaluated):
    s = load_evaluation()
    fs = 1.0 / (run.t[1] - run.t[0])
    Q = run.wheels()["Q_N"]
    wx = _wheel_x(run)
    p2 = np.column_stack([zero_phase(Q[:, w], lowpass_sos(s.p2.cutoff_Hz, s.p2.order, fs)) for w in range(8)])
    q20 = np.column_stack([zero_phase(Q[:, w], lowpass_sos(20.0, 4, fs)) for w in range(8)])
    assert Q.std() > 0.05 * run.static_wheel_load_N  # the irregularity drives the forces
    for panel, (a, b) in RANGES.items():
        e = evaluated[panel]
        for prefix, wheels in (("", range(1, 8, 2)), ("other_side_", range(0, 8, 2))):
            assert e[prefix + "force_max_kN"] == pytest.approx(_side_max(Q, wx, wheels, a, b) / 1e3, rel=1e-12)
            assert e[prefix + "P2_kN"] == pytest.approx(_side_max(p2, wx, wheels, a, b) / 1e3, rel=1e-12)
            assert e[prefix + "Q20_max_kN"] == pytest.approx(_side_max(q20, wx, wheels, a, b) / 1e3, rel=1e-12)
            low = -_side_max(-Q, wx, wheels, a, b)
            assert e[prefix + "unloading_rate_max"] == pytest.approx(1 - low / run.static_wheel_load_N, rel=1e-12)
            assert e[prefix + "P1_kN"] is None  # plain track: no second rail, no load transfer


def test_full_evaluation_weights_the_car_bodys_vertical_acceleration_by_the_leading_wheelsets_x(run, evaluated):
    s = load_evaluation()
    fs = 1.0 / (run.t[1] - run.t[0])
    acc = weighted(run.qdd[:, FULL_DOF_NAMES.index("carbody_bounce")], weighting_sos(s.comfort, fs))
    a, b = RANGES["turnout"]
    sel = (run.x_lead >= a) & (run.x_lead < b)
    assert evaluated["turnout"]["carbody_acc_weighted_max_m_s2"] == pytest.approx(np.abs(acc[sel]).max(), rel=1e-12)
    assert "carbody_acc_weighted_max_m_s2" not in evaluated["plain_before"]  # the leading wheelset never there


def test_full_evaluation_reports_y_over_q_and_lateral_force_of_each_side(run, evaluated):
    w = run.wheels()
    wx = _wheel_x(run)
    yq = np.where(np.isfinite(w["Y_over_Q"]), w["Y_over_Q"], -np.inf)
    for panel, (a, b) in RANGES.items():
        for prefix, wheels in (("", range(1, 8, 2)), ("other_side_", range(0, 8, 2))):
            e = evaluated[panel]
            assert e[prefix + "derailment_coefficient_max"] == pytest.approx(_side_max(yq, wx, wheels, a, b),
                                                                             rel=1e-12)
            assert e[prefix + "lateral_force_max_kN"] == pytest.approx(
                _side_max(np.abs(w["Y_N"]), wx, wheels, a, b) / 1e3, rel=1e-12)
    assert evaluated["turnout"]["lateral_force_max_kN"] > 0.5  # the cross level pushes the wheelsets (kN)


def test_full_evaluation_filters_y_and_q_before_their_ratio(run, evaluated):
    fs = 1.0 / (run.t[1] - run.t[0])
    w = run.wheels()
    sos = lowpass_sos(20.0, 4, fs)  # the evaluation file's force filter Q20
    Y = np.column_stack([zero_phase(w["Y_N"][:, i], sos) for i in range(8)])
    Q = np.column_stack([zero_phase(w["Q_N"][:, i], sos) for i in range(8)])
    wx = _wheel_x(run)
    a, b = RANGES["turnout"]
    e = evaluated["turnout"]
    assert e["derailment_coefficient_Q20_max"] == pytest.approx(_side_max(Y / Q, wx, range(1, 8, 2), a, b), rel=1e-12)
    assert e["other_side_lateral_force_Q20_max_kN"] == pytest.approx(
        _side_max(np.abs(Y), wx, range(0, 8, 2), a, b) / 1e3, rel=1e-12)
    assert e["derailment_coefficient_Q20_max"] < e["derailment_coefficient_max"]


def _designs(plain):
    """Two designs of the plain track's plates: half and twice the ordinary plate pad modulus (N/m per m)."""
    k = plain.plates[0].pad_modulus
    return [Design("soft", (), (), default_pad_modulus=0.5 * k), Design("stiff", (), (), default_pad_modulus=2.0 * k)]


@pytest.fixture(scope="module")
def ranked(plain, tmp_path_factory):
    out = tmp_path_factory.mktemp("full_rank")
    kw = {"layout": plain, "irregularity": "german_low", "seeds": [3], "lead_start_m": 30.0, "lead_end_m": 31.5,
          "n_jobs": 1, "out_dir": out}
    return out, kw, confirm_full(_designs(plain), **kw)


def test_the_full_ranking_orders_the_designs_by_their_evaluated_p2(ranked):
    _, _, s = ranked
    p2 = {d: s["cases"][f"{d}_s3"]["evaluation"]["turnout"]["P2_kN"] for d in ("soft", "stiff")}
    rank = s["ranking"]["panels"]["turnout"]
    assert abs(p2["soft"] - p2["stiff"]) > 0.1  # the pads move P2 (kN): the order means something
    assert s["ranking"]["criteria"] == ["P2_kN", "carbody_acc_weighted_max_m_s2"]
    assert rank["order"] == sorted(p2, key=p2.get)
    assert s["designs"]["soft"]["panels"]["turnout"]["P2_kN"]["mean"] == pytest.approx(p2["soft"], rel=1e-12)


def test_a_lateral_quantity_ranks_the_designs_of_the_full_model(ranked):
    out, kw, first = ranked
    s = confirm_full(_designs(kw["layout"]), **{**kw, "out_dir": out}, rank_by="derailment_coefficient_max")
    assert s["reused"] == list(first["cases"])  # the ranking criteria are not in the resume key
    yq = {d: s["cases"][f"{d}_s3"]["evaluation"]["turnout"]["derailment_coefficient_max"] for d in ("soft", "stiff")}
    assert yq["soft"] != yq["stiff"]
    assert s["ranking"]["panels"]["turnout"]["order"] == sorted(yq, key=yq.get)
    assert json.loads((out / "summary.json").read_text())["meta"]["rank_by"] == ["derailment_coefficient_max"]


def test_every_lateral_metric_is_in_each_run_evaluation(ranked):
    _, _, s = ranked
    e = s["cases"]["soft_s3"]["evaluation"]["turnout"]
    assert set(LATERAL_METRICS) <= set(e) and "P2_kN" in e and "over_limit" in e
    assert set(metric_names(load_evaluation())) <= set(e)  # every rankable name is reported


def cli(*args):
    return subprocess.run([sys.executable, "-m", "padopt.cli", "confirm", *args], check=False, capture_output=True,
                          text=True)


def test_a_bad_rank_by_of_the_full_model_exits_2_naming_the_option(tmp_path):
    res = cli("original", "--model", "full", "--rank-by", "P2_kN,no_such_metric", "--out", str(tmp_path / "r"))
    assert res.returncode == 2 and "--rank-by" in res.stderr and "no_such_metric" in res.stderr
    assert "derailment_coefficient_max" in res.stderr  # the list of choices names the lateral metrics
    assert "Traceback" not in res.stderr and not (tmp_path / "r").exists()


def test_a_lateral_metric_is_refused_by_the_vertical_model(tmp_path):
    res = cli("original", "--model", "vertical", "--rank-by", "derailment_coefficient_max", "--out", str(tmp_path / "r"))
    assert res.returncode == 2 and "--rank-by" in res.stderr and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_the_cli_ranks_the_full_model_by_a_lateral_metric(tmp_path):
    out = tmp_path / "full"
    res = cli("original", "--model", "full", "--rank-by", "derailment_coefficient_Q20_max,P2_kN", "--out", str(out),
              "--quiet", "--jobs", "1")
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["ranking"]["criteria"] == ["derailment_coefficient_Q20_max", "P2_kN"]
    assert list(s["ranking"]["panels"]) == ["switch", "closure", "crossing"]
    assert all(r["order"] == ["original"] for r in s["ranking"]["panels"].values())  # uniform is not ranked
    assert "ranking by derailment_coefficient_Q20_max (-), then P2 (kN)" in res.stdout
