"""Pad designs: validation, built-ins, metrics on hand-checkable cases, pad-table exports and the CLI.

Symbols: k pad modulus (N/m per m of plate length), K track stiffness (N/m)."""
import json
import subprocess
import sys

import numpy as np
import pytest

import padopt
from padopt.design.metrics import design_metrics, profile_metrics
from padopt.design.model import load_design, parse_design, plate_classes, plate_moduli, save_design
from padopt.errors import InputError
from padopt.io.pad_table import export_pad_table, pad_tables, read_pad_table


def base():
    return {"design": {"name": "d", "default_pad_modulus_kN_per_mm_per_m": 100.0},
            "classes": [{"id": "A", "pad_modulus_kN_per_mm_per_m": 60.0}],
            "assignments": [{"class": "A", "sleepers": [1, 14], "kind": "stock+switch"}]}


def apply(data, layout):
    return plate_classes(parse_design(data, "d.toml"), layout)


# ---- validation --------------------------------------------------------------------------------------
def test_overlapping_classes_on_one_plate_are_rejected(cn18):
    d = base()
    d["classes"].append({"id": "B", "pad_modulus_kN_per_mm_per_m": 80.0})
    d["assignments"].append({"class": "B", "sleepers": [10, 20], "kind": "stock+switch"})
    with pytest.raises(InputError, match=r"assignments\[1\]: overlaps assignments\[0\] \(class A\)"):
        apply(d, cn18)


def test_a_sleeper_out_of_range_is_rejected(cn18):
    d = base()
    d["assignments"][0]["sleepers"] = [100, 130]
    with pytest.raises(InputError, match=r"assignments\[0\]\.sleepers: sleepers 100-130 are out of range"):
        apply(d, cn18)


def test_an_unknown_plate_kind_is_rejected():
    d = base()
    d["assignments"][0]["kind"] = "stock+banana"
    with pytest.raises(InputError, match=r"assignments\[0\]\.kind: unknown plate kind 'stock\+banana'"):
        parse_design(d, "d.toml")


def test_a_non_positive_stiffness_is_rejected():
    d = base()
    d["classes"][0]["pad_modulus_kN_per_mm_per_m"] = 0
    with pytest.raises(InputError, match=r"classes\[0\]\.pad_modulus_kN_per_mm_per_m: must be >= 0\.1 .*got 0"):
        parse_design(d, "d.toml")


def test_a_stiffness_outside_the_manufacturable_range_is_rejected():
    d = base()
    d["classes"][0]["pad_modulus_kN_per_mm_per_m"] = 250.0
    with pytest.raises(InputError, match=r"classes\[0\].*outside the manufacturable range 20-200"):
        parse_design(d, "d.toml")


def test_duplicate_class_ids_are_rejected():
    d = base()
    d["classes"].append({"id": "A", "pad_modulus_kN_per_mm_per_m": 70.0})
    with pytest.raises(InputError, match=r"classes\[1\]\.id: duplicate class id 'A'"):
        parse_design(d, "d.toml")


def test_an_assignment_matching_no_plate_is_rejected(cn18):
    d = base()
    d["assignments"][0]["kind"] = "closure+closure"
    with pytest.raises(InputError, match=r"assignments\[0\]: matches no plate"):
        apply(d, cn18)


# ---- built-ins and round trips -------------------------------------------------------------------------
def test_table2_has_eight_rows_and_seven_distinct_values(cn18):
    m = design_metrics(cn18, "table2")
    assert (m["classes_by_row"], m["classes_by_value"]) == (8, 7)


def test_table2_sets_the_table_values_and_66_kN_per_mm_on_unnamed_plates(cn18):
    k = plate_moduli("table2", cn18)
    classes = plate_classes(load_design("table2"), cn18)
    kinds = cn18.plate_kinds()
    j = next(i for i, p in enumerate(cn18.plates) if p.sleeper == 30 and kinds[i] == "stock+switch")
    assert k[j] == pytest.approx(92e6)
    j = next(i for i, p in enumerate(cn18.plates) if p.sleeper == 70 and classes[i] is None)
    assert k[j] * cn18.plates[j].length == pytest.approx(66e6)


def test_original_design_is_the_layouts_own_pads_on_cn18(cn18):
    assert np.allclose(plate_moduli("original", cn18), plate_moduli(None, cn18))


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_design_round_trips_through_its_file(tmp_path, suffix):
    d = load_design("table2")
    again = load_design(save_design(d, tmp_path / f"t{suffix}"))
    assert again.classes == d.classes and again.assignments == d.assignments
    assert again.default_plate_pad == pytest.approx(d.default_plate_pad)


# ---- metrics --------------------------------------------------------------------------------------------
def test_plain_track_has_inner_to_stock_one_and_no_deviation_from_itself():
    lay = padopt.load_layout("plain")
    m = profile_metrics(padopt.evaluate(lay), lay)
    assert m["max_inner_to_stock"] == pytest.approx(1.0, abs=1e-9)
    assert m["max_deviation_from_plain_pct"] < 1e-3


