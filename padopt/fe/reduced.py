"""The reduced-order static model: rails as Timoshenko beams on rail pads, plates as beams on their pads,
sleepers as beams on a Winkler ballast bed; every rail of both routes on the shared sleepers.

Reduction (see docs/evaluator.md): each sleeper's plates and sleeper form a small chain in y that only the
rail pads tie to the rails. Per design the chains are condensed (padopt.fe.condense, one compiled loop over
sleepers) onto the rail-seat DOFs; the rails with the condensed supports form a band matrix in x, factorised
once per design; the diagonal of its inverse (selected inversion) is the compliance at every rail node. The
pad moduli enter the sleeper chains linearly, as fixed sparse maps (top88-style), so nothing is re-assembled
between designs. Gradients by the adjoint: d(1/K_i)/dk_j = -u_i^T C_j u_i with u_i the displacement under
the unit load i, read from the window band of the inverse, which padopt.fe.sparse_gradient streams into a
sparse matrix (only the outputs within the window of each plate).

Rail seats (assumption A16, padopt.fe.seats): a point pad couples one rail w to its plate row, and the chain
is condensed onto that rail w. A distributed seat founds the rail elements it covers and couples its plate
row to all their DOFs; then the plate row itself becomes a DOF of the rail band (numbered after its rail's
DOFs at the sleeper, the "band numbering"), and the chain is condensed onto its rows
(padopt.fe.condense.condense_onto_rows). assemble_sparse and every public DOF number (dof_w, outputs.dof)
keep the rail numbering without those rows.

Units: SI. Design vector k: the pad modulus under every plate (N/m per m of plate length), plate order.
"""
from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from padopt.errors import InputError
from padopt.fe.assembly import Coo, beam_element_dofs, element_entries
from padopt.fe.banded import ldl_banded, selected_inverse
from padopt.fe.condense import Condensation, RowCondensation, SingularChain, condense, condense_onto_rows
from padopt.fe.elements import timoshenko_beam, winkler_foundation
from padopt.fe.mesh import INSIDE, merge, sleeper_stations, subdivide
from padopt.fe.seats import SeatCouplings, gap_nodes, seat_couplings
from padopt.fe.sparse_gradient import GradientPattern, column_matrices, gradient_pattern, stream_gradient
from padopt.layout.model import Layout, Plate, Sleeper

OUTPUT_SPACING = 0.15  # m, at most, between output points along a rail
PLATE_ELEMENT = 0.05  # m, plate beam elements (pad of ~1e8 N/m/m on a ~2e5 N m2 plate: beta L < 0.2)
SLEEPER_ELEMENT = 0.10  # m, sleeper beam elements
GRADIENT_WINDOW = 8.0  # m: influences decay as exp(-beta x), beta ~ 1.2/m; the truncation is certified per call
# kinds of DOF in the uncondensed model (assemble_sparse)
DOF_RAIL_W, DOF_RAIL_THETA, DOF_SLEEPER_W, DOF_SLEEPER_PSI, DOF_PLATE_W, DOF_PLATE_PSI = range(6)


@dataclass(frozen=True)
class Outputs:
    """The output points: the vertical DOF of every rail node."""

    rail: np.ndarray  # rail index per output
    x: np.ndarray  # m
    dof: np.ndarray  # rail-system DOF of w
    rail_names: tuple[str, ...]


# ---- rails: the banded system in x ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RailDofs:
    """Rail-system numbering: per rail the grid indices of its nodes and the DOF of w at each (theta is the
    next DOF); a joined rail's first node is its partner's last node."""

    node_pos: list[np.ndarray]
    dof_w: list[np.ndarray]
    n_dof: int


def rail_grid(layout: Layout, spacing: float) -> np.ndarray:
    """x (m) of the rail nodes, one grid for every rail: the sleepers, rail ends and spacer blocks, and
    stations at most `spacing` apart (on the overhangs beyond the outer sleepers too); where neighbouring
    distributed seats would share an element, a node between them (padopt.fe.seats.gap_nodes)."""
    sx = np.array(sorted({s.x for s in layout.sleepers}))
    pts = [subdivide(sx, spacing)]
    pts += [np.array([r.x_start, r.x_end]) for r in layout.rails]
    pts += [np.array([b.x for b in layout.spacer_blocks])]
    grid = merge(np.concatenate(pts))
    grid = merge(np.concatenate([grid, subdivide(grid, spacing)]))
    gaps = gap_nodes(layout, grid)
    return merge(np.concatenate([grid, gaps])) if len(gaps) else grid


