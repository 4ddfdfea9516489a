"""Wheel-rail forces of the full (31-DOF) vehicle model: contact tables of every rail a wheel can touch stacked
into one array, the Hertz ellipse from the tabulated curvatures, and the numba kernel that turns one
wheelset's motion and its rails' motion into normal forces (Hertz per contact point, or the semi-Hertzian
patches of padopt.dynamics.semi_hertz precomputed per table entry: ContactParameters.normal), creep forces
(FASTSIM) and generalised forces on the wheelset's (lateral, bounce, roll, yaw).

Frames: the vehicle's (x forward, y right, z down; padopt.dynamics.vehicle_full); the tables' roll is
positive raising the right wheel, i.e. phi_table = -phi_vehicle. SI units (m, N, rad, s) throughout.
docs/full_dynamics.md derives the creepages and the force directions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from padopt.dynamics.contact import hertz_ellipse
from padopt.dynamics.contact_geometry import (
    LEFT,
    QUANTITIES,
    RIGHT,
    ContactTable,
    Wheelset,
    build_contact_table,
    build_section_tables,
    plain_track,
)
from padopt.dynamics.fastsim import fastsim_kernel
from padopt.dynamics.profiles import load_profile, load_section_series
from padopt.dynamics.semi_hertz import SemiHertzSettings, patch_force, semi_hertz_contact

__all__ = [
    "N_SLOT_OUT",
    "OUT_ANGLE",
    "OUT_FX",
    "OUT_FY",
    "OUT_FYC",
    "OUT_N",
    "OUT_Q",
    "OUT_RADIUS",
    "OUT_YC",
    "OUT_YRAIL",
    "RAIL_CURVATURE",
    "ContactParameters",
    "TableSet",
    "build_table_set",
    "hertz_ratio_table",
    "normal_tables",
    "semi_hertz_quantities",
    "wheelset_forces",
]

# tabulated quantities (contact_geometry.QUANTITIES) by index
Q_GAP, Q_YW, Q_YR, Q_R, Q_ANGLE, Q_KW, Q_KR, Q_LAT = range(len(QUANTITIES))
# the semi-Hertzian law appended per entry (normal_tables): N_ref (N), vertical penetration delta_ref (m),
# exponent n of N = N_ref (delta / delta_ref)^n, equivalent semi-axes a_ref, b_ref (m) at N_ref
Q_SH_N, Q_SH_DELTA, Q_SH_EXP, Q_SH_A, Q_SH_B = range(len(QUANTITIES), len(QUANTITIES) + 5)
NORMAL_LAWS = ("hertz", "semi_hertz")
# per-slot outputs of wheelset_forces
OUT_Q, OUT_FY, OUT_YC, OUT_N, OUT_ANGLE, OUT_RADIUS, OUT_YRAIL, OUT_FX, OUT_FYC = range(9)
N_SLOT_OUT = 9
SLOTS = 4  # per wheelset: (left main, left second, right main, right second)
RAIL_CURVATURE = 4  # the column of a slot's rail motion that holds the track's plan curvature (1/m), optional


@dataclass(frozen=True)
class ContactParameters:
    """Material and tangential-contact settings: E (Pa), nu, friction mu, FASTSIM grid (n_x, n_y), the
    smallest lateral relative curvature B used in Hertz (1/m; the tables' conformal points have B <= 0);
    normal: the normal contact, "hertz" (per contact point, the tabulated curvatures) or "semi_hertz" (the
    Kik-Piotrowski patches on the profiles, precomputed per table entry: normal_tables)."""

    youngs_modulus_Pa: float = 2.06e11
    poisson: float = 0.3
    friction: float = 0.3
    n_x: int = 20
    n_y: int = 20
    min_lateral_curvature_per_m: float = 0.5
    normal: str = "hertz"  # or "semi_hertz": per-entry Kik-Piotrowski law, assumption FN1 (docs/assumptions.md)

    def __post_init__(self):
        if self.normal not in NORMAL_LAWS:
            raise ValueError(f"normal must be one of {NORMAL_LAWS}, got {self.normal!r}")

    @property
    def shear_modulus_Pa(self) -> float:
        return self.youngs_modulus_Pa / (2.0 * (1.0 + self.poisson))


@dataclass(frozen=True, eq=False)
class TableSet:
    """Every contact table of one run on one grid: data (n_tables, n_quantities, n_u, n_phi); grid
    (u0, du, phi0, dphi, r0) (m, rad); plain (right, left) table indices; pairs: name -> (series s (m), main
    table index per section (-1 absent), second index per section); r_roll: the centred rolling radius (m)
    at which the wheelset's prescribed spin V / r_roll gives no longitudinal creep; wheelset and sources
    ((rail profile, side) per table): what the tables were built from (for normal_tables)."""

    data: np.ndarray
    grid: np.ndarray
    plain: tuple[int, int]
    pairs: dict
    r_roll: float
    wheelset: Wheelset | None = None
    sources: tuple = ()


def hertz_ratio_table(youngs_modulus_Pa: float = 2.06e11, poisson: float = 0.3,
                      n: int = 481) -> np.ndarray:
    """(4, n): log(B/A) grid and, for A = 1 1/m, C_H (N/m^1.5), a_coef, b_coef (m/N^(1/3); a along the
    rolling direction). For other A: C_H A^-1/2, a_coef A^-1/3 (Hertz scales with the curvature)."""
    logs = np.linspace(math.log(1e-3), math.log(1e3), n)
    out = np.empty((4, n))
    out[0] = logs
    for i, lg in enumerate(logs):
        ratio = math.exp(lg)
        h = hertz_ellipse(1.0, ratio, youngs_modulus_Pa, poisson)
        major, minor = h.a_coef, h.b_coef
        a, b = (major, minor) if 1.0 <= ratio else (minor, major)
        out[1, i], out[2, i], out[3, i] = h.C_H, a, b
    return out


@njit(cache=True)
def hertz_at(ht: np.ndarray, A: float, B: float) -> tuple[float, float, float]:
    """(C_H (N/m^1.5), a_coef, b_coef (m/N^(1/3))) for relative curvatures A (rolling) and B (lateral) (1/m),
    interpolated in log(B/A) in the table of hertz_ratio_table."""
    n = ht.shape[1]
    x = (math.log(B / A) - ht[0, 0]) / (ht[0, 1] - ht[0, 0])
    x = min(max(x, 0.0), n - 1.000001)
    i = int(x)
    f = x - i
    c = (1.0 - f) * ht[1, i] + f * ht[1, i + 1]
    a = (1.0 - f) * ht[2, i] + f * ht[2, i + 1]
    b = (1.0 - f) * ht[3, i] + f * ht[3, i + 1]
    return c / math.sqrt(A), a * A ** (-1.0 / 3.0), b * A ** (-1.0 / 3.0)


@njit(cache=True)
def _lookup(data, grid, ta, tb, tt, y, phi, out):
    """Blend of tables ta and tb (fraction tt) at (y, phi) (m, rad) into out; False if a rail is absent."""
    if ta < 0 or tb < 0:
        return False
    ny, nphi = data.shape[2], data.shape[3]
    u = min(max((y + grid[4] * math.sin(phi) - grid[0]) / grid[1], 0.0), ny - 1.000001)
    v = min(max((phi - grid[2]) / grid[3], 0.0), nphi - 1.000001)
    i, j = int(u), int(v)
    fu, fv = u - i, v - j
    for q in range(data.shape[1]):
        va = ((1.0 - fu) * ((1.0 - fv) * data[ta, q, i, j] + fv * data[ta, q, i, j + 1])
              + fu * ((1.0 - fv) * data[ta, q, i + 1, j] + fv * data[ta, q, i + 1, j + 1]))
        vb = va
        if tb != ta:
            vb = ((1.0 - fu) * ((1.0 - fv) * data[tb, q, i, j] + fv * data[tb, q, i, j + 1])
                  + fu * ((1.0 - fv) * data[tb, q, i + 1, j] + fv * data[tb, q, i + 1, j + 1]))
        out[q] = (1.0 - tt) * va + tt * vb
    return True


@njit(cache=True)
def _normal(geo, delta_v, prm, ht):
    """(N (N), a, b (m)): the normal force and the contact ellipse's semi-axes (a along the rolling direction)
    at the vertical penetration delta_v > 0 (m): Hertz from the tabulated curvatures (prm[5] = 0), or the
    entry's semi-Hertzian law N_ref (delta_v / delta_ref)^n with its equivalent ellipse scaled by
    sqrt(delta_v / delta_ref) (prm[5] = 1)."""
    if prm[5] > 0.5:
        N, _ = patch_force(delta_v, geo[Q_SH_N], geo[Q_SH_DELTA], geo[Q_SH_EXP])
        s = math.sqrt(delta_v / geo[Q_SH_DELTA])
        return N, geo[Q_SH_A] * s, geo[Q_SH_B] * s
    cg = math.cos(geo[Q_ANGLE])
    A = cg / (2.0 * geo[Q_R])
    B = max(0.5 * (geo[Q_KW] + geo[Q_KR]), prm[6])
    C_H, a_c, b_c = hertz_at(ht, A, B)
    N = C_H * (delta_v * cg) ** 1.5
    n13 = N ** (1.0 / 3.0)
    return N, a_c * n13, b_c * n13


@njit(cache=True)
def _normal_and_creep(geo, side, dz, vel, prm, ht):
    """One contact point: geo the looked-up quantities, side +1 right / -1 left, dz (m) the wheel centre's
    lowering relative to the rail, vel (wheel minus rail velocity at the contact: v_x, v_y, v_z; m/s) and
    the yaw rate (rad/s) in vel[3]. Returns (N (N), Fx, Fy (contact frame, N), Mz (N m)); N = 0 if open."""
    delta_v = dz - geo[Q_GAP]
    if delta_v <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    g = geo[Q_ANGLE]
    cg, sg = math.cos(g), math.sin(g)
    N, a, b = _normal(geo, delta_v, prm, ht)
    if N <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    V = prm[0]
    xi = vel[0] / V
    eta = (vel[1] * cg - side * sg * vel[2]) / V
    spin = -side * sg / prm[1] + vel[3] * cg / V
    fx, fy, mz = fastsim_kernel(a, b, N, xi, eta, spin, prm[2], prm[3], prm[4], False, int(prm[7]), int(prm[8]))
    return N, fx, fy, mz


@njit(cache=True)
def wheelset_forces(data, grid, ht, prm, st, ta, tb, tt, rail, gen, out):
    """Wheel-rail forces of one wheelset. st: (y, z, phi, psi, y', z', phi', psi') of the wheelset (vehicle
    frame; m, rad, m/s, rad/s); per slot k (left main, left second, right main, right second): tables ta[k],
    tb[k] blended by tt[k], rail[k] = (lateral, vertical displacement, their rates) of the rail at the contact
    (vehicle frame; m, m/s) and, if rail has a fifth column, the track's plan curvature there (1/m, > 0
    curving toward the vehicle's right; 0 without): the wheelset's y and psi are relative to the track, so
    its yaw rate over the rails is psi' + V kappa, which enters the longitudinal creepage (-kappa Y_c: the
    rolling-radius difference b0 / R a curve needs) and the spin (+kappa cos(angle)). prm: (V, r_roll, mu, G, nu, normal law (0 Hertz, 1 semi-Hertz), B_min, n_x, n_y).
    Fills gen (4,): generalised forces on (lateral, bounce, roll, yaw) (N, N m); out (4, N_SLOT_OUT): per slot
    vertical force Q on the rail (N, compression > 0), lateral force on the wheel F_y (N), contact position
    from the wheelset centre Y_c (m), N, contact angle, rolling radius, y on the rail, creep Fx, Fy."""
    geo = np.empty(data.shape[1])
    vel = np.empty(4)
    for i in range(4):
        gen[i] = 0.0
    for k in range(SLOTS):
        for c in range(N_SLOT_OUT):
            out[k, c] = 0.0
        side = -1.0 if k < 2 else 1.0
        if not _lookup(data, grid, ta[k], tb[k], tt[k], st[0] - rail[k, 0], -st[2], geo):
            continue
        r, yc = geo[Q_R], geo[Q_LAT] - (st[0] - rail[k, 0])
        yaw_rate = st[7] + prm[0] * (rail[k, RAIL_CURVATURE] if rail.shape[1] > RAIL_CURVATURE else 0.0)
        vel[0] = prm[0] * (1.0 - r / prm[1]) - yaw_rate * yc
        vel[1] = st[4] - rail[k, 2] - r * st[6] - prm[0] * st[3]
        vel[2] = st[5] - rail[k, 3] + st[6] * yc
        vel[3] = yaw_rate
        N, fx, fy, mz = _normal_and_creep(geo, side, st[1] - rail[k, 1], vel, prm, ht)
        if N == 0.0:
            continue
        g = geo[Q_ANGLE]
        cg, sg = math.cos(g), math.sin(g)
        f_y = fy * cg - side * N * sg
        f_z = -side * fy * sg - N * cg
        gen[0] += f_y
        gen[1] += f_z
        gen[2] += yc * f_z - r * f_y
        gen[3] += -yc * fx + mz * cg
        out[k, OUT_Q], out[k, OUT_FY], out[k, OUT_YC], out[k, OUT_N] = -f_z, f_y, yc, N
        out[k, OUT_ANGLE], out[k, OUT_RADIUS], out[k, OUT_YRAIL] = g, r, geo[Q_YR]
        out[k, OUT_FX], out[k, OUT_FYC] = fx, fy


def contact_prm(speed_m_s: float, r_roll: float, cp: ContactParameters) -> np.ndarray:
    """The kernel's parameter vector (see wheelset_forces)."""
    return np.array([speed_m_s, r_roll, cp.friction, cp.shear_modulus_Pa, cp.poisson,
                     float(NORMAL_LAWS.index(cp.normal)), cp.min_lateral_curvature_per_m, cp.n_x, cp.n_y], float)


