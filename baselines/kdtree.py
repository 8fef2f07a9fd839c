"""The KD-tree detector: live clusters grab the events in a ball around their last position; the
events left over are clustered by DBSCAN into new clusters.

STELLA queries a KD-tree for each ball; here the balls are walked on the pixel grid
(`pixel_grid.PixelGrid.claim`), which gives the same events without building a tree per window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.plugins import Detector, Range, check_fields, param

from .dbscan import DbscanParams, distinct_pixels, pixel_medians, window_dbscan
from .pixel_grid import _claim, disc_offsets
from .scheme import compiled_detection, emit_rows, pixel_keys, row_buffers

__all__ = ["KdtreeDetector", "KdtreeParams"]


@dataclass(frozen=True)
class KdtreeParams(DbscanParams):
    ball_extra_px: float = param(4.0, "px", "the ball radius is eps_px + this", search=Range(0.0, 8.0))
    min_ball_events: int = param(
        7, "events", "a live cluster continues with more events than this in its ball", search=Range(2, 15)
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, non_negative=("ball_extra_px",), at_least_one=("min_ball_events",))


class KdtreeDetector(Detector):
    name = "kdtree"
    description = "live clusters continue with the events in a ball around them; the rest go to DBSCAN"
    Params = KdtreeParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        dxs, dys = disc_offsets(p.eps_px)
        radius = float(p.eps_px + p.ball_extra_px)

        def window_rows(stream, start, end, _):
            keys = pixel_keys(stream)
            args = (dxs, dys, p.min_samples, radius, p.min_ball_events, stream.width, stream.height)
            return _kdtree_rows(keys, start, end, *args)

        return compiled_detection(events, p, window_rows)


# The window loop, compiled as the DBSCAN detector's is: the balls, the claim and DBSCAN on the
# rest, in the same steps and order as the numpy version it replaced.


@numba.njit(cache=True)
def _kdtree_rows(keys, start, end, dxs, dys, min_samples, radius, min_ball_events, width, height):
    """The rows of every window: (event index, cluster id, window offset), in window order and,
    within a window, in event order. ``keys`` are the events' pixels, sorted by time; window w
    holds the events start[w] .. end[w] - 1."""
    index = np.full(width * height, -1, np.int32)
    rows = row_buffers(len(keys))
    m, next_id = 0, 0
    live_ids, live_x, live_y, live_window = np.empty(0, np.int64), np.empty(0), np.empty(0), -2
    for w in range(len(start)):
        a, b = start[w], end[w]
        if live_window != w - 1:
            live_ids, live_x, live_y = np.empty(0, np.int64), np.empty(0), np.empty(0)
        # Each event goes to the nearest live cluster whose ball holds it.
        owner = np.full(b - a, -1, np.int64)
        if b > a and len(live_ids) > 0:
            pixels, events_at, pixel_of = distinct_pixels(keys[a:b], index)
            pixel_owner = _claim(pixels, live_x, live_y, radius, width, height, index)
            owner = pixel_owner[pixel_of]
        # A cluster with more than min_ball_events events continues; a thinner one frees them.
        count = np.zeros(len(live_ids), np.int64)
        for e in range(b - a):
            if owner[e] >= 0:
                count[owner[e]] += 1
        rank = np.full(len(live_ids), -1, np.int64)
        kept = np.flatnonzero(count > min_ball_events)
        rank[kept] = np.arange(len(kept))
        local = np.full(b - a, -1, np.int64)
        for e in range(b - a):
            if owner[e] >= 0:
                local[e] = rank[owner[e]]
        kx, ky = np.empty(0), np.empty(0)
        if len(kept):  # the continuing clusters' medians, from the pixels they claimed
            pixel_local = np.full(len(pixels), -1, np.int64)
            for i in range(len(pixels)):
                if pixel_owner[i] >= 0:
                    pixel_local[i] = rank[pixel_owner[i]]
            kx, ky = pixel_medians(pixels, events_at, pixel_local, len(kept), width)
        # The events left over: DBSCAN, its clusters new ones.
        rest = np.flatnonzero(local < 0)
        n_new, nx, ny = 0, np.empty(0), np.empty(0)
        if len(rest) >= min_samples:
            rest_keys = keys[a:b][rest]
            labels, n_new, nx, ny = window_dbscan(rest_keys, dxs, dys, min_samples, width, height, index)
            for j in range(len(rest)):
                if labels[j] >= 0:
                    local[rest[j]] = len(kept) + labels[j]
        if not np.any(local >= 0):
            continue
        ids = np.empty(len(kept) + n_new, np.int64)
        ids[: len(kept)] = live_ids[kept]
        for c in range(n_new):
            ids[len(kept) + c] = next_id
            next_id += 1
        m = emit_rows(rows, m, a, local, ids, w)
        live_ids = ids
        live_x, live_y = np.concatenate((kx, nx)), np.concatenate((ky, ny))
        live_window = w
    return rows[0][:m], rows[1][:m], rows[2][:m]
