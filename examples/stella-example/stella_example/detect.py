"""A detector: connected pixels of each time window, linked across windows by nearest neighbour.

The contract (the plugin guide): a detector returns clusters that are already linked,
one ``cluster_id`` per particle over every window in which it was seen. Here each window of
``dt_s`` gives blobs (pixels that fired within one pixel of each other, events of both
polarities, so that the ON events' lead and the OFF events' lag cancel in the centroid), and a
blob continues the cluster whose last blob, in one of the ``max_gap`` windows before, is nearest
within ``gate_px``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import ndimage

from stella_bench.plugins import Detector, param


@dataclass(frozen=True)
class WindowCentroidParams:
    dt_s: float = param(2e-3, "s", "window length")
    gate_px: float = param(4.0, "px", "a blob continues a cluster whose last blob is this near")
    min_events: int = param(6, "events", "fewer events in a blob: noise, dropped")
    max_gap: int = param(2, "windows", "a cluster unseen for more windows than this ends")


class WindowCentroid(Detector):
    name = "window-centroid"
    description = "8-connected blobs per window, linked to the nearest blob of the window before"
    Params = WindowCentroidParams

    def _detect(self, events) -> pd.DataFrame:
        p = self.params
        window = (events.t // round(p.dt_s * 1e6)).astype(np.int64)
        rows, recent, next_id = [], {}, 0  # recent: cluster_id -> (x, y, window) of its last blob
        starts = np.flatnonzero(np.r_[True, np.diff(window) != 0])
        for a, b in zip(starts, np.r_[starts[1:], len(window)], strict=True):
            counts = np.zeros((events.height, events.width))
            np.add.at(counts, (events.y[a:b], events.x[a:b]), 1.0)
            # Pixels within one pixel of each other are one blob: a spot's ON front and OFF tail
            # can leave a gap between them.
            near = ndimage.binary_dilation(counts > 0, structure=np.ones((3, 3)))
            labels, n = ndimage.label(near, structure=np.ones((3, 3)))
            if n == 0:
                continue
            index = np.arange(1, n + 1)
            sizes = ndimage.sum(counts, labels, index)
            centres = ndimage.center_of_mass(counts, labels, index)  # (row, col) = (y, x), count-weighted
            t_s = (window[a] + 0.5) * p.dt_s
            alive = {c: v for c, v in recent.items() if window[a] - v[2] <= p.max_gap}
            taken = set()
            for size, (y, x) in sorted(zip(sizes, centres, strict=True), key=lambda s: -s[0]):
                if size < p.min_events:
                    continue
                near = [(np.hypot(x - px, y - py), c) for c, (px, py, _) in alive.items() if c not in taken]
                dist, cid = min(near, default=(np.inf, -1))
                if dist > p.gate_px:
                    cid, next_id = next_id, next_id + 1
                taken.add(cid)
                recent[cid] = (x, y, window[a])
                rows.append((cid, t_s, x, y, float(size)))
        table = pd.DataFrame(rows, columns=["cluster_id", "t", "x", "y", "weight"])
        dtypes = {
            "cluster_id": np.int64,
            "t": np.float64,
            "x": np.float64,
            "y": np.float64,
            "weight": np.float64,
        }
        return table.astype(dtypes).assign(kind="points")  # typed even when empty
