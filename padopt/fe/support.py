"""Fast variation of the support (issue 17): a reduced model on another ballast field or sleeper stiffness
without a rebuild.

The ballast modulus and the sleepers' Young's modulus enter the model only through the sleepers' own beam
elements (Timoshenko beam + Winkler ballast, `build_chain`), whose lower-triangle entries are the first
entries of each chain's fixed part and the only entries at their positions of the chains' band (pads,
plates and seats never touch two sleeper DOFs; checked once per model). So the band of the chains is split as

    chain_base = (everything else) + (sleeper entries of b, E),

and a new support recomputes only the sleeper elements' matrices (one vectorised call over every element of
every sleeper) and re-accumulates them at their positions, in the order the build used. Mesh, numbering,
rail band, pad map and seat couplings are shared; the condensation and factorisation run per design as
always. The result is the rebuilt model's band bit for bit (the same IEEE operations in the same order), so
stiffness and adjoint gradients equal a full rebuild exactly.

Units: ballast moduli in N/m per m of sleeper length, Young's modulus factors dimensionless, stiffness in
N/m, N and N m/rad, lengths in m.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import numpy as np

from padopt.errors import InputError
from padopt.fe.assembly import Coo, beam_element_dofs, element_entries
from padopt.fe.elements import timoshenko_beam, winkler_foundation
from padopt.layout.model import Layout
from padopt.layout.ranges import LAYOUT

SOURCE = "Evaluator.with_support"


@dataclass(frozen=True, eq=False)
class SleeperElements:
    """The sleepers' beam elements in a model's chain band: per chain (model order) the layout index of its
    sleeper and the range chain_ptr[c]..chain_ptr[c + 1] of its entries (the first entries of its fixed part;
    none on a fixed sleeper); per element the sleeper (layout index) and the length (m); `keep` selects the
    lower triangle of the (element, 4, 4) matrices, `band_index` the flat chain-band position of each entry,
    `band_zero` those positions once each."""

    chain_sleeper: np.ndarray
    chain_ptr: np.ndarray
    element_sleeper: np.ndarray
    length: np.ndarray
    keep: np.ndarray
    band_index: np.ndarray
    band_zero: np.ndarray


def sleeper_elements(model) -> SleeperElements:
    """The SleeperElements of a padopt.fe.reduced.ReducedModel (once per model; its views share them).
    Raises RuntimeError if the chains are not laid out as this module assumes."""
    index = {s.number: i for i, s in enumerate(model.layout.sleepers)}
    dofs, length, owner, counts = [np.zeros((0, 4), np.int64)], [np.zeros(0)], [np.zeros(0, np.int64)], []
    for start, c in zip(model.chain_starts, model.chains):
        d = c.dofs.sleeper_dof
        n = len(d) - 1 if len(d) and d[0] >= 0 else 0
        if n > 0:
            dofs.append(beam_element_dofs(d) + start)
            length.append(np.diff(c.y_nodes))
            owner.append(np.full(n, index[c.sleeper], np.int64))
        counts.append(n)
    dofs = np.concatenate(dofs)
    entries = element_entries(dofs, np.zeros((len(dofs), 4, 4))) if len(dofs) else Coo.join([])
    keep = entries.rows >= entries.cols
    rows, cols = entries.rows[keep], entries.cols[keep]
    kept = np.concatenate([[0], np.cumsum(keep.reshape(-1, 16).sum(axis=1))])  # entries before each element
    ptr = kept[np.concatenate([[0], np.cumsum(counts)])].astype(np.int64)
    band_index = cols * model.chain_width + rows - cols
    elements = SleeperElements(np.array([index[c.sleeper] for c in model.chains], np.int64), ptr,
                               np.concatenate(owner), np.concatenate(length), keep, band_index,
                               np.unique(band_index))
    _check_entry_layout(model, elements, rows, cols)
    return elements


def _check_entry_layout(model, elements: SleeperElements, rows: np.ndarray, cols: np.ndarray) -> None:
    """The sleeper entries must open every chain's fixed part, and no other fixed entry may share a band
    position with them (else re-accumulating them would not reproduce the build)."""
    p, w = elements.chain_ptr, model.chain_width
    other = []
    for i, (start, c) in enumerate(zip(model.chain_starts, model.chains)):
        n = p[i + 1] - p[i]
        if not (np.array_equal(c.fixed.rows[:n] + start, rows[p[i]:p[i + 1]])
                and np.array_equal(c.fixed.cols[:n] + start, cols[p[i]:p[i + 1]])):
            raise RuntimeError(f"sleeper {c.sleeper}: the chain's fixed part does not open with its beam")
        r, k = c.fixed.rows[n:] + start, c.fixed.cols[n:] + start
        other.append(k * w + r - k)
    if np.isin(np.concatenate(other + [np.zeros(0, np.int64)]), elements.band_zero).any():
        raise RuntimeError("a plate or seat entry shares a band position with a sleeper element")


# ---- input checks -------------------------------------------------------------------------------------
def check_ballast_moduli(values, layout: Layout, source: str = SOURCE) -> np.ndarray:
    """One ballast modulus per sleeper (N/m per m of sleeper length, layout order) as a float array: finite,
    >= 0 (0: a hanging sleeper) and at most the layout range's upper bound; else InputError naming
    ballast_moduli[i] and the sleeper."""
    v = np.asarray(values, dtype=float)
    n = len(layout.sleepers)
    if v.shape != (n,):
        raise InputError(f"must have one value per sleeper ({n}), got shape {v.shape}", source=source,
                         entry="ballast_moduli")
    r = LAYOUT["sleepers[].ballast_modulus"]
    upper = r.upper * r.factor
    bad = ~(np.isfinite(v) & (v >= 0) & (v <= upper))
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"sleeper {layout.sleepers[i].number}: must be finite, >= 0 (0: hanging) and <= "
                         f"{upper:g} N/m per m of sleeper length (SI; 107 (kN/mm)/m is 1.07e8), got {v[i]!r}",
                         source=source, entry=f"ballast_moduli[{i}]")
    return v


def check_young_factors(values, layout: Layout, source: str = SOURCE) -> float | np.ndarray:
    """A factor on the sleepers' Young's modulus: one number for every sleeper section, or one per sleeper
    (layout order); finite and > 0, else InputError naming young_factors[i] and the sleeper."""
    v = np.asarray(values, dtype=float)
    n = len(layout.sleepers)
    if v.shape not in ((), (n,)):
        raise InputError(f"must be one number or one per sleeper ({n}), got shape {v.shape}", source=source,
                         entry="young_factors")
    bad = ~(np.isfinite(v) & (v > 0))
    if bad.any():
        if v.ndim == 0:
            raise InputError(f"must be finite and > 0, got {float(v)!r}", source=source,
                             entry="young_factors")
        i = int(np.argmax(bad))
        raise InputError(f"sleeper {layout.sleepers[i].number}: must be finite and > 0, got {v[i]!r}",
                         source=source, entry=f"young_factors[{i}]")
    return float(v) if v.ndim == 0 else v


# ---- the layout on a support --------------------------------------------------------------------------
def support_layout(layout: Layout, ballast_moduli: np.ndarray | None = None,
                   young_factors: float | np.ndarray | None = None) -> Layout:
    """`layout` with every sleeper's ballast modulus replaced (N/m per m; None: kept) and the sleepers'
    Young's modulus times young_factors (None: kept). One number scales every sleeper section; one per
    sleeper scales a section where all its sleepers share one factor, else gives each sleeper whose factor
    is not 1 its own section `<section>_sleeper_<number>`. Inputs as checked by check_ballast_moduli and
    check_young_factors."""
    sleepers, sections = layout.sleepers, layout.sleeper_sections
    if young_factors is not None and np.ndim(young_factors) == 0:
        f = float(young_factors)
        sections = {n: replace(s, young_modulus=s.young_modulus * f) for n, s in sections.items()}
    elif young_factors is not None:
        sleepers, sections = _per_sleeper_sections(layout, np.asarray(young_factors, float))
    if ballast_moduli is not None:
        sleepers = tuple(replace(s, ballast_modulus=float(b))
                         for s, b in zip(sleepers, ballast_moduli, strict=True))
    return replace(layout, sleepers=sleepers, sleeper_sections=sections)


def _per_sleeper_sections(layout: Layout, factors: np.ndarray) -> tuple[tuple, dict]:
    """(sleepers, sleeper sections) for one Young's modulus factor per sleeper (see support_layout)."""
    names = np.array([s.section for s in layout.sleepers])
    sections = dict(layout.sleeper_sections)
    sleepers = list(layout.sleepers)
    for name in np.unique(names):
        on = np.nonzero(names == name)[0]
        base = layout.sleeper_sections[name]
        if np.all(factors[on] == factors[on[0]]):
            sections[name] = replace(base, young_modulus=base.young_modulus * float(factors[on[0]]))
            continue
        for i in on[factors[on] != 1.0]:
            s = sleepers[i]
            own = f"{name}_sleeper_{s.number}"
            sections[own] = replace(base, name=own, young_modulus=base.young_modulus * float(factors[i]))
            sleepers[i] = replace(s, section=own)
    return tuple(sleepers), sections


