"""A readable account of a layout: what sleepers, rails, plates, spacer blocks, panels and routes it holds.

``layout_summary`` gives the account as plain data (JSON-serialisable: dicts, lists, str, int, float),
``format_summary`` as terminal text. Lengths are in m, pad moduli in (kN/mm)/m of plate length,
spacer-block stiffness in kN/mm.
"""
from __future__ import annotations

import sys
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from padopt.layout.load import load_layout
from padopt.layout.model import ROLE_ORDER, Layout

_ND = 6  # decimals kept for lengths in the summary (um): removes binary round-off noise


def _m(value: float) -> float:
    return round(float(value), _ND)


# ---- sleeper-number ranges ----------------------------------------------------------------------
def compress_ranges(numbers: Iterable[int]) -> list[tuple[int, int]]:
    """Consecutive integers as (first, last) runs: [1, 2, 3, 7, 9, 10] -> [(1, 3), (7, 7), (9, 10)]."""
    runs: list[tuple[int, int]] = []
    for n in sorted({int(v) for v in numbers}):
        if runs and n == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], n)
        else:
            runs.append((n, n))
    return runs


def format_ranges(numbers: Iterable[int]) -> str:
    """Sleeper numbers as text: "1-58, 80-92"; a run reaching below 1 is written "-24..0"."""
    parts = []
    for a, b in compress_ranges(numbers):
        if a == b:
            parts.append(str(a))
        elif a < 0:
            parts.append(f"{a}..{b}")
        else:
            parts.append(f"{a}-{b}")
    return ", ".join(parts) if parts else "-"


# ---- the summary as data -----------------------------------------------------------------------
def plate_kind_sleepers(layout: Layout) -> dict[str, list[list[int]]]:
    """For each plate kind the runs of sleepers carrying it: {"stock+switch": [[3, 58]], ...}."""
    by_kind: dict[str, list[int]] = {}
    for plate in layout.plates:
        by_kind.setdefault(layout.plate_kind(plate), []).append(plate.sleeper)
    return {k: [list(r) for r in compress_ranges(v)] for k, v in by_kind.items()}


def layout_summary(layout: Layout | str | Path) -> dict:
    """The layout's make-up as plain data (JSON-serialisable); see the module docstring for units."""
    layout = load_layout(layout)
    sleepers = layout.sleepers
    turnout = layout.turnout_sleepers()
    lengths = [s.length for s in sleepers]
    kinds = [layout.plate_kind(p) for p in layout.plates]
    by_count = Counter(len(p.rails) for p in layout.plates)
    return {
        "name": layout.name,
        "description": layout.description,
        "source": layout.source,
        # the turnout's own sleepers (those of its panels); a layout without panels (plain track): all
        "sleepers": (sum(1 for x in sleepers if any(a <= x.number <= b for a, b in layout.panels.values()))
                     if layout.panels else len(sleepers)),
        "model_sleepers": len(sleepers),
        "sleeper_numbers": [min(s.number for s in sleepers), max(s.number for s in sleepers)],
        "sleeper_length_range_m": [_m(min(lengths)), _m(max(lengths))],
        "pitch_m": _m(layout.pitch),
        "turnout_front_m": _m(layout.turnout_front),
        "turnout_rear_m": _m(layout.turnout_rear),
        "length_m": _m(layout.turnout_rear - layout.turnout_front),
        "x_range_m": [_m(layout.x_min), _m(layout.x_max)],
        "turnout_sleepers": len(turnout),
        "turnout_sleeper_numbers": ([min(s.number for s in turnout), max(s.number for s in turnout)]
                                    if turnout else []),
        "rails": [
            {"name": r.name, "role": r.role, "section": r.section, "x_start_m": _m(r.x_start),
             "x_end_m": _m(r.x_end), "y_start_m": _m(r.y_start), "y_end_m": _m(r.y_end),
             "seats": len(r.seat_sleepers), "unfastened_seats": sum(1 for f in r.seat_fastened if not f),
             "joined_to": r.joined_to}
            for r in layout.rails
        ],
        "plates": [
            {"sleeper": p.sleeper, "rails": list(p.rails), "length_m": _m(p.length), "kind": kind,
             "y_min_m": _m(p.y_min), "y_max_m": _m(p.y_max),
             "pad_modulus_kN_per_mm_per_m": round(p.pad_modulus / 1e6, 6)}
            for p, kind in zip(layout.plates, kinds)
        ],
        "plates_by_kind": dict(Counter(kinds)),
        "plates_by_rail_count": {str(n): by_count[n] for n in sorted(by_count)},
        "plate_kind_sleepers": plate_kind_sleepers(layout),
        "spacer_blocks": [
            {"x_m": _m(b.x), "rails": list(b.rails), "stiffness_kN_per_mm": round(b.stiffness / 1e6, 6)}
            for b in layout.spacer_blocks
        ],
        "panels": {name: [int(a), int(b)] for name, (a, b) in layout.panels.items()},
        "panel_ranges_m": {name: [_m(a), _m(b)] for name, (a, b) in layout.panel_ranges_m().items()},
        "routes": {
            name: {side: [{"rail": s.rail, "from_m": _m(s.x_from), "to_m": _m(s.x_to)}
                          for s in getattr(route, side)]
                   for side in ("stock", "inner")}
            for name, route in layout.routes.items()
        },
    }


