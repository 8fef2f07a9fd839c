"""The spline tracker (STELLA's): a cubic smoothing spline per axis, smoothing lowered step by step.

Per cluster and axis: samples with the same timestamp are collapsed to their median; a cubic
smoothing spline (scipy's `UnivariateSpline`, whose smoothing factor s bounds the summed squared
residual) starts smooth (s from the residual of a straight line) and s is divided by
``smoothing_factor`` until the RMSE against the data reaches ``target_rmse_px``. The search also
stops, keeping the last acceptable fit, when a fit overshoots (leaves the data's bounding box by
more than ``overshoot_px``), stops improving, turns non-finite, or after ``max_iterations``.
Positions and velocities (the spline's analytic derivative) are reported at the window centres.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.interpolate import UnivariateSpline

from stella_bench.events import EventStream
from stella_bench.plugins import Tracker, check_fields, measurements, param
from stella_bench.schema import TRACK_COLUMNS, empty_table

from .correction import TrackerParams, correct_positions
from .scheme import group_median

__all__ = ["SplineParams", "SplineTracker", "fit_axis", "spline_tracks", "window_centres"]


@dataclass(frozen=True)
class SplineParams(TrackerParams):
    target_rmse_px: float = param(3.0, "px", "lower the smoothing until the fit's RMSE reaches this")
    smoothing_factor: float = param(2.0, "", "the smoothing factor s is divided by this at each step")
    overshoot_px: float = param(5.0, "px", "a fit leaving the data's range by more than this is rejected")
    max_iterations: int = param(30, "steps", "cap on the smoothing search")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("target_rmse_px", "overshoot_px"), at_least_one=("max_iterations",))
        if not self.smoothing_factor > 1:
            raise ValueError(f"smoothing_factor must be > 1; got {self.smoothing_factor!r}")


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


def fit_axis(t: np.ndarray, z: np.ndarray, p: SplineParams):
    """The accepted smoothing spline of z(t) (callable, with ``.derivative()``), or a straight line
    (numpy polynomial) for fewer than 4 distinct times."""
    t, z = _collapse(np.asarray(t, float), np.asarray(z, float))
    if len(t) < 4:
        return (
            np.polynomial.Polynomial.fit(t, z, min(1, len(t) - 1))
            if len(t) > 1
            else np.polynomial.Polynomial([z[0]])
        )
    lo, hi = z.min() - p.overshoot_px, z.max() + p.overshoot_px
    line = np.polynomial.Polynomial.fit(t, z, 1)
    s = float(np.sum((line(t) - z) ** 2)) + 1e-12
    fine = np.linspace(t[0], t[-1], 4 * len(t))
    best, best_rmse = None, np.inf
    for _ in range(p.max_iterations):
        with warnings.catch_warnings():  # scipy warns when s cannot be met exactly; the RMSE check decides
            warnings.simplefilter("ignore")
            spline = UnivariateSpline(t, z, k=3, s=s)
        rmse = float(np.sqrt(np.mean((spline(t) - z) ** 2)))
        curve = spline(fine)
        if not np.isfinite(rmse) or not np.isfinite(curve).all():
            break
        if curve.min() < lo or curve.max() > hi:
            break  # overshoot: keep the previous fit
        if best is not None and rmse >= best_rmse * (1 - 1e-6):
            break  # no further improvement
        best, best_rmse = spline, rmse
        if rmse <= p.target_rmse_px:
            break
        s /= p.smoothing_factor
    return best if best is not None else line


def _derivative(fit):
    return fit.derivative() if hasattr(fit, "derivative") else fit.deriv()


def spline_samples(t: np.ndarray, x: np.ndarray, y: np.ndarray, out_t: np.ndarray, p: SplineParams):
    """(x, y, u, v) at ``out_t`` from smoothing splines fitted to (t, x) and (t, y)."""
    fx, fy = fit_axis(t, x, p), fit_axis(t, y, p)
    return fx(out_t), fy(out_t), _derivative(fx)(out_t), _derivative(fy)(out_t)


def samples_per_cluster(table: pd.DataFrame, dt_s: float, fit) -> pd.DataFrame:
    """Apply ``fit(t, x, y, out_t) -> (x, y, u, v)`` to every cluster (or track) of ``table`` (column
    ``cluster_id`` or ``track_id``) at its window centres; returns a track table."""
    key = "cluster_id" if "cluster_id" in table else "track_id"
    parts = []
    for cid, rows in table.groupby(key, sort=True):
        t = rows["t"].to_numpy(float)
        out_t = window_centres(t, dt_s)
        x, y, u, v = fit(t, rows["x"].to_numpy(float), rows["y"].to_numpy(float), out_t)
        parts.append(
            pd.DataFrame(
                {"track_id": np.full(len(out_t), cid, np.int64), "t": out_t, "x": x, "y": y, "u": u, "v": v}
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else empty_table(TRACK_COLUMNS)


def spline_tracks(table: pd.DataFrame, p: SplineParams) -> pd.DataFrame:
    """Smoothing-spline track samples of every cluster (or track) of ``table``, at window centres."""
    return samples_per_cluster(table, p.dt_s, lambda t, x, y, out_t: spline_samples(t, x, y, out_t, p))


class SplineTracker(Tracker):
    name = "spline"
    description = "cubic smoothing spline per axis, smoothing lowered until the RMSE target"
    Params = SplineParams

    def _track(self, clusters: pd.DataFrame, events: EventStream | None) -> pd.DataFrame:
        p = self.params
        if len(clusters) == 0:
            return empty_table(TRACK_COLUMNS)
        tracks = spline_tracks(measurements(clusters), p)
        return correct_positions(tracks, clusters, p.dt_s, p.beta) if p.correction else tracks
