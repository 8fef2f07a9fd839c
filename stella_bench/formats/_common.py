"""Small rules every reader shares: the time span selected, a sensor size when a file says none,
a size a header states, and integer columns checked value by value."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from stella_bench.errors import DataFileError

__all__ = ["header_size", "integer_column", "sensor_extent", "span_mask"]

_INT64_LIMIT = 2.0**63


def span_mask(t: np.ndarray, t0_us: int | None, t1_us: int | None) -> np.ndarray:
    """Mask of t0_us <= t < t1_us (None: that side open)."""
    keep = np.ones(len(t), bool)
    if t0_us is not None:
        keep &= t >= t0_us
    if t1_us is not None:
        keep &= t < t1_us
    return keep


def sensor_extent(coords: np.ndarray, *declared) -> int:
    """The first declared size that is given and positive, else the largest coordinate + 1 (px;
    1 for no events)."""
    for size in declared:
        if size is not None and int(size) > 0:
            return int(size)
    return int(np.max(coords)) + 1 if len(coords) else 1


def header_size(path: str | os.PathLike, field: str, text: str) -> int:
    """A sensor size (px) a header states as text; `DataFileError` naming the field unless it is an
    integer in 1 .. 65535 (x and y are stored as uint16)."""
    value = str(text).strip()
    if not value.isdigit() or not 1 <= int(value) <= 65535:
        raise DataFileError(path, f"header field {field} = {text!r} is not a sensor size (1 .. 65535 px)")
    return int(value)


def integer_column(
    path: str | os.PathLike,
    name: str,
    values,
    *,
    low: int | None = None,
    high: int | None = None,
    first_line: int | None = None,
) -> np.ndarray:
    """``values`` as int64, or `DataFileError` naming the file, the column and the first bad value.

    Bad: empty, not a number, not whole, or outside ``low <= v < high`` (and the int64 range). With
    ``first_line`` (a text file: the line of the first value) the message gives the line, else the
    index. Checked here, before any cast, because numpy casts NaN or 1e23 to int64 with only a
    RuntimeWarning and a wrong number."""
    array = np.asarray(values)
    if array.dtype.kind in "iu":
        as_float = None
        bad = np.zeros(len(array), bool)
    else:
        if array.dtype.kind in "fb":
            as_float = array.astype(np.float64)
        else:  # text or mixed (pandas reads a column with a word, or a huge integer, as objects)
            as_float = pd.to_numeric(pd.Series(array), errors="coerce").to_numpy(np.float64)
        with np.errstate(invalid="ignore"):
            bad = (
                ~np.isfinite(as_float) | (as_float != np.round(as_float)) | (np.abs(as_float) >= _INT64_LIMIT)
            )
    compare = array if as_float is None else np.where(bad, 0, as_float)
    if low is not None:
        bad |= compare < low
    if high is not None:
        bad |= compare >= high
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        where = f"line {first_line + i}" if first_line is not None else f"index {i}"
        if high is not None:
            rule = f"an integer in {low} .. {high - 1}"
        else:
            rule = "an integer" + (f" >= {low}" if low is not None else " within the int64 range")
        raise DataFileError(
            path, f"{name} = {_shown(array[i])} at {where} is not {rule} ({int(bad.sum())} bad value(s))"
        )
    if as_float is None:
        if array.dtype == np.uint64 and len(array) and array.max() >= _INT64_LIMIT:
            raise DataFileError(path, f"{name} holds values beyond the int64 range")
        return array.astype(np.int64, copy=False)
    return as_float.astype(np.int64)


def _shown(value) -> str:
    """A cell's value as the user wrote it (an empty CSV cell reads as NaN)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and np.isnan(value):
        return "NaN (or an empty cell)"
    return repr(value) if isinstance(value, str) else str(value)