# ---- the model on a support ---------------------------------------------------------------------------
def sleeper_entries(elements: SleeperElements, layout: Layout) -> np.ndarray:
    """Lower-triangle entries (N/m, N, N m/rad) of every sleeper element on `layout`'s support: the Timoshenko
    beam of its section plus the Winkler matrix of its ballast modulus, as build_chain computes them."""
    sleepers, sections = layout.sleepers, layout.sleeper_sections
    beams = elements.chain_sleeper[np.diff(elements.chain_ptr) > 0]  # sleepers that are not fixed
    on = [(sections[sleepers[i].section], sleepers[i].ballast_modulus) for i in beams]
    props = np.array([(sec.bending_stiffness, sec.shear_stiffness, b) for sec, b in on]).reshape(-1, 3)
    per_sleeper = np.zeros((len(sleepers), 3))
    per_sleeper[beams] = props
    ei, ga, kb = per_sleeper[elements.element_sleeper].T
    L = elements.length
    ke = timoshenko_beam(ei, ga, L) + winkler_foundation(kb, L)
    return ke.reshape(-1)[elements.keep]


def supported_band(chain_base: np.ndarray, elements: SleeperElements, entries: np.ndarray) -> np.ndarray:
    """The chains' band (flat, padopt.fe.reduced storage) with the sleeper entries replaced: zeroed at their
    positions, then accumulated in build order."""
    band = chain_base.copy()
    band[elements.band_zero] = 0.0
    np.add.at(band, elements.band_index, entries)
    return band


def supported_chains(chains: tuple, elements: SleeperElements, entries: np.ndarray) -> tuple:
    """The SleeperChains with their fixed parts' sleeper entries replaced (what assemble_sparse reads)."""
    p = elements.chain_ptr
    out = []
    for i, c in enumerate(chains):
        a, b = p[i], p[i + 1]
        if a == b:
            out.append(c)
            continue
        values = np.concatenate([entries[a:b], c.fixed.values[b - a:]])
        out.append(replace(c, fixed=Coo(c.fixed.rows, c.fixed.cols, values)))
    return tuple(out)


def supported_model(model, layout: Layout, elements: SleeperElements):
    """A view of `model` (padopt.fe.reduced.ReducedModel) on `layout`, the model's layout with another support
    (support_layout): everything shared but the layout, the chains' band and the chains' fixed parts."""
    entries = sleeper_entries(elements, layout)
    view = copy.copy(model)
    view.__dict__.pop("_threads", None)  # the compliance's memory of its last call is the model's own
    view.layout = layout
    view.chain_base = supported_band(model.chain_base, elements, entries)
    view.chains = supported_chains(model.chains, elements, entries)
    return view
