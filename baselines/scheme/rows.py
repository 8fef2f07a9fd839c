"""The books the scheme keeps its rows in, window by window: the global clusters (`ClusterBook`)
and the row stores under them, each row held once."""

from __future__ import annotations

import numpy as np
import pandas as pd

from stella_bench.data.schema import CLUSTER_KINDS

__all__ = ["ClusterBook", "EdgeRows", "RowStore"]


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


def _joined(per_column: list[list[np.ndarray]]) -> list[np.ndarray]:
    """np.concatenate of each column's parts, each column's parts released once it is joined."""
    out = []
    for i in range(len(per_column)):
        out.append(np.concatenate(per_column[i]))
        per_column[i] = None
    return out
