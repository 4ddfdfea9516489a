"""Operating cases of the full vehicle-turnout model (issue 16): irregularities with seeds, the trailing
direction, the resume by content key and the uniform reference of `padopt confirm --model full`.

References and tolerances:
- irregularity: the vertical model (padopt.dynamics.coupled, an independent implementation of the vertical
  contact and the same track) on the same seed's profile. The two cars agree in their vertical DOFs and the
  contacts differ (profile Hertz against the conical wheel; docs/full_dynamics.md), so the irregularity's
  wheel forces agree in shape (correlation > 0.99 per wheel, seen 0.993 at least over 12 m, 0.996 over 20 m),
  in size (standard deviation within 3 %, seen 2.7 % at most) and pointwise within 5 % of the static wheel
  load (seen 3.9 %);
- trailing: on the plain track, symmetric about its centre (30 m), a trailing run over the mirrored profile
  is the mirror image of the facing run: each wheel's force statistics agree to the solver's accuracy,
  measured as (4/3) |facing(dt) - facing(dt/2)| (Richardson, second order), separately for Q and Y;
- statistics over seeds: numpy's mean and standard deviation (ddof 1) of the runs' values.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from padopt.dynamics.cases import case_track, design_case
from padopt.dynamics.coupled import prepare
from padopt.dynamics.full_model import run_full_case
from padopt.dynamics.irregularity import irregularity_source, profile_from_arrays
from padopt.layout.load import load_layout
from padopt.workflows.confirm_full import confirm_full


@pytest.fixture(scope="module")
def plain():
    return load_layout("plain")


def test_seed_k_gives_the_full_model_the_vertical_models_wheel_forces(plain):
    profile = irregularity_source("german_low").realise(3)
    span = {"lead_start_m": 10.0, "lead_end_m": 22.0}
    full = run_full_case(plain, "original", 250.0, irregularity=profile, **span)
    vertical = prepare(case_track(design_case("original", plain), plain), speed_kmh=250.0, irregularity=profile,
                       **span).run()
    Q = full.wheels()["Q_N"][1:]
    P = vertical.P.reshape(vertical.P.shape[0], 8, 2).sum(axis=2)[1:]
    W8 = full.static_wheel_load_N
    corr = [np.corrcoef(Q[:, w], P[:, w])[0, 1] for w in range(8)]
    ratio = Q.std(axis=0) / P.std(axis=0)
    print(f"\nfull against vertical on seed 3: correlation {min(corr):.4f}, std ratio {ratio.min():.3f}-"
          f"{ratio.max():.3f}, max difference {np.abs(Q - P).max() / W8:.3f} W/8")
    assert P.std(axis=0).min() > 0.1 * W8  # the irregularity drives the forces, not the sleeper bays
    assert min(corr) > 0.99 and np.abs(ratio - 1.0).max() < 0.03 and np.abs(Q - P).max() < 0.05 * W8


def _statistics(r) -> tuple[np.ndarray, np.ndarray]:
    """(Q, Y) statistics (4, 8): max, min, mean and standard deviation over the run of each wheel (N)."""
    w = r.wheels()
    return tuple(np.stack([a.max(0), a.min(0), a.mean(0), a.std(0)]) for a in (w["Q_N"][1:], w["Y_N"][1:]))


def test_trailing_over_the_mirrored_profile_is_the_mirror_image_of_facing(plain):
    # cross level (left and right rails differ) rolls and shifts the wheelsets: the creep forces, the lateral
    # track and the contact geometry all take part, so a wrong sign for -x travel would show in Y.
    profile = irregularity_source("german_low").realise(1)
    c2 = plain.turnout_front + plain.turnout_rear  # twice the centre, 60 m
    x = profile.x_m[(profile.x_m > -60.0) & (profile.x_m < 120.0)]
    mirrored = profile_from_arrays(c2 - x[::-1], profile.at("left", x)[::-1], profile.at("right", x)[::-1])
    span = {"lead_start_m": 20.0, "lead_end_m": 26.0}
    facing = run_full_case(plain, "original", 250.0, irregularity=profile, **span)
    half = run_full_case(plain, "original", 250.0, irregularity=profile, dt=5e-5, **span)
    trailing = run_full_case(plain, "original", 250.0, irregularity=mirrored, direction="trailing", **span)
    (qf, yf), (qh, yh), (qt, yt) = _statistics(facing), _statistics(half), _statistics(trailing)
    tol_q, tol_y = 4.0 / 3.0 * np.abs(qf - qh).max(), 4.0 / 3.0 * np.abs(yf - yh).max()
    print(f"\ntrailing - facing: Q {np.abs(qt - qf).max():.2f} N (tolerance {tol_q:.0f}), "
          f"Y {np.abs(yt - yf).max():.1f} N (tolerance {tol_y:.0f}), |Y| max {np.abs(yf[:2]).max():.0f} N")
    assert np.abs(yf[:2]).max() > 1e3  # lateral forces well above the centred run's 0.36 kN
    assert np.abs(qt - qf).max() <= tol_q and np.abs(yt - yf).max() <= tol_y
    assert trailing.x_lead[0] == pytest.approx(40.0) and trailing.x_lead[-1] == pytest.approx(34.0)


def test_runs_resume_by_content_and_seeds_are_summarised_per_design(tmp_path, plain):
    out = tmp_path / "full"
    kw = {"layout": plain, "irregularity": "german_low", "seeds": 2, "lead_start_m": 20.0, "lead_end_m": 20.5,
          "n_jobs": 1}
    first = confirm_full([], out_dir=out, **kw)
    assert list(first["cases"]) == ["uniform_s1", "uniform_s2"] and first["reused"] == []
    values = [first["cases"][n]["panels"]["all"]["wheel_force_max_kN"] for n in ("uniform_s1", "uniform_s2")]
    st = first["maxima"]["uniform"]["panels"]["all"]["wheel_force_max_kN"]
    assert st["n"] == 2 and st["mean"] == pytest.approx(np.mean(values), rel=1e-12)
    assert st["std"] == pytest.approx(np.std(values, ddof=1), rel=1e-12) and st["std"] > 0
    # an interrupted run: the summary holds one finished run; the re-run computes only the other
    summary = json.loads((out / "summary.json").read_text())
    del summary["cases"]["uniform_s2"]
    (out / "summary.json").write_text(json.dumps(summary))
    again = confirm_full([], out_dir=out, **kw)
    assert again["reused"] == ["uniform_s1"]
    assert again["cases"]["uniform_s1"]["key"] == first["cases"]["uniform_s1"]["key"]
    assert again["cases"]["uniform_s2"]["key"] == first["cases"]["uniform_s2"]["key"]
    assert confirm_full([], out_dir=out, **kw)["reused"] == ["uniform_s1", "uniform_s2"]
    rigid = confirm_full([], out_dir=out, lateral_flexible=False, **kw)  # a model option is in the key
    assert rigid["reused"] == [] and rigid["model"] == "full"
    for name in ("uniform_s1", "uniform_s2"):
        assert (out / f"timeseries_{name}.csv").is_file()
    assert (out / "irregularity_s1.csv").is_file() and not list(out.glob(".*partial*"))
