"""The Chinese No. 18 high-speed turnout derived from its design geometry, and the script that writes
padopt/data/cn18.toml from it (``python -m padopt.layout.cn18 > padopt/data/cn18.toml``).

Coordinates: x along the main line from the front of the turnout (m), y lateral, positive to the left;
the turnout diverges to the right. The diverging centreline is one circle of radius LEAD_RADIUS tangent
to the main centreline at x_T, continued by its tangent at the crossing angle alpha = atan(1/18); the
turnout centre (where that tangent meets the main centreline) lies FRONT_LENGTH from the front. Every rail
line is a parallel offset of one of the two centrelines. Values not published are named assumptions (the
ASSUMPTIONS table, repeated in the file and docs/assumptions.md); only those are calibrated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# ---- published design values (reference section 1 and 7) ------------------------------------------------
GAUGE = 1.435  # m
FRONT_LENGTH = 31.729  # m, front of turnout to turnout centre
TOTAL_LENGTH = 69.0  # m
LEAD_RADIUS = 1100.0  # m, diverging centreline
CROSSING_NUMBER = 18.0  # crossing 1:18
N_SLEEPERS = 115
PITCH = 0.6  # m
RAIL_PAD = 200e6  # N/m, reference Table 1 / section 2.2
ORIGINAL_PAD_MODULUS = 100e6  # N/m per m, reference section 2.2
BALLAST_MODULUS = 107e6  # N/m per m, reference section 2.2
PLAIN_FASTENER = 50e6  # N/m, ordinary track, reference section 2.3

# ---- named assumptions (calibratable; keep few) -----------------------------------------------------------
ASSUMPTIONS = {
    "A1_lead_curve": "the lead curve is tangent to the main centreline at x_T = front length - R tan(alpha/2) "
                     "(1.197 m); the 24 mm separation and the switch rail's straight entry are neglected. "
                     "With R = 1100 m the curve reaches alpha only 4.8 m behind the mathematical crossing "
                     "point, so the rails cross on the curve (derived, not published)",
    "A2_rail_centre": "a rail's centreline lies half a CN60 head width (36.5 mm) to the field side of its "
                      "gauge line",
    "A3_switch_rail_position": "a switch rail lies beside its stock rail with centres at least 0.10 m apart "
                               "(closed position for both switch rails)",
    "A4_plates": "shared plates on the sleepers the reference's Table 2 names (stock+switch 1-58 both sides, "
                 "closure+closure 80-92, wing+point 93-114, stock+check 85-98); a plate extends half a "
                 "standard plate length (standard_plate_length_m) beyond its outer rails",
    "A5_plate_section": "iron base plate as a steel beam 0.18 m wide (along the rail), plate_thickness_m thick",
    "A6_sleeper_section": "turnout and plain sleepers: C60 concrete beam 0.26 m wide, sleeper_height_m deep",
    "A7_sleeper_length": "sleepers aligned on the straight side (left end at y = +1.3 m), long enough to "
                         "carry 0.546 m beyond the outermost rail centre, in 0.1 m steps, at least 2.6 m; "
                         "the long bearers continue 15 m behind the turnout",
    "A8_spacer_blocks": "spacer blocks (5000 kN/mm, effectively rigid): closure rails 53.4 and 54.0 m; "
                        "long-short point 62.4 and 63.0 m; wing-point 66.9 and 67.5 m. At the point heel "
                        "(66.9 and 67.5 m) the long and short point rails are also bolted to each other, so "
                        "all four crossing rails are tied there; that heel block's vertical stiffness "
                        "(heel_block_stiffness_kN_per_mm: bolts in clearance holes, an equivalent value) is "
                        "calibrated. The switch-heel devices are taken as longitudinal limiters with no "
                        "vertical coupling: the reference's Figure 4 shows no stiffness peak at the switch heel",
    "A9_panels": "switch panel 1-58, closure panel 59-92, crossing panel 93-115 (ends of Table 2's classes)",
    "A10_components": "switch rails toe to 34.8 m (heel), resting on slide plates up to sleeper 40; closure "
                      "rails to 55.5 m; wing rails 55.5-68.4 m with a 45 mm flangeway; point rails on slide "
                      "plates up to sleeper 106; short point rail from where the V is 0.15 m wide",
    "A11_section_profiles": "switch and point rails: inertia factor 0.45 and area factor 0.60 at the tip, "
                            "rising linearly to 1.0 at 12 m (switch) and 6 m (point) from the tip",
    "A12_load_transfer": "the inner rail changes from stock to switch rail where the switch rail top is "
                         "15 mm wide (6.94 m, near the reference's 6.77 m force peak), from wing to point rail "
                         "where the point top is 30 mm wide (57.97 m, on its first slide plate), and on the "
                         "diverging line from long to short point rail at the first long-short spacer block",
    "A13_check_rail": "check rail centre 0.1135 m from the curved stock rail centre (42 mm flangeway), "
                      "sleepers 85-98",
    "A14_approach_fastening": "approach plates: one standard plate per rail whose pad gives the ordinary "
                              "50 kN/mm fastener with the 200 kN/mm rail pad",
    "A15_slide_contact": "a switch or point rail on a slide plate bears on the plate's steel slide surface "
                         "with no rubber rail pad: a bilateral linear spring of slide_contact_stiffness_kN_per_mm "
                         "(steel contact, far stiffer than the 200 kN/mm rail pad; calibrated)",
}

# the parameters behind the assumptions; calibration changes these and regenerates the file
INITIAL_PARAMETERS = {  # the first guesses, before calibration
    "standard_plate_length_m": 0.40,  # A4
    "plate_thickness_m": 0.040,  # A5
    "sleeper_height_m": 0.22,  # A6
    "slide_contact_stiffness_kN_per_mm": 200.0,  # A15: first guess, as a rail pad
    "heel_block_stiffness_kN_per_mm": 5000.0,  # A8: first guess, as the other blocks
}
# calibrated against the reference's Figure 4 levels and peaks (padopt/data/targets/xu2016_figure4.csv) with
# `padopt calibrate cn18 --target padopt/data/targets/xu2016_figure4.csv -o padopt/data/cn18.toml`
DEFAULT_PARAMETERS = {
    "standard_plate_length_m": 0.5,  # A4, at its upper bound
    "plate_thickness_m": 0.08,  # A5, at its upper bound
    "sleeper_height_m": 0.26,  # A6, at its upper bound
    "slide_contact_stiffness_kN_per_mm": 5000.0,  # A15, at its upper bound (steel contact)
    "heel_block_stiffness_kN_per_mm": 219.208,  # A8
}
PROVENANCE = ('calibrated by `padopt calibrate` against xu2016_figure4.csv: standard_plate_length_m = 0.5, plate_thickness_m = 0.08, sleeper_height_m = 0.26, slide_contact_stiffness_kN_per_mm = 5000, heel_block_stiffness_kN_per_mm = 219.2; rms 20.40 % -> 8.38 % over the fitted targets')
HEAD_HALF = 0.0365  # A2
SWITCH_MIN_CENTRE_DISTANCE = 0.10  # A3
WING_FLANGEWAY = 0.045  # A10
CHECK_CENTRE_DISTANCE = 0.1135  # A13
TRANSFER_TOP_WIDTH = 0.015  # A12, switch
POINT_TRANSFER_TOP_WIDTH = 0.030  # A12, point
SHORT_POINT_V_WIDTH = 0.15  # A10
SWITCH_HEEL_X = 34.8  # A10
SWITCH_SLIDE_LAST_SLEEPER = 40  # A10
CLOSURE_END_X = 55.5  # A10
WING_END_X = 68.4  # A10
POINT_SLIDE_LAST_SLEEPER = 106  # A10
SPACER_BLOCK_STIFFNESS = 5000e6  # A8
SLEEPER_OVERHANG = 0.546  # A7
SLEEPER_LEFT_END = 1.3  # A7
APPROACH_SLEEPERS = 25  # 15 m of plain track before and after


@dataclass(frozen=True)
class Geometry:
    """The turnout's design geometry: lead curve and crossing."""

    gauge: float = GAUGE
    front_length: float = FRONT_LENGTH
    radius: float = LEAD_RADIUS
    crossing_number: float = CROSSING_NUMBER

    @property
    def alpha(self) -> float:
        """Crossing angle (rad)."""
        return math.atan(1.0 / self.crossing_number)

    @property
    def x_tangent(self) -> float:
        """Where the lead curve leaves the main centreline (m): the switch toe."""
        return self.front_length - self.radius * math.tan(self.alpha / 2)

    def curve_end(self, offset: float) -> float:
        """x (m) where the offset line (offset m to the left of the diverging centreline) leaves the circle."""
        return self.x_tangent + (self.radius + offset) * math.sin(self.alpha)

    def diverging_line(self, x: np.ndarray, offset: float) -> np.ndarray:
        """y (m) of the line `offset` m to the left of the diverging centreline, at x (m).

        Circle of radius R + offset about (x_T, -R) up to the tangent point, then the straight at alpha;
        in front of x_T the line is the main line's parallel at y = offset."""
        x = np.asarray(x, dtype=float)
        r = self.radius + offset
        xt, xe = self.x_tangent, self.curve_end(offset)
        dx = np.clip(x - xt, 0.0, None)
        on_circle = -self.radius + np.sqrt(np.maximum(r**2 - dx**2, 0.0))
        ye = -self.radius + r * math.cos(self.alpha)
        straight = ye - (x - xe) * math.tan(self.alpha)
        return np.where(x <= xt, offset, np.where(x <= xe, on_circle, straight))

    def left_diverging_gauge(self, x):
        """y of the diverging route's left gauge line (curved switch, curved closure, point side)."""
        return self.diverging_line(x, self.gauge / 2)

    def right_diverging_gauge(self, x):
        """y of the diverging route's right gauge line (curved stock rail)."""
        return self.diverging_line(x, -self.gauge / 2)

    @property
    def crossing_x(self) -> float:
        """x (m) where the diverging left gauge line crosses the main right gauge line (y = -gauge/2)."""
        return _solve(lambda x: float(self.left_diverging_gauge(x)) + self.gauge / 2, self.x_tangent + 1, 100)

    @property
    def mathematical_crossing_x(self) -> float:
        """x (m) where the rear tangent of the diverging left gauge line meets y = -gauge/2: front length
        + (g/2)(1 + cos a)/sin a * cos a + (g/2) sin a (the reference's ~57.6 m)."""
        a, g = self.alpha, self.gauge
        t = (g / 2) * (1 + math.cos(a)) / math.sin(a)
        return self.front_length + t * math.cos(a) + (g / 2) * math.sin(a)

    def v_width(self, x):
        """Width (m) between the two gauge lines behind the crossing: the point's top width."""
        return -self.gauge / 2 - self.left_diverging_gauge(x)

    def switch_top_width(self, x):
        """Gauge-line separation (m) of the curved switch rail from its stock rail: its top width grows from 0."""
        return self.gauge / 2 - self.left_diverging_gauge(x)


