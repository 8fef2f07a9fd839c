"""The pixelwise-extension detector: connected regions of active pixels, continued by overlap.

Per window of dt, extended backwards by ``overlap`` x dt: the mask of pixels with at least one
event, connected regions (4-connected by default, ``connectivity``) of at least ``min_pixels``
pixels. A region continues the clusters whose
active pixels of the previous window it overlaps; a region overlapping several is split among them
pixel by pixel by the nearest previous centre; a region without overlap starts a new cluster. The
window's own events (not the extension's) on a region's pixels belong to its cluster.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.grid.plugins import Detector, Range, check_fields, param

from .dbscan import SchemeParams
from .pixel_grid import PixelGrid
from .scheme import ClusterBook, prune, scheme_windows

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
        stream, steps = scheme_windows(events, p)
        grid = PixelGrid(stream.width, stream.height)
        extend = round(p.overlap * p.dt_s * 1e6)
        book = ClusterBook()
        # The previous window's region pixels, their clusters, and the clusters' centres.
        owned_keys, owners, centre = np.empty(0, np.int64), np.empty(0, np.int64), {}
        previous_window = -2
        for k, t0, t1, window in steps:
            extended = stream.window(t0 - extend, t1)
            active = grid.distinct(grid.keys(extended.x, extended.y))
            labels, n = grid.components(active, p.connectivity)
            big = np.bincount(labels, minlength=n) >= p.min_pixels
            pixels = active[big[labels]]
            if previous_window != k - 1:
                owned_keys, owners = np.empty(0, np.int64), np.empty(0, np.int64)
            previous_window = k
            if not len(pixels):
                owned_keys, owners = np.empty(0, np.int64), np.empty(0, np.int64)
                continue
            region = labels[big[labels]]
            before = grid.values_at(owned_keys, owners, pixels)
            cluster = self._continued(region, before, pixels, stream.width, n, centre)
            # Regions without overlap: one new cluster each (local ids below the global ones).
            local_keys = np.where(cluster >= 0, cluster, -1 - region)
            keys, local = np.unique(local_keys, return_inverse=True)
            continues = np.where(keys >= 0, keys, -1)
            px, py = grid.xy(pixels)
            centres = np.column_stack(
                [np.bincount(local, px) / np.bincount(local), np.bincount(local, py) / np.bincount(local)]
            )
            # This window's own events on the regions' pixels.
            row_local = grid.values_at(pixels, local, grid.keys(window.x, window.y))
            rows = row_local >= 0
            book.add_window(
                k,
                row_local[rows],
                centres,
                continues,
                window.t[rows],
                window.x[rows].astype(float),
                window.y[rows].astype(float),
                np.ones(int(rows.sum())),
            )
            owned_keys, owners = pixels, book.last_ids[local]
            centre = dict(zip(book.last_ids.tolist(), centres.tolist(), strict=True))
        return prune(book.columns(), "events", p)

    @staticmethod
    def _continued(region, before, pixels, width, n_labels, centre) -> np.ndarray:
        """Per pixel of this window's regions, the previous cluster it continues, or -1.

        A region continues the previous clusters whose active pixels it overlaps. When several
        regions overlap one previous cluster (it split), the one overlapping most continues it.
        A region overlapping several is split among them, pixel by pixel, by nearest centre."""
        cluster = np.full(len(pixels), -1, np.int64)
        overlap = before >= 0
        if not overlap.any():
            return cluster
        # Distinct (region, previous cluster) pairs, packed in one int64 (unique over rows is slow).
        packed, count = np.unique((region[overlap] << 32) | before[overlap], return_counts=True)
        pairs = np.column_stack([packed >> 32, packed & 0xFFFFFFFF])
        # Each previous cluster goes to its largest overlapping region only.
        order = np.lexsort((-count, pairs[:, 1]))
        first = np.ones(len(order), bool)
        first[1:] = pairs[order[1:], 1] != pairs[order[:-1], 1]
        pairs = pairs[order[first]]
        regions_with, n_parents = np.unique(pairs[:, 0], return_counts=True)
        parent_of = np.full(n_labels, -1, np.int64)
        singles = np.isin(pairs[:, 0], regions_with[n_parents == 1])
        parent_of[pairs[singles, 0]] = pairs[singles, 1]
        cluster = parent_of[region]
        for r in regions_with[n_parents > 1]:  # rare: particles meeting
            parents = pairs[pairs[:, 0] == r, 1]
            at = np.flatnonzero(region == r)
            px, py = pixels[at] % width, pixels[at] // width
            centres = np.array([centre[c] for c in parents])
            nearest = np.argmin(
                np.hypot(px[:, None] - centres[None, :, 0], py[:, None] - centres[None, :, 1]), axis=1
            )
            cluster[at] = parents[nearest]
        return cluster
