"""Sequence files: one HDF5 file per sequence holding events, ground truth and optional frames.

Layout (docs/guide/data-format.md)::

    /events/x  uint16   /events/y  uint16   /events/t  int64 (us)   /events/p  int8
    /events/ms_to_idx   uint64: index of the first event with t >= k ms, k = 0 .. K
    /ground_truth/<column>   one dataset per column (see `stella_bench.data.schema`)
    /frames             optional uint8 [n, height, width]: the rendered route's frames
    /camera/frames      optional uint16 [n, height, width]: a frame camera's recording of the scene
    /camera/t_us        float64 [n]: each camera frame's mid-exposure time (us); attrs rate_hz,
                        exposure_us, bits
    /ms_to_idx, /t_offset    DSEC compatibility: a hard link to /events/ms_to_idx and 0 (us)
    attrs: format, format_version (1), format_minor_version, width, height, duration_s, and the
           optional data set attributes (peak_velocity_px_s, gt_rate_hz, generator,
           generator_version, params, seed, split); `params` is stored as a JSON string and read
           back as a dict.

Minor version 1 stores a generated sequence's ``params`` by component:
``{"common": {...}, "scene": {"name": "abc", "params": {...}}, "route": ..., "sensor": ...,
"readout": ..., "draws": {...}}``, only the components used and their parameters. Files without
``format_minor_version`` (minor 0) hold one flat dict of every parameter. `flat_params` reads
either as one flat dict (``scene`` -> its name, then every parameter by its name).

Every column is chunked and compressed with Zstandard behind HDF5's shuffle (filter 32015: h5py
reads it once ``hdf5plugin`` is imported, which this package does; other HDF5 tools need
``HDF5_PLUGIN_PATH``, `stella_bench.data._hdf5`), so a time window is read by decompressing only
the chunks it touches. Files written before 0.3.0 are gzip-compressed and read the same way.
Files are written to a temporary name and renamed into place, so an interrupted write never
leaves a file that looks complete.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd

from stella_bench._validation import check_choice, check_positive, first_index
from stella_bench.data._atomic import atomic_path
from stella_bench.data._hdf5 import (
    SEQUENCE_COMPRESSION,
    check_table_columns,
    create_file,
    read_table,
    table_columns,
    write_column,
    write_table,
    write_table_parts,
)
from stella_bench.data.events import EventStream, validate_event_arrays
from stella_bench.data.frame_spool import FrameSpool
from stella_bench.data.schema import SPLITS, validate_ground_truth
from stella_bench.errors import DataFileError

__all__ = ["COMPONENT_KINDS", "SequenceFile", "flat_params", "ms_to_idx", "open_sequence", "write_sequence"]

FORMAT_NAME = "stella-bench-sequence"
FORMAT_VERSION = 1
#: 1: ``params`` grouped by component (`flat_params`); 0 (the attribute absent): one flat dict.
FORMAT_MINOR_VERSION = 1
#: The generator's stages, as keys of a minor-1 ``params``.
COMPONENT_KINDS = ("scene", "route", "sensor", "readout", "camera")

_EVENT_CHUNK = 1 << 16  # events per chunk: 128 KiB of x, 512 KiB of t before compression
_COUNT_BLOCK = 1 << 24  # events per block when a whole column is scanned

# Attributes with a fixed meaning, and how each is checked on writing.
_FLOAT_ATTRS = ("duration_s", "peak_velocity_px_s", "gt_rate_hz")
_STRING_ATTRS = ("generator", "generator_version", "split")


def ms_to_idx(t_us: np.ndarray, n_ms: int) -> np.ndarray:
    """Index of the first event with ``t >= k * 1000`` us, for k = 0 .. ``n_ms`` (DSEC convention).

    Parameters
    ----------
    t_us : (N,) ndarray of int64
        Sorted timestamps in us.
    n_ms : int
        Last millisecond index K; entry K is N when every event lies before K ms.

    Returns
    -------
    (n_ms + 1,) ndarray of uint64
    """
    edges = np.arange(n_ms + 1, dtype=np.int64) * 1000
    return np.searchsorted(t_us, edges, side="left").astype(np.uint64)


def _check_attrs(attrs: Mapping[str, Any], events: EventStream) -> dict[str, Any]:
    if not isinstance(attrs, Mapping):
        raise ValueError(f"attrs must be a mapping; got {type(attrs).__name__}")
    clean: dict[str, Any] = {}
    for key, value in attrs.items():
        if not isinstance(key, str):
            raise ValueError(f"attrs keys must be strings; got {key!r}")
        if key in ("format", "format_version", "format_minor_version"):
            raise ValueError(f"attrs[{key!r}] is set by write_sequence itself")
        if key in ("width", "height"):
            if value != getattr(events, key):
                raise ValueError(
                    f"attrs[{key!r}] = {value!r} differs from the events' {key} {getattr(events, key)}"
                )
            continue
        if key in _FLOAT_ATTRS:
            clean[key] = check_positive(f"attrs[{key!r}]", value)
        elif key == "params":
            if not isinstance(value, Mapping):
                raise ValueError(f"attrs['params'] must be a mapping; got {type(value).__name__}")
            try:  # sorted keys: the same parameters always give the same bytes
                clean[key] = json.dumps(value, sort_keys=True, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"attrs['params'] must be JSON-serialisable: {exc}") from None
        elif key in _STRING_ATTRS and not isinstance(value, str):
            raise ValueError(f"attrs[{key!r}] must be a string; got {value!r}")
        elif isinstance(value, str | bool | int | float | np.integer | np.floating | np.bool_):
            clean[key] = value
        else:
            raise ValueError(f"attrs[{key!r}] must be a number, bool or string; got {type(value).__name__}")
    if "duration_s" not in clean:
        raise ValueError("attrs must give duration_s, the sequence length in s")
    if "split" in clean:
        check_choice("attrs['split']", clean["split"], SPLITS)
    if "seed" in clean and (
        isinstance(clean["seed"], bool) or not isinstance(clean["seed"], int | np.integer)
    ):
        raise ValueError(f"attrs['seed'] must be an integer; got {clean['seed']!r}")
    return clean


def _check_frames(frames, width: int, height: int) -> np.ndarray | FrameSpool | None:
    if frames is None:
        return None
    if not isinstance(frames, FrameSpool):
        frames = np.asarray(frames)
    if frames.dtype != np.uint8 or frames.ndim != 3 or frames.shape[1:] != (height, width):
        raise ValueError(
            f"frames must be uint8 of shape (n, height={height}, width={width}); "
            f"got {frames.dtype} of shape {frames.shape}"
        )
    return frames


def _check_camera(camera, width: int, height: int, duration_us: float):
    """(frames, t_us, attrs) of a camera recording, checked; None for none."""
    if camera is None:
        return None
    frames, t_us, attrs = np.asarray(camera.frames), np.asarray(camera.t_us, np.float64), dict(camera.attrs)
    if frames.dtype != np.uint16 or frames.ndim != 3 or frames.shape[1:] != (height, width):
        raise ValueError(
            f"camera.frames must be uint16 of shape (n, height={height}, width={width}); "
            f"got {frames.dtype} of shape {frames.shape}"
        )
    if t_us.shape != (len(frames),) or not np.all(np.isfinite(t_us)) or np.any(np.diff(t_us) <= 0):
        raise ValueError("camera.t_us must give one increasing, finite mid-exposure time (us) per frame")
    if len(t_us) and (t_us[0] < 0 or t_us[-1] >= duration_us):
        raise ValueError(f"camera.t_us must lie in 0 .. duration_s * 1e6 = {duration_us:.0f} us")
    if not all(isinstance(v, int | float | str | bool) for v in attrs.values()):
        raise ValueError("camera.attrs must hold numbers, strings or bools")
    return frames, t_us, attrs


def _checked_parts(parts: Iterable[pd.DataFrame]) -> Iterator[pd.DataFrame]:
    """Each part validated as it comes (`validate_ground_truth`), and its tracks after the
    previous part's, so that no (track_id, t) pair repeats across parts."""
    if not isinstance(parts, Iterable):
        raise ValueError(
            f"ground_truth must be a DataFrame, parts of one, or None; got {type(parts).__name__}"
        )
    last_id = None
    for k, part in enumerate(parts):
        if not isinstance(part, pd.DataFrame):
            raise ValueError(f"ground_truth part {k} must be a pandas DataFrame; got {type(part).__name__}")
        try:
            validate_ground_truth(part)
        except ValueError as error:  # name the part: "ground_truth part 3 is missing column(s) ..."
            raise ValueError(f"ground_truth part {k}{str(error).removeprefix('ground_truth')}") from None
        if len(part):
            ids = part["track_id"].to_numpy()
            first, last = int(ids.min()), int(ids.max())
            if last_id is not None and first <= last_id:
                raise ValueError(
                    f"ground_truth part {k} starts at track_id {first}, not after the previous part's "
                    f"last track_id {last_id}: parts must hold whole tracks in rising track_id"
                )
            last_id = last
        yield part


