"""The DBSCAN detector (STELLA's default): per window, scikit-learn DBSCAN on event positions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.cluster import DBSCAN

from stella_bench.events import EventStream
from stella_bench.plugins import Detector, check_fields, param

from .scheme import ClusterBook, group_median, match_nearest, prune, scheme_windows

__all__ = ["DbscanDetector", "DbscanParams", "SchemeParams"]


@dataclass(frozen=True)
class SchemeParams:
    """The time-stepping scheme's parameters, shared by the event-cluster detectors."""

    dt_s: float = param(2e-3, "s", "window length")
    match_px: float = param(7.5, "px", "gate for continuing a live cluster with a local one")
    stitch_px: float = param(5.0, "px", "gate for joining a cluster's end to another's start")
    min_windows: int = param(3, "windows", "clusters seen in fewer windows are dropped")
    min_events: int = param(20, "events", "clusters with fewer events are dropped")
    on_only: bool = param(True, "", "use ON events only, as the paper does")

    def __post_init__(self) -> None:
        check_fields(
            self, positive=("dt_s", "match_px", "stitch_px"), at_least_one=("min_windows", "min_events")
        )
        if self.dt_s * 1e6 < 1:
            raise ValueError(f"dt_s must be at least 1 us; got {self.dt_s!r}")


@dataclass(frozen=True)
class DbscanParams(SchemeParams):
    eps_px: float = param(4.0, "px", "DBSCAN neighbourhood radius")
    min_samples: int = param(7, "events", "DBSCAN core-point neighbourhood size")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("eps_px",), at_least_one=("min_samples",))


def local_clusters(xy: np.ndarray, eps_px: float, min_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """DBSCAN labels (-1 noise, else 0 .. L-1) of points (N, 2) and the median (x, y) of each cluster."""
    labels = DBSCAN(eps=eps_px, min_samples=min_samples).fit_predict(xy)
    n = int(labels.max()) + 1 if len(labels) else 0
    keep = labels >= 0
    centres = np.column_stack(
        [group_median(labels[keep], xy[keep, 0], n), group_median(labels[keep], xy[keep, 1], n)]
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
        _, steps = scheme_windows(events, p)
        book = ClusterBook()
        for k, _, _, window in steps:
            if len(window) < p.min_samples:
                continue
            xy = np.column_stack([window.x, window.y]).astype(float)
            labels, centres = local_clusters(xy, p.eps_px, p.min_samples)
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
                xy[rows, 0],
                xy[rows, 1],
                np.ones(int(rows.sum())),
            )
        table = book.table("events")
        return prune(table, p)
