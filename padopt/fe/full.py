"""The full-resolution static track model, the accuracy yardstick for the reduced model: every rail, base
plate and sleeper a 3-D two-node Timoshenko beam on a fine mesh, pads and ballast as lumped springs, one
sparse factorisation per design, of only the block of the stiffness that the vertical loads at rail nodes
couple to, and the compliance at each load from a sparse forward sweep of the factor. A distributed rail
seat (assumption A16, padopt.fe.seats) is lumped like the pads: a spring k/L times its trapezoidal tributary
length from every rail node under the seat, on a finer rail mesh there, to the plate node under the rail.

Units: SI (m, N, Pa). Pad moduli and ballast moduli in N/m per m, compliance in m/N.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import astuple, dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit
from scipy.sparse.csgraph import connected_components

from padopt.errors import InputError
from padopt.fe.assembly import Coo, element_entries, nonzero_element_entries, spring_entries
from padopt.fe.elements import rotation_3d, timoshenko_beam_3d
from padopt.fe.mesh import TOL, merge, sleeper_stations, subdivide
from padopt.fe.seats import seat_pieces
from padopt.layout.model import BeamSection, Layout, Plate, Rail, Sleeper
from padopt.layout.ranges import LAYOUT, check_si_array

RAIL_ELEMENT = 0.01  # m, longest rail element along the rail's plan path
PLATE_ELEMENT = 0.01  # m, base plates (and the sleeper under them)
SLEEPER_ELEMENT = 0.02  # m, bare sleeper
SEAT_ELEMENT = 0.005  # m, rail elements under a distributed seat: lumping error ~ element^2, on plain track about
# 1e-5 for a 200 kN/mm rail pad and 2e-4 for a 5000 kN/mm slide contact (2.5e-6 and 4e-5 at 2.5 mm, which
# nearly doubles the factor's fill on cn18: each seat ties its plate node to every rail node under it)
_CHUNK = 20000  # elements per vectorised stiffness block (bounds the temporary memory)
W = 2  # index of the vertical displacement among a node's (u, v, w, rx, ry, rz)


@dataclass(frozen=True)
class Restraints:
    """Springs that only remove the in-plane and torsional rigid modes. In-plane DOFs (u, v, rz) are
    exactly uncoupled from the vertical ones (w, rx, ry) for beams in the plane z = 0, and vertical forces
    on the members' axes load no torsion of plates or sleepers, so these carry no vertical load on straight
    track. Exception: where a rail's plan path kinks (at a seat), its bending couples into its torsion;
    seat_roll is stiff on purpose (the rail's roll held at each seat, as the 2-D reduced model implies),
    which leaves a 2e-5 sensitivity at the cn18 wing-rail knuckle (docs/full_model.md)."""

    seat_shear: float = 30e6  # N/m, rail to plate at each seat, longitudinal and lateral (each)
    seat_roll: float = 1e8  # N m/rad, rail rotation about its own axis at each seat, to the fixed frame
    plate_shear: float = 1e8  # N/m per m, plate to sleeper (or ground), longitudinal and lateral
    plate_roll: float = 1e5  # N m/rad per m, plate to sleeper (or ground), rotation about y
    ballast_shear: float = 1e7  # N/m per m, sleeper to ground, longitudinal and lateral
    ballast_roll: float = 1e6  # N m/rad per m, sleeper to ground, rotation about y

    def scaled(self, factor: float) -> Restraints:
        return Restraints(*(factor * v for v in astuple(self)))


# ---- meshing (pure functions) -----------------------------------------------------------------------
def trapezoid_weights(s: np.ndarray) -> np.ndarray:
    """Tributary lengths of stations s for lumping a distributed spring (trapezoidal rule)."""
    d = np.diff(s)
    w = np.zeros(len(s))
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


def rail_stations(rail: Rail, sleeper_x: dict[int, float], extra_x, max_len: float,
                  seats: Sequence[tuple[float, float]] = (), seat_len: float = SEAT_ELEMENT) -> np.ndarray:
    """x of the rail's nodes: its ends, every sleeper it crosses, extra_x (spacer blocks, load points), the
    ends of the distributed seats on it (seats: (start, end) in x, m), and stations so that no element is
    longer than max_len along the plan path (x, y(x)), or seat_len under a seat."""
    sx = [sleeper_x[s] for s in rail.seat_sleepers]
    inside = [x for x in [*extra_x, *(x for lo_hi in seats for x in lo_hi)] if rail.x_start - TOL <= x <= rail.x_end + TOL]
    key = merge(np.clip([rail.x_start, rail.x_end, *sx, *inside], rail.x_start, rail.x_end))
    y = rail.y_at(key, sleeper_x)
    mid = 0.5 * (key[:-1] + key[1:])
    under = np.zeros(len(mid), bool)
    for lo, hi in seats:
        under |= (mid > lo) & (mid < hi)
    return subdivide(key, np.where(under, seat_len, max_len), lengths=np.hypot(np.diff(key), np.diff(y)))


def rectangle_torsion(width: float, height: float) -> float:
    """Saint-Venant torsion constant of a solid rectangle (m4), Roark's approximation."""
    a, b = max(width, height), min(width, height)
    return a * b**3 * (1 / 3 - 0.21 * (b / a) * (1 - b**4 / (12 * a**4)))


def beam_section_props(sec: BeamSection) -> dict[str, float]:
    """3-D properties of a sleeper or plate lying along y: Iy vertical bending (width b along x,
    height h vertical), Iz bending in the horizontal plane, kappa = 5/6."""
    b, h = sec.width, sec.height
    return {"E": sec.young_modulus, "G": sec.young_modulus / (2 * (1 + sec.poisson)), "A": b * h,
            "Iy": sec.inertia, "Iz": h * b**3 / 12, "J": rectangle_torsion(b, h), "ky": 5 / 6, "kz": 5 / 6}


def global_beam_stiffness(xy1, xy2, props: dict[str, np.ndarray]) -> np.ndarray:
    """(n, 12, 12) global stiffness of beams from xy1 to xy2 (horizontal plane, z vertical).

    `rotation_3d` returns T with u_local = T u_global (its rows are the local axes), so K = T^T k T."""
    d = np.asarray(xy2, float) - np.asarray(xy1, float)
    length = np.hypot(d[:, 0], d[:, 1])
    k = timoshenko_beam_3d(props["E"], props["G"], props["A"], props["Iy"], props["Iz"], props["J"],
                           props["ky"], props["kz"], length)
    t = rotation_3d(d)
    return np.swapaxes(t, 1, 2) @ k @ t


def node_dofs(nodes: np.ndarray) -> np.ndarray:
    """(n, 6) global DOF numbers of nodes."""
    return 6 * np.asarray(nodes, np.int64)[:, None] + np.arange(6)


def beam_entries(first: np.ndarray, second: np.ndarray, xy1: np.ndarray, xy2: np.ndarray,
                 props: dict[str, np.ndarray]) -> Coo:
    """COO entries (N/m, N, N m/rad) of 3-D beams from node first[i] at xy1[i] to node second[i] at xy2[i]
    (m), properties one per element, without the exact zeros of the element matrices; built _CHUNK
    elements at a time to bound the temporary (n, 12, 12) arrays."""
    parts = []
    for a in range(0, len(first), _CHUNK):
        s = slice(a, a + _CHUNK)
        ke = global_beam_stiffness(xy1[s], xy2[s], {k: v[s] for k, v in props.items()})
        dofs = np.concatenate([node_dofs(first[s]), node_dofs(second[s])], axis=1)
        parts.append(nonzero_element_entries(dofs, ke))
    return Coo.join(parts)


def coupled_dofs(K: sp.spmatrix, dofs: np.ndarray) -> np.ndarray:
    """Sorted DOF numbers of the connected components of the (symmetric) pattern of K that hold any of
    dofs. K is block diagonal in these and the rest, so loads at dofs move only these: on cn18 about 38 %
    of the DOFs (the vertical ones, without the plates' and sleepers' decoupled torsion)."""
    _, label = connected_components(K, directed=False)
    return np.flatnonzero(np.isin(label, label[dofs]))


@njit(cache=True, nogil=True)
def _lower_inverse_diagonal(indptr, indices, data, pivots, start):
    """y^T D^-1 y with L y = e_p for each p in start, where L (CSC, unit diagonal, rows in any order within
    a column) and D = diag(pivots) factor a symmetric matrix A = L D L^T: (A^-1)[p, p] in the factor's
    order. y is zero above p and outside the reach of p in L's graph, so only the columns of its nonzero
    entries are visited (about 1,200 of 280,000 on cn18), and the sum has positive terms only."""
    n = len(indptr) - 1
    y = np.zeros(n)
    out = np.empty(len(start))
    for r in range(len(start)):
        p = start[r]
        y[p:] = 0.0
        y[p] = 1.0
        total = 0.0
        for j in range(p, n):
            yj = y[j]
            if yj != 0.0:
                total += yj * yj / pivots[j]
                for q in range(indptr[j], indptr[j + 1]):
                    i = indices[q]
                    if i > j:
                        y[i] -= data[q] * yj
        out[r] = total
    return out


def superlu_inverse_diagonal(lu: spla.SuperLU, dofs: np.ndarray) -> np.ndarray:
    """(A^-1)[d, d] at dofs of the matrix A factored in lu, by dense forward and back solves of unit loads."""
    rhs = np.zeros((lu.shape[0], len(dofs)), order="F")
    rhs[dofs, np.arange(len(dofs))] = 1.0
    return lu.solve(rhs)[dofs, np.arange(len(dofs))]


def inverse_diagonal(lu: spla.SuperLU, dofs: np.ndarray, symmetric: bool, batch: int,
                     progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """(A^-1)[d, d] at dofs of the matrix A factored in lu (for a stiffness in N/m: the compliance in m/N
    under a unit load at each DOF), batch DOFs at a time, progress(done, total) after each batch.

    A symmetric matrix factored with symmetric pivots (perm_r == perm_c) has U = D L^T, so one sparse
    forward sweep per DOF gives the entry (`_lower_inverse_diagonal`): 0.04 s for 56 DOFs on cn18, with the
    copy of L, against 0.55 s for SuperLU's dense forward and back solves of the unit loads, which remain
    for any other factor."""
    if symmetric and np.array_equal(lu.perm_r, lu.perm_c):
        L, pivots = lu.L, lu.U.diagonal()
        perm = lu.perm_r

        def diagonal(d):
            return _lower_inverse_diagonal(L.indptr, L.indices, L.data, pivots, perm[d])
    else:
        def diagonal(d):
            return superlu_inverse_diagonal(lu, d)
    out = np.empty(len(dofs))
    for a in range(0, len(dofs), batch):
        d = dofs[a:a + batch]
        out[a:a + len(d)] = diagonal(d)
        if progress is not None:
            progress(a + len(d), len(dofs))
    return out


@dataclass
class _RailMesh:
    x: np.ndarray  # m, node stations
    y: np.ndarray  # m, plan position of the nodes
    nodes: np.ndarray  # global node ids

    def node_at(self, x: float) -> int:
        j = np.nonzero(np.abs(self.x - x) < TOL)[0]
        return int(self.nodes[j[0]]) if len(j) else -1


class FullModel:
    """Built once per layout (with the load points as mesh nodes); `compliance(k, points)` per design."""

    def __init__(self, layout: Layout, points: Sequence[tuple[str, float]] = (),
                 restraints: Restraints | None = None, rail_element: float = RAIL_ELEMENT,
                 plate_element: float = PLATE_ELEMENT, sleeper_element: float = SLEEPER_ELEMENT,
                 seat_element: float = SEAT_ELEMENT):
        self.layout = layout
        self.seat_element = seat_element
        self._seat_pieces = self._distributed_seats()
        self.restraints = restraints or Restraints()
        self._xy: list[np.ndarray] = []
        self.n_nodes = 0
        self._fixed: list[Coo] = []
        self._pad: list[Coo] = []  # unit pad springs; values scaled per design by the plate's modulus
        self._pad_plate: list[np.ndarray] = []
        self._beams: list[tuple] = []  # (first nodes, second nodes, xy1, xy2, props) per member
        extra = {}
        for name, x in points:
            extra.setdefault(name, []).append(float(x))
        self._build_rails(extra, rail_element)
        self._build_sleepers(plate_element, sleeper_element)
        self._build_spacers()
        self._fixed.append(self._beam_entries())
        self.xy = np.concatenate(self._xy)
        self.n_dof = 6 * self.n_nodes
        self.k_fixed = Coo.join(self._fixed).csc(self.n_dof)
        self._pad_entries = Coo.join(self._pad)
        self._pad_plate = np.concatenate(self._pad_plate) if self._pad_plate else np.zeros(0, np.int64)

    def _distributed_seats(self) -> dict[tuple[str, int], list[tuple[int, float, float]]]:
        """Per distributed seat (rail name, sleeper number): its pieces (rail index, start, end) in x (m)."""
        L = self.layout
        sx = L.sleeper_x
        keys = [(r.name, n) for r in L.rails for n in r.seat_sleepers]
        seats = [(i, sx[n], 0.0, L.seat_length(f)) for i, r in enumerate(L.rails)
                 for n, f in zip(r.seat_sleepers, r.seat_fastened)]
        return {key: pieces for key, pieces in zip(keys, seat_pieces(L, seats)) if pieces}

    # ---- nodes -----------------------------------------------------------------------------------------
    def _new_nodes(self, x, y) -> np.ndarray:
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        ids = self.n_nodes + np.arange(len(x))
        self.n_nodes += len(x)
        self._xy.append(np.column_stack([x, y]))
        return ids

    def _add_beams(self, nodes: np.ndarray, xy: np.ndarray, props: dict) -> None:
        """Beam elements between consecutive nodes (coordinates xy, m), properties scalar or per element.
        Only recorded here: `_beam_entries` builds every member's elements in one vectorised pass, as one
        small pass per plate and sleeper (about 640 on cn18) cost more in per-call overhead than in work."""
        nodes, xy = np.asarray(nodes, np.int64), np.asarray(xy, float)
        ne = len(nodes) - 1
        self._beams.append((nodes[:-1], nodes[1:], xy[:-1], xy[1:],
                            {k: np.broadcast_to(np.asarray(v, float), (ne,)) for k, v in props.items()}))

    def _beam_entries(self) -> Coo:
        """The COO entries of all recorded beams (zeros dropped)."""
        if not self._beams:
            return Coo.join([])
        first, second, xy1, xy2 = (np.concatenate([b[i] for b in self._beams]) for i in range(4))
        props = {k: np.concatenate([b[4][k] for b in self._beams]) for k in self._beams[0][4]}
        return beam_entries(first, second, xy1, xy2, props)

    # ---- rails -----------------------------------------------------------------------------------------
    def _build_rails(self, extra: dict[str, list[float]], max_len: float) -> None:
        L = self.layout
        names = [r.name for r in L.rails]
        for name in extra:
            if name not in names:
                raise InputError(f"unknown rail '{name}' in the load points", source=L.source)
        spacer_x = {n: [b.x for b in L.spacer_blocks if n in b.rails] for n in names}
        sx = L.sleeper_x
        self.rail_mesh: dict[str, _RailMesh] = {}
        pending = list(L.rails)
        while pending:  # a joined rail after its partner, so it can take over the partner's end node
            ready = [r for r in pending if not r.joined_to or r.joined_to in self.rail_mesh]
            if not ready:
                raise InputError("rail joints form a cycle or name an unknown rail", source=L.source)
            for r in ready:
                self._build_rail(r, sx, spacer_x[r.name] + extra.get(r.name, []), max_len)
                pending.remove(r)
        for name, xs in extra.items():
            r = L.rail(name)
            for x in xs:
                if not r.x_start - TOL <= x <= r.x_end + TOL:
                    raise InputError(f"load point x = {x:.4f} m is off rail '{name}' "
                                     f"({r.x_start}..{r.x_end} m)", source=L.source)

    def _build_rail(self, rail: Rail, sx: dict[int, float], extra_x, max_len: float) -> None:
        L = self.layout
        i = [r.name for r in L.rails].index(rail.name)
        seats = [(lo, hi) for pieces in self._seat_pieces.values() for j, lo, hi in pieces if j == i]
        x = rail_stations(rail, sx, extra_x, max_len, seats, self.seat_element)
        y = rail.y_at(x, sx)
        if rail.joined_to:
            partner = self.rail_mesh[rail.joined_to]
            if abs(partner.x[-1] - x[0]) > TOL:
                raise InputError(f"rail '{rail.name}' starts at {x[0]} m, not at the end of "
                                 f"'{rail.joined_to}' ({partner.x[-1]} m)", source=L.source)
            nodes = np.concatenate([[partner.nodes[-1]], self._new_nodes(x[1:], y[1:])])
            y[0] = partner.y[-1]
        else:
            nodes = self._new_nodes(x, y)
        self.rail_mesh[rail.name] = _RailMesh(x, y, nodes)
        sec = L.rail_sections[rail.section]
        xy = np.column_stack([x, y])
        af, inf = rail.section_factors(0.5 * (x[:-1] + x[1:]))
        props = {"E": sec.young_modulus, "G": sec.young_modulus / (2 * (1 + sec.poisson)),
                 "A": sec.area * af, "Iy": sec.inertia_vertical * inf, "Iz": sec.inertia_lateral * inf,
                 "J": sec.torsion_constant, "ky": sec.shear_area_factor, "kz": sec.shear_area_factor}
        self._add_beams(nodes, xy, props)

    def rail_tangent(self, rail_name: str, node: int) -> np.ndarray:
        """Unit plan tangent of a rail at one of its nodes (mean of the adjacent element directions)."""
        m = self.rail_mesh[rail_name]
        j = int(np.nonzero(m.nodes == node)[0][0])
        sl = slice(max(j - 1, 0), j + 2)
        d = np.diff(np.column_stack([m.x[sl], m.y[sl]]), axis=0)
        d = (d / np.linalg.norm(d, axis=1, keepdims=True)).sum(axis=0)
        return d / np.linalg.norm(d)

    def node_of(self, rail_name: str, x: float) -> int:
        if rail_name not in self.rail_mesh:
            raise InputError(f"unknown rail '{rail_name}'", source=self.layout.source)
        n = self.rail_mesh[rail_name].node_at(x)
        if n < 0:
            raise InputError(f"no node of rail '{rail_name}' at x = {x:.4f} m: build the model with this "
                             "point in `points`", source=self.layout.source)
        return n

    # ---- sleepers, plates, pads ----------------------------------------------------------------------
    def _build_sleepers(self, plate_len: float, sleeper_len: float) -> None:
        L = self.layout
        on: dict[int, list[int]] = {}
        for j, p in enumerate(L.plates):
            on.setdefault(p.sleeper, []).append(j)
        for s in L.sleepers:
            if s.number in on:  # a sleeper without plates carries nothing
                self._build_sleeper(s, on[s.number], plate_len, sleeper_len)

    def _seat_y(self, plate: Plate, sleeper: int) -> list[float]:
        ys = []
        for name in plate.rails:
            r = self.layout.rail(name)
            if sleeper not in r.seat_sleepers:
                raise InputError(f"rail '{name}' does not cross sleeper {sleeper}", source=self.layout.source)
            ys.append(r.seat_y[r.seat_sleepers.index(sleeper)])
        return ys

    def _build_sleeper(self, s: Sleeper, plate_ids: list[int], plate_len: float, sleeper_len: float) -> None:
        L, R = self.layout, self.restraints
        plates = [L.plates[j] for j in plate_ids]
        seat_y = [y for p in plates for y in self._seat_y(p, s.number)]
        for p in plates:
            if p.y_min < s.y_min - TOL or p.y_max > s.y_max + TOL:
                raise InputError(f"plate on sleeper {s.number} overhangs the sleeper", source=L.source)
        y = sleeper_stations(s, plates, seat_y, plate_len, sleeper_len)
        if s.fixed:
            sleeper_nodes = np.full(len(y), -1)
        else:
            sleeper_nodes = self._new_nodes(np.full(len(y), s.x), y)
            ssec = beam_section_props(L.sleeper_sections[s.section])
            self._add_beams(sleeper_nodes, np.column_stack([np.full(len(y), s.x), y]), ssec)
            d = node_dofs(sleeper_nodes)
            w = trapezoid_weights(y)
            ground = np.full(len(y), -1)
            self._fixed.append(spring_entries(d[:, W], ground, s.ballast_modulus * w))
            for c in (0, 1):
                self._fixed.append(spring_entries(d[:, c], ground, R.ballast_shear * w))
            self._fixed.append(spring_entries(d[:, 4], ground, R.ballast_roll * w))
        for j, p in zip(plate_ids, plates):
            inside = np.nonzero((y >= p.y_min - TOL) & (y <= p.y_max + TOL))[0]
            yp = y[inside]
            pn = self._new_nodes(np.full(len(yp), s.x), yp)
            xy = np.column_stack([np.full(len(yp), s.x), yp])
            self._add_beams(pn, xy, beam_section_props(L.plate_sections[p.section]))
            dp = node_dofs(pn)
            below = sleeper_nodes[inside]
            ds = np.where(below[:, None] >= 0, node_dofs(np.maximum(below, 0)), -1)
            w = trapezoid_weights(yp)
            pad = spring_entries(dp[:, W], ds[:, W], w)  # unit modulus, times pad_modulus per design
            self._pad.append(pad)
            self._pad_plate.append(np.full(len(pad), j))
            for c in (0, 1):
                self._fixed.append(spring_entries(dp[:, c], ds[:, c], R.plate_shear * w))
            self._fixed.append(spring_entries(dp[:, 4], ds[:, 4], R.plate_roll * w))
            for name, ya, krp in zip(p.rails, self._seat_y(p, s.number), p.rail_pads):
                self._add_seat(name, s, pn[int(np.argmin(np.abs(yp - ya)))], krp)

    def _seat_springs(self, rail_name: str, s: Sleeper, plate_node: int, rail_pad: float) -> None:
        """The vertical rail pad (or slide contact): one spring at the sleeper, or, on a distributed seat, k/L
        times each rail node's trapezoidal tributary length within the seat (joined rails included)."""
        pieces = self._seat_pieces.get((rail_name, s.number))
        pw = 6 * plate_node + W
        if not pieces:
            self._fixed.append(spring_entries(6 * self.rail_mesh[rail_name].node_at(s.x) + W, pw, rail_pad))
            return
        modulus = rail_pad / self.layout.seat_length(self._fastened(rail_name, s.number))
        for rail, lo, hi in pieces:
            m = self.rail_mesh[self.layout.rails[rail].name]
            inside = np.nonzero((m.x >= lo - TOL) & (m.x <= hi + TOL))[0]
            w = trapezoid_weights(m.x[inside])
            self._fixed.append(spring_entries(6 * m.nodes[inside] + W, np.full(len(inside), pw), modulus * w))

    def _fastened(self, rail_name: str, sleeper: int) -> bool:
        r = self.layout.rail(rail_name)
        return r.seat_fastened[r.seat_sleepers.index(sleeper)]

    def _add_seat(self, rail_name: str, s: Sleeper, plate_node: int, rail_pad: float) -> None:
        """Rail pad (vertical), lateral and longitudinal springs rail to plate; roll to the fixed frame."""
        R = self.restraints
        rn = self.rail_mesh[rail_name].node_at(s.x)
        if rn < 0:
            raise InputError(f"rail '{rail_name}' has no node at sleeper {s.number}", source=self.layout.source)
        dr, dp = node_dofs([rn])[0], node_dofs([plate_node])[0]
        self._seat_springs(rail_name, s, plate_node, rail_pad)
        for c in (0, 1):
            self._fixed.append(spring_entries(dr[c], dp[c], R.seat_shear))
        t = self.rail_tangent(rail_name, rn)
        rot = dr[3:5]  # roll about the rail axis (t, horizontal): k t t^T on (rx, ry)
        self._fixed.append(element_entries(rot[None, :], R.seat_roll * np.outer(t, t)[None]))

    def _build_spacers(self) -> None:
        for b in self.layout.spacer_blocks:
            a, c = (self.node_of(n, b.x) for n in b.rails)
            self._fixed.append(spring_entries(6 * a + W, 6 * c + W, b.stiffness))

    # ---- per design ----------------------------------------------------------------------------------
    def stiffness(self, pad_moduli=None) -> sp.csc_matrix:
        """Global stiffness (N/m, N, N m) for pad moduli (N/m per m, plate order; None: the layout's)."""
        k = self._design(pad_moduli)
        pad = self._pad_entries.scaled(k[self._pad_plate]).csc(self.n_dof)
        K = self.k_fixed + pad
        K = ((K + K.T) * 0.5).tocsc()  # remove round-off asymmetry of T^T k T
        K.sum_duplicates()
        K.eliminate_zeros()  # in-plane and vertical DOFs then form separate blocks
        return K

    def _design(self, pad_moduli) -> np.ndarray:
        n = len(self.layout.plates)
        if pad_moduli is None:
            return np.array([p.pad_modulus for p in self.layout.plates])
        k = np.asarray(pad_moduli, float)
        if k.shape != (n,):
            raise InputError(f"must have {n} entries (one per plate), got shape {k.shape}", source="FullModel",
                             entry="pad moduli")
        return check_si_array(LAYOUT, "plates[].pad_modulus", k, source="FullModel", entry="pad moduli")

    def factor(self, pad_moduli=None):
        """Sparse LU of the stiffness (COLAMD fill-reducing column order, diagonal pivots preferred)."""
        return self._lu(self.stiffness(pad_moduli))

    def _lu(self, K: sp.csc_matrix) -> spla.SuperLU:
        try:
            return spla.splu(K, permc_spec="COLAMD", diag_pivot_thresh=0.0,
                             options={"SymmetricMode": True})
        except RuntimeError as e:
            raise InputError(f"the full model's stiffness is singular ({e})", source=self.layout.source) from e

    def compliance(self, pad_moduli, points: Sequence[tuple[str, float]], batch: int = 256,
                   progress: Callable[[int, int], None] | None = None) -> np.ndarray:
        """Vertical compliance (m/N) at rail points (rail name, x in m): displacement under a unit load.

        Only the block of the stiffness coupled to the loaded DOFs is factored: the decoupled rest (the
        in-plane DOFs, the plates' and sleepers' torsion) carries no part of a vertical load, and leaving it
        out cuts the factor from 0.8 s to 0.35 s on cn18. (A singular decoupled block is therefore not
        reported here; `factor` still factors the whole stiffness.)"""
        dofs = np.array([6 * self.node_of(n, x) + W for n, x in points], np.int64)
        K = self.stiffness(pad_moduli)
        block = coupled_dofs(K, dofs)
        if len(block) < self.n_dof:
            K, dofs = K[block][:, block].tocsc(), np.searchsorted(block, dofs)
        return inverse_diagonal(self._lu(K), dofs, True, batch, progress)  # stiffness() is symmetric


def full_compliance(layout: Layout, pad_moduli, points: Sequence[tuple[str, float]], batch: int = 256,
                    progress: Callable[[int, int], None] | None = None,
                    restraints: Restraints | None = None) -> np.ndarray:
    """Vertical compliance (m/N) of the full-resolution model at points (rail name, x m), pad moduli per
    plate (N/m per m; None: the layout's own). The points become rail nodes."""
    points = [(str(n), float(x)) for n, x in points]
    model = FullModel(layout, points, restraints=restraints)
    return model.compliance(pad_moduli, points, batch=batch, progress=progress)
