"""Gated candidate pairs and optimal one-to-one assignment, solved per connected group.

Candidates are found with a KD-tree, never all-pairs. An assignment problem splits into
independent problems on the connected groups of its candidate graph; most groups in a sparse
particle scene are a single pair, which needs no solver at all, and the rest are small.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .sampling import GridSamples

__all__ = ["Candidates", "assign", "candidate_pairs", "connected_groups"]


@dataclass(frozen=True)
class Candidates:
    """(prediction sample, ground-truth sample) pairs closer than the gate at the same instant.

    Sorted by (k, gt, pred). ``pred`` and ``gt`` index the two `GridSamples`; ``d`` is the
    distance in px; ``group`` labels the connected groups of the pair graph.
    """

    pred: np.ndarray
    gt: np.ndarray
    d: np.ndarray
    k: np.ndarray
    group: np.ndarray

    def __len__(self) -> int:
        return len(self.d)


def connected_groups(a: np.ndarray, b: np.ndarray, n_a: int, n_b: int) -> np.ndarray:
    """Label of the connected group of each edge (a[i], b[i]) of a bipartite graph."""
    if len(a) == 0:
        return np.empty(0, np.int64)
    graph = coo_matrix((np.ones(len(a), np.int8), (a, n_a + b)), shape=(n_a + n_b, n_a + n_b))
    _, labels = connected_components(graph, directed=False)
    return labels[a].astype(np.int64)


def candidate_pairs(pred: GridSamples, gt: GridSamples, gate_px: float) -> Candidates:
    """All pairs with distance < ``gate_px`` (strictly) at the same grid instant."""
    if len(pred) == 0 or len(gt) == 0:
        empty = np.empty(0, np.int64)
        return Candidates(empty, empty, np.empty(0), empty, empty)
    # One tree over (x, y, k * stride): samples of different instants are >= stride > gate apart,
    # so a single radius query finds exactly the same-instant pairs. Distances are recomputed from
    # x and y afterwards, so the third coordinate's round-off cannot matter.
    stride = 4.0 * gate_px
    k0 = min(pred.k.min(), gt.k.min())
    tree_p = cKDTree(np.column_stack([pred.x, pred.y, (pred.k - k0) * stride]))
    tree_g = cKDTree(np.column_stack([gt.x, gt.y, (gt.k - k0) * stride]))
    found = tree_p.sparse_distance_matrix(tree_g, gate_px, output_type="ndarray")
    ip, ig = found["i"].astype(np.int64), found["j"].astype(np.int64)
    same = pred.k[ip] == gt.k[ig]
    ip, ig = ip[same], ig[same]
    d = np.hypot(pred.x[ip] - gt.x[ig], pred.y[ip] - gt.y[ig])
    close = d < gate_px
    ip, ig, d = ip[close], ig[close], d[close]
    order = np.lexsort((ip, ig, gt.k[ig]))
    ip, ig, d = ip[order], ig[order], d[order]
    group = connected_groups(ip, ig, len(pred), len(gt))
    return Candidates(ip, ig, d, gt.k[ig], group)


def _solve_one(a: np.ndarray, b: np.ndarray, weight: np.ndarray, most_pairs: bool) -> np.ndarray:
    """The chosen edges of one connected group."""
    # A star, as in `_best_of_stars` (one group: scalar tests are cheaper than its sorts).
    other = b if a.min() == a.max() else a if b.min() == b.max() else None
    if other is not None and len(np.unique(other)) == len(other):
        best = np.lexsort((other, weight if most_pairs else -weight))[0]
        chosen = np.zeros(len(a), bool)
        chosen[best] = most_pairs or weight[best] > 0
        return chosen
    return _solved(a, b, weight, most_pairs)


def _solved(a: np.ndarray, b: np.ndarray, weight: np.ndarray, most_pairs: bool) -> np.ndarray:
    """`_solve_one` by the assignment solver, whatever the group's shape."""
    rows, r = np.unique(a, return_inverse=True)
    cols, c = np.unique(b, return_inverse=True)
    if most_pairs:
        # Forbidden entries cost more than any sum of allowed ones, so the solver first maximises
        # the number of allowed pairs and then minimises their summed cost.
        big = (float(weight.max()) + 1.0) * (min(len(rows), len(cols)) + 1)
        matrix = np.full((len(rows), len(cols)), big)
    else:
        matrix = np.zeros((len(rows), len(cols)))
    matrix[r, c] = weight
    rr, cc = linear_sum_assignment(matrix, maximize=not most_pairs)
    chosen = np.zeros((len(rows), len(cols)), bool)
    chosen[rr, cc] = True
    picked = chosen[r, c]
    return picked if most_pairs else picked & (weight > 0)