def number_rail_dofs(layout: Layout, grid: np.ndarray) -> RailDofs:
    """Rail DOFs numbered position by position along the grid, so that the band stays narrow."""
    rail_index = {r.name: i for i, r in enumerate(layout.rails)}
    node_pos = []
    for r in layout.rails:
        ks = np.nonzero((grid >= r.x_start - 1e-6) & (grid <= r.x_end + 1e-6))[0]
        if len(ks) < 2:
            raise InputError(f"rail '{r.name}' is shorter than one element", source=layout.source, entry="rails")
        node_pos.append(ks)
    first_shared = {i: rail_index[r.joined_to] for i, r in enumerate(layout.rails) if r.joined_to}
    dof_w = [np.full(len(ks), -1) for ks in node_pos]
    pos_members = [[] for _ in grid]
    for i, ks in enumerate(node_pos):
        for local, k in enumerate(ks):
            pos_members[k].append((i, local))
    ndof = 0
    for members in pos_members:
        for i, local in members:
            if local == 0 and i in first_shared:
                continue
            dof_w[i][local] = ndof
            ndof += 2
        for i, local in members:
            if local == 0 and i in first_shared:
                dof_w[i][0] = dof_w[first_shared[i]][-1]
    return RailDofs(node_pos, dof_w, ndof)


def rail_element_properties(layout: Layout, grid: np.ndarray, dofs: RailDofs) -> tuple[list, list]:
    """Per rail, per element: (EI (N m2), G kappa A (N)) with the section factors at the element's midpoint."""
    bending, shear = [], []
    for i, r in enumerate(layout.rails):
        sec = layout.rail_sections[r.section]
        xk = grid[dofs.node_pos[i]]
        af, inf = r.section_factors(0.5 * (xk[:-1] + xk[1:]))
        bending.append(sec.bending_stiffness * inf)
        shear.append(sec.shear_stiffness * af)
    return bending, shear


def rail_entries(layout: Layout, grid: np.ndarray, dofs: RailDofs, w_dof_at: Callable[[str, float], int]) -> Coo:
    """Stiffness entries of the rails' beam elements (midpoint section factors) and the spacer blocks."""
    parts = []
    for i, (ei, ga) in enumerate(zip(*rail_element_properties(layout, grid, dofs))):
        ke = timoshenko_beam(ei, ga, np.diff(grid[dofs.node_pos[i]]))
        parts.append(element_entries(beam_element_dofs(dofs.dof_w[i]), ke))
    for b in layout.spacer_blocks:
        pair = np.array([[w_dof_at(name, b.x) for name in b.rails]])
        parts.append(element_entries(pair, b.stiffness * np.array([[[1.0, -1.0], [-1.0, 1.0]]])))
    return Coo.join(parts)


def band_numbering(n_rail_dof: int, anchors: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Insert one DOF per seat into the rail numbering, right after the (w, theta) pair of its anchor (the
    rail's w DOF at the seat; several on one anchor in seat order). Returns (band DOF of every rail DOF,
    band DOF of every seat, number of band DOFs)."""
    anchors = np.asarray(anchors, np.int64)
    order = np.argsort(anchors, kind="stable")
    ranked = anchors[order]
    band_of = np.arange(n_rail_dof) + np.searchsorted(ranked + 2, np.arange(n_rail_dof), side="right")
    rank = np.arange(len(ranked)) - np.searchsorted(ranked, ranked, side="left")
    seat = np.empty(len(anchors), np.int64)
    seat[order] = band_of[ranked + 1] + 1 + rank
    return band_of, seat, n_rail_dof + len(anchors)


# ---- sleepers: one condensable chain in y per sleeper -----------------------------------------------------
@dataclass(frozen=True, eq=False)
class ChainDofs:
    """Local DOFs of a sleeper chain, numbered node by node: the sleeper's (w, psi) unless it is fixed,
    then each plate's (w, psi) where the plate covers the node."""

    sleeper_dof: np.ndarray  # per node: local DOF of the sleeper's w (psi: the next), -1 if fixed
    plate_dof: dict[int, np.ndarray]  # per plate index: per node local DOF of its w, -1 off the plate
    kind: np.ndarray  # per local DOF: DOF_* kind
    plate_of: np.ndarray  # per local DOF: plate index, -1 for the sleeper's
    y: np.ndarray  # per local DOF: y (m)

    @property
    def n(self) -> int:
        return len(self.kind)


@dataclass(frozen=True, eq=False)
class PadElements:
    """Plate pad elements: plate index, element DOFs (w1, psi1, w2, psi2) of the plate and of the sleeper
    under it (-1 on a fixed sleeper), and the Winkler matrix per unit modulus (4, 4) of each (m)."""

    plate: np.ndarray
    plate_dofs: np.ndarray
    sleeper_dofs: np.ndarray
    unit: np.ndarray

    @classmethod
    def join(cls, parts: Sequence[PadElements]) -> PadElements:
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                     ("plate", "plate_dofs", "sleeper_dofs", "unit")))

    def entries(self) -> tuple[Coo, np.ndarray]:
        """(lower-triangle entries per unit modulus, plate of each entry): plate to sleeper, or plate to
        the fixed frame on a fixed sleeper."""
        if np.all(self.sleeper_dofs < 0):
            dofs, mats = self.plate_dofs, self.unit
        else:
            dofs = np.concatenate([self.plate_dofs, self.sleeper_dofs], axis=1)
            mats = np.block([[self.unit, -self.unit], [-self.unit, self.unit]])
        full = element_entries(dofs, mats)
        keep = full.rows >= full.cols
        plate = np.repeat(self.plate, dofs.shape[1] ** 2)
        return Coo(full.rows[keep], full.cols[keep], full.values[keep]), plate[keep]


