"""The image-based detector (the paper's pseudo-frame pipeline).

Per window of dt: pseudo-frame (255 where an event fell, 1 elsewhere), a normalised disc
(circular averaging) filter of radius ``disc_radius_px``, Otsu's threshold, 8-connected
components, regions of more than ``min_area_px`` pixels; the region's centroid at the window's
centre time is the detection.

The filter, the threshold and the labelling are computed sparsely (`pixel_grid`): the filtered
frame is 1 + 254 c / K at a pixel that c of the disc's K pixels cover with events, and exactly 1
everywhere else, so Otsu's threshold follows from the covered pixels' counts and the number of
untouched ones. Outside the sensor the pseudo-frame counts as background (1), and Otsu works on
the K + 1 exact grey levels rather than their 8-bit roundings.

Detections are matched frame to frame by a Hungarian assignment within ``match_px``. The events
inside each region stay with the cluster (kind 'events') for the position correction; trackers
measure the detections (kind 'points').
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from stella_bench.events import EventStream
from stella_bench.plugins import Detector, check_fields, param
from stella_bench.schema import CLUSTER_KINDS

from .dbscan import SchemeParams
from .pixel_grid import PixelGrid
from .scheme import ClusterBook, pairs_within, prune, scheme_windows

__all__ = ["ImageDetector", "ImageParams", "match_hungarian"]


@dataclass(frozen=True)
class ImageParams(SchemeParams):
    disc_radius_px: int = param(3, "px", "radius of the circular averaging filter")
    min_area_px: int = param(5, "px", "regions must be larger than this many pixels")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, non_negative=("disc_radius_px", "min_area_px"))


def match_hungarian(a: np.ndarray, b: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Optimal one-to-one matching of points ``a`` (N, 2) to ``b`` (M, 2) within the gate: the most
    pairs closer than ``gate_px``, and among those the smallest summed distance (index pairs).

    A candidate pair that shares its points with no other pair is matched as it is; the rest go
    to one assignment over just their points. Same optimum as one assignment over the dense N x M
    matrix, which cost most of a window's matching time with hundreds of detections."""
    ia, ib, d = pairs_within(a, b, gate_px)
    if len(ia) == 0:
        return ia, ib
    alone = (np.bincount(ia, minlength=len(a))[ia] == 1) & (np.bincount(ib, minlength=len(b))[ib] == 1)
    out_a, out_b = [ia[alone]], [ib[alone]]
    if not alone.all():
        rows, row = np.unique(ia[~alone], return_inverse=True)
        cols, col = np.unique(ib[~alone], return_inverse=True)
        cost = np.full((len(rows), len(cols)), _NO_PAIR)
        cost[row, col] = d[~alone]
        r, c = linear_sum_assignment(cost)
        ok = cost[r, c] < _NO_PAIR
        out_a.append(rows[r[ok]])
        out_b.append(cols[c[ok]])
    return np.concatenate(out_a).astype(np.int64), np.concatenate(out_b).astype(np.int64)


_NO_PAIR = 1e6  # cost of a pair outside the gate: far above any sum of gated distances


class ImageDetector(Detector):
    name = "image"
    description = "pseudo-frames, disc filter, Otsu threshold, connected regions, Hungarian matching"
    Params = ImageParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        _, steps = scheme_windows(events, p)
        grid = PixelGrid(events.width, events.height)
        points, support = ClusterBook(), []
        for k, t0, t1, window in steps:
            if len(window) == 0:
                continue
            centres, under = grid.disc_regions(grid.keys(window.x, window.y), p.disc_radius_px, p.min_area_px)
            if not len(centres):
                continue
            n = len(centres)
            live_ids, live_pos = points.live(k)
            continues = np.full(n, -1, np.int64)
            i_new, i_live = match_hungarian(centres, live_pos, p.match_px)
            continues[i_new] = live_ids[i_live]
            t_mid = np.full(n, (t0 + t1) / 2)
            points.add_window(
                k,
                np.arange(n),
                centres,
                continues,
                t_mid,
                centres[:, 0],
                centres[:, 1],
                np.ones(n),
            )
            # The events under each kept region, for the position correction.
            support.append(
                (
                    points.last_ids[under[under >= 0]],
                    window.t[under >= 0],
                    window.x[under >= 0],
                    window.y[under >= 0],
                    k,
                )
            )
        # One table: the detections (kind 'points') and the events under them (kind 'events').
        parts = [points.columns()]
        if support:
            ids, t, x, y = (np.concatenate([s[i] for s in support]) for i in range(4))
            win = np.concatenate([np.full(len(s[1]), s[4], np.int64) for s in support])
            parts.append((ids, t.astype(float), x.astype(float), y.astype(float), np.zeros(len(ids)), win))
        codes = np.array([CLUSTER_KINDS.index("points"), CLUSTER_KINDS.index("events")], np.int8)
        kinds = np.repeat(codes[: len(parts)], [len(part[0]) for part in parts])
        columns = tuple(np.concatenate(c) for c in zip(*parts, strict=True))
        # Pruning counts events, as for the other detectors: the supporting events are the count.
        return prune(columns, kinds, p)
