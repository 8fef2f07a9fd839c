"""The KD-tree detector: live clusters grab the events in a ball around their last position; the
events left over are clustered by DBSCAN into new clusters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from stella_bench.events import EventStream
from stella_bench.plugins import Detector, check_fields, param

from .dbscan import DbscanParams, local_clusters
from .scheme import ClusterBook, group_median, prune, scheme_windows

__all__ = ["KdtreeDetector", "KdtreeParams"]


@dataclass(frozen=True)
class KdtreeParams(DbscanParams):
    ball_extra_px: float = param(4.0, "px", "the ball radius is eps_px + this")
    min_ball_events: int = param(
        7, "events", "a live cluster continues with more events than this in its ball"
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, non_negative=("ball_extra_px",), at_least_one=("min_ball_events",))


def claim(xy: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """For each point (N, 2), the index of the nearest centre (L, 2) within ``radius``, or -1."""
    owner = np.full(len(xy), -1, np.int64)
    if len(xy) == 0 or len(centres) == 0:
        return owner
    balls = cKDTree(xy).query_ball_point(centres, radius)
    point = np.concatenate([np.asarray(b, np.int64) for b in balls])
    centre = np.repeat(np.arange(len(centres)), [len(b) for b in balls])
    if not len(point):
        return owner
    d = np.hypot(xy[point, 0] - centres[centre, 0], xy[point, 1] - centres[centre, 1])
    order = np.lexsort((d, point))  # per point, the nearest claiming centre first
    first = np.ones(len(order), bool)
    first[1:] = point[order][1:] != point[order][:-1]
    owner[point[order][first]] = centre[order][first]
    return owner


class KdtreeDetector(Detector):
    name = "kdtree"
    description = "live clusters continue with the events in a ball around them; the rest go to DBSCAN"
    Params = KdtreeParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        _, steps = scheme_windows(events, p)
        book = ClusterBook()
        radius = p.eps_px + p.ball_extra_px
        for k, _, _, window in steps:
            xy = np.column_stack([window.x, window.y]).astype(float)
            live_ids, live_pos = book.live(k)
            owner = claim(xy, live_pos, radius)
            counts = np.bincount(owner[owner >= 0], minlength=len(live_ids))
            kept = np.flatnonzero(counts > p.min_ball_events)
            owner = np.where(
                np.isin(owner, kept), owner, -1
            )  # a cluster too thin to continue frees its events
            local = np.full(len(xy), -1, np.int64)
            local[owner >= 0] = np.searchsorted(kept, owner[owner >= 0])
            mine = owner >= 0
            rank = np.searchsorted(kept, owner[mine])
            centres = list(
                np.column_stack(
                    [group_median(rank, xy[mine, 0], len(kept)), group_median(rank, xy[mine, 1], len(kept))]
                )
            )
            continues = list(live_ids[kept])
            rest = np.flatnonzero(owner < 0)
            if len(rest) >= p.min_samples:
                labels, new_centres = local_clusters(xy[rest], p.eps_px, p.min_samples)
                local[rest[labels >= 0]] = len(kept) + labels[labels >= 0]
                centres += list(new_centres)
                continues += [-1] * len(new_centres)
            rows = local >= 0
            if not rows.any():
                continue
            book.add_window(
                k,
                local[rows],
                np.array(centres).reshape(-1, 2),
                np.array(continues, np.int64),
                window.t[rows],
                xy[rows, 0],
                xy[rows, 1],
                np.ones(int(rows.sum())),
            )
        table = book.table("events")
        return prune(table, p)