@dataclass(frozen=True, eq=False)
class SleeperChain:
    """One sleeper with its plates as a chain of beams in y, tied to the rails by its rail pads only."""

    sleeper: int  # sleeper number
    y_nodes: np.ndarray  # m, node positions along the sleeper
    dofs: ChainDofs
    fixed: Coo  # lower triangle, design-independent: beams, ballast, rail pads on the chain side (N/m ...)
    pad: Coo  # lower triangle of the plate pads per unit modulus
    pad_plate: np.ndarray  # plate of each pad entry
    pads: PadElements
    seat_rows: np.ndarray  # local DOF under each rail seat (the plate's w there)
    seat_k: np.ndarray  # N/m, rail pad of each seat
    seat_dofs: np.ndarray  # rail-system DOF of the rail's w at each seat

    @property
    def n(self) -> int:
        return self.dofs.n

    @property
    def bandwidth(self) -> int:
        return int(max((self.fixed.rows - self.fixed.cols).max(initial=0),
                       (self.pad.rows - self.pad.cols).max(initial=0)))


def number_chain_dofs(y: np.ndarray, fixed: bool, plate_ids: Sequence[int], plates: Sequence[Plate]) -> ChainDofs:
    """Number the chain's DOFs node by node (see ChainDofs)."""
    sleeper_dof = np.full(len(y), -1)
    plate_dof = {j: np.full(len(y), -1) for j in plate_ids}
    n = 0
    kinds, owner, ypos = [], [], []
    for a, ya in enumerate(y):
        if not fixed:
            sleeper_dof[a] = n
            n += 2
            kinds += [DOF_SLEEPER_W, DOF_SLEEPER_PSI]
            owner += [-1, -1]
            ypos += [ya, ya]
        for j, p in zip(plate_ids, plates):
            if p.y_min - INSIDE <= ya <= p.y_max + INSIDE:
                plate_dof[j][a] = n
                n += 2
                kinds += [DOF_PLATE_W, DOF_PLATE_PSI]
                owner += [j, j]
                ypos += [ya, ya]
    return ChainDofs(sleeper_dof, plate_dof, np.array(kinds, np.int64), np.array(owner, np.int64), np.array(ypos))


def plate_pad_elements(j: int, y: np.ndarray, dofs: ChainDofs) -> PadElements:
    """The pad elements under plate j between its consecutive nodes."""
    nodes = np.nonzero(dofs.plate_dof[j] >= 0)[0]
    dp = beam_element_dofs(dofs.plate_dof[j][nodes])
    below = dofs.sleeper_dof[nodes]
    ds = beam_element_dofs(below) if np.all(below >= 0) else np.full(dp.shape, -1)
    return PadElements(np.full(len(dp), j), dp, ds, winkler_foundation(1.0, np.diff(y[nodes])))


def chain_seats(layout: Layout, s: Sleeper, plate_ids: Sequence[int]) -> list[tuple[int, str, float, float, bool]]:
    """The rail seats on sleeper s in chain order: (plate, rail name, rail pad N/m, y m, fastened)."""
    out = []
    for j in plate_ids:
        for name, krp in zip(layout.plates[j].rails, layout.plates[j].rail_pads):
            r = layout.rail(name)
            at = r.seat_sleepers.index(s.number)
            out.append((j, name, krp, r.seat_y[at], r.seat_fastened[at]))
    return out