def _solve(f, lo, hi):
    from scipy.optimize import brentq

    return float(brentq(f, lo, hi))


def rail_lines(geo: Geometry):
    """Centre-line functions y(x) (m) and extents of every rail."""
    g, h = geo.gauge, HEAD_HALF
    xt = geo.x_tangent
    x0 = -APPROACH_SLEEPERS * PITCH
    x1 = TOTAL_LENGTH + APPROACH_SLEEPERS * PITCH
    xc = geo.crossing_x
    throat = _solve(lambda x: -float(geo.v_width(x)) - WING_FLANGEWAY, xt + 10, xc)
    x_short = _solve(lambda x: float(geo.v_width(x)) - SHORT_POINT_V_WIDTH, xc, x1)
    left_g = geo.left_diverging_gauge
    right_g = geo.right_diverging_gauge

    def straight_stock(x):
        return np.full_like(np.asarray(x, float), g / 2 + h)

    def curved_stock(x):
        return right_g(x) - h

    def curved_switch(x):
        sep = np.maximum(SWITCH_MIN_CENTRE_DISTANCE, geo.switch_top_width(x))
        return straight_stock(x) - sep

    def straight_switch(x):
        sep = np.maximum(SWITCH_MIN_CENTRE_DISTANCE, -g / 2 - right_g(x))
        return curved_stock(x) + sep

    def main_right(x):
        return np.full_like(np.asarray(x, float), -g / 2 - h)

    def left_running(x):
        return left_g(x) + h

    def left_wing(x):
        x = np.asarray(x, float)
        return np.where(x <= throat, left_g(x) + h, -g / 2 + WING_FLANGEWAY + h)

    def right_wing(x):
        x = np.asarray(x, float)
        return np.where(x <= throat, -g / 2 - h, left_g(x) - WING_FLANGEWAY - h)

    def check_rail(x):
        return curved_stock(x) + CHECK_CENTRE_DISTANCE

    s85, s98 = (85 - 0.5) * PITCH, (98 - 0.5) * PITCH
    # name, role, section, x_start, x_end, y(x), joined_to
    lines = [
        ("straight_stock", "stock", "CN60", x0, x1, straight_stock, ""),
        ("curved_stock", "stock", "CN60", x0, x1, curved_stock, ""),
        ("straight_switch", "switch", "CN60AT", xt, SWITCH_HEEL_X, straight_switch, ""),
        ("curved_switch", "switch", "CN60AT", xt, SWITCH_HEEL_X, curved_switch, ""),
        ("straight_closure", "closure", "CN60", SWITCH_HEEL_X, CLOSURE_END_X, main_right, "straight_switch"),
        ("curved_closure", "closure", "CN60", SWITCH_HEEL_X, CLOSURE_END_X, left_running, "curved_switch"),
        ("right_wing", "wing", "CN60", CLOSURE_END_X, WING_END_X, right_wing, "straight_closure"),
        ("left_wing", "wing", "CN60", CLOSURE_END_X, WING_END_X, left_wing, "curved_closure"),
        ("long_point", "point", "CN60AT", xc, TOTAL_LENGTH, main_right, ""),
        ("short_point", "point", "CN60AT", x_short, TOTAL_LENGTH, left_running, ""),
        ("check_rail", "check", "CHECK", s85 - PITCH / 2, s98 + PITCH / 2, check_rail, ""),
        ("rear_main_right", "plain", "CN60", TOTAL_LENGTH, x1, main_right, "long_point"),
        ("rear_diverging_left", "plain", "CN60", TOTAL_LENGTH, x1, left_running, "short_point"),
    ]
    marks = {"x_tangent": xt, "crossing_x": xc, "throat_x": throat, "short_point_x": x_short,
             "switch_transfer_x": xt + math.sqrt(2 * (geo.radius + g / 2) * TRANSFER_TOP_WIDTH),
             "point_transfer_x": _solve(lambda x: float(geo.v_width(x)) - POINT_TRANSFER_TOP_WIDTH, xc, x1)}
    return lines, marks