def default_wheelset(wheel: str = "wheel_lma", r0: float = 0.43) -> Wheelset:
    """The LMA wheelset on the Chinese 1353 mm back-to-back distance."""
    return Wheelset(load_profile(wheel, kind="wheel"), nominal_radius_m=r0)


def _grid_of(t: ContactTable) -> tuple:
    return (t.y0, t.dy, t.phi0, t.dphi, t.r0, t.data.shape)


def build_table_set(ws: Wheelset | None = None, rail: str = "rail_cn60", pairs: tuple = (),
                    resample_m: float = 0.25, **grid) -> TableSet:
    """The plain-track tables (right, left) and, for each named rail pair of data/profiles/cn18_sections.csv
    ('switch', 'crossing'), the right-hand tables on its sections resampled every resample_m (m)."""
    ws = ws or default_wheelset()
    track = plain_track(rail)
    tables = [build_contact_table(ws, track.right[0], RIGHT, track.gauge_m, **grid),
              build_contact_table(ws, track.left[0], LEFT, track.gauge_m, **grid)]
    sources = [(track.right[0], RIGHT), (track.left[0], LEFT)]
    series = load_section_series() if pairs else {}
    out_pairs = {}
    for name in pairs:
        st = build_section_tables(ws, series[name].resampled(resample_m), RIGHT, track.gauge_m, **grid)
        idx = []
        for group, rails in ((st.main, st.series.main), (st.second, st.series.second)):
            ids = []
            for t, rail_profile in zip(group, rails, strict=True):
                ids.append(-1 if t is None else len(tables))
                if t is not None:
                    tables.append(t)
                    sources.append((rail_profile, RIGHT))
            idx.append(np.array(ids, np.int64))
        out_pairs[name] = (np.asarray(st.series.s_m, float), idx[0], idx[1])
    if any(_grid_of(t) != _grid_of(tables[0]) for t in tables):
        raise ValueError("contact tables on different grids")
    t0 = tables[0]
    centred = [t.lookup(0.0, 0.0).rolling_radius_m[0] for t in tables[:2]]
    return TableSet(np.ascontiguousarray(np.stack([t.data for t in tables])),
                    np.array([t0.y0, t0.dy, t0.phi0, t0.dphi, t0.r0]), (0, 1), out_pairs,
                    float(np.mean(centred)), ws, tuple(sources))