def write_sequence(
    path: str | os.PathLike,
    events: EventStream,
    ground_truth: pd.DataFrame | Iterable[pd.DataFrame] | None,
    attrs: Mapping[str, Any],
    frames: np.ndarray | None = None,
    camera: Any = None,
) -> Path:
    """Write one sequence file atomically; everything is validated before anything is written.

    Parameters
    ----------
    path : str or os.PathLike
        Destination ``.h5`` file; replaced if it exists.
    events : EventStream
        The events; re-validated here (sorted by t, inside the sensor, polarity 0/1), and every
        ``t`` must lie in ``0 <= t < duration_s * 1e6`` us.
    ground_truth : pandas.DataFrame, iterable of DataFrames, or None
        Long-form ground truth with the `GROUND_TRUTH_COLUMNS` (extra numeric columns are kept);
        None for a recording without ground truth. Parts (such as
        `stella_bench.generators.GroundTruthParts`) are stored as their concatenation, one part
        in memory at a time: each must hold whole tracks, with the first part's columns and
        dtypes, and every track_id above the previous part's. A part is validated as it comes,
        so an invalid one stops the write after the events; nothing is left at ``path`` then.
    attrs : mapping
        ``duration_s`` (s, required), optional ``peak_velocity_px_s``, ``gt_rate_hz``,
        ``generator``, ``generator_version``, ``params`` (a JSON-serialisable dict), ``seed``,
        ``split`` (train/val/test), and any further scalar attributes. ``width`` and ``height``
        are taken from ``events``.
    frames : (n, height, width) ndarray of uint8, or FrameSpool, optional
        Rendered frames (a `FrameSpool` is copied into the file one frame at a time).
    camera : optional
        A frame camera's recording of the same scene (``frames`` (n, height, width) uint16,
        ``t_us`` (n,) mid-exposure times in us, ``attrs`` a dict of scalars such as rate_hz,
        exposure_us, bits), stored as ``/camera/frames``, ``/camera/t_us`` and ``/camera`` attrs.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        For any invalid input; nothing is written then (``path`` is left as it was).
    """
    if not isinstance(events, EventStream):
        raise ValueError(f"events must be an EventStream; got {type(events).__name__}")
    x, y, t, p = validate_event_arrays(events.x, events.y, events.t, events.p, events.width, events.height)
    clean_attrs = _check_attrs(attrs, events)
    duration_us = clean_attrs["duration_s"] * 1e6
    outside = (t < 0) | (t >= duration_us)
    if outside.any():
        i = first_index(outside)
        raise ValueError(
            f"events.t: {int(outside.sum())} events outside 0 <= t < duration_s * 1e6 = "
            f"{duration_us:.0f} us; first at index {i} (t={t[i]} us)"
        )
    in_parts = ground_truth is not None and not isinstance(ground_truth, pd.DataFrame)
    if ground_truth is not None and not in_parts:
        validate_ground_truth(ground_truth)
        check_table_columns(ground_truth, "ground_truth")
    frames = _check_frames(frames, events.width, events.height)
    camera = _check_camera(camera, events.width, events.height, duration_us)
    n_ms = math.ceil(duration_us / 1000)

    path = Path(path)
    with atomic_path(path) as tmp, create_file(tmp) as f:
        f.attrs["format"] = FORMAT_NAME
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["format_minor_version"] = FORMAT_MINOR_VERSION
        f.attrs["width"] = events.width
        f.attrs["height"] = events.height
        for key in sorted(clean_attrs):
            f.attrs[key] = clean_attrs[key]
        group = f.create_group("events")
        for name, data in zip("xytp", (x, y, t, p), strict=True):
            write_column(group, name, data, _EVENT_CHUNK, SEQUENCE_COMPRESSION)
        group.create_dataset("ms_to_idx", data=ms_to_idx(t, n_ms))
        f["ms_to_idx"] = group["ms_to_idx"]  # hard link: DSEC readers look for it at the root
        f["t_offset"] = np.int64(0)
        if in_parts:
            write_table_parts(f, "ground_truth", _checked_parts(ground_truth), SEQUENCE_COMPRESSION)
        elif ground_truth is not None:
            write_table(f, "ground_truth", ground_truth, SEQUENCE_COMPRESSION)
        if frames is not None:  # one frame at a time: a spool's frames are never all in memory
            chunks = (1, *frames.shape[1:])
            ds = f.create_dataset("frames", frames.shape, frames.dtype, chunks=chunks, **SEQUENCE_COMPRESSION)
            for k in range(len(frames)):
                ds[k] = frames[k]
        if camera is not None:
            camera_frames, camera_t_us, camera_attrs = camera
            group = f.create_group("camera")
            chunks = (1, *camera_frames.shape[1:]) if len(camera_frames) else None
            group.create_dataset("frames", data=camera_frames, chunks=chunks, **SEQUENCE_COMPRESSION)
            group.create_dataset("t_us", data=camera_t_us)
            for key in sorted(camera_attrs):
                group.attrs[key] = camera_attrs[key]
    return path


