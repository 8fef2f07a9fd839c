"""The DBSCAN detector (STELLA's default): per window, DBSCAN on event positions.

DBSCAN runs on the pixel grid (`pixel_grid.PixelGrid.dbscan`), equal to scikit-learn's on the
events and about a hundred times faster per window; see that module for why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.grid.plugins import Detector, Range, check_fields, param

from .pixel_grid import _dbscan, disc_offsets
from .scheme import (
    compiled_detection,
    emit_rows,
    match_nearest_compiled,
    median_by_group,
    pixel_keys,
    row_buffers,
)

__all__ = ["DbscanDetector", "DbscanParams", "SchemeParams"]


@dataclass(frozen=True)
class SchemeParams:
    """The time-stepping scheme's parameters, shared by the event-cluster detectors."""

    dt_s: float = param(2e-3, "s", "window length", search=Range(5e-4, 4e-3, log=True))
    match_px: float = param(
        7.5, "px", "gate for continuing a live cluster with a local one", search=Range(3.0, 15.0)
    )
    stitch_px: float = param(
        5.0, "px", "gate for joining a cluster's end to another's start", search=Range(1.0, 12.0)
    )
    min_windows: int = param(3, "windows", "clusters seen in fewer windows are dropped", search=Range(1, 8))
    min_events: int = param(20, "events", "clusters with fewer events are dropped", search=Range(5, 60))
    on_only: bool = param(True, "", "use ON events only, as the paper does")

    def __post_init__(self) -> None:
        check_fields(
            self, positive=("dt_s", "match_px", "stitch_px"), at_least_one=("min_windows", "min_events")
        )
        if self.dt_s * 1e6 < 1:
            raise ValueError(f"dt_s must be at least 1 us; got {self.dt_s!r}")


@dataclass(frozen=True)
class DbscanParams(SchemeParams):
    eps_px: float = param(4.0, "px", "DBSCAN neighbourhood radius", search=Range(2.0, 8.0))
    min_samples: int = param(7, "events", "DBSCAN core-point neighbourhood size", search=Range(3, 15))

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("eps_px",), at_least_one=("min_samples",))


class DbscanDetector(Detector):
    """DBSCAN per window; each local cluster continues the nearest live cluster within match_px
    (closest pairs first, one-to-one) or starts a new one. Output kind 'events'."""

    name = "dbscan"
    description = "DBSCAN per window, local clusters matched to live ones by nearest neighbour"
    Params = DbscanParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        dxs, dys = disc_offsets(p.eps_px)

        def window_rows(stream, start, end, _):
            keys = pixel_keys(stream)
            args = (dxs, dys, p.min_samples, p.match_px, stream.width, stream.height)
            return _dbscan_rows(keys, stream.x, stream.y, start, end, *args)

        return compiled_detection(events, p, window_rows)


# The window loop, compiled: per window, DBSCAN's labels and medians and `scheme.match_nearest` as
# numpy and scipy calls cost about 3 ms, 3 s of a full abc sequence; here the same steps in the
# same order.


@numba.njit(cache=True)
def window_dbscan(keys, x, y, dxs, dys, min_samples, width, height, index):
    """DBSCAN of one window's events at pixels ``keys`` (`pixel_grid.PixelGrid.dbscan`): labels per
    event (-1 noise, else 0 .. n-1), n, and the median x and y of each cluster's events."""
    # The distinct pixels (sorted), each event's pixel, and the events per pixel.
    order = np.argsort(keys)
    pixels = np.empty(len(keys), np.int64)
    events_at = np.zeros(len(keys))
    pixel_of = np.empty(len(keys), np.int64)
    n_pixels = 0
    for e in order:
        if n_pixels == 0 or keys[e] != pixels[n_pixels - 1]:
            pixels[n_pixels] = keys[e]
            n_pixels += 1
        pixel_of[e] = n_pixels - 1
        events_at[n_pixels - 1] += 1.0
    pixel_labels, n = _dbscan(
        pixels[:n_pixels], events_at[:n_pixels], float(min_samples), dxs, dys, width, height, index
    )
    labels = pixel_labels[pixel_of]
    return labels, n, median_by_group(labels, x, n), median_by_group(labels, y, n)


@numba.njit(cache=True)
def _dbscan_rows(keys, x, y, start, end, dxs, dys, min_samples, match_px, width, height):
    """The rows of every window: (event index, cluster id, window offset), in window order and,
    within a window, in event order. ``keys`` are the events' pixels, sorted by time; window w
    holds the events start[w] .. end[w] - 1."""
    index = np.full(width * height, -1, np.int32)
    rows = row_buffers(len(keys))
    m, next_id = 0, 0
    live_ids, live_x, live_y, live_window = np.empty(0, np.int64), np.empty(0), np.empty(0), -2
    for w in range(len(start)):
        a, b = start[w], end[w]
        if b - a < min_samples:
            continue
        labels, n, cx, cy = window_dbscan(
            keys[a:b], x[a:b], y[a:b], dxs, dys, min_samples, width, height, index
        )
        if n == 0:
            continue
        if live_window != w - 1:
            live_ids, live_x, live_y = np.empty(0, np.int64), np.empty(0), np.empty(0)
        ids = np.full(n, -1, np.int64)
        i_local, i_live = match_nearest_compiled(cx, cy, live_x, live_y, match_px)
        ids[i_local] = live_ids[i_live]
        for c in range(n):  # the rest start new clusters, in local order
            if ids[c] < 0:
                ids[c] = next_id
                next_id += 1
        m = emit_rows(rows, m, a, labels, ids, w)
        live_ids, live_x, live_y, live_window = ids, cx, cy, w
    return rows[0][:m], rows[1][:m], rows[2][:m]
