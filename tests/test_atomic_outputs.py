"""Output folders are written whole or not at all, and one run at a time (padopt.io.atomic)."""
from __future__ import annotations

import os

import pytest

from padopt.errors import InputError
from padopt.io.atomic import atomic_folder, output_lock


def _folder_with(path, name, text="old"):
    path.mkdir(parents=True, exist_ok=True)
    (path / name).write_text(text)


def test_finished_run_replaces_the_folder_and_leaves_no_stale_file(tmp_path):
    out = tmp_path / "run"
    _folder_with(out / "relaxed", "design.json")
    with atomic_folder(out) as tmp:
        (tmp / "design.json").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["design.json"]
    assert (out / "design.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no partial folder, no lock left


def test_interrupted_run_leaves_the_previous_results_untouched(tmp_path):
    out = tmp_path / "run"
    _folder_with(out, "design.json")
    with pytest.raises(KeyboardInterrupt):
        with atomic_folder(out) as tmp:
            (tmp / "design.json").write_text("half")
            raise KeyboardInterrupt
    assert (out / "design.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_second_run_into_the_same_folder_refuses_while_the_first_holds_it(tmp_path):
    out = tmp_path / "run"
    with output_lock(out):
        lock = tmp_path / ".run.lock"
        assert lock.read_text() == str(os.getpid())
        with pytest.raises(InputError, match="another padopt run"):
            with atomic_folder(out):
                pass


def test_lock_of_a_killed_run_is_taken_over(tmp_path):
    out = tmp_path / "run"
    (tmp_path / ".run.lock").write_text("999999999")  # no such process
    with atomic_folder(out) as tmp:
        (tmp / "x").write_text("1")
    assert (out / "x").exists() and not (tmp_path / ".run.lock").exists()
