"""`assign`: the one-to-one choice, solved per connected group, with its shortcuts for single
pairs and stars held to the general solver (`linear_sum_assignment` per group)."""

from __future__ import annotations

import numpy as np
import pytest
from stella_bench.metrics.matching import _solved, assign, connected_groups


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


def test_a_star_takes_its_best_edge_and_the_first_of_equals():
    # One ground-truth sample (b = 0) within the gate of three predictions: the closest is paired;
    # of two equally close, the one listed first in the solver's matrix (the lower index).
    a, b = np.array([5, 3, 9]), np.array([0, 0, 0])
    group = np.zeros(3, np.int64)
    assert assign(a, b, np.array([2.0, 1.0, 3.0]), group, most_pairs=True).tolist() == [False, True, False]
    assert assign(a, b, np.array([1.0, 2.0, 1.0]), group, most_pairs=True).tolist() == [True, False, False]
    assert assign(a, b, np.array([1.0, 2.0, 2.0]), group, most_pairs=False).tolist() == [False, True, False]
    assert not assign(a, b, np.array([0.0, -1.0, 0.0]), group, most_pairs=False).any()
