"""Gated candidate pairs and optimal one-to-one assignment, solved per connected group.

Candidates are found in cells a gate wide, never all-pairs. An assignment problem splits into
independent problems on the connected groups of its candidate graph; most groups in a sparse
particle scene are a single pair, which needs no solver at all, and the rest are small.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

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
    ip, ig = _near_pairs(pred, gt, gate_px)
    # The distance, and the gate on it, from x and y alone: the search only narrows the pairs.
    d = np.hypot(pred.x[ip] - gt.x[ig], pred.y[ip] - gt.y[ig])
    close = d < gate_px
    ip, ig, d = ip[close], ig[close], d[close]
    order = np.lexsort((ip, ig, gt.k[ig]))
    ip, ig, d = ip[order], ig[order], d[order]
    group = connected_groups(ip, ig, len(pred), len(gt))
    return Candidates(ip, ig, d, gt.k[ig], group)


#: The search's cells are this much wider than the gate, so that a pair closer than the gate is
#: never two cells apart, whatever the round-off in placing a sample in its cell.
_CELL_MARGIN = 1.0 + 1e-6


def _near_pairs(pred: GridSamples, gt: GridSamples, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Every (pred, gt) sample pair of the same instant whose squared distance is within the
    gate's (with a relative slack of 1e-9, so that every pair `np.hypot` puts inside the gate is
    among them); indices into ``pred`` and ``gt``, in no particular order.

    The truth samples are put into square cells a gate wide, sorted by (instant, cell row, cell
    column); each prediction looks at the 3 x 3 cells around its own. Compiled (numba), because a
    KD-tree over (x, y, instant) spent 0.7 s of a 1.8 s scoring of a full abc sequence on it."""
    cell = gate_px * _CELL_MARGIN
    x0, y0 = float(gt.x.min()), float(gt.y.min())
    n_cols = int((float(gt.x.max()) - x0) // cell) + 1
    gt_col = ((gt.x - x0) // cell).astype(np.int64)
    gt_cell = ((gt.y - y0) // cell).astype(np.int64) * n_cols + gt_col
    order = np.lexsort((gt_cell, gt.k))
    n_rows = int((float(gt.y.max()) - y0) // cell) + 1
    k0 = int(gt.k.min())
    instant_start = np.searchsorted(gt.k[order], np.arange(k0, int(gt.k.max()) + 2))
    ip, ig = _pairs_in_cells(
        pred.k, pred.x, pred.y, k0, instant_start, gt_cell[order], gt.x[order], gt.y[order],
        x0, y0, cell, n_cols, n_rows, gate_px * gate_px * (1.0 + 1e-9),
    )  # fmt: skip
    return ip, order[ig]


@njit(cache=True)
def _pairs_in_cells(
    pk, px, py, k0, instant_start, g_cell, gx, gy, x0, y0, cell, n_cols, n_rows, gate2
):  # pragma: no cover - numba
    """`_near_pairs`' search: the truth samples (g_cell, gx, gy) sorted by (instant, cell), those
    of instant k0 + i from ``instant_start[i]``; returns indices into the predictions and into
    that sorted order."""
    out_p = np.empty(max(16, len(pk)), np.int64)
    out_g = np.empty(max(16, len(pk)), np.int64)
    n = 0
    for i in range(len(pk)):
        x, y = px[i], py[i]
        fc, fr = (x - x0) // cell, (y - y0) // cell
        # Outside the truth's cells by more than one (a non-finite position too): nothing near.
        if not (-1.0 <= fc <= n_cols and -1.0 <= fr <= n_rows):
            continue
        col, row = int(fc), int(fr)
        if pk[i] < k0 or pk[i] - k0 + 1 >= len(instant_start):
            continue
        first, last = instant_start[pk[i] - k0], instant_start[pk[i] - k0 + 1]
        for r in range(max(row - 1, 0), min(row + 1, n_rows - 1) + 1):
            lo_cell = r * n_cols + max(col - 1, 0)
            hi_cell = r * n_cols + min(col + 1, n_cols - 1)
            if hi_cell < lo_cell:
                continue
            j = first + np.searchsorted(g_cell[first:last], lo_cell)
            while j < last and g_cell[j] <= hi_cell:
                dx, dy = x - gx[j], y - gy[j]
                if dx * dx + dy * dy <= gate2:
                    if n == len(out_p):
                        out_p = np.concatenate((out_p, np.empty(n, np.int64)))
                        out_g = np.concatenate((out_g, np.empty(n, np.int64)))
                    out_p[n], out_g[n] = i, j
                    n += 1
                j += 1
    return out_p[:n].copy(), out_g[:n].copy()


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


def _shapes(
    a: np.ndarray, b: np.ndarray, group: np.ndarray, size: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per edge: whether its group is a star (one node on one side, and each edge to a different
    node on the other: two predictions near one particle, say; most groups that are not single
    pairs), and whether it is a square (two nodes on each side: two predictions near two
    particles, most of the rest)."""
    n_a, n_b = _distinct_per_group(a, group), _distinct_per_group(b, group)
    star = ((n_a == 1) & (n_b == size)) | ((n_b == 1) & (n_a == size))
    return star, (n_a == 2) & (n_b == 2)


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


#: Two matchings of a square whose sums differ by less than this (relative) are left to the
#: solver: its own round-off decides between them.
_NEAR_TIE = 1e-9


def _best_of_squares(
    square: np.ndarray, a: np.ndarray, b: np.ndarray, weight: np.ndarray, group: np.ndarray, most_pairs: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The chosen edges of the square groups among the edges ``square`` (two nodes a0 < a1 and
    b0 < b1, three or four edges), vectorised: such a group's solver matrix is 2 x 2, so its
    assignment is one of the two matchings {a0 b0, a1 b1} and {a0 b1, a1 b0}, the one of least
    cost with the most pairs (``most_pairs``; a missing edge costs more than any), or of most
    score (a missing edge scores 0; of the chosen, edges of score <= 0 are dropped). Groups whose
    two sums are within `_NEAR_TIE` are returned undecided (their edges), for the solver.
    Returns (chosen edges, undecided edges)."""
    if len(square) == 0:
        return square, square
    square = square[np.argsort(group[square], kind="stable")]
    starts = np.flatnonzero(np.r_[True, group[square][1:] != group[square][:-1]])
    g = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(square)]))
    ea, eb = a[square], b[square]
    high_a = ea != np.minimum.reduceat(ea, starts)[g]
    high_b = eb != np.minimum.reduceat(eb, starts)[g]
    cell = 2 * high_a + high_b  # 0: a0 b0, 1: a0 b1, 2: a1 b0, 3: a1 b1
    matrix = np.full((len(starts), 4), np.inf if most_pairs else 0.0)
    matrix[g, cell] = weight[square]
    straight, crossed = matrix[:, 0] + matrix[:, 3], matrix[:, 1] + matrix[:, 2]
    # A tie needs both matchings complete (a missing edge on each side cannot happen).
    scale = np.maximum(1.0, np.maximum(np.abs(straight), np.abs(crossed)))
    near = np.isfinite(straight) & np.isfinite(crossed) & (np.abs(straight - crossed) <= _NEAR_TIE * scale)
    take_straight = straight < crossed if most_pairs else straight > crossed
    in_straight = (cell == 0) | (cell == 3)
    picked = (in_straight == take_straight[g]) & ~near[g]
    if not most_pairs:
        picked &= weight[square] > 0
    return square[picked], square[near[g]]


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
    star, square = _shapes(a, b, group, size)
    star &= ~single
    chosen[_best_of_stars(np.flatnonzero(star), a, b, weight, group, most_pairs)] = True
    picked, undecided = _best_of_squares(np.flatnonzero(square), a, b, weight, group, most_pairs)
    chosen[picked] = True
    rest = np.flatnonzero(~single & ~star & ~square)
    rest = np.concatenate([rest, undecided])
    if len(rest):
        rest = rest[np.argsort(group[rest], kind="stable")]
        bounds = np.flatnonzero(np.diff(group[rest])) + 1
        for idx in np.split(rest, bounds):
            chosen[idx] = _solve_one(a[idx], b[idx], weight[idx], most_pairs)
    return chosen
