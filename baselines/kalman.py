"""The Kalman tracker (STELLA's): a constant-acceleration filter per axis over every cluster event.

State per axis [position px, velocity px/s, acceleration px/s^2]; between measurements t_{i-1}, t_i
(s) the transition is F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]] and Q = diag(q) is added at every
update (STELLA's effective choice, not scaled by dt); measurement noise R (px^2) on the position.
The filter starts from the mean position and least-squares velocity of the cluster's first windows
with covariance P0 I, takes every event (or point) in time order, and reports one sample per window
at the window's centre time, predicted from the last measurement before it.

The per-event loop runs in numba (no Python loop per event); clusters are independent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from stella_bench.events import EventStream
from stella_bench.plugins import Tracker, measurements, param
from stella_bench.schema import TRACK_COLUMNS, empty_table

from .correction import correct_positions

__all__ = ["KalmanParams", "KalmanRtsTracker", "KalmanTracker"]


@dataclass(frozen=True)
class KalmanParams:
    dt_s: float = param(2e-3, "s", "output interval (the detector's window length)")
    q_position: float = param(2e-6, "px^2", "process noise added to the position variance per update")
    q_velocity: float = param(1.0, "px^2/s^2", "process noise of the velocity per update")
    q_acceleration: float = param(4e5, "px^2/s^4", "process noise of the acceleration per update")
    r_px2: float = param(1.0, "px^2", "measurement noise variance of an event position")
    p0: float = param(1e9, "", "initial state covariance (times identity)")
    init_windows: int = param(2, "windows", "windows used for the initial position and velocity")
    correction: bool = param(False, "", "shift positions against the motion by beta sigma_perp (paper eq. 1)")
    beta: float = param(0.8, "", "factor of the position correction")

    def __post_init__(self) -> None:
        for name in ("dt_s", "r_px2", "p0"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        for name in ("q_position", "q_velocity", "q_acceleration", "beta"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0; got {getattr(self, name)!r}")
        if self.init_windows < 1:
            raise ValueError(f"init_windows must be >= 1; got {self.init_windows!r}")


@numba.njit(cache=True)
def _filter(t, z, start, stop, out_t, out_start, x0, v0, q, r, p0):  # pragma: no cover - compiled
    """Run one axis's filter for every cluster; returns position and velocity at the output times."""
    pos = np.empty(len(out_t))
    vel = np.empty(len(out_t))
    for c in range(len(start)):
        s = np.array([x0[c], v0[c], 0.0])
        P = np.eye(3) * p0
        t_last = t[start[c]]
        j = out_start[c]
        j_end = out_start[c + 1]
        for i in range(start[c], stop[c] + 1):
            # Report every output time before this measurement (after the last one: all that remain).
            while j < j_end and (i == stop[c] or out_t[j] < t[i]):
                h = out_t[j] - t_last
                pos[j] = s[0] + s[1] * h + 0.5 * s[2] * h * h
                vel[j] = s[1] + s[2] * h
                j += 1
            if i == stop[c]:
                break
            h = t[i] - t_last
            F = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
            s = F @ s
            P = F @ P @ F.T
            for k in range(3):
                P[k, k] += q[k]
            S = P[0, 0] + r
            K = P[:, 0] / S
            s = s + K * (z[i] - s[0])
            P = P - np.outer(K, P[0, :])
            t_last = t[i]
    return pos, vel


@numba.njit(cache=True)
def _smooth(t, z, start, stop, out_t, out_start, x0, v0, q, r, p0):  # pragma: no cover - compiled
    """The same filter followed by a Rauch-Tung-Striebel backward pass over each cluster's
    measurements; each output time takes the smoothed state of the last measurement before it
    (or the first one), propagated to the output time."""
    pos = np.empty(len(out_t))
    vel = np.empty(len(out_t))
    for c in range(len(start)):
        a, b = start[c], stop[c]
        m = b - a
        filt = np.empty((m, 3))
        cov = np.empty((m, 3, 3))
        pred = np.empty((m, 3))
        pcov = np.empty((m, 3, 3))
        s = np.array([x0[c], v0[c], 0.0])
        P = np.eye(3) * p0
        t_last = t[a]
        for i in range(m):
            h = t[a + i] - t_last
            F = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
            s = F @ s
            P = F @ P @ F.T
            for k in range(3):
                P[k, k] += q[k]
            pred[i] = s
            pcov[i] = P
            S = P[0, 0] + r
            K = P[:, 0] / S
            s = s + K * (z[a + i] - s[0])
            P = P - np.outer(K, P[0, :])
            filt[i] = s
            cov[i] = P
            t_last = t[a + i]
        smooth = filt.copy()
        for i in range(m - 2, -1, -1):
            h = t[a + i + 1] - t[a + i]
            F = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
            C = cov[i] @ F.T @ np.linalg.inv(pcov[i + 1])
            smooth[i] = filt[i] + C @ (smooth[i + 1] - pred[i + 1])
        i = 0
        for j in range(out_start[c], out_start[c + 1]):
            while i + 1 < m and t[a + i + 1] <= out_t[j]:
                i += 1
            h = out_t[j] - t[a + i]
            pos[j] = smooth[i, 0] + smooth[i, 1] * h + 0.5 * smooth[i, 2] * h * h
            vel[j] = smooth[i, 1] + smooth[i, 2] * h
    return pos, vel


