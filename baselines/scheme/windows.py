"""The scheme's windows: half-open windows [k dt, (k + 1) dt) on a grid from t = 0, as event
streams (a Python loop) or as index ranges with row buffers (a compiled one), and the detection of
a compiled window loop into its pruned cluster table."""

from __future__ import annotations

from collections.abc import Iterator

import numba
import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream

from .pruning import prune
from .rows import ClusterBook

__all__ = [
    "compiled_detection",
    "emit_rows",
    "event_rows",
    "pixel_keys",
    "row_buffers",
    "scheme_stream",
    "scheme_windows",
    "window_bounds",
    "windows",
]


def windows(events: EventStream, dt_us: int) -> Iterator[tuple[int, int, int, EventStream]]:
    """(k, t0, t1, events) for the half-open windows [k dt, (k + 1) dt) that hold the stream's
    events; each event lies in exactly one window. The grid starts at t = 0, so window k is
    centred at (k + 1/2) dt whatever the stream, and trackers can report at those times."""
    if len(events) == 0:
        return
    for k in range(int(events.t[0]) // dt_us, int(events.t[-1]) // dt_us + 1):
        t0 = k * dt_us
        yield k, t0, t0 + dt_us, events.window(t0, t0 + dt_us)


def scheme_windows(
    events: EventStream, params
) -> tuple[EventStream, Iterator[tuple[int, int, int, EventStream]]]:
    """The stream a detector works on (ON events only unless ``params.on_only`` is false) and its
    windows of ``params.dt_s``."""
    stream = scheme_stream(events, params)
    return stream, windows(stream, round(params.dt_s * 1e6))


def scheme_stream(events: EventStream, params) -> EventStream:
    """The stream a detector works on: ON events only unless ``params.on_only`` is false."""
    return events.on() if params.on_only else events


def window_bounds(stream: EventStream, dt_s: float, extend_us: int = 0):
    """The windows [k dt, (k + 1) dt) of `windows` as index ranges, for a compiled window loop:
    (k, start, end, extended), each (W,), window w holding the events start[w] .. end[w] - 1 and,
    extended back by ``extend_us``, those from extended[w]. The stream must not be empty."""
    dt_us = round(dt_s * 1e6)
    k = np.arange(int(stream.t[0]) // dt_us, int(stream.t[-1]) // dt_us + 1, dtype=np.int64)
    start, end, extended = (
        np.searchsorted(stream.t, edge) for edge in (k * dt_us, (k + 1) * dt_us, k * dt_us - extend_us)
    )
    return k, start, end, extended


def compiled_detection(events: EventStream, params, window_rows, extend_us: int = 0) -> pd.DataFrame:
    """The cluster table of a detector whose window loop is compiled (pixelwise, dbscan, kdtree).

    ``window_rows(stream, start, end, extended)`` runs the loop over the windows of
    `window_bounds` (extended back by ``extend_us``) and returns the rows (event index, cluster
    id, window offset), each row one of the stream's events of weight 1; they are pruned (`prune`)
    into the table."""
    stream = scheme_stream(events, params)
    if len(stream) == 0:
        return prune(ClusterBook().columns(), "events", params)
    k, start, end, extended = window_bounds(stream, params.dt_s, extend_us)
    columns = event_rows(stream, list(window_rows(stream, start, end, extended)), k)
    del stream  # prune consumes the list: the rows are held once
    return prune(columns, "events", params)


@numba.njit(cache=True)
def row_buffers(n):
    """Room for a compiled window loop's rows (event index and cluster id int64, window offset
    int32: a sequence has far fewer than 2**31 windows): ``n`` rows, one per event at most."""
    return np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int32)


@numba.njit(cache=True)
def emit_rows(rows, m, first_event, local, ids, w):
    """Append a window's rows to ``rows`` (`row_buffers`) after its first ``m``: event
    ``first_event + e`` in cluster ``ids[local[e]]`` for each ``local[e] >= 0``, in event order.
    Returns the new row count."""
    row_event, row_cluster, row_window = rows
    for e in range(len(local)):
        if local[e] >= 0:
            row_event[m], row_cluster[m], row_window[m] = first_event + e, ids[local[e]], w
            m += 1
    return m


def event_rows(stream: EventStream, rows: list[np.ndarray], k: np.ndarray) -> list[np.ndarray]:
    """`prune`'s columns (a list, for it to consume) for rows that are the stream's events, weight
    1: ``rows`` = [event index, cluster id, window offset into ``k``] (a list, consumed: each
    index array is released once its columns are gathered, 100 MB at the peak of a 13 M-event
    sequence's detection)."""
    event, cluster, window = rows
    rows.clear()
    t = _gathered_float(stream.t, event)  # not stream.t[event].astype(): one array, not two
    # The positions as (head, tail) columns (`prune`): the events' own uint16, made float64 only
    # at the kept rows, where two float64 columns of every row were 77 MB more at the peak.
    none = np.empty(0, np.float64)
    x, y = (none, stream.x[event]), (none, stream.y[event])
    del event
    weight = np.broadcast_to(np.float64(1.0), (len(cluster),))  # read only at the kept rows: not made
    window = k[window]
    return [cluster, t, x, y, weight, window]


@numba.njit(cache=True)
def _gathered_float(values, index):
    """values[index] as float64."""
    out = np.empty(len(index), np.float64)
    for i in range(len(index)):
        out[i] = values[index[i]]
    return out


def pixel_keys(stream: EventStream) -> np.ndarray:
    """Flat pixel keys y * width + x (int64) of the stream's events."""
    return np.asarray(stream.y, np.int64) * stream.width + np.asarray(stream.x, np.int64)
