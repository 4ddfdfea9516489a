"""The layout data model, the cn18 geometry and the validation of layout files.

Geometry symbols: g gauge (m), R lead-curve radius (m), x_T switch toe (m), h half head width (m)."""
import math
import subprocess
import sys
from dataclasses import fields, replace

import numpy as np
import pytest

import padopt
from padopt.errors import InputError
from padopt.layout import cn18 as gen
from padopt.layout.export import layout_to_toml, number
from padopt.layout.load import builtin_path, load_layout
from padopt.layout.units import UNITS

G, R, A, H = 1.435, 1100.0, 31.729, 0.0365


def rail(layout, name):
    return layout.rail(name)


def seat_y(layout, name, sleeper):
    r = layout.rail(name)
    return r.seat_y[r.seat_sleepers.index(sleeper)]


# ---- geometry -----------------------------------------------------------------------------------------
def test_cn18_has_115_turnout_sleepers_at_0_6_m_over_69_m(cn18):
    inside = [s for s in cn18.sleepers if 1 <= s.number <= 115]
    assert len(inside) == 115
    assert np.allclose(np.diff([s.x for s in inside]), 0.6)
    assert cn18.turnout_rear - cn18.turnout_front == pytest.approx(69.0)


def test_cn18_has_at_least_15_m_of_plain_track_at_each_end(cn18):
    assert cn18.x_min <= -15.0 + 1e-9
    assert cn18.x_max >= 69.0 + 15.0 - 1e-9


def test_crossing_angle_is_atan_1_over_18_within_0_1_percent(cn18):
    # the diverging left rail behind the lead curve: slope from its seats on the last approach sleepers
    r = cn18.rail("rear_diverging_left")
    xs = np.array([cn18.sleeper(n).x for n in r.seat_sleepers[-10:]])
    ys = np.array(r.seat_y[-10:])
    slope = -np.polyfit(xs, ys, 1)[0]
    assert math.atan(slope) == pytest.approx(math.atan(1 / 18), rel=1e-3)


def test_mathematical_crossing_point_follows_from_front_length_and_gauge():
    a = math.atan(1 / 18)
    # rear tangent of the diverging left gauge line (offset g/2 from the centreline through the turnout
    # centre at x = A) meets the main right gauge line y = -g/2
    t = (G / 2) * (1 + math.cos(a)) / math.sin(a)
    expected = A + t * math.cos(a) + (G / 2) * math.sin(a)
    assert gen.Geometry().mathematical_crossing_x == pytest.approx(expected, abs=1e-9)
    assert expected == pytest.approx(57.6, abs=0.1)  # the reference's derived value


def test_rails_cross_where_the_lead_curve_meets_the_main_gauge_line():
    x_t = A - R * math.tan(math.atan(1 / 18) / 2)
    # circle of radius R + g/2 about (x_T, -R) reaches y = -g/2 at x_T + sqrt(2 R g)
    assert gen.Geometry().crossing_x == pytest.approx(x_t + math.sqrt(2 * R * G), abs=1e-6)


@pytest.mark.parametrize("sleeper", [20, 45, 70, 88])
def test_closure_and_switch_rail_positions_follow_the_lead_curve(cn18, sleeper):
    x = cn18.sleeper(sleeper).x
    x_t = A - R * math.tan(math.atan(1 / 18) / 2)
    y_gauge = -R + math.sqrt((R + G / 2) ** 2 - (x - x_t) ** 2)  # diverging left gauge line
    name = "curved_switch" if x < 34.8 else "curved_closure"
    expected = y_gauge + H if name == "curved_closure" else (G / 2 + H) - max(0.10, G / 2 - y_gauge)
    assert seat_y(cn18, name, sleeper) == pytest.approx(expected, abs=1e-5)