def _distinct_per_group(values: np.ndarray, group: np.ndarray) -> np.ndarray:
    """How many distinct values each edge's group holds, per edge."""
    order = np.lexsort((values, group))
    g, v = group[order], values[order]
    new = np.ones(len(g), bool)
    new[1:] = (g[1:] != g[:-1]) | (v[1:] != v[:-1])
    return np.bincount(g[new], minlength=group.max() + 1)[group]


def _stars(a: np.ndarray, b: np.ndarray, group: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Edges of groups that are stars: one node on one side, and each edge to a different node on
    the other (two predictions near one particle, say: most groups that are not single pairs)."""
    n_a, n_b = _distinct_per_group(a, group), _distinct_per_group(b, group)
    return ((n_a == 1) & (n_b == size)) | ((n_b == 1) & (n_a == size))


def _best_of_stars(
    star: np.ndarray, a: np.ndarray, b: np.ndarray, weight: np.ndarray, group: np.ndarray, most_pairs: bool
) -> np.ndarray:
    """The chosen edge of each star group, among the edges ``star`` (indices): the one of least
    cost (``most_pairs``) or of most score (when positive). This is what `_solve_one` makes of a
    star, vectorised: its matrix is one row (or column) holding every edge, in the order of the
    other side's node, and ``linear_sum_assignment`` takes the first best entry of a single row or
    column (`tests/metrics/test_matching.py` holds the two to the same choice, ties included)."""
    if len(star) == 0:
        return star
    g = group[star]
    many_b = _distinct_per_group(b[star], g) > 1  # the centre is on side a: order by b, else by a
    other = np.where(many_b, b[star], a[star])
    key = weight[star] if most_pairs else -weight[star]
    order = np.lexsort((other, key, g))
    first = np.ones(len(order), bool)
    first[1:] = g[order][1:] != g[order][:-1]
    best = star[order[first]]
    return best if most_pairs else best[weight[best] > 0]


def assign(
    a: np.ndarray, b: np.ndarray, weight: np.ndarray, group: np.ndarray, *, most_pairs: bool
) -> np.ndarray:
    """Optimal one-to-one choice among edges (a[i], b[i]), solved group by group.

    Parameters
    ----------
    a, b : (E,) ndarray of int
        Node indices on the two sides; an index may appear in many edges.
    weight : (E,) ndarray of float
        Cost (``most_pairs=True``) or score to maximise (``most_pairs=False``).
    group : (E,) ndarray of int
        Connected group of each edge (`connected_groups`).
    most_pairs : bool
        True: the largest number of pairs, and among those the smallest summed cost.
        False: the largest summed score (edges of score <= 0 are never chosen).

    Returns
    -------
    (E,) ndarray of bool
        The chosen edges.
    """
    chosen = np.zeros(len(a), bool)
    if len(a) == 0:
        return chosen
    if group.min() == group.max():  # one group (CLEAR solves its instants one by one)
        return _solve_one(a, b, weight, most_pairs)
    size = np.bincount(group)[group]
    single = size == 1
    chosen[single] = True if most_pairs else weight[single] > 0
    star = _stars(a, b, group, size) & ~single
    chosen[_best_of_stars(np.flatnonzero(star), a, b, weight, group, most_pairs)] = True
    rest = np.flatnonzero(~single & ~star)
    if len(rest):
        rest = rest[np.argsort(group[rest], kind="stable")]
        bounds = np.flatnonzero(np.diff(group[rest])) + 1
        for idx in np.split(rest, bounds):
            chosen[idx] = _solve_one(a[idx], b[idx], weight[idx], most_pairs)
    return chosen
