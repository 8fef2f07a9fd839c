"""Track files from any tracker, read into the long-form track table (docs/guide/data-format.md).

Formats:

``csv``, ``parquet``, ``h5``
    Our own columns (`TRACK_COLUMNS`: track_id, t s, x, y px, u, v px/s; extra columns kept).
    ``h5`` is a ``/tracks`` group with one dataset per column, as ground truth is stored.
``npz``
    Our own table as the grid stores it (a cell's ``tracks.npz``: `write_table_npz`, our columns
    and units); told from the STELLA GUI's by its ``__columns__`` member.
``stella-npz``
    The STELLA GUI's ``<stem>_tracks.npz``: flat arrays ``t`` (us), ``x``, ``y`` (1-based px),
    ``u``, ``v`` (px/us) and ``trackid``; converted to s, 0-based px and px/s.
``trackpy-csv``
    A linked trackpy DataFrame written as CSV (``frame``, ``x``, ``y``, ``particle``): t = frame /
    fps; trackpy gives no velocities, so u and v are finite differences of the positions in time
    (central inside a track, one-sided at its ends, 0 for a single-sample track).

Rows with a non-finite value in t, x, y, u or v (STELLA marks rejected points with NaN) are dropped
and counted.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from stella_bench._validation import check_choice, check_positive
from stella_bench.data._atomic import atomic_path
from stella_bench.data._hdf5 import check_table_columns, create_file, read_table, write_table
from stella_bench.data._npz import is_table_npz, read_table_npz
from stella_bench.data.schema import TRACK_COLUMNS, validate_tracks
from stella_bench.errors import DataFileError

__all__ = [
    "TRACK_FORMATS",
    "TRACK_SUFFIXES",
    "TrackExtentWarning",
    "TrackFile",
    "check_time_base",
    "finite_difference_velocity",
    "read_tracks",
    "track_extent_problems",
    "warn_on_extent",
    "write_tracks",
]

TRACK_FORMATS: tuple[str, ...] = ("csv", "parquet", "h5", "npz", "stella-npz", "trackpy-csv")
_SUFFIX_FORMAT = {
    ".csv": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".h5": "h5",
    ".hdf5": "h5",
    ".npz": "stella-npz",
}
#: File-name suffixes whose format `read_tracks` tells by itself.
TRACK_SUFFIXES: tuple[str, ...] = tuple(_SUFFIX_FORMAT)
_COLUMNS = [c.name for c in TRACK_COLUMNS]
#: How far beyond the sensor's edge (px) a track may reach before `track_extent_problems` suspects
#: another sensor size: the scoring's matching gate (`DEFAULT_SCORING`'s gate_px). A tracker reports
#: a sample per window centre, extrapolated past its last measurement (pixelwise + kalman put a
#: particle leaving abc-ci at 520 px/s 1.6 px beyond the edge), and a sample within the gate of the
#: edge can still match a particle on the sensor; one beyond it matches nothing there.
EXTENT_MARGIN_PX = 5.0
_TIME_SLACK_S = 0.5e-6


class TrackExtentWarning(UserWarning):
    """A tracks file reaches outside the sensor or the time range of the sequence it is scored on."""


@dataclass(frozen=True)
class TrackFile:
    """A track table read from a file, with what reading it changed."""

    tracks: pd.DataFrame
    format: str
    n_dropped_nan: int


def _detect_format(path: Path) -> str:
    fmt = _SUFFIX_FORMAT.get(path.suffix.lower())
    if fmt is None:
        raise DataFileError(
            path, f"cannot tell the track format from the suffix; pass one of {list(TRACK_FORMATS)}"
        )
    if fmt == "csv":
        try:
            header = set(pd.read_csv(path, nrows=0).columns)
        except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise DataFileError(path, f"cannot be read as CSV tracks ({_reason(exc)})") from None
        if {"frame", "particle", "x", "y"} <= header and "track_id" not in header:
            return "trackpy-csv"
    if fmt == "stella-npz" and is_table_npz(path):
        return "npz"
    return fmt


def _require(path: Path, columns, needed: list[str], fmt: str) -> None:
    missing = [c for c in needed if c not in columns]
    if missing:
        raise DataFileError(path, f"{fmt} tracks lack column(s) {missing}; found {list(columns)}")


def _read_own(path: Path, fmt: str) -> pd.DataFrame:
    if fmt == "npz":
        return read_table_npz(path)
    if fmt == "csv":
        return pd.read_csv(path)
    if fmt == "parquet":
        try:
            return pd.read_parquet(path)
        except ImportError:
            raise DataFileError(
                path, "reading Parquet needs pyarrow: pip install 'stella-bench[parquet]'"
            ) from None
    with h5py.File(path, "r") as f:
        if "tracks" not in f:
            raise DataFileError(path, "no /tracks group (not a stella-bench tracks file)")
        return read_table(f["tracks"])


def _read_stella_npz(path: Path) -> pd.DataFrame:
    with np.load(path, allow_pickle=False) as npz:
        arrays = {key.lower(): npz[key] for key in npz.files}
    if "track_id" in arrays and "trackid" not in arrays:
        arrays["trackid"] = arrays["track_id"]
    _require(path, arrays, ["t", "x", "y", "u", "v", "trackid"], "stella-npz")
    return pd.DataFrame(
        {
            "track_id": arrays["trackid"],
            "t": arrays["t"] * 1e-6,  # us -> s
            "x": arrays["x"] - 1.0,
            "y": arrays["y"] - 1.0,  # 1-based -> our 0-based pixel centres
            "u": arrays["u"] * 1e6,
            "v": arrays["v"] * 1e6,  # px/us -> px/s
        }
    )


def finite_difference_velocity(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` (track_id, t in s, x, y in px) sorted by (track_id, t), with u, v (px/s): finite
    differences of the positions along each track, central inside, one-sided at its ends, 0 for a
    single-sample track (for trackers that give positions only: trackpy)."""
    df = df.sort_values(["track_id", "t"], kind="stable").reset_index(drop=True)
    u, v = np.zeros(len(df)), np.zeros(len(df))
    bounds = np.flatnonzero(np.diff(df["track_id"].to_numpy())) + 1
    for idx in np.split(np.arange(len(df)), bounds):
        if len(idx) > 1:
            t = df["t"].to_numpy()[idx]
            u[idx] = np.gradient(df["x"].to_numpy()[idx], t)
            v[idx] = np.gradient(df["y"].to_numpy()[idx], t)
    return df.assign(u=u, v=v)