def semi_hertz_quantities(ws: Wheelset, rail, side: int, data: np.ndarray, grid: np.ndarray, ht: np.ndarray,
                          cp: ContactParameters, load_N: float, gauge_m: float = 1.435) -> np.ndarray:
    """(5, n_u, n_phi): the semi-Hertzian law of one table (data (n_q, n_u, n_phi) on grid, built from wheel
    set ws and the rail profile of `side`) per entry: N_ref (N), delta_ref (m, vertical penetration),
    exponent n = d ln N / d ln delta, equivalent semi-axes a_ref, b_ref (m). Evaluated at roll 0 and the
    lateral shift u of each column, at the penetration where Hertz with the entry's curvatures carries
    load_N (N), and used for every roll at that u (assumption FN1); a rail's patches are summed (their
    dN/d delta along a uniform approach gives n); the axes are the largest patch's. Entries with no gap
    (the rail out of reach) or no patch take Hertz's law."""
    settings = SemiHertzSettings(youngs_modulus_pa=cp.youngs_modulus_Pa, poisson_ratio=cp.poisson)
    n_u, n_phi = data.shape[1], data.shape[2]
    j0 = int(np.argmin(np.abs(grid[2] + grid[3] * np.arange(n_phi))))
    out = np.zeros((5, n_u))
    for i in range(n_u):
        g = data[:, i, j0]
        cg = math.cos(g[Q_ANGLE])
        if not np.isfinite(g[Q_GAP]) or not np.isfinite(cg):
            continue
        B = max(0.5 * (g[Q_KW] + g[Q_KR]), cp.min_lateral_curvature_per_m)
        C_H, a_c, b_c = hertz_at(ht, cg / (2.0 * g[Q_R]), B)
        delta = (load_N / C_H) ** (2.0 / 3.0) / cg
        patches = semi_hertz_contact(ws, [rail], side, grid[0] + i * grid[1], 0.0, g[Q_GAP] + delta,
                                     gauge_m=gauge_m, settings=settings)
        if not patches:
            out[:, i] = load_N, delta, 1.5, a_c * load_N ** (1 / 3), b_c * load_N ** (1 / 3)
            continue
        N = sum(p.normal_force_n for p in patches)
        dN = sum(p.stiffness_n_per_m * math.cos(p.contact_angle_rad) for p in patches)
        main = max(patches, key=lambda p: p.normal_force_n)
        d0 = max(p.penetration_m for p in patches)
        out[:, i] = (N, d0, d0 * dN / N, *main.equivalent_semi_axes())
    return np.repeat(out[:, :, None], n_phi, axis=2)


