"""A design records the layout it was made for (name and content hash); applying it to another layout is an
error that names the design file and entry, unless the engineer asks for it (--any-layout)."""
from __future__ import annotations

import json
from dataclasses import replace

import pytest

from padopt.cli import main
from padopt.design.model import Design, check_made_for, for_layout, load_design, plate_moduli, save_design
from padopt.errors import InputError
from padopt.fe.evaluator import Evaluator
from padopt.io.optimise_outputs import write_design_outputs
from padopt.layout.export import layout_digest, write_layout
from padopt.layout.load import load_layout
from padopt.layout.plain import plain_track


def _variant(layout):
    """The same layout with a softer ballast: same name, other content."""
    return replace(layout, sleepers=tuple(replace(s, ballast_modulus=80e6) for s in layout.sleepers))


def test_layout_digest_changes_with_any_number_and_not_otherwise():
    cn18 = load_layout("cn18")
    assert layout_digest(cn18) == layout_digest(load_layout("cn18"))
    assert layout_digest(_variant(cn18)) != layout_digest(cn18)


def test_recorded_layout_survives_save_and_load(tmp_path):
    design = for_layout(load_design("table2"), load_layout("cn18"))
    back = load_design(save_design(design, tmp_path / "d.json"))
    assert (back.layout, back.layout_digest) == ("cn18", layout_digest(load_layout("cn18")))


def test_design_made_for_one_layout_is_refused_on_another_naming_the_entry(tmp_path):
    cn18 = load_layout("cn18")
    path = save_design(for_layout(load_design("table2"), cn18), tmp_path / "d.json")
    design = load_design(path)
    check_made_for(design, cn18)  # its own layout: accepted
    with pytest.raises(InputError, match="design.layout_digest") as err:
        plate_moduli(design, _variant(cn18))
    assert str(path) in str(err.value)


def test_design_without_a_record_applies_to_any_layout():
    check_made_for(load_design("table2"), _variant(load_layout("cn18")))


def test_optimiser_outputs_record_the_layout(tmp_path):
    lay = plain_track(n_sleepers=40)
    ev = Evaluator(lay)
    design = Design(name="flat", classes=(), assignments=(), default_pad_modulus=100e6)
    write_design_outputs(tmp_path, ev, design, {"method": "none"})
    saved = load_design(tmp_path / "design.json")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert saved.layout_digest == layout_digest(lay)
    assert summary["layout"] == {"name": lay.name, "digest": layout_digest(lay)}


def test_compare_on_another_layout_exits_2_unless_any_layout(tmp_path, capsys):
    cn18 = load_layout("cn18")
    design = save_design(for_layout(load_design("table2"), cn18), tmp_path / "d.json")
    variant = write_layout(_variant(cn18), tmp_path / "variant.toml")
    assert main(["compare", str(design), "--layout", str(variant)]) == 2
    assert "design.layout_digest" in capsys.readouterr().err
    assert main(["compare", str(design), "--layout", str(variant), "--any-layout", "--json"]) == 0