def build_chain(layout: Layout, s: Sleeper, plate_ids: Sequence[int], w_dof_at: Callable[[str, float], int],
                plate_element: float, sleeper_element: float, row_diag: Sequence[float] | None = None) -> SleeperChain:
    """The chain of sleeper s and its plates: fine elements under plates, coarser on the bare sleeper. Each seat
    puts row_diag (N/m; default its rail pad) on its plate row: the seat's term there."""
    plates = [layout.plates[j] for j in plate_ids]
    seats = [seat[:4] for seat in chain_seats(layout, s, plate_ids)]
    row_diag = [krp for _, _, krp, _ in seats] if row_diag is None else list(row_diag)
    y = sleeper_stations(s, plates, [ya for *_, ya in seats], plate_element, sleeper_element)
    dofs = number_chain_dofs(y, s.fixed, plate_ids, plates)
    fixed = []
    if not s.fixed:
        ssec = layout.sleeper_sections[s.section]
        le = np.diff(y)
        ke = timoshenko_beam(ssec.bending_stiffness, ssec.shear_stiffness, le) + winkler_foundation(
            s.ballast_modulus, le)
        fixed.append(element_entries(beam_element_dofs(dofs.sleeper_dof), ke).lower())
    seat_rows = []
    for j, p in zip(plate_ids, plates):
        psec = layout.plate_sections[p.section]
        nodes = np.nonzero(dofs.plate_dof[j] >= 0)[0]
        kb = timoshenko_beam(psec.bending_stiffness, psec.shear_stiffness, np.diff(y[nodes]))
        fixed.append(element_entries(beam_element_dofs(dofs.plate_dof[j][nodes]), kb).lower())
        for (_, _, _, ya), diag in ((seat, d) for seat, d in zip(seats, row_diag) if seat[0] == j):
            row = dofs.plate_dof[j][int(np.argmin(np.abs(y - ya)))]
            fixed.append(Coo(np.array([row]), np.array([row]), np.array([diag])))
            seat_rows.append(row)
    pads = PadElements.join([plate_pad_elements(j, y, dofs) for j in plate_ids])
    pad, pad_plate = pads.entries()
    return SleeperChain(s.number, y, dofs, Coo.join(fixed), pad, pad_plate, pads, np.array(seat_rows, np.int64),
                        np.array([krp for _, _, krp, _ in seats], float),
                        np.array([w_dof_at(name, s.x) for _, name, _, _ in seats], np.int64))


