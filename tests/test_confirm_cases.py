"""Operating cases of `padopt confirm` (issue 15, item 5): several speeds, the diverging route at its permitted
speed, the trailing direction. Each (design, speed, route, direction, seed) is a run resumed by its content key;
bad options are refused before any work. Expected values come from symmetry (a trailing run on a plain track
symmetric about its centre is the mirror image of the facing run), the layout's routes and the data file."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from padopt.dynamics.cases import Case, case_track, design_case
from padopt.dynamics.coupled import prepare, run_span
from padopt.dynamics.operating import OperatingCase, operating_cases, parse_speeds
from padopt.dynamics.track import extend_layout, load_track_dynamics
from padopt.errors import InputError
from padopt.io.confirm_report import ranking_table
from padopt.layout.load import load_layout
from padopt.workflows.confirm import CaseRun, RunSettings, case_key, confirm

SHORT = {"n_jobs": 2, "lead_start_m": -17.0, "lead_end_m": -16.5, "progress": False, "figures": False}


@pytest.fixture(scope="module")
def plain_track_model():
    lay = load_layout("plain")
    return case_track(design_case(None, lay), lay)


def _force_statistics(result) -> np.ndarray:
    """(4, 8): max, min, mean and standard deviation over the run of each wheel's force (N)."""
    F = np.stack([result.wheel_force(w) for w in range(len(result.P0))])
    return np.stack([F.max(axis=1), F.min(axis=1), F.mean(axis=1), F.std(axis=1)])


def test_trailing_on_a_symmetric_plain_track_gives_the_facing_wheel_forces(plain_track_model):
    # The plain track (sleepers every 0.6 m from 0.3 to 59.7 m, approaches to -39 and 99 m) is symmetric about
    # its centre, 30 m, so the trailing run (rear to front, mirrored about the centre) is the facing run seen in
    # a mirror: each wheel's force statistics (max, min, mean, std) must agree to the solver's accuracy. That
    # accuracy is measured, not guessed: the facing run at dt and dt/2 differs by d (82 N seen), so the
    # time-discretisation error of the dt run is (4/3) d (Richardson, second order). Seen: 8e-8 N.
    track = plain_track_model
    span = {"lead_start_m": 20.0, "lead_end_m": 26.0}
    facing = prepare(track, direction="facing", **span).run()
    half = prepare(track, direction="facing", dt=0.5 * track.params.time_step_s, **span).run()
    trailing = prepare(track, direction="trailing", **span).run()
    tolerance = 4.0 / 3.0 * np.abs(_force_statistics(facing) - _force_statistics(half)).max()
    assert tolerance > 0
    assert np.abs(_force_statistics(trailing) - _force_statistics(facing)).max() <= tolerance
    # the trailing car runs from 40 to 34 m, its other wheelsets 2.5, 17.5 and 20 m behind it (at larger x)
    assert trailing.x_lead[0] == pytest.approx(40.0) and trailing.x_lead[-1] == pytest.approx(34.0)
    np.testing.assert_allclose(trailing.wheel_x()[0, ::2] - trailing.x_lead[0], [0.0, 2.5, 17.5, 20.0])
    np.testing.assert_allclose(facing.wheel_x()[0, ::2] - facing.x_lead[0], [0.0, -2.5, -17.5, -20.0])


def test_the_trailing_span_is_the_facing_span_mirrored_about_the_turnout_centre():
    lay = load_layout("cn18")  # front 0, rear 69 m: centre 34.5 m
    assert run_span(lay, "facing", -20.0, 95.0) == (-20.0, 95.0)
    assert run_span(lay, "trailing", -20.0, 95.0) == (89.0, -26.0)
    with pytest.raises(InputError, match="direction: must be one of facing, trailing"):
        run_span(lay, "sideways", -20.0, 95.0)


