"""The 31-DOF CRH2 car: car body, two bogie frames (lateral, bounce, roll, pitch, yaw each) and four wheelsets
(lateral, bounce, roll, yaw; the spin is prescribed), joined by three-direction primary and secondary springs,
vertical and lateral dampers, yaw dampers (Maxwell elements) and lateral bump stops.

Builds M, K, C of the free vehicle from a table of suspension elements (each a stiffness / damping along one
direction between points of two bodies), the static wheel loads, the natural modes, and - on tangent track
with linear creep (Kalker's coefficients) - the linear wheelset equations, the kinematic (Klingel)
oscillation and the hunting (critical) speed. SI units: m, rad, kg, kg m^2, N, N/m, N s/m, s, Hz.

Frame and signs as padopt.dynamics.vehicle (Zhai): x forward, y right, z down, rotations (roll phi, pitch
beta, yaw psi) about x, y, z. A point at r = (r_x, r_y, r_z) from a body's centre of gravity moves by
    u_x = beta r_z - psi r_y,   u_y = y + psi r_x - phi r_z,   u_z = z + phi r_y - beta r_x.
Heights are z coordinates (negative above the rail top, z = 0). See docs/vehicle_full.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from padopt.dynamics.contact import hertz_ellipse
from padopt.dynamics.fastsim import kalker_creep_coefficients
from padopt.dynamics.vehicle import (
    SIDE_NAMES,
    SIDE_SIGNS,
    mode_label,
    read_vehicle_table,
    solve_static_on_rigid_rails,
    vehicle_file,
)
from padopt.errors import InputError

MOTIONS = {"carbody": ("lateral", "bounce", "roll", "pitch", "yaw"),
           "bogie": ("lateral", "bounce", "roll", "pitch", "yaw"),
           "wheelset": ("lateral", "bounce", "roll", "yaw")}
DIRECTIONS = ("x", "y", "z", "roll")  # translations along x, y, z; "roll": relative roll angle


# ----------------------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FullVehicleParameters:
    """Physical values of one car, as read from its TOML file (SI; unit in each name; per element)."""

    gravity_m_per_s2: float
    carbody_mass_kg: float
    carbody_roll_inertia_kg_m2: float
    carbody_pitch_inertia_kg_m2: float
    carbody_yaw_inertia_kg_m2: float
    bogie_frame_mass_kg: float
    bogie_frame_roll_inertia_kg_m2: float
    bogie_frame_pitch_inertia_kg_m2: float
    bogie_frame_yaw_inertia_kg_m2: float
    wheelset_mass_kg: float
    wheelset_roll_inertia_kg_m2: float
    wheelset_yaw_inertia_kg_m2: float
    primary_longitudinal_stiffness_N_per_m: float
    primary_lateral_stiffness_N_per_m: float
    primary_vertical_stiffness_N_per_m: float
    primary_longitudinal_damping_N_s_per_m: float
    primary_lateral_damping_N_s_per_m: float
    primary_vertical_damping_N_s_per_m: float
    primary_lateral_half_span_m: float
    secondary_longitudinal_stiffness_N_per_m: float
    secondary_lateral_stiffness_N_per_m: float
    secondary_vertical_stiffness_N_per_m: float
    secondary_longitudinal_damping_N_s_per_m: float
    secondary_lateral_half_span_m: float
    secondary_vertical_damping_N_s_per_m: float
    secondary_vertical_damper_half_span_m: float
    secondary_lateral_damping_N_s_per_m: float
    yaw_damper_damping_N_s_per_m: float
    yaw_damper_series_stiffness_N_per_m: float
    yaw_damper_half_span_m: float
    anti_roll_bar_stiffness_N_m_per_rad: float
    lateral_bump_stop_clearance_m: float
    lateral_bump_stop_stiffness_N_per_m: float
    half_bogie_centre_distance_m: float
    half_wheelbase_m: float
    wheel_contact_half_distance_m: float
    wheel_radius_m: float
    bogie_cg_above_axle_m: float
    secondary_suspension_above_bogie_cg_m: float
    carbody_cg_above_secondary_suspension_m: float
    lateral_damper_above_bogie_cg_m: float
    yaw_damper_above_bogie_cg_m: float

    @property
    def heights(self) -> dict[str, float]:
        """z coordinates [m] (down positive, rail top 0) of the centres of gravity and suspension levels."""
        axle = -self.wheel_radius_m
        bogie = axle - self.bogie_cg_above_axle_m
        secondary = bogie - self.secondary_suspension_above_bogie_cg_m
        return {"axle": axle, "bogie": bogie, "secondary": secondary,
                "carbody": secondary - self.carbody_cg_above_secondary_suspension_m,
                "lateral_damper": bogie - self.lateral_damper_above_bogie_cg_m,
                "yaw_damper": bogie - self.yaw_damper_above_bogie_cg_m}


PARAMETER_KEYS = tuple(f.name for f in fields(FullVehicleParameters))
# May be zero: damping, anti-roll bar and bump-stop stiffness, heights of levels that may coincide.
NON_NEGATIVE_KEYS = frozenset(k for k in PARAMETER_KEYS if "damping" in k) | frozenset({
    "anti_roll_bar_stiffness_N_m_per_rad", "lateral_bump_stop_stiffness_N_per_m", "bogie_cg_above_axle_m",
    "secondary_suspension_above_bogie_cg_m", "lateral_damper_above_bogie_cg_m", "yaw_damper_above_bogie_cg_m",
    "primary_longitudinal_stiffness_N_per_m", "primary_lateral_stiffness_N_per_m",
    "secondary_longitudinal_stiffness_N_per_m", "secondary_lateral_stiffness_N_per_m"})
# May be infinite: a yaw damper without series flexibility.
INFINITE_ALLOWED = frozenset({"yaw_damper_series_stiffness_N_per_m"})
LABEL_KEYS = ("name",)


# ----------------------------------------------------------------------------------------------------------
# Bodies and degrees of freedom
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FullBody:
    """One rigid body: name, kind, centre of gravity (x_m forward from the car centre, z_m down from the rail
    top) and its motions in DOF order."""

    name: str
    kind: str
    x_m: float
    z_m: float
    motions: tuple[str, ...]


def full_car_bodies(p: FullVehicleParameters) -> tuple[FullBody, ...]:
    """The seven bodies in DOF order: car body, bogies 1-2 (front, rear), wheelsets 1-4 (front to rear)."""
    l_c, l_t, h = p.half_bogie_centre_distance_m, p.half_wheelbase_m, p.heights
    bogie_x = (l_c, -l_c)
    wheelset_x = (l_c + l_t, l_c - l_t, -l_c + l_t, -l_c - l_t)
    return (FullBody("carbody", "carbody", 0.0, h["carbody"], MOTIONS["carbody"]),
            *(FullBody(f"bogie{i + 1}", "bogie", x, h["bogie"], MOTIONS["bogie"])
              for i, x in enumerate(bogie_x)),
            *(FullBody(f"wheelset{j + 1}", "wheelset", x, h["axle"], MOTIONS["wheelset"])
              for j, x in enumerate(wheelset_x)))


def _dof_names() -> tuple[str, ...]:
    kinds = ["carbody", "bogie", "bogie", "wheelset", "wheelset", "wheelset", "wheelset"]
    names = ["carbody", "bogie1", "bogie2", "wheelset1", "wheelset2", "wheelset3", "wheelset4"]
    return tuple(f"{name}_{motion}" for name, kind in zip(names, kinds, strict=True)
                 for motion in MOTIONS[kind])


FULL_DOF_NAMES = _dof_names()
N_FULL_DOF = len(FULL_DOF_NAMES)  # 31


def full_dof_index(name: str) -> int:
    """Position of DOF `name` (e.g. "wheelset3_yaw") in the 31-DOF state vector."""
    try:
        return FULL_DOF_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown DOF {name!r}; known: {', '.join(FULL_DOF_NAMES)}") from None


def point_rows(body: FullBody, point_m: tuple[float, float, float]) -> np.ndarray:
    """(3, 31) matrix U with U @ q = displacement (u_x, u_y, u_z) [m] of the body's material point at the
    absolute position point_m = (x, y, z) [m] (car frame, z down from the rail top)."""
    r_x, r_y, r_z = point_m[0] - body.x_m, point_m[1], point_m[2] - body.z_m
    levers = {"lateral": (0.0, 1.0, 0.0), "bounce": (0.0, 0.0, 1.0), "roll": (0.0, -r_z, r_y),
              "pitch": (r_z, 0.0, -r_x), "yaw": (-r_y, r_x, 0.0)}
    rows = np.zeros((3, N_FULL_DOF))
    for motion in body.motions:
        rows[:, full_dof_index(f"{body.name}_{motion}")] = levers[motion]
    return rows


def rigid_body_displacements(bodies: tuple[FullBody, ...]) -> np.ndarray:
    """(4, 31): whole-car rigid motions (lateral, bounce, roll, yaw about the car centre on the rail top);
    no suspension element deforms, so they span the null space of the free K.

    Whole-car pitch is not among them: it would move the centres of gravity, at their different heights,
    longitudinally, and the bodies have no longitudinal DOF (as in the reference's 31-DOF model).
    """
    out = np.zeros((4, N_FULL_DOF))
    translations = [np.eye(3)[1], np.eye(3)[2], np.zeros(3), np.zeros(3)]
    rotations = [np.zeros(3), np.zeros(3), np.eye(3)[0], np.eye(3)[2]]
    for body in bodies:
        centre = np.array([body.x_m, 0.0, body.z_m])
        for mode, (shift, theta) in enumerate(zip(translations, rotations, strict=True)):
            moved = shift + np.cross(theta, centre)   # translation of the body's centre of gravity
            values = {"lateral": moved[1], "bounce": moved[2], "roll": theta[0], "pitch": theta[1],
                      "yaw": theta[2]}
            for motion in body.motions:
                out[mode, full_dof_index(f"{body.name}_{motion}")] = values[motion]
    return out


# ----------------------------------------------------------------------------------------------------------
# Suspension elements as data
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SuspensionElement:
    """One linear element between body_a (upper / car-body side) and body_b, along `direction` (x, y, z or
    "roll"), attached at point_a on body_a and point_b on body_b (absolute positions [m]).

    Deformation = displacement of point_a minus that of point_b along the direction (for z: compression,
    as in padopt.dynamics.vehicle). Force = stiffness * deformation + damping * rate; a finite
    series_stiffness makes the damper a Maxwell element (spring in series with the damper)."""

    label: str
    stage: str
    direction: str
    body_a: str
    body_b: str
    point_a: tuple[float, float, float]
    point_b: tuple[float, float, float]
    stiffness: float
    damping: float
    series_stiffness: float = math.inf


@dataclass(frozen=True, eq=False)  # holds arrays: compared by identity
class ElementTable:
    """All elements as arrays: deflection rows (n, 31), stiffness [N/m], damping [N s/m], series stiffness."""

    elements: tuple[SuspensionElement, ...]
    deflection_matrix: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    series_stiffness: np.ndarray

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(e.label for e in self.elements)

    @property
    def is_maxwell(self) -> np.ndarray:
        return np.isfinite(self.series_stiffness) & (self.damping > 0.0)


def _element(label, stage, direction, a, b, point, k, c, series=math.inf, point_b=None) -> SuspensionElement:
    return SuspensionElement(label, stage, direction, a, b, point, point if point_b is None else point_b,
                             float(k), float(c), float(series))


def secondary_elements(p: FullVehicleParameters, bodies: dict[str, FullBody]) -> list[SuspensionElement]:
    """Air springs (x, y, z), vertical and lateral dampers, yaw dampers and anti-roll bars per bogie."""
    h, out = p.heights, []
    for i in (1, 2):
        x, bogie = bodies[f"bogie{i}"].x_m, f"bogie{i}"
        for side, sign in zip(SIDE_NAMES, SIDE_SIGNS, strict=True):
            spring = (x, sign * p.secondary_lateral_half_span_m, h["secondary"])
            for direction, k, c in (("x", p.secondary_longitudinal_stiffness_N_per_m,
                                     p.secondary_longitudinal_damping_N_s_per_m),
                                    ("y", p.secondary_lateral_stiffness_N_per_m, 0.0),
                                    ("z", p.secondary_vertical_stiffness_N_per_m, 0.0)):
                out.append(_element(f"air spring {bogie} {side} {direction}", "secondary", direction,
                                    "carbody", bogie, spring, k, c))
            damper = (x, sign * p.secondary_vertical_damper_half_span_m, h["secondary"])
            out.append(_element(f"vertical damper {bogie} {side}", "secondary", "z", "carbody", bogie, damper,
                                0.0, p.secondary_vertical_damping_N_s_per_m))
            yaw = (x, sign * p.yaw_damper_half_span_m, h["yaw_damper"])
            out.append(_element(f"yaw damper {bogie} {side}", "secondary", "x", "carbody", bogie, yaw, 0.0,
                                p.yaw_damper_damping_N_s_per_m, p.yaw_damper_series_stiffness_N_per_m))
        out.append(_element(f"lateral damper {bogie}", "secondary", "y", "carbody", bogie,
                            (x, 0.0, h["lateral_damper"]), 0.0, p.secondary_lateral_damping_N_s_per_m))
        out.append(_element(f"anti-roll bar {bogie}", "secondary", "roll", "carbody", bogie,
                            (x, 0.0, h["secondary"]), p.anti_roll_bar_stiffness_N_m_per_rad, 0.0))
    return out


def primary_elements(p: FullVehicleParameters, bodies: dict[str, FullBody]) -> list[SuspensionElement]:
    """One three-direction axle-box spring (with its dampers) per wheelset side, at the axle height."""
    out = []
    for j in (1, 2, 3, 4):
        wheelset, bogie = f"wheelset{j}", f"bogie{(j + 1) // 2}"
        for side, sign in zip(SIDE_NAMES, SIDE_SIGNS, strict=True):
            box = (bodies[wheelset].x_m, sign * p.primary_lateral_half_span_m, p.heights["axle"])
            for direction, k, c in (("x", p.primary_longitudinal_stiffness_N_per_m,
                                     p.primary_longitudinal_damping_N_s_per_m),
                                    ("y", p.primary_lateral_stiffness_N_per_m,
                                     p.primary_lateral_damping_N_s_per_m),
                                    ("z", p.primary_vertical_stiffness_N_per_m,
                                     p.primary_vertical_damping_N_s_per_m)):
                out.append(_element(f"axle box {wheelset} {side} {direction}", "primary", direction, bogie,
                                    wheelset, box, k, c))
    return out


def element_row(element: SuspensionElement, bodies: dict[str, FullBody]) -> np.ndarray:
    """Deflection row (31,) of one element: its deformation [m or rad] from the DOFs."""
    a, b = bodies[element.body_a], bodies[element.body_b]
    if element.direction == "roll":
        row = np.zeros(N_FULL_DOF)
        row[full_dof_index(f"{a.name}_roll")] += 1.0
        row[full_dof_index(f"{b.name}_roll")] -= 1.0
        return row
    axis = DIRECTIONS.index(element.direction)
    return point_rows(a, element.point_a)[axis] - point_rows(b, element.point_b)[axis]


def element_table(elements: list[SuspensionElement], bodies: tuple[FullBody, ...]) -> ElementTable:
    """Stack the elements' rows and coefficients (vectorised assembly: K = D^T diag(k) D)."""
    by_name = {body.name: body for body in bodies}
    rows = np.array([element_row(e, by_name) for e in elements])
    return ElementTable(tuple(elements), rows, np.array([e.stiffness for e in elements]),
                        np.array([e.damping for e in elements]),
                        np.array([e.series_stiffness for e in elements]))


def assemble(deflection_matrix: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """Sum over elements of coefficient * r r^T."""
    return deflection_matrix.T @ (coefficients[:, None] * deflection_matrix)


# ----------------------------------------------------------------------------------------------------------
# The vehicle
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FullMode:
    """One undamped mode: frequency [Hz], label, shape (31,) with held DOFs zero."""

    frequency_Hz: float
    label: str
    shape: np.ndarray


@dataclass(frozen=True)
class FullVehicle:
    """A car with its parameters; methods return the 31-DOF matrices of the free vehicle.

    Equation of motion (wheel loads P (8,), compression positive; other wheel-rail forces Q (31,)):
        M q'' + C q' + K q = gravity_force() - wheel_matrix().T @ P + Q
    The yaw dampers enter C as plain dampers; state_space_parts() keeps their series stiffness.
    """

    name: str
    parameters: FullVehicleParameters
    source: Path | None = None

    @property
    def dof_names(self) -> tuple[str, ...]:
        return FULL_DOF_NAMES

    @property
    def bodies(self) -> tuple[FullBody, ...]:
        return full_car_bodies(self.parameters)

    def mass_matrix(self) -> np.ndarray:
        """Diagonal mass matrix (31, 31): kg on translations, kg m^2 on rotations (principal axes, CG)."""
        p = self.parameters
        inertia = {"carbody": (p.carbody_mass_kg, p.carbody_roll_inertia_kg_m2, p.carbody_pitch_inertia_kg_m2,
                               p.carbody_yaw_inertia_kg_m2),
                   "bogie": (p.bogie_frame_mass_kg, p.bogie_frame_roll_inertia_kg_m2,
                             p.bogie_frame_pitch_inertia_kg_m2, p.bogie_frame_yaw_inertia_kg_m2),
                   "wheelset": (p.wheelset_mass_kg, p.wheelset_roll_inertia_kg_m2, math.nan,
                                p.wheelset_yaw_inertia_kg_m2)}
        slot = {"lateral": 0, "bounce": 0, "roll": 1, "pitch": 2, "yaw": 3}
        return np.diag([inertia[b.kind][slot[m]] for b in self.bodies for m in b.motions])

    def elements(self) -> ElementTable:
        """Every linear suspension element (secondary first, then primary) with its deflection row."""
        by_name = {body.name: body for body in self.bodies}
        return element_table(secondary_elements(self.parameters, by_name)
                             + primary_elements(self.parameters, by_name), self.bodies)

    def stiffness_matrix(self) -> np.ndarray:
        """Suspension stiffness (31, 31); the free vehicle has 4 zero modes (rigid_body_displacements)."""
        table = self.elements()
        return assemble(table.deflection_matrix, table.stiffness)

    def damping_matrix(self, include_maxwell: bool = True) -> np.ndarray:
        """Suspension damping (31, 31); yaw dampers as plain dampers unless include_maxwell is False."""
        table = self.elements()
        keep = np.ones(len(table.elements), bool) if include_maxwell else ~table.is_maxwell
        return assemble(table.deflection_matrix[keep], table.damping[keep])

    def gravity_force(self) -> np.ndarray:
        """Generalised gravity (31,) [N]: m g on every bounce DOF (z down)."""
        masses = np.diag(self.mass_matrix())
        is_bounce = np.array([name.endswith("_bounce") for name in FULL_DOF_NAMES])
        return np.where(is_bounce, masses * self.parameters.gravity_m_per_s2, 0.0)

    def total_weight_N(self) -> float:
        return float(self.gravity_force().sum())

    def wheelset_dofs(self) -> dict[str, dict[str, int]]:
        """{"wheelset1": {"lateral": i, "bounce": i, "roll": i, "yaw": i}, ...}: the coupling DOFs."""
        return {b.name: {m: full_dof_index(f"{b.name}_{m}") for m in b.motions}
                for b in self.bodies if b.kind == "wheelset"}

    def wheel_contact_points(self) -> np.ndarray:
        """(8, 3) nominal contact points [m] (rail top, y = -/+ b_w), order wheelset 1 left, 1 right, ..."""
        b_w = self.parameters.wheel_contact_half_distance_m
        return np.array([(b.x_m, s * b_w, 0.0) for b in self.bodies if b.kind == "wheelset"
                         for s in SIDE_SIGNS])

    def contact_point_matrix(self) -> np.ndarray:
        """(8, 3, 31): displacement (u_x, u_y, u_z) of each wheel's material point at its nominal contact."""
        wheelsets = [b for b in self.bodies if b.kind == "wheelset"]
        points = self.wheel_contact_points()
        return np.array([point_rows(wheelsets[w // 2], tuple(points[w])) for w in range(8)])

    def wheel_matrix(self) -> np.ndarray:
        """W (8, 31): downward displacement of each wheel's contact point (as padopt.dynamics.vehicle)."""
        return self.contact_point_matrix()[:, 2, :]

    def static_equilibrium(self) -> tuple[np.ndarray, np.ndarray]:
        """(DOFs (31,), wheel loads (8,) [N]) under gravity, wheelsets held on rigid track: the 8 wheel
        points vertically and each wheelset's lateral and yaw DOF (K q + G^T lambda = f, G q = 0)."""
        dofs = self.wheelset_dofs()
        held = np.zeros((8, N_FULL_DOF))
        for row, (ws, motion) in enumerate((w, m) for w in dofs for m in ("lateral", "yaw")):
            held[row, dofs[ws][motion]] = 1.0
        constraints = np.vstack([self.wheel_matrix(), held])
        q, multipliers = solve_static_on_rigid_rails(self.stiffness_matrix(), constraints,
                                                     self.gravity_force())
        return q, multipliers[:8]

    def static_wheel_loads(self) -> np.ndarray:
        """Static wheel loads (8,) [N], compression positive, order as wheel_matrix()."""
        return self.static_equilibrium()[1]

    def natural_modes(self, wheelsets_fixed: bool = True) -> tuple[FullMode, ...]:
        """Undamped modes (ascending) from scipy.linalg.eigh(K, M); by default the 15-DOF sprung system.

        Labels: the DOF group with most kinetic energy (padopt.dynamics.vehicle.mode_label); the two car-body
        lateral/roll modes are called lower and upper sway; free-vehicle zero modes "rigid body".
        """
        keep = [i for i, n in enumerate(FULL_DOF_NAMES) if not (wheelsets_fixed and n.startswith("wheelset"))]
        names = tuple(FULL_DOF_NAMES[i] for i in keep)
        mass = self.mass_matrix()[np.ix_(keep, keep)]
        values, shapes = scipy.linalg.eigh(self.stiffness_matrix()[np.ix_(keep, keep)], mass)
        zero = 1e-9 * values.max()
        labels = ["rigid body" if abs(v) < zero else str(mode_label(s, np.diag(mass), names))
                  for v, s in zip(values, shapes.T, strict=True)]
        sway = [i for i, label in enumerate(labels) if label in ("carbody lateral", "carbody roll")]
        for i, name in zip(sway[:2], ("carbody lower sway", "carbody upper sway"), strict=False):
            labels[i] = name
        modes = []
        for value, label, shape in zip(values, labels, shapes.T, strict=True):
            full = np.zeros(N_FULL_DOF)
            full[keep] = shape
            modes.append(FullMode(float(np.sqrt(max(value, 0.0)) / (2.0 * np.pi)), label, full))
        return tuple(modes)

    def bump_stop_rows(self) -> np.ndarray:
        """(2, 31): deflection rows of the lateral bump stops, one per bogie, at the lateral-damper level on the
        centre line: lateral displacement of the car body's point minus the bogie frame's (m per DOF unit)."""
        h = self.parameters.heights
        by_name = {b.name: b for b in self.bodies}
        rows = []
        for i in (1, 2):
            point = (by_name[f"bogie{i}"].x_m, 0.0, h["lateral_damper"])
            rows.append(point_rows(by_name["carbody"], point)[1] - point_rows(by_name[f"bogie{i}"], point)[1])
        return np.array(rows)

    def bump_stop_forces(self, q: np.ndarray) -> np.ndarray:
        """Lateral bump-stop forces (2,) [N] on the car body, one per bogie, for DOFs q (31,): zero inside
        the free play, k (|d| - clearance) beyond it, opposing the relative lateral displacement d
        (d = bump_stop_rows() @ q). The time loop's kernel is padopt.dynamics.full_march.stop_forces."""
        p = self.parameters
        d = self.bump_stop_rows() @ np.asarray(q, float)
        excess = np.maximum(np.abs(d) - p.lateral_bump_stop_clearance_m, 0.0)
        return -np.sign(d) * p.lateral_bump_stop_stiffness_N_per_m * excess


# ----------------------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------------------
def _checked_value(key: str, value, file_label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"must be a number, got {value!r}", source=file_label, entry=key)
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not (key in INFINITE_ALLOWED and value > 0.0)):
        raise InputError(f"must be finite, got {value}", source=file_label, entry=key)
    if key in NON_NEGATIVE_KEYS and value < 0.0:
        raise InputError(f"must be >= 0, got {value:g}", source=file_label, entry=key)
    if key not in NON_NEGATIVE_KEYS and value <= 0.0:
        raise InputError(f"must be > 0, got {value:g}", source=file_label, entry=key)
    return value


def full_parameters_from_table(table: dict, file_label: str) -> FullVehicleParameters:
    """Check the keys and values of a parsed 31-DOF vehicle table; errors name file and key."""
    for key in table:
        if key not in PARAMETER_KEYS and key not in LABEL_KEYS:
            raise InputError(f"unknown key (expected one of: {', '.join(PARAMETER_KEYS)})", source=file_label,
                             entry=key)
    for key in PARAMETER_KEYS:
        if key not in table:
            raise InputError("missing", source=file_label, entry=key)
    if "name" in table and not isinstance(table["name"], str):
        raise InputError("must be a string", source=file_label, entry="name")
    values = {key: _checked_value(key, table[key], file_label) for key in PARAMETER_KEYS}
    if values["half_wheelbase_m"] >= values["half_bogie_centre_distance_m"]:
        raise InputError("must be < half_bogie_centre_distance_m", source=file_label,
                         entry="half_wheelbase_m")
    return FullVehicleParameters(**values)


def load_full_vehicle(name_or_path: str | Path = "crh2_full") -> FullVehicle:
    """Read a 31-DOF vehicle TOML file (built-in name, e.g. "crh2_full", or a path); InputError if bad."""
    path = vehicle_file(name_or_path)
    table = read_vehicle_table(path)
    parameters = full_parameters_from_table(table, path.name)
    return FullVehicle(name=table.get("name", path.stem), parameters=parameters, source=path)


# ----------------------------------------------------------------------------------------------------------
# Wheelsets on tangent track: linear creep, kinematic oscillation, hunting
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearCreep:
    """Kalker's linear creep coefficients of one wheel: f11 = G a b C11 (longitudinal) and f22 = G a b C22
    (lateral) [N], from the Hertz ellipse (semi-axes a_m along, b_m across the rolling direction)."""

    f11_N: float
    f22_N: float
    a_m: float
    b_m: float


def linear_creep(wheel_load_N: float, wheel_radius_m: float, *, rail_crown_radius_m: float = 0.3,
                 youngs_modulus_Pa: float = 2.06e11, poisson: float = 0.3) -> LinearCreep:
    """Linear creep coefficients of a conical wheel (straight generator) on a rail head of the given crown
    radius (defaults: padopt/data/contact/cn18_rail_geometry.toml's steel and CN60 crown)."""
    A, B = 0.5 / wheel_radius_m, 0.5 / rail_crown_radius_m
    ellipse = hertz_ellipse(A, B, youngs_modulus_Pa, poisson)
    major, minor = ellipse.a_coef * wheel_load_N ** (1 / 3), ellipse.b_coef * wheel_load_N ** (1 / 3)
    a, b = (major, minor) if A <= B else (minor, major)   # semi-major axis along the smaller curvature
    c = kalker_creep_coefficients(a / b, poisson)
    gab = youngs_modulus_Pa / (2.0 * (1.0 + poisson)) * a * b
    return LinearCreep(gab * c.C11, gab * c.C22, a, b)


def kinematic_wavelength(wheel_radius_m: float, contact_half_distance_m: float, conicity: float) -> float:
    """Klingel's wavelength 2 pi sqrt(r0 b0 / lambda) [m] of a coned wheelset rolling without slip."""
    return 2.0 * math.pi * math.sqrt(wheel_radius_m * contact_half_distance_m / conicity)


def wheelset_track_terms(creep: LinearCreep, speed_m_per_s: float, conicity: float, wheel_radius_m: float,
                         contact_half_distance_m: float,
                         axle_load_N: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(C, K) (2, 2) of the linear wheel-rail forces on one wheelset's (lateral y, yaw psi) on tangent track.

    Creepages (Kalker sign, forces F = -f creepage, both wheels): longitudinal +/-(b0 psi'/V + lambda y/r0),
    lateral y'/V - psi; spin creep neglected. Forces F_y = -2 f22 (y'/V - psi) - k_g y and
    M_z = -2 f11 b0 (b0 psi'/V + lambda y/r0), with the gravitational stiffness k_g = W lambda / b0 of coned
    wheels on knife-edge rails (axle_load_N = 0 leaves it out).
    """
    f11, f22, b0 = creep.f11_N, creep.f22_N, contact_half_distance_m
    damping = np.diag([2.0 * f22 / speed_m_per_s, 2.0 * f11 * b0**2 / speed_m_per_s])
    stiffness = np.array([[axle_load_N * conicity / b0, -2.0 * f22],
                          [2.0 * f11 * b0 * conicity / wheel_radius_m, 0.0]])
    return damping, stiffness


def free_wheelset_lateral(vehicle: FullVehicle, conicity: float, speed_m_per_s: float, distance_m: float,
                          initial_lateral_m: float = 1e-3, *, samples_per_m: float = 200.0,
                          creep: LinearCreep | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate one free wheelset (no suspension, linear creep, no gravitational stiffness) from a lateral
    offset at constant speed; returns (distance [m], lateral displacement [m]). Radau (the creep terms are
    stiff at low speed), tolerances 1e-10."""
    p = vehicle.parameters
    if creep is None:
        creep = linear_creep(vehicle.total_weight_N() / 8.0, p.wheel_radius_m)
    damping, stiffness = wheelset_track_terms(creep, speed_m_per_s, conicity, p.wheel_radius_m,
                                              p.wheel_contact_half_distance_m)
    inverse_mass = np.diag([1.0 / p.wheelset_mass_kg, 1.0 / p.wheelset_yaw_inertia_kg_m2])
    system = np.block([[np.zeros((2, 2)), np.eye(2)], [-inverse_mass @ stiffness, -inverse_mass @ damping]])
    duration = distance_m / speed_m_per_s
    times = np.linspace(0.0, duration, int(distance_m * samples_per_m) + 1)
    solution = solve_ivp(lambda t, s: system @ s, (0.0, duration), [initial_lateral_m, 0.0, 0.0, 0.0],
                         method="Radau", t_eval=times, jac=lambda t, s: system, rtol=1e-10, atol=1e-14)
    return speed_m_per_s * solution.t, solution.y[0]


def oscillation_wavelength(distance_m: np.ndarray, lateral_m: np.ndarray, skip_crossings: int = 1) -> float:
    """Mean wavelength [m] from the upward and downward zero crossings (linear interpolation), after
    skipping the first `skip_crossings` (the start transient)."""
    sign = np.signbit(lateral_m)
    idx = np.nonzero(sign[1:] != sign[:-1])[0]
    x0, x1, y0, y1 = distance_m[idx], distance_m[idx + 1], lateral_m[idx], lateral_m[idx + 1]
    crossings = x0 - y0 * (x1 - x0) / (y1 - y0)
    crossings = crossings[skip_crossings:]
    if crossings.size < 3:
        raise ValueError("fewer than three zero crossings: integrate over a longer distance")
    return 2.0 * float(np.mean(np.diff(crossings)))


@dataclass(frozen=True)
class CriticalSpeed:
    """Linear hunting limit: the lowest speed [m/s] at which an eigenvalue crosses to Re > 0, and the
    frequency [Hz] of that mode there (math.inf and nan when stable up to the largest speed searched)."""

    speed_m_per_s: float
    frequency_Hz: float
    conicity: float

    @property
    def speed_km_per_h(self) -> float:
        return 3.6 * self.speed_m_per_s


def _held_for_hunting() -> list[int]:
    """DOFs kept in the hunting analysis: all but the wheelsets' bounce and roll (held by the rails)."""
    return [i for i, n in enumerate(FULL_DOF_NAMES) if not (n.startswith("wheelset")
                                                            and n.endswith(("_bounce", "_roll")))]


def hunting_state_matrix(vehicle: FullVehicle, speed_m_per_s: float, conicity: float, creep: LinearCreep, *,
                         gravitational_stiffness: bool = True) -> np.ndarray:
    """First-order matrix A (x' = A x) of the car on tangent track: x = (q, q', Maxwell forces), q the 23 DOFs
    without wheelset bounce and roll. Maxwell element e: f' = k_s (r_e . q') - (k_s / c) f."""
    keep = _held_for_hunting()
    n = len(keep)
    table = vehicle.elements()
    rows = table.deflection_matrix[:, keep]
    maxwell = table.is_maxwell
    mass = vehicle.mass_matrix()[np.ix_(keep, keep)]
    stiffness = assemble(rows, table.stiffness)
    damping = assemble(rows[~maxwell], table.damping[~maxwell])
    p = vehicle.parameters
    axle_load = 2.0 * float(np.mean(vehicle.static_wheel_loads())) if gravitational_stiffness else 0.0
    c_track, k_track = wheelset_track_terms(creep, speed_m_per_s, conicity, p.wheel_radius_m,
                                            p.wheel_contact_half_distance_m, axle_load)
    for dofs in vehicle.wheelset_dofs().values():
        local = [keep.index(dofs["lateral"]), keep.index(dofs["yaw"])]
        damping[np.ix_(local, local)] += c_track
        stiffness[np.ix_(local, local)] += k_track
    r_m, k_s, c_m = rows[maxwell], table.series_stiffness[maxwell], table.damping[maxwell]
    m_inv = np.linalg.inv(mass)
    n_m = r_m.shape[0]
    top = np.hstack([np.zeros((n, n)), np.eye(n), np.zeros((n, n_m))])
    middle = np.hstack([-m_inv @ stiffness, -m_inv @ damping, -m_inv @ r_m.T])
    bottom = np.hstack([np.zeros((n_m, n)), k_s[:, None] * r_m, -np.diag(k_s / c_m)])
    return np.vstack([top, middle, bottom])


def hunting_growth(vehicle: FullVehicle, speed_m_per_s: float, conicity: float, creep: LinearCreep,
                   **options) -> tuple[float, float]:
    """(largest real part [1/s], frequency [Hz] of that eigenvalue) at one speed."""
    eigenvalues = np.linalg.eigvals(hunting_state_matrix(vehicle, speed_m_per_s, conicity, creep, **options))
    worst = eigenvalues[np.argmax(eigenvalues.real)]
    return float(worst.real), float(abs(worst.imag) / (2.0 * math.pi))


def critical_speed(vehicle: FullVehicle, conicity: float, *, creep: LinearCreep | None = None,
                   speeds_m_per_s: np.ndarray | None = None, tolerance_m_per_s: float = 0.05,
                   **options) -> CriticalSpeed:
    """Linear critical (hunting) speed: scan the speeds (default 5 ... 250 m/s by 2.5 m/s) for the first
    with a growing eigenvalue, then bisect to tolerance_m_per_s."""
    if creep is None:
        creep = linear_creep(vehicle.total_weight_N() / 8.0, vehicle.parameters.wheel_radius_m)
    speeds = np.arange(5.0, 250.01, 2.5) if speeds_m_per_s is None else np.asarray(speeds_m_per_s, float)
    unstable = [hunting_growth(vehicle, v, conicity, creep, **options)[0] > 0.0 for v in speeds]
    if not any(unstable):
        return CriticalSpeed(math.inf, math.nan, conicity)
    first = unstable.index(True)
    if first == 0:
        frequency = hunting_growth(vehicle, speeds[0], conicity, creep, **options)[1]
        return CriticalSpeed(float(speeds[0]), frequency, conicity)
    low, high = float(speeds[first - 1]), float(speeds[first])
    while high - low > tolerance_m_per_s:
        middle = 0.5 * (low + high)
        if hunting_growth(vehicle, middle, conicity, creep, **options)[0] > 0.0:
            high = middle
        else:
            low = middle
    return CriticalSpeed(high, hunting_growth(vehicle, high, conicity, creep, **options)[1], conicity)
