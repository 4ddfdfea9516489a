"""Which rails a wheel touches along a route: the contact segments of each side (one rail, or a rail pair of
the switch / crossing contact tables), which route side runs under each vehicle side, and the route's
curvature in plan (route_curvature: the diverging route's lead curve, for the full model's curve terms).

Units: m, 1/m.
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


def section_paths(paths: dict[str, tuple[ContactSegment, ...]], route: str) -> dict[str, tuple[ContactSegment, ...]]:
    """The contact paths with each rail pair named by its control sections in data/profiles (the full model's
    tables): the main route's pairs as they are ('switch', 'crossing'), another route's as '<pair>_<route>'
    ('switch_diverging': the curved switch rail and its straight stock rail; 'crossing_diverging': the
    diverging side of the crossing, wing and point rail; their sections, assumption FC4)."""
    if route == "main":
        return dict(paths)
    return {side: tuple(replace(seg, pair=f"{seg.pair}_{route}") if seg.pair else seg for seg in segs)
            for side, segs in paths.items()}


CURVED_MIN_PER_M = 5e-5  # 1/m: a route's stretch is curved where its smoothed curvature exceeds this (R < 20 km)
CURVATURE_SMOOTHING = 5  # seats in the running mean that picks the curved stretches out of the seats' rounding


@dataclass(frozen=True, eq=False)
class RouteCurvature:
    """A route's plan curvature, piecewise constant: kappa[i] (1/m, > 0 curving toward the layout's +y, the
    left) over x_from[i] <= x < x_to[i] (m), 0 elsewhere (straight)."""

    x_from: np.ndarray
    x_to: np.ndarray
    kappa: np.ndarray

    @property
    def straight(self) -> bool:
        return len(self.kappa) == 0

    def at(self, x) -> np.ndarray:
        """Curvature (1/m) at x (m)."""
        x = np.asarray(x, float)
        out = np.zeros_like(x)
        for a, b, k in zip(self.x_from, self.x_to, self.kappa, strict=True):
            out = np.where((x >= a) & (x < b), k, out)
        return out

    def integrals(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(theta, Y) at x (m): the heading change int kappa dx (rad) and its integral int theta dx (m) from
        x = -inf, exact for the piecewise-constant curvature (small angles)."""
        x = np.asarray(x, float)
        theta, Y = np.zeros_like(x), np.zeros_like(x)
        for a, b, k in zip(self.x_from, self.x_to, self.kappa, strict=True):
            inside = np.clip(x, a, b) - a  # m of this stretch behind x
            theta += k * inside
            Y += k * (0.5 * inside ** 2 + inside * np.maximum(x - b, 0.0))
        return theta, Y


def _seat_line(layout: Layout, route: str, side: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(x, y) (m) of the seats of each rail along one side of a route, within its segment."""
    out = []
    for seg in getattr(layout.routes[route], side):
        rail = layout.rail(seg.rail)
        x = np.array([layout.sleeper_x[s] for s in rail.seat_sleepers])
        y = np.array(rail.seat_y)
        on = (x >= seg.x_from - 1e-9) & (x <= seg.x_to + 1e-9)
        if on.sum() >= 3:
            out.append((x[on], y[on]))
    return out


def _seat_curvature(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Curvature (1/m) at the interior points of a polyline y(x) (m): second divided differences."""
    h1, h2 = np.diff(x)[:-1], np.diff(x)[1:]
    return 2.0 * ((y[2:] - y[1:-1]) / h2 - (y[1:-1] - y[:-2]) / h1) / (h1 + h2)


def _half_crossing(xs: np.ndarray, u: np.ndarray, a: int, b: int) -> tuple[float, float]:
    """(lo, hi) (m): where u (> 0 inside the stretch a..b-1 of seats xs) first rises to and last falls from
    half its median, interpolated linearly between seats."""
    half = 0.5 * float(np.median(u[a:b]))
    i = a + int(np.argmax(u[a:b] >= half))
    j = b - 1 - int(np.argmax(u[a:b][::-1] >= half))
    lo = xs[i] if i == 0 else float(np.interp(half, [u[i - 1], u[i]], [xs[i - 1], xs[i]]))
    hi = xs[j] if j == len(u) - 1 else float(np.interp(half, [u[j + 1], u[j]], [xs[j + 1], xs[j]]))
    return lo, hi


def route_curvature(layout: Layout, route: str) -> RouteCurvature:
    """The plan curvature of a route from the layout's rail seats (assumption FC3): along the route's stock
    side (one rail over the whole of each of cn18's routes, parallel to the route's centreline), the seats'
    second differences smoothed by a running mean over CURVATURE_SMOOTHING seats; where that exceeds
    CURVED_MIN_PER_M in size the route is curved, from and to where the smoothed curvature crosses half its
    median, at the constant curvature that gives the polyline's heading change across the stretch (the layout's
    step at a curve's ends stays a step; a transition curve in a layout would be replaced by a step at its
    middle). The seats' 0.01 mm rounding gives about 2e-5 1/m of noise per seat, 40 times below the threshold."""
    x_from, x_to, kappa = [], [], []
    for x, y in _seat_line(layout, route, "stock"):
        k = _seat_curvature(x, y)  # at x[1:-1]
        ks = np.convolve(k, np.ones(min(CURVATURE_SMOOTHING, len(k))) / min(CURVATURE_SMOOTHING, len(k)), "same")
        sign = np.where(np.abs(ks) > CURVED_MIN_PER_M, np.sign(ks), 0.0)
        edges = np.flatnonzero(np.diff(np.concatenate([[0.0], sign, [0.0]])))
        heading = np.arctan(np.diff(y) / np.diff(x))  # per bay
        for a, b in pairwise(edges):
            if sign[a] == 0.0 or np.any(sign[a:b] != sign[a]):
                continue
            lo, hi = _half_crossing(x[1:-1], sign[a] * ks, a, b)
            turn = heading[min(b + 2, len(heading) - 1)] - heading[max(a - 2, 0)]
            x_from.append(lo)
            x_to.append(hi)
            kappa.append(float(turn / (hi - lo)))
    return RouteCurvature(np.array(x_from), np.array(x_to), np.array(kappa))
