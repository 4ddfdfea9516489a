"""The ordinary-track target is the layout's own plain track: a plain track of any parameters deviates 0 %
from its own target, and a turnout whose approach changes gets a target that follows it."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from padopt.cli import main
from padopt.design.metrics import plain_stiffness_at, profile_metrics
from padopt.design.model import plate_moduli
from padopt.fe.evaluator import Evaluator
from padopt.layout.load import load_layout
from padopt.layout.plain import ordinary_track_of, plain_track


@pytest.mark.parametrize("params", [
    {"ballast_modulus": 80e6},
    {"pitch": 0.65, "rail_pad": 150e6},
    {"rail": "CN60AT", "sleeper_length": 2.5, "plate_length": 0.4},
])
def test_plain_track_of_any_parameters_deviates_zero_from_its_own_target(params):
    lay = plain_track(n_sleepers=80, **params)
    metrics = profile_metrics(Evaluator(lay).profile(plate_moduli(None, lay)), lay)
    # the target is the same track's middle bay; the inside points are >= 10 pitches from the ends, where
    # the end effect of a beam on elastic supports has decayed below 1e-6
    assert metrics["max_deviation_from_plain_pct"] < 1e-4


def test_ordinary_track_of_a_plain_track_is_its_own_parameters():
    lay = plain_track(n_sleepers=40, pitch=0.65, rail_pad=150e6, ballast_modulus=80e6, sleeper_length=2.5)
    ordinary = ordinary_track_of(lay)
    assert (ordinary.pitch, ordinary.rail_pad, ordinary.ballast_modulus) == (0.65, 150e6, 80e6)
    assert ordinary.sleeper_length == pytest.approx(2.5, rel=1e-15)


def test_turnout_target_follows_its_ballast():
    cn18 = load_layout("cn18")
    soft = replace(cn18, sleepers=tuple(replace(s, ballast_modulus=80e6) for s in cn18.sleepers))
    x = np.array([s.x for s in cn18.sleepers if s.x < cn18.turnout_front][-5:])  # above front sleepers
    own = plain_track(n_sleepers=60, ballast_modulus=80e6)
    mid = own.sleepers[30].x
    p = Evaluator(own).profile(plate_moduli(None, own)).routes["main"]["stock"]
    k_own = p.stiffness[np.argmin(np.abs(p.x - mid))]
    np.testing.assert_allclose(plain_stiffness_at(soft, x), k_own, rtol=1e-12)
    assert plain_stiffness_at(soft, x)[0] < 0.95 * plain_stiffness_at(cn18, x)[0]


def test_stiffness_json_reports_the_ordinary_track_reference_per_rail(capsys):
    assert main(["stiffness", "plain", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for side in ("stock", "inner"):
        entry = out["main"][side]
        assert entry["max_deviation_from_plain_pct"] < 1e-4
        assert entry["plain_reference_kN_per_mm"] == pytest.approx(entry["mean_kN_per_mm"], rel=1e-6)
