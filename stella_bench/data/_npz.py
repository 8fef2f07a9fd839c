"""``.npz`` files with the same bytes for the same arrays.

`numpy.savez` stamps every member of its zip archive with the time of writing, so two runs that
compute the same arrays write different files. `save_npz` writes the same archive layout (one
``NAME.npy`` member per array, zip64, readable by `numpy.load`) with a fixed timestamp.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from typing import BinaryIO

import numpy as np

__all__ = ["save_npz"]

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
