"""One-dimensional meshing of beams along their axis (pure functions, positions in m): key positions merged,
intervals cut into equal elements no longer than a given length. The reduced and the full model mesh
their rails and sleepers with these.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from padopt.layout.model import Plate, Sleeper

TOL = 1e-6  # m, two positions closer than this are the same node
INSIDE = 1e-9  # m, slack of the test whether an element's midpoint lies under a plate


def merge(points, tol: float = TOL) -> np.ndarray:
    """Sorted positions without those closer than tol to the position before them (near-duplicates)."""
    p = np.sort(np.asarray(points, float))
    return p[np.concatenate([[True], np.diff(p) > tol])] if len(p) else p


def subdivide(key: np.ndarray, max_len, lengths: np.ndarray | None = None) -> np.ndarray:
    """Stations: key[0], then each interval [a, b] = [key[i], key[i+1]] cut into n equal parts,
    a + (b - a) j / n for j = 1..n, with n the fewest parts no longer than max_len (scalar or one per
    interval) measured by lengths[i] (default b - a; e.g. the plan length of a curved rail)."""
    key = np.asarray(key, float)
    width = np.diff(key)
    lengths = width if lengths is None else lengths
    n = np.maximum(1, np.ceil(lengths / max_len - 1e-9).astype(np.int64))
    seg = np.repeat(np.arange(len(n)), n)
    j = np.arange(1, n.sum() + 1) - np.repeat(np.cumsum(n) - n, n)
    return np.concatenate([key[:1], key[:-1][seg] + width[seg] * j / n[seg]])


def sleeper_stations(sleeper: Sleeper, plates: Sequence[Plate], seat_y, plate_len: float,
                     sleeper_len: float) -> np.ndarray:
    """y (m) of a sleeper's nodes: its ends, the plate ends and the rail seats seat_y, spaced <= plate_len
    under plates and <= sleeper_len elsewhere. A plate's nodes are the sleeper nodes inside the plate."""
    key = merge([sleeper.y_min, sleeper.y_max, *(p.y_min for p in plates), *(p.y_max for p in plates), *seat_y])
    mid = 0.5 * (key[:-1] + key[1:])
    under = np.zeros(len(mid), bool)
    for p in plates:
        under |= (mid >= p.y_min - INSIDE) & (mid <= p.y_max + INSIDE)
    return subdivide(key, np.where(under, plate_len, sleeper_len))
