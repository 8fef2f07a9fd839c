"""The paper's position correction (eq. 1): x* = x - beta sigma_perp u / |u|.

ON events lead a moving particle image (they come from its brightening front), so event-based
positions sit ahead of the particle; the correction moves each track sample back along its
velocity by beta times sigma_perp, the spread (standard deviation) of the cluster's events within
+-dt/2 of the sample, measured perpendicular to the velocity: a measure of the image size that the
motion does not smear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from stella_bench.plugins import Range, check_fields, param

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
    # 1.2, not STELLA's 0.8: the least MedAE_xy of the direct detectors on abc's and the disc's
    # val splits at the calibrated sensor, whose ON events lead a particle further
    # (benchmarks/choose_abc_beta.py, docs/datasets/calibration.md).
    beta: float = param(1.2, "", "factor of the position correction", search=Range(0.0, 2.0))

    def __post_init__(self) -> None:
        check_fields(self, positive=("dt_s", "noise_events_px", "noise_points_px"), non_negative=("beta",))

    def noise_variance(self, rows: pd.DataFrame) -> np.ndarray:
        """(N,) the measurement noise's variance (px^2) of each row of a cluster table, by its
        ``kind``. Rows all of one kind (an event detector's table) share one value: a read-only
        broadcast, not a row-long array (50 MB of a tracking stage's peak on the 6.5 M rows of
        the largest abc test sequence)."""
        is_point = (rows["kind"] == "points").to_numpy()
        if len(rows) and (is_point.all() or not is_point.any()):
            noise = self.noise_points_px if is_point[0] else self.noise_events_px
            return np.broadcast_to(np.square(np.float64(noise)), (len(rows),))
        r = np.where(is_point, self.noise_points_px, self.noise_events_px)
        return np.square(r, out=r)


def perpendicular_spread(tracks: pd.DataFrame, clusters: pd.DataFrame, dt_s: float) -> np.ndarray:
    """sigma_perp (px) of each track sample: std of the cluster's events (rows of kind 'events')
    within +-dt/2 of the sample time, along the unit normal of its velocity; NaN where fewer than
    two events or no motion.

    The trackers report at window centres, so +-dt/2 is the sample's own window [k dt, (k+1) dt):
    events and samples are paired by (cluster, window) through one integer key, each event's
    sample found by a binary search over the samples' sorted keys. The sums run in numba, event
    by event (the vectorised join held eight arrays as long as the cluster table: 250 MB of a
    full abc sequence's 4.5 M rows)."""
    out = np.full(len(tracks), np.nan)
    # The loop skips the rows that are not events itself: selecting them first copied every
    # column of the table (300 MB of image's 6.8 M rows on the largest abc test sequence).
    is_event = (clusters["kind"] == "events").to_numpy()
    if not is_event.any() or len(tracks) == 0:
        return out
    u, v = tracks["u"].to_numpy(float), tracks["v"].to_numpy(float)
    speed = np.hypot(u, v)
    sample_window = np.floor(tracks["t"].to_numpy() / dt_s + 1e-9).astype(np.int64)
    t = clusters["t"].to_numpy(float)
    first, last = np.min(t, where=is_event, initial=np.inf), np.max(t, where=is_event, initial=-np.inf)
    event_window = np.floor(np.array([first, last]) / dt_s + 1e-9).astype(np.int64)  # floor is monotone
    lo = min(sample_window.min(), event_window[0])
    span = max(sample_window.max(), event_window[1]) - lo + 1
    sample_key = tracks["track_id"].to_numpy(np.int64) * span + (sample_window - lo)
    by_key = np.argsort(sample_key, kind="stable")
    n, total, squares = _spread_sums(
        sample_key[by_key],
        by_key,
        is_event,
        clusters["cluster_id"].to_numpy(np.int64),
        t,
        clusters["x"].to_numpy(float),
        clusters["y"].to_numpy(float),
        dt_s,
        lo,
        span,
        u,
        v,
        speed,
    )
    mean = np.divide(total, n, out=np.zeros(len(tracks)), where=n > 0)
    sq = np.divide(squares, n, out=np.zeros(len(tracks)), where=n > 0)
    enough = n >= 2
    out[enough] = np.sqrt(np.maximum(sq[enough] - mean[enough] ** 2, 0.0))
    return out


@numba.njit(cache=True)
def _spread_sums(sorted_keys, sample_of_key, is_event, cluster, t, x, y, dt_s, lo, span, u, v, speed):
    """Per sample: the number of its window's events (the rows where ``is_event``), and the sum and
    the sum of squares of their positions along the sample's unit normal (-v, u) / |u|, summed in
    event order."""
    n = np.zeros(len(u))
    total = np.zeros(len(u))
    squares = np.zeros(len(u))
    for e in range(len(t)):
        if not is_event[e]:
            continue
        key = cluster[e] * span + (np.int64(np.floor(t[e] / dt_s + 1e-9)) - lo)
        j = np.searchsorted(sorted_keys, key)
        if j == len(sorted_keys) or sorted_keys[j] != key:
            continue  # no sample in that window
        s = sample_of_key[j]
        if speed[s] > 0:
            proj = x[e] * (-v[s] / speed[s]) + y[e] * (u[s] / speed[s])
            n[s] += 1.0
            total[s] += proj
            squares[s] += proj * proj
    return n, total, squares


def correct_positions(tracks: pd.DataFrame, clusters: pd.DataFrame, dt_s: float, beta: float) -> pd.DataFrame:
    """Tracks with x, y moved by -beta sigma_perp u/|u| (samples without a spread are unchanged)."""
    sigma = np.nan_to_num(perpendicular_spread(tracks, clusters, dt_s))
    speed = np.hypot(tracks["u"].to_numpy(), tracks["v"].to_numpy())
    scale = np.divide(beta * sigma, speed, out=np.zeros_like(speed), where=speed > 0)
    return tracks.assign(x=tracks["x"] - scale * tracks["u"], y=tracks["y"] - scale * tracks["v"])
