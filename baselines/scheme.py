"""The paper's time-stepping scheme shared by the detectors: half-open windows of dt, local
clusters per window matched to the live global clusters, then stitching and pruning.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from stella_bench.events import EventStream

__all__ = [
    "ClusterBook",
    "group_median",
    "match_nearest",
    "prune",
    "scheme_windows",
    "stitch_and_prune",
    "windows",
]


def group_median(group: np.ndarray, values: np.ndarray, n_groups: int) -> np.ndarray:
    """Median of ``values`` within each group 0 .. n_groups-1 (numpy's median: the mean of the two
    middle values for an even count; NaN for an empty group), without a Python loop per group."""
    order = np.lexsort((values, group))
    g, v = group[order], values[order]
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
    stream = events.on() if params.on_only else events
    return stream, windows(stream, round(params.dt_s * 1e6))


def prune(table: pd.DataFrame, params) -> pd.DataFrame:
    """`stitch_and_prune` with a detector's ``stitch_px``, ``min_windows`` and ``min_events``."""
    return stitch_and_prune(
        table, stitch_px=params.stitch_px, min_windows=params.min_windows, min_events=params.min_events
    )


def match_nearest(a: np.ndarray, b: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one nearest-neighbour matching of points ``a`` (N, 2) to ``b`` (M, 2) within the gate:
    the closest pair is matched first, then the closest of the rest ("closest wins").

    Returns the matched index pairs (ia, ib)."""
    if len(a) == 0 or len(b) == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    ia, ib = np.nonzero(d < gate_px)
    order = np.argsort(d[ia, ib], kind="stable")
    used_a, used_b = np.zeros(len(a), bool), np.zeros(len(b), bool)
    keep = []
    for i in order:
        if not used_a[ia[i]] and not used_b[ib[i]]:
            used_a[ia[i]] = used_b[ib[i]] = True
            keep.append(i)
    keep = np.asarray(keep, np.int64)
    return ia[keep], ib[keep]


class ClusterBook:
    """The global clusters, built window by window.

    Each window adds its local clusters at once: matched ones continue a live global cluster (one
    of the previous window), the others start new ones. Rows are kept as arrays (cluster id, t in
    us, x, y, weight, window) and turned into the cluster table at the end.
    """

    def __init__(self) -> None:
        self._parts: list[tuple[np.ndarray, ...]] = []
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
        self._parts.append(
            (
                ids[label],
                np.asarray(t_us, np.float64),
                np.asarray(x, float),
                np.asarray(y, float),
                np.asarray(weight, float),
                np.full(len(label), window, np.int64),
            )
        )
        self._live_ids, self._live_pos, self._live_window = (
            ids,
            np.asarray(centres, float).reshape(-1, 2),
            window,
        )

    @property
    def last_ids(self) -> np.ndarray:
        """Global ids of the local clusters of the window added last, in local order."""
        return self._live_ids

    def table(self, kind: str) -> pd.DataFrame:
        """The cluster table (t in s) with an extra ``window`` column, rows in the order added."""
        if not self._parts:
            cols = [np.empty(0, np.int64)] + [np.empty(0)] * 4 + [np.empty(0, np.int64)]
        else:
            cols = [np.concatenate(c) for c in zip(*self._parts, strict=True)]
        return pd.DataFrame(
            {
                "cluster_id": cols[0],
                "t": cols[1] * 1e-6,
                "x": cols[2],
                "y": cols[3],
                "weight": cols[4],
                "kind": np.full(len(cols[0]), kind, dtype=object),
                "window": cols[5],
            }
        )


def stitch_and_prune(
    table: pd.DataFrame, *, stitch_px: float, min_windows: int, min_events: int
) -> pd.DataFrame:
    """Join a cluster that ends to one that starts in the next window within ``stitch_px`` (closest
    first, one-to-one, chains allowed), then drop clusters with fewer than ``min_windows`` windows
    or fewer than ``min_events`` rows. Cluster ids are renumbered 0 .. n-1 in order of appearance."""
    if len(table) == 0:
        return table
    g = table.groupby("cluster_id", sort=True)
    first_w, last_w = g["window"].min(), g["window"].max()
    ids = first_w.index.to_numpy()

    def position_in(window_of: pd.Series) -> np.ndarray:  # median (x, y) of each cluster in one window
        rows = table[table["window"].to_numpy() == window_of.reindex(table["cluster_id"]).to_numpy()]
        return rows.groupby("cluster_id")[["x", "y"]].median().reindex(ids).to_numpy()

    end_pos, start_pos = position_in(last_w), position_in(first_w)
    # Candidates: B starts in the window right after A ends, within stitch_px. One KD-tree query
    # over (x, y, window * stride), stride > stitch_px, pairs only ends and starts of one boundary
    # (an all-pairs matrix over thousands of clusters would not fit in memory).
    stride = 4.0 * stitch_px
    ends = np.column_stack([end_pos, (last_w.to_numpy() + 1) * stride])
    starts = np.column_stack([start_pos, first_w.to_numpy() * stride])
    found = cKDTree(ends).sparse_distance_matrix(cKDTree(starts), stitch_px, output_type="ndarray")
    ia, ib = found["i"].astype(np.int64), found["j"].astype(np.int64)
    same = last_w.to_numpy()[ia] + 1 == first_w.to_numpy()[ib]
    ia, ib = ia[same], ib[same]
    pair_d = np.hypot(end_pos[ia, 0] - start_pos[ib, 0], end_pos[ia, 1] - start_pos[ib, 1])
    ia, ib, pair_d = ia[pair_d < stitch_px], ib[pair_d < stitch_px], pair_d[pair_d < stitch_px]
    parent = {int(c): int(c) for c in ids}
    used_a, used_b = set(), set()
    for i in np.argsort(pair_d, kind="stable"):
        a, b = int(ids[ia[i]]), int(ids[ib[i]])
        if a not in used_a and b not in used_b:
            used_a.add(a)
            used_b.add(b)
            parent[b] = a

    def root(c: int) -> int:
        while parent[c] != c:
            c = parent[c]
        return c

    merged = table["cluster_id"].map({c: root(c) for c in parent}).to_numpy()
    table = table.assign(cluster_id=merged)
    g = table.groupby("cluster_id")
    keep = (g["window"].nunique() >= min_windows) & (g.size() >= min_events)
    table = table[table["cluster_id"].isin(keep.index[keep.to_numpy()])]
    new_ids = {c: i for i, c in enumerate(pd.unique(table["cluster_id"]))}
    return table.assign(cluster_id=table["cluster_id"].map(new_ids).astype(np.int64)).reset_index(drop=True)