def _read_trackpy(path: Path, fps: float) -> pd.DataFrame:
    raw = pd.read_csv(path)
    _require(path, raw.columns, ["frame", "x", "y", "particle"], "trackpy-csv")
    df = pd.DataFrame({"track_id": raw["particle"], "t": raw["frame"] / fps, "x": raw["x"], "y": raw["y"]})
    df = df[np.isfinite(df[["t", "x", "y"]].to_numpy(float)).all(axis=1)]
    return finite_difference_velocity(df)


def _reason(exc: BaseException) -> str:
    if isinstance(exc, pd.errors.EmptyDataError):
        return "the file is empty: no header line"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _coerce(path: Path, df: pd.DataFrame, fmt: str) -> tuple[pd.DataFrame, int]:
    _require(path, df.columns, _COLUMNS, fmt)
    numeric = df[_COLUMNS[1:]].apply(pd.to_numeric, errors="coerce")
    # A missing value (NaN, an empty cell) marks a rejected point and drops the row; a word is a
    # broken file, refused as track_id's words are.
    words = numeric.isna().to_numpy() & df[_COLUMNS[1:]].notna().to_numpy()
    if words.any():
        row, col = (int(i[0]) for i in np.nonzero(words))
        name = _COLUMNS[1 + col]
        where = f"line {row + 2}" if fmt in ("csv", "trackpy-csv") else f"row {row}"
        raise DataFileError(
            path,
            f"{name} = {df[name].iloc[row]!r} at {where} is not a number ({int(words.sum())} such cell(s))",
        )
    values = numeric.to_numpy(np.float64)
    finite = np.isfinite(values).all(axis=1)
    df = df[finite].copy()
    ids = pd.to_numeric(df["track_id"], errors="coerce").to_numpy(np.float64)
    if not (np.isfinite(ids).all() and np.array_equal(ids, np.round(ids))):
        raise DataFileError(path, "track_id must hold whole numbers")
    df["track_id"] = ids.astype(np.int64)
    for name in _COLUMNS[1:]:
        df[name] = df[name].astype(np.float64)
    return df.reset_index(drop=True), int((~finite).sum())


def read_tracks(path: str | os.PathLike, format: str = "auto", *, fps: float | None = None) -> TrackFile:
    """Read a tracks file into a validated track table.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    format : {'auto', 'csv', 'parquet', 'h5', 'npz', 'stella-npz', 'trackpy-csv'}
        'auto' decides by suffix, for CSV by the header (trackpy's frame/particle columns), and for
        npz by whether it is our own table.
    fps : float, optional
        Frame rate in Hz, needed for trackpy CSV only.

    Returns
    -------
    TrackFile
        The table (columns of `TRACK_COLUMNS` first), the format read and the number of rows
        dropped for non-finite values.

    Raises
    ------
    FileNotFoundError, DataFileError, ValueError
        A missing file, an unreadable one, missing columns (named), duplicate (track_id, t).
    """
    path = Path(path)
    check_choice("format", format, ("auto", *TRACK_FORMATS))
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    fmt = _detect_format(path) if format == "auto" else format
    if fmt == "trackpy-csv":
        if fps is None:
            raise ValueError(
                "trackpy-csv tracks need fps (frames per second) to turn frame numbers into time"
            )
        fps = check_positive("fps", fps)
    try:
        if fmt == "stella-npz":
            raw = _read_stella_npz(path)
        elif fmt == "trackpy-csv":
            raw = _read_trackpy(path, fps)
        else:
            raw = _read_own(path, fmt)
    except DataFileError:
        raise
    except (OSError, ValueError, UnicodeDecodeError, EOFError) as exc:  # ValueError covers parser errors
        raise DataFileError(path, f"cannot be read as {fmt} tracks ({exc})") from None
    table, n_dropped = _coerce(path, raw, fmt)
    table = table[_COLUMNS + [c for c in table.columns if c not in _COLUMNS]]
    try:
        validate_tracks(table)
    except ValueError as exc:
        raise DataFileError(path, str(exc)) from None
    return TrackFile(table, fmt, n_dropped)