# ---- the summary as text -----------------------------------------------------------------------
def _table(headers: list[str], rows: list[list[str]], right: set[int] = frozenset()) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]

    def line(cells):
        return "  " + "  ".join(c.rjust(w) if i in right else c.ljust(w)
                                for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [line(headers), "  " + "  ".join("-" * w for w in widths)] + [line(r) for r in rows]


def _nearest_sleepers(layout: Layout, x: float) -> str:
    """The sleepers around x: "89/90" between two, "89" on one."""
    xs = sorted((s.x, s.number) for s in layout.sleepers)
    on = [n for sx, n in xs if abs(sx - x) < 1e-6]
    if on:
        return str(on[0])
    before = [n for sx, n in xs if sx < x]
    after = [n for sx, n in xs if sx > x]
    return "/".join(str(v) for v in (before[-1:] + after[:1]))


def _sleeper_lines(layout: Layout, d: dict) -> list[str]:
    lo, hi = d["sleeper_numbers"]
    out = ["Sleepers",
           f"  {d['model_sleepers']} sleepers in the model, numbers {lo} to {hi}, pitch {d['pitch_m']:.3f} m"]
    tn = d["turnout_sleeper_numbers"]
    out.append(f"  turnout {d['turnout_front_m']:.3f} to {d['turnout_rear_m']:.3f} m (length {d['length_m']:.3f} m): "
               f"{d['turnout_sleepers']} sleepers" + (f", numbers {tn[0]}-{tn[1]}" if tn else ""))
    turnout_lengths = [s.length for s in layout.turnout_sleepers()]
    out.append(f"  sleeper length {_length_span(d['sleeper_length_range_m'])}"
               + (f" (turnout {_length_span([min(turnout_lengths), max(turnout_lengths)])})"
                  if turnout_lengths else ""))
    fixed = [s.number for s in layout.sleepers if s.fixed]
    if fixed:
        out.append(f"  held still (rigid foundation): {format_ranges(fixed)}")
    by_len: dict[float, list[int]] = {}
    for s in layout.sleepers:
        by_len.setdefault(round(s.length, 3), []).append(s.number)
    if len(by_len) > 1:
        out.append("  sleepers by length: " + "; ".join(f"{ln:.2f} m: {format_ranges(ns)}"
                                                        for ln, ns in sorted(by_len.items())))
    return out


def _rail_lines(layout: Layout, d: dict) -> list[str]:
    rows = []
    for r, rail in zip(d["rails"], layout.rails):
        seats = rail.seat_sleepers
        rows.append([r["name"], r["role"], r["section"], f"{r['x_start_m']:.3f}", f"{r['x_end_m']:.3f}",
                     f"{r['x_end_m'] - r['x_start_m']:.3f}", f"{r['y_start_m']:+.3f}", f"{r['y_end_m']:+.3f}",
                     format_ranges(seats) if seats else "-",
                     format_ranges([n for n, f in zip(seats, rail.seat_fastened) if not f])
                     if r["unfastened_seats"] else "-",
                     r["joined_to"] or "-"])
    return ["Rails"] + _table(["rail", "role", "section", "from (m)", "to (m)", "length (m)", "y from (m)", "y to (m)",
                               "on sleepers", "on slide plates", "joined to"], rows, right={3, 4, 5, 6, 7})


def _rail_count(plates: list[dict]) -> str:
    """How many rails the plates carry: "2", or "1-2" if they differ."""
    counts = {len(p["rails"]) for p in plates}
    return str(counts.pop()) if len(counts) == 1 else f"{min(counts)}-{max(counts)}"


def _plate_lines(layout: Layout, d: dict) -> list[str]:
    kind_sleepers = d["plate_kind_sleepers"]
    rows = []
    for kind in sorted(d["plates_by_kind"], key=lambda k: (k != "single", _kind_order(k))):
        plates = [p for p in d["plates"] if p["kind"] == kind]
        lengths = [p["length_m"] for p in plates]
        ranges = ", ".join(f"{a}-{b}" if a != b else str(a) for a, b in kind_sleepers[kind]) \
            if kind != "single" else "(all other seats)"
        rows.append([kind, str(len(plates)), _rail_count(plates), f"{min(lengths):.3f}-{max(lengths):.3f}",
                     _span([p["pad_modulus_kN_per_mm_per_m"] for p in plates]), ranges])
    out = [f"Plates ({len(layout.plates)})"]
    out += _table(["kind", "count", "rails", "plate length (m)", "pad modulus ((kN/mm)/m)", "sleepers"], rows,
                  right={1, 2})
    out += ["", "  plates by number of rails sharing them:"]
    rows = []
    for n, count in d["plates_by_rail_count"].items():
        plates = [p for p in d["plates"] if len(p["rails"]) == int(n)]
        kinds_n = Counter(p["kind"] for p in plates)
        detail = []
        for kind in sorted(kinds_n, key=_kind_order):
            sl = [p["sleeper"] for p in plates if p["kind"] == kind]
            detail.append(f"{kind} x{kinds_n[kind]}" + (f" on {format_ranges(sl)}" if kind != "single" else ""))
        rows.append([n, str(count), "; ".join(detail)])
    return out + _table(["rails", "plates", "kinds (sleepers)"], rows, right={0, 1})


def _block_and_panel_lines(layout: Layout, d: dict) -> list[str]:
    out = [f"Spacer blocks ({len(d['spacer_blocks'])})"]
    if d["spacer_blocks"]:
        rows = [[f"{b['x_m']:.3f}", _nearest_sleepers(layout, b["x_m"]), " + ".join(b["rails"]),
                 f"{b['stiffness_kN_per_mm']:g}"] for b in d["spacer_blocks"]]
        out += _table(["x (m)", "sleepers", "rails", "stiffness (kN/mm)"], rows, right={0})
    else:
        out.append("  none")
    out += ["", "Panels"]
    if d["panels"]:
        rows = [[name, f"{a}-{b}", str(b - a + 1), f"{d['panel_ranges_m'][name][0]:.3f}",
                 f"{d['panel_ranges_m'][name][1]:.3f}"] for name, (a, b) in d["panels"].items()]
        out += _table(["panel", "sleepers", "count", "from (m)", "to (m)"], rows, right={2, 3, 4})
    else:
        out.append("  none")
    return out


def _route_lines(d: dict) -> list[str]:
    out = ["Routes (rail carrying each side, x from-to in m)"]
    for name, route in d["routes"].items():
        out.append(f"  {name}")
        for side in ("stock", "inner"):
            segs = "  ->  ".join(f"{s['rail']} ({s['from_m']:.3f} to {s['to_m']:.3f})" for s in route[side])
            out.append(f"    {side:<6} {segs}")
    return out


def format_summary(layout: Layout | str | Path) -> str:
    """The layout summary as readable terminal text."""
    layout = load_layout(layout)
    d = layout_summary(layout)
    out = [f"Layout {d['name']}: {d['description']}"] + ([f"  file: {d['source']}"] if d["source"] else []) + [""]
    for part in (_sleeper_lines(layout, d), _rail_lines(layout, d), _plate_lines(layout, d),
                 _block_and_panel_lines(layout, d)):
        out += part + [""]
    return "\n".join(out + _route_lines(d))


def _kind_order(kind: str) -> tuple:
    return tuple(ROLE_ORDER.get(part, 99) for part in kind.split("+"))


def _length_span(pair) -> str:
    lo, hi = pair
    return f"{lo:.2f} m" if abs(hi - lo) < 5e-4 else f"{lo:.2f} to {hi:.2f} m"


def _span(values: list[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.4g}" if abs(hi - lo) <= 1e-9 * max(1.0, abs(hi)) else f"{lo:.4g}-{hi:.4g}"


if __name__ == "__main__":  # python -m padopt.io.layout_report [layout]
    print(format_summary(sys.argv[1] if len(sys.argv) > 1 else "cn18"))
