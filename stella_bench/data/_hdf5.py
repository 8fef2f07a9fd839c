"""HDF5 storage shared by the file formats: chunked, compressed columns and long-form tables.

A table is a group with one 1-D dataset per column and a ``columns`` attribute (JSON list) that
keeps the column order (HDF5 lists members alphabetically).

Two codecs, each with HDF5's byte shuffle in front:

- `COMPRESSION`, gzip level 4: the interchange files (event files, track files) that any HDF5
  tool reads without a plugin;
- `SEQUENCE_COMPRESSION`, Zstandard level 1 (HDF5 filter 32015, from ``hdf5plugin``): the data
  sets' sequence files. A full ``abc`` sequence holds ~750 MB of mostly float64 columns whose
  mantissas do not compress; gzip spent 15 s of a 56 s generation on them, Zstandard 1.5 s for
  a file 4 % larger, and it decompresses 2-3 x faster (benchmarks/results/2026-12-24-history.md).
  Reading them needs
  the filter: ``import hdf5plugin`` before h5py opens a file (this module does), or
  ``HDF5_PLUGIN_PATH=$(python -c "import hdf5plugin; print(hdf5plugin.PLUGIN_PATH)")`` for
  h5dump, MATLAB and other HDF5 tools.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

import h5py
import hdf5plugin
import numpy as np
import pandas as pd

__all__ = [
    "COMPRESSION",
    "SEQUENCE_COMPRESSION",
    "check_table_columns",
    "create_file",
    "read_table",
    "table_columns",
    "write_column",
    "write_table",
    "write_table_parts",
]

COMPRESSION: dict[str, Any] = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
SEQUENCE_COMPRESSION: dict[str, Any] = {**hdf5plugin.Zstd(clevel=1), "shuffle": True}
TABLE_CHUNK = 1 << 14  # rows per chunk of a table column


def create_file(path) -> h5py.File:
    """A new HDF5 file for writing whose bytes depend on its content only.

    The chunk cache is off (``rdcc_nbytes=0``), so each chunk is placed in the file when it is
    written. With a cache, chunks are placed when their dataset is closed, that is when Python
    drops the last reference to it: a Dask worker's profiler thread, holding frames for a moment,
    changed that order and with it the file's bytes (same data, other layout)."""
    return h5py.File(path, "w", rdcc_nbytes=0)


def write_column(
    group: h5py.Group, name: str, data: np.ndarray, chunk: int, compression: dict = COMPRESSION
) -> None:
    """A resizable, chunked, compressed 1-D dataset (an empty one is valid too)."""
    chunks = (max(1, min(len(data), chunk)),)
    group.create_dataset(name, data=data, chunks=chunks, maxshape=(None,), **compression)


def check_table_columns(table: pd.DataFrame, label: str) -> None:
    """Raise ``ValueError`` unless every column can be stored: a string name without '/', numeric
    or bool values."""
    for name in table.columns:
        if not isinstance(name, str) or "/" in name:
            raise ValueError(f"{label} column names must be strings without '/'; got {name!r}")
        dtype = table[name].dtype
        if not (pd.api.types.is_numeric_dtype(dtype) and isinstance(dtype, np.dtype)):
            raise ValueError(f"{label}.{name} must be numeric or bool to be stored; got dtype {dtype}")


def write_table(parent: h5py.Group, name: str, table: pd.DataFrame, compression: dict = COMPRESSION) -> None:
    """Store ``table`` as the group ``parent[name]`` (columns checked with `check_table_columns`)."""
    group = parent.create_group(name)
    group.attrs["columns"] = json.dumps(list(table.columns))
    for column in table.columns:
        write_column(group, column, table[column].to_numpy(), TABLE_CHUNK, compression)


def write_table_parts(
    parent: h5py.Group, name: str, parts: Iterable[pd.DataFrame], compression: dict = COMPRESSION
) -> int:
    """Store tables that come one part after another as one table ``parent[name]``, as
    `write_table` stores their concatenation, without ever holding it whole.

    Every part must have the first part's columns, in order, with the same dtypes (checked with
    `check_table_columns`); each is appended to resizable columns of `TABLE_CHUNK`-row chunks, as
    `write_table`'s are for a table of at least that many rows, so the stored chunks are the same
    bytes. Returns the number of rows; a ``ValueError`` names the part that differs (no part at
    all is one too).
    """
    group, n = None, 0
    for k, part in enumerate(parts):
        label = f"{name} part {k}"
        check_table_columns(part, label)
        if group is None:
            columns, group = list(part.columns), parent.create_group(name)
            group.attrs["columns"] = json.dumps(columns)
            for c in columns:
                group.create_dataset(
                    c, (0,), part[c].dtype, chunks=(TABLE_CHUNK,), maxshape=(None,), **compression
                )
        elif list(part.columns) != columns:
            raise ValueError(f"{label} has columns {list(part.columns)}; part 0 had {columns}")
        for c in columns:
            dataset = group[c]
            if part[c].dtype != dataset.dtype:
                raise ValueError(f"{label}.{c} has dtype {part[c].dtype}; part 0 had {dataset.dtype}")
            dataset.resize((n + len(part),))
            dataset[n:] = part[c].to_numpy()
        n += len(part)
    if group is None:
        raise ValueError(f"{name}: no parts given; a table needs at least one (it may be empty)")
    return n


def table_columns(group: h5py.Group) -> list[str]:
    """The stored column names, in their original order."""
    return json.loads(group.attrs["columns"])


def read_table(
    group: h5py.Group, columns: list[str] | None = None, rows: slice | None = None
) -> pd.DataFrame:
    """Read a table written by `write_table` (all columns, or the named ones; all rows, or the
    ``rows`` slice, with a RangeIndex from 0)."""
    stored = table_columns(group)
    wanted = stored if columns is None else columns
    unknown = [c for c in wanted if c not in stored]
    if unknown:
        raise ValueError(f"table {group.name} has no column(s) {unknown}; it has {stored}")
    # copy=False: one block per column, as read. pandas would otherwise stack the columns of a
    # dtype into one 2-D block, a copy that took 1.0 of the 2.0 s a full abc ground truth
    # (7 M rows) costs to read, and doubled the memory while it ran.
    where = () if rows is None else rows
    return pd.DataFrame({c: group[c][where] for c in wanted}, copy=False)
