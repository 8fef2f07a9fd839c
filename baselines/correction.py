"""The paper's position correction (eq. 1): x* = x - beta sigma_perp u / |u|.

ON events lead a moving particle image (they come from its brightening front), so event-based
positions sit ahead of the particle; the correction moves each track sample back along its
velocity by beta times sigma_perp, the spread (standard deviation) of the cluster's events within
+-dt/2 of the sample, measured perpendicular to the velocity: a measure of the image size that the
motion does not smear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench.grid.plugins import Range, check_fields, param

__all__ = ["TrackerParams", "correct_positions", "perpendicular_spread"]


@dataclass(frozen=True)
class TrackerParams:
    """What every tracker has: its output interval, the measurement noise of each detection kind
    and the position correction."""

    dt_s: float = param(2e-3, "s", "output interval; use the detector's window length")
    noise_events_px: float = param(
        1.0,
        "px",
        "measurement noise (std) of an event's position: Kalman R = its square (STELLA's 1 px^2)",
        search=Range(0.2, 5.0, log=True),
    )
    noise_points_px: float = param(
        0.25,
        "px",
        "measurement noise (std) of a detected point's position",
        search=Range(0.05, 2.0, log=True),
    )
    correction: bool = param(
        False,
        "",
        "shift positions against the motion by beta sigma_perp (paper eq. 1; event clusters only)",
        search=Range(choices=(False, True)),
    )
    beta: float = param(0.8, "", "factor of the position correction", search=Range(0.0, 2.0))

    def __post_init__(self) -> None:
        check_fields(self, positive=("dt_s", "noise_events_px", "noise_points_px"), non_negative=("beta",))

    def noise_px(self, rows: pd.DataFrame) -> np.ndarray:
        """The measurement noise (std, px) of each row of a cluster table, by its ``kind``."""
        is_point = (rows["kind"] == "points").to_numpy()
        return np.where(is_point, self.noise_points_px, self.noise_events_px)


def perpendicular_spread(tracks: pd.DataFrame, clusters: pd.DataFrame, dt_s: float) -> np.ndarray:
    """sigma_perp (px) of each track sample: std of the cluster's events (rows of kind 'events')
    within +-dt/2 of the sample time, along the unit normal of its velocity; NaN where fewer than
    two events or no motion.

    The trackers report at window centres, so +-dt/2 is the sample's own window [k dt, (k+1) dt):
    events and samples are paired by (cluster, window) in one vectorised join."""
    out = np.full(len(tracks), np.nan)
    rows = clusters[clusters["kind"] == "events"]
    if len(rows) == 0 or len(tracks) == 0:
        return out
    u, v = tracks["u"].to_numpy(float), tracks["v"].to_numpy(float)
    speed = np.hypot(u, v)
    sample_window = np.floor(tracks["t"].to_numpy() / dt_s + 1e-9).astype(np.int64)
    event_window = np.floor(rows["t"].to_numpy() / dt_s + 1e-9).astype(np.int64)
    lo = min(sample_window.min(), event_window.min())
    span = max(sample_window.max(), event_window.max()) - lo + 1
    # One integer key per (cluster, window): a hash lookup on int64, not on tuples.
    sample_key = tracks["track_id"].to_numpy(np.int64) * span + (sample_window - lo)
    event_key = rows["cluster_id"].to_numpy(np.int64) * span + (event_window - lo)
    sample_of = pd.Index(sample_key).get_indexer(event_key)  # -1: no sample in that window
    has = sample_of >= 0
    s = sample_of[has]
    moving = speed[s] > 0
    s = s[moving]
    nx, ny = -v[s] / speed[s], u[s] / speed[s]
    proj = rows["x"].to_numpy(float)[has][moving] * nx + rows["y"].to_numpy(float)[has][moving] * ny
    n = np.bincount(s, minlength=len(tracks)).astype(float)
    mean = np.divide(np.bincount(s, proj, len(tracks)), n, out=np.zeros(len(tracks)), where=n > 0)
    sq = np.divide(np.bincount(s, proj * proj, len(tracks)), n, out=np.zeros(len(tracks)), where=n > 0)
    enough = n >= 2
    out[enough] = np.sqrt(np.maximum(sq[enough] - mean[enough] ** 2, 0.0))
    return out


def correct_positions(tracks: pd.DataFrame, clusters: pd.DataFrame, dt_s: float, beta: float) -> pd.DataFrame:
    """Tracks with x, y moved by -beta sigma_perp u/|u| (samples without a spread are unchanged)."""
    sigma = np.nan_to_num(perpendicular_spread(tracks, clusters, dt_s))
    speed = np.hypot(tracks["u"].to_numpy(), tracks["v"].to_numpy())
    scale = np.divide(beta * sigma, speed, out=np.zeros_like(speed), where=speed > 0)
    return tracks.assign(x=tracks["x"] - scale * tracks["u"], y=tracks["y"] - scale * tracks["v"])
