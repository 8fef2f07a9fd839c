"""Whole-file operations: convert between formats, import a recording as a data set, summarise any
event file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench.data.dataset import Manifest, sequence_entry, write_manifest
from stella_bench.data.diagnostics import RowTimestampCounter, row_timestamp_ratio
from stella_bench.data.sequence import write_sequence
from stella_bench.errors import DataFileError
from stella_bench.formats import detect_format, read_recording, write_events
from stella_bench.formats.raw import iter_raw

__all__ = ["convert_file", "describe_event_file", "import_recording"]


def convert_file(
    source: str | os.PathLike,
    target: str | os.PathLike,
    *,
    from_format: str = "auto",
    to_format: str = "auto",
    t0_us: int | None = None,
    t1_us: int | None = None,
    force: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Read ``source`` (events in [t0_us, t1_us)) and write them to ``target``; returns a summary.

    An existing ``target`` is refused unless ``force`` (then replaced atomically)."""
    source, target = Path(source), Path(target)
    if source.resolve() == target.resolve():
        raise ValueError(f"convert would overwrite its input {source}; choose another output")
    if target.is_dir():
        raise ValueError(f"{target} is a folder; name the output file")
    if target.exists() and not force:
        raise ValueError(f"{target} exists; choose another output or pass --force to replace it")
    recording = read_recording(source, from_format, t0_us=t0_us, t1_us=t1_us, progress=progress)
    write_events(target, recording.events, to_format)
    return {
        "source": str(source),
        "target": str(target),
        "n_events": len(recording.events),
        "format": recording.format,
    }


def check_empty_output(out: Path) -> None:
    """A data set is written into a new or empty folder only (never over another one)."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"{out} is not an empty folder; choose another --out")


def read_recording_for_dataset(recording_path: Path, from_format: str = "auto"):
    """A recording's events and the attributes of the one sequence made from it (split 'test')."""
    recording = read_recording(recording_path, from_format)
    events = recording.events
    if len(events) and events.t[0] < 0:
        raise DataFileError(recording_path, "has events before t = 0 us; shift them first")
    attrs = {
        "duration_s": (int(events.t[-1]) + 1) / 1e6 if len(events) else 1e-6,
        "source_file": recording_path.name,
        "source_format": recording.format,
        "split": "test",
        **{k: v for k, v in recording.metadata.items() if k == "t_offset_us"},
    }
    return events, attrs


def write_recording_dataset(
    out: Path,
    name: str,
    events,
    ground_truth,
    attrs: dict[str, Any],
    *,
    generator: str,
    generator_version: str = "",
    params: dict[str, Any],
) -> Path:
    """A data set of one sequence ``name`` (split 'test'); returns the manifest's path."""
    file = f"{name}.h5"
    write_sequence(out / file, events, ground_truth, attrs)
    manifest = Manifest(
        name=name,
        generator=generator,
        generator_version=generator_version,
        sequences=(sequence_entry(out, file, "test", name=name),),
        params=params,
    )
    return write_manifest(out, manifest)


def import_recording(
    recording_path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    from_format: str = "auto",
    name: str | None = None,
) -> Path:
    """A data set of one sequence (split 'test', no ground truth) from a recording, so that
    `stella-bench run` and `disc-gt` take it. Returns the manifest's path."""
    recording_path, out = Path(recording_path), Path(out)
    check_empty_output(out)
    events, attrs = read_recording_for_dataset(recording_path, from_format)
    params = {"source_file": recording_path.name, "source_format": attrs["source_format"]}
    return write_recording_dataset(
        out, name or recording_path.stem, events, None, attrs, generator="import", params=params
    )


def describe_event_file(path: str | os.PathLike) -> dict[str, Any]:
    """Format, sensor, event counts, time span and rate of an event file (a RAW file is streamed)."""
    path = Path(path)
    fmt = detect_format(path)
    summary: dict[str, Any] = {"path": str(path), "format": fmt, "file_size_bytes": os.path.getsize(path)}
    if fmt == "raw":
        header, chunks = iter_raw(path)
        n = n_on = n_trig = 0
        t_min, t_max = None, None
        rows = RowTimestampCounter(header.height)
        for chunk in chunks:
            rows.add(chunk.y, chunk.t)
            n += len(chunk.t)
            n_on += int(np.count_nonzero(chunk.p))
            n_trig += len(chunk.triggers)
            if len(chunk.t):
                t_min = int(chunk.t.min()) if t_min is None else min(t_min, int(chunk.t.min()))
                t_max = int(chunk.t.max()) if t_max is None else max(t_max, int(chunk.t.max()))
        summary.update(evt=header.evt, width_px=header.width, height_px=header.height, n_triggers=n_trig)
        summary["row_timestamp_ratio"] = rows.ratio()
    else:
        events = read_recording(path).events
        n, n_on = len(events), events.n_on
        t_min, t_max = (int(events.t[0]), int(events.t[-1])) if n else (None, None)
        summary.update(width_px=events.width, height_px=events.height)
        summary["row_timestamp_ratio"] = row_timestamp_ratio(events) if n else None
    span_s = (t_max - t_min) / 1e6 if n else 0.0
    summary.update(
        n_events=n,
        n_on=n_on,
        n_off=n - n_on,
        t_first_us=t_min,
        t_last_us=t_max,
        duration_s=span_s,
        event_rate_hz=n / span_s if span_s > 0 else None,
    )
    return summary
