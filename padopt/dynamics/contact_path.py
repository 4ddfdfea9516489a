"""Which rails a wheel touches along a route: the contact segments of each side (one rail, or a rail pair of
the switch / crossing contact tables) and which route side runs under each vehicle side.

Units: m.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np

from padopt.dynamics.contact import TurnoutRailGeometry
from padopt.errors import InputError
from padopt.layout.model import Layout

PAIR_ROLES = {("stock", "switch"): "switch", ("wing", "point"): "crossing"}


@dataclass(frozen=True)
class ContactSegment:
    """Over x_from <= x < x_to (m) a wheel bears on `main`, and on `second` too where `pair` names a rail
    pair of the contact geometry; s = x - s0 (m) is the distance from the second rail's tip."""

    x_from: float
    x_to: float
    main: str
    second: str | None = None
    pair: str | None = None
    s0: float = 0.0
    h0: float = 0.0  # m, gap offset at x_from of a single-rail segment, fading linearly to 0 over ramp_m
    ramp_m: float = 0.0

    def offset(self, x: np.ndarray) -> np.ndarray:
        """Gap offset (m) of a single-rail segment at x (m): h0 run out linearly over ramp_m (assumption
        D12)."""
        if self.h0 == 0.0 or self.ramp_m <= 0.0:
            return np.zeros_like(x)
        return self.h0 * np.clip(1.0 - (x - self.x_from) / self.ramp_m, 0.0, 1.0)


@dataclass(frozen=True)
class RailPairSpan:
    """Where a wheel bears on a rail pair: x_from <= x < x_to (m) from the second rail's tip to the end of the
    pair's contact table; h_end (m) is the second rail's gap offset at the table's end."""

    x_from: float
    x_to: float
    main: str
    second: str
    pair: str
    h_end: float


def _rail_pair_spans(layout: Layout, route: str, side: str,
                     geometry: TurnoutRailGeometry) -> tuple[RailPairSpan, ...]:
    """The rail pairs along one side of a route: wherever its rail changes from a stock to a switch rail (or
    a wing to a point rail), over the pair's table s in [0, s_last] from the second rail's start."""
    spans = []
    for a, b in pairwise(getattr(layout.routes[route], side)):
        kind = PAIR_ROLES.get((layout.rail(a.rail).role, layout.rail(b.rail).role))
        if kind is None:
            continue
        second, main = layout.rail(b.rail), layout.rail(a.rail)
        s_last = float(geometry[kind].s_m[-1])
        x0, x1 = second.x_start, second.x_start + s_last
        if main.x_start > x0 + 1e-9 or main.x_end < x1 - 1e-9 or second.x_end < x1 - 1e-9:
            raise InputError(f"route {route}: rails '{a.rail}' and '{b.rail}' do not both cover the {kind} "
                             f"contact table ({x0:.3f}-{x1:.3f} m)", source=layout.source)
        h_end = float(geometry[kind].offsets(np.array([s_last]))[1][0])
        spans.append(RailPairSpan(x0, x1, a.rail, b.rail, kind, h_end))
    return tuple(spans)


def _merge_equal_neighbours(segments: list[ContactSegment]) -> list[ContactSegment]:
    """Neighbouring segments on the same rails joined into one."""
    merged = [segments[0]]
    for s in segments[1:]:
        m = merged[-1]
        if (s.main, s.second, s.pair) == (m.main, m.second, m.pair):
            merged[-1] = replace(m, x_to=s.x_to)
        else:
            merged.append(s)
    return merged


def contact_path(layout: Layout, route: str, side: str, geometry: TurnoutRailGeometry,
                 run_out_m: float = 1.0) -> tuple[ContactSegment, ...]:
    """Contact segments of one side ('stock' or 'inner') of a route.

    Where the route's rail changes from a stock to a switch rail (or a wing to a point rail) the wheel bears
    on both over the pair's table, s in [0, s_last] from the second rail's start (its tip); elsewhere on
    the route's rail. A residual offset of the second rail at the table's end (crossing: -0.02 mm) is run out
    linearly over run_out_m behind it, so that the offset has no step (a step of 0.02 mm would be an impact
    of ~10 kN)."""
    segs = getattr(layout.routes[route], side)
    spans = _rail_pair_spans(layout, route, side, geometry)
    cuts = sorted({s.x_from for s in segs} | {s.x_to for s in segs} | {p.x_from for p in spans}
                  | {p.x_to for p in spans})
    out = []
    for x0, x1 in pairwise(cuts):
        mid = 0.5 * (x0 + x1)
        span = next((p for p in spans if p.x_from <= mid < p.x_to), None)
        if span is not None:
            out.append(ContactSegment(x0, x1, span.main, span.second, span.pair, span.x_from))
        else:
            out.append(ContactSegment(x0, x1, layout.routes[route].rail_at(side, mid)))
    merged = _merge_equal_neighbours(out)
    for i in range(1, len(merged)):
        before = merged[i - 1]
        if before.pair is not None and merged[i].pair is None:
            h_end = next(p.h_end for p in spans if p.pair == before.pair)
            merged[i] = replace(merged[i], h0=h_end, ramp_m=run_out_m)
    return tuple(merged)


def vehicle_sides(layout: Layout, route: str) -> dict[str, str]:
    """Route side ('stock' / 'inner') under each vehicle side. The vehicle's y points right, the layout's
    left, so the route rail with layout y > 0 at the turnout front carries the vehicle's left wheels."""
    sx = layout.sleeper_x
    out = {}
    for side in ("stock", "inner"):
        name = layout.routes[route].rail_at(side, layout.turnout_front)
        y = float(layout.rail(name).y_at(layout.turnout_front, sx))
        out["left" if y > 0 else "right"] = side
    if set(out) != {"left", "right"}:
        raise InputError(f"route {route}: its two rails are on the same side of the centreline")
    return out
