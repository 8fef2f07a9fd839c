"""A stored cell's files: its record, tracks, scores and metrics, written as one folder
(`stella_bench.grid.results.commit_folder`) and read back for a leaderboard (`load_scores`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench.data._npz import save_npz
from stella_bench.grid.results import commit_folder, file_digests, read_json, write_json, write_table_npz

__all__ = [
    "CELL_FILE",
    "CLUSTERS_FILE",
    "DETECTION_FILE",
    "SCORES_FILE",
    "TRACKS_FILE",
    "load_scores",
    "save_scores",
    "write_cell",
    "write_cell_files",
]

DETECTION_FILE = "detection.json"
CELL_FILE = "cell.json"
#: A cell's tracks (left out under ``run --keep scores``), a detection's clusters, a cell's scores.
TRACKS_FILE = "tracks.npz"
CLUSTERS_FILE = "clusters.npz"
SCORES_FILE = "scores.npz"


def write_cell(task, record: dict[str, Any], tracks, scores) -> None:
    """Store a cell: its tracks (where kept) and scores where it has them, and its record."""
    tracks = tracks if task.keep_tracks else None
    commit_folder(
        Path(task.path), lambda folder: write_cell_files(folder, record, tracks, scores), replace=task.replace
    )


def write_cell_files(folder: Path, record: dict[str, Any], tracks, scores) -> None:
    """A cell's files in ``folder`` (being committed, `commit_folder`): its tracks and its scores
    and metrics where it has them (None: not stored), then its record, listing their digests. The
    grid's cells and submitted results (`stella_bench.grid.external`) are stored alike."""
    if tracks is not None:
        write_table_npz(folder / TRACKS_FILE, tracks)
    if scores is not None:
        save_scores(folder / SCORES_FILE, scores)
        write_json(folder / "metrics.json", scores.metrics)
    record["files"] = file_digests(folder)
    write_json(folder / CELL_FILE, record)


def save_scores(path: Path, scores) -> None:
    """A `SequenceScores`' statistics and per-pair errors as ``.npz`` (what exact pooling needs)."""
    arrays = {f"stats/{k}": np.asarray(v, np.float64) for k, v in scores.stats.items()}
    arrays.update({f"errors/{k}": np.asarray(v, np.float32) for k, v in scores.errors.items()})
    with open(path, "wb") as f:
        save_npz(f, arrays)


def load_scores(folder: str | os.PathLike):
    """The `SequenceScores` of a stored ``ok`` cell."""
    from stella_bench.metrics import SequenceScores

    folder = Path(folder)
    stats, errors = {}, {}
    with np.load(folder / SCORES_FILE, allow_pickle=False) as data:
        for key in data.files:  # each member read once: a leaderboard reads 2016 of these files
            if key.startswith("stats/"):
                value = data[key]
                stats[key[6:]] = value if value.ndim else float(value)
            elif key.startswith("errors/"):
                errors[key[7:]] = data[key]
    metrics = read_json(folder / "metrics.json")
    metrics = {k: (float("nan") if v is None else v) for k, v in metrics.items()}
    return SequenceScores(metrics=metrics, stats=stats, errors=errors)
