"""iniVation AEDAT 4.0 (``#!AER-DAT4.0``), read through an optional library: ``aedat`` (a Rust
decoder, preferred) or ``dv-processing`` (iniVation's own). ``pip install 'stella-bench[aedat]'``.

The first event stream of the file is read: its events (t in us, x, y, polarity) and its sensor
size; polarity True is ON.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from stella_bench.errors import DataFileError

__all__ = ["AEDAT4_MAGIC", "read_aedat4"]

AEDAT4_MAGIC = b"#!AER-DAT4.0"
_MISSING = "reading AEDAT4 needs an optional extra: pip install 'stella-bench[aedat]' (or dv-processing)"


def _with_aedat(path: Path):
    import aedat

    decoder = aedat.Decoder(str(path))
    streams = {k: v for k, v in decoder.id_to_stream().items() if v.get("type") == "events"}
    if not streams:
        raise DataFileError(path, "has no event stream")
    stream_id = min(streams)
    parts = [
        packet["events"] for packet in decoder if packet["stream_id"] == stream_id and "events" in packet
    ]
    events = (
        np.concatenate(parts)
        if parts
        else np.empty(0, [("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("on", "?")])
    )
    polarity = events["on"] if "on" in (events.dtype.names or ()) else events["p"]
    return (
        events["x"],
        events["y"],
        events["t"],
        polarity,
        streams[stream_id]["width"],
        streams[stream_id]["height"],
    )


def _with_dv(path: Path):
    import dv_processing as dv

    recording = dv.io.MonoCameraRecording(str(path))
    if not recording.isEventStreamAvailable():
        raise DataFileError(path, "has no event stream")
    width, height = recording.getEventResolution()
    parts = []
    while recording.isRunning():
        batch = recording.getNextEventBatch()
        if batch is None:
            break
        if len(batch):
            parts.append(batch.numpy())
    events = np.concatenate(parts) if parts else None
    if events is None:
        empty = np.empty(0)
        return empty, empty, empty, empty, width, height
    return events["x"], events["y"], events["timestamp"], events["polarity"], width, height


def read_aedat4(path: str | os.PathLike, *, library: str = "auto"):
    """(x, y, t us, p, width, height) of an AEDAT 4.0 file.

    ``library``: 'auto' (aedat, else dv-processing), 'aedat' or 'dv-processing'."""
    path = Path(path)
    readers = {"aedat": _with_aedat, "dv-processing": _with_dv}
    order = list(readers) if library == "auto" else [library]
    if any(name not in readers for name in order):
        raise ValueError(f"library must be 'auto', 'aedat' or 'dv-processing'; got {library!r}")
    for name in order:
        try:
            x, y, t, p, width, height = readers[name](path)
        except ImportError:
            continue
        except (OSError, RuntimeError) as exc:
            raise DataFileError(path, f"cannot be read as AEDAT4 by {name} ({exc})") from None
        return (
            np.asarray(x, np.uint16),
            np.asarray(y, np.uint16),
            np.asarray(t, np.int64),
            np.asarray(p).astype(bool).astype(np.int8),
            int(width),
            int(height),
        )
    raise ValueError(_MISSING)