def test_curved_stock_rail_follows_the_inner_circle_of_the_lead_curve(cn18):
    x_t = A - R * math.tan(math.atan(1 / 18) / 2)
    for n in (30, 60, 90):
        x = cn18.sleeper(n).x
        y = -R + math.sqrt((R - G / 2) ** 2 - (x - x_t) ** 2) - H
        assert seat_y(cn18, "curved_stock", n) == pytest.approx(y, abs=1e-5)


def test_sleepers_are_perpendicular_to_the_main_line_and_grow_towards_the_rear(cn18):
    lengths = [cn18.sleeper(n).length for n in range(1, 116)]
    assert lengths[0] == pytest.approx(2.7, abs=0.11)
    assert all(b >= a - 1e-9 for a, b in zip(lengths, lengths[1:]))
    assert lengths[-1] > 4.0


def test_cn18_has_the_shared_plates_the_reference_names(cn18):
    kinds = {}
    for p, kind in zip(cn18.plates, cn18.plate_kinds()):
        kinds.setdefault(kind, set()).add(p.sleeper)
    assert set(range(3, 59)) <= kinds["stock+switch"]
    assert set(range(80, 93)) == kinds["closure+closure"]
    assert set(range(85, 99)) == kinds["stock+check"]
    assert set(range(97, 115)) <= kinds["wing+point"]
    assert max(len(p.rails) for p in cn18.plates if p.sleeper in range(101, 115)) == 4


def test_cn18_has_spacer_blocks_between_closure_point_and_wing_rails(cn18):
    pairs = {frozenset(b.rails) for b in cn18.spacer_blocks}
    assert frozenset({"curved_closure", "straight_closure"}) in pairs
    assert frozenset({"long_point", "short_point"}) in pairs
    assert frozenset({"left_wing", "long_point"}) in pairs


def test_both_routes_have_a_stock_and_an_inner_rail_everywhere(cn18):
    for route in ("main", "diverging"):
        r = cn18.routes[route]
        for side in ("stock", "inner"):
            for x in np.arange(-15, 84, 0.15):
                assert r.rail_at(side, float(x))


def test_shipped_cn18_file_is_what_the_generator_writes():
    assert builtin_path("cn18").read_text() == gen.to_toml(provenance=gen.PROVENANCE)


def test_the_generator_builds_exactly_the_layout_the_shipped_file_loads_to(cn18):
    """The generator rounds to the file's precision, so the Layout in code and the file are the same."""
    assert replace(gen.build(), source="") == replace(cn18, source="")


def test_the_generator_and_plain_track_share_the_published_track_values():
    from padopt.layout import plain

    assert gen.GAUGE is plain.GAUGE and gen.RAIL_PAD is plain.RAIL_PAD
    assert gen.PLAIN_FASTENER is plain.PLAIN_FASTENER and gen.BALLAST_MODULUS is plain.BALLAST_MODULUS


# ---- plain track --------------------------------------------------------------------------------------
def _close(a, b, path="layout"):
    """Recursive comparison: numbers to 1e-12 relative, everything else exactly."""
    if hasattr(a, "__dataclass_fields__"):
        for f in fields(a):
            if f.name != "source":
                _close(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, dict):
        assert sorted(a) == sorted(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12), path
    else:
        assert a == b, path


def test_plain_builtin_equals_the_plain_track_constructor_defaults():
    # to 1e-12: the shipped file was written before the writer wrote exact decimals (its CN60 area reads
    # 77.45000000000002 cm2 where plain_track's is 77.45 cm2)
    _close(load_layout("plain"), padopt.plain_track())


def test_plain_track_keywords_set_the_structure():
    lay = padopt.plain_track(n_sleepers=30, pitch=0.65, rail_pad=150e6, plate_pad_modulus=120e6,
                             sleeper_bending_stiffness=1e7, fixed_sleepers=True)
    assert len(lay.sleepers) == 30 and all(s.fixed for s in lay.sleepers)
    assert lay.sleeper_sections["concrete"].bending_stiffness == pytest.approx(1e7)
    assert {p.rail_pads[0] for p in lay.plates} == {150e6}
    assert np.allclose(np.diff([s.x for s in lay.sleepers]), 0.65)


