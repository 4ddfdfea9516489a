"""Reproduce the reference's Table 2 study: the original design and the Table 2 redesign on both routes,
with the metrics, the stiffness profiles and the figures (written by padopt.io.reproduce_outputs)."""
from __future__ import annotations

from pathlib import Path

from padopt.design.metrics import design_metrics
from padopt.design.model import load_design, plate_moduli
from padopt.fe.evaluator import Evaluator
from padopt.io.atomic import atomic_folder
from padopt.io.reproduce_outputs import write_reproduction
from padopt.layout.load import load_layout
from padopt.layout.model import Layout

DESIGNS = ("original", "table2")


def reproduce_table2(layout: "str | Path | Layout" = "cn18", out: "str | Path" = "table2") -> dict:
    """Writes out/summary.json (keys 'original' and 'table2'), out/stiffness.csv and the figures, whole
    (padopt.io.atomic); returns the summary."""
    ev = Evaluator(load_layout(layout))
    summary, profiles = {}, {}
    for name in DESIGNS:
        d = load_design(name)
        summary[name] = design_metrics(ev.layout, d, evaluator=ev)
        profiles[name] = ev.profile(plate_moduli(d, ev.layout))
    with atomic_folder(Path(out)) as tmp:
        write_reproduction(tmp, ev.layout, summary, profiles)
    return summary
