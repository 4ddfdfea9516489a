"""The equivalent conicity (EN 15302: the cone with the same kinematic wavelength) and `padopt profiles
conicity`. Known answers: a cone of slope g has conicity g; a conical wheel on the R300 crown has the closed
form g / (1 - g (r0 + R) / a) (tests/test_contact_geometry.py); LMA on CN60 1:40 is published at about 0.04."""
import json
import subprocess
import sys

import numpy as np
import pytest

import padopt.dynamics.contact_geometry as cg
from padopt.dynamics.conicity import conicity
from padopt.dynamics.profiles import profile_from_points

Y = np.linspace(-0.010, 0.010, 81)


@pytest.mark.parametrize("slope", [0.025, 0.05, 0.2])
def test_a_cone_has_its_slope_as_en15302_conicity(slope):
    assert cg.en15302_conicity(Y, 2.0 * slope * Y, 0.003) == pytest.approx(slope, rel=1e-9)


def test_the_kinematic_wavelength_of_a_cone_is_klingels():
    L = cg.kinematic_wavelength_m(Y, 2.0 * 0.05 * Y, 0.003, 0.43, 0.7465)
    assert L == pytest.approx(2.0 * np.pi * np.sqrt(0.43 * 0.7465 / 0.05), rel=1e-8)


def test_a_conical_wheel_on_cn60_gives_the_closed_form():
    y = np.linspace(-0.040, 0.060, 401)
    cone = cg.Wheelset(profile_from_points(y, 0.025 * y, name="cone", kind="wheel", frame="wheel"))
    dr = cg.rolling_radius_difference(cone, cg.plain_track("rail_cn60"), Y)
    known = 0.025 / (1.0 - 0.025 * (0.43 + 0.300) / cone.taping_half_span_m)
    assert cg.en15302_conicity(Y, dr, 0.003) == pytest.approx(known, rel=0.002)  # measured 4e-4


def test_lma_on_cn60_is_near_the_published_value_and_the_harmonic_linearisation():
    c = conicity("wheel_lma", "rail_cn60")
    assert 0.03 <= c.en15302 <= 0.05  # published about 0.04 (docs/profiles.md)
    assert c.en15302 == pytest.approx(c.harmonic, rel=0.02)  # the describing function of the same curve (1.2 %)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "padopt.cli", "profiles", "conicity", *args], check=False,
                          capture_output=True, text=True)


def test_the_cli_prints_the_conicity_and_writes_the_plot(tmp_path):
    plot = tmp_path / "dr.png"
    res = _cli("wheel_lma", "rail_cn60", "--amplitude-mm", "3", "--plot", str(plot), "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["conicity_en15302"] == pytest.approx(conicity("wheel_lma", "rail_cn60").en15302, rel=1e-12)
    assert out["wrote"] == [str(plot)] and plot.stat().st_size > 0
    assert len(out["y_mm"]) == len(out["delta_r_mm"])


@pytest.mark.parametrize("args, named", [
    (["wheel_lma", "rail_cn60", "--amplitude-mm", "0"], "--amplitude-mm"),
    (["wheel_lma", "rail_cn60", "--gauge-mm", "nan"], "--gauge-mm"),
    (["wheel_lma", "no_such_rail"], "no_such_rail"),
])
def test_bad_conicity_input_exits_2_naming_it(args, named):
    res = _cli(*args)
    assert res.returncode == 2 and named in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("argument", ["amplitude_m", "gauge_m", "back_to_back_m", "inclination"])
def test_a_nan_argument_is_refused_by_its_own_name(argument):
    from padopt.errors import InputError
    with pytest.raises(InputError, match=argument):
        conicity("wheel_lma", "rail_cn60", **{argument: float("nan")})
