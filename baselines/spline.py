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

import itertools
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit
from scipy.interpolate import UnivariateSpline

from stella_bench.data.events import EventStream
from stella_bench.data.schema import TRACK_COLUMNS, empty_table
from stella_bench.data.track_parts import track_starts
from stella_bench.grid.shared import shared_table
from stella_bench.plugins import Range, Tracker, check_fields, measurements, param

from .correction import TrackerParams, correct_positions

__all__ = ["SplineParams", "SplineTracker", "cluster_splines", "fit_axis", "spline_tracks", "window_centres"]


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

    def fit_params(self) -> dict[str, float]:
        """The fields `spline_tracks` reads (not the correction, applied after it): what a shared
        fit is known by (`stella_bench.grid.shared`)."""
        names = ("dt_s", "noise_events_px", "noise_points_px", "events_noise_scale")
        return {k: getattr(self, k) for k in names}

    def sigma_px(self, events: bool) -> float:
        """The noise (std, px) the spline assumes for a cluster of events (``events``) or of points
        (a track table's samples, which have no ``kind``, count as points)."""
        return self.events_noise_scale * self.noise_events_px if events else self.noise_points_px


def window_centres(t: np.ndarray, dt_s: float) -> np.ndarray:
    """Centres (k + 1/2) dt of the windows [k dt, (k + 1) dt) from the first to the last time."""
    first, last = np.floor(t.min() / dt_s + 1e-9), np.floor(t.max() / dt_s + 1e-9)
    return (np.arange(first, last + 1) + 0.5) * dt_s


def _fit_distinct(t: np.ndarray, z: np.ndarray, sigma_px: float):
    """`fit_axis` on samples already collapsed to distinct, sorted times."""
    if len(t) < 4:
        return (
            np.polynomial.Polynomial.fit(t, z, min(1, len(t) - 1))
            if len(t) > 1
            else np.polynomial.Polynomial([z[0]])
        )
    with warnings.catch_warnings():  # FITPACK warns where s is met only approximately; the fit stands
        warnings.simplefilter("ignore")
        return UnivariateSpline(t, z, w=np.full(len(t), 1.0 / sigma_px), k=3, s=len(t))


def fit_axis(t: np.ndarray, z: np.ndarray, sigma_px: float):
    """The smoothing spline of z(t) for samples of noise ``sigma_px`` (callable, with
    ``.derivative()``), or a straight line (numpy polynomial) for fewer than 4 distinct times."""
    t, z = np.asarray(t, float), np.asarray(z, float)
    ct, cz, _, _ = _collapse_runs(np.array([0, len(t)]), t, z, z)  # one run, one axis (as x and y)
    return _fit_distinct(ct, cz, sigma_px)


def _derivative(fit):
    return fit.derivative() if hasattr(fit, "derivative") else fit.deriv()


def _distinct_samples(t, x, y, out_t, sigma_px):
    """(x, y, u, v) at ``out_t`` from smoothing splines fitted to (t, x) and (t, y), samples
    already collapsed to distinct, sorted times."""
    fx, fy = _fit_distinct(t, x, sigma_px), _fit_distinct(t, y, sigma_px)
    return fx(out_t), fy(out_t), _derivative(fx)(out_t), _derivative(fy)(out_t)


#: Rows of clusters collapsed at a time (whole clusters; a longer cluster alone).
_COLLAPSE_ROWS = 1 << 16


@njit(cache=True)
def _collapse_runs(bounds, t, x, y):  # pragma: no cover - numba
    """Each run ``bounds[k]:bounds[k + 1]`` of (t, x, y) collapsed to its distinct times, sorted,
    with the median of x and of y over the samples sharing each: the collapsed samples one run
    after another, and their run bounds. A run is put in time order by a stable sort (kept as it
    is when already in order), and a time's median is the mean of its sorted values' two middle
    ones, as numpy's median takes it."""
    n_runs = len(bounds) - 1
    ct, cx, cy = np.empty(len(t)), np.empty(len(t)), np.empty(len(t))
    out_bounds = np.zeros(n_runs + 1, np.int64)
    n = 0
    for k in range(n_runs):
        s, e = bounds[k], bounds[k + 1]
        rt, rx, ry = t[s:e], x[s:e], y[s:e]
        ordered = True
        for i in range(1, e - s):
            if rt[i] < rt[i - 1]:
                ordered = False
                break
        if not ordered:
            order = np.argsort(rt, kind="mergesort")
            rt, rx, ry = rt[order], rx[order], ry[order]
        i = 0
        while i < e - s:
            j = i + 1
            while j < e - s and rt[j] == rt[i]:
                j += 1
            ct[n] = rt[i]
            if j - i == 1:
                cx[n], cy[n] = rx[i], ry[i]
            else:
                cx[n], cy[n] = _middle(rx[i:j]), _middle(ry[i:j])
            n += 1
            i = j
        out_bounds[k + 1] = n
    return ct[:n].copy(), cx[:n].copy(), cy[:n].copy(), out_bounds


