"""Files that are not text, and sleepers that would share the same ballast, are refused with the entry named."""
from __future__ import annotations

import re

import pytest

from padopt.cli import main
from padopt.design.model import load_design
from padopt.errors import InputError
from padopt.layout.export import layout_to_toml
from padopt.layout.load import load_layout


@pytest.mark.parametrize("content", [b"\xff\xfe\x00\x01binary", "name = 'x'".encode("utf-16")])
def test_binary_or_utf16_layout_is_an_input_error(tmp_path, content):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(InputError, match="not a UTF-8 text file"):
        load_layout(path)


def test_binary_design_exits_2_without_traceback(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(InputError, match="not a UTF-8 text file"):
        load_design(path)
    assert main(["compare", str(path)]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_two_sleepers_at_the_same_x_are_refused_naming_the_second(tmp_path):
    text = layout_to_toml(load_layout("cn18"))
    first, second = re.findall(r"\{number = -?\d+, x_m = (-?[\d.]+)", text)[:2]
    path = tmp_path / "same_x.toml"
    path.write_text(text.replace(f"x_m = {second},", f"x_m = {first},", 1))
    with pytest.raises(InputError, match=r"sleepers\[1\]\.x_m: .*overlaps"):
        load_layout(path)
