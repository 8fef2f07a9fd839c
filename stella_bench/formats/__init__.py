"""Event files in and out: Prophesee RAW (EVT 2.0, 2.1, 3.0), DAT, our sequence HDF5 (which is
DSEC-style: DSEC's own files and Prophesee's HDF5 are read too), AEDAT4 (read, through an optional
library), CSV and NPZ.

One entry point, `read_events`, returns an `EventStream`; `read_recording` adds the external
triggers of a RAW file; `iter_event_windows` walks a large file window by window without holding
it. RAW files are decoded in chunks (16 MiB of words) with the decoder state carried across.

Events come out sorted by time (stable): a RAW stream's TIME_LOW may step back by a few us, which
is taken literally, so its events are re-ordered where that happens.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench._progress import progress_bar
from stella_bench.data.events import EventStream
from stella_bench.errors import DataFileError
from stella_bench.formats._common import sensor_extent, span_mask
from stella_bench.formats.aedat4 import AEDAT4_MAGIC, read_aedat4
from stella_bench.formats.dat import read_dat, write_dat
from stella_bench.formats.hdf5_events import hdf5_kind, read_dsec, read_prophesee_hdf5
from stella_bench.formats.raw import CHUNK_BYTES, iter_raw, write_raw
from stella_bench.formats.text import read_csv_events, read_npz_events, write_csv_events, write_npz_events

__all__ = [
    "READ_FORMATS",
    "WRITE_FORMATS",
    "Recording",
    "detect_format",
    "iter_event_windows",
    "read_events",
    "read_recording",
    "write_events",
]

#: What `read_events` reads ('raw' reads the version its header names; 'evt3', 'evt2', 'evt21' force one).
READ_FORMATS = ("auto", "raw", "evt3", "evt2", "evt21", "h5", "dat", "aedat4", "csv", "npz")
#: What `write_events` writes.
WRITE_FORMATS = ("auto", "evt3", "evt2", "h5", "dat", "csv", "npz")
_FORCED_EVT = {"evt3": "3.0", "evt2": "2.0", "evt21": "2.1"}
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


@dataclass
class Recording:
    """Events of a file, its external triggers (RAW only) and what its header said."""

    events: EventStream
    triggers: np.ndarray = field(default_factory=lambda: np.empty((0, 3), np.int64))  # t us, channel, edge
    format: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)


def detect_format(path: str | os.PathLike) -> str:
    """The format of ``path`` from its first bytes and suffix."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with open(path, "rb") as f:
        head = f.read(8)
    if head == _HDF5_SIGNATURE:
        return "h5"
    if head.startswith(AEDAT4_MAGIC[:8]):
        return "aedat4"
    suffix = path.suffix.lower()
    if suffix == ".dat":  # DAT headers also start with '% '
        return "dat"
    if head.startswith(b"% ") or suffix == ".raw":
        return "raw"
    if suffix in (".csv", ".txt"):
        return "csv"
    if suffix == ".npz":
        return "npz"
    raise DataFileError(path, "is not an event file stella-bench reads (RAW, DAT, HDF5, AEDAT4, CSV or NPZ)")


def _sorted_stream(x, y, t, p, width, height, *, trusted: bool = False) -> EventStream:
    """An EventStream sorted by t (stable). ``trusted``: columns from our decoders, already of the
    stream's dtypes and inside the sensor, so only the order needs checking."""
    t = np.asarray(t, np.int64)
    if len(t) > 1 and np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind="stable")
        x, y, t, p = x[order], y[order], t[order], p[order]
    return EventStream(x, y, t, p, width, height, validate=not trusted)


def _select(columns, t0_us, t1_us):
    x, y, t, p = columns
    if t0_us is None and t1_us is None:
        return x, y, t, p
    keep = span_mask(t, t0_us, t1_us)
    return x[keep], y[keep], t[keep], p[keep]


def _read_raw(path, evt, t0_us, t1_us, width, height, progress: bool) -> Recording:
    header, chunks = iter_raw(path, width=width, height=height, evt=evt)
    parts, triggers = [], []
    size = os.path.getsize(path) - header.data_offset
    bar = progress_bar(
        total=size, unit="B", unit_scale=True, desc=f"read {Path(path).name}", progress=progress
    )
    for chunk in chunks:
        bar.update(min(CHUNK_BYTES, size - bar.n))
        parts.append(_select((chunk.x, chunk.y, chunk.t, chunk.p), t0_us, t1_us))
        triggers.append(chunk.triggers[span_mask(chunk.triggers[:, 0], t0_us, t1_us)])
    if parts:
        x, y, t, p = (np.concatenate(c) for c in zip(*parts, strict=True))
    else:
        x, y, t, p = (
            np.empty(0, np.uint16),
            np.empty(0, np.uint16),
            np.empty(0, np.int64),
            np.empty(0, np.int8),
        )
    stream = _sorted_stream(x, y, t, p, header.width, header.height, trusted=True)
    metadata = {
        "header": header.fields,
        "evt": evt or header.evt,
        "width": header.width,
        "height": header.height,
    }
    bar.close()
    trig = np.concatenate(triggers) if triggers else np.empty((0, 3), np.int64)
    return Recording(stream, trig, "raw", metadata)


