"""The spline tracker: a cubic smoothing spline per axis whose smoothing follows the measurement noise.

Per cluster and axis: samples with the same timestamp are collapsed to their median; a cubic
smoothing spline (scipy's `UnivariateSpline`) is fitted with weights 1 / sigma and smoothing
s = m, the number of samples: FITPACK's own criterion for data of noise sigma, under which the
fit's residual is the noise and no more (its sum of squared weighted residuals is at most m).
sigma is the noise of the cluster's detection kind: ``noise_points_px`` for points,
``events_noise_scale`` x ``noise_events_px`` for events. Event positions scatter by about 0.9 px
about the particle, but that scatter is correlated within a window (the ON front of one spot), so
a criterion for independent noise needs about twice as much smoothing not to follow it (on abc at
lambda_z = 12 px, sigma = 1 px dropped a third of dbscan's spline tracks as outliers, 2 px none
more than 3 px). A track table without a ``kind`` (the Kalman positions the hybrids smooth) counts
as points. Positions and velocities (the spline's analytic derivative) are reported at the window
centres.

STELLA lowers the smoothing step by step until the fit's RMSE reaches a fixed 3 px. On abc's long
curved tracks that accepted fits several px off (a tenth of the tracks, where the first smooth
fits overshot and the search fell back to a straight line) and, on 0.2 px point detections, fits
ten times smoother than their noise (MedAE_xy 0.5-0.65 px instead of 0.2-0.3).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.interpolate import UnivariateSpline

from stella_bench.data.events import EventStream
from stella_bench.data.schema import TRACK_COLUMNS, empty_table
from stella_bench.grid.plugins import Range, Tracker, check_fields, measurements, param

from .correction import TrackerParams, correct_positions
from .scheme import group_median

__all__ = ["SplineParams", "SplineTracker", "fit_axis", "spline_tracks", "window_centres"]


@dataclass(frozen=True)
class SplineParams(TrackerParams):
    events_noise_scale: float = param(
        2.0,
        "",
        "the spline's noise for events: this x noise_events_px (their scatter is correlated)",
        search=Range(0.5, 5.0, log=True),
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("events_noise_scale",))

    def sigma_px(self, rows: pd.DataFrame) -> float:
        """The noise (std, px) the spline assumes for a cluster's rows (of one kind), or for a track
        table's samples (no ``kind``: points)."""
        if "kind" not in rows or not (rows["kind"] == "events").any():
            return self.noise_points_px
        return self.events_noise_scale * self.noise_events_px


def window_centres(t: np.ndarray, dt_s: float) -> np.ndarray:
    """Centres (k + 1/2) dt of the windows [k dt, (k + 1) dt) from the first to the last time."""
    first, last = np.floor(t.min() / dt_s + 1e-9), np.floor(t.max() / dt_s + 1e-9)
    return (np.arange(first, last + 1) + 0.5) * dt_s


def _collapse(t: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct times, sorted, with the median of the values sharing each."""
    unique, group = np.unique(t, return_inverse=True)
    if len(unique) == len(t):
        order = np.argsort(t, kind="stable")
        return t[order], z[order]
    return unique, group_median(group, z, len(unique))


def fit_axis(t: np.ndarray, z: np.ndarray, sigma_px: float):
    """The smoothing spline of z(t) for samples of noise ``sigma_px`` (callable, with
    ``.derivative()``), or a straight line (numpy polynomial) for fewer than 4 distinct times."""
    t, z = _collapse(np.asarray(t, float), np.asarray(z, float))
    if len(t) < 4:
        return (
            np.polynomial.Polynomial.fit(t, z, min(1, len(t) - 1))
            if len(t) > 1
            else np.polynomial.Polynomial([z[0]])
        )
    with warnings.catch_warnings():  # FITPACK warns where s is met only approximately; the fit stands
        warnings.simplefilter("ignore")
        return UnivariateSpline(t, z, w=np.full(len(t), 1.0 / sigma_px), k=3, s=len(t))


def _derivative(fit):
    return fit.derivative() if hasattr(fit, "derivative") else fit.deriv()


def spline_samples(t: np.ndarray, x: np.ndarray, y: np.ndarray, out_t: np.ndarray, sigma_px: float):
    """(x, y, u, v) at ``out_t`` from smoothing splines fitted to (t, x) and (t, y)."""
    fx, fy = fit_axis(t, x, sigma_px), fit_axis(t, y, sigma_px)
    return fx(out_t), fy(out_t), _derivative(fx)(out_t), _derivative(fy)(out_t)


def samples_per_cluster(table: pd.DataFrame, dt_s: float, fit) -> pd.DataFrame:
    """Apply ``fit(rows, out_t) -> (x, y, u, v)`` to every cluster (or track) of ``table`` (column
    ``cluster_id`` or ``track_id``) at its window centres; returns a track table."""
    key = "cluster_id" if "cluster_id" in table else "track_id"
    parts = []
    for cid, rows in table.groupby(key, sort=True):
        out_t = window_centres(rows["t"].to_numpy(float), dt_s)
        x, y, u, v = fit(rows, out_t)
        parts.append(
            pd.DataFrame(
                {"track_id": np.full(len(out_t), cid, np.int64), "t": out_t, "x": x, "y": y, "u": u, "v": v}
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else empty_table(TRACK_COLUMNS)


def spline_tracks(table: pd.DataFrame, p: SplineParams) -> pd.DataFrame:
    """Smoothing-spline track samples of every cluster (or track) of ``table``, at window centres."""

    def fit(rows: pd.DataFrame, out_t: np.ndarray):
        columns = (rows[c].to_numpy(float) for c in ("t", "x", "y"))
        return spline_samples(*columns, out_t, p.sigma_px(rows))

    return samples_per_cluster(table, p.dt_s, fit)


class SplineTracker(Tracker):
    name = "spline"
    description = "cubic smoothing spline per axis, smoothed to the measurement noise of the detection kind"
    Params = SplineParams

    def _track(self, clusters: pd.DataFrame, events: EventStream | None) -> pd.DataFrame:
        p = self.params
        if len(clusters) == 0:
            return empty_table(TRACK_COLUMNS)
        tracks = spline_tracks(measurements(clusters), p)
        return correct_positions(tracks, clusters, p.dt_s, p.beta) if p.correction else tracks
