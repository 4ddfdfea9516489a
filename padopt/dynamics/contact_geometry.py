"""Wheel-rail contact geometry on real profiles: for a wheelset with lateral shift y and roll phi, the contact
point between each wheel and each rail it can touch (stock + switch rail, wing + point rail), by a direct
minimum-vertical-distance search, and precomputed tables over (y, phi) per rail section for speed.

Frames: track lateral Y positive to the right, z up; each rail's profile has its own y from its gauge line,
positive to the field side (so the left rail is mirrored). Roll phi > 0 raises the right wheel. A wheel's
profile y is measured from its taping line, positive to the field side. SI units (m, rad) throughout.

The gap of a pair is the least vertical distance between the wheel and the rail surface with the wheelset's
centre at its nominal height (axle r0 above the rail-top datum); a wheelset lowered by dz (m) penetrates
rail i by dz - gap_i (vertical; normal approach about that times cos(contact angle)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.optimize import brentq

from padopt.dynamics.contact import hertz_ellipse
from padopt.dynamics.profiles import Profile, RailSectionSeries, load_profile, place_rail

__all__ = [
    "LEFT",
    "QUANTITIES",
    "RIGHT",
    "ContactPoints",
    "ContactTable",
    "SectionContactTables",
    "TrackSection",
    "Wheelset",
    "build_contact_table",
    "build_section_tables",
    "direct_contact",
    "en15302_conicity",
    "equilibrium_contact",
    "equivalent_conicity",
    "hertz_semi_axes",
    "kinematic_wavelength_m",
    "plain_track",
    "rolling_radius_difference",
    "table_lookup",
    "table_rolling_radius_difference",
]

# the tabulated quantities, in this order along the first axis of a table
QUANTITIES = ("gap_m", "y_wheel_m", "y_rail_m", "rolling_radius_m", "contact_angle_rad",
              "wheel_curvature_per_m", "rail_curvature_per_m", "lateral_m")
RIGHT, LEFT = 1, -1


@dataclass(frozen=True, eq=False)
class Wheelset:
    """Two wheels (the left one the mirror image of `wheel`, or `left_wheel`) on one axle: back-to-back
    distance, flange back to taping line, nominal rolling radius (m)."""

    wheel: Profile
    back_to_back_m: float = 1.353
    flange_back_to_taping_m: float = 0.070
    nominal_radius_m: float = 0.43
    left_wheel: Profile | None = None

    @property
    def taping_half_span_m(self) -> float:
        """Lateral distance (m) of each taping line from the wheelset centre (0.7465 m for 1353 + 2 x 70)."""
        return 0.5 * self.back_to_back_m + self.flange_back_to_taping_m

    def profile(self, side: int) -> Profile:
        return self.wheel if side == RIGHT or self.left_wheel is None else self.left_wheel


@dataclass(frozen=True, eq=False)
class TrackSection:
    """The rails a wheelset can touch at one position: per side a tuple of rail profiles in the track frame
    (y from that side's gauge line), gauge (m) between the gauge lines."""

    right: tuple
    left: tuple
    gauge_m: float = 1.435

    def rails(self, side: int) -> tuple:
        return self.right if side == RIGHT else self.left


def plain_track(rail: Profile | str = "rail_cn60", inclination: float = 1.0 / 40.0,
                gauge_m: float = 1.435) -> TrackSection:
    """Plain track: the same rail on both sides, laid at `inclination` (rad) and `gauge_m`."""
    placed = place_rail(load_profile(rail, kind="rail") if isinstance(rail, str) else rail, inclination)
    return TrackSection(right=(placed,), left=(placed,), gauge_m=gauge_m)


@dataclass(frozen=True, eq=False)
class ContactPoints:
    """Contact quantities for a batch of wheelset states (arrays of one shape): the vertical gap (m), the
    contact position on the wheel (from its taping line) and on the rail (from its gauge line), the rolling
    radius, the contact angle (rail slope at the point, rad, > 0 toward the flange), the wheel's transverse
    curvature (> 0 convex toward the rail), the rail's (> 0 for a crown) and the track lateral position."""

    gap_m: np.ndarray
    y_wheel_m: np.ndarray
    y_rail_m: np.ndarray
    rolling_radius_m: np.ndarray
    contact_angle_rad: np.ndarray
    wheel_curvature_per_m: np.ndarray
    rail_curvature_per_m: np.ndarray
    lateral_m: np.ndarray

    def stacked(self) -> np.ndarray:
        return np.stack([getattr(self, q) for q in QUANTITIES])

    @classmethod
    def from_stacked(cls, a: np.ndarray) -> ContactPoints:
        return cls(*[np.asarray(a[i]) for i in range(len(QUANTITIES))])


def _wheel_points(ws: Wheelset, side: int, y: np.ndarray, phi: np.ndarray):
    """Every wheel grid point in the rail frame of `side`: (y_rail, z) arrays of shape (n_states, n_grid)."""
    w = ws.profile(side)
    r0, a = ws.nominal_radius_m, ws.taping_half_span_m
    Y0 = side * (a + w.y)[None, :]
    Z0 = (w.z - r0)[None, :]
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    Y = Y0 * c - Z0 * s + y[:, None]
    Z = Y0 * s + Z0 * c + r0
    return side * Y, Z


def direct_contact(ws: Wheelset, rail: Profile, side: int, y, phi, gauge_m: float = 1.435) -> ContactPoints:
    """The reference search: for each state (y, phi) (m, rad; arrays of one shape) the point of least vertical
    distance between the wheel of `side` (+1 right, -1 left) and `rail` (track frame), refined to sub-grid
    accuracy by a parabola through the three grid points around the minimum."""
    y = np.atleast_1d(np.asarray(y, dtype=float))
    phi = np.broadcast_to(np.asarray(phi, dtype=float), y.shape)
    shape = y.shape
    yf, pf = y.ravel(), np.ascontiguousarray(phi).ravel()
    yr, Z = _wheel_points(ws, side, yf, pf)
    yr = yr - 0.5 * gauge_m
    gap = Z - rail.height(yr)
    n = gap.shape[1]
    k = np.clip(np.argmin(gap, axis=1), 1, n - 2)
    rows = np.arange(len(yf))
    g0, g1, g2 = gap[rows, k - 1], gap[rows, k], gap[rows, k + 1]
    curv = g0 - 2.0 * g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(curv > 0.0, np.clip(0.5 * (g0 - g2) / curv, -0.5, 0.5), 0.0)
    gmin = g1 - 0.25 * (g0 - g2) * t
    w = ws.profile(side)
    y_w = w.y[k] + t * (w.y[1] - w.y[0])
    y_r = np.where(t >= 0, yr[rows, k] + t * (yr[rows, k + 1] - yr[rows, k]),
                   yr[rows, k] - t * (yr[rows, k - 1] - yr[rows, k]))
    slope = rail.slope(y_r)
    out = ContactPoints(
        gap_m=gmin, y_wheel_m=y_w, y_rail_m=y_r, rolling_radius_m=ws.nominal_radius_m - w.height(y_w),
        contact_angle_rad=np.arctan(slope), wheel_curvature_per_m=w.curvature(y_w),
        rail_curvature_per_m=-rail.curvature(y_r), lateral_m=side * (0.5 * gauge_m + y_r))
    return ContactPoints.from_stacked(out.stacked().reshape((len(QUANTITIES),) + shape))


def _side_contacts(ws: Wheelset, track: TrackSection, side: int, y, phi) -> list[ContactPoints]:
    return [direct_contact(ws, r, side, y, phi, track.gauge_m) for r in track.rails(side)]


def _least_gap(points: list[ContactPoints]) -> np.ndarray:
    return np.min(np.stack([p.gap_m for p in points]), axis=0)


def equilibrium_contact(ws: Wheelset, track: TrackSection, y: float, phi_max: float = 0.02):
    """The rigid wheelset resting on both sides at lateral shift y (m): the roll phi (rad) at which the least
    gaps of the two sides are equal, and (phi, right contacts, left contacts) with each side's contacts
    (one ContactPoints per rail)."""
    def unbalance(p):
        return float(_least_gap(_side_contacts(ws, track, RIGHT, y, p))[0]
                     - _least_gap(_side_contacts(ws, track, LEFT, y, p))[0])
    phi = brentq(unbalance, -phi_max, phi_max, xtol=1e-12, rtol=1e-12)
    return phi, _side_contacts(ws, track, RIGHT, y, phi), _side_contacts(ws, track, LEFT, y, phi)


def _carrying(points: list[ContactPoints]) -> ContactPoints:
    i = int(np.argmin([float(p.gap_m.ravel()[0]) for p in points]))
    return points[i]


def rolling_radius_difference(ws: Wheelset, track: TrackSection, y) -> np.ndarray:
    """Delta r(y) = r_right - r_left (m) of the rigid wheelset resting on both rails at each lateral shift y
    (m); on each side the rail with the least gap carries."""
    out = []
    for yi in np.atleast_1d(np.asarray(y, dtype=float)):
        _, right, left = equilibrium_contact(ws, track, float(yi))
        out.append(float(_carrying(right).rolling_radius_m.ravel()[0] - _carrying(left).rolling_radius_m.ravel()[0]))
    return np.array(out)


def equivalent_conicity(y_grid, delta_r, amplitude_m: float, method: str = "harmonic") -> float:
    """Equivalent conicity at a lateral amplitude A (m) from Delta r on a y grid (m).

    ``harmonic``: the describing function of Delta r for y = A sin(theta),
    lambda = 1/(2 pi A) * integral_0^2pi Delta r(A sin theta) sin theta dtheta (a cone of slope lambda gives
    lambda); ``secant``: Delta r(A) / (2 A)."""
    y_grid, delta_r = np.asarray(y_grid, float), np.asarray(delta_r, float)
    if not (y_grid[0] <= -amplitude_m and y_grid[-1] >= amplitude_m > 0):
        raise ValueError("the y grid must cover [-A, A] and A > 0")
    if method == "secant":
        return float(np.interp(amplitude_m, y_grid, delta_r) / (2.0 * amplitude_m))
    if method != "harmonic":
        raise ValueError(f"method must be 'harmonic' or 'secant', got {method!r}")
    th = np.linspace(0.0, 2.0 * math.pi, 2001)
    f = np.interp(amplitude_m * np.sin(th), y_grid, delta_r) * np.sin(th)
    return float(np.trapezoid(f, th) / (2.0 * math.pi * amplitude_m))


def kinematic_wavelength_m(y_grid, delta_r, amplitude_m: float, r0_m: float, half_span_m: float) -> float:
    """The wavelength (m) of the kinematic (Klingel) oscillation of a free wheelset of rolling radius r0 and
    contact half distance e (m) with the rolling-radius difference Delta r(y) (y grid, m), started at the
    lateral amplitude A: y'' = -Delta r(y) / (2 e r0) along the track, integrated through one period with the
    first return to y = A (scipy's solve_ivp, events)."""
    from scipy.integrate import solve_ivp

    y_grid, delta_r = np.asarray(y_grid, float), np.asarray(delta_r, float)

    def rhs(x, q):
        return [q[1], -np.interp(q[0], y_grid, delta_r) / (2.0 * half_span_m * r0_m)]

    def back_at_start(x, q):  # y' is 0 at y = -A (crossing upward) and again at y = A (crossing downward)
        return q[1]
    back_at_start.direction = -1.0

    guess = 2.0 * math.pi * math.sqrt(r0_m * half_span_m / max(abs(equivalent_conicity(
        y_grid, delta_r, amplitude_m, "secant")), 1e-6))
    sol = solve_ivp(rhs, (0.0, 4.0 * guess), [amplitude_m, 0.0], events=back_at_start, rtol=1e-10, atol=1e-13,
                    max_step=guess / 200.0)
    ends = sol.t_events[0][sol.t_events[0] > 0.25 * guess]
    if not len(ends):
        raise ValueError("no kinematic oscillation at this amplitude (Delta r does not restore the wheelset)")
    return float(ends[0])


def en15302_conicity(y_grid, delta_r, amplitude_m: float, r0_m: float = 0.43, half_span_m: float = 0.7465) -> float:
    """The equivalent conicity as EN 15302 defines it: the slope of the cone whose wheelset has the same
    kinematic wavelength L at the amplitude A, tan(gamma_e) = (2 pi)^2 r0 e / L^2 (Klingel:
    L = 2 pi sqrt(r0 e / gamma)). L from `kinematic_wavelength_m`; the result does not depend on r0 and e (both
    scale L^2 alike), which only set the scale of the integration. A cone gives its slope."""
    L = kinematic_wavelength_m(y_grid, delta_r, amplitude_m, r0_m, half_span_m)
    return float((2.0 * math.pi) ** 2 * r0_m * half_span_m / L**2)


# --------------------------------------------------------------------------------------------------------
# Tables over (y, phi)
# --------------------------------------------------------------------------------------------------------

@njit(cache=True)
def table_lookup(data: np.ndarray, y0: float, dy: float, p0: float, dp: float, r0: float, y: float,
                 phi: float, out: np.ndarray) -> None:
    """Bilinear interpolation of every tabulated quantity at (y, phi) into `out` (len(QUANTITIES)). `data`
    has shape (n_quantities, n_u, n_phi) on the regular grid u = y0 + i dy, phi = p0 + j dp, where
    u = y + r0 sin(phi) is the lateral shift of the wheel's tread (a roll phi moves the tread, r0 below the
    axle, sideways by r0 sin(phi)); clamped at the edges."""
    ny, nphi = data.shape[1], data.shape[2]
    u = min(max((y + r0 * math.sin(phi) - y0) / dy, 0.0), ny - 1.000001)
    v = min(max((phi - p0) / dp, 0.0), nphi - 1.000001)
    i, j = int(u), int(v)
    fu, fv = u - i, v - j
    for q in range(data.shape[0]):
        out[q] = ((1.0 - fu) * ((1.0 - fv) * data[q, i, j] + fv * data[q, i, j + 1])
                  + fu * ((1.0 - fv) * data[q, i + 1, j] + fv * data[q, i + 1, j + 1]))


@njit(cache=True)
def _lookup_many(data, y0, dy, p0, dp, r0, y, phi):
    out = np.empty((data.shape[0], y.size))
    buf = np.empty(data.shape[0])
    for k in range(y.size):
        table_lookup(data, y0, dy, p0, dp, r0, y[k], phi[k], buf)
        out[:, k] = buf
    return out


@dataclass(frozen=True, eq=False)
class ContactTable:
    """The contact quantities of one wheel on one rail tabulated on a regular grid of (u, phi), with the
    tread's lateral shift u = y + r0 sin(phi): `data` has shape (len(QUANTITIES), n_u, n_phi). `lookup`
    interpolates bilinearly (numba `table_lookup`), clamped at the grid's edges."""

    data: np.ndarray
    y0: float
    dy: float
    phi0: float
    dphi: float
    r0: float
    side: int
    rail_name: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def y_grid(self) -> np.ndarray:
        return self.y0 + self.dy * np.arange(self.data.shape[1])

    @property
    def phi_grid(self) -> np.ndarray:
        return self.phi0 + self.dphi * np.arange(self.data.shape[2])

    def lookup(self, y, phi) -> ContactPoints:
        """Interpolated contact quantities at states (y, phi) (arrays of one shape)."""
        y = np.atleast_1d(np.asarray(y, dtype=float))
        phi = np.broadcast_to(np.asarray(phi, dtype=float), y.shape)
        flat = _lookup_many(self.data, self.y0, self.dy, self.phi0, self.dphi, self.r0, y.ravel(),
                            np.ascontiguousarray(phi).ravel())
        return ContactPoints.from_stacked(flat.reshape((len(QUANTITIES),) + y.shape))


def build_contact_table(ws: Wheelset, rail: Profile, side: int, gauge_m: float = 1.435,
                        y_range_m: tuple = (-0.011, 0.011), dy_m: float = 2.5e-4,
                        phi_range_rad: tuple = (-0.006, 0.006), dphi_rad: float = 1e-3) -> ContactTable:
    """Tabulate `direct_contact` of the wheel of `side` on `rail` over a regular grid of the tread's lateral
    shift u = y + r0 sin(phi) (m) and the roll phi (rad)."""
    reach = ws.nominal_radius_m * math.sin(max(abs(phi_range_rad[0]), abs(phi_range_rad[1])))
    u_lo = dy_m * math.floor((y_range_m[0] - reach) / dy_m)        # u covers every y in range at every phi
    ny = math.ceil((y_range_m[1] + reach - u_lo) / dy_m - 1e-9) + 1
    nphi = round((phi_range_rad[1] - phi_range_rad[0]) / dphi_rad) + 1
    yg = u_lo + dy_m * np.arange(ny)
    pg = phi_range_rad[0] + dphi_rad * np.arange(nphi)
    U, P = np.meshgrid(yg, pg, indexing="ij")
    r0 = ws.nominal_radius_m
    pts = direct_contact(ws, rail, side, U - r0 * np.sin(P), P, gauge_m)
    return ContactTable(data=np.ascontiguousarray(pts.stacked()), y0=float(yg[0]), dy=dy_m,
                        phi0=float(pg[0]), dphi=dphi_rad, r0=r0, side=side, rail_name=rail.name)


@dataclass(frozen=True, eq=False)
class SectionContactTables:
    """Contact tables along one rail pair: at each control section s_k one table for the main rail and one for
    the second (None where absent), for the wheel of `side`; `lookup` interpolates linearly in s between the
    bracketing sections (a rail absent at either section is absent: gap +inf)."""

    series: RailSectionSeries
    side: int
    main: tuple
    second: tuple

    def lookup(self, s: float, y, phi) -> tuple[ContactPoints, ContactPoints]:
        """(main, second) contact quantities at position s (m) and states (y, phi)."""
        i, j, t = self.series.bracket(s)
        return _blend_tables(self.main[i], self.main[j], t, y, phi), \
            _blend_tables(self.second[i], self.second[j], t, y, phi)


def _blend_tables(a: ContactTable | None, b: ContactTable | None, t: float, y, phi) -> ContactPoints:
    if a is None or b is None:
        y = np.atleast_1d(np.asarray(y, dtype=float))
        nan = np.full(y.shape, np.nan)
        return ContactPoints(np.full(y.shape, np.inf), *[nan] * (len(QUANTITIES) - 1))
    da, db = a.lookup(y, phi).stacked(), b.lookup(y, phi).stacked()
    return ContactPoints.from_stacked((1.0 - t) * da + t * db)


def build_section_tables(ws: Wheelset, series: RailSectionSeries, side: int = RIGHT, gauge_m: float = 1.435,
                         **grid) -> SectionContactTables:
    """Contact tables for every control section of a rail pair (grid options as `build_contact_table`)."""
    def tab(r):
        return None if r is None else build_contact_table(ws, r, side, gauge_m, **grid)
    return SectionContactTables(series=series, side=side, main=tuple(tab(r) for r in series.main),
                                second=tuple(tab(r) for r in series.second))


# --------------------------------------------------------------------------------------------------------
# Hertz ellipse from the curvatures at a contact point
# --------------------------------------------------------------------------------------------------------

def hertz_semi_axes(points: ContactPoints, normal_force_n, youngs_modulus_pa: float = 2.06e11,
                    poisson_ratio: float = 0.3, method: str = "exact") -> tuple[np.ndarray, np.ndarray]:
    """Semi-axes (a along the rolling direction, b lateral; m) of the Hertz ellipse at each contact point for
    the normal force N (> 0). Relative curvatures: A = cos(delta) / (2 r) (the wheel's circumferential
    curvature; the rail is straight), B = (k_wheel + k_rail) / 2.

    ``exact``: the elliptic-integral solution of padopt.dynamics.contact.hertz_ellipse (Johnson 1985, 3.5);
    ``approx``: Greenwood's equivalent-radius formulas (J. Tribol. 107 (1985) 501-504; Johnson 1985, 4.2):
    sqrt(ab) = (3 N R_e / 4 E*)^(1/3) with R_e = 1 / (2 sqrt(AB)) and b/a = (A/B)^(2/3).
    Points with B <= 0 (conformal, not a Hertz contact) give nan."""
    A = np.cos(points.contact_angle_rad) / (2.0 * points.rolling_radius_m)
    B = 0.5 * (points.wheel_curvature_per_m + points.rail_curvature_per_m)
    N = np.broadcast_to(np.asarray(normal_force_n, dtype=float), A.shape)
    a, b = np.full(A.shape, np.nan), np.full(A.shape, np.nan)
    e_star = youngs_modulus_pa / (2.0 * (1.0 - poisson_ratio ** 2))
    for idx in np.ndindex(A.shape):
        if not (B[idx] > 0.0 and A[idx] > 0.0 and N[idx] > 0.0):
            continue
        if method == "approx":
            c = (3.0 * N[idx] / (8.0 * e_star * math.sqrt(A[idx] * B[idx]))) ** (1.0 / 3.0)
            r = (A[idx] / B[idx]) ** (1.0 / 3.0)
            a[idx], b[idx] = c / r, c * r
            continue
        if method != "exact":
            raise ValueError(f"method must be 'exact' or 'approx', got {method!r}")
        h = hertz_ellipse(float(A[idx]), float(B[idx]), youngs_modulus_pa, poisson_ratio)
        major, minor = h.a_coef * N[idx] ** (1.0 / 3.0), h.b_coef * N[idx] ** (1.0 / 3.0)
        a[idx], b[idx] = (major, minor) if A[idx] <= B[idx] else (minor, major)
    return a, b


def table_rolling_radius_difference(right: list, left: list, y, phi_max: float = 0.006,
                                    n_phi: int = 241) -> np.ndarray:
    """Delta r(y) (m) of the rigid wheelset resting on both rails, from contact tables (lists of ContactTable
    per side; on each side the least gap carries): the fast counterpart of `rolling_radius_difference`. The
    balancing roll is found on a phi grid and refined by linear interpolation (the gaps are nearly linear
    in phi)."""
    phis = np.linspace(-phi_max, phi_max, n_phi)
    out = []
    for yi in np.atleast_1d(np.asarray(y, dtype=float)):
        yy = np.full(n_phi, yi)
        gr = np.min([t.lookup(yy, phis).gap_m for t in right], axis=0)
        gl = np.min([t.lookup(yy, phis).gap_m for t in left], axis=0)
        d = gr - gl
        k = int(np.clip(np.searchsorted(d, 0.0) - 1, 0, n_phi - 2))
        p = phis[k] - d[k] * (phis[k + 1] - phis[k]) / (d[k + 1] - d[k])
        rr = [t.lookup(yi, p) for t in right]
        ll = [t.lookup(yi, p) for t in left]
        r_r = min(rr, key=lambda q: float(q.gap_m[0])).rolling_radius_m[0]
        r_l = min(ll, key=lambda q: float(q.gap_m[0])).rolling_radius_m[0]
        out.append(float(r_r - r_l))
    return np.array(out)
