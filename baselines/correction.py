"""The paper's position correction (eq. 1): x* = x - beta sigma_perp u / |u|.

ON events lead a moving particle image (they come from its brightening front), so event-based
positions sit ahead of the particle; the correction moves each track sample back along its
velocity by beta times sigma_perp, the spread (standard deviation) of the cluster's events within
+-dt/2 of the sample, measured perpendicular to the velocity: a measure of the image size that the
motion does not smear.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["correct_positions", "perpendicular_spread"]


def perpendicular_spread(tracks: pd.DataFrame, clusters: pd.DataFrame, dt_s: float) -> np.ndarray:
    """sigma_perp (px) of each track sample: std of the cluster's rows within +-dt/2 of the sample
    time, along the unit normal of its velocity; NaN where fewer than two rows or no motion."""
    out = np.full(len(tracks), np.nan)
    rows = clusters.sort_values(["cluster_id", "t"], kind="stable")
    cid, t = rows["cluster_id"].to_numpy(), rows["t"].to_numpy()
    x, y = rows["x"].to_numpy(), rows["y"].to_numpy()
    ids, start = np.unique(cid, return_index=True)
    stop = np.append(start[1:], len(cid))
    where = dict(zip(ids.tolist(), zip(start, stop, strict=True), strict=True))
    for n, (track, ts, u, v) in enumerate(tracks[["track_id", "t", "u", "v"]].itertuples(index=False)):
        speed = np.hypot(u, v)
        if track not in where or speed == 0:
            continue
        a, b = where[track]
        lo, hi = np.searchsorted(t[a:b], [ts - dt_s / 2, ts + dt_s / 2])
        if hi - lo < 2:
            continue
        normal = (-v / speed, u / speed)
        out[n] = np.std(x[a + lo : a + hi] * normal[0] + y[a + lo : a + hi] * normal[1])
    return out


def correct_positions(tracks: pd.DataFrame, clusters: pd.DataFrame, dt_s: float, beta: float) -> pd.DataFrame:
    """Tracks with x, y moved by -beta sigma_perp u/|u| (samples without a spread are unchanged)."""
    sigma = np.nan_to_num(perpendicular_spread(tracks, clusters, dt_s))
    speed = np.hypot(tracks["u"].to_numpy(), tracks["v"].to_numpy())
    scale = np.divide(beta * sigma, speed, out=np.zeros_like(speed), where=speed > 0)
    return tracks.assign(x=tracks["x"] - scale * tracks["u"], y=tracks["y"] - scale * tracks["v"])