def _read_hdf5(path: Path, t0_us, t1_us, width, height) -> Recording:
    from stella_bench.data.sequence import open_sequence

    kind = hdf5_kind(path)
    if kind == "prophesee":
        x, y, t, p, w, h = read_prophesee_hdf5(path)
        stream = _sorted_stream(*_select((x, y, t, p), t0_us, t1_us), width or w, height or h)
        return Recording(stream, format="prophesee-h5")
    try:
        with open_sequence(path) as seq:  # one of ours: its attributes say the sensor size
            return Recording(seq.events(t0_us, t1_us), format="h5", metadata={"attrs": dict(seq.attrs)})
    except DataFileError:
        if kind != "dsec":  # damaged, or without events: the sequence reader's message says which
            raise
        # DSEC's own files have the layout without our attributes.
    x, y, t, p, w, h, t_offset = read_dsec(path, t0_us, t1_us)
    stream = _sorted_stream(x, y, t, p, width or w, height or h)
    return Recording(stream, format="dsec-h5", metadata={"t_offset_us": t_offset})


def read_recording(
    path: str | os.PathLike,
    format: str = "auto",
    *,
    t0_us: int | None = None,
    t1_us: int | None = None,
    width: int | None = None,
    height: int | None = None,
    progress: bool = False,
) -> Recording:
    """Read an event file: events in [t0_us, t1_us) (None: open), sorted by time.

    Parameters
    ----------
    format : str
        One of `READ_FORMATS`; 'auto' decides by the file's first bytes and suffix.
    width, height : int, optional
        Sensor size in px: overrides a RAW header; needed for CSV and NPZ unless the events'
        largest x and y + 1 will do.
    progress : bool
        A progress bar over a RAW file's bytes.
    """
    if format not in READ_FORMATS:
        raise ValueError(f"unknown event format {format!r}; valid: {', '.join(READ_FORMATS)}")
    if t0_us is not None and t1_us is not None and t0_us >= t1_us:
        raise ValueError(f"t0_us = {t0_us} must be < t1_us = {t1_us} (the span [t0_us, t1_us) is empty)")
    path = Path(path)
    fmt = detect_format(path) if format == "auto" else format
    try:
        return _read_as(path, fmt, t0_us, t1_us, width, height, progress)
    except DataFileError:
        raise
    except ValueError as exc:  # the event stream's own checks (x beyond the width, ...): name the file
        raise DataFileError(path, str(exc)) from None


def _read_as(path: Path, fmt: str, t0_us, t1_us, width, height, progress: bool) -> Recording:
    if fmt in ("raw", *_FORCED_EVT):
        return _read_raw(path, _FORCED_EVT.get(fmt), t0_us, t1_us, width, height, progress)
    if fmt == "h5":
        return _read_hdf5(path, t0_us, t1_us, width, height)
    if fmt == "aedat4":
        x, y, t, p, w, h = read_aedat4(path)
        return Recording(
            _sorted_stream(*_select((x, y, t, p), t0_us, t1_us), width or w, height or h), format="aedat4"
        )
    if fmt == "dat":
        x, y, t, p, w, h = read_dat(path, width, height)
        return Recording(_sorted_stream(*_select((x, y, t, p), t0_us, t1_us), w, h), format="dat")
    if fmt == "csv":
        x, y, t, p = read_csv_events(path, t0_us, t1_us)
    else:
        x, y, t, p = _select(read_npz_events(path), t0_us, t1_us)
    w, h = sensor_extent(x, width), sensor_extent(y, height)
    return Recording(_sorted_stream(x, y, t, p, w, h), format=fmt)


def read_events(
    path: str | os.PathLike,
    format: str = "auto",
    t0_us: int | None = None,
    t1_us: int | None = None,
    width: int | None = None,
    height: int | None = None,
) -> EventStream:
    """The events of a file as an `EventStream` (see `read_recording`)."""
    return read_recording(path, format, t0_us=t0_us, t1_us=t1_us, width=width, height=height).events


