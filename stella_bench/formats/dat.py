"""Prophesee DAT (``*_td.dat``) and the ``*_bbox.npy`` labels of Prophesee's detection data sets.

A DAT file: header lines starting with ``%`` (``% Width 1280``, ``% Height 720``, ``% Version 2``),
then two bytes (event type: 12 for EventCD, 0 for Event2D; event size: 8), then 8-byte records:
uint32 t (us) and a packed int32 with x in bits 0-13, y in bits 14-27 and the polarity in bit 28.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from stella_bench.data._atomic import atomic_path
from stella_bench.errors import DataFileError
from stella_bench.formats._common import header_size, sensor_extent

__all__ = ["read_dat", "read_dat_bbox", "write_dat"]

_RECORD = np.dtype([("t", "<u4"), ("data", "<u4")])
_BBOX_FIELDS = ("t", "x", "y", "w", "h", "class_id", "track_id", "class_confidence")


def _header(path: Path) -> tuple[dict[str, str], int]:
    fields, offset = {}, 0
    with open(path, "rb") as f:
        while True:
            line = f.readline()
            if not line.startswith(b"%"):
                break
            offset += len(line)
            key, _, value = line[1:].decode("ascii", errors="replace").strip().partition(" ")
            fields[key.lower()] = value.strip()
    return fields, offset


def read_dat(path: str | os.PathLike, width: int | None = None, height: int | None = None):
    """(x, y, t us, p, width, height) of a DAT file; ``width``/``height`` override its header."""
    path = Path(path)
    fields, offset = _header(path)
    data = path.read_bytes()[offset:]
    if len(data) < 2:
        raise DataFileError(path, "ends inside its header: no event type and size bytes")
    kind, size = data[0], data[1]
    if size != 8 or kind not in (0, 12):
        raise DataFileError(
            path, f"holds events of type {kind} and size {size}; stella-bench reads CD events of 8 bytes"
        )
    body = data[2:]
    whole = len(body) // 8 * 8
    if whole < len(body):
        raise DataFileError(
            path,
            f"is truncated: {len(body) - whole} byte(s) after the last whole record "
            f"({whole // 8:,} events before)",
        )
    records = np.frombuffer(body, _RECORD)
    packed = records["data"].astype(np.int64)
    x, y, p = packed & 0x3FFF, (packed >> 14) & 0x3FFF, (packed >> 28) & 1
    stated = {k: header_size(path, k.capitalize(), fields[k]) for k in ("width", "height") if k in fields}
    w = sensor_extent(x, width, stated.get("width"))
    h = sensor_extent(y, height, stated.get("height"))
    return x.astype(np.uint16), y.astype(np.uint16), records["t"].astype(np.int64), p.astype(np.int8), w, h


def write_dat(path: str | os.PathLike, x, y, t, p, width: int, height: int) -> Path:
    """Write CD events as DAT (times must fit its uint32 us: under 71.6 minutes); atomically."""
    path = Path(path)
    t = np.asarray(t, np.int64)
    if len(t) and (t.min() < 0 or t.max() >= 2**32):
        raise ValueError(f"DAT holds times 0 .. 2^32 - 1 us; got {int(t.min())} .. {int(t.max())}")
    records = np.empty(len(t), _RECORD)
    records["t"] = t
    records["data"] = (
        np.asarray(x, np.int64) | (np.asarray(y, np.int64) << 14) | (np.asarray(p, np.int64) << 28)
    )
    header = f"% Version 2\n% Width {width}\n% Height {height}\n".encode("ascii") + bytes([12, 8])
    with atomic_path(path) as tmp:
        tmp.write_bytes(header + records.tobytes())
    return path


def read_dat_bbox(path: str | os.PathLike) -> pd.DataFrame:
    """The boxes of a ``*_bbox.npy`` (t us, x, y, w, h px, class_id, track_id, class_confidence)."""
    path = Path(path)
    try:
        boxes = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise DataFileError(path, f"cannot be read as a bbox .npy ({exc})") from None
    names = boxes.dtype.names or ()
    missing = [f for f in _BBOX_FIELDS if f not in names and not (f == "t" and "ts" in names)]
    if missing:
        raise DataFileError(path, f"has no field(s) {missing}; it has {list(names)}")
    return pd.DataFrame({f: boxes["ts" if f == "t" and "t" not in names else f] for f in _BBOX_FIELDS})
