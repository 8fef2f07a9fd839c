"""Summaries of sequence files and data sets, as plain dicts (the CLI's `info` prints them)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py

from stella_bench.data.dataset import MANIFEST_NAME, open_dataset
from stella_bench.data.schema import SPLITS
from stella_bench.data.sequence import COMPONENT_KINDS, SequenceFile, open_sequence
from stella_bench.errors import DataFileError
from stella_bench.grid.method import Method
from stella_bench.grid.tasks import CELL_FILE

__all__ = ["cell_summary", "dataset_summary", "describe_path", "sequence_summary"]


def cell_summary(cell_dir: Path) -> dict[str, Any]:
    """What one stored grid cell ran and how it ended: sequence, method, status, and for a failed
    cell the stage, the error and the plugin's own traceback."""
    import json

    record = json.loads((cell_dir / CELL_FILE).read_text(encoding="utf-8"))
    error = record.get("error") or {}
    try:
        method = Method.from_record(record).columns()
    except ValueError:  # too damaged to name one: said as unknown
        method = {"method": None, "kind": None}
    return {
        "path": str(cell_dir),
        "sequence": record.get("sequence"),
        "split": record.get("split"),
        "method": method["method"],
        "method_kind": method["kind"],
        "status": record.get("status"),
        "version": record.get("version"),
        "stage": error.get("stage"),
        "error": ": ".join(str(p) for p in (error.get("type"), error.get("message")) if p) or None,
        # Cells stored before it was recorded keep only the harness's traceback.
        "plugin_traceback": error.get("plugin_traceback") or error.get("traceback"),
    }


def sequence_summary(seq: SequenceFile, *, check: bool = False) -> dict[str, Any]:
    """Sizes, duration, event counts and rate, track counts and attributes of one sequence.

    Keys carry their unit: ``duration_s``, ``event_rate_hz`` (events/s), ``file_size_bytes``.
    ``check``: validate every event first, as `run` does (`SequenceFile.check_events`), so that a
    file `run` would refuse is not summarised as if it were usable.
    """
    n_on = seq.check_events() if check else seq.count_on()
    summary: dict[str, Any] = {
        "path": str(seq.path),
        "width_px": seq.width,
        "height_px": seq.height,
        "duration_s": seq.duration_s,
        "n_events": seq.n_events,
        "n_on": n_on,
        "n_off": seq.n_events - n_on,
        "event_rate_hz": seq.n_events / seq.duration_s,
        "n_frames": seq.n_frames,
        "n_camera_frames": seq.n_camera_frames,
        "camera": seq.camera_attrs or None,  # rate_hz, exposure_us, bits of a camera recording
        "file_size_bytes": os.path.getsize(seq.path),
    }
    gt = seq.ground_truth(columns=["track_id", "visible"]) if seq.has_ground_truth else None
    summary["n_gt_tracks"] = None if gt is None else int(gt["track_id"].nunique())
    summary["n_gt_samples"] = None if gt is None else len(gt)
    summary["n_gt_visible_samples"] = None if gt is None else int(gt["visible"].sum())
    keep = (
        "split",
        "generator",
        "generator_version",
        "seed",
        "peak_velocity_px_s",
        "gt_rate_hz",
        "row_timestamp_ratio",
        "readout_lost_events",
    )
    summary.update({k: seq.attrs[k] for k in keep if k in seq.attrs})
    components = {kind: seq.params[kind] for kind in COMPONENT_KINDS if kind in seq.params}
    if components:  # a generated sequence: what made it (scene, route, sensor, readout)
        summary["components"] = components
    return summary


def dataset_summary(directory: str | os.PathLike) -> dict[str, Any]:
    """Manifest fields, totals and per-split counts of a data set, plus each sequence's summary."""
    dataset = open_dataset(directory)
    sequences = []
    for entry in dataset:
        path = dataset.file_path(entry)
        if not path.is_file():
            sequences.append({"name": entry.name, "split": entry.split, "path": str(path), "missing": True})
            continue
        with open_sequence(path) as seq:
            sequences.append({"name": entry.name, **sequence_summary(seq), "split": entry.split})
    present = [s for s in sequences if not s.get("missing")]
    m = dataset.manifest
    from stella_bench.grid import settings

    recommended = settings.describe_settings(settings.preset_settings(m.preset))
    return {
        "path": str(dataset.path),
        "name": m.name,
        "preset": m.preset,
        "generator": m.generator,
        "generator_version": m.generator_version,
        "seed": m.seed,
        "settings": recommended or None,  # the baselines' recommended settings for this data set
        "n_sequences": len(sequences),
        "n_missing": len(sequences) - len(present),
        "splits": {split: sum(s["split"] == split for s in sequences) for split in SPLITS},
        "n_events": sum(s["n_events"] for s in present),
        "duration_s": sum(s["duration_s"] for s in present),
        "n_gt_tracks": sum(s["n_gt_tracks"] or 0 for s in present),
        "file_size_bytes": sum(s["file_size_bytes"] for s in present),
        "sequences": sequences,
    }


def describe_path(path: str | os.PathLike) -> dict[str, Any]:
    """`cell_summary` for a results folder's cell (or its cell.json), `dataset_summary` for a data
    set folder (or its manifest), `sequence_summary` for a sequence
    file, `describe_event_file` for any other event file (RAW, DAT, CSV, NPZ, DSEC or Prophesee HDF5)."""
    path = Path(path)
    if path.name in (MANIFEST_NAME, CELL_FILE) and path.is_file():
        path = path.parent
    if path.is_dir() and (path / CELL_FILE).is_file():
        return {"kind": "cell", **cell_summary(path)}
    if path.is_dir():
        return {"kind": "dataset", **dataset_summary(path)}
    from stella_bench.formats import detect_format
    from stella_bench.formats.convert import describe_event_file
    from stella_bench.formats.hdf5_events import hdf5_kind

    hdf5_name = path.suffix.lower() in (".h5", ".hdf5")
    if path.is_file() and not hdf5_name and detect_format(path) != "h5":
        return {"kind": "events", **describe_event_file(path)}
    try:
        seq = open_sequence(path)
    except DataFileError:
        # An HDF5 file of another tool (DSEC, Prophesee); anything else keeps the sequence's error.
        if path.is_file() and h5py.is_hdf5(path) and hdf5_kind(path):
            return {"kind": "events", **describe_event_file(path)}
        raise
    with seq:  # one of ours: its own damage is reported, never summarised through another reader
        return {"kind": "sequence", **sequence_summary(seq, check=True)}
