"""`assign`: the one-to-one choice, solved per connected group, with its shortcuts for single
pairs and stars held to the general solver (`linear_sum_assignment` per group)."""

from __future__ import annotations

import numpy as np
import pytest
from stella_bench.metrics.matching import _solved, assign, candidate_pairs, connected_groups
from stella_bench.metrics.sampling import GridSamples


def solved_per_group(a, b, weight, group, most_pairs):
    """The reference: every group, whatever its shape, through the assignment solver."""
    chosen = np.zeros(len(a), bool)
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        chosen[idx] = _solved(a[idx], b[idx], weight[idx], most_pairs)
    return chosen


def random_graph(rng, n_a, n_b, n_edges):
    """Distinct edges between n_a and n_b nodes, with weights from a few values (ties are common)."""
    pairs = np.unique(np.column_stack([rng.integers(0, n_a, n_edges), rng.integers(0, n_b, n_edges)]), axis=0)
    pairs = pairs[rng.permutation(len(pairs))]
    a, b = pairs[:, 0], pairs[:, 1]
    weight = rng.integers(-1, 4, len(a)).astype(float) * 0.5
    return a, b, weight, connected_groups(a, b, n_a, n_b)


@pytest.mark.parametrize("most_pairs", [True, False])
@pytest.mark.parametrize("density", [0.3, 1.0, 3.0])
def test_the_shortcuts_choose_what_the_solver_chooses(most_pairs, density):
    rng = np.random.default_rng(7)
    n_stars = 0
    for _ in range(200):
        n_a, n_b = rng.integers(1, 40, 2)
        a, b, weight, group = random_graph(rng, n_a, n_b, int(density * (n_a + n_b)))
        # Costs are >= 0; scores may be <= 0 (such edges are never chosen).
        weight = weight if not most_pairs and rng.random() < 0.5 else np.abs(weight)
        got = assign(a, b, weight, group, most_pairs=most_pairs)
        np.testing.assert_array_equal(got, solved_per_group(a, b, weight, group, most_pairs))
        sizes = np.bincount(group)
        n_stars += sum(
            1
            for g in np.flatnonzero(sizes > 1)
            if len(np.unique(a[group == g])) == 1 or len(np.unique(b[group == g])) == 1
        )
    assert n_stars >= 5  # the shortcut was exercised (most groups of a sparse graph are stars)


