"""Column schemas of the long-form tables: predicted tracks, ground truth and detector clusters.

One row per sample, as trackpy users know it (docs/guide/data-format.md). Each column is declared once,
with its dtype and unit, and everything else (validation, empty tables, file columns, docs) reads
the declaration. Tables may carry extra columns; the declared ones must be present and typed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench._validation import first_index

__all__ = [
    "CLUSTER_COLUMNS",
    "CLUSTER_KINDS",
    "GROUND_TRUTH_COLUMNS",
    "SCORED_GROUND_TRUTH_COLUMNS",
    "SPLITS",
    "TRACK_COLUMNS",
    "Column",
    "empty_table",
    "validate_clusters",
    "validate_ground_truth",
    "validate_tracks",
]


@dataclass(frozen=True)
class Column:
    """One declared column: its name, numpy dtype, unit ('' for none) and meaning."""

    name: str
    dtype: str
    unit: str
    description: str


TRACK_COLUMNS: tuple[Column, ...] = (
    Column("track_id", "int64", "", "track identifier, unique within a sequence"),
    Column("t", "float64", "s", "sample time"),
    Column("x", "float64", "px", "position, column axis (pixel centres at integers, 0-based)"),
    Column("y", "float64", "px", "position, row axis (downwards)"),
    Column("u", "float64", "px/s", "velocity along x"),
    Column("v", "float64", "px/s", "velocity along y"),
)

GROUND_TRUTH_COLUMNS: tuple[Column, ...] = (
    *TRACK_COLUMNS,
    Column("z", "float64", "px", "out-of-plane position (light-sheet axis)"),
    Column("w", "float64", "px/s", "velocity along z"),
    Column("sigma_px", "float64", "px", "Gaussian standard deviation of the particle image"),
    Column("peak", "float64", "irradiance", "peak irradiance of the spot after the light-sheet factor"),
    Column(
        "visible",
        "bool",
        "",
        "whether the instant counts: generated data sets mark it where the sensor left events near the "
        "particle (event evidence; the spot's ability to fire at all is the extra column can_fire)",
    ),
)

#: The ground-truth columns scoring reads, those of them a table has (``ring`` is a disc's): 7 of a
#: generated table's 12 columns, 60 % of its bytes. The runner reads only these.
SCORED_GROUND_TRUTH_COLUMNS: tuple[str, ...] = ("track_id", "t", "x", "y", "u", "v", "visible", "ring")

CLUSTER_KINDS: tuple[str, ...] = ("events", "points")

#: The data set splits a sequence can belong to.
SPLITS: tuple[str, ...] = ("train", "val", "test")

CLUSTER_COLUMNS: tuple[Column, ...] = (
    Column("cluster_id", "int64", "", "global cluster identifier, unique within a sequence"),
    Column("t", "float64", "s", "time of the event, or of the detection"),
    Column("x", "float64", "px", "event or detection position, column axis"),
    Column("y", "float64", "px", "event or detection position, row axis"),
    Column("weight", "float64", "", "weight of the row in position estimates"),
    Column("kind", "str", "", "'events' (raw event coordinates) or 'points' (one position per step)"),
)

_ID_COLUMNS = {"track_id", "cluster_id"}


def empty_table(columns: tuple[Column, ...]) -> pd.DataFrame:
    """A table with the declared columns, their dtypes and no rows."""
    return pd.DataFrame({c.name: pd.Series([], dtype=_pandas_dtype(c)) for c in columns})


def _pandas_dtype(column: Column):
    return object if column.dtype == "str" else np.dtype(column.dtype)


def _check_dtype(table: str, column: Column, series: pd.Series) -> None:
    if column.dtype == "str":
        if not (pd.api.types.is_string_dtype(series) or isinstance(series.dtype, pd.CategoricalDtype)):
            raise ValueError(f"{table}.{column.name} must hold strings; got dtype {series.dtype}")
        return
    if series.dtype != np.dtype(column.dtype):
        raise ValueError(
            f"{table}.{column.name} must have dtype {column.dtype} ({column.unit or 'no unit'}); "
            f"got {series.dtype}"
        )


def _validate(df: pd.DataFrame, columns: tuple[Column, ...], table: str) -> pd.DataFrame:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{table} must be a pandas DataFrame; got {type(df).__name__}")
    missing = [c.name for c in columns if c.name not in df.columns]
    if missing:
        raise ValueError(f"{table} is missing column(s) {missing}; it has {list(df.columns)}")
    if df.columns.duplicated().any():
        raise ValueError(f"{table} has duplicate column names {list(df.columns[df.columns.duplicated()])}")
    for column in columns:
        series = df[column.name]
        _check_dtype(table, column, series)
        if column.dtype == "float64":
            bad = ~np.isfinite(series.to_numpy())
            if bad.any():
                raise ValueError(
                    f"{table}.{column.name}: {int(bad.sum())} of {len(df)} rows are NaN or infinite; "
                    f"first at row {first_index(bad)}"
                )
    id_column = next(c.name for c in columns if c.name in _ID_COLUMNS)
    if table != "clusters" and not _sorted_without_repeats(df[id_column].to_numpy(), df["t"].to_numpy()):
        # a cluster of kind 'events' has many rows per time: that is its point
        duplicated = df.duplicated([id_column, "t"]).to_numpy()
        if duplicated.any():
            raise ValueError(
                f"{table}: {int(duplicated.sum())} of {len(df)} rows repeat an earlier ({id_column}, t) "
                f"pair; first at row {first_index(duplicated)}"
            )
    return df


def _sorted_without_repeats(ids: np.ndarray, t: np.ndarray) -> bool:
    """True when rows are sorted by (id, t) with t strictly rising per id: then no pair repeats.
    Two vectorised passes; pandas' ``duplicated`` hashes every pair (3 s on a 7 M-row ground
    truth), so it only runs on tables not in that order."""
    if len(ids) < 2:
        return True
    same = ids[1:] == ids[:-1]
    return bool(np.all(ids[1:] >= ids[:-1]) and np.all(t[1:][same] > t[:-1][same]))


def validate_tracks(df: pd.DataFrame) -> pd.DataFrame:
    """Check a predicted-track table against `TRACK_COLUMNS` and return it unchanged.

    Raises
    ------
    ValueError
        Naming a missing column, a column of the wrong dtype, or how many rows hold a non-finite
        value or repeat a (track_id, t) pair, with the first such row.
    """
    return _validate(df, TRACK_COLUMNS, "tracks")


def validate_ground_truth(df: pd.DataFrame, columns: tuple[str, ...] | None = None) -> pd.DataFrame:
    """Check a ground-truth table against `GROUND_TRUTH_COLUMNS` (or only the named ones, for a
    table read with just those: scoring's `SCORED_GROUND_TRUTH_COLUMNS`); see `validate_tracks`."""
    wanted = (
        GROUND_TRUTH_COLUMNS
        if columns is None
        else tuple(c for c in GROUND_TRUTH_COLUMNS if c.name in columns)
    )
    return _validate(df, wanted, "ground_truth")


def validate_clusters(df: pd.DataFrame) -> pd.DataFrame:
    """Check a cluster table against `CLUSTER_COLUMNS` and the allowed `CLUSTER_KINDS`."""
    _validate(df, CLUSTER_COLUMNS, "clusters")
    bad = _kinds_not_allowed(df["kind"])
    if bad.any():
        i = first_index(bad)
        raise ValueError(
            f"clusters.kind: {int(bad.sum())} of {len(df)} rows are not one of {list(CLUSTER_KINDS)}; "
            f"first at row {i} (kind={df['kind'].iloc[i]!r})"
        )
    return df


def _kinds_not_allowed(kind: pd.Series) -> np.ndarray:
    """(n,) bool: the rows whose kind is not one of `CLUSTER_KINDS` (a missing value included).

    A categorical column (the detectors') is checked through its codes: pandas' ``isin`` on one
    builds a row-long int64 array and more, 78 MB on the 6.8 M rows of ``image``'s clusters of the
    largest test sequence, at the detection stage's peak."""
    if isinstance(kind.dtype, pd.CategoricalDtype):
        allowed = np.isin(np.asarray(kind.cat.categories, object), CLUSTER_KINDS)
        # code -1 (a missing value) reads the appended False
        allowed_rows = np.append(allowed, False)[kind.cat.codes.to_numpy()]
        return np.logical_not(allowed_rows, out=allowed_rows)
    return ~kind.isin(CLUSTER_KINDS).to_numpy()