def test_the_diverging_case_runs_the_diverging_routes_rails():
    # The diverging route: the right (reported, switch-rail side) wheels on straight_stock, the curved switch
    # and closure rails, the left wing rail and the point rails to the diverging rear rail; the left wheels on
    # the curved stock rail; none on a main-line-only rail. Its rear rails are extended along their crossing
    # angle (1:18) on sleepers centred under them. Through the switch at 80 km/h the curved switch rail takes
    # load (the transfer from the stock rail).
    lay = load_layout("cn18")
    track = case_track(design_case(None, lay), lay, route="diverging")
    names = [r.name for r in track.rails]
    full = prepare(track, route="diverging", speed_kmh=80.0)
    used = {side: {names[i] for i in np.unique(full.schedule.rail[:, 2 * w:2 * w + 2]) if i >= 0}
            for w, side in ((1, "right"), (0, "left"))}
    assert used["right"] == {"straight_stock", "curved_switch", "curved_closure", "left_wing", "long_point",
                             "short_point", "rear_diverging_left"}
    assert used["left"] == {"curved_stock"}
    rear = track.layout.rail("rear_diverging_left")
    assert rear.x_end == pytest.approx(114.0)
    assert (rear.y_end - rear.seat_y[-1]) / (rear.x_end - track.layout.sleeper_x[rear.seat_sleepers[-1]]) \
        == pytest.approx(-1 / 18, rel=0.05)
    last = max(track.layout.sleepers, key=lambda s: s.x)
    mid = 0.5 * (rear.seat_y[-1] + track.layout.rail("curved_stock").seat_y[-1])
    assert 0.5 * (last.y_min + last.y_max) == pytest.approx(mid, abs=1e-9)
    r = prepare(track, route="diverging", speed_kmh=80.0, lead_start_m=5.0, lead_end_m=9.0).run()
    assert r.P[:, 3].max() > 10e3  # the right wheel of wheelset 1 bears on the curved switch rail


def test_the_diverging_route_runs_at_its_permitted_speed_from_the_track_data():
    assert load_track_dynamics().diverging_speed_kmh == 80.0
    ops = operating_cases(("main", "diverging"), ("facing", "trailing"), (200.0, 250.0), 80.0)
    assert [(o.route, o.direction, o.speed_kmh) for o in ops] == [
        ("main", "facing", 200.0), ("main", "facing", 250.0), ("main", "trailing", 200.0),
        ("main", "trailing", 250.0), ("diverging", "facing", 80.0), ("diverging", "trailing", 80.0)]
    assert ops[0].tag == "" and ops[1].tag == "main_facing_250kmh"


def test_the_resume_key_differs_between_operating_cases():
    lay = load_layout("cn18")
    settings = RunSettings(lay, load_track_dynamics(), None, None, "main", 250.0)
    case = Case("uniform")
    ops = [OperatingCase("main", "facing", 250.0), OperatingCase("main", "facing", 300.0, "t"),
           OperatingCase("main", "trailing", 250.0, "t"), OperatingCase("diverging", "facing", 80.0, "t")]
    keys = [case_key(CaseRun(case, None, op), {"layout": "cn18"}, "digest", settings) for op in ops]
    assert len(set(keys)) == len(keys)
    again = case_key(CaseRun(case, None, OperatingCase("main", "facing", 300.0, "other")), {"layout": "cn18"},
                      "digest", settings)
    assert again == keys[1]  # the key is the content, not the name


def test_more_speeds_reuse_the_speed_already_run_and_add_the_new_one(tmp_path):
    first = confirm([], out_dir=tmp_path / "run", speed_kmh=250.0, **SHORT)
    second = confirm([], out_dir=tmp_path / "run", speed_kmh="250,300", direction="both", **SHORT)
    assert list(first["cases"]) == ["uniform"]
    assert list(second["cases"]) == ["uniform", "uniform_main_facing_300kmh", "uniform_main_trailing_250kmh",
                                     "uniform_main_trailing_300kmh"]
    assert second["reused"] == ["uniform"] and second["cases"]["uniform"]["key"] == first["cases"]["uniform"]["key"]
    assert len({e["key"] for e in second["cases"].values()}) == 4
    assert {"meta", "cases", "reused", "designs", "ranking"} <= set(second)  # the keys of the first case
    assert second["meta"]["speed_kmh"] == 250.0 and second["meta"]["direction"] == "facing"
    trail = second["operating_cases"]["main_trailing_300kmh"]
    assert (trail["route"], trail["direction"], trail["speed_kmh"]) == ("main", "trailing", 300.0)
    assert trail["lead_start_m"] == pytest.approx(69.0 + 17.0) and trail["cases"] == ["uniform_main_trailing_300kmh"]
    assert second["cases"]["uniform_main_trailing_300kmh"]["operating"]["direction"] == "trailing"
    for name in second["cases"]:
        assert (tmp_path / "run" / f"timeseries_{name}.csv").exists()


