"""The Kalman tracker (STELLA's): a constant-acceleration filter per axis over every cluster event.

State per axis [position px, velocity px/s, acceleration px/s^2]; between measurements t_{i-1}, t_i
(s) the transition is F = [[1, a, a^2/2], [0, 1, a], [0, 0, 1]] with a = t_i - t_{i-1}, and the
process noise is Q = diag(q) a: white noise of spectral densities q (px^2/s, px^2/s^3, px^2/s^5)
integrated over the step. So the uncertainty a track gains per second is the same whether it is
measured by hundreds of events or by one point per window. STELLA adds Q = diag(q) at every
update instead, whatever the step (``noise_per_update``; its values 2e-6, 1, 4e5): on an event
cluster, with a measurement every 75 us or so, that is the defaults below; on a point detector,
with one measurement per window, 27 times less noise, so the filter smooths 0.25 px detections
into 1.4-1.9 px tracks.

The measurement noise R (px^2) is the square of the tracker's noise of the detection kind
(``noise_events_px``, ``noise_points_px``). The filter starts from the least-squares line through
the cluster's first ``init_windows`` windows, with that line's own covariance R (X^T X)^-1 for
position and velocity (STELLA starts from the line with P0 = 1e9 I, which discards it: the first
events, microseconds apart, then set the velocity, and a third of abc's forward tracks began with
a spike of several thousand px/s that the paper's outlier rule drops whole); the acceleration
starts at variance ``p0``. (The first windows' measurements are then filtered again, so they count
twice; that only holds the first samples closer to the line.) It takes every event (or point) in
time order and reports one sample per window at the window's centre time, predicted from the last
measurement before it.

The per-event loop runs in numba (no Python loop per event); clusters are independent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.data.schema import TRACK_COLUMNS, empty_table
from stella_bench.data.track_parts import track_starts
from stella_bench.plugins import Range, Tracker, check_fields, measurements, param

from .correction import TrackerParams, correct_positions

__all__ = ["Q_PER_SECOND", "STELLA_Q_PER_UPDATE", "KalmanParams", "KalmanRtsTracker", "KalmanTracker"]

#: STELLA's process noise, added once per measurement: (px^2, px^2/s^2, px^2/s^4).
STELLA_Q_PER_UPDATE = (2e-6, 1.0, 4e5)
#: The default densities, (px^2/s, px^2/s^3, px^2/s^5): STELLA's values x 1000 per second. An abc
#: event cluster is measured about 13,000 times a second, so event clusters get 13 x less noise
#: than STELLA gives them, which they prefer (4 abc sequences at lambda_z = 12 px: dbscan + kalman
#: MedAE_u/|U^| 0.022 against 0.028; + kalman-rts 0.0084 against 0.0099); a point detector,
#: measured once per 2 ms window, gets twice STELLA's noise per window, within a few percent of
#: STELLA's scores on points (benchmarks/results/2026-12-24-history.md, "Kalman process noise").
Q_PER_SECOND = (2e-3, 1e3, 4e8)


@dataclass(frozen=True)
class KalmanParams(TrackerParams):
    q_position: float = param(
        Q_PER_SECOND[0], "px^2/s", "process noise density of the position", search=Range(1e-6, 1.0, log=True)
    )
    q_velocity: float = param(
        Q_PER_SECOND[1], "px^2/s^3", "process noise density of the velocity", search=Range(1.0, 1e6, log=True)
    )
    q_acceleration: float = param(
        Q_PER_SECOND[2],
        "px^2/s^5",
        "process noise density of the acceleration",
        search=Range(1e5, 1e11, log=True),
    )
    noise_per_update: bool = param(
        False, "", "STELLA's model: add q once per measurement (q then in px^2, px^2/s^2, px^2/s^4)"
    )
    p0: float = param(1e9, "px^2/s^4", "initial variance of the acceleration (and of an unknown velocity)")
    init_windows: int = param(
        2, "windows", "windows used for the initial position and velocity", search=Range(1, 5)
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("p0",),
            at_least_one=("init_windows",),
            non_negative=("q_position", "q_velocity", "q_acceleration"),
        )


@numba.njit(cache=True, inline="always")
def _predict(s0, s1, s2, p00, p01, p02, p11, p12, p22, a, q, per_update):  # pragma: no cover - compiled
    """s = F s, P = F P F^T + Q with F = [[1, a, a^2/2], [0, 1, a], [0, 0, 1]] (P symmetric: six
    numbers); Q = diag(q) a, or diag(q) once per update (STELLA's)."""
    w = 1.0 if per_update else a
    b = 0.5 * a * a
    s0, s1 = s0 + a * s1 + b * s2, s1 + a * s2
    r00, r01, r02 = p00 + a * p01 + b * p02, p01 + a * p11 + b * p12, p02 + a * p12 + b * p22
    r11, r12 = p11 + a * p12, p12 + a * p22
    p00, p01, p02 = r00 + a * r01 + b * r02 + q[0] * w, r01 + a * r02, r02
    p11, p12 = r11 + a * r12 + q[1] * w, r12
    p22 = p22 + q[2] * w
    return s0, s1, s2, p00, p01, p02, p11, p12, p22


@numba.njit(cache=True, inline="always")
def _update(s0, s1, s2, p00, p01, p02, p11, p12, p22, z, r):  # pragma: no cover - compiled
    """The update with a position measurement z (H = [1, 0, 0], noise r)."""
    k0, k1, k2 = p00 / (p00 + r), p01 / (p00 + r), p02 / (p00 + r)
    e = z - s0
    s0, s1, s2 = s0 + k0 * e, s1 + k1 * e, s2 + k2 * e
    p11, p12, p22 = p11 - k1 * p01, p12 - k1 * p02, p22 - k2 * p02
    p00, p01, p02 = p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02
    return s0, s1, s2, p00, p01, p02, p11, p12, p22


@numba.njit(cache=True)
def _filter(t, z, r, start, stop, out_t, out_start, init, q, per_update, p0):  # pragma: no cover - compiled
    """Run one axis's filter for every cluster; returns position and velocity at the output times.

    ``r``: each measurement's noise variance; ``init``: per cluster (x0, v0, P00, P01, P11) of the
    least-squares start. Written out in scalars, so the per-event step allocates nothing."""
    pos = np.empty(len(out_t))
    vel = np.empty(len(out_t))
    for c in range(len(start)):
        s0, s1, s2 = init[c, 0], init[c, 1], 0.0
        p00, p01, p02, p11, p12, p22 = init[c, 2], init[c, 3], 0.0, init[c, 4], 0.0, p0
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
            s0, s1, s2, p00, p01, p02, p11, p12, p22 = _predict(
                s0, s1, s2, p00, p01, p02, p11, p12, p22, t[i] - t_last, q, per_update
            )
            s0, s1, s2, p00, p01, p02, p11, p12, p22 = _update(
                s0, s1, s2, p00, p01, p02, p11, p12, p22, z[i], r[i]
            )
            t_last = t[i]
    return pos, vel


@numba.njit(cache=True, inline="always")
def _solve_spd(a00, a01, a02, a11, a12, a22, d0, d1, d2):  # pragma: no cover - compiled
    """w = A^-1 d for a symmetric positive definite 3 x 3 A, by Cholesky (no allocation)."""
    l00 = np.sqrt(a00)
    l10, l20 = a01 / l00, a02 / l00
    l11 = np.sqrt(a11 - l10 * l10)
    l21 = (a12 - l20 * l10) / l11
    l22 = np.sqrt(a22 - l20 * l20 - l21 * l21)
    y0 = d0 / l00
    y1 = (d1 - l10 * y0) / l11
    y2 = (d2 - l20 * y0 - l21 * y1) / l22
    w2 = y2 / l22
    w1 = (y1 - l21 * w2) / l11
    w0 = (y0 - l10 * w1 - l20 * w2) / l00
    return w0, w1, w2


@numba.njit(cache=True)
def _smooth(t, z, r, start, stop, out_t, out_start, init, q, per_update, p0):  # pragma: no cover - compiled
    """The same filter followed by a Rauch-Tung-Striebel backward pass over each cluster's
    measurements; each output time takes the smoothed state of the last measurement before it
    (or the first one), propagated to the output time.

    Backward step: x_s[i] = x_f[i] + P_f[i] F^T P_p[i+1]^-1 (x_s[i+1] - x_p[i+1]), computed as
    P_f[i] (F^T w) with w from one Cholesky solve, in scalars like the forward pass.

    The pass keeps 18 numbers per measurement, for one cluster at a time (row k of buffers
    as long as the longest cluster): for every row at once they took 650 MB on a full abc
    sequence's 4.5 M rows."""
    pos = np.empty(len(out_t))
    vel = np.empty(len(out_t))
    n = 0
    for c in range(len(start)):
        n = max(n, stop[c] - start[c])
    filt = np.empty((n, 3))  # filtered state at each of the cluster's measurements
    cov = np.empty((n, 6))  # its covariance (p00, p01, p02, p11, p12, p22)
    pred = np.empty((n, 3))  # predicted state before each measurement's update
    pcov = np.empty((n, 6))
    for c in range(len(start)):
        a, m = start[c], stop[c] - start[c]  # row k of the buffers is measurement a + k
        s0, s1, s2 = init[c, 0], init[c, 1], 0.0
        p00, p01, p02, p11, p12, p22 = init[c, 2], init[c, 3], 0.0, init[c, 4], 0.0, p0
        t_last = t[a]
        for k in range(m):
            s0, s1, s2, p00, p01, p02, p11, p12, p22 = _predict(
                s0, s1, s2, p00, p01, p02, p11, p12, p22, t[a + k] - t_last, q, per_update
            )
            pred[k, 0], pred[k, 1], pred[k, 2] = s0, s1, s2
            pcov[k, 0], pcov[k, 1], pcov[k, 2], pcov[k, 3], pcov[k, 4], pcov[k, 5] = (
                p00,
                p01,
                p02,
                p11,
                p12,
                p22,
            )
            s0, s1, s2, p00, p01, p02, p11, p12, p22 = _update(
                s0, s1, s2, p00, p01, p02, p11, p12, p22, z[a + k], r[a + k]
            )
            filt[k, 0], filt[k, 1], filt[k, 2] = s0, s1, s2
            cov[k, 0], cov[k, 1], cov[k, 2], cov[k, 3], cov[k, 4], cov[k, 5] = p00, p01, p02, p11, p12, p22
            t_last = t[a + k]
        # Backward pass, in place: filt[k] becomes the smoothed state.
        for k in range(m - 2, -1, -1):
            h = t[a + k + 1] - t[a + k]
            d0, d1, d2 = (
                filt[k + 1, 0] - pred[k + 1, 0],
                filt[k + 1, 1] - pred[k + 1, 1],
                filt[k + 1, 2] - pred[k + 1, 2],
            )
            w0, w1, w2 = _solve_spd(
                pcov[k + 1, 0],
                pcov[k + 1, 1],
                pcov[k + 1, 2],
                pcov[k + 1, 3],
                pcov[k + 1, 4],
                pcov[k + 1, 5],
                d0,
                d1,
                d2,
            )
            f0, f1, f2 = w0, h * w0 + w1, 0.5 * h * h * w0 + h * w1 + w2  # F^T w
            c00, c01, c02, c11, c12, c22 = cov[k, 0], cov[k, 1], cov[k, 2], cov[k, 3], cov[k, 4], cov[k, 5]
            filt[k, 0] += c00 * f0 + c01 * f1 + c02 * f2
            filt[k, 1] += c01 * f0 + c11 * f1 + c12 * f2
            filt[k, 2] += c02 * f0 + c12 * f1 + c22 * f2
        k = 0
        for j in range(out_start[c], out_start[c + 1]):
            while k + 1 < m and t[a + k + 1] <= out_t[j]:
                k += 1
            h = out_t[j] - t[a + k]
            pos[j] = filt[k, 0] + filt[k, 1] * h + 0.5 * filt[k, 2] * h * h
            vel[j] = filt[k, 1] + filt[k, 2] * h
    return pos, vel


def _initial_state(
    group: np.ndarray, t: np.ndarray, z: np.ndarray, r: np.ndarray, t0: np.ndarray, n_groups: int, p0: float
) -> np.ndarray:
    """Per group, the weighted least-squares line z = z0 + v (t - t0) and its covariance
    (X^T W X)^-1 with weights 1 / r: rows (z0 px, v px/s, var z0, cov, var v). With fewer than two
    distinct times, the weighted mean position, its variance, and a velocity 0 of variance p0.
    Closed form from per-group sums."""
    dt = t - t0[group]
    w = 1.0 / r
    sw, st = np.bincount(group, w, n_groups), np.bincount(group, w * dt, n_groups)
    sz, stt = np.bincount(group, w * z, n_groups), np.bincount(group, w * dt * dt, n_groups)
    stz = np.bincount(group, w * dt * z, n_groups)
    denom = sw * stt - st * st
    ok = denom > 1e-12 * np.maximum(sw * stt, 1e-300)
    safe = np.where(ok, denom, 1.0)
    slope = np.where(ok, (sw * stz - st * sz) / safe, 0.0)
    intercept = (sz - slope * st) / np.maximum(sw, 1e-300)
    var_z0 = np.where(ok, stt / safe, 1.0 / np.maximum(sw, 1e-300))
    cov = np.where(ok, -st / safe, 0.0)
    var_v = np.where(ok, sw / safe, p0)
    return np.column_stack([intercept, slope, var_z0, cov, var_v])


@numba.njit(cache=True)
def _windows(t, start, stop, dt_s, init_windows):  # pragma: no cover - compiled
    """Of clusters of rows start[c] .. stop[c] - 1, sorted by time ``t`` (s): the first and last
    window k = floor(t / dt + 1e-9) of each, and the mask of rows in a cluster's first
    ``init_windows`` windows."""
    n = len(start)
    first_w, last_w = np.empty(n, np.int64), np.empty(n, np.int64)
    init = np.zeros(len(t), np.bool_)
    for c in range(n):
        first_w[c] = np.int64(np.floor(t[start[c]] / dt_s + 1e-9))
        last_w[c] = np.int64(np.floor(t[stop[c] - 1] / dt_s + 1e-9))
        for i in range(start[c], stop[c]):
            if np.int64(np.floor(t[i] / dt_s + 1e-9)) >= first_w[c] + init_windows:
                break
            init[i] = True
    return first_w, last_w, init


def _in_cluster_time_order(cid: np.ndarray, t: np.ndarray) -> bool:
    """Whether rows are sorted by cluster, then time (a stable sort would leave them as they are)."""
    return bool(np.all((cid[1:] > cid[:-1]) | ((cid[1:] == cid[:-1]) & (t[1:] >= t[:-1]))))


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
        c = measurements(clusters)
        # The built-in detectors hand their rows in this order already (`scheme.prune`): no sort
        # of millions of rows per cell then; a plugin's table may come in any order.
        if not _in_cluster_time_order(c["cluster_id"].to_numpy(), c["t"].to_numpy()):
            c = c.sort_values(["cluster_id", "t"], kind="stable")
        cid, t = c["cluster_id"].to_numpy(), c["t"].to_numpy(np.float64)
        x, y = c["x"].to_numpy(np.float64), c["y"].to_numpy(np.float64)
        # Windows [k dt, (k + 1) dt) on the grid from t = 0 (the detectors' scheme). The clusters'
        # runs are found in the sorted ids and their windows in one compiled pass, not by np.unique
        # and row-long window arrays (their sorts and copies were 150 MB of a 6 M-row table's 200
        # MB peak).
        bounds = track_starts(cid)
        start, stop = bounds[:-1], bounds[1:]
        ids = cid[start]
        first_w, last_w, init = _windows(t, start, stop, p.dt_s, p.init_windows)
        n_out = last_w - first_w + 1
        out_start = np.concatenate([[0], np.cumsum(n_out)]).astype(np.int64)
        out_track = np.repeat(np.arange(len(ids)), n_out)
        out_t = (first_w[out_track] + np.arange(out_start[-1]) - out_start[out_track] + 0.5) * p.dt_s

        r = p.noise_variance(c)
        member = np.searchsorted(start, np.flatnonzero(init), side="right") - 1  # each init row's cluster
        start_x = _initial_state(member, t[init], x[init], r[init], t[start], len(ids), p.p0)
        start_y = _initial_state(member, t[init], y[init], r[init], t[start], len(ids), p.p0)
        q = np.array([p.q_position, p.q_velocity, p.q_acceleration])
        kernel = type(self)._kernel
        args = (r, start, stop, out_t, out_start)
        px, vx = kernel(t, x, *args, start_x, q, p.noise_per_update, p.p0)
        py, vy = kernel(t, y, *args, start_y, q, p.noise_per_update, p.p0)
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
