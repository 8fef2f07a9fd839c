"""The scheme's last step: stitch a cluster that ends to one that starts in the next window, drop
the clusters under ``min_windows`` windows or ``min_events`` rows, and make the kept rows the
detector's cluster table."""

from __future__ import annotations

import numba
import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from stella_bench._sort import counting_order
from stella_bench.data.schema import CLUSTER_KINDS

from .medians import group_median
from .rows import ClusterBook

__all__ = ["prune", "stitch_and_prune", "surviving_clusters"]


def stitch_and_prune(
    table: pd.DataFrame, *, stitch_px: float, min_windows: int, min_events: int
) -> pd.DataFrame:
    """Join a cluster that ends to one that starts in the next window within ``stitch_px`` (closest
    first, one-to-one, chains allowed), then drop clusters with fewer than ``min_windows`` windows
    or fewer than ``min_events`` rows. Cluster ids are renumbered 0 .. n-1 in order of appearance.

    Works on numpy arrays throughout (`surviving_clusters`): pandas' groupby and reindex took a
    quarter of a detector's time on a million rows."""
    if len(table) == 0:
        return table
    keep, new_ids = surviving_clusters(
        table["cluster_id"].to_numpy(),
        table["window"].to_numpy(),
        table["x"].to_numpy(),
        table["y"].to_numpy(),
        stitch_px=stitch_px,
        min_windows=min_windows,
        min_events=min_events,
    )
    out = table[keep].reset_index(drop=True)
    out["cluster_id"] = new_ids
    return out