def test_plain_track_variation_is_one_at_the_sleepers_and_only_the_in_bay_ripple_between():
    lay = padopt.load_layout("plain")
    p = padopt.evaluate(lay).routes["main"]["stock"]
    inside = (p.x > 10) & (p.x < 50)
    at_sleepers = np.isin(np.round(p.x, 6), np.round([s.x for s in lay.sleepers], 6)) & inside
    k = p.stiffness
    assert k[at_sleepers].max() / k[at_sleepers].min() == pytest.approx(1.0, abs=1e-6)
    bay = (p.x >= 29.7) & (p.x <= 30.3)  # one bay in the middle
    assert k[inside].max() / k[inside].min() == pytest.approx(k[bay].max() / k[bay].min(), rel=1e-6)


def test_stiffening_one_plate_raises_the_stiffness_near_it_by_what_the_evaluator_predicts():
    lay = padopt.plain_track(n_sleepers=60)
    j = next(i for i, p in enumerate(lay.plates) if p.sleeper == 30 and p.rails == ("left",))
    data = {"design": {"name": "one", "default_pad_modulus_kN_per_mm_per_m": lay.plates[0].pad_modulus / 1e6},
            "classes": [{"id": "stiff", "pad_modulus_kN_per_mm_per_m": 190.0}],
            "assignments": [{"class": "stiff", "sleepers": [30, 30], "kind": "single"}]}
    design = parse_design(data)
    k = plate_moduli(design, lay)
    assert np.count_nonzero(k != lay.plates[0].pad_modulus) == 2  # both rails' plates on sleeper 30
    ev = padopt.Evaluator(lay)
    base_k = ev.evaluate(ev.k0)
    new_k = ev.evaluate(k)
    x = ev.point_x
    near = np.abs(x - lay.sleeper(30).x) < 0.3
    far = np.abs(x - lay.sleeper(30).x) > 12.0
    assert np.all(new_k[near] > base_k[near] * 1.01)
    assert np.all(np.abs(new_k[far] / base_k[far] - 1) < 1e-6)
    # the design object gives exactly what the evaluator gives for the same pad vector
    prof = padopt.evaluate(lay, design)
    assert np.allclose(prof.routes["main"]["stock"].stiffness, new_k[ev.points_of("main", "stock")], rtol=1e-12)
    # first order: the adjoint gradient predicts a small change
    small = ev.k0.copy()
    small[j] *= 1.001
    _, dK = ev.evaluate_with_gradient(ev.k0)
    assert np.allclose(ev.evaluate(small) - base_k, dK[:, j] * (small[j] - ev.k0[j]), rtol=2e-3,
                       atol=1e-6 * base_k.max())


# ---- exports ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["csv", "json", "xlsx"])
def test_pad_table_export_reads_back_to_the_same_tables(tmp_path, cn18, fmt):
    table = pad_tables("table2", cn18)
    rows, plates = table.classes, table.plates
    out = export_pad_table("table2", cn18, fmt, tmp_path / f"pads.{fmt}")
    back = read_pad_table(fmt, out)
    back_rows, back_plates = back.classes, back.plates
    assert len(back_rows) == len(rows) and len(back_plates) == len(plates)
    for a, b in zip(rows, back_rows):
        assert str(a["class_id"]) == str(b["class_id"])
        assert int(a["pads_per_turnout"]) == int(b["pads_per_turnout"])
    for a, b in zip(plates, back_plates):
        assert int(a["sleeper"]) == int(b["sleeper"])
        assert float(a["pad_stiffness_kN_per_mm"]) == pytest.approx(float(b["pad_stiffness_kN_per_mm"]))


def test_pad_table_counts_every_governed_plate_once(cn18):
    table = pad_tables("table2", cn18)
    assert sum(r["pads_per_turnout"] for r in table.classes) == len(table.plates)
    assert {p["sleeper"] for p in table.plates} == set(range(1, 116))


# ---- command line ---------------------------------------------------------------------------------------
def run(*args):
    return subprocess.run([sys.executable, "-m", "padopt.cli", *args], capture_output=True, text=True)


def test_reproduce_table2_writes_summary_csv_and_figures(tmp_path):
    res = run("reproduce", "table2", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    for name in ("original", "table2"):
        for key in ("main", "diverging", "max_deviation_from_plain_pct", "rms_deviation_from_plain_pct",
                    "classes_by_row", "classes_by_value"):
            assert key in s[name]
    assert (tmp_path / "stiffness.csv").stat().st_size > 10_000
    assert (tmp_path / "figure4_original.png").stat().st_size > 20_000


def test_compare_prints_json_metrics_for_each_design(tmp_path):
    res = run("compare", "original", "table2", "--json", "--plot", str(tmp_path / "c.png"))
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert set(data) == {"original", "table2"}
    assert (tmp_path / "c.png").exists()


def test_a_bad_design_file_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[design]\nname = "x"\ndefault_pad_modulus_kN_per_mm_per_m = -5\n')
    res = run("compare", str(bad))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "design.default_pad_modulus_kN_per_mm_per_m: must be >= 0.1" in res.stderr
