"""The exact segmentation (padopt.optimise.segment): class runs and default stretches per sleeper sequence,
the allocation of the class budget over sequences, and the manufacturing grid.

Symbols: t target modulus per sleeper, w its weight, d its default modulus, k the number of class runs.
Reference numbers come from direct enumeration of every labelling (itertools) and direct weighted sums
(np.average), independent of the prefix-sum / DP code under test. Costs agree to rtol 1e-9 plus 1e-9 of
the sequence's total weighted squared deviation (the prefix sums' round-off is ~1e-14 of it).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from padopt.optimise.segment import (
    SegmentationError,
    allocate_with_default,
    segment_costs,
    segment_with_default,
    snap_to_grid,
)


# ---- independent references -------------------------------------------------------------------------
def direct_cost(t, w, i, j):
    m = np.average(t[i:j], weights=w[i:j])
    return float(np.sum(w[i:j] * (t[i:j] - m) ** 2))


def labellings(n):
    """Every split of n sleepers into contiguous pieces, each labelled class (True) or default (False)."""
    for cuts in itertools.product([0, 1], repeat=n - 1):
        bounds = [0] + [i + 1 for i, c in enumerate(cuts) if c] + [n]
        pieces = list(itertools.pairwise(bounds))
        for labels in itertools.product([False, True], repeat=len(pieces)):
            yield [(a, b, lab) for (a, b), lab in zip(pieces, labels)]


def labelling_cost(t, w, d, pieces):
    return sum(direct_cost(t, w, a, b) if lab else float(np.sum(w[a:b] * (t[a:b] - d[a:b]) ** 2))
               for a, b, lab in pieces)


def brute_force(t, w, d, k, min_run):
    """The least cost with exactly k class runs of >= min_run sleepers (inf if none)."""
    costs = [labelling_cost(t, w, d, p) for p in labellings(len(t))
             if sum(lab for *_, lab in p) == k and all(b - a >= min_run for a, b, lab in p if lab)]
    return min(costs, default=np.inf)


def energy(t, w, d):
    """Scale for absolute tolerances: the total squared deviation from the mean and from the default."""
    return direct_cost(t, w, 0, len(t)) + float(np.sum(w * (t - d) ** 2)) + 1e-11 * float(np.sum(w * t**2))


sequences = st.integers(1, 7).flatmap(lambda n: st.tuples(
    st.lists(st.floats(20.0, 200.0), min_size=n, max_size=n),
    st.lists(st.floats(0.1, 3.0), min_size=n, max_size=n),
    st.lists(st.floats(20.0, 200.0), min_size=n, max_size=n)))


def _arrays(data):
    return tuple(np.array(v, float) for v in data)


# ---- run costs ----------------------------------------------------------------------------------------
def test_segment_costs_match_direct_sums_for_all_pairs():
    rng = np.random.default_rng(0)
    t = rng.uniform(20, 200, 15)
    w = rng.uniform(0.2, 2.0, 15)
    sc = segment_costs(t, w)
    scale = direct_cost(t, w, 0, 15)
    for i in range(15):
        for j in range(i + 1, 16):
            assert float(sc.cost(i, j)) == pytest.approx(direct_cost(t, w, i, j), rel=1e-9, abs=1e-12 * scale)
            assert float(sc.mean(i, j)) == pytest.approx(np.average(t[i:j], weights=w[i:j]), rel=1e-12)


def test_the_cost_of_a_constant_run_is_exactly_zero_and_of_an_empty_run_infinite():
    t = np.array([120.0] * 5 + [40.0] * 4)
    sc = segment_costs(t, np.ones(9))
    assert float(sc.cost(0, 5)) == 0.0 and float(sc.cost(5, 9)) == 0.0
    assert float(sc.cost(0, 9)) > 0.0
    assert np.isinf(sc.cost(3, 3))


# ---- segmentation with a default ----------------------------------------------------------------------
@settings(max_examples=120, deadline=None)
@given(data=sequences, min_run=st.integers(1, 3), max_runs=st.integers(0, 3))
def test_the_dp_optimum_equals_brute_force_over_every_labelling(data, min_run, max_runs):
    t, w, d = _arrays(data)
    table = segment_with_default(t, w, d, max_runs, min_run)
    for k in range(max_runs + 1):
        expected = brute_force(t, w, d, k, min_run)
        if np.isinf(expected):
            assert np.isinf(table.costs[k])
        else:
            assert table.costs[k] == pytest.approx(expected, rel=1e-9, abs=1e-9 * energy(t, w, d))


@settings(max_examples=120, deadline=None)
@given(data=sequences, min_run=st.integers(1, 3), max_runs=st.integers(0, 3))
def test_the_pieces_tile_the_sequence_and_realise_the_optimum(data, min_run, max_runs):
    t, w, d = _arrays(data)
    table = segment_with_default(t, w, d, max_runs, min_run)
    for k in range(max_runs + 1):
        if np.isinf(table.costs[k]):
            continue
        pieces = table.pieces(k)
        assert pieces[0].start == 0 and pieces[-1].stop == len(t)
        assert all(a.stop == b.start for a, b in itertools.pairwise(pieces))
        runs = [p for p in pieces if p.value is not None]
        assert len(runs) == k and all(p.stop - p.start >= min_run for p in runs)
        for p in runs:
            assert p.value == pytest.approx(np.average(t[p.start:p.stop], weights=w[p.start:p.stop]), rel=1e-12)
        assert not any(a.value is None and b.value is None for a, b in itertools.pairwise(pieces))  # merged
        cost = labelling_cost(t, w, d, [(p.start, p.stop, p.value is not None) for p in pieces])
        assert cost == pytest.approx(table.costs[k], rel=1e-9, abs=1e-9 * energy(t, w, d))


def test_a_target_equal_to_the_default_needs_no_class_run():
    t = np.array([60.0, 60.0, 60.0, 60.0])
    table = segment_with_default(t, np.ones(4), t, 2, 2)
    assert table.costs[0] == 0.0
    assert [(p.start, p.stop, p.value) for p in table.pieces(0)] == [(0, 4, None)]


def test_a_step_away_from_the_default_is_recovered_exactly_by_one_class_run():
    t = np.array([50.0, 50.0, 50.0, 130.0, 130.0, 130.0, 130.0, 50.0])
    table = segment_with_default(t, np.linspace(0.5, 1.5, 8), 50.0, 2, 3)
    assert table.costs[1] == 0.0 and table.costs[0] > 0.0
    assert [(p.start, p.stop, p.value) for p in table.pieces(1)] == [(0, 3, None), (3, 7, 130.0), (7, 8, None)]


def test_a_run_shorter_than_min_run_is_not_allowed_even_where_it_would_fit():
    t = np.array([50.0, 50.0, 180.0, 180.0, 50.0, 50.0])  # a two-sleeper peak
    assert segment_with_default(t, np.ones(6), 50.0, 1, 1).costs[1] == 0.0
    table = segment_with_default(t, np.ones(6), 50.0, 1, 3)
    assert table.costs[1] > 0.0 and all(p.stop - p.start >= 3 for p in table.pieces(1) if p.value is not None)


def test_more_runs_than_the_sequence_holds_are_impossible_and_asking_for_them_raises():
    table = segment_with_default(np.arange(5.0), np.ones(5), 0.0, 3, 2)
    assert np.isfinite(table.costs[2]) and np.isinf(table.costs[3])  # 3 runs of 2 need 6 sleepers
    with pytest.raises(SegmentationError):
        table.pieces(3)


# ---- allocation ------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(seqs=st.lists(sequences, min_size=1, max_size=3), min_run=st.integers(1, 3), budget=st.integers(0, 6))
def test_the_allocation_equals_brute_force_over_run_counts(seqs, min_run, budget):
    tables = [segment_with_default(*_arrays(s), 3, min_run) for s in seqs]
    picks = allocate_with_default(tables, budget)
    assert len(picks) == len(tables) and sum(picks) <= budget
    best = min(sum(t.costs[k] for t, k in zip(tables, ks)) for ks in itertools.product(range(4), repeat=len(tables))
               if sum(ks) <= budget)
    got = sum(t.costs[k] for t, k in zip(tables, picks))
    assert got == pytest.approx(best, rel=1e-12, abs=1e-12)


def test_the_allocation_gives_the_runs_to_the_sequence_that_gains_most():
    flat = segment_with_default(np.full(6, 80.0), np.ones(6), 80.0, 2, 3)
    step = segment_with_default(np.r_[np.full(3, 40.0), np.full(3, 160.0)], np.ones(6), 80.0, 2, 3)
    assert allocate_with_default([flat, step], 2) == [0, 2]


def test_among_equal_costs_the_allocation_takes_the_fewest_runs():
    table = segment_with_default(np.full(6, 80.0), np.ones(6), 80.0, 2, 3)  # 0, 1 or 2 runs all cost 0
    assert allocate_with_default([table], 2) == [0]


# ---- the grid ----------------------------------------------------------------------------------------------
def test_snap_to_grid_rounds_to_the_nearest_grid_value_and_halves_up():
    np.testing.assert_array_equal(snap_to_grid([20.9, 21.0, 21.1, 22.0, 57.4, 99.99], 2.0, 20.0, 200.0),
                                  [20.0, 22.0, 22.0, 22.0, 58.0, 100.0])


def test_snap_to_grid_clips_to_the_bounds():
    np.testing.assert_array_equal(snap_to_grid([-5.0, 0.0, 10.0, 201.0, 1e4], 2.0, 20.0, 200.0),
                                  [20.0, 20.0, 20.0, 200.0, 200.0])


def test_snap_to_grid_top_value_is_the_largest_grid_point_not_above_hi():
    np.testing.assert_array_equal(snap_to_grid([9.9, 11.0], 2.0, 0.0, 9.0), [8.0, 8.0])


def test_snap_to_grid_rejects_a_bad_step():
    with pytest.raises(ValueError):
        snap_to_grid([1.0], 0.0, 0.0, 10.0)