def flat_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """A sequence's stored ``params`` as one flat dict, whichever layout the file has.

    Minor 1: ``common``'s entries, then per component kind its name (``"scene": "abc"``) and its
    parameters, then the other entries (``draws``); minor 0 and foreign layouts come back as they
    are. Parameter names are unique across the components of one sequence, so nothing collides.
    """
    if not isinstance(params.get("common"), Mapping):
        return dict(params)
    flat = dict(params["common"])
    for kind in COMPONENT_KINDS:
        component = params.get(kind)
        if isinstance(component, Mapping):
            flat[kind] = component.get("name")
            flat.update(component.get("params") or {})
    flat.update({k: v for k, v in params.items() if k != "common" and k not in COMPONENT_KINDS})
    return flat


def _python_value(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    return value.item() if isinstance(value, np.generic) else value


class SequenceFile:
    """An open sequence file (read-only). Use `open_sequence` to make one.

    Attributes
    ----------
    path : pathlib.Path
    attrs : dict
        File attributes as Python values, ``params`` decoded to a dict (as stored).
    params : dict
        ``attrs['params']`` as one flat dict (`flat_params`), for files of either layout.
    width, height : int
        Sensor size in px.
    duration_s : float
        Sequence length in s.
    n_events : int
        Number of events in the file.
    """

    def __init__(self, path: Path, handle: h5py.File) -> None:
        self.path = path
        self._file = handle
        self.attrs: dict[str, Any] = {k: _python_value(v) for k, v in handle.attrs.items()}
        if isinstance(self.attrs.get("params"), str):
            self.attrs["params"] = json.loads(self.attrs["params"])
        stored = self.attrs.get("params")
        self.params = flat_params(stored) if isinstance(stored, Mapping) else {}
        self.width = int(self.attrs["width"])
        self.height = int(self.attrs["height"])
        self.duration_s = float(self.attrs["duration_s"])
        events = handle["events"]
        self.n_events = int(events["t"].shape[0])
        self._ms_to_idx = events["ms_to_idx"][()]

    def __enter__(self) -> SequenceFile:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SequenceFile({str(self.path)!r}, {self.n_events} events, {self.width}x{self.height} px)"

    def close(self) -> None:
        """Close the underlying HDF5 file."""
        self._file.close()

    def _read(self, name: str, selection=()) -> np.ndarray:
        try:
            return self._file[name][selection]
        except (OSError, KeyError) as exc:
            raise DataFileError(self.path, f"cannot read {name}: {exc}") from None

    def index_range(self, t0_us: int | None = None, t1_us: int | None = None) -> tuple[int, int]:
        """Event index range ``[lo, hi)`` holding exactly the events with ``t0_us <= t < t1_us``.

        Only the timestamps between the enclosing millisecond marks of ``ms_to_idx`` are read.
        """
        ms = self._ms_to_idx
        last = len(ms) - 1
        k0 = 0 if t0_us is None else min(max(math.floor(t0_us / 1000), 0), last)
        k1 = last if t1_us is None else min(max(math.ceil(t1_us / 1000), 0), last)
        lo = int(ms[k0])
        hi = self.n_events if k1 == last else int(ms[k1])
        if hi <= lo:
            return lo, lo
        t = self._read("events/t", np.s_[lo:hi])
        start = lo + (0 if t0_us is None else int(np.searchsorted(t, t0_us, side="left")))
        stop = hi if t1_us is None else lo + int(np.searchsorted(t, t1_us, side="left"))
        return start, max(start, stop)

    def events(self, t0_us: int | None = None, t1_us: int | None = None) -> EventStream:
        """Events with ``t0_us <= t < t1_us`` (us, half-open; None leaves a side open).

        Reads only the chunks that hold the window.
        """
        lo, hi = self.index_range(t0_us, t1_us)
        columns = [self._read(f"events/{name}", np.s_[lo:hi]) for name in "xytp"]
        try:
            return EventStream(*columns, self.width, self.height)
        except ValueError as exc:
            raise DataFileError(self.path, f"invalid events: {exc}") from None

    def check_events(self) -> int:
        """Validate every event as `events` would (inside the sensor, polarity 0/1, sorted by t),
        block by block so that a huge file never sits in memory; returns the number of ON events.

        Raises `DataFileError` naming the file and the first bad event."""
        n_on, last_t = 0, None
        for start in range(0, self.n_events, _COUNT_BLOCK):
            block = np.s_[start : start + _COUNT_BLOCK]
            columns = [self._read(f"events/{name}", block) for name in "xytp"]
            try:
                _, _, t, p = validate_event_arrays(*columns, self.width, self.height)
            except ValueError as exc:
                raise DataFileError(self.path, f"invalid events (from index {start}): {exc}") from None
            if last_t is not None and len(t) and t[0] < last_t:
                raise DataFileError(
                    self.path,
                    f"invalid events: not sorted by t at index {start} ({t[0]} us after {last_t} us)",
                )
            last_t = t[-1] if len(t) else last_t
            n_on += int(np.count_nonzero(p))
        return n_on

    def count_on(self) -> int:
        """Number of ON events, counted in blocks so that a huge file never sits in memory."""
        return sum(
            int(np.count_nonzero(self._read("events/p", np.s_[start : start + _COUNT_BLOCK])))
            for start in range(0, self.n_events, _COUNT_BLOCK)
        )

    @property
    def has_ground_truth(self) -> bool:
        return "ground_truth" in self._file

    @property
    def ground_truth_columns(self) -> list[str]:
        """The names of the ground-truth table's columns ([] when the file has none)."""
        if not self.has_ground_truth:
            return []
        try:
            return table_columns(self._file["ground_truth"])
        except (OSError, KeyError) as exc:
            raise DataFileError(self.path, f"cannot read /ground_truth: {exc}") from None

    def ground_truth(
        self, columns: list[str] | None = None, rows: slice | None = None
    ) -> pd.DataFrame | None:
        """The ground-truth table (all columns, or the named ones; all rows, or the ``rows`` slice),
        or None when the file has none."""
        if not self.has_ground_truth:
            return None
        try:
            return read_table(self._file["ground_truth"], columns, rows)
        except (OSError, KeyError) as exc:
            raise DataFileError(self.path, f"cannot read /ground_truth: {exc}") from None

    @property
    def n_frames(self) -> int:
        return int(self._file["frames"].shape[0]) if "frames" in self._file else 0

    def frames(self, start: int | None = None, stop: int | None = None) -> np.ndarray | None:
        """Frames ``start:stop`` as a uint8 array [n, height, width], or None when the file has none."""
        if "frames" not in self._file:
            return None
        return self._read("frames", np.s_[start:stop])

    @property
    def n_camera_frames(self) -> int:
        """Frames of the camera recording (`write_sequence`'s ``camera``); 0 without one."""
        return int(self._file["camera/frames"].shape[0]) if "camera" in self._file else 0

    def camera_frames(self, start: int | None = None, stop: int | None = None) -> np.ndarray | None:
        """Camera frames ``start:stop``, uint16 [n, height, width] in digital numbers; None without."""
        if "camera" not in self._file:
            return None
        return self._read("camera/frames", np.s_[start:stop])

    def camera_t_us(self) -> np.ndarray | None:
        """Mid-exposure time of every camera frame, us (float64); None without a camera."""
        return self._read("camera/t_us") if "camera" in self._file else None

    @property
    def camera_attrs(self) -> dict[str, Any]:
        """The camera's settings stored with its frames (rate_hz, exposure_us, bits); {} without."""
        if "camera" not in self._file:
            return {}
        return {k: _python_value(v) for k, v in self._file["camera"].attrs.items()}


_REQUIRED_EVENT_DATASETS = ("x", "y", "t", "p", "ms_to_idx")


def _open_hdf5(path: Path) -> h5py.File:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder")
    if path.is_dir():
        raise DataFileError(path, "is a folder, not a sequence file")
    try:
        is_hdf5 = h5py.is_hdf5(path)
    except OSError as exc:
        raise DataFileError(path, f"cannot be read: {exc}") from None
    if not is_hdf5:
        raise DataFileError(path, "not an HDF5 file")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        reason = "truncated HDF5 file" if "truncated" in str(exc) else "damaged HDF5 file"
        raise DataFileError(path, f"{reason} ({exc})") from None


def open_sequence(path: str | os.PathLike) -> SequenceFile:
    """Open a sequence file for reading and check its layout.

    Raises
    ------
    FileNotFoundError
        When ``path`` does not exist.
    DataFileError
        When it is not an HDF5 file, is truncated or damaged, or lacks the sequence layout
        (``/events`` with x, y, t, p and ms_to_idx of equal lengths, width/height/duration_s
        attributes); the message names the file and the problem.
    """
    path = Path(path)
    handle = _open_hdf5(path)
    try:
        if "events" not in handle or not isinstance(handle["events"], h5py.Group):
            raise DataFileError(path, "not a stella-bench sequence file: no /events group")
        missing = [n for n in _REQUIRED_EVENT_DATASETS if n not in handle["events"]]
        if missing:
            raise DataFileError(path, f"/events lacks dataset(s) {missing}")
        lengths = {n: handle["events"][n].shape for n in "xytp"}
        if len(set(lengths.values())) > 1:
            raise DataFileError(path, f"/events columns differ in length: {lengths}")
        absent = [k for k in ("width", "height", "duration_s") if k not in handle.attrs]
        if absent:
            raise DataFileError(path, f"missing attribute(s) {absent}")
        return SequenceFile(path, handle)
    except BaseException:
        handle.close()
        raise
