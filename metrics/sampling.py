"""Tracks resampled on the uniform evaluation grid t_k = k * eval_dt_s.

Each track is linearly interpolated (x, y, u, v) inside its own time span only, never extrapolated.
A grid instant within 1e-9 grid steps of a track's first or last sample counts as inside, so that
float round-off in ``k * dt`` never drops the end samples of a track sampled on the grid itself.
Ground-truth visibility at an instant is that of the nearest ground-truth sample (the earlier one
on a tie).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from stella_bench.data.track_parts import track_starts

__all__ = ["GridSamples", "resample", "resample_parts"]

_EDGE_TOLERANCE = 1e-9  # in grid steps
_EMPTY = pd.DataFrame({c: np.empty(0) for c in ("track_id", "t", "x", "y", "u", "v")})


@dataclass(frozen=True)
class GridSamples:
    """Samples of many tracks on the evaluation grid, sorted by (track, k).

    Attributes
    ----------
    track : (M,) ndarray of int64
        Index into ``track_ids`` of each sample.
    k : (M,) ndarray of int64
        Grid index; the instant is ``k * dt`` s.
    x, y : (M,) ndarray of float64
        Position in px.
    u, v : (M,) ndarray of float64
        Velocity in px/s.
    track_ids : (T,) ndarray of int64
        The original ids of the tracks, sorted; tracks without a sample on the grid are included.
    """

    track: np.ndarray
    k: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    track_ids: np.ndarray

    def __len__(self) -> int:
        return len(self.k)

    @property
    def n_tracks(self) -> int:
        return len(self.track_ids)

    def select(self, mask: np.ndarray) -> GridSamples:
        """The samples where ``mask`` is true (tracks keep their indices)."""
        return GridSamples(
            self.track[mask],
            self.k[mask],
            self.x[mask],
            self.y[mask],
            self.u[mask],
            self.v[mask],
            self.track_ids,
        )

    def samples_per_track(self) -> np.ndarray:
        """(T,) number of grid samples of each track."""
        return np.bincount(self.track, minlength=self.n_tracks)


def resample(table: pd.DataFrame, dt_s: float, *, visible_only: bool = False) -> GridSamples:
    """Interpolate a long-form track table onto the grid ``t_k = k * dt_s``.

    Parameters
    ----------
    table : pandas.DataFrame
        Columns ``track_id``, ``t`` (s), ``x``, ``y`` (px), ``u``, ``v`` (px/s), and ``visible``
        when ``visible_only``; (track_id, t) pairs unique.
    dt_s : float
        Grid step in s.
    visible_only : bool, default False
        Keep only instants whose nearest sample is visible (ground truth).

    Returns
    -------
    GridSamples
    """
    return _resample(table, dt_s, visible_only, None)


def resample_parts(
    parts: Iterable[pd.DataFrame], dt_s: float, t_range_s: tuple[float, float], *, visible_only: bool = False
) -> GridSamples:
    """`resample` of a table read in parts, without ever holding the whole table.

    Each part holds whole tracks, and the parts come in increasing track id (a ground truth of
    10 M rows read a million rows at a time: its scored columns are 470 MB). The result equals
    `resample` of the concatenated table bit for bit: each part's bracketing search is shifted as
    the whole table's would be (``t_range_s``, the (min, max) of the whole table's ``t`` in s, and
    the tracks before the part), so float round-off resolves every near tie the same way.
    """
    t_min = float(t_range_s[0])
    span = float(t_range_s[1] - t_min) + 1.0
    pieces: list[GridSamples] = []
    n_tracks = 0
    for part in parts:
        piece = _resample(part, dt_s, visible_only, (t_min, span, n_tracks))
        pieces.append(replace(piece, track=piece.track + n_tracks))
        n_tracks += piece.n_tracks
    if not pieces:
        return _resample(_EMPTY, dt_s, False, None)
    return GridSamples(
        *(np.concatenate([getattr(p, name) for p in pieces]) for name in ("track", "k", "x", "y", "u", "v")),
        np.concatenate([p.track_ids for p in pieces]),
    )


def _resample(table: pd.DataFrame, dt_s: float, visible_only: bool, frame: tuple | None) -> GridSamples:
    """`resample`; ``frame`` (t_min s, span s, the number of tracks before this table) places the
    bracketing search as in a larger table of which this is a part (`resample_parts`)."""
    tid = table["track_id"].to_numpy(np.int64)
    t = table["t"].to_numpy(np.float64)
    # A generated ground truth comes sorted by (track, t): then no sort and no sorted copies (for a
    # full abc table, 1.5 s and 340 MB); otherwise a stable sort, which leaves such a table as is.
    order = slice(None) if _sorted_by_track_time(tid, t) else np.lexsort((t, tid))
    tid, t = tid[order], t[order]
    values = [table[c].to_numpy(np.float64)[order] for c in ("x", "y", "u", "v")]
    bounds = track_starts(tid)
    start, count = bounds[:-1], np.diff(bounds)
    track_ids, last = tid[start], bounds[1:] - 1
    n_tracks = len(track_ids)
    if len(t) == 0:
        empty_f, empty_i = np.empty(0), np.empty(0, np.int64)
        return GridSamples(empty_i, empty_i, empty_f, empty_f, empty_f, empty_f, track_ids)

    k_first = np.ceil(t[start] / dt_s - _EDGE_TOLERANCE).astype(np.int64)
    k_last = np.floor(t[last] / dt_s + _EDGE_TOLERANCE).astype(np.int64)
    n_inst = np.maximum(k_last - k_first + 1, 0)
    track = np.repeat(np.arange(n_tracks), n_inst)
    offsets = np.cumsum(n_inst) - n_inst
    k = k_first[track] + (np.arange(len(track)) - offsets[track])
    tk = np.clip(k * dt_s, t[start][track], t[last][track])

    # Bracketing samples by one searchsorted over all tracks at once: shifting each track's times
    # by track_index * span keeps the concatenated key sorted, and equal shifts of equal times
    # stay equal, so an instant on a sample finds that sample.
    base = 0
    if frame is None:
        t_min = t.min()
        span = float(t.max() - t_min) + 1.0
    else:
        t_min, span, base = frame
    sample_track = np.repeat(np.arange(base, base + n_tracks), count)
    key = (t - t_min) + sample_track * span
    i = np.searchsorted(key, (tk - t_min) + (track + base) * span, side="right") - 1
    i = np.clip(i, start[track], last[track])
    j = np.minimum(i + 1, last[track])
    gap = t[j] - t[i]
    w = np.divide(tk - t[i], gap, out=np.zeros_like(tk), where=gap > 0)
    w = np.clip(w, 0.0, 1.0)
    x, y, u, v = (a[i] + w * (a[j] - a[i]) for a in values)
    samples = GridSamples(track, k, x, y, u, v, track_ids)
    if visible_only:
        visible = table["visible"].to_numpy(bool)[order]
        nearest = np.where(w <= 0.5, i, j)
        samples = samples.select(visible[nearest])
    return samples


def _sorted_by_track_time(tid: np.ndarray, t: np.ndarray) -> bool:
    """Whether rows are sorted by track, then time (ties allowed): what a stable sort leaves as is."""
    same = tid[1:] == tid[:-1]
    return bool(np.all(tid[1:] >= tid[:-1]) and np.all(t[1:][same] >= t[:-1][same]))