def sleeper_x(number: int) -> float:
    """x (m) of sleeper `number`: turnout sleepers 1..115 at (n - 0.5) pitch; approach sleepers beyond."""
    return (number - 0.5) * PITCH


SHARED_PLATES = [  # (first sleeper, last sleeper, rails sharing one plate) from the reference's Table 2
    (1, 58, ("straight_stock", "curved_switch")),
    (1, 58, ("curved_stock", "straight_switch")),
    (80, 92, ("curved_closure", "straight_closure")),
    (85, 98, ("curved_stock", "check_rail")),
    (93, 114, ("left_wing", "long_point", "short_point", "right_wing")),
]
SWITCH_FICTIVE = {"curved_switch": ("straight_stock", -1), "straight_switch": ("curved_stock", +1)}


def build(parameters: dict | None = None) -> dict:
    """The layout as plain data (SI) plus the marks of the geometry; written to TOML by `to_toml`."""
    p = {**DEFAULT_PARAMETERS, **(parameters or {})}
    geo = Geometry()
    lines, marks = rail_lines(geo)
    numbers = list(range(1 - APPROACH_SLEEPERS, N_SLEEPERS + APPROACH_SLEEPERS + 1))
    sxs = {n: sleeper_x(n) for n in numbers}
    rails = []
    seat_y = {}
    for name, role, section, xa, xb, fy, joined in lines:
        seats = [n for n in numbers if xa <= sxs[n] < xb]  # a joint on a sleeper: the seat is the next rail's
        ys = [float(fy(sxs[n])) for n in seats]
        if role == "switch":
            fastened = [n > SWITCH_SLIDE_LAST_SLEEPER for n in seats]
        elif role == "point":
            fastened = [n > POINT_SLIDE_LAST_SLEEPER for n in seats]
        else:
            fastened = [True] * len(seats)
        profile = None
        if role in ("switch", "point"):
            ramp = 12.0 if role == "switch" else 6.0
            profile = {"s": [0.0, ramp], "area_factor": [0.60, 1.0], "inertia_factor": [0.45, 1.0]}
        rails.append({"name": name, "role": role, "section": section, "x_start": xa, "x_end": xb,
                      "y_start": float(fy(xa)), "y_end": float(fy(xb)), "seats": seats, "seat_y": ys,
                      "fastened": fastened, "joined_to": joined, "profile": profile})
        for n, y in zip(seats, ys):
            seat_y[(name, n)] = y

    fastened_at = {(r["name"], n) for r in rails for n, f in zip(r["seats"], r["fastened"]) if f}
    slide = p["slide_contact_stiffness_kN_per_mm"] * 1e6  # A15, N/m
    half = p["standard_plate_length_m"] / 2
    approach_modulus = plate_pad_for_fastener(PLAIN_FASTENER, RAIL_PAD, p["standard_plate_length_m"])
    plates = []
    for n in numbers:
        on = [r["name"] for r in rails if (r["name"], n) in seat_y]
        groups = []
        for a, b, members in SHARED_PLATES:
            if a <= n <= b:
                present = [m for m in members if m in on]
                if present:
                    groups.append(present)
        grouped = {m for grp in groups for m in grp}
        groups += [[m] for m in on if m not in grouped]
        for grp in groups:
            ys = [seat_y[(m, n)] for m in grp]
            # plates of a stock+switch pair ahead of the toe already carry the switch rail's seat width
            if len(grp) == 1 and 1 <= n <= 58 and grp[0] in ("straight_stock", "curved_stock"):
                sign = -1 if grp[0] == "straight_stock" else +1
                ys = ys + [ys[0] + sign * SWITCH_MIN_CENTRE_DISTANCE]
            turnout = 1 <= n <= N_SLEEPERS
            plates.append({"sleeper": n, "y_min": min(ys) - half, "y_max": max(ys) + half, "rails": grp,
                           "rail_pads": [RAIL_PAD if (m, n) in fastened_at else slide for m in grp],
                           "pad_modulus": ORIGINAL_PAD_MODULUS if turnout else approach_modulus})
    sleepers = []
    for n in numbers:
        ys = [y for (name, m), y in seat_y.items() if m == n]
        need = SLEEPER_LEFT_END - (min(ys) - SLEEPER_OVERHANG)
        length = round(max(2.6, math.ceil(need / 0.1 - 1e-3) * 0.1), 4)
        sleepers.append({"number": n, "x": sxs[n], "y_min": round(SLEEPER_LEFT_END - length, 4),
                         "y_max": SLEEPER_LEFT_END})
    x0, x1 = numbers[0], numbers[-1]
    st, sw = marks["switch_transfer_x"], marks["point_transfer_x"]
    xs0, xs1 = -APPROACH_SLEEPERS * PITCH, TOTAL_LENGTH + APPROACH_SLEEPERS * PITCH
    xsp = 62.4  # first long-short spacer block (A8, A12)
    routes = {
        "main": {"stock": [("straight_stock", xs0, xs1)],
                 "inner": [("curved_stock", xs0, st), ("straight_switch", st, SWITCH_HEEL_X),
                           ("straight_closure", SWITCH_HEEL_X, CLOSURE_END_X), ("right_wing", CLOSURE_END_X, sw),
                           ("long_point", sw, TOTAL_LENGTH), ("rear_main_right", TOTAL_LENGTH, xs1)]},
        "diverging": {"stock": [("curved_stock", xs0, xs1)],
                      "inner": [("straight_stock", xs0, st), ("curved_switch", st, SWITCH_HEEL_X),
                                ("curved_closure", SWITCH_HEEL_X, CLOSURE_END_X), ("left_wing", CLOSURE_END_X, sw),
                                ("long_point", sw, xsp), ("short_point", xsp, TOTAL_LENGTH),
                                ("rear_diverging_left", TOTAL_LENGTH, xs1)]},
    }
    rigid, heel = SPACER_BLOCK_STIFFNESS, p["heel_block_stiffness_kN_per_mm"] * 1e6
    blocks = [  # (x, rail, rail, stiffness N/m, group): assumption A8
        (53.4, "curved_closure", "straight_closure", rigid, ""), (54.0, "curved_closure", "straight_closure", rigid, ""),
        (62.4, "long_point", "short_point", rigid, ""), (63.0, "long_point", "short_point", rigid, ""),
        (66.9, "left_wing", "long_point", rigid, ""), (67.5, "left_wing", "long_point", rigid, ""),
        (66.9, "right_wing", "short_point", rigid, ""), (67.5, "right_wing", "short_point", rigid, ""),
        (66.9, "long_point", "short_point", heel, "point_heel"), (67.5, "long_point", "short_point", heel, "point_heel"),
    ]
    return {"parameters": p, "marks": marks, "rails": rails, "plates": plates, "sleepers": sleepers,
            "routes": routes, "blocks": blocks, "first": x0, "last": x1}