def test_plain_track_rejects_a_non_positive_value():
    with pytest.raises(InputError, match="rail_pad"):
        padopt.plain_track(rail_pad=-1.0)


# ---- export and round trip ----------------------------------------------------------------------------
def test_export_then_load_gives_an_identical_cn18(tmp_path, cn18):
    out = tmp_path / "my.toml"
    subprocess.run([sys.executable, "-m", "padopt.cli", "layout", "export", "cn18", "-o", str(out)], check=True,
                   capture_output=True)
    assert replace(load_layout(out), source="") == replace(cn18, source="")


def test_a_layout_built_in_code_round_trips_through_toml_exactly(tmp_path):
    lay = padopt.plain_track(n_sleepers=25, fixed_sleepers=True, rail_pad=123.456789e6, pitch=0.61)
    path = tmp_path / "p.toml"
    path.write_text(layout_to_toml(lay))
    assert replace(load_layout(path), source="") == lay


@pytest.mark.parametrize("si, unit, text", [(77.45 * 1e-4, "cm2", "77.45"), (219.208 * 1e6, "kN_per_mm", "219.208"),
                                            (0.6, "m", "0.6"), (206.0 * 1e9, "GPa", "206.0")])
def test_the_writer_writes_the_shortest_decimal_of_a_value(si, unit, text):
    assert number(si, unit) == text


@pytest.mark.parametrize("unit", ["m", "mm", "cm2", "cm4", "kN_per_mm", "kN_per_mm_per_m", "GPa"])
def test_every_written_number_reads_back_to_the_same_si_value(unit):
    """The loader multiplies the decimal by the unit's factor: that product is the value written."""
    rng = np.random.default_rng(7)
    factor = UNITS[unit][1]
    values = factor * 10.0 ** rng.uniform(-3, 4, 2000)
    assert all(float(number(v, unit)) * factor == v for v in values)


# ---- validation ---------------------------------------------------------------------------------------
def _bad(tmp_path, text, old, new):
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def _first_plate_line(text):
    return next(line for line in text.splitlines() if line.startswith("  {sleeper = 1,"))


