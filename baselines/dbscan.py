"""The DBSCAN detector (STELLA's default): per window, DBSCAN on event positions.

DBSCAN runs on the pixel grid (`pixel_grid.PixelGrid.dbscan`), equal to scikit-learn's on the
events and about a hundred times faster per window; see that module for why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.grid.plugins import Detector, Range, check_fields, param

from .pixel_grid import PixelGrid
from .scheme import ClusterBook, group_median, match_nearest, prune, scheme_windows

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


def local_clusters(
    grid: PixelGrid, x: np.ndarray, y: np.ndarray, eps_px: float, min_samples: int
) -> tuple[np.ndarray, np.ndarray]:
    """DBSCAN labels (-1 noise, else 0 .. L-1) of events at integer pixels (x, y), (N,) each, and
    the median (x, y) of each cluster's events, (L, 2) px."""
    if len(x) == 0:
        return np.empty(0, np.int64), np.empty((0, 2))
    keys, pixel_of, events_at = np.unique(grid.keys(x, y), return_inverse=True, return_counts=True)
    pixel_labels, n = grid.dbscan(keys, events_at, eps_px, min_samples)
    labels = pixel_labels[pixel_of]
    keep = labels >= 0
    centres = np.column_stack(
        [
            group_median(labels[keep], np.asarray(x)[keep], n),
            group_median(labels[keep], np.asarray(y)[keep], n),
        ]
    )
    return labels, centres


class DbscanDetector(Detector):
    """DBSCAN per window; each local cluster continues the nearest live cluster within match_px
    (closest pairs first, one-to-one) or starts a new one. Output kind 'events'."""

    name = "dbscan"
    description = "DBSCAN per window, local clusters matched to live ones by nearest neighbour"
    Params = DbscanParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        stream, steps = scheme_windows(events, p)
        book, grid = ClusterBook(len(stream)), PixelGrid(events.width, events.height)
        for k, _, _, window in steps:
            if len(window) < p.min_samples:
                continue
            labels, centres = local_clusters(grid, window.x, window.y, p.eps_px, p.min_samples)
            if not len(centres):
                continue
            live_ids, live_pos = book.live(k)
            continues = np.full(len(centres), -1, np.int64)
            i_local, i_live = match_nearest(centres, live_pos, p.match_px)
            continues[i_local] = live_ids[i_live]
            rows = labels >= 0
            book.add_window(
                k,
                labels[rows],
                centres,
                continues,
                window.t[rows],
                window.x[rows].astype(float),
                window.y[rows].astype(float),
                np.ones(int(rows.sum())),
            )
        return prune(book.take_columns(), "events", p)