def write_tracks(path: str | os.PathLike, tracks: pd.DataFrame, format: str = "auto") -> Path:
    """Write a track table atomically as ``csv``, ``parquet`` or ``h5`` ('auto': by suffix)."""
    path = Path(path)
    fmt = _SUFFIX_FORMAT.get(path.suffix.lower(), "") if format == "auto" else format
    check_choice(f"format of {path.name}", fmt, ("csv", "parquet", "h5"))
    validate_tracks(tracks)
    with atomic_path(path) as tmp:
        if fmt == "csv":
            tracks.to_csv(tmp, index=False, float_format="%.17g")  # round-trips float64 exactly
        elif fmt == "parquet":
            tracks.to_parquet(tmp, index=False)
        else:
            check_table_columns(tracks, "tracks")
            with create_file(tmp) as f:
                write_table(f, "tracks", tracks)
    return path


def track_extent_problems(
    tracks: pd.DataFrame, width: int, height: int, duration_s: float, margin_px: float = EXTENT_MARGIN_PX
) -> list[str]:
    """Reasons to suspect that ``tracks`` belong to another sensor or time range (empty if none).

    The sensor spans -0.5 .. width - 0.5 px (pixel centres at integers). Only positions more than
    ``margin_px`` (the matching gate, `EXTENT_MARGIN_PX`) outside it count: a tracker extrapolates
    past a particle's last measurement, and such a sample may still match. Times must lie in
    [0, duration_s].
    """
    if len(tracks) == 0:
        return []
    problems = []
    x, y, t = (tracks[c].to_numpy() for c in ("x", "y", "t"))
    low, margin = -0.5 - margin_px, margin_px - 0.5
    if x.min() < low or x.max() > width + margin or y.min() < low or y.max() > height + margin:
        problems.append(
            f"tracks reach x = {x.min():.1f} .. {x.max():.1f} px, y = {y.min():.1f} .. {y.max():.1f} px, "
            f"outside the {width} x {height} px sensor: are they for another sensor size?"
        )
    # Half a microsecond of slack: a ground truth's last instant k / rate rounds past duration_s.
    if t.min() < -_TIME_SLACK_S or t.max() > duration_s + _TIME_SLACK_S:
        problems.append(
            f"tracks span t = {t.min():.6g} .. {t.max():.6g} s, outside the sequence's "
            f"0 .. {duration_s:g} s: are they for another sequence or time base?"
        )
    return problems


def warn_on_extent(
    tracks: pd.DataFrame,
    width: int,
    height: int,
    duration_s: float,
    where: str | None = None,
    margin_px: float = EXTENT_MARGIN_PX,
) -> list[str]:
    """`track_extent_problems`, each also issued as a `TrackExtentWarning` (prefixed with
    ``where``, the file, when given)."""
    problems = track_extent_problems(tracks, width, height, duration_s, margin_px)
    if where:
        problems = [f"{where}: {problem}" for problem in problems]
    for problem in problems:
        warnings.warn(problem, TrackExtentWarning, stacklevel=2)
    return problems


#: How many times the sequence's duration a track's latest time may be before the file is refused
#: as timed in another unit (a few times: frame-number files whose rate is wrong stay warnings).
TIME_BASE_FACTOR = 10.0


def check_time_base(tracks: pd.DataFrame, duration_s: float, where: str) -> None:
    """Refuse ``tracks`` timed in another unit than seconds (``ValueError``, one line naming
    ``where`` and the likely unit): scoring resamples every track on a 1 ms grid, so times in
    microseconds would ask for 10^6 times the memory (tens of GiB) and score nothing."""
    if len(tracks) == 0 or duration_s <= 0:
        return
    t_max = float(np.nanmax(np.abs(tracks["t"].to_numpy(float))))
    ratio = t_max / duration_s
    if not ratio > TIME_BASE_FACTOR:
        return
    unit = "microseconds" if ratio > 3e4 else "milliseconds" if ratio > 300 else "another time base"
    raise ValueError(
        f"{where}: tracks reach t = {t_max:.6g} s, {ratio:.3g} times the sequence's {duration_s:g} s: "
        f"are the times in {unit}? give t in seconds (or frame numbers with --fps)"
    )
