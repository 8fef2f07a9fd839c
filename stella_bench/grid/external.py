"""Results from outside stella-bench as cells of a results folder: one tracks file per sequence.

A researcher whose tracker is not a Python plugin (a MATLAB pipeline, STELLA's GUI, trackpy)
exports one tracks file per sequence, named after the sequence (``seq_012.csv``, ``seq_012.npz``,
any format `stella_bench.data.track_files.read_tracks` reads), and `submit_tracks` scores each
exactly as `run` scores a cell (same metrics, same scoring options) and stores it as a cell of a
method of kind ``submission`` named by the submission (`stella_bench.grid.method`). The
leaderboard pools and bootstraps those cells like any others, and `score --baseline NAME`
compares a plugin with them.

A cell's path derives from the data set, the sequence, the name, the tracks file's sha256, the
filters and the scoring, so submitting a changed file makes a new cell, and the leaderboard reads
the newest.

``filters`` (``submit --filters``) run on each file's tracks before they are scored, as a chain's
run after its tracker; they see no detections (a submission has none). The row is the submission
filtered, ``NAME+FILTER...``, beside the unfiltered one where that was submitted too.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

from stella_bench._progress import progress_bar
from stella_bench._version import __version__
from stella_bench.data.dataset import MANIFEST_NAME, open_dataset, sha256_file
from stella_bench.data.track_files import TRACK_SUFFIXES, check_time_base, read_tracks, warn_on_extent
from stella_bench.grid.method import Method
from stella_bench.grid.results import ResultsStore, commit_folder
from stella_bench.grid.runner import DEFAULT_SCORING, split_entries
from stella_bench.grid.tasks import write_cell_files

__all__ = ["find_track_files", "submit_tracks"]


def find_track_files(tracks_dir: str | os.PathLike, sequences: list[str]) -> dict[str, Path]:
    """The tracks file of each sequence in ``tracks_dir``: ``<sequence>`` with a suffix
    `read_tracks` knows (`TRACK_SUFFIXES`: .csv, .parquet, .h5, .npz, ...).

    Raises
    ------
    ValueError
        Naming the sequences without a file, or with several.
    """
    folder = Path(tracks_dir)
    if not folder.is_dir():
        raise ValueError(f"--tracks {folder}: not a folder (one tracks file per sequence)")
    found: dict[str, list[Path]] = {s: [] for s in sequences}
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() in TRACK_SUFFIXES and path.stem in found:
            found[path.stem].append(path)
    missing = [s for s, paths in found.items() if not paths]
    if missing:
        shown = ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else "")
        raise ValueError(
            f"--tracks {folder}: no tracks file for {len(missing)} of {len(sequences)} sequences "
            f"({shown}); name each <sequence>{'|'.join(TRACK_SUFFIXES)}"
        )
    several = [s for s, paths in found.items() if len(paths) > 1]
    if several:
        raise ValueError(f"--tracks {folder}: several files for {', '.join(several)}; keep one each")
    return {s: paths[0] for s, paths in found.items()}


def submit_tracks(
    dataset_dir: str | os.PathLike,
    tracks_dir: str | os.PathLike,
    name: str,
    out: str | os.PathLike,
    *,
    format: str = "auto",
    fps: float | None = None,
    split: str = "test",
    scoring: dict[str, Any] | None = None,
    progress: bool = False,
    filters: tuple | list = (),
) -> list[Path]:
    """Score one tracks file per sequence of ``split`` and store each as a cell of the submission
    ``name`` (a method of kind ``submission``, `stella_bench.grid.method`).

    ``filters`` (specs from `stella_bench.grid.runner.resolve_names`) run on each file's tracks,
    in order, before they are scored. Every file is read and scored before anything is written, so
    a bad file leaves the results folder as it was. Returns the cell folders.

    Raises
    ------
    ValueError
        For a bad name, a missing or unreadable tracks file, tracks timed in another unit than
        seconds (`check_time_base`), or a sequence without ground truth (one line naming it). A
        file reaching outside the sensor or the time range issues a `TrackExtentWarning`.
    """
    from stella_bench.metrics import evaluate  # scoring is a subpackage: imported where it is used

    if not isinstance(name, str) or not name.strip() or "/" in name or "+" in name:
        raise ValueError(f"--name must be a non-empty label without '/' or '+'; got {name!r}")
    scoring = {**DEFAULT_SCORING, **(scoring or {})}
    method = Method.submission(name, [f.label for f in filters])
    run_filters = [spec.instantiate() for spec in filters]
    dataset = open_dataset(dataset_dir)
    entries = split_entries(dataset, split)
    files = find_track_files(tracks_dir, [e.name for e in entries])
    manifest_sha256 = sha256_file(dataset.path / MANIFEST_NAME)
    ds = {"name": dataset.manifest.name, "manifest_sha256": manifest_sha256}
    scored = []
    for entry in progress_bar(entries, progress=progress, desc=f"score {method.label}", unit="seq"):
        path = files[entry.name]
        tracks = read_tracks(path, format, fps=fps).tracks
        with dataset.open(entry) as seq:
            gt, peak = seq.ground_truth(), seq.attrs.get("peak_velocity_px_s")
            sensor = (seq.width, seq.height, seq.duration_s)
        if gt is None or peak is None:
            raise ValueError(
                f"{dataset.path / entry.file}: no ground truth (or peak velocity) to score against"
            )
        check_time_base(tracks, sensor[2], str(path))
        warn_on_extent(tracks, *sensor, where=str(path), margin_px=scoring["gate_px"])  # as score-tracks does
        for flt in run_filters:
            tracks = flt.run(tracks, None)
        scores = evaluate(tracks, gt, peak_velocity_px_s=float(peak), **scoring)
        source = {"file": path.name, "sha256": sha256_file(path), "format": format}
        record = {
            "kind": "cell",
            "dataset": ds,
            "sequence": entry.name,
            "split": entry.split,
            "method": method.record(),
            "submission": {"name": name, "source": source},
            **({"filters": [f.to_dict() for f in filters]} if filters else {}),
            "scoring": scoring,
            "version": __version__,
            "status": "ok",
            "metrics": scores.metrics,
            "n_track_rows": len(tracks),
        }
        identity = {
            "dataset": ds["manifest_sha256"],
            "sequence": entry.name,
            "name": name,
            "source": source,
            **({"filters": [f.identity() for f in filters]} if filters else {}),
            "scoring": scoring,
            "version": __version__,
        }
        scored.append((identity, record, tracks, scores))
    store = ResultsStore(out, dataset_dir)  # made (or checked to be this data set's) only now
    # As `run` does: a sequence file changed since the manifest was written is refused, not scored.
    store.check_sequences(dataset, entries, progress=progress)
    written = []
    for identity, record, tracks, scores in scored:
        folder = store.cell_path(record["sequence"], method, identity)
        write = functools.partial(write_cell_files, record=record, tracks=tracks, scores=scores)
        commit_folder(folder, write, replace=True)
        written.append(folder)
    return written