def test_the_ranking_table_is_given_per_operating_case():
    row = {"design": "a", "rank": 1, "P2_kN": {"n": 1, "mean": 100.0}, "vs_next": None}
    ranking = {"criteria": ["P2_kN"], "panels": {"crossing": {"order": ["a"], "rows": [row]}}}
    ops = {label: {"route": route, "direction": d, "speed_kmh": v, "ranking": ranking}
           for label, route, d, v in (("main_facing_250kmh", "main", "facing", 250.0),
                                      ("diverging_trailing_80kmh", "diverging", "trailing", 80.0))}
    text = ranking_table({"meta": {}, "ranking": ranking, "operating_cases": ops})
    assert "main route, facing, 250 km/h:" in text and "diverging route, trailing, 80 km/h:" in text
    assert text.count("crossing  1    a") == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"speed_kmh": "abc"}, "speed_kmh: not a number: 'abc'"),
    ({"speed_kmh": 0.0}, "speed_kmh: must lie in"),
    ({"speed_kmh": "200,-250"}, "speed_kmh: must lie in"),
    ({"speed_kmh": float("nan")}, "speed_kmh: must lie in"),
    ({"speed_kmh": "250,,300"}, "speed_kmh: needs one or more speeds"),
    ({"speed_kmh": [250.0, 250.0]}, "speed_kmh: speed 250 km/h given twice"),
    ({"route": "siding"}, "route: 'siding' is not a route of layout 'cn18'"),
    ({"route": "both", "layout": "plain"}, "route: 'diverging' is not a route of layout 'plain'"),
    ({"direction": "backwards"}, "direction: must be one of facing, trailing, both"),
    ({"route": "diverging", "diverging_speed_kmh": -80.0}, "diverging_speed_kmh: must lie in"),
])
def test_bad_operating_options_are_refused_before_any_work(tmp_path, kwargs, message):
    out = tmp_path / "dyn"
    with pytest.raises(InputError, match=message):
        confirm(["original"], out_dir=out, progress=False, **kwargs)
    assert not out.exists()


@pytest.mark.parametrize("argv, option", [
    (["--speed", "abc"], "argument --speed"), (["--speed", "0"], "argument --speed"),
    (["--speed", "200,-5"], "argument --speed"), (["--speed", "nan"], "argument --speed"),
    (["--direction", "up"], "argument --direction"), (["--route", "siding"], "--route: 'siding'"),
    (["--route", "diverging", "--diverging-speed", "0"], "argument --diverging-speed"),
])
def test_the_cli_refuses_bad_operating_options_with_exit_2_and_no_traceback(tmp_path, argv, option):
    out = tmp_path / "dyn"
    run = subprocess.run([sys.executable, "-m", "padopt.cli", "confirm", "original", "--model", "vertical", "--out",
                          str(out), "--quiet", *argv], check=False, capture_output=True, text=True)
    assert run.returncode == 2 and option in run.stderr and "Traceback" not in run.stderr
    assert not out.exists()


def test_speed_lists_parse_as_the_cli_gives_them():
    assert parse_speeds("200, 250,300") == (200.0, 250.0, 300.0)
    assert parse_speeds(250) == (250.0,) and parse_speeds([160, 200.5]) == (160.0, 200.5)


def test_the_main_route_extension_is_unchanged_by_the_angled_one():
    # Only rails that leave the model at an angle are extended at their slope: the main line's extension keeps
    # every new seat at its end seat's y and the new sleepers at the template's position.
    lay = load_layout("cn18")
    ext = extend_layout(lay, 45.0, "main")
    template = min(lay.sleepers, key=lambda s: s.x)
    for s in ext.sleepers:
        if s.x < lay.x_min or s.x > lay.x_max:
            assert (s.y_min, s.y_max) == (template.y_min, template.y_max)
    assert set(ext.rail("straight_stock").seat_y[:51]) == {lay.rail("straight_stock").seat_y[0]}
    assert set(ext.rail("rear_main_right").seat_y[-51:]) == {lay.rail("rear_main_right").seat_y[-1]}
