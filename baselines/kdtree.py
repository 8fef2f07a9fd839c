"""The KD-tree detector: live clusters grab the events in a ball around their last position; the
events left over are clustered by DBSCAN into new clusters.

STELLA queries a KD-tree for each ball; here the balls are walked on the pixel grid
(`pixel_grid.PixelGrid.claim`), which gives the same events without building a tree per window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.grid.plugins import Detector, Range, check_fields, param

from .dbscan import DbscanParams, local_clusters
from .pixel_grid import PixelGrid
from .scheme import ClusterBook, group_median, prune, scheme_windows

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


def claim(grid: PixelGrid, x: np.ndarray, y: np.ndarray, centres: np.ndarray, radius_px: float) -> np.ndarray:
    """For each event at integer pixel (x, y), the index of the nearest centre (L, 2) within
    ``radius_px`` (inclusive; ties to the lower index), or -1."""
    if len(x) == 0 or len(centres) == 0:
        return np.full(len(x), -1, np.int64)
    keys, pixel_of = np.unique(grid.keys(x, y), return_inverse=True)
    return grid.claim(keys, centres, radius_px)[pixel_of]


class KdtreeDetector(Detector):
    name = "kdtree"
    description = "live clusters continue with the events in a ball around them; the rest go to DBSCAN"
    Params = KdtreeParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        stream, steps = scheme_windows(events, p)
        book, grid = ClusterBook(len(stream)), PixelGrid(events.width, events.height)
        radius = p.eps_px + p.ball_extra_px
        for k, _, _, window in steps:
            live_ids, live_pos = book.live(k)
            owner = claim(grid, window.x, window.y, live_pos, radius)
            counts = np.bincount(owner[owner >= 0], minlength=len(live_ids))
            kept = np.flatnonzero(counts > p.min_ball_events)
            owner = np.where(
                np.isin(owner, kept), owner, -1
            )  # a cluster too thin to continue frees its events
            local = np.full(len(window), -1, np.int64)
            local[owner >= 0] = np.searchsorted(kept, owner[owner >= 0])
            mine = owner >= 0
            rank = np.searchsorted(kept, owner[mine])
            centres = [
                np.column_stack(
                    [
                        group_median(rank, window.x[mine], len(kept)),
                        group_median(rank, window.y[mine], len(kept)),
                    ]
                )
            ]
            continues = [live_ids[kept]]
            rest = np.flatnonzero(owner < 0)
            if len(rest) >= p.min_samples:
                labels, new_centres = local_clusters(
                    grid, window.x[rest], window.y[rest], p.eps_px, p.min_samples
                )
                local[rest[labels >= 0]] = len(kept) + labels[labels >= 0]
                centres.append(new_centres)
                continues.append(np.full(len(new_centres), -1, np.int64))
            rows = local >= 0
            if not rows.any():
                continue
            book.add_window(
                k,
                local[rows],
                np.vstack(centres),
                np.concatenate(continues),
                window.t[rows],
                window.x[rows].astype(float),
                window.y[rows].astype(float),
                np.ones(int(rows.sum())),
            )
        return prune(book.take_columns(), "events", p)
