"""Ground-truth visibility from event evidence: an instant counts only where the sensor saw it.

A ground-truth sample (t, x, y) of a particle with image size sigma is *visible* when at least
``visible_min_events`` events (of both polarities, or ON only) fall within ``radius =
visible_radius_sigma * sigma + visible_radius_px`` of (x, y) and within ``visible_window_us`` of t
(``|t_event - t| <= window``), and the spot could fire at all (the flag the generator computed
before, kept as the ground-truth column ``can_fire``). So a particle too dim or too slow to make
events is not counted against a tracker, and the ground truth's positions themselves score
t_covered = 1.

The defaults (one event of either polarity within 2 sigma + 1 px and +-1 ms) are the strictest
rule that keeps what trackers do find (benchmarks/visibility_rule.py): a tracker with a memory
(the recurrent detector, the Kalman filter's prediction across a window without a detection)
follows particles through short stretches in which they fire nothing, so requiring more events,
or ON events only, removed 1.5-10 % of the instants that the best pair matched.

The count looks at events, not at which particle made them: a neighbour's events within the
radius count too, which ``can_fire`` keeps from lighting a particle that could not fire itself.
Background noise adds about 2 x rate x pi r^2 x 2 window events (0.01 at the defaults).

The search is a numba kernel over a spatial hash (events grouped by cell of ``_CELL_PX``, in time
order within each cell): per sample, a binary search in time in each cell the disc touches, then a
scan that stops at the ``min_events``-th event. Deterministic, and independent of any batching.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream

__all__ = ["event_evidence", "visibility_rule", "visible_by_events"]

#: Side of the spatial hash's cells, px: larger than any radius in use, so a disc touches at most
#: 2 x 2 cells, and small enough that a cell holds few events of a 2 ms window.
_CELL_PX = 8


@numba.njit(cache=True)
def _count_near(
    cell_start, ev_x, ev_y, ev_t, n_cx, n_cy, s_x, s_y, s_t, s_r, window_us, need
):  # pragma: no cover - compiled
    """For each sample, whether at least ``need`` events lie within s_r of (s_x, s_y) and within
    window_us of s_t (events grouped by cell, each cell's events sorted by t)."""
    out = np.zeros(len(s_x), np.bool_)
    for i in range(len(s_x)):
        x, y, r = s_x[i], s_y[i], s_r[i]
        r2 = r * r
        cx0 = max(int(np.floor((x - r) / _CELL_PX)), 0)
        cx1 = min(int(np.floor((x + r) / _CELL_PX)), n_cx - 1)
        cy0 = max(int(np.floor((y - r) / _CELL_PX)), 0)
        cy1 = min(int(np.floor((y + r) / _CELL_PX)), n_cy - 1)
        t_lo, t_hi = s_t[i] - window_us, s_t[i] + window_us
        found = 0
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                c = cy * n_cx + cx
                a, b = cell_start[c], cell_start[c + 1]
                if a == b:
                    continue
                j = a + np.searchsorted(ev_t[a:b], t_lo, side="left")
                while j < b and ev_t[j] <= t_hi and found < need:
                    dx, dy = ev_x[j] - x, ev_y[j] - y
                    if dx * dx + dy * dy <= r2:
                        found += 1
                    j += 1
                if found >= need:
                    break
            if found >= need:
                break
        out[i] = found >= need
    return out


def event_evidence(
    events: EventStream,
    t_s: np.ndarray,
    x_px: np.ndarray,
    y_px: np.ndarray,
    radius_px: np.ndarray,
    *,
    window_us: float,
    min_events: int,
) -> np.ndarray:
    """Whether each sample has at least ``min_events`` of ``events`` near it in space and time.

    Parameters
    ----------
    events : EventStream
        The events to count (already restricted to the polarity that counts).
    t_s, x_px, y_px : (S,) ndarray
        Sample times (s) and positions (px, pixel centres at integers).
    radius_px : (S,) ndarray or float
        Radius of each sample's disc, px (an event at pixel (i, j) counts at distance
        hypot(i - x, j - y) <= radius).
    window_us : float
        Half-width of the time window, us (inclusive on both sides).
    min_events : int
        Events needed; ``min_events <= 0`` makes every sample visible.

    Returns
    -------
    (S,) ndarray of bool
    """
    n = len(t_s)
    if min_events <= 0:
        return np.ones(n, bool)
    if n == 0 or len(events) == 0:
        return np.zeros(n, bool)
    cells = _EventCells(events)
    radius = np.broadcast_to(np.asarray(radius_px, np.float64), (n,))
    out = np.empty(n, bool)
    for a in range(0, n, _SAMPLES_PER_PART):
        part = slice(a, a + _SAMPLES_PER_PART)
        out[part] = cells.count_near(t_s[part], x_px[part], y_px[part], radius[part], window_us, min_events)
    return out


#: Samples searched at a time: their float64 copies stay a few MB, not a full abc ground truth's
#: 7 M rows at once (the search itself is per sample, so the parts change nothing).
_SAMPLES_PER_PART = 1 << 20


class _EventCells:
    """Events grouped by cell of the spatial hash, each cell's in time order."""

    def __init__(self, events: EventStream) -> None:
        self.n_cx = -(-events.width // _CELL_PX)
        self.n_cy = -(-events.height // _CELL_PX)
        # Events are in time order: a stable counting sort by cell keeps it per cell. One compiled
        # scatter: the cell indices and an order array (event-long int64 each, 150 MB for a full
        # abc sequence's 9.4 M events) were held besides the sorted copies.
        self.cell_start, self.x, self.y, self.t = _sorted_by_cell(
            events.x, events.y, events.t, self.n_cx, self.n_cy
        )

    def count_near(self, t_s, x_px, y_px, radius_px, window_us: float, min_events: int) -> np.ndarray:
        return _count_near(
            self.cell_start,
            self.x,
            self.y,
            self.t,
            self.n_cx,
            self.n_cy,
            np.ascontiguousarray(x_px, np.float64),
            np.ascontiguousarray(y_px, np.float64),
            np.ascontiguousarray(np.asarray(t_s, np.float64) * 1e6),
            np.ascontiguousarray(radius_px, np.float64),
            float(window_us),
            int(min_events),
        )


@numba.njit(cache=True)
def _sorted_by_cell(x, y, t, n_cx, n_cy):  # pragma: no cover - compiled
    """x, y, t grouped by cell of the spatial hash, (y // _CELL_PX) * n_cx + x // _CELL_PX, in
    input order within a cell (a stable counting sort), and each cell's start ((n_cx n_cy + 1,))."""
    n_cells = n_cx * n_cy
    start = np.zeros(n_cells + 1, np.int64)
    for i in range(len(x)):
        start[(np.int64(y[i]) // _CELL_PX) * n_cx + np.int64(x[i]) // _CELL_PX + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    at = start[:-1].copy()
    xs, ys, ts = np.empty_like(x), np.empty_like(y), np.empty_like(t)
    for i in range(len(x)):
        c = (np.int64(y[i]) // _CELL_PX) * n_cx + np.int64(x[i]) // _CELL_PX
        j = at[c]
        xs[j], ys[j], ts[j] = x[i], y[i], t[i]
        at[c] = j + 1
    return start, xs, ys, ts


def visible_by_events(gt, events: EventStream, params: dict) -> np.ndarray:
    """The ground truth's ``visible`` column: ``can_fire`` and event evidence (module docstring).

    Parameters
    ----------
    gt : pandas.DataFrame
        Ground truth with ``t`` (s), ``x``, ``y``, ``sigma_px`` (px) and ``can_fire``.
    events : EventStream
        The sequence's final events (after any readout and mask).
    params : dict
        ``visible_min_events``, ``visible_radius_sigma``, ``visible_radius_px``,
        ``visible_window_us`` and ``visible_polarity`` ('both', or 'on': ON events only, as every
        baseline and the paper's pipelines see them).
    """
    return visibility_rule(events, params)(gt)


def visibility_rule(events: EventStream, params: dict) -> Callable[[pd.DataFrame], np.ndarray]:
    """`visible_by_events` for ground truth that comes in parts: the events' spatial hash is built
    once, and the returned function gives each part's ``visible`` column (each sample is judged on
    its own, so the parts' columns joined are the whole table's)."""
    min_events = params["visible_min_events"]
    counted = events.on() if params["visible_polarity"] == "on" else events
    cells = _EventCells(counted) if min_events > 0 and len(counted) else None

    def visible(gt: pd.DataFrame) -> np.ndarray:
        can_fire = gt["can_fire"].to_numpy(bool)
        if min_events <= 0:
            return can_fire.copy()
        out = np.zeros(len(gt), bool)
        if cells is None:
            return out
        t, x, y, sigma = (gt[c].to_numpy(float) for c in ("t", "x", "y", "sigma_px"))
        for a in range(0, len(gt), _SAMPLES_PER_PART):  # a part at a time: the gathers stay small
            idx = a + np.flatnonzero(can_fire[a : a + _SAMPLES_PER_PART])  # no search where it cannot fire
            radius = params["visible_radius_sigma"] * sigma[idx] + params["visible_radius_px"]
            out[idx] = cells.count_near(
                t[idx], x[idx], y[idx], radius, params["visible_window_us"], min_events
            )
        return out

    return visible
