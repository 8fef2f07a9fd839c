"""Matching points of one window to those of the next within a gate: closest first (the
event-cluster detectors' step) or the optimal assignment (the point detectors', Hungarian)."""

from __future__ import annotations

import numba
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

__all__ = ["match_hungarian", "match_nearest", "match_nearest_compiled", "pairs_within"]


def match_nearest(a: np.ndarray, b: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one nearest-neighbour matching of points ``a`` (N, 2) to ``b`` (M, 2) within the gate
    (distance < gate_px): the closest pair is matched first, then the closest of the rest
    ("closest wins"); equal distances go to the lower index of ``a``, then of ``b``.

    Returns the matched index pairs (ia, ib)."""
    ia, ib, d = pairs_within(a, b, gate_px)
    order = np.lexsort((ib, ia, d))
    used_a, used_b = np.zeros(len(a), bool), np.zeros(len(b), bool)
    keep = []
    for i in order:
        if not used_a[ia[i]] and not used_b[ib[i]]:
            used_a[ia[i]] = used_b[ib[i]] = True
            keep.append(i)
    keep = np.asarray(keep, np.int64)
    return ia[keep], ib[keep]


def pairs_within(a: np.ndarray, b: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index pairs (ia, ib) of points closer than ``gate_px`` and their distances, from two KD-trees
    (a dense N x M matrix cost most of a window's time with hundreds of live clusters)."""
    a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
    if len(a) == 0 or len(b) == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)
    found = cKDTree(a).sparse_distance_matrix(cKDTree(b), gate_px, output_type="ndarray")
    ia, ib = found["i"].astype(np.int64), found["j"].astype(np.int64)
    d = np.hypot(a[ia, 0] - b[ib, 0], a[ia, 1] - b[ib, 1])
    close = d < gate_px
    return ia[close], ib[close], d[close]


def match_hungarian(a: np.ndarray, b: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Optimal one-to-one matching of points ``a`` (N, 2) to ``b`` (M, 2) within the gate: the most
    pairs closer than ``gate_px``, and among those the smallest summed distance (index pairs).

    A candidate pair that shares its points with no other pair is matched as it is; the rest go
    to one assignment over just their points. Same optimum as one assignment over the dense N x M
    matrix, which cost most of a window's matching time with hundreds of detections."""
    ia, ib, d = pairs_within(a, b, gate_px)
    if len(ia) == 0:
        return ia, ib
    alone = (np.bincount(ia, minlength=len(a))[ia] == 1) & (np.bincount(ib, minlength=len(b))[ib] == 1)
    out_a, out_b = [ia[alone]], [ib[alone]]
    if not alone.all():
        rows, row = np.unique(ia[~alone], return_inverse=True)
        cols, col = np.unique(ib[~alone], return_inverse=True)
        cost = np.full((len(rows), len(cols)), _NO_PAIR)
        cost[row, col] = d[~alone]
        r, c = linear_sum_assignment(cost)
        ok = cost[r, c] < _NO_PAIR
        out_a.append(rows[r[ok]])
        out_b.append(cols[c[ok]])
    return np.concatenate(out_a).astype(np.int64), np.concatenate(out_b).astype(np.int64)


_NO_PAIR = 1e6  # cost of a pair outside the gate: far above any sum of gated distances


@numba.njit(cache=True)
def match_nearest_compiled(ax, ay, bx, by, gate_px):
    """`match_nearest` compiled, on coordinate arrays: points a (ax, ay) against b (bx, by), the
    candidates found through b sorted by x (within the gate in x). The same pairs, chosen in the
    same order (closest first); returned in index order."""
    if len(ax) == 0 or len(bx) == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    by_x = np.argsort(bx)
    sorted_x = bx[by_x]
    pair_a, pair_b, pair_d = [], [], []
    for i in range(len(ax)):
        lo = np.searchsorted(sorted_x, ax[i] - gate_px)
        hi = np.searchsorted(sorted_x, ax[i] + gate_px, side="right")
        for j in by_x[lo:hi]:
            d = np.hypot(ax[i] - bx[j], ay[i] - by[j])
            if d < gate_px:
                pair_a.append(i)
                pair_b.append(j)
                pair_d.append(d)
    ia, ib, d = np.array(pair_a, np.int64), np.array(pair_b, np.int64), np.array(pair_d, np.float64)
    # Closest first, ties to the lower a, then b: stable sorts by b, a, then d (np.lexsort's order).
    order = np.argsort(ib, kind="mergesort")
    order = order[np.argsort(ia[order], kind="mergesort")]
    order = order[np.argsort(d[order], kind="mergesort")]
    used_a, used_b = np.zeros(len(ax), np.bool_), np.zeros(len(bx), np.bool_)
    keep = np.zeros(len(order), np.bool_)
    for o in order:
        if not used_a[ia[o]] and not used_b[ib[o]]:
            used_a[ia[o]] = used_b[ib[o]] = True
            keep[o] = True
    return ia[keep], ib[keep]
