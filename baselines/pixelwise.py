"""The pixelwise-extension detector: connected regions of active pixels, continued by overlap.

Per window of dt, extended backwards by ``overlap`` x dt: the mask of pixels with at least one
event, connected regions (4-connected by default, ``connectivity``) of at least ``min_pixels``
pixels. A region continues the clusters whose
active pixels of the previous window it overlaps; a region overlapping several is split among them
pixel by pixel by the nearest previous centre; a region without overlap starts a new cluster. The
window's own events (not the extension's) on a region's pixels belong to its cluster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from stella_bench._sort import pair_order
from stella_bench.data.events import EventStream
from stella_bench.plugins import Detector, Range, check_fields, param

from .dbscan import SchemeParams
from .pixel_grid import EIGHT, FOUR, _components, _distinct, _values_at
from .scheme import compiled_detection, emit_rows, pixel_keys, row_buffers

__all__ = ["PixelwiseDetector", "PixelwiseParams"]


@dataclass(frozen=True)
class PixelwiseParams(SchemeParams):
    overlap: float = param(
        0.4, "", "backward extension of each window, as a fraction of dt", search=Range(0.0, 0.9)
    )
    min_pixels: int = param(5, "px", "regions need at least this many active pixels", search=Range(1, 15))
    # A spot that crosses a pixel faster than the refractory period leaves one event per pixel: a
    # diagonal trail of pixels that touch only at their corners (the disc's outer rings at 25 Hz
    # and more). 4 keeps the abc results; the disc's settings choose 8.
    connectivity: int = param(4, "", "active pixels connect through sides (4) or sides and corners (8)")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 <= self.overlap < 1:
            raise ValueError(f"overlap must lie in [0, 1); got {self.overlap!r}")
        if self.connectivity not in (4, 8):
            raise ValueError(f"connectivity must be 4 or 8; got {self.connectivity!r}")
        check_fields(self, at_least_one=("min_pixels",))


class PixelwiseDetector(Detector):
    name = "pixelwise"
    description = "active-pixel regions per window (extended backwards), continued by pixel overlap"
    Params = PixelwiseParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        dxs, dys = {4: FOUR, 8: EIGHT}[p.connectivity]

        def window_rows(stream, start, end, extended):
            keys = pixel_keys(stream)
            return _pixelwise_rows(
                keys, start, end, extended, p.min_pixels, dxs, dys, stream.width, stream.height
            )

        return compiled_detection(events, p, window_rows, round(p.overlap * p.dt_s * 1e6))


# The detector's window loop, compiled: per window it handles a few thousand pixels, and as numpy
# calls (distinct pixels, regions, overlaps, unique ids, centres) it cost 2-3 ms a window, 2.5 s of
# a full abc sequence; here the same steps, in the same order, give the same rows.


@numba.njit(cache=True)
def _pixelwise_rows(keys, start, end, extended, min_pixels, dxs, dys, width, height):
    """The rows of every window: (event index, cluster id, window offset), in window order and,
    within a window, in event order.

    ``keys`` are the events' pixels (y * width + x), sorted by time; window w holds the events
    start[w] .. end[w] - 1 and its extension those from extended[w]."""
    index = np.full(width * height, -1, np.int32)
    rows = row_buffers(len(keys))
    m, next_id = 0, 0
    # The previous window's region pixels and their clusters, and its clusters' ids and centres.
    owned, owners = np.empty(0, np.int64), np.empty(0, np.int64)
    ids, cx, cy = np.empty(0, np.int64), np.empty(0), np.empty(0)
    slot_of_id = np.full(1024, -1, np.int64)  # `_window_clusters`' scratch, one slot per cluster id
    for w in range(len(start)):
        active = _distinct(keys[extended[w] : end[w]], index)
        labels, n = _components(active, np.ones(len(active), np.bool_), dxs, dys, width, height, index)
        size = np.zeros(n, np.int64)
        for i in range(len(active)):
            size[labels[i]] += 1
        big = np.zeros(len(active), np.bool_)
        for i in range(len(active)):
            big[i] = size[labels[i]] >= min_pixels
        pixels, region = active[big], labels[big]
        if len(pixels) == 0:
            owned, owners = np.empty(0, np.int64), np.empty(0, np.int64)
            continue
        before = _values_at(owned, owners, pixels, -1, index)
        cluster = _continued(region, before, pixels, width, n, ids, cx, cy)
        # Regions without overlap start one new cluster each; the window's clusters in the order of
        # np.unique over (continued id, or -1 - region): new ones first, by region descending.
        if len(slot_of_id) <= next_id:  # room for every id so far, doubled so that growing is rare
            slot_of_id = np.full(max(2 * len(slot_of_id), next_id + 1), -1, np.int64)
        unique, local = _window_clusters(cluster, region, n, slot_of_id)
        ids = np.empty(len(unique), np.int64)
        for j in range(len(unique)):
            if unique[j] >= 0:
                ids[j] = unique[j]
            else:
                ids[j] = next_id
                next_id += 1
        sx, sy = np.zeros(len(unique)), np.zeros(len(unique))
        count = np.zeros(len(unique), np.int64)
        for i in range(len(pixels)):
            sx[local[i]] += pixels[i] % width
            sy[local[i]] += pixels[i] // width
            count[local[i]] += 1
        cx, cy = sx / count, sy / count
        # This window's own events on the regions' pixels.
        row_local = _values_at(pixels, local, keys[start[w] : end[w]], -1, index)
        m = emit_rows(rows, m, start[w], row_local, ids, w)
        owned, owners = pixels, ids[local]
    return rows[0][:m], rows[1][:m], rows[2][:m]


@numba.njit(cache=True)
def _window_clusters(cluster, region, n_labels, slot_of_id):
    """A window's clusters and each pixel's among them: ``np.unique(keys)`` and
    ``np.searchsorted(unique, keys)`` for ``keys = where(cluster >= 0, cluster, -1 - region)``.

    Why not those: numba's np.unique sorts every pixel of the window (a few thousand) where only
    its few hundred distinct keys need sorting; on a full abc sequence the window loop took 0.73 s
    with them, 0.47 s so. The distinct keys are found by marking: a
    continued id in ``slot_of_id`` (one slot per id so far, all -1, left so), a new region in a
    slot per label (``n_labels``)."""
    new_slot = np.full(n_labels, -1, np.int64)
    distinct = np.empty(len(cluster), np.int64)
    n = 0
    for i in range(len(cluster)):
        c = cluster[i]
        if c >= 0:
            if slot_of_id[c] < 0:
                slot_of_id[c] = 0
                distinct[n] = c
                n += 1
        elif new_slot[region[i]] < 0:
            new_slot[region[i]] = 0
            distinct[n] = -1 - region[i]
            n += 1
    unique = np.sort(distinct[:n])
    for j in range(n):
        if unique[j] >= 0:
            slot_of_id[unique[j]] = j
        else:
            new_slot[-1 - unique[j]] = j
    local = np.empty(len(cluster), np.int64)
    for i in range(len(cluster)):
        c = cluster[i]
        local[i] = slot_of_id[c] if c >= 0 else new_slot[region[i]]
    for j in range(n):
        if unique[j] >= 0:
            slot_of_id[unique[j]] = -1
    return unique, local


@numba.njit(cache=True)
def _continued(region, before, pixels, width, n_labels, ids, cx, cy):
    """Per pixel of this window's regions, the previous cluster it continues, or -1.

    A region continues the previous clusters whose active pixels it overlaps (``before``: each
    pixel's previous cluster, or -1). When several regions overlap one previous cluster (it
    split), the one overlapping most continues it (ties to the lower region). A region overlapping
    several is split among them, pixel by pixel, by the nearest of their centres (``ids``, ``cx``,
    ``cy``: the previous window's clusters; ties to the lower id)."""
    cluster = np.full(len(pixels), -1, np.int64)
    overlap = np.flatnonzero(before >= 0)
    if len(overlap) == 0:
        return cluster
    # Distinct (region, previous cluster) pairs and their pixel counts, from one sort of packed keys.
    # (A counting pass by region, then an insertion sort within each region's run, nearly always
    # of equal keys: a fifth of np.sort's time on a window's 4,000 overlapping pixels, 0.034 ms.)
    over_region, over_before = region[overlap], before[overlap]
    packed = ((over_region << 32) | over_before)[pair_order(over_region, over_before, n_labels)]
    first = np.ones(len(packed), np.bool_)
    first[1:] = packed[1:] != packed[:-1]
    pairs = packed[first]
    count = np.diff(np.append(np.flatnonzero(first), len(packed)))
    pair_region, pair_parent = pairs >> 32, pairs & 0xFFFFFFFF
    # Each previous cluster goes to its largest overlapping region: by parent, then count
    # descending, then region (a stable sort of pairs already in region order).
    order = np.argsort((pair_parent << 32) | (0x7FFFFFFF - count), kind="mergesort")
    win_region = np.empty(len(order), np.int64)
    win_parent = np.empty(len(order), np.int64)
    n_parents = np.zeros(n_labels, np.int64)
    n_win, last = 0, -1
    for o in order:
        if pair_parent[o] != last:
            last = pair_parent[o]
            win_region[n_win], win_parent[n_win] = pair_region[o], last
            n_parents[pair_region[o]] += 1
            n_win += 1
    parent_of = np.full(n_labels, -1, np.int64)
    for v in range(n_win):
        if n_parents[win_region[v]] == 1:
            parent_of[win_region[v]] = win_parent[v]
    for i in range(len(pixels)):
        cluster[i] = parent_of[region[i]]
    for v in range(n_win):  # rare: particles meeting
        r = win_region[v]
        if n_parents[r] < 2 or parent_of[r] == -2:
            continue
        parent_of[r] = -2  # done
        parents = win_parent[:n_win][win_region[:n_win] == r]
        px, py = np.empty(len(parents)), np.empty(len(parents))
        for j in range(len(parents)):
            at = np.flatnonzero(ids == parents[j])[0]
            px[j], py[j] = cx[at], cy[at]
        for i in range(len(pixels)):
            if region[i] == r:
                best, nearest = np.inf, -1
                for j in range(len(parents)):
                    d = math.hypot(pixels[i] % width - px[j], pixels[i] // width - py[j])
                    if d < best:
                        best, nearest = d, j
                cluster[i] = parents[nearest]
    return cluster
