"""``.npz`` files with the same bytes for the same arrays, and tables stored in them.

`numpy.savez` stamps every member of its zip archive with the time of writing, so two runs that
compute the same arrays write different files. `save_npz` writes the same archive layout (one
``NAME.npy`` member per array, zip64, readable by `numpy.load`) with a fixed timestamp.
`write_table_npz` stores a DataFrame (a cell's tracks, a detection's clusters) that way, with its
column order in the member ``__columns__``; `read_table_npz` reads it back.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from typing import BinaryIO

import numpy as np
import pandas as pd

from stella_bench.data.schema import CLUSTER_KINDS
from stella_bench.errors import DataFileError

__all__ = ["TABLE_COLUMNS_KEY", "is_table_npz", "read_table_npz", "save_npz", "write_table_npz"]

#: The member naming a table's columns, in order: what tells our tables from other npz files.
TABLE_COLUMNS_KEY = "__columns__"

_FIXED_TIME = (1980, 1, 1, 0, 0, 0)  # the zip format's earliest date


def save_npz(file: BinaryIO, arrays: Mapping[str, np.ndarray], *, compress: bool = False) -> None:
    """Write ``arrays`` (name -> array, in this order) to the open binary ``file`` as ``.npz``."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(file, "w", compression=method, allowZip64=True) as archive:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_FIXED_TIME)
            info.compress_type = method
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)


def write_table_npz(path, table: pd.DataFrame) -> None:
    """A DataFrame of numeric, bool or ``kind`` (cluster kind) columns as ``.npz``, column order kept."""
    arrays: dict[str, np.ndarray] = {}
    for name in table.columns:
        column = table[name]
        if name == "kind":  # a cluster table's kind, as codes into CLUSTER_KINDS
            arrays["kind"] = np.asarray(pd.Categorical(column, categories=CLUSTER_KINDS).codes, np.int8)
        else:
            arrays[name] = column.to_numpy()
    arrays[TABLE_COLUMNS_KEY] = np.array(list(table.columns))
    with open(path, "wb") as f:
        save_npz(f, arrays)


def read_table_npz(path) -> pd.DataFrame:
    """A table written by `write_table_npz`, each column the array read from its member.

    ``copy=False``: pandas would otherwise copy same-dtype columns into one block, which for a
    detection's clusters (4.7 M rows, 230 MB) cost 0.3-0.55 s a read and held the table twice;
    a grid reads its detection's clusters once per cell."""
    try:
        with np.load(path, allow_pickle=False) as data:
            columns = [str(c) for c in data[TABLE_COLUMNS_KEY]]
            out = {}
            for name in columns:
                if name == "kind":
                    out[name] = pd.Categorical.from_codes(data["kind"], categories=CLUSTER_KINDS)
                else:
                    out[name] = data[name]
    except (KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise DataFileError(path, f"is not a table of stella-bench ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:  # numpy's refusal of a pickled (object) array among them
        raise DataFileError(path, f"cannot be read safely: {exc}") from None
    return pd.DataFrame(out, columns=columns, copy=False)


def is_table_npz(path) -> bool:
    """Whether ``path`` is a table of `write_table_npz` (False for other or unreadable npz files)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return TABLE_COLUMNS_KEY in data.files
    except (OSError, ValueError, EOFError):
        return False
