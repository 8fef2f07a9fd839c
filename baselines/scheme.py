"""The paper's time-stepping scheme shared by the detectors: half-open windows of dt, local
clusters per window matched to the live global clusters, then stitching and pruning.
"""

from __future__ import annotations

from collections.abc import Iterator

import numba
import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from stella_bench._sort import counting_order
from stella_bench.data.events import EventStream
from stella_bench.data.schema import CLUSTER_KINDS

__all__ = [
    "ClusterBook",
    "DetectionBook",
    "RowStore",
    "compiled_detection",
    "emit_rows",
    "event_rows",
    "group_median",
    "match_hungarian",
    "match_nearest",
    "pairs_within",
    "pixel_keys",
    "prune",
    "row_buffers",
    "scheme_stream",
    "scheme_windows",
    "stitch_and_prune",
    "surviving_clusters",
    "window_bounds",
    "windows",
]


def group_median(group: np.ndarray, values: np.ndarray, n_groups: int) -> np.ndarray:
    """Median of ``values`` within each group 0 .. n_groups-1 (numpy's median: the mean of the two
    middle values for an even count; NaN for an empty group), without a Python loop per group."""
    group = np.asarray(group, np.int64)
    values = np.asarray(values)
    if values.dtype.kind in "iu" and (len(values) == 0 or (values.min() >= 0 and values.max() < 2**31)):
        # Pixel coordinates: one sort of (group, value) packed in an int64, several times faster
        # than lexsort.
        key = np.sort((group << 32) | values.astype(np.int64))
        g, v = key >> 32, (key & 0xFFFFFFFF).astype(float)
    else:
        order = np.lexsort((values, group))
        g, v = group[order], values[order].astype(float)
    start = np.searchsorted(g, np.arange(n_groups))
    count = np.bincount(g, minlength=n_groups)
    out = np.full(n_groups, np.nan)
    has = count > 0
    lo = start[has] + (count[has] - 1) // 2
    hi = start[has] + count[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def windows(events: EventStream, dt_us: int) -> Iterator[tuple[int, int, int, EventStream]]:
    """(k, t0, t1, events) for the half-open windows [k dt, (k + 1) dt) that hold the stream's
    events; each event lies in exactly one window. The grid starts at t = 0, so window k is
    centred at (k + 1/2) dt whatever the stream, and trackers can report at those times."""
    if len(events) == 0:
        return
    for k in range(int(events.t[0]) // dt_us, int(events.t[-1]) // dt_us + 1):
        t0 = k * dt_us
        yield k, t0, t0 + dt_us, events.window(t0, t0 + dt_us)


def scheme_windows(
    events: EventStream, params
) -> tuple[EventStream, Iterator[tuple[int, int, int, EventStream]]]:
    """The stream a detector works on (ON events only unless ``params.on_only`` is false) and its
    windows of ``params.dt_s``."""
    stream = scheme_stream(events, params)
    return stream, windows(stream, round(params.dt_s * 1e6))


def scheme_stream(events: EventStream, params) -> EventStream:
    """The stream a detector works on: ON events only unless ``params.on_only`` is false."""
    return events.on() if params.on_only else events


def compiled_detection(events: EventStream, params, window_rows, extend_us: int = 0) -> pd.DataFrame:
    """The cluster table of a detector whose window loop is compiled (pixelwise, dbscan, kdtree).

    ``window_rows(stream, start, end, extended)`` runs the loop over the windows of
    `window_bounds` (extended back by ``extend_us``) and returns the rows (event index, cluster
    id, window offset), each row one of the stream's events of weight 1; they are pruned (`prune`)
    into the table."""
    stream = scheme_stream(events, params)
    if len(stream) == 0:
        return prune(ClusterBook().columns(), "events", params)
    k, start, end, extended = window_bounds(stream, params.dt_s, extend_us)
    columns = event_rows(stream, list(window_rows(stream, start, end, extended)), k)
    del stream  # prune consumes the list: the rows are held once
    return prune(columns, "events", params)


@numba.njit(cache=True)
def median_by_group(group, values, n):
    """`group_median` compiled, for non-negative integer ``values`` (pixel coordinates) and rows
    of ``group`` -1 left out: the median of each group 0 .. n-1 (NaN for an empty one)."""
    keys = np.empty(len(group), np.int64)
    m = 0
    for i in range(len(group)):
        if group[i] >= 0:
            keys[m] = (np.int64(group[i]) << 32) | np.int64(values[i])
            m += 1
    keys = np.sort(keys[:m])
    out = np.full(n, np.nan)
    start = 0
    while start < m:
        g = keys[start] >> 32
        stop = start
        while stop < m and keys[stop] >> 32 == g:
            stop += 1
        lo, hi = start + (stop - start - 1) // 2, start + (stop - start) // 2
        out[g] = 0.5 * (float(keys[lo] & 0xFFFFFFFF) + float(keys[hi] & 0xFFFFFFFF))
        start = stop
    return out


@numba.njit(cache=True)
def row_buffers(n):
    """Room for a compiled window loop's rows (event index and cluster id int64, window offset
    int32: a sequence has far fewer than 2**31 windows): ``n`` rows, one per event at most."""
    return np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int32)


@numba.njit(cache=True)
def emit_rows(rows, m, first_event, local, ids, w):
    """Append a window's rows to ``rows`` (`row_buffers`) after its first ``m``: event
    ``first_event + e`` in cluster ``ids[local[e]]`` for each ``local[e] >= 0``, in event order.
    Returns the new row count."""
    row_event, row_cluster, row_window = rows
    for e in range(len(local)):
        if local[e] >= 0:
            row_event[m], row_cluster[m], row_window[m] = first_event + e, ids[local[e]], w
            m += 1
    return m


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


def window_bounds(stream: EventStream, dt_s: float, extend_us: int = 0):
    """The windows [k dt, (k + 1) dt) of `windows` as index ranges, for a compiled window loop:
    (k, start, end, extended), each (W,), window w holding the events start[w] .. end[w] - 1 and,
    extended back by ``extend_us``, those from extended[w]. The stream must not be empty."""
    dt_us = round(dt_s * 1e6)
    k = np.arange(int(stream.t[0]) // dt_us, int(stream.t[-1]) // dt_us + 1, dtype=np.int64)
    start, end, extended = (
        np.searchsorted(stream.t, edge) for edge in (k * dt_us, (k + 1) * dt_us, k * dt_us - extend_us)
    )
    return k, start, end, extended


def event_rows(stream: EventStream, rows: list[np.ndarray], k: np.ndarray) -> list[np.ndarray]:
    """`prune`'s columns (a list, for it to consume) for rows that are the stream's events, weight
    1: ``rows`` = [event index, cluster id, window offset into ``k``] (a list, consumed: each
    index array is released once its columns are gathered, 100 MB at the peak of a 13 M-event
    sequence's detection)."""
    event, cluster, window = rows
    rows.clear()
    t = _gathered_float(stream.t, event)  # not stream.t[event].astype(): one array, not two
    # The positions as (head, tail) columns (`prune`): the events' own uint16, made float64 only
    # at the kept rows, where two float64 columns of every row were 77 MB more at the peak.
    none = np.empty(0, np.float64)
    x, y = (none, stream.x[event]), (none, stream.y[event])
    del event
    weight = np.broadcast_to(np.float64(1.0), (len(cluster),))  # read only at the kept rows: not made
    window = k[window]
    return [cluster, t, x, y, weight, window]


@numba.njit(cache=True)
def _gathered_float(values, index):
    """values[index] as float64."""
    out = np.empty(len(index), np.float64)
    for i in range(len(index)):
        out[i] = values[index[i]]
    return out


def pixel_keys(stream: EventStream) -> np.ndarray:
    """Flat pixel keys y * width + x (int64) of the stream's events."""
    return np.asarray(stream.y, np.int64) * stream.width + np.asarray(stream.x, np.int64)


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


def _joined(per_column: list[list[np.ndarray]]) -> list[np.ndarray]:
    """np.concatenate of each column's parts, each column's parts released once it is joined."""
    out = []
    for i in range(len(per_column)):
        out.append(np.concatenate(per_column[i]))
        per_column[i] = None
    return out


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


class RowStore:
    """Rows of fixed columns, added window by window, held once.

    With a ``capacity`` (an upper bound on the rows) they go into columns allocated once, whose
    untouched pages cost no memory; without one, or past it, into per-window parts joined at the
    end. Parts alone grew the heap by the rows' size (about 250 MB on a full abc sequence, a heap
    that does not shrink) before the joined columns took as much again.
    """

    def __init__(self, dtypes: tuple, capacity: int | None = None) -> None:
        self._dtypes = dtypes
        self._columns = None if capacity is None else [np.empty(int(capacity), d) for d in dtypes]
        self._n = 0
        self._parts: list[tuple[np.ndarray, ...]] = []

    def append(self, *arrays: np.ndarray) -> None:
        """Add rows: one array per column, of equal lengths (cast to the column's dtype)."""
        m = len(arrays[0])
        if self._columns is not None and self._n + m <= len(self._columns[0]):
            for column, values in zip(self._columns, arrays, strict=True):
                column[self._n : self._n + m] = values
            self._n += m
            return
        if self._columns is not None:  # past the capacity: go on in parts
            self._parts.append(tuple(c[: self._n] for c in self._columns))
            self._columns = None
        self._parts.append(tuple(np.asarray(a, d) for a, d in zip(arrays, self._dtypes, strict=True)))

    def columns(self) -> tuple[np.ndarray, ...]:
        """The rows, one array per column, in the order added."""
        if self._columns is not None:
            return tuple(c[: self._n] for c in self._columns)
        if not self._parts:
            return tuple(np.empty(0, d) for d in self._dtypes)
        return tuple(np.concatenate(c) for c in zip(*self._parts, strict=True))

    def take(self) -> list[np.ndarray]:
        """`columns` as a list, emptying the store (each column's parts released once joined)."""
        if self._columns is not None or not self._parts:
            out = list(self.columns())
            self._columns = None
            return out
        per_column = [list(c) for c in zip(*self._parts, strict=True)]
        self._parts = []
        return _joined(per_column)


class EdgeRows:
    """The events under point detections, reduced to what pruning reads of them: the rows (cluster
    id, x, y in px, window) of each cluster's first and last windows, and a count of the others
    per cluster id (`surviving_clusters`' ``unlisted_rows``).

    A cluster's windows follow one another (`ClusterBook.live` offers only the last window's
    clusters), so a window's rows of a cluster that began earlier are held back until the next
    window: kept if the cluster ends there, counted if it goes on. Storing every row and picking
    the edges at the end held 80 MB more on the largest abc test sequence (5 M rows, of which
    about a tenth are edges): most of a learned detector's growth over a sequence.
    """

    _DTYPES = (np.int64, np.uint16, np.uint16, np.int32)

    def __init__(self, capacity: int | None = None) -> None:
        self._rows = RowStore(self._DTYPES, capacity)
        self._held: tuple[np.ndarray, ...] | None = None
        self._counted = np.zeros(0, np.int64)  # per cluster id: the rows neither first nor last

    def append(
        self,
        window: int,
        ids: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        starts: np.ndarray,
        continued: np.ndarray,
    ) -> None:
        """One window's rows: their cluster ``ids`` and (x, y) px (N,), ``starts`` (N,) bool true
        for a row of a cluster that begins in this window, and the ids of the clusters that this
        window ``continued`` from the window before."""
        self._settle(continued)
        win = np.full(len(ids), window, np.int32)
        self._rows.append(ids[starts], x[starts], y[starts], win[starts])
        later = ~starts
        self._held = (ids[later], x[later], y[later], win[later])

    def _settle(self, continued: np.ndarray) -> None:
        """The held rows: counted where their cluster is ``continued``, else kept (its last window)."""
        if self._held is None:
            return
        ids, x, y, win = self._held
        self._held = None
        middle = np.isin(ids, continued)
        if middle.any():
            lo = int(ids[middle].min())
            counts = np.bincount(ids[middle] - lo)
            if len(self._counted) < lo + len(counts):
                grown = np.zeros(max(lo + len(counts), 2 * len(self._counted)), np.int64)
                grown[: len(self._counted)] = self._counted
                self._counted = grown
            self._counted[lo : lo + len(counts)] += counts
        last = ~middle
        self._rows.append(ids[last], x[last], y[last], win[last])

    def take(self, n_ids: int) -> list[np.ndarray]:
        """The kept rows' columns (cluster id, x, y, window) and the counts of cluster ids 0 ..
        ``n_ids`` - 1, emptying the store."""
        self._settle(np.empty(0, np.int64))
        counted = np.zeros(n_ids, np.int64)
        m = min(n_ids, len(self._counted))
        counted[:m] = self._counted[:m]
        self._counted = np.zeros(0, np.int64)
        return [*self._rows.take(), counted]


#: A ClusterBook's columns: cluster id, t (us), x, y (px), weight, window.
_BOOK_DTYPES = (np.int64, np.float64, np.float64, np.float64, np.float64, np.int64)


class ClusterBook:
    """The global clusters, built window by window.

    Each window adds its local clusters at once: matched ones continue a live global cluster (one
    of the previous window), the others start new ones. Rows are kept as arrays (cluster id, t in
    us, x, y, weight, window) and turned into the cluster table at the end.
    """

    def __init__(self, capacity: int | None = None) -> None:
        """``capacity``: an upper bound on the number of rows, where the caller knows one (a
        detector whose rows are some of its events: their number); see `RowStore`."""
        self._rows = RowStore(_BOOK_DTYPES, capacity)
        self._next_id = 0
        self._live_ids = np.empty(0, np.int64)
        self._live_pos = np.empty((0, 2))
        self._live_window = -2

    def live(self, window: int) -> tuple[np.ndarray, np.ndarray]:
        """Ids and (x, y) positions of the clusters seen in the window before ``window``."""
        if self._live_window != window - 1:
            return np.empty(0, np.int64), np.empty((0, 2))
        return self._live_ids, self._live_pos

    def add_window(
        self,
        window: int,
        label: np.ndarray,
        centres: np.ndarray,
        continues: np.ndarray,
        t_us: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        weight: np.ndarray,
    ) -> None:
        """Add the rows of one window.

        Parameters
        ----------
        label : (R,) ndarray of int
            Local cluster (0 .. L-1) of each row.
        centres : (L, 2) ndarray
            Position of each local cluster, px.
        continues : (L,) ndarray of int
            The global cluster each local one continues, or -1 to start a new one.
        t_us, x, y, weight : (R,) ndarray
            The rows.
        """
        ids = np.asarray(continues, np.int64).copy()
        new = ids < 0
        ids[new] = self._next_id + np.arange(int(new.sum()))
        self._next_id += int(new.sum())
        self._rows.append(ids[label], t_us, x, y, weight, np.full(len(label), window, np.int64))
        self._live_ids, self._live_pos, self._live_window = (
            ids,
            np.asarray(centres, float).reshape(-1, 2),
            window,
        )

    @property
    def last_ids(self) -> np.ndarray:
        """Global ids of the local clusters of the window added last, in local order."""
        return self._live_ids

    def columns(self) -> tuple[np.ndarray, ...]:
        """The rows as arrays (cluster id, t in us, x, y, weight, window), in the order added."""
        return self._rows.columns()

    def take_columns(self) -> list[np.ndarray]:
        """`columns` as a list, emptying the book (`RowStore.take`): a detector's last call,
        handing the list to `prune`, which consumes it."""
        return self._rows.take()

    def table(self, kind: str) -> pd.DataFrame:
        """The cluster table (t in s) with an extra ``window`` column, rows in the order added."""
        columns = self.columns()
        return self.frame(columns, np.full(len(columns[0]), CLUSTER_KINDS.index(kind), np.int8))

    @staticmethod
    def frame(columns, kind_codes: np.ndarray, *, fresh: bool = False) -> pd.DataFrame:
        """A cluster table from arrays (cluster id, t in us, x, y, weight, window) and the index of
        each row's kind in `CLUSTER_KINDS` (a categorical column: a million strings cost pandas a
        tenth of a second, a categorical nothing). ``fresh``: the arrays are the caller's own to
        give away, so the times are turned into s in place (no second time column)."""
        ids, t_us, x, y, weight, window = columns
        return pd.DataFrame(
            {
                "cluster_id": ids,
                "t": np.multiply(t_us, 1e-6, out=t_us) if fresh else t_us * 1e-6,
                "x": x,
                "y": y,
                "weight": weight,
                "kind": pd.Categorical.from_codes(kind_codes, categories=CLUSTER_KINDS),
                "window": window,
            },
            copy=False,  # fresh arrays: consolidating them into one block costs 0.1 s per million rows
        )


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


class DetectionBook:
    """Point detections (kind 'points'), matched window to window by `match_hungarian` within
    ``match_px``, and the events under each (kind 'events', for the position correction); the
    image and learned detectors' shared bookkeeping."""

    def __init__(self, match_px: float, capacity: int | None = None, *, keep_events: bool = True) -> None:
        """``capacity``: an upper bound on the events under detections (the detector's events:
        each lies under one detection at most); see `RowStore`. With ``keep_events`` false, the
        table holds only the points (see `table`)."""
        self.match_px = match_px
        self.keep_events = keep_events
        self._points = ClusterBook()
        # The events under the detections: cluster id, t (us), x, y (px), window, in the events'
        # own dtypes (the table's float64 columns are made once, at the end): 24 bytes a row
        # instead of 40. A book that hands on only its points keeps just what pruning reads of
        # them (cluster id, x, y, window): 16 bytes. On a 13 M-event sequence (6-7 M such rows)
        # that is 110 MB less for `image` and 140 MB for a learned detector.
        # Without the events, only those of each cluster's first and last windows are kept, as
        # they come (`EdgeRows`), the others counted.
        full = (np.int64, np.int64, np.uint16, np.uint16, np.int32)
        self._support = RowStore(full, capacity) if keep_events else EdgeRows(capacity)

    def add(self, window_index: int, t_us: float, centres: np.ndarray, under: np.ndarray, window) -> None:
        """Add one window's detections.

        Parameters
        ----------
        window_index : int
            k of the window [k dt, (k + 1) dt).
        t_us : float
            Time of the detections (the window's centre), us.
        centres : (n, 2) ndarray
            Detected (x, y), px.
        under : (N,) ndarray of int
            For each of the window's events, the detection (0 .. n-1) it lies under, or -1.
        window : EventStream
            The window's events.
        """
        n = len(centres)
        live_ids, live_pos = self._points.live(window_index)
        continues = np.full(n, -1, np.int64)
        i_new, i_live = match_hungarian(centres, live_pos, self.match_px)
        continues[i_new] = live_ids[i_live]
        self._points.add_window(
            window_index,
            np.arange(n),
            centres,
            continues,
            np.full(n, t_us),
            centres[:, 0],
            centres[:, 1],
            np.ones(n),
        )
        kept = under >= 0
        ids = self._points.last_ids[under[kept]]
        if self.keep_events:
            windows = np.full(len(ids), window_index, np.int64)
            self._support.append(ids, window.t[kept], window.x[kept], window.y[kept], windows)
        else:
            starts = continues[under[kept]] < 0  # the rows of clusters that begin in this window
            continued = continues[continues >= 0]
            self._support.append(window_index, ids, window.x[kept], window.y[kept], starts, continued)

    def table(self, params) -> pd.DataFrame:
        """The cluster table, pruned by `prune` (which counts a cluster's points and events); with
        ``keep_events`` false, only the points are handed on (pruned as if the events were there):
        positions that need no correction for the ON-event lead give the correction nothing to
        measure, so the ``-corr`` trackers leave them as they are."""
        points = self._points.take_columns()  # cluster id, t (us), x, y, weight, window
        n_points = len(points[0])
        if self.keep_events:
            support = self._support.take()
            ids, t, x, y, win = support
            unlisted = None
        else:
            # Only the points go on, and pruning reads of the events only their count and, for the
            # stitching, their positions in the first and last windows of each cluster: the book
            # kept those rows alone and counted the rest (`EdgeRows`), for every cluster id the
            # points hold. The events' time and weight are read by nothing.
            support = self._support.take(int(points[0].max()) + 1 if n_points else 0)
            ids, x, y, win, unlisted = support
            t = np.broadcast_to(np.float64(0.0), (len(ids),))
        n = n_points + len(ids)
        # Pruning reads the ids, windows and positions of every row, but the time and weight only
        # of the rows it keeps: those two stay in their parts, not made into columns of the whole
        # table (100 MB of `image`'s peak on a 13 M-event sequence). The events weigh nothing.
        # The positions too: pruning reads them at the first and last windows' rows only, and the
        # events' stay in their uint16 until the kept rows are gathered (two float64 columns of the
        # whole table less, 100 MB on the largest test sequence).
        per_column = [[points[0], ids], [points[5], win]]
        times, weights = (points[1], t), (points[4], np.broadcast_to(np.float64(0.0), (n - n_points,)))
        xs, ys = (points[2], x), (points[3], y)
        del ids, t, x, y, win, support, points  # each part released as soon as its column is joined
        ids, win = _joined(per_column)
        columns = [ids, times, xs, ys, weights, win]
        del ids, win, times, xs, ys, weights
        codes = np.array([CLUSTER_KINDS.index("points"), CLUSTER_KINDS.index("events")], np.int8)
        kinds = np.repeat(codes, [n_points, n - n_points])
        only = None if self.keep_events else "points"
        return prune(columns, kinds, params, only=only, unlisted_rows=unlisted)
