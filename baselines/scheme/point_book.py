"""Point detections matched window to window, and the events under each: the image and learned
detectors' shared bookkeeping (`DetectionBook`)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from stella_bench.data.schema import CLUSTER_KINDS

from .matching import match_hungarian
from .pruning import prune
from .rows import ClusterBook, EdgeRows, RowStore, _joined

__all__ = ["DetectionBook"]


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
