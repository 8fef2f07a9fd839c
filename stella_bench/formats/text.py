"""Events as CSV (columns x, y, t, p with a header) and NPZ (arrays x, y, t, p; the STELLA GUI's
X, Y, T, P are read too). Times in us; polarity stored 0/1 (read: any value > 0 is ON, so -1/+1
and bool files load as well).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from stella_bench.data._atomic import atomic_path
from stella_bench.data._npz import save_npz
from stella_bench.errors import DataFileError
from stella_bench.formats._common import integer_column, span_mask

__all__ = ["read_csv_events", "read_npz_events", "write_csv_events", "write_npz_events"]

_COLUMNS = ("x", "y", "t", "p")


def _columns(path: Path, get, first_line: int | None = None) -> tuple[np.ndarray, ...]:
    """x, y, t, p checked value by value (an empty cell, a word, NaN, a negative or fractional
    coordinate, a time beyond int64 is refused, naming the line of a CSV or the index in an NPZ)."""
    raw = []
    for name in _COLUMNS:
        value = get(name)
        if value is None:
            raise DataFileError(path, f"has no column {name!r} (events need x, y, t, p)")
        raw.append(np.asarray(value))
    if len({len(c) for c in raw}) > 1:
        raise DataFileError(path, f"has columns of different lengths {[len(c) for c in raw]}")
    x = integer_column(path, "x", raw[0], low=0, high=65536, first_line=first_line)
    y = integer_column(path, "y", raw[1], low=0, high=65536, first_line=first_line)
    t = integer_column(path, "t", raw[2], first_line=first_line)
    p = raw[3]
    if p.dtype.kind not in "iub":  # any number > 0 is ON (also -1/+1 files); an empty cell is neither
        p = pd.to_numeric(pd.Series(p), errors="coerce").to_numpy(np.float64)
        if not np.isfinite(p).all():
            integer_column(path, "p", raw[3], first_line=first_line)  # raises, naming the cell
    return x.astype(np.uint16), y.astype(np.uint16), t, (p > 0).astype(np.int8)


def read_csv_events(
    path: str | os.PathLike, t0_us: int | None = None, t1_us: int | None = None
) -> tuple[np.ndarray, ...]:
    """(x, y, t us, p) with t0_us <= t < t1_us from a CSV file with a header naming x, y, t, p (any
    order, any case). Read in blocks of a million rows, so only the selection is held."""
    path = Path(path)
    parts = []
    try:
        with pd.read_csv(path, chunksize=1_000_000) as reader:
            line = 2  # of the block's first row: the header is line 1 (blank lines are skipped)
            for block in reader:
                block.columns = [str(c).strip().lower() for c in block.columns]
                columns = _columns(
                    path, lambda n, b=block: b[n].to_numpy() if n in b.columns else None, first_line=line
                )
                line += len(block)
                keep = span_mask(columns[2], t0_us, t1_us)
                parts.append(tuple(c[keep] for c in columns))
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataFileError(path, f"cannot be read as CSV ({exc})") from None
    return tuple(np.concatenate(c) for c in zip(*parts, strict=True))


def read_npz_events(path: str | os.PathLike) -> tuple[np.ndarray, ...]:
    """(x, y, t us, p) from an ``.npz`` with arrays x, y, t, p (or X, Y, T, P)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise DataFileError(path, f"cannot be read as NPZ ({exc})") from None
    return _columns(path, lambda n: arrays.get(n, arrays.get(n.upper())))


def write_csv_events(path: str | os.PathLike, x, y, t, p) -> Path:
    path = Path(path)
    table = pd.DataFrame({"x": x, "y": y, "t": np.asarray(t, np.int64), "p": np.asarray(p, np.int8)})
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False, lineterminator="\n")
    return path


def write_npz_events(path: str | os.PathLike, x, y, t, p) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        arrays = {
            "x": np.asarray(x, np.uint16),
            "y": np.asarray(y, np.uint16),
            "t": np.asarray(t, np.int64),
            "p": np.asarray(p, np.int8),
        }
        save_npz(f, arrays, compress=True)
    return path
