"""`padopt optimise` as a job: load the layout, run the study, write its files (padopt.io.optimise_outputs)."""
from __future__ import annotations

from pathlib import Path

from padopt.fe.evaluator import Evaluator
from padopt.io.atomic import atomic_folder
from padopt.io.optimise_outputs import write_study
from padopt.layout.load import load_layout
from padopt.layout.model import Layout
from padopt.optimise.problem import Settings
from padopt.optimise.run import Study, optimise


def optimise_to_folder(layout: str | Path | Layout, method: str, settings: Settings, out_dir: str | Path, *,
                       full_check: bool = True, global_search: bool = False, progress=None, name: str | None = None,
                       relax: bool = True) -> Study:
    """Optimise the pads of `layout` (built-in name, file or Layout) and write the files to out_dir, whole:
    the folder is replaced only when every file is written (padopt.io.atomic), and held against a second run."""
    evaluator = Evaluator(load_layout(layout))
    with atomic_folder(Path(out_dir)) as tmp:
        study = optimise(evaluator, method, settings, full_check=full_check, global_search=global_search,
                         progress=progress, name=name, relax=relax)
        write_study(tmp, evaluator, study)
    return study
