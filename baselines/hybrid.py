"""The paper's hybrid trackers: Kalman positions with spline velocities, in three combinations.

- ``hybrid-xk-us``: positions from the Kalman filter, velocities from a spline on the raw cluster data;
- ``hybrid-xk-uks``: Kalman positions, velocities from a spline fitted to the Kalman positions;
- ``hybrid-xks-uks``: positions and velocities from the spline fitted to the Kalman positions.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.grid.shared import shared_table
from stella_bench.plugins import Range, Tracker, param

from .correction import correct_positions
from .kalman import KalmanParams, KalmanTracker
from .spline import SplineParams, cluster_splines, spline_tracks

__all__ = ["HybridParams", "HybridXkUks", "HybridXkUs", "HybridXksUks"]

_SPLINE_ONLY = ("events_noise_scale",)
_SHARED = ("dt_s", "noise_events_px", "noise_points_px", "beta")


@dataclass(frozen=True)
class HybridParams(KalmanParams):
    events_noise_scale: float = param(
        2.0,
        "",
        "spline: its noise for events is this x noise_events_px (their scatter is correlated)",
        search=Range(0.5, 5.0, log=True),
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        self.spline()  # validates the spline fields

    def spline(self) -> SplineParams:
        return SplineParams(**{k: getattr(self, k) for k in (*_SHARED, *_SPLINE_ONLY)})

    def kalman(self) -> dict:
        """The Kalman tracker's own parameters (its correction off: applied once, at the end)."""
        names = {f.name for f in fields(KalmanParams)}
        return {k: getattr(self, k) for k in names if k != "correction"}


class _Hybrid(Tracker):
    Params = HybridParams

    def _track(self, clusters: pd.DataFrame, events: EventStream | None) -> pd.DataFrame:
        p = self.params
        kalman = KalmanTracker(**p.kalman()).run(clusters, events)
        if len(kalman) == 0:
            return kalman
        tracks = self._combine(clusters, kalman, p.spline())
        return correct_positions(tracks, clusters, p.dt_s, p.beta) if p.correction else tracks

    def _combine(self, clusters: pd.DataFrame, kalman: pd.DataFrame, sp: SplineParams) -> pd.DataFrame:
        raise NotImplementedError


def _on_kalman(kalman: pd.DataFrame, sp: SplineParams) -> pd.DataFrame:
    """A spline fitted to each track's Kalman positions, evaluated at the same window centres: in
    a grid run computed once for the four trackers that fit the same Kalman tracks
    (`stella_bench.grid.shared`)."""
    return shared_table("spline-kalman", sp.fit_params(), kalman, lambda: spline_tracks(kalman, sp))


class HybridXkUs(_Hybrid):
    name = "hybrid-xk-us"
    shared_tables = ("spline-clusters",)
    description = "Kalman positions, velocities from a spline on the raw cluster data"

    def _combine(self, clusters, kalman, sp):
        raw = cluster_splines(clusters, sp)
        return kalman.assign(u=raw["u"].to_numpy(), v=raw["v"].to_numpy())


class HybridXkUks(_Hybrid):
    name = "hybrid-xk-uks"
    shared_tables = ("spline-kalman",)
    description = "Kalman positions, velocities from a spline fitted to the Kalman positions"

    def _combine(self, clusters, kalman, sp):
        smooth = _on_kalman(kalman, sp)
        return kalman.assign(u=smooth["u"].to_numpy(), v=smooth["v"].to_numpy())


class HybridXksUks(_Hybrid):
    name = "hybrid-xks-uks"
    shared_tables = ("spline-kalman",)
    description = "positions and velocities from a spline fitted to the Kalman positions"

    def _combine(self, clusters, kalman, sp):
        return _on_kalman(kalman, sp)