@njit(cache=True)
def _middle(values):  # pragma: no cover - numba
    """numpy's median of a few values: the mean of the sorted values' two middle ones."""
    v = np.sort(values)
    return 0.5 * (v[(len(v) - 1) // 2] + v[len(v) // 2])


def spline_tracks(table: pd.DataFrame, p: SplineParams) -> pd.DataFrame:
    """Smoothing-spline track samples of every cluster (or track) of ``table`` (column
    ``cluster_id`` or ``track_id``) at its window centres, in the order of the ids.

    The table is split into numpy slices once (a stable sort by id keeps each cluster's rows in
    their order): pandas' groupby and a DataFrame per cluster cost more than FITPACK's fits."""
    key = "cluster_id" if "cluster_id" in table else "track_id"
    if len(table) == 0:
        return empty_table(TRACK_COLUMNS)
    ids = table[key].to_numpy()
    # The detectors and the Kalman trackers hand their rows sorted by id already: no sort then.
    order = slice(None) if np.all(ids[1:] >= ids[:-1]) else np.argsort(ids, kind="stable")
    ids = ids[order]
    t, x, y = (table[c].to_numpy(float)[order] for c in ("t", "x", "y"))
    bounds = track_starts(ids)
    starts = bounds[:-1]
    if "kind" in table:  # a cluster with events among its rows is smoothed as events
        has_events = np.logical_or.reduceat((table["kind"] == "events").to_numpy()[order], starts)
    else:
        has_events = np.zeros(len(starts), bool)
    parts: list[tuple[np.ndarray, ...]] = []
    # The clusters' samples collapsed to distinct times 2**16 rows at a time (`_collapse_runs`,
    # compiled: per cluster, numpy's unique and median cost a fifth of the tracker's time beside
    # FITPACK's). All at once, the collapsed copy raised the tracker's peak on the largest test
    # sequence by 0.15 GB; in chunks it is within 14 MB of the per-cluster path's.
    cuts = np.unique(np.r_[np.searchsorted(bounds, np.arange(0, bounds[-1], _COLLAPSE_ROWS)), len(starts)])
    for first, last in itertools.pairwise(cuts):
        chunk = bounds[first : last + 1]
        lo, hi = chunk[0], chunk[-1]
        ct, cx, cy, cbounds = _collapse_runs(chunk - lo, t[lo:hi], x[lo:hi], y[lo:hi])
        for k in range(last - first):
            a, b = cbounds[k], cbounds[k + 1]
            out_t = window_centres(ct[a:b], p.dt_s)
            sigma = p.sigma_px(bool(has_events[first + k]))
            samples = _distinct_samples(ct[a:b], cx[a:b], cy[a:b], out_t, sigma)
            parts.append((np.full(len(out_t), ids[starts[first + k]], np.int64), out_t, *samples))
    columns = (np.concatenate(c) for c in zip(*parts, strict=True))
    return pd.DataFrame(dict(zip(("track_id", "t", "x", "y", "u", "v"), columns, strict=True)))


def cluster_splines(clusters: pd.DataFrame, p: SplineParams) -> pd.DataFrame:
    """`spline_tracks` of the clusters' measurements: in a grid run computed once for the four
    trackers that fit them alike (`stella_bench.grid.shared`)."""
    measured = measurements(clusters)
    return shared_table("spline-clusters", p.fit_params(), measured, lambda: spline_tracks(measured, p))


class SplineTracker(Tracker):
    name = "spline"
    description = "cubic smoothing spline per axis, smoothed to the measurement noise of the detection kind"
    Params = SplineParams
    shared_tables = ("spline-clusters",)

    def _track(self, clusters: pd.DataFrame, events: EventStream | None) -> pd.DataFrame:
        p = self.params
        if len(clusters) == 0:
            return empty_table(TRACK_COLUMNS)
        tracks = cluster_splines(clusters, p)
        return correct_positions(tracks, clusters, p.dt_s, p.beta) if p.correction else tracks
