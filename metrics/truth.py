"""The ground truth as scoring sees it: the visible instants on the evaluation grid, prepared once
per sequence for the many track tables scored against it.

A full abc ground truth is 7 M rows at 10 kHz (560 MB); on the 1 ms grid its visible samples are a
tenth of that. `evaluate` prepares it from the table on every call; a caller scoring several
predictions of one sequence (the runner: every tracker of every detector) prepares it once with
`truth_on_grid` and hands that to `evaluate` instead of the table, with the same results.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench._validation import check_positive
from stella_bench.data.schema import SCORED_GROUND_TRUTH_COLUMNS, validate_ground_truth

from .sampling import GridSamples, resample, resample_parts

__all__ = ["TruthOnGrid", "truth_on_grid", "truth_on_grid_parts"]


@dataclass(frozen=True)
class TruthOnGrid:
    """A sequence's visible ground truth on the grid ``t_k = k * eval_dt_s``.

    Attributes
    ----------
    samples : GridSamples
        The visible instants of every true track (`sampling.resample` with ``visible_only``).
    ring : (T,) ndarray of int64
        The ``ring`` of each track of ``samples`` (a disc's pattern ring; 0 where the ground truth
        has none).
    eval_dt_s : float
        The grid step, s.
    """

    samples: GridSamples
    ring: np.ndarray
    eval_dt_s: float


def truth_on_grid(gt: pd.DataFrame, eval_dt_s: float = 1e-3) -> TruthOnGrid:
    """Validate a ground-truth table's scored columns (`SCORED_GROUND_TRUTH_COLUMNS`: it may hold
    only those) and resample its visible instants on the grid of step ``eval_dt_s`` (s)."""
    eval_dt_s = check_positive("eval_dt_s", eval_dt_s)
    validate_ground_truth(gt, SCORED_GROUND_TRUTH_COLUMNS)
    samples = resample(gt, eval_dt_s, visible_only=True)
    return TruthOnGrid(samples, _ring_of(gt, samples), eval_dt_s)


def truth_on_grid_parts(
    parts: Iterable[pd.DataFrame], t_range_s: tuple[float, float], eval_dt_s: float = 1e-3
) -> TruthOnGrid:
    """`truth_on_grid` of a ground truth read in parts, the same bit for bit, holding one part at a
    time (a full abc table's scored columns are 370-470 MB; its visible grid samples 30-40 MB).

    Parameters
    ----------
    parts : iterable of pandas.DataFrame
        The table's rows in parts, each holding whole tracks, the parts in increasing track id;
        each is validated as `truth_on_grid` validates a table.
    t_range_s : (float, float)
        The (min, max) of the whole table's ``t``, s.
    eval_dt_s : float, default 1e-3
        The grid step, s.
    """
    eval_dt_s = check_positive("eval_dt_s", eval_dt_s)
    rings: list[pd.Series] = []  # each part's ring per track, where the table has the column

    def checked(parts):
        first_row = 0
        for part in parts:
            try:
                validate_ground_truth(part, SCORED_GROUND_TRUTH_COLUMNS)
            except ValueError as exc:
                raise ValueError(f"{exc} (row numbers from the part starting at row {first_row})") from None
            first_row += len(part)
            if "ring" in part.columns:
                rings.append(_rings_by_track(part))
            yield part

    samples = resample_parts(checked(parts), eval_dt_s, t_range_s, visible_only=True)
    return TruthOnGrid(samples, _ring_array(pd.concat(rings) if rings else None, samples), eval_dt_s)


def _ring_of(gt: pd.DataFrame, g: GridSamples) -> np.ndarray:
    """The ``ring`` of each ground-truth track of ``g`` (0 where the ground truth has none)."""
    return _ring_array(_rings_by_track(gt) if "ring" in gt.columns else None, g)


def _rings_by_track(gt: pd.DataFrame) -> pd.Series:
    return gt.groupby("track_id")["ring"].first()


def _ring_array(rings: pd.Series | None, g: GridSamples) -> np.ndarray:
    if rings is None:
        return np.zeros(g.n_tracks, np.int64)
    return rings.reindex(g.track_ids).fillna(0).to_numpy(np.int64)