def surviving_clusters(
    cluster_id: np.ndarray,
    window: np.ndarray,
    x: np.ndarray | tuple,
    y: np.ndarray | tuple,
    *,
    stitch_px: float,
    min_windows: int,
    min_events: int,
    unlisted_rows: np.ndarray | None = None,
    own_ids: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """`stitch_and_prune` on the rows' arrays (N,): the mask of rows kept and their new cluster
    ids (0 .. n-1 in order of appearance).

    ``unlisted_rows``: for cluster ids 0 .. len - 1, rows of each that the arrays leave out and
    ``min_events`` counts (rows in neither the first nor the last window of their cluster, which
    nothing else reads: `DetectionBook.table`); the ids must then be those integers.
    ``own_ids``: ``cluster_id`` is the caller's to give away (`prune`'s): an int64 one is
    overwritten with the stitched ids rather than a row-long copy made beside it. ``x`` and ``y``
    may be (head, tail) pairs, as `prune` takes them."""
    if len(cluster_id) == 0:
        return np.zeros(0, bool), np.empty(0, np.int64)
    cluster_id = np.asarray(cluster_id)
    direct = cluster_id.dtype.kind in "iu" and cluster_id.min() >= 0
    if direct and (unlisted_rows is not None or cluster_id.max() < 4 * len(cluster_id)):
        cid = np.asarray(cluster_id, np.int64)  # a detector's ids, 0 .. n-1: no sort needed
        n = max(int(cid.max()) + 1, 0 if unlisted_rows is None else len(unlisted_rows))
    elif unlisted_rows is not None:
        raise ValueError("surviving_clusters: unlisted_rows needs cluster ids 0 .. n-1")
    else:
        _, cid = np.unique(cluster_id, return_inverse=True)
        n = int(cid.max()) + 1
    present = np.flatnonzero(np.bincount(cid, minlength=n))
    first_w = np.full(n, np.iinfo(np.int64).max)
    last_w = np.full(n, np.iinfo(np.int64).min)
    np.minimum.at(first_w, cid, window)
    np.maximum.at(last_w, cid, window)

    def position_in(window_of: np.ndarray) -> np.ndarray:  # median (x, y) of each cluster in one window
        rows = np.flatnonzero(_in_window(cid, window, window_of))
        g = cid[rows]
        return np.column_stack([group_median(g, _take(x, rows), n), group_median(g, _take(y, rows), n)])

    end_pos, start_pos = position_in(last_w), position_in(first_w)
    # Candidates: B starts in the window right after A ends, within stitch_px. One KD-tree query
    # over (x, y, window * stride), stride > stitch_px, pairs only ends and starts of one boundary
    # (an all-pairs matrix over thousands of clusters would not fit in memory).
    stride = 4.0 * stitch_px
    ends = np.column_stack([end_pos, (last_w + 1) * stride])[present]
    starts = np.column_stack([start_pos, first_w * stride])[present]
    found = cKDTree(ends).sparse_distance_matrix(cKDTree(starts), stitch_px, output_type="ndarray")
    ia, ib = present[found["i"].astype(np.int64)], present[found["j"].astype(np.int64)]
    same = last_w[ia] + 1 == first_w[ib]
    ia, ib = ia[same], ib[same]
    pair_d = np.hypot(end_pos[ia, 0] - start_pos[ib, 0], end_pos[ia, 1] - start_pos[ib, 1])
    close = pair_d < stitch_px
    ia, ib, pair_d = ia[close], ib[close], pair_d[close]
    parent = np.arange(n)
    used_a, used_b = np.zeros(n, bool), np.zeros(n, bool)
    for i in np.lexsort((ib, ia, pair_d)):  # closest first; ties to the lower ids
        a, b = ia[i], ib[i]
        if not used_a[a] and not used_b[b]:
            used_a[a] = used_b[b] = True
            parent[b] = a
    root = parent.copy()
    while True:  # follow chains A <- B <- C to their first cluster
        nxt = parent[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    # The caller's ids are not read again: stitched in place.
    merged = _take_in_place(cid, root) if own_ids and cid is cluster_id and cid.flags.writeable else root[cid]
    # Windows per merged cluster: distinct (cluster, window) pairs (np.unique of the pairs took a
    # quarter of this function's time).
    n_windows = _distinct_windows(merged, window, np.int64(window.min()), n)
    n_rows = np.bincount(merged, minlength=n)
    if unlisted_rows is not None:
        n_rows = n_rows + np.bincount(
            root, weights=np.pad(unlisted_rows, (0, n - len(unlisted_rows))), minlength=n
        )
    keep_cluster = (n_windows >= min_windows) & (n_rows >= min_events)
    # The kept rows and their new ids 0 .. m-1, in order of each kept cluster's first row, in one
    # compiled pass (the kept rows' clusters, a row count and the ids were 160 MB on a 13 M-event
    # sequence).
    return _renumbered(merged, keep_cluster)


def prune(
    columns: tuple[np.ndarray, ...],
    kinds: str | np.ndarray,
    params,
    *,
    only: str | None = None,
    unlisted_rows: np.ndarray | None = None,
) -> pd.DataFrame:
    """The detector's cluster table: `surviving_clusters` with its ``stitch_px``, ``min_windows``
    and ``min_events`` applied to `ClusterBook.columns` arrays, and only the kept rows made into
    a DataFrame (building the full table first cost a detector a fifth of its time).

    ``kinds``: one kind for every row, or each row's index into `CLUSTER_KINDS`. A list of
    ``columns`` is consumed: each array is released once its kept rows are gathered, so that the
    rows are not held twice over (`ClusterBook.take_columns` hands them over so). With ``only``
    a kind, the table holds that kind's rows alone; the others still count and place the clusters.
    ``unlisted_rows``: see `surviving_clusters`. The time, position and weight columns (1 to 4),
    which only the kept rows are read of (the positions also at the rows of each cluster's first
    and last windows), may each be a (head, tail) pair read as its concatenation.
    """
    keep, new_ids = surviving_clusters(
        columns[0],
        columns[5],
        columns[2],
        columns[3],
        stitch_px=params.stitch_px,
        min_windows=params.min_windows,
        min_events=params.min_events,
        unlisted_rows=unlisted_rows,
        own_ids=isinstance(columns, list),  # a list is consumed: its ids are ours
    )
    if isinstance(columns, list):  # the old ids: read by nothing more
        columns[0] = None
    # Rows by cluster, each cluster's in their order (windows come in time order, so its rows in
    # time): what every tracker sorts its input into, done once here rather than once per tracker
    # (0.85 s a Kalman cell on a full abc sequence). The ids are 0 .. m-1: one counting pass gives
    # the kept rows in that order and the ids sorted, where numpy's stable argsort of 4 M int64
    # took 0.6 s and the index arrays on the way (kept rows, their order, the gathered rows) were
    # 150 MB at once on a 13 M-event sequence.
    select = np.ones(0, bool)
    if only is not None and not isinstance(kinds, str):
        select = np.asarray(kinds, np.int8) == CLUSTER_KINDS.index(only)
    elif only is not None and kinds != only:
        keep = np.zeros_like(keep)
    rows, counts = _rows_by_cluster(keep, new_ids, select, int(new_ids.max()) + 1 if len(new_ids) else 0)
    del keep, new_ids, select
    if isinstance(kinds, str):
        codes = np.full(len(rows), CLUSTER_KINDS.index(kinds), np.int8)
    else:
        codes = np.asarray(kinds, np.int8)[rows]
    gathered = []
    for i in range(1, 6):
        column = columns[i]
        if i == 5 and isinstance(column, np.ndarray) and column.dtype == rows.dtype:
            # The last column read: gathered into the row indices themselves, which nothing reads
            # after it (one row-long array less at the peak, 54 MB on the largest test sequence).
            gathered.append(_take_in_place(rows, column))
        else:
            gathered.append(_take(column, rows))
        if isinstance(columns, list):
            columns[i] = None
        del column
    del rows
    ids = np.repeat(np.arange(len(counts), dtype=np.int64), counts)  # made once the rows are gone
    return ClusterBook.frame((ids, *gathered), codes, fresh=True)


def _take(column, rows: np.ndarray) -> np.ndarray:
    """column[rows]; a column given as (head, tail) is read as their concatenation (never made:
    a table's time and weight columns, which pruning reads only at the kept rows, and the events'
    positions, kept in their uint16 until then). The values are cast as np.concatenate would
    cast them."""
    if not isinstance(column, tuple):
        return column[rows]
    head, tail = column
    out = np.empty(len(rows), np.result_type(head, tail))
    _take_two(head, tail, rows, out)
    return out


@numba.njit(cache=True)
def _take_two(head, tail, rows, out):
    n = len(head)
    for i in range(len(rows)):
        r = rows[i]
        out[i] = head[r] if r < n else tail[r - n]


@numba.njit(cache=True)
def _rows_by_cluster(keep, new_ids, select, n):
    """The kept rows (``keep``, (N,) bool; ``new_ids``, the id 0 .. n-1 of each kept row in row
    order), restricted to ``select`` where it is not empty, sorted stably by id: their row
    indices, and the count of rows of each id. The same as np.flatnonzero(keep)[order] with order
    = np.argsort(new_ids, kind='stable') (on the selected rows)."""
    counts = np.zeros(n, np.int64)
    filtered = len(select) > 0
    j = 0
    for i in range(len(keep)):
        if keep[i]:
            if not filtered or select[i]:
                counts[new_ids[j]] += 1
            j += 1
    start = np.zeros(n + 1, np.int64)
    for c in range(n):
        start[c + 1] = start[c] + counts[c]
    rows = np.empty(start[n], np.int64)
    j = 0
    for i in range(len(keep)):
        if keep[i]:
            if not filtered or select[i]:
                c = new_ids[j]
                rows[start[c]] = i
                start[c] += 1
            j += 1
    return rows, counts


@numba.njit(cache=True)
def _distinct_windows(cluster, window, lo, n):
    """Per cluster 0 .. n-1, the number of distinct windows among its rows (``window`` >= ``lo``)."""
    count = np.zeros(n, np.int64)
    if np.all(window[1:] >= window[:-1]):  # rows window by window (a ClusterBook's): one pass
        last_window = np.full(n, -1, np.int64)
        for i in range(len(cluster)):
            if last_window[cluster[i]] != window[i] - lo:
                last_window[cluster[i]] = window[i] - lo
                count[cluster[i]] += 1
        return count
    seen_by = np.full(window.max() - lo + 1 if len(window) else 0, -1, np.int64)  # the last cluster to see it
    for i in counting_order(cluster, n)[0]:  # cluster by cluster
        c, w = cluster[i], window[i] - lo
        if seen_by[w] != c:
            seen_by[w] = c
            count[c] += 1
    return count


@numba.njit(cache=True)
def _in_window(cluster, window, window_of):
    """(N,) bool: whether each row lies in ``window_of`` its cluster (``window == window_of[cluster]``
    without the row-long gathered array, 54 MB on the largest abc test sequence)."""
    out = np.empty(len(cluster), np.bool_)
    for i in range(len(cluster)):
        out[i] = window[i] == window_of[cluster[i]]
    return out


@numba.njit(cache=True)
def _take_in_place(index, values):
    """``index[:] = values[index]`` in place (each entry read before it is written); returns
    ``index``."""
    for i in range(len(index)):
        index[i] = values[index[i]]
    return index


@numba.njit(cache=True)
def _renumbered(cluster, keep_cluster):
    """The rows whose cluster is kept, and for those rows the new id of their cluster: 0 .. m-1
    in order of each kept cluster's first row."""
    rank = np.full(len(keep_cluster), -1, np.int64)
    keep = np.empty(len(cluster), np.bool_)
    m, n_kept = 0, 0
    for i in range(len(cluster)):
        c = cluster[i]
        keep[i] = keep_cluster[c]
        if keep[i]:
            n_kept += 1
            if rank[c] < 0:
                rank[c] = m
                m += 1
    new_ids = np.empty(n_kept, np.int64)
    j = 0
    for i in range(len(cluster)):
        if keep[i]:
            new_ids[j] = rank[cluster[i]]
            j += 1
    return keep, new_ids