def _initial_state(group_t: np.ndarray, group_z: np.ndarray) -> tuple[float, float]:
    """Mean position at the first measurement time and least-squares slope (px, px/s)."""
    if len(group_t) < 2 or np.ptp(group_t) == 0:
        return float(np.mean(group_z)), 0.0
    slope, intercept = np.polyfit(group_t - group_t[0], group_z, 1)
    return float(intercept), float(slope)


class KalmanTracker(Tracker):
    """STELLA's Kalman filter over cluster events; one sample per window. Works on 'events' and
    'points' clusters alike."""

    name = "kalman"
    description = "constant-acceleration Kalman filter over every cluster event, one sample per window"
    Params = KalmanParams
    _kernel = staticmethod(_filter)

    def _track(self, clusters: pd.DataFrame, events: EventStream | None) -> pd.DataFrame:
        p = self.params
        if len(clusters) == 0:
            return empty_table(TRACK_COLUMNS)
        c = measurements(clusters).sort_values(["cluster_id", "t"], kind="stable")
        cid, t = c["cluster_id"].to_numpy(), c["t"].to_numpy(np.float64)
        x, y = c["x"].to_numpy(np.float64), c["y"].to_numpy(np.float64)
        # Windows [k dt, (k + 1) dt) on the grid from t = 0 (the detectors' scheme).
        window = np.floor(t / p.dt_s + 1e-9).astype(np.int64)
        ids, start, count = np.unique(cid, return_index=True, return_counts=True)
        stop = start + count
        first_w = np.minimum.reduceat(window, start)
        last_w = np.maximum.reduceat(window, start)
        n_out = last_w - first_w + 1
        out_start = np.concatenate([[0], np.cumsum(n_out)]).astype(np.int64)
        out_track = np.repeat(np.arange(len(ids)), n_out)
        out_t = (first_w[out_track] + np.arange(out_start[-1]) - out_start[out_track] + 0.5) * p.dt_s

        init = window < np.repeat(first_w, count) + p.init_windows
        state = np.array(
            [
                [
                    *_initial_state(t[a:b][init[a:b]], x[a:b][init[a:b]]),
                    *_initial_state(t[a:b][init[a:b]], y[a:b][init[a:b]]),
                ]
                for a, b in zip(start, stop, strict=True)
            ]
        )
        q = np.array([p.q_position, p.q_velocity, p.q_acceleration])
        kernel = type(self)._kernel
        px, vx = kernel(t, x, start, stop, out_t, out_start, state[:, 0], state[:, 1], q, p.r_px2, p.p0)
        py, vy = kernel(t, y, start, stop, out_t, out_start, state[:, 2], state[:, 3], q, p.r_px2, p.p0)
        tracks = pd.DataFrame(
            {"track_id": ids[out_track].astype(np.int64), "t": out_t, "x": px, "y": py, "u": vx, "v": vy}
        )
        if p.correction:
            tracks = correct_positions(tracks, clusters, p.dt_s, p.beta)
        return tracks


class KalmanRtsTracker(KalmanTracker):
    """The same filter with a Rauch-Tung-Striebel smoother (not in STELLA, whose Kalman is forward
    only): every sample uses the cluster's measurements after it as well."""

    name = "kalman-rts"
    description = "the Kalman filter followed by a Rauch-Tung-Striebel smoother over each cluster"
    _kernel = staticmethod(_smooth)
