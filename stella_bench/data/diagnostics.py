"""Diagnostics of an event stream that say whether a recording can be trusted.

`row_timestamp_ratio`: the STELLA paper's readout check (section 3.2). Per row, the number of
distinct timestamps over the number of events, N_unique / N_total, averaged over the rows that have
events. A readout that keeps up gives each event its own time (ratio near 1); a saturated arbiter
reads a row's events out together at one time, and the ratio falls. The paper keeps only sequences
whose ratio exceeds `READOUT_RATIO_MIN`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from stella_bench.data.events import EventStream

__all__ = ["READOUT_RATIO_MIN", "RowTimestampCounter", "readout_ok", "row_timestamp_ratio"]

#: Sequences at or below this ratio are not used (the paper's rule).
READOUT_RATIO_MIN = 0.2


class RowTimestampCounter:
    """`row_timestamp_ratio` accumulated chunk by chunk (a file too large to hold): per row, events
    and distinct times; a row's run of one time continued from the previous chunk counts once.
    Chunks must come in time order, as a RAW file's do."""

    def __init__(self, height: int) -> None:
        self.total = np.zeros(height, np.int64)
        self.unique = np.zeros(height, np.int64)
        self.last = np.full(height, -1, np.int64)

    def add(self, y: np.ndarray, t: np.ndarray) -> None:
        if not len(t):
            return
        if len(t) > 1 and np.all(t[1:] >= t[:-1]):
            # In time order (every sequence file): one pass, no sort of the whole chunk.
            _count_in_time_order(np.asarray(y), np.asarray(t), self.total, self.unique, self.last)
            return
        y = y.astype(np.int64)
        order = np.lexsort((t, y))
        ys, ts = y[order], t[order]
        new = np.ones(len(ys), bool)
        new[1:] = (ys[1:] != ys[:-1]) | (ts[1:] != ts[:-1])
        first_of_row = np.ones(len(ys), bool)
        first_of_row[1:] = ys[1:] != ys[:-1]
        new &= ~(first_of_row & (ts == self.last[ys]))
        self.total += np.bincount(ys, minlength=len(self.total))
        self.unique += np.bincount(ys[new], minlength=len(self.total))
        last_of_row = np.ones(len(ys), bool)
        last_of_row[:-1] = ys[:-1] != ys[1:]
        self.last[ys[last_of_row]] = ts[last_of_row]

    def ratio(self) -> float | None:
        rows = self.total > 0
        return float(np.mean(self.unique[rows] / self.total[rows])) if rows.any() else None


@njit(cache=True)
def _count_in_time_order(y, t, total, unique, last):  # pragma: no cover - numba
    """`RowTimestampCounter.add` for events sorted by t: an event starts a new distinct time in
    its row when its time differs from the row's last one. Numba: one pass over ~10 M events
    instead of a lexsort of them (2 s)."""
    for i in range(len(t)):
        row = y[i]
        total[row] += 1
        if t[i] != last[row]:
            unique[row] += 1
            last[row] = t[i]


def row_timestamp_ratio(events: EventStream) -> float:
    """Mean over rows with events of (distinct timestamps in the row) / (events in the row); NaN
    for an empty stream."""
    counter = RowTimestampCounter(events.height)
    counter.add(events.y, events.t)
    ratio = counter.ratio()
    return float("nan") if ratio is None else ratio


def readout_ok(ratio: float) -> bool:
    """The paper's rule: keep a sequence whose ratio exceeds `READOUT_RATIO_MIN`."""
    return bool(ratio > READOUT_RATIO_MIN)
