"""Metrics of a pad design from the static evaluator: per route and rail min, max, mean, variation
ratio; the max inner/stock ratio; deviation from plain ("ordinary") track in %; class counts.

The plain-track stiffness at a turnout point is the plain track's at the same distance from the nearest
sleeper (the plain profile repeats every pitch), so a plain track deviates 0 % from itself. The plain track is
the layout's own (its approach's rail, pads, plates, sleepers, ballast and pitch), not a fixed one; each rail's
summary reports the mean of the target over its points as `plain_reference_kN_per_mm`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from padopt.design.model import Design, design_plates, load_design, plate_classes, plate_moduli
from padopt.fe.evaluator import Evaluator
from padopt.fe.profile import SIDES, Profile
from padopt.layout.model import Layout
from padopt.layout.plain import OrdinaryTrack, ordinary_track_of


@dataclass(frozen=True)
class PlainBay:
    """Plain-track stiffness over one bay: K (N/m) at distance d (m) from the nearest sleeper, d ascending."""

    distance: np.ndarray
    stiffness: np.ndarray


@lru_cache(maxsize=8)
def _plain_bay(ordinary: OrdinaryTrack) -> PlainBay:
    """The bay around the middle sleeper of a 60-sleeper track of `ordinary` (its ends 30 pitches away)."""
    lay = ordinary.track(n_sleepers=60)
    pitch = ordinary.pitch
    ev = Evaluator(lay)
    p = ev.profile(plate_moduli(None, lay)).routes["main"]["stock"]
    mid = lay.sleepers[30].x
    sel = (p.x >= mid - pitch / 2 - 1e-9) & (p.x <= mid + pitch / 2 + 1e-9)
    d, k = np.abs(p.x[sel] - mid), p.stiffness[sel]
    order = np.argsort(d)
    return PlainBay(d[order], k[order])


def plain_stiffness_at(layout: Layout, x: np.ndarray) -> np.ndarray:
    """Plain-track stiffness (N/m) for the points x (m) of `layout`: its own ordinary track (same rail, rail
    pad, plate, sleepers, ballast and pitch as its approach: layout.plain.ordinary_track_of) with the ordinary
    50 kN/mm fastener, phase-matched to the nearest sleeper."""
    bay = _plain_bay(ordinary_track_of(layout))
    sx = np.array(sorted(s.x for s in layout.sleepers))
    x = np.asarray(x, float)
    nearest = sx[np.clip(np.searchsorted(sx, x), 1, len(sx) - 1) - 1]
    nxt = sx[np.clip(np.searchsorted(sx, x), 0, len(sx) - 1)]
    d = np.minimum(np.abs(x - nearest), np.abs(nxt - x))
    return np.interp(d, bay.distance, bay.stiffness)


def profile_metrics(profile: Profile, layout: Layout) -> dict:
    """The evaluator summary plus mean stiffness and deviation from plain track."""
    out = profile.summary()
    dev_all = []
    for route, sides in profile.routes.items():
        for side in SIDES:
            sel = profile.inside(route, side) & np.isfinite(sides[side].stiffness)  # full fidelity: points only
            k = sides[side].stiffness[sel]
            out[route][side]["mean_kN_per_mm"] = float(k.mean() / 1e6)
            plain = plain_stiffness_at(layout, sides[side].x[sel])
            dev = k / plain - 1.0
            out[route][side]["plain_reference_kN_per_mm"] = float(plain.mean() / 1e6)
            out[route][side]["max_deviation_from_plain_pct"] = float(np.abs(dev).max() * 100)
            dev_all.append(dev)
    dev = np.concatenate(dev_all)
    out["max_deviation_from_plain_pct"] = float(np.abs(dev).max() * 100)
    out["rms_deviation_from_plain_pct"] = float(np.sqrt(np.mean(dev**2)) * 100)
    out["max_variation_ratio"] = float(max(out[r][s]["variation_ratio"] for r in profile.routes for s in SIDES))
    out["max_inner_to_stock"] = float(max(out[r]["max_inner_to_stock"] for r in profile.routes))
    return out


def class_counts(design: Design, layout: Layout) -> dict:
    """Classes by row and by distinct value, and plates (= pads) per class, per turnout."""
    classes = plate_classes(design, layout)
    counts = {c.id: 0 for c in design.classes}
    for c in classes:
        if c is not None:
            counts[c] += 1
    values = {round(c.pad_modulus, 3) for c in design.classes}
    governed = design_plates(layout)
    default_n = sum(1 for j in governed if classes[j] is None)
    return {"classes_by_row": len(design.classes), "classes_by_value": len(values),
            "plates_per_class": counts, "pads_per_class": dict(counts), "default_plates": default_n}


def design_metrics(layout: Layout, design, evaluator: Evaluator | None = None) -> dict:
    """All metrics of `design` (name, file or Design; None: the original design) on `layout`, evaluated
    with `evaluator` (an Evaluator of `layout`; None: one is built)."""
    ev = evaluator if evaluator is not None else Evaluator(layout)
    lay = ev.layout
    d = load_design(design) if design is not None else load_design("original")
    prof = ev.profile(plate_moduli(d, lay))
    out = profile_metrics(prof, lay)
    out.update(class_counts(d, lay))
    out["design"] = d.name
    return out
