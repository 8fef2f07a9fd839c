"""A tracker: each cluster's positions smoothed by a centred moving average, velocity by gradient.

The contract (the plugin guide): a tracker may assume a validated cluster table in which every
 ``cluster_id`` is one particle's chain; it smooths along each chain and never joins
two. Event rows (``kind`` 'events', from detectors that keep a cluster's events) are first
averaged per ``dt_s`` window, so this tracker runs on any detector's clusters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench.plugins import Tracker, measurements, param


@dataclass(frozen=True)
class SmoothGradientParams:
    window: int = param(5, "samples", "moving-average width (centred)")
    dt_s: float = param(2e-3, "s", "window that event rows are averaged over")


class SmoothGradient(Tracker):
    name = "smooth-gradient"
    description = "centred moving average of each cluster's positions, velocity by finite differences"
    Params = SmoothGradientParams

    def _track(self, clusters: pd.DataFrame, events) -> pd.DataFrame:
        p = self.params
        rows = measurements(clusters)
        rows = rows.assign(step=np.floor(rows["t"].to_numpy() / p.dt_s).astype(np.int64))
        weighted = rows.assign(wx=rows["x"] * rows["weight"], wy=rows["y"] * rows["weight"])
        per_step = weighted.groupby(["cluster_id", "step"], sort=True).agg(
            t=("t", "mean"), wx=("wx", "sum"), wy=("wy", "sum"), w=("weight", "sum")
        )
        per_step = per_step.assign(x=per_step["wx"] / per_step["w"], y=per_step["wy"] / per_step["w"])
        tracks = []
        for cluster_id, chain in per_step.groupby(level="cluster_id", sort=True):
            t = chain["t"].to_numpy()
            x = chain["x"].rolling(p.window, center=True, min_periods=1).mean().to_numpy()
            y = chain["y"].rolling(p.window, center=True, min_periods=1).mean().to_numpy()
            u = np.gradient(x, t) if len(t) > 1 else np.zeros(1)
            v = np.gradient(y, t) if len(t) > 1 else np.zeros(1)
            tracks.append(pd.DataFrame({"track_id": cluster_id, "t": t, "x": x, "y": y, "u": u, "v": v}))
        if not tracks:
            return pd.DataFrame(
                {
                    c: pd.Series(dtype=d)
                    for c, d in (("track_id", "int64"), *((k, "float64") for k in "txyuv"))
                }
            )
        return pd.concat(tracks, ignore_index=True).astype({"track_id": np.int64})
