"""What a worker keeps between tasks: the last sequence's events and, once a cell has scored,
its ground truth on the evaluation grid (`SequenceCache`; one per worker process, `CACHE`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from stella_bench.data.dataset import open_dataset
from stella_bench.data.schema import SCORED_GROUND_TRUTH_COLUMNS
from stella_bench.data.sequence import flat_params
from stella_bench.data.track_parts import track_starts, whole_track_parts

__all__ = [
    "CACHE",
    "GROUND_TRUTH_PART_ROWS",
    "KeptSequence",
    "SequenceCache",
    "sequence_extras",
    "truth_on_grid_of",
]

#: Rows of a ground truth read at a time to put it on the evaluation grid (`truth_on_grid_of`).
GROUND_TRUTH_PART_ROWS = 1_000_000


def rotation_rate_hz(attrs: dict[str, Any]) -> float | None:
    """A disc sequence's rotation rate in Hz (generated, or fitted by disc-gt); None for others."""
    params = flat_params(attrs.get("params") or {})
    if params.get("scene") == "disc":
        return float(params["disc_rate_hz"])
    fitted = params.get("disc_gt")
    return float(fitted["rate_hz"]) if isinstance(fitted, dict) else None


def sequence_extras(seq) -> dict[str, Any]:
    """What a cell's record notes of its open sequence: the rotation rate (a disc) and duration (s)."""
    return {"disc_rate_hz": rotation_rate_hz(seq.attrs), "duration_s": seq.duration_s}


@dataclass
class KeptSequence:
    """What the cells of one sequence share: its events, |U^| (px/s), the record's extras (rate,
    duration) and, once the first cell has scored, its ground truth on the evaluation grid."""

    key: tuple
    events: Any
    peak: Any
    extras: dict[str, Any]
    truth: Any = None  # a TruthOnGrid


class SequenceCache:
    """The sequence of the tasks a worker ran last (one at most).

    A grid runs a detection's cells one after another, each on the same sequence (twelve trackers
    each, for a full abc sequence of 10 M events and 7 M ground-truth rows: 0.4-2.4 s to read and
    1.2 s to resample). The worker keeps the last sequence's events, and its ground truth as
    scoring needs it (a tenth of the table's 560 MB), for the next cell; a detection reads its
    events here too, so that the cells after it on its worker, and the sequence's next detection,
    need not read them again. They are keyed by the file's path, size and modification time, so
    a rewritten file is read again. The events are read-only views, and scoring does not change
    the truth. A worker holds one sequence at a time: another sequence's are dropped before it is
    read, and a detection drops the kept ground truth (`forget_truth`), which it does not need.
    """

    def __init__(self) -> None:
        self.held: KeptSequence | None = None

    def sequence(self, task, record: dict[str, Any]) -> KeptSequence:
        """The sequence of ``task`` (its ``dataset_dir`` and ``sequence``): read, or kept from the
        worker's previous task; ``record`` (a cell's) gets its extras."""
        dataset = open_dataset(task.dataset_dir)
        with dataset.open(task.sequence) as seq:  # opening checks the file (a fault of the data is named)
            stat = os.stat(seq.path)
            key = (os.path.realpath(seq.path), stat.st_size, stat.st_mtime_ns)
            if self.held is None or self.held.key != key:
                self.forget()
                peak = seq.attrs.get("peak_velocity_px_s")
                self.held = KeptSequence(key, seq.events(), peak, sequence_extras(seq))
        record.update(self.held.extras)
        return self.held

    def forget(self) -> None:
        """Drop everything held (before another sequence is read, or a pipeline reads its own)."""
        self.held = None

    def forget_truth(self) -> None:
        """Drop the kept sequence's ground truth (a detection's stage holds only the events)."""
        if self.held is not None:
            self.held.truth = None


#: This worker process's cache.
CACHE = SequenceCache()


def truth_on_grid_of(task, eval_dt_s: float):
    """The ground truth of ``task``'s sequence on the evaluation grid (None where the file has none).

    Only the scored columns are read (a full abc table's 12 columns are 580-750 MB, these 370-470
    MB), and a table sorted by track id is read `GROUND_TRUTH_PART_ROWS` rows at a time, whole
    tracks to a part (`metrics.truth_on_grid_parts`, the same bit for bit): the first cell of a
    sequence then peaks at the worker's base plus about 130 MB for the table's (track_id, t)
    keys, instead of plus the whole table and its resampling's temporaries (600 MB on a 13 M-event
    sequence), with the cell's events and tracks already held."""
    from stella_bench.metrics import truth_on_grid, truth_on_grid_parts

    with open_dataset(task.dataset_dir).open(task.sequence) as seq:
        if not seq.has_ground_truth:
            return None
        columns = [c for c in seq.ground_truth_columns if c in SCORED_GROUND_TRUTH_COLUMNS]
        keys = seq.ground_truth(["track_id", "t"])
        track_id, t = keys["track_id"].to_numpy(), keys["t"].to_numpy()
        del keys
        if not _parts_apply(track_id, t):  # small, unsorted or invalid: as one table (errors named)
            del track_id, t
            return truth_on_grid(seq.ground_truth(columns), eval_dt_s)
        bounds = whole_track_parts(track_starts(track_id), GROUND_TRUTH_PART_ROWS)
        t_range_s = (t.min(), t.max())
        del track_id, t
        parts = (seq.ground_truth(columns, slice(a, b)) for a, b in bounds)
        return truth_on_grid_parts(parts, t_range_s, eval_dt_s)


def _parts_apply(track_id: np.ndarray, t: np.ndarray) -> bool:
    """Whether a ground truth can be read in parts of whole tracks: larger than one part, track
    ids of an integer dtype and non-decreasing, times finite."""
    return (
        len(track_id) > GROUND_TRUTH_PART_ROWS
        and track_id.dtype.kind in "iu"
        and t.dtype.kind == "f"
        and bool(np.all(track_id[1:] >= track_id[:-1]))
        and bool(np.isfinite(t).all())
    )