def iter_event_windows(
    path: str | os.PathLike,
    window_us: int,
    format: str = "auto",
    *,
    width: int | None = None,
    height: int | None = None,
) -> Iterator[tuple[int, EventStream]]:
    """(t0 us, events in [t0, t0 + window_us)) for consecutive windows over the file.

    A RAW file is decoded chunk by chunk, holding only the windows not yet complete: a window is
    yielded once events 4096 us past its end have been decoded, since a stream's TIME_LOW steps
    back by a few us at most (an event later than that opens the next window, with a warning).
    Other formats are read whole first."""
    if window_us < 1:
        raise ValueError(f"window_us must be >= 1; got {window_us!r}")
    fmt = detect_format(path) if format == "auto" else format
    if fmt not in ("raw", *_FORCED_EVT):
        events = read_events(path, fmt, width=width, height=height)
        if len(events):
            for k in range(int(events.t[0]) // window_us, int(events.t[-1]) // window_us + 1):
                yield k * window_us, events.window(k * window_us, (k + 1) * window_us)
        return
    header, chunks = iter_raw(path, width=width, height=height, evt=_FORCED_EVT.get(fmt))
    pending: list[tuple[np.ndarray, ...]] = []
    next_k = None  # the first window not yet yielded
    n_late = 0

    def emit(x, y, t, p, until_k):
        nonlocal next_k, n_late
        start_k = int(t.min()) // window_us if next_k is None else next_k
        stream = _sorted_stream(x, y, t, p, header.width, header.height, trusted=True)
        # Events older than a window already yielded keep their times and open the next one.
        n_late += int(np.searchsorted(stream.t, start_k * window_us))
        for k in range(start_k, until_k):
            yield k * window_us, stream.window(None if k == start_k else k * window_us, (k + 1) * window_us)
        next_k = until_k

    for chunk in chunks:
        pending.append((chunk.x, chunk.y, chunk.t, chunk.p))
        x, y, t, p = (np.concatenate(c) for c in zip(*pending, strict=True))
        pending = [(x, y, t, p)]
        if not len(t):
            continue
        # Windows ending a TIME_HIGH period (4096 us) before the latest time are complete: events
        # are out of order by a few us at most (TIME_LOW steps back in real streams).
        until_k = (int(t.max()) - 4096) // window_us
        if until_k <= (int(t.min()) // window_us if next_k is None else next_k):
            continue
        ready = t < until_k * window_us
        yield from emit(x[ready], y[ready], t[ready], p[ready], until_k)
        pending = [(x[~ready], y[~ready], t[~ready], p[~ready])]
    x, y, t, p = pending[0] if pending else (np.empty(0),) * 4
    if len(t):
        yield from emit(x, y, t, p, int(t.max()) // window_us + 1)
    if n_late:
        warnings.warn(
            f"{path}: {n_late} event(s) came more than 4096 us out of order; each opens the window "
            "after the one it belongs to, with its own time",
            stacklevel=2,
        )


def write_events(path: str | os.PathLike, events: EventStream, format: str = "auto") -> Path:
    """Write ``events`` to ``path`` ('auto': by suffix: .raw is EVT 3.0, .h5, .csv, .npz)."""
    if format not in WRITE_FORMATS:
        raise ValueError(f"unknown output format {format!r}; valid: {', '.join(WRITE_FORMATS)}")
    path = Path(path)
    fmt = format
    if fmt == "auto":
        suffixes = {".raw": "evt3", ".h5": "h5", ".hdf5": "h5", ".dat": "dat", ".csv": "csv", ".npz": "npz"}
        fmt = suffixes.get(path.suffix.lower())
        if fmt is None:
            raise ValueError(
                f"cannot tell the output format from {path.name!r}; "
                f"name it with --to ({', '.join(WRITE_FORMATS[1:])}; format= in Python)"
            )
    x, y, t, p = events.x, events.y, events.t, events.p
    if fmt in ("evt3", "evt2"):
        return write_raw(
            path, x, y, t, p, events.width, events.height, evt={"evt3": "3.0", "evt2": "2.0"}[fmt]
        )
    if fmt == "dat":
        return write_dat(path, x, y, t, p, events.width, events.height)
    if fmt == "csv":
        return write_csv_events(path, x, y, t, p)
    if fmt == "npz":
        return write_npz_events(path, x, y, t, p)
    from stella_bench.data.sequence import write_sequence

    duration = (int(t[-1]) + 1) / 1e6 if len(t) else 1e-6
    return write_sequence(path, events, None, {"duration_s": duration})
