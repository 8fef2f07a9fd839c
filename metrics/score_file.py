"""Score a tracks file from any tracker against one sequence of a data set (``score-tracks``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from stella_bench.data.dataset import Dataset, SequenceEntry, open_dataset
from stella_bench.data.track_files import check_time_base, read_tracks, warn_on_extent

from .evaluate import evaluate

__all__ = ["find_sequence", "score_tracks_file"]


def find_sequence(dataset: Dataset, tracks_path: Path, name: str | None) -> SequenceEntry:
    """The named sequence; else the only one; else the one whose name starts the file name
    (STELLA writes ``<stem>_tracks.npz``)."""
    if name is not None:
        return dataset.entry(name)
    entries = list(dataset)
    if len(entries) == 1:
        return entries[0]
    stem = tracks_path.stem
    matches = [e for e in entries if stem == e.name or stem.startswith(e.name + "_")]
    if len(matches) == 1:
        return matches[0]
    names = ", ".join(e.name for e in entries[:10]) + (", ..." if len(entries) > 10 else "")
    raise ValueError(
        f"data set {dataset.manifest.name!r} has {len(entries)} sequences and the file name "
        f"{tracks_path.name!r} names {'several' if matches else 'none'} of them; "
        f"choose one with --sequence ({names})"
    )


def score_tracks_file(
    dataset_dir: str | os.PathLike,
    tracks_path: str | os.PathLike,
    *,
    sequence: str | None = None,
    format: str = "auto",
    fps: float | None = None,
    peak_velocity_px_s: float | None = None,
    gate_px: float = 5.0,
    eval_dt_s: float = 1e-3,
    outlier_factor: float | None = 2.5,
) -> dict[str, Any]:
    """Read ``tracks_path`` and score it against the ground truth of one sequence.

    ``peak_velocity_px_s`` defaults to the sequence's ``peak_velocity_px_s`` attribute. A tracks
    file reaching outside the sequence's sensor or time range raises `TrackExtentWarning`; one
    timed in another unit than seconds is refused (`check_time_base`).

    Returns
    -------
    dict
        Every metric by name, plus ``sequence``, ``tracks_file``, ``format``,
        ``n_dropped_nan_rows``, ``warnings`` and the evaluation parameters.
    """
    tracks_path = Path(tracks_path)
    if not tracks_path.is_file():  # the cheapest mistake to report, before the data set is read
        raise FileNotFoundError(f"{tracks_path}: no such file")
    dataset = open_dataset(dataset_dir)
    entry = find_sequence(dataset, tracks_path, sequence)
    loaded = read_tracks(tracks_path, format, fps=fps)
    with dataset.open(entry) as seq:
        gt = seq.ground_truth()
        if gt is None:
            raise ValueError(f"sequence {entry.name!r} has no ground truth to score against")
        if peak_velocity_px_s is None:
            peak_velocity_px_s = seq.attrs.get("peak_velocity_px_s")
            if peak_velocity_px_s is None:
                raise ValueError(
                    f"sequence {entry.name!r} records no peak_velocity_px_s; give one explicitly"
                )
        check_time_base(loaded.tracks, seq.duration_s, str(tracks_path))
        problems = warn_on_extent(loaded.tracks, seq.width, seq.height, seq.duration_s, margin_px=gate_px)
    scores = evaluate(
        loaded.tracks,
        gt,
        peak_velocity_px_s=peak_velocity_px_s,
        gate_px=gate_px,
        eval_dt_s=eval_dt_s,
        outlier_factor=outlier_factor,
    )
    return {
        **scores.metrics,
        "sequence": entry.name,
        "tracks_file": str(tracks_path),
        "format": loaded.format,
        "n_dropped_nan_rows": loaded.n_dropped_nan,
        "warnings": problems,
        **scores.params,
    }
