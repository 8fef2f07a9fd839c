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
from stella_bench.plugins import Tracker, check_fields, measurements, param
from stella_bench.schema import TRACK_COLUMNS, empty_table

from .correction import TrackerParams, correct_positions

__all__ = ["KalmanParams", "KalmanRtsTracker", "KalmanTracker"]


@dataclass(frozen=True)
class KalmanParams(TrackerParams):
    q_position: float = param(2e-6, "px^2", "process noise added to the position variance per update")
    q_velocity: float = param(1.0, "px^2/s^2", "process noise of the velocity per update")
    q_acceleration: float = param(4e5, "px^2/s^4", "process noise of the acceleration per update")
    r_px2: float = param(1.0, "px^2", "measurement noise variance of an event position")
    p0: float = param(1e9, "", "initial state covariance (times identity)")
    init_windows: int = param(2, "windows", "windows used for the initial position and velocity")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("r_px2", "p0"),
            at_least_one=("init_windows",),
            non_negative=("q_position", "q_velocity", "q_acceleration"),
        )


@numba.njit(cache=True)
def _filter(t, z, start, stop, out_t, out_start, x0, v0, q, r, p0):  # pragma: no cover - compiled
    """Run one axis's filter for every cluster; returns position and velocity at the output times.

    Written out in scalars (the covariance is symmetric: six numbers), so the per-event step
    allocates nothing."""
    pos = np.empty(len(out_t))
    vel = np.empty(len(out_t))
    for c in range(len(start)):
        s0, s1, s2 = x0[c], v0[c], 0.0
        p00, p01, p02, p11, p12, p22 = p0, 0.0, 0.0, p0, 0.0, p0
        t_last = t[start[c]]
        j = out_start[c]
        j_end = out_start[c + 1]
        for i in range(start[c], stop[c] + 1):
            # Report every output time before this measurement (after the last one: all that remain).
            while j < j_end and (i == stop[c] or out_t[j] < t[i]):
                h = out_t[j] - t_last
                pos[j] = s0 + s1 * h + 0.5 * s2 * h * h
                vel[j] = s1 + s2 * h
                j += 1
            if i == stop[c]:
                break
            a = t[i] - t_last
            b = 0.5 * a * a
            # Predict: s = F s, P = F P F^T + Q with F = [[1, a, b], [0, 1, a], [0, 0, 1]].
            s0, s1 = s0 + a * s1 + b * s2, s1 + a * s2
            r00, r01, r02 = p00 + a * p01 + b * p02, p01 + a * p11 + b * p12, p02 + a * p12 + b * p22
            r11, r12 = p11 + a * p12, p12 + a * p22
            p00, p01, p02 = r00 + a * r01 + b * r02 + q[0], r01 + a * r02, r02
            p11, p12 = r11 + a * r12 + q[1], r12
            p22 = p22 + q[2]
            # Update with the position measurement z[i] (H = [1, 0, 0], noise r).
            k0, k1, k2 = p00 / (p00 + r), p01 / (p00 + r), p02 / (p00 + r)
            e = z[i] - s0
            s0, s1, s2 = s0 + k0 * e, s1 + k1 * e, s2 + k2 * e
            p11, p12, p22 = p11 - k1 * p01, p12 - k1 * p02, p22 - k2 * p02
            p00, p01, p02 = p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02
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


def _initial_state(group: np.ndarray, t: np.ndarray, z: np.ndarray, t0: np.ndarray, n_groups: int):
    """Per group, the least-squares line z = z0 + v (t - t0): (z0 px, v px/s); with fewer than two
    distinct times, the mean position and no velocity. Closed form from per-group sums."""
    dt = t - t0[group]
    n = np.bincount(group, minlength=n_groups).astype(float)
    st, sz = np.bincount(group, dt, n_groups), np.bincount(group, z, n_groups)
    stt, stz = np.bincount(group, dt * dt, n_groups), np.bincount(group, dt * z, n_groups)
    denom = n * stt - st * st
    ok = denom > 1e-12 * np.maximum(n * stt, 1e-300)
    slope = np.divide(n * stz - st * sz, denom, out=np.zeros(n_groups), where=ok)
    intercept = (sz - slope * st) / np.maximum(n, 1)
    return intercept, slope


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
        member = np.repeat(np.arange(len(ids)), count)[init]
        x0, vx0 = _initial_state(member, t[init], x[init], t[start], len(ids))
        y0, vy0 = _initial_state(member, t[init], y[init], t[start], len(ids))
        q = np.array([p.q_position, p.q_velocity, p.q_acceleration])
        kernel = type(self)._kernel
        px, vx = kernel(t, x, start, stop, out_t, out_start, x0, vx0, q, p.r_px2, p.p0)
        py, vy = kernel(t, y, start, stop, out_t, out_start, y0, vy0, q, p.r_px2, p.p0)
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