CASES = {
    "non-positive pad": (lambda t: ("pad_modulus_kN_per_mm_per_m = 1", "pad_modulus_kN_per_mm_per_m = -1"),
                         r"plates\[0\]\.pad_modulus_kN_per_mm_per_m: must be >= 0\.1 and <= 100000 \(kN/mm\)/m"),
    "zero rail pad": (lambda t: ("rail_pads_kN_per_mm = [200.0]", "rail_pads_kN_per_mm = [0.0]"),
                      r"plates\[0\]\.rail_pads_kN_per_mm\[0\]: must be >= 0\.1 .*got 0\.0"),
    "unknown rail": (lambda t: ('rails = ["left"]', 'rails = ["lefty"]'), r"plates\[0\]\.rails\[0\]: rail 'lefty'"),
    "plate outside sleeper": (lambda t: (_first_plate_line(t), _first_plate_line(t).replace(
        "y_max_m = 1.0", "y_max_m = 2.0", 1)), r"plates\[0\]: plate .* is outside its sleeper 1"),
    "sleeper out of range": (lambda t: ("{sleeper = 1,", "{sleeper = 500,"),
                             r"plates\[0\]\.sleeper: sleeper 500 does not exist"),
    "unknown unit": (lambda t: ("pitch_m = 0.6", "pitch_ft = 2.0"), r"layout\.pitch_ft: unknown unit 'ft'"),
    "missing key": (lambda t: ("pitch_m = 0.6\n", "\n"), r"layout\.pitch: missing"),
    "unknown key": (lambda t: ("pitch_m = 0.6\n", "pitch_m = 0.6\ncolour = 1\n"), r"layout\.colour: unknown key"),
    "given twice": (lambda t: ("pitch_m = 0.6\n", "pitch_m = 0.6\npitch_mm = 600.0\n"),
                    r"layout\.pitch_mm: given twice \(also as 'pitch_m'\)"),
    "wrong dimension": (lambda t: ("pitch_m = 0.6", "pitch_kN_per_mm = 0.6"),
                        r"layout\.pitch_kN_per_mm: unit 'kN_per_mm' is a stiffness, expected a length"),
    "rail starts after its first seat": (lambda t: ("x_start_m = 0.0", "x_start_m = 1.0"),
                                         r"rails\[0\]\.x_start_m: the rail starts at x = 1\.000 m, after its seat "
                                         r"seat_sleepers\[0\]"),
    "route with a gap": (lambda t: ('inner = [{rail = "right", from_m = 0.0,', 'inner = [{rail = "right", from_m = 0.0, '
                                    'to_m = 20.0}, {rail = "right", from_m = 21.0,'),
                         r"routes\.main\.inner\[1\]\.from_m: starts at x = 21\.000 m, but the segment before ends "
                         r"at 20\.000 m"),
    "unknown calibration key": (lambda t: ("standard_plate_length_m = 0.5", "plate_colour_m = 0.5"),
                                r"calibration\.plate_colour_m: unknown key"),
    "block group not a name": (lambda t: ("spacer_blocks = [\n]", 'spacer_blocks = [\n  {x_m = 6.0, rails = '
                                          '["left", "right"], stiffness_kN_per_mm = 5000.0, group = 3},\n]'),
                               r"spacer_blocks\[0\]\.group: must be"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_layout_file_names_the_entry_and_the_problem(tmp_path, plain_text, case):
    change, message = CASES[case]
    old, new = change(plain_text)
    path = _bad(tmp_path, plain_text, old, new)
    with pytest.raises(InputError, match=message) as err:
        load_layout(path)
    assert str(path) in str(err.value)


def test_overlapping_plates_are_rejected(tmp_path, plain_text):
    line = next(x for x in plain_text.splitlines() if x.startswith("  {sleeper = 1,") and '"right"' in x)
    path = _bad(tmp_path, plain_text, line, line.replace("y_max_m = -0.504", "y_max_m = 0.6"))
    with pytest.raises(InputError, match=r"plates\[0\]: overlaps plates\[1\] on sleeper 1"):
        load_layout(path)


def test_a_rail_span_with_no_support_is_rejected(tmp_path, plain_text):
    lay = load_layout("plain")
    r = lay.rails[0]
    keep = [i for i, n in enumerate(r.seat_sleepers) if not 40 <= n <= 45]
    bad = replace(lay, rails=(replace(r, seat_sleepers=tuple(r.seat_sleepers[i] for i in keep),
                                      seat_y=tuple(r.seat_y[i] for i in keep),
                                      seat_fastened=tuple(r.seat_fastened[i] for i in keep)),) + lay.rails[1:],
                  plates=tuple(p for p in lay.plates if not (p.rails == ("left",) and 40 <= p.sleeper <= 45)))
    path = tmp_path / "gap.toml"
    path.write_text(layout_to_toml(bad))
    with pytest.raises(InputError, match=r"rails\[0\]: rail 'left' has a span with no support"):
        load_layout(path)


def test_layout_check_exits_2_with_one_line_and_no_traceback(tmp_path, plain_text):
    path = _bad(tmp_path, plain_text, "pitch_m = 0.6", "pitch_m = -0.6")
    res = subprocess.run([sys.executable, "-m", "padopt.cli", "layout", "check", str(path)], capture_output=True,
                         text=True)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "layout.pitch_m: must be >= 0.3 and <= 1 m" in res.stderr


def test_layout_check_accepts_the_builtin_files():
    for name in ("cn18", "plain"):
        res = subprocess.run([sys.executable, "-m", "padopt.cli", "layout", "check", str(builtin_path(name))],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