_NORMAL_CACHE: dict = {}


def normal_tables(tables: TableSet, cp: ContactParameters, load_N: float) -> TableSet:
    """The tables for the normal law cp.normal: as given for "hertz"; for "semi_hertz" with each entry's
    semi-Hertzian law appended (semi_hertz_quantities; computed once per table set, material and load)."""
    if cp.normal == "hertz":
        return tables
    key = (id(tables), cp.youngs_modulus_Pa, cp.poisson, cp.min_lateral_curvature_per_m, load_N)
    if key not in _NORMAL_CACHE:
        if not tables.sources or tables.wheelset is None:
            raise ValueError("semi-Hertz needs the tables' wheelset and rail profiles (build_table_set)")
        ht = hertz_ratio_table(cp.youngs_modulus_Pa, cp.poisson)
        extra = np.stack([semi_hertz_quantities(tables.wheelset, rail, side, tables.data[k], tables.grid, ht,
                                                cp, load_N) for k, (rail, side) in enumerate(tables.sources)])
        data = np.ascontiguousarray(np.concatenate([tables.data, extra], axis=1))
        _NORMAL_CACHE[key] = (tables, TableSet(data, tables.grid, tables.plain, tables.pairs, tables.r_roll,
                                               tables.wheelset, tables.sources))
    return _NORMAL_CACHE[key][1]