# ---- the model ------------------------------------------------------------------------------------------
class ReducedModel:
    """Built once per layout; `compliance(k)` and `compliance_gradient(k)` per design."""

    def __init__(self, layout: Layout, output_spacing: float = OUTPUT_SPACING,
                 plate_element: float = PLATE_ELEMENT, sleeper_element: float = SLEEPER_ELEMENT,
                 gradient_window: float = GRADIENT_WINDOW):
        self.layout = layout
        self.gradient_window = gradient_window
        self.n_plates = len(layout.plates)
        self.k0 = np.array([p.pad_modulus for p in layout.plates])
        self.grid = rail_grid(layout, output_spacing)
        numbering = number_rail_dofs(layout, self.grid)
        self.node_pos, self.dof_w, self.n_rail_dof = numbering.node_pos, numbering.dof_w, numbering.n_dof
        self.outputs = self._outputs()
        self._rail_entries = rail_entries(layout, self.grid, numbering, self.w_dof_at)
        plates_on: dict[int, list[int]] = {}
        for j, p in enumerate(layout.plates):
            plates_on.setdefault(p.sleeper, []).append(j)
        carrying = [s for s in layout.sleepers if s.number in plates_on]
        self.seats = self._seat_couplings(numbering, carrying, plates_on)
        per_chain = np.cumsum([0] + [len(chain_seats(layout, s, plates_on[s.number])) for s in carrying])
        self.chains = tuple(build_chain(layout, s, plates_on[s.number], self.w_dof_at, plate_element,
                                        sleeper_element, self.seats.diag[a:b])
                            for s, a, b in zip(carrying, per_chain[:-1], per_chain[1:]))
        self._chain_band_maps()
        self._couplings()
        self._rail_band()
        self._check_supported()

    def _seat_couplings(self, numbering: RailDofs, carrying: Sequence[Sleeper], plates_on) -> SeatCouplings:
        """Every seat in chain order (sleeper by sleeper, plate by plate) as SeatCouplings (padopt.fe.seats)."""
        L = self.layout
        index = {r.name: i for i, r in enumerate(L.rails)}
        seats = [(index[name], s.x, krp, L.seat_length(fastened), self.w_dof_at(name, s.x))
                 for s in carrying for _, name, krp, _, fastened in chain_seats(L, s, plates_on[s.number])]
        bending, shear = rail_element_properties(L, self.grid, numbering)
        return seat_couplings(L, [self.grid[ks] for ks in self.node_pos], self.dof_w, bending, shear, seats)

    @property
    def distributed(self) -> bool:
        """True if some seat is distributed (its plate row is then a DOF of the rail band)."""
        return not self.seats.point

    def _outputs(self) -> Outputs:
        """Every rail node's w (a shared joint node is reported on both rails)."""
        return Outputs(np.concatenate([np.full(len(ks), i) for i, ks in enumerate(self.node_pos)]),
                       np.concatenate([self.grid[ks] for ks in self.node_pos]), np.concatenate(self.dof_w),
                       tuple(r.name for r in self.layout.rails))

    def w_dof_at(self, rail_name: str, x: float) -> int:
        i = [r.name for r in self.layout.rails].index(rail_name)
        ks = self.node_pos[i]
        j = np.nonzero(np.abs(self.grid[ks] - x) < 1e-6)[0]
        if len(j) == 0:
            raise InputError(f"no node of rail '{rail_name}' at x = {x:.3f} m", source=self.layout.source)
        return int(self.dof_w[i][j[0]])

    def _chain_band_maps(self) -> None:
        """The chains side by side as one block-diagonal band (padopt.fe.banded storage): its fixed part
        and the sparse map from the pad moduli to its entries."""
        width = max(c.bandwidth for c in self.chains) + 1
        self.chain_starts = np.concatenate([[0], np.cumsum([c.n for c in self.chains])]).astype(np.int64)
        self.chain_width = width
        base = np.zeros(self.chain_starts[-1] * width)
        prow, pcol, pval = [], [], []
        for start, c in zip(self.chain_starts, self.chains):
            np.add.at(base, (start + c.fixed.cols) * width + c.fixed.rows - c.fixed.cols, c.fixed.values)
            prow.append((start + c.pad.cols) * width + c.pad.rows - c.pad.cols)
            pcol.append(c.pad_plate)
            pval.append(c.pad.values)
        self.chain_base = base
        self.pad_map = sp.csr_matrix((np.concatenate(pval), (np.concatenate(prow), np.concatenate(pcol))),
                                     shape=(len(base), self.n_plates))
        pads = PadElements.join([c.pads for c in self.chains])
        self.pe_chain = np.repeat(np.arange(len(self.chains)), [len(c.pads.plate) for c in self.chains])
        self.pe_plate, self.pe_plate_dofs = pads.plate.astype(np.int64), pads.plate_dofs.astype(np.int64)
        self.pe_sleeper_dofs, self.pe_matrix = pads.sleeper_dofs.astype(np.int64), pads.unit

    def _couplings(self) -> None:
        """The chains' couplings, sorted by chain. Point pads: A[seat_dof, seat_row] = -k on the rail's w (the
        band numbering is the rail numbering). Distributed seats: seat_dof is the seat's own band DOF, the
        plate row itself (band_numbering); band_of maps rail DOFs to band DOFs."""
        self.seat_ptr = np.concatenate([[0], np.cumsum([len(c.seat_k) for c in self.chains])]).astype(np.int64)
        self.seat_row = np.concatenate([start + c.seat_rows for start, c in zip(self.chain_starts, self.chains)])
        self.seat_k = np.concatenate([c.seat_k for c in self.chains])
        anchors = np.concatenate([c.seat_dofs for c in self.chains])
        if self.distributed:
            for c in self.chains:  # each row becomes one band DOF: two seats on one plate node would be one DOF
                if len(np.unique(c.seat_rows)) < len(c.seat_rows):
                    raise InputError(f"sleeper {c.sleeper}: two rails stand on the same plate node",
                                     source=self.layout.source)
            self.band_of, self.seat_dof, self.n_band = band_numbering(self.n_rail_dof, anchors)
        else:
            self.band_of, self.seat_dof, self.n_band = np.arange(self.n_rail_dof), anchors, self.n_rail_dof
        self.out_band = self.band_of[self.outputs.dof]

    def _band_entries(self) -> Coo:
        """Lower triangle of the design-independent band in band numbering: the rails and spacer blocks, and
        for distributed seats their rail-side terms and couplings (a point pad's go through `condense`)."""
        if not self.distributed:
            return self._rail_entries.lower()
        s, b = self.seats, self.band_of
        rail = Coo.join([self._rail_entries, s.rail])
        sd, rd = self.seat_dof[s.seat], b[s.dof]
        return Coo.join([Coo(b[rail.rows], b[rail.cols], rail.values).lower(),
                         Coo(np.maximum(sd, rd), np.minimum(sd, rd), s.value)])

    def _rail_band(self) -> None:
        """The band without the chains; its half-width also covers every chain's seat pairs."""
        lower = self._band_entries()
        seat_span = max(int(self.seat_dof[a:b].max() - self.seat_dof[a:b].min())
                        for a, b in zip(self.seat_ptr[:-1], self.seat_ptr[1:]))
        self.rail_p = int(max((lower.rows - lower.cols).max(), seat_span))
        self.rail_base = np.zeros((self.n_band, self.rail_p + 1))
        np.add.at(self.rail_base, (lower.cols, lower.rows - lower.cols), lower.values)

    def _check_supported(self) -> None:
        """Every rail node must be tied to a sleeper within the rail's own length or through a joint."""
        supported = np.zeros(self.n_rail_dof + 1, bool)
        supported[self.seats.dof] = True
        supported[np.concatenate([c.seat_dofs for c in self.chains])] = True
        for i, r in enumerate(self.layout.rails):
            if not supported[self.dof_w[i]].any():
                raise InputError(f"rail '{r.name}' rests on no plate: the model would be singular",
                                 source=self.layout.source, entry=f"rails[{i}]")

    def seat_entries(self, offsets: np.ndarray, keep: np.ndarray | None = None, pad_part: bool = False) -> Coo:
        """The seats' stiffness (both triangles) in assemble_sparse's numbering, the chains starting at
        offsets (info["slice_offset"]); only the seats where keep (bool per seat, chain order) if given;
        pad_part: the pads' own share of it (what a damping proportional to the rail pads acts on; the
        whole stiffness on a point pad)."""
        rows = np.concatenate([off + c.seat_rows for off, c in zip(offsets, self.chains)])
        return self.seats.entries(rows, keep, pad_part)

    def assemble_sparse(self, k=None):
        """The uncondensed stiffness matrix (csr, N/m and N m/rad) for pad moduli k, with DOF metadata:
        rail DOFs first (the rail numbering, dof_w), then each sleeper chain's DOFs in turn.

        Returns (K, info) with info a dict of arrays over DOFs: kind (DOF_* constants), x (m), y (m; rail
        DOFs: the rail's y at x), sleeper (number, -1 for rail DOFs), plate (index, -1 if none), rail
        (index, -1 if none); and `slice_offset` (first DOF of each chain). The dynamics builds on it."""
        k = self.k0 if k is None else self._design(k)
        parts = [self._rail_entries]
        offsets = self.n_rail_dof + self.chain_starts[:-1]
        for n, c in zip(offsets, self.chains):
            rows = c.seat_rows + n
            parts += [c.fixed.mirrored().shifted(n), c.pad.scaled(k[c.pad_plate]).mirrored().shifted(n)]
            if not self.distributed:
                parts.append(Coo(np.concatenate([rows, c.seat_dofs, c.seat_dofs]),
                                 np.concatenate([c.seat_dofs, rows, c.seat_dofs]),
                                 np.concatenate([-c.seat_k, -c.seat_k, c.seat_k])))
        if self.distributed:  # the rows' own terms are in the chains' fixed part
            s = self.seats
            rows = np.concatenate([off + c.seat_rows for off, c in zip(offsets, self.chains)])[s.seat]
            parts += [s.rail, Coo(np.concatenate([rows, s.dof]), np.concatenate([s.dof, rows]),
                                  np.concatenate([s.value, s.value]))]
        info = self._dof_info()
        info["slice_offset"] = offsets
        return Coo.join(parts).csr(len(info["kind"])), info

    def _dof_info(self) -> dict[str, np.ndarray]:
        """Per DOF of assemble_sparse: kind, x (m), y (m), sleeper, plate and rail (see there)."""
        n = self.n_rail_dof
        x, y, rail = np.zeros(n), np.zeros(n), np.full(n, -1)
        sx = self.layout.sleeper_x
        for i, ks in enumerate(self.node_pos):
            d = self.dof_w[i]
            x[d] = x[d + 1] = self.grid[ks]
            y[d] = y[d + 1] = self.layout.rails[i].y_at(self.grid[ks], sx)
            rail[d] = rail[d + 1] = i
        cs = self.chains
        return {"kind": np.concatenate([np.tile([DOF_RAIL_W, DOF_RAIL_THETA], n // 2)] + [c.dofs.kind for c in cs]),
                "x": np.concatenate([x] + [np.full(c.n, sx[c.sleeper]) for c in cs]),
                "y": np.concatenate([y] + [c.dofs.y for c in cs]),
                "sleeper": np.concatenate([np.full(n, -1)] + [np.full(c.n, c.sleeper) for c in cs]),
                "plate": np.concatenate([np.full(n, -1)] + [c.dofs.plate_of for c in cs]),
                "rail": np.concatenate([rail] + [np.full(c.n, -1) for c in cs])}

    # ---- per design --------------------------------------------------------------------------------
    def _design(self, k) -> np.ndarray:
        k = np.asarray(k, float)
        if k.shape != (self.n_plates,):
            raise ValueError(f"design vector must have {self.n_plates} entries (one pad modulus per plate)")
        if not np.all(k > 0):
            raise ValueError("pad moduli must be > 0")
        return k

    def _chain_band(self, k) -> np.ndarray:
        """The chains' band (unfactored) for pad moduli k (N/m per m)."""
        chains = self.pad_map @ self._design(k)  # + chain_base, in place: one chain band in memory, not two
        chains += self.chain_base
        return chains.reshape(-1, self.chain_width)

    def _singular_chain(self, e: SingularChain) -> InputError:
        return InputError(f"sleeper {self.chains[e.chain].sleeper}: its plates and sleeper are not "
                          "restrained (singular support)", source=self.layout.source)

    def _factor_rail(self, rail: np.ndarray) -> np.ndarray:
        """LDL^T of the condensed rail band in place; InputError where it is singular."""
        self._raise_if_singular(ldl_banded(rail))
        return rail

    def _raise_if_singular(self, info: int) -> None:
        """InputError for ldl_banded's result `info` < 0 (a pivot that is not positive)."""
        if info < 0:
            d = -1 - info
            raise InputError(f"the track is not supported near x = {self._dof_x(d):.3f} m: the stiffness "
                             "matrix is singular there", source=self.layout.source)

    def factor(self, k) -> Condensation:
        """Condense every sleeper and factor the rail band for pad moduli k (N/m per m): the Condensation
        with `rail` the LDL^T factor of the condensed rail band (band numbering)."""
        chains = self._chain_band(k)
        try:
            if self.distributed:
                cond = condense_onto_rows(chains, self.chain_starts, self.seat_ptr, self.seat_row, self.seat_dof,
                                          self.rail_base.copy())
            else:
                cond = condense(chains, self.chain_starts, self.seat_ptr, self.seat_row, self.seat_dof,
                                -self.seat_k, self.rail_base.copy(), self.seat_k)
        except SingularChain as e:
            raise self._singular_chain(e) from None
        self._factor_rail(cond.rail)
        return cond

    def _dof_x(self, dof: int) -> float:
        """x (m) of the output nearest to band DOF `dof`."""
        return float(self.outputs.x[np.argmin(np.abs(self.out_band - dof))])

    def _row_condensation(self) -> RowCondensation:
        """This thread's RowCondensation (it remembers the last call's chains)."""
        local = self.__dict__.setdefault("_threads", threading.local())
        rows = getattr(local, "rows", None)
        # a copy of the model (padopt.fe.support's views) with another chain band must not read this memory
        if rows is None or rows.chain_base is not self.chain_base or rows.pad_map is not self.pad_map:
            local.rows = RowCondensation(self.chain_starts, self.seat_ptr, self.seat_row, self.seat_dof,
                                         self.chain_width, self.pad_map, self.chain_base)
        return local.rows

    def compliance(self, k) -> np.ndarray:
        """Compliance 1/K (m/N) at every output point for pad moduli k. With distributed seats the chains
        whose band did not change since this thread's last call are not condensed again
        (padopt.fe.condense.RowCondensation): the same numbers bit for bit, about half the time in a
        local search."""
        if not self.distributed:
            return selected_inverse(self.factor(k).rail, self.rail_p)[self.out_band, 0]
        try:
            rail, info = self._row_condensation().factored_rail(self._design(k), self.rail_base)
        except SingularChain as e:
            raise self._singular_chain(e) from None
        self._raise_if_singular(info)
        return selected_inverse(rail, self.rail_p)[self.out_band, 0]

    def window_dofs(self) -> int:
        """Band half-width (DOFs) that covers GRADIENT_WINDOW metres of track everywhere (computed once)."""
        if getattr(self, "_window_dofs", None) is None:
            self._window_dofs = self._window_reach()
        return self._window_dofs

    def _window_reach(self) -> int:
        """The largest number of band DOFs from an output to the last output within gradient_window (m)
        ahead of it, and at least the band's half-width."""
        o = self.outputs
        order = np.argsort(self.out_band)
        x, d = o.x[order], self.out_band[order]
        far = np.searchsorted(x, x + self.gradient_window, side="right") - 1
        reach = d[np.clip(far, 0, len(d) - 1)] - d + 2
        return int(max(reach.max(), self.rail_p))

    def gradient_pattern(self, outputs=None, plates=None, classes=None) -> GradientPattern:
        """Where dc/dk is not zero for the outputs `outputs` (indices into `self.outputs`, default all; rows
        in this order): per plate, the outputs within the gradient window of its seats
        (padopt.fe.sparse_gradient). Columns: the plates where `plates` (bool per plate, default all; the
        others stay empty), or, with `classes` (plates x classes matrix), the classes (then the gradient is
        dense, (dc/dk) @ classes accumulated in the kernel). Depends on the numbering only: build once, use
        for every design."""
        out = np.arange(len(self.out_band)) if outputs is None else np.asarray(outputs, np.int64)
        return gradient_pattern(self.out_band[out], self.window_dofs(), self.seat_ptr, self.seat_dof,
                                self.pe_chain, self.pe_plate, self.n_plates, plates, classes)

    def compliance_gradient_sparse(self, k, pattern: GradientPattern):
        """(compliance c (n_out,) at every output (m/N), dc/dk at the pattern's outputs and columns (m^2/N):
        a scipy.sparse CSR matrix n_rows x n_plates for a plate pattern, a dense n_rows x n_classes array for
        a class pattern) by the adjoint within the gradient window, in memory linear in the track length:
        the window band of K^-1 is streamed (padopt.fe.sparse_gradient), never held whole. Sets
        `gradient_truncation`, the certificate of the window (the largest dropped term's relative size: the
        squared influence at the window's edge relative to the local compliances)."""
        cond = self.factor(k)
        rail = cond.rail
        Q = column_matrices(cond.X, self.seat_ptr, (self.pe_plate_dofs, self.pe_sleeper_dofs, self.pe_matrix),
                            pattern)
        del cond  # the chains' factor and X are not needed any more: freed before the gradient's values
        diag, data, self.gradient_truncation = stream_gradient(rail, self.window_dofs(), self.seat_ptr,
                                                               self.seat_dof, Q, pattern)
        return diag[self.out_band], pattern.result(data)

    def compliance_gradient(self, k):
        """(compliance c (n_out,), dc/dk (n_out, n_plates) dense) by the adjoint, within the gradient window
        (the dense form of compliance_gradient_sparse at every output)."""
        c, dc = self.compliance_gradient_sparse(k, self.gradient_pattern())
        return c, dc.toarray()

    def compliance_gradient_reference(self, k):
        """(c, dense dc/dk (n_out, n_plates), truncation certificate): the previous algorithm, kept as the
        yardstick of compliance_gradient_sparse (tests, benchmarks/bench_scale.py). It holds the whole window
        band of K^-1 (n_band x (w + 1) doubles, 35 MB on cn18) and the dense matrix."""
        cond = self.factor(k)
        w = self.window_dofs()
        zt = selected_inverse(cond.rail, w)
        n = self.n_band
        edge = np.abs(zt[: n - w + 1, w - 1]) / np.sqrt(zt[: n - w + 1, 0] * zt[w - 1:, 0])
        grad = np.zeros((len(self.out_band), self.n_plates))
        out_order = np.argsort(self.out_band)
        _dense_gradient(zt, cond.X, self.seat_ptr, self.seat_dof, self.pe_chain, self.pe_plate, self.pe_plate_dofs,
                        self.pe_sleeper_dofs, self.pe_matrix, self.out_band[out_order], out_order, w, grad)
        return zt[self.out_band, 0], grad, float(edge.max() ** 2) if edge.size else 0.0


@njit(cache=True)
def _dense_gradient(zt, X, seat_ptr, seat_dof, pe_chain, pe_plate, pe_pd, pe_sd, pe_m, out_dofs_sorted, out_order,
                    w, grad):
    """grad[i, j] = dc_i/dk_j = -u_seat^T Q_j u_seat with Q_j = sum over plate j's pad elements of
    r^T M r, r = relative displacement (plate - sleeper) per unit seat displacement (X: the condensation's
    columns, one per seat), u from the whole window band zt (the previous algorithm, see
    compliance_gradient_reference)."""
    n_pe = pe_chain.shape[0]
    e = 0
    while e < n_pe:
        s = pe_chain[e]
        j = pe_plate[e]
        c0 = seat_ptr[s]
        m = seat_ptr[s + 1] - c0
        Q = np.zeros((m, m))
        while e < n_pe and pe_plate[e] == j:
            r = np.zeros((4, m))
            for q in range(4):
                for a in range(m):
                    v = X[c0 + a, pe_pd[e, q]]
                    if pe_sd[e, q] >= 0:
                        v -= X[c0 + a, pe_sd[e, q]]
                    r[q, a] = v
            Q += r.T @ pe_m[e] @ r
            e += 1
        lo = seat_dof[c0]
        hi = seat_dof[c0]
        for a in range(m):
            lo = min(lo, seat_dof[c0 + a])
            hi = max(hi, seat_dof[c0 + a])
        start = np.searchsorted(out_dofs_sorted, hi - w)
        stop = np.searchsorted(out_dofs_sorted, lo + w, side="right")
        u = np.zeros(m)
        for t in range(start, stop):
            di = out_dofs_sorted[t]
            for a in range(m):
                da = seat_dof[c0 + a]
                if da >= di:
                    u[a] = zt[di, da - di]
                else:
                    u[a] = zt[da, di - da]
            g = 0.0
            for a in range(m):
                for b in range(m):
                    g += u[a] * Q[a, b] * u[b]
            grad[out_order[t], j] -= g