@pytest.mark.parametrize("most_pairs", [True, False])
def test_squares_take_the_better_matching_and_leave_near_ties_to_the_solver(most_pairs):
    # Many groups of two predictions near two particles (2 x 2, three or four edges), with costs
    # from a few values (exact ties), sums an ulp apart, and random ones: each as the solver
    # chooses. By hand: costs a0b0 1, a0b1 2, a1b0 2, a1b1 4: the straight matching costs 5, the
    # crossed 4 -> crossed for the most pairs; as scores, straight (5 > 4).
    hand = assign(np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1]), np.array([1.0, 2.0, 2.0, 4.0]),
                  np.zeros(4, np.int64) + np.array([0, 0, 0, 0]), most_pairs=most_pairs)  # fmt: skip
    assert hand.tolist() == ([False, True, True, False] if most_pairs else [True, False, False, True])
    rng = np.random.default_rng(11)
    n = 3000
    a, b, weight = [], [], []
    for k in range(n):
        row = rng.permutation(4)[: 3 + (rng.random() < 0.6)]  # three or four of the four edges
        kind = k % 3
        values = (
            rng.integers(1, 4, len(row)) * 0.5
            if kind == 0
            else np.array([1.0, 2.0, 2.0 + 2e-16, 1.0])[: len(row)]
            if kind == 1
            else rng.random(len(row))
        )
        for cell, w in zip(row, values, strict=True):
            a.append(2 * k + cell // 2)
            b.append(2 * k + cell % 2)
            weight.append(w)
    a, b, weight = np.array(a), np.array(b), np.array(weight)
    group = connected_groups(a, b, 2 * n, 2 * n)
    np.testing.assert_array_equal(
        assign(a, b, weight, group, most_pairs=most_pairs), solved_per_group(a, b, weight, group, most_pairs)
    )


def test_a_star_takes_its_best_edge_and_the_first_of_equals():
    # One ground-truth sample (b = 0) within the gate of three predictions: the closest is paired;
    # of two equally close, the one listed first in the solver's matrix (the lower index).
    a, b = np.array([5, 3, 9]), np.array([0, 0, 0])
    group = np.zeros(3, np.int64)
    assert assign(a, b, np.array([2.0, 1.0, 3.0]), group, most_pairs=True).tolist() == [False, True, False]
    assert assign(a, b, np.array([1.0, 2.0, 1.0]), group, most_pairs=True).tolist() == [True, False, False]
    assert assign(a, b, np.array([1.0, 2.0, 2.0]), group, most_pairs=False).tolist() == [False, True, False]
    assert not assign(a, b, np.array([0.0, -1.0, 0.0]), group, most_pairs=False).any()


def samples(k, x, y):
    n = len(k)
    return GridSamples(np.zeros(n, np.int64), np.asarray(k), np.asarray(x, float), np.asarray(y, float),
                       np.zeros(n), np.zeros(n), np.zeros(1, np.int64))  # fmt: skip


def test_candidate_pairs_are_every_same_instant_pair_closer_than_the_gate():
    # Against all pairs: clustered samples over 30 instants (many pairs near the gate), predictions
    # beyond the truth's extent, on cell borders, and pairs about a gate apart.
    rng = np.random.default_rng(3)
    gate = 5.0
    gk = rng.integers(0, 30, 3000)
    gx, gy = rng.uniform(0, 200, 3000), rng.uniform(-50, 60, 3000)
    pk = np.r_[rng.integers(-2, 33, 4000), gk[:200], gk[:200]]
    px = np.r_[rng.uniform(-20, 220, 4000), gx[:200] + gate, gx[:200] + gate * 0.6]
    py = np.r_[rng.uniform(-70, 80, 4000), gy[:200], gy[:200] - gate * 0.8 + 1e-12]
    px[:50] = gx.min() + np.arange(50) * gate  # on the cells' borders
    pred, gt = samples(pk, px, py), samples(gk, gx, gy)
    cand = candidate_pairs(pred, gt, gate)
    d = np.hypot(px[:, None] - gx[None, :], py[:, None] - gy[None, :])
    ip, ig = np.nonzero((d < gate) & (pk[:, None] == gk[None, :]))
    order = np.lexsort((ip, ig, gk[ig]))
    assert len(ip) > 1000
    np.testing.assert_array_equal(cand.pred, ip[order])
    np.testing.assert_array_equal(cand.gt, ig[order])
    np.testing.assert_array_equal(cand.d, d[ip[order], ig[order]])
    np.testing.assert_array_equal(cand.k, gk[ig[order]])
    # Far away, not finite, or exactly at the gate (3-4-5: strict) finds nothing; a truth of one
    # sample still pairs.
    far = candidate_pairs(
        samples([0, 0, 0, 0], [1e300, np.nan, 3.0, 3.0], [0.0, 0.0, 3.9, 4.0]),
        samples([0], [0.0], [0.0]),
        gate,
    )
    assert far.pred.tolist() == [2] and far.gt.tolist() == [0]


def clear_one_group_at_a_time(pred, gt, cand, gate_px):
    """The reference for `clear_stats`' rounds: every group of several edges solved alone, in time
    order (the loop it replaced); returns each truth sample's matched predicted track."""
    from stella_bench.metrics.clear import _CONTINUATION_BONUS, _previous_instant

    sim = 1.0 - cand.d / gate_px
    match = np.full(len(gt), -1, np.int64)
    size = np.bincount(cand.group)[cand.group]
    match[cand.gt[size == 1]] = pred.track[cand.pred[size == 1]]
    prev = _previous_instant(gt)
    rest = np.flatnonzero(size > 1)
    rest = rest[np.lexsort((cand.group[rest], cand.k[rest]))]
    for idx in np.split(rest, np.flatnonzero(np.diff(cand.group[rest])) + 1):
        before = prev[cand.gt[idx]]
        kept = (before >= 0) & (match[np.maximum(before, 0)] == pred.track[cand.pred[idx]])
        weight = _CONTINUATION_BONUS * kept + sim[idx]
        chosen = idx[_solved(cand.pred[idx], cand.gt[idx], weight, most_pairs=False)]
        match[cand.gt[chosen]] = pred.track[cand.pred[chosen]]
    return match


def test_clear_solves_its_groups_in_rounds_as_one_at_a_time():
    # Particles in bunches of three within a few px of each other for the whole sequence, each
    # followed by two noisy predicted tracks that swap partners now and then: long chains of
    # groups whose weights hang on the instant before (the rounds), stars, squares and larger
    # groups. The matches must be those of solving each group alone in time order.
    from stella_bench.metrics.clear import _previous_instant, clear_stats

    rng = np.random.default_rng(12)
    n_bunches, n_k, gate = 40, 120, 5.0
    k = np.tile(np.arange(n_k), 3 * n_bunches)
    track = np.repeat(np.arange(3 * n_bunches), n_k)
    centre = np.repeat(rng.uniform(0, 2000, n_bunches), 3 * n_k) + k * 0.5
    gx, gy = centre + rng.normal(0, 1.5, len(k)), np.repeat(np.arange(3 * n_bunches) // 3 * 50.0, n_k)
    gy = gy + rng.normal(0, 1.5, len(k))
    gt = GridSamples(track, k, gx, gy, np.zeros(len(k)), np.zeros(len(k)), np.arange(3 * n_bunches))
    swap = rng.random(len(k)) < 0.05
    source = np.where(swap, np.roll(np.arange(len(k)), n_k), np.arange(len(k)))  # another particle's sample
    px = np.r_[gx[source] + rng.normal(0, 1, len(k)), gx + rng.normal(0, 2, len(k))]
    py = np.r_[gy[source] + rng.normal(0, 1, len(k)), gy + rng.normal(0, 2, len(k))]
    pred = GridSamples(np.r_[track, track + 3 * n_bunches], np.r_[k, k], px, py, np.zeros(2 * len(k)),
                       np.zeros(2 * len(k)), np.arange(6 * n_bunches))  # fmt: skip
    cand = candidate_pairs(pred, gt, gate)
    match = clear_one_group_at_a_time(pred, gt, cand, gate)
    stats = clear_stats(pred, gt, cand, gate)
    sizes = np.bincount(cand.group)
    assert (sizes > 4).sum() > 50  # larger groups than squares, for the solver
    matched = np.flatnonzero(match >= 0)
    track_m, partner = gt.track[matched], match[matched]
    assert stats["clear_tp"] == len(matched)
    assert stats["clear_idsw"] == np.sum((track_m[1:] == track_m[:-1]) & (partner[1:] != partner[:-1])) > 10
    before = _previous_instant(gt)[matched]
    starts = ~((before >= 0) & (match[np.maximum(before, 0)] >= 0))
    segments = np.bincount(track_m[starts], minlength=gt.n_tracks)
    assert stats["clear_frag"] == np.sum(np.maximum(segments - 1, 0)) >= 1
