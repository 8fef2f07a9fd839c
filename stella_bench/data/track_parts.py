"""Parts of a long-form table sorted by track_id, cut only where a track starts: how the runner
reads a large ground truth and how the generator makes and writes one, a part at a time."""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["track_starts", "whole_track_parts"]


def track_starts(track_id: np.ndarray) -> np.ndarray:
    """Where each run of equal ``track_id`` (sorted) begins, then the row count: (n_runs + 1,)
    int64, the form `whole_track_parts` takes."""
    n = len(track_id)
    if n == 0:
        return np.zeros(1, np.int64)
    return np.r_[0, np.flatnonzero(track_id[1:] != track_id[:-1]) + 1, n].astype(np.int64)


def whole_track_parts(starts: np.ndarray, rows_per_part: int | None) -> list[tuple[int, int]]:
    """Row ranges [a, b) of parts of about ``rows_per_part`` rows cut only where a track starts.

    ``starts`` (n_tracks + 1,) nondecreasing: where each track's rows begin in the sorted table,
    then the row count (`track_starts`, or a counting sort's starts, where an id without rows
    repeats a value). A part ends at the first track start at or after ``rows_per_part`` rows, so
    a track longer than that is a part of its own; None or a table that fits gives one part. No
    part is empty unless the table is."""
    if rows_per_part is not None and not (
        isinstance(rows_per_part, int | np.integer)
        and not isinstance(rows_per_part, bool)
        and rows_per_part >= 1
    ):
        raise ValueError(f"rows_per_part must be an int >= 1 or None; got {rows_per_part!r}")
    n = int(starts[-1]) if len(starts) else 0
    if rows_per_part is None or n <= rows_per_part:
        return [(0, n)]
    cuts = [0]
    while cuts[-1] + rows_per_part < n:
        # The first track start at or after rows_per_part more rows; it lies beyond the cut.
        cut = int(starts[np.searchsorted(starts, cuts[-1] + rows_per_part)])
        if cut >= n:  # the last track runs to the end
            break
        cuts.append(cut)
    cuts.append(n)
    return list(itertools.pairwise(cuts))
