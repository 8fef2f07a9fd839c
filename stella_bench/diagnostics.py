"""Diagnostics of an event stream that say whether a recording can be trusted.

`row_timestamp_ratio`: the STELLA paper's readout check (section 3.2). Per row, the number of
distinct timestamps over the number of events, N_unique / N_total, averaged over the rows that have
events. A readout that keeps up gives each event its own time (ratio near 1); a saturated arbiter
reads a row's events out together at one time, and the ratio falls. The paper keeps only sequences
whose ratio exceeds `READOUT_RATIO_MIN`.
"""

from __future__ import annotations

import numpy as np

from .events import EventStream

__all__ = ["READOUT_RATIO_MIN", "readout_ok", "row_timestamp_ratio"]

#: Sequences at or below this ratio are not used (the paper's rule).
READOUT_RATIO_MIN = 0.2


def row_timestamp_ratio(events: EventStream) -> float:
    """Mean over rows with events of (distinct timestamps in the row) / (events in the row); NaN
    for an empty stream."""
    if len(events) == 0:
        return float("nan")
    y = events.y.astype(np.int64)
    order = np.lexsort((events.t, y))
    ys, ts = y[order], events.t[order]
    new = np.ones(len(ys), bool)
    new[1:] = (ys[1:] != ys[:-1]) | (ts[1:] != ts[:-1])
    total = np.bincount(ys, minlength=events.height)
    unique = np.bincount(ys[new], minlength=events.height)
    rows = total > 0
    return float(np.mean(unique[rows] / total[rows]))


def readout_ok(ratio: float) -> bool:
    """The paper's rule: keep a sequence whose ratio exceeds `READOUT_RATIO_MIN`."""
    return bool(ratio > READOUT_RATIO_MIN)
