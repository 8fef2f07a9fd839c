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
from stella_bench.plugins import Detector, Range, check_fields, param

from .pixel_grid import _dbscan, disc_offsets
from .scheme import (
    compiled_detection,
    emit_rows,
    match_nearest_compiled,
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
            return _dbscan_rows(keys, start, end, *args)

        return compiled_detection(events, p, window_rows)


# The window loop, compiled: per window, DBSCAN's labels and medians and `scheme.match_nearest` as
# numpy and scipy calls cost about 3 ms, 3 s of a full abc sequence; here the same steps in the
# same order.


@numba.njit(cache=True)
def window_dbscan(keys, dxs, dys, min_samples, width, height, index):
    """DBSCAN of one window's events at pixels ``keys`` (`pixel_grid.PixelGrid.dbscan`): labels per
    event (-1 noise, else 0 .. n-1), n, and the median x and y of each cluster's events."""
    pixels, events_at, pixel_of = distinct_pixels(keys, index)
    pixel_labels, n = _dbscan(pixels, events_at, float(min_samples), dxs, dys, width, height, index)
    cx, cy = pixel_medians(pixels, events_at, pixel_labels, n, width)
    return pixel_labels[pixel_of], n, cx, cy


@numba.njit(cache=True)
def distinct_pixels(keys, index):
    """The distinct pixels of ``keys`` (ascending), each event's pixel (an index into them) and the
    events at each pixel (float). ``index`` (the dense index image, all -1) is left all -1.

    Only the distinct pixels are sorted (about half of a window's events): sorting the events
    themselves was a fifth of DBSCAN's window on a full abc sequence."""
    distinct = np.empty(len(keys), np.int64)
    n = 0
    for e in range(len(keys)):
        if index[keys[e]] < 0:
            index[keys[e]] = 0
            distinct[n] = keys[e]
            n += 1
    pixels = np.sort(distinct[:n])
    for i in range(n):
        index[pixels[i]] = i
    pixel_of = np.empty(len(keys), np.int64)
    events_at = np.zeros(n)
    for e in range(len(keys)):
        i = index[keys[e]]
        pixel_of[e] = i
        events_at[i] += 1.0
    for i in range(n):
        index[pixels[i]] = -1
    return pixels, events_at, pixel_of


@numba.njit(cache=True)
def pixel_medians(pixels, events_at, labels, n, width):
    """`median_by_group` of the events' x and y by cluster, from the pixels they sit on: pixel i
    (key y * width + x, ascending) holds ``events_at[i]`` events of cluster ``labels[i]`` (-1:
    none). The same medians (the same float operations on the same two middle values), found from
    the pixels' counts instead of by sorting every event twice."""
    # Each cluster's pixels in raster order (a stable counting sort by label): y never falls.
    start = np.zeros(n + 1, np.int64)
    for i in range(len(pixels)):
        if labels[i] >= 0:
            start[labels[i] + 1] += 1
    for g in range(n):
        start[g + 1] += start[g]
    by_label = np.empty(start[n], np.int64)
    at = start[:-1].copy()
    for i in range(len(pixels)):
        g = labels[i]
        if g >= 0:
            by_label[at[g]] = i
            at[g] += 1
    ys = pixels[by_label] // width
    # x rises within a cluster once its pixels are sorted by (cluster, x).
    by_x = by_label[np.argsort((labels[by_label] << 32) | (pixels[by_label] % width))]
    xs = pixels[by_x] % width
    return (
        _counted_medians(start, xs, events_at[by_x]),
        _counted_medians(start, ys, events_at[by_label]),
    )


@numba.njit(cache=True)
def _counted_medians(start, values, counts):
    """Per group g (entries start[g] .. start[g + 1] - 1, values not falling, counts[j] copies of
    values[j]): 0.5 (v[lo] + v[hi]) of the group's m copies, lo = (m - 1) // 2, hi = m // 2; NaN
    for an empty group."""
    out = np.full(len(start) - 1, np.nan)
    for g in range(len(start) - 1):
        a, b = start[g], start[g + 1]
        m = 0
        for j in range(a, b):
            m += np.int64(counts[j])
        if m == 0:
            continue
        lo, hi = (m - 1) // 2, m // 2
        v_lo = v_hi = -1
        seen = 0
        for j in range(a, b):
            seen += np.int64(counts[j])
            if v_lo < 0 and seen > lo:
                v_lo = values[j]
            if seen > hi:
                v_hi = values[j]
                break
        out[g] = 0.5 * (float(v_lo) + float(v_hi))
    return out


@numba.njit(cache=True)
def _dbscan_rows(keys, start, end, dxs, dys, min_samples, match_px, width, height):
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
        labels, n, cx, cy = window_dbscan(keys[a:b], dxs, dys, min_samples, width, height, index)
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