def _f(v: float, nd: int = 4) -> str:
    return repr(round(float(v), nd))


def to_toml(parameters: dict | None = None, provenance: str = "") -> str:
    """The cn18 layout file as TOML text, with a comment on every assumed value."""
    d = build(parameters)
    p = d["parameters"]
    m = d["marks"]
    out = []
    w = out.append
    w("# Chinese No. 18 high-speed ballasted turnout (movable-point crossing), padopt layout file.")
    w("# Generated by `python -m padopt.layout.cn18` from the design values in padopt/layout/cn18.py;")
    w("# edit that script (or calibrate) and regenerate. Units are in the key names; y positive to the left,")
    w("# x from the front of the turnout along the main line. Sources: Xu et al. 2016 (reference), Table 1 and")
    w("# sections 1-2; the No. 18 envelope (front length 31.729 m, R = 1100 m) from the CARS design note.")
    if provenance:
        w(f"# {provenance}")
    w("")
    w("# The structure lists come first: TOML takes top-level keys only before the first [table].")
    w("# sleepers: turnout sleepers 1-115, approach sleepers before (<= 0) and after (>= 116): assumption A7")
    w("# ballast bed modulus 107 (kN/mm)/m per metre of sleeper, reference section 2.2")
    w("sleepers = [")
    for s in d["sleepers"]:
        w(f'  {{number = {s["number"]}, x_m = {_f(s["x"])}, y_min_m = {_f(s["y_min"])}, y_max_m = {_f(s["y_max"])}, '
          f'section = "concrete", ballast_modulus_kN_per_mm_per_m = 107.0}},')
    w("]")
    w("")
    w("# plates: shared plates per assumption A4; rail pads 200 kN/mm (reference), slide-plate contacts of")
    w(f"# unfastened switch and point rails {_f(p['slide_contact_stiffness_kN_per_mm'], 3)} kN/mm (A15); pad under the plate")
    w("# 100 (kN/mm)/m of plate length in the original design (reference), approach plates per A14")
    w("plates = [")
    for pl in d["plates"]:
        rails = ", ".join(f'"{x}"' for x in pl["rails"])
        pads = ", ".join(_f(v / 1e6, 3) for v in pl["rail_pads"])
        w(f'  {{sleeper = {pl["sleeper"]}, y_min_m = {_f(pl["y_min"], 5)}, y_max_m = {_f(pl["y_max"], 5)}, '
          f'rails = [{rails}], rail_pads_kN_per_mm = [{pads}], '
          f'pad_modulus_kN_per_mm_per_m = {_f(pl["pad_modulus"] / 1e6, 4)}, section = "iron"}},')
    w("]")
    w("")
    w("# spacer blocks: assumption A8")
    w("spacer_blocks = [")
    for x, a, b, k, group in d["blocks"]:
        tail = f', group = "{group}"}},  # heel block, calibrated (A8)' if group else "},"
        w(f'  {{x_m = {x}, rails = ["{a}", "{b}"], stiffness_kN_per_mm = {_f(k / 1e6, 3)}' + tail)
    w("]")
    w("")
    w("")
    w("[layout]")
    w('name = "cn18"')
    w('description = "Chinese No. 18 high-speed turnout, 115 sleepers at 0.6 m, R 1100 m, crossing 1:18"')
    w("turnout_front_m = 0.0")
    w("turnout_rear_m = 69.0  # total length, reference section 1")
    w("pitch_m = 0.6")
    w("")
    w("# geometry marks (derived, for information): switch toe x_T = %.3f m, rails cross at %.3f m," % (
        m["x_tangent"], m["crossing_x"]))
    w("# throat %.3f m, short point rail from %.3f m, load transfer to switch %.3f m, to point %.3f m" % (
        m["throat_x"], m["short_point_x"], m["switch_transfer_x"], m["point_transfer_x"]))
    w("")
    w("[calibration]  # the parameters behind the named assumptions; `padopt calibrate` fits these")
    w(f"standard_plate_length_m = {_f(p['standard_plate_length_m'])}  # assumption A4")
    w(f"plate_thickness_m = {_f(p['plate_thickness_m'])}  # assumption A5")
    w(f"sleeper_height_m = {_f(p['sleeper_height_m'])}  # assumption A6")
    w(f"slide_contact_stiffness_kN_per_mm = {_f(p['slide_contact_stiffness_kN_per_mm'], 3)}  # assumption A15")
    w(f"heel_block_stiffness_kN_per_mm = {_f(p['heel_block_stiffness_kN_per_mm'], 3)}  # assumption A8")
    w("")
    w("[assumptions]")
    for k, v in ASSUMPTIONS.items():
        w(f'{k} = "{v}"')
    w("")
    w("[rail_sections.CN60]  # reference Table 1; mass from Zhai, Wang & Lin 2004")
    w("area_cm2 = 77.45\nheight_mm = 176.0\ninertia_vertical_cm4 = 3217.0\ninertia_lateral_cm4 = 524.0")
    w("torsion_constant_cm4 = 215.0  # assumption: St Venant constant of a 60 kg/m rail (3-D model only)")
    w("shear_area_factor = 0.4  # assumption: vertical shear area ~ web area / area")
    w("young_modulus_GPa = 206.0\npoisson = 0.3\nmass_kg_per_m = 60.64")
    w("")
    w("[rail_sections.CN60AT]  # reference Table 1 (switch and point rails)")
    w("area_cm2 = 104.2\nheight_mm = 152.0\ninertia_vertical_cm4 = 2500.0\ninertia_lateral_cm4 = 906.0")
    w("torsion_constant_cm4 = 400.0  # assumption (3-D model only)")
    w("shear_area_factor = 0.4  # assumption")
    w("young_modulus_GPa = 206.0\npoisson = 0.3\nmass_kg_per_m = 81.8  # steel 7850 kg/m3 x area")
    w("")
    w("[rail_sections.CHECK]  # reference Table 1, sliced-channel check rail")
    w("area_cm2 = 65.8\nheight_mm = 152.0\ninertia_vertical_cm4 = 2037.0\ninertia_lateral_cm4 = 377.0")
    w("torsion_constant_cm4 = 150.0  # assumption (3-D model only)")
    w("shear_area_factor = 0.4  # assumption")
    w("young_modulus_GPa = 206.0\npoisson = 0.3\nmass_kg_per_m = 51.7  # steel 7850 kg/m3 x area")
    w("")
    w("[sleeper_sections.concrete]  # C60 concrete, reference section 2.2; section: assumption A6")
    w(f"width_m = 0.26  # assumption A6\nheight_m = {_f(p['sleeper_height_m'])}  # assumption A6")
    w("young_modulus_GPa = 36.5\npoisson = 0.15\ndensity_kg_per_m3 = 2500.0")
    w("")
    w("[plate_sections.iron]  # steel, reference section 2.2; section: assumption A5")
    w(f"width_m = 0.18  # assumption A5\nheight_m = {_f(p['plate_thickness_m'])}  # assumption A5")
    w("young_modulus_GPa = 206.0\npoisson = 0.3\ndensity_kg_per_m3 = 7850.0")
    w("")
    w("[panels]  # assumption A9")
    w("switch = [1, 58]\nclosure = [59, 92]\ncrossing = [93, 115]")
    w("")
    w("# rails: centrelines from the lead-curve and crossing geometry (assumptions A1-A3, A10, A11, A13)")
    for r in d["rails"]:
        w("[[rails]]")
        w(f'name = "{r["name"]}"\nrole = "{r["role"]}"\nsection = "{r["section"]}"')
        w(f'x_start_m = {_f(r["x_start"])}\nx_end_m = {_f(r["x_end"])}')
        w(f'y_start_m = {_f(r["y_start"], 5)}\ny_end_m = {_f(r["y_end"], 5)}')
        if r["joined_to"]:
            w(f'joined_to = "{r["joined_to"]}"')
        w(f'seat_sleepers = {r["seats"]}')
        w(f'seat_y_m = [{", ".join(_f(y, 5) for y in r["seat_y"])}]')
        w(f'seat_fastened = [{", ".join("true" if f else "false" for f in r["fastened"])}]'
          + ("  # false: on a slide plate, assumption A10" if r["role"] in ("switch", "point") else ""))
        if r["profile"]:
            pr = r["profile"]
            w(f'section_profile = {{s_m = {pr["s"]}, area_factor = {pr["area_factor"]}, '
              f'inertia_factor = {pr["inertia_factor"]}}}  # assumption A11')
        w("")
    w("# routes: the stock (outer) and inner rail of each route at every position, as in the reference;")
    w("# the inner rail changes at the load-transfer positions of assumption A12")
    for name, route in d["routes"].items():
        w(f"[routes.{name}]")
        for side in ("stock", "inner"):
            segs = ", ".join(f'{{rail = "{r}", from_m = {_f(a)}, to_m = {_f(b)}}}' for r, a, b in route[side])
            w(f"{side} = [{segs}]")
        w("")
    return "\n".join(out)


if __name__ == "__main__":
    print(to_toml(provenance=PROVENANCE))
