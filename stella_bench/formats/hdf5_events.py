"""Event HDF5 files from other tools: DSEC-style (``events/x, y, t, p``, ``ms_to_idx``, ``t_offset``)
and Prophesee's (``/CD/events`` compound, ECF-compressed).

Our own sequence files use the DSEC layout (plus attributes), so DSEC readers open them and this
module opens DSEC's. DSEC compresses with Blosc, our sequence files with Zstandard: both are
decoded by ``hdf5plugin`` (a dependency). Prophesee's HDF5 needs the ECF filter (HDF5 filter id
36559), which no Python package provides: without it, the error names it.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (registers Blosc, Zstandard and others with HDF5)
import numpy as np

from stella_bench.errors import DataFileError
from stella_bench.formats._common import sensor_extent

__all__ = ["ECF_FILTER_ID", "hdf5_kind", "read_dsec", "read_prophesee_hdf5"]

ECF_FILTER_ID = 36559


def hdf5_kind(path: str | os.PathLike) -> str:
    """'dsec' (events/x, y, t, p; our sequence files too), 'prophesee' (/CD/events) or ''."""
    try:
        with h5py.File(path, "r") as f:
            if all(f"events/{c}" in f for c in "xytp"):
                return "dsec"
            if "CD/events" in f:
                return "prophesee"
    except OSError:  # not HDF5, or damaged: the caller's own reading says how
        return ""
    return ""


def read_dsec(path: str | os.PathLike, t0_us: int | None = None, t1_us: int | None = None):
    """(x, y, t us, p, width, height) of a DSEC-style file, t relative (``t_offset`` not added:
    it is returned in the metadata by the caller), the window [t0_us, t1_us) read through
    ``ms_to_idx`` where present. Width and height: the file's attributes, else max + 1."""
    path = Path(path)
    with h5py.File(path, "r") as f:
        events = f["events"]
        n = events["t"].shape[0]
        lo, hi = _index_range(f, events["t"], n, t0_us, t1_us)
        try:
            x, y, t, p = (events[c][lo:hi] for c in "xytp")
        except OSError as exc:
            raise DataFileError(
                path, f"cannot be decoded ({exc}); DSEC files are Blosc-compressed (hdf5plugin decodes Blosc)"
            ) from None
        attrs = dict(f.attrs)
        width = sensor_extent(x, attrs.get("width_px"), attrs.get("width"))
        height = sensor_extent(y, attrs.get("height_px"), attrs.get("height"))
        t_offset = int(f["t_offset"][()]) if "t_offset" in f else 0
    p = (np.asarray(p) > 0).astype(np.int8)
    return (
        np.asarray(x, np.uint16),
        np.asarray(y, np.uint16),
        np.asarray(t, np.int64),
        p,
        width,
        height,
        t_offset,
    )


def _index_range(f: h5py.File, t: h5py.Dataset, n: int, t0_us, t1_us) -> tuple[int, int]:
    """Rows with t0_us <= t < t1_us; ``ms_to_idx`` (first row with t >= k ms) narrows the search
    to one millisecond of rows per end, so only those are read."""
    index = f["ms_to_idx"][()] if "ms_to_idx" in f else None

    def first_at_or_after(value) -> int:
        if value is None:
            return n
        if index is not None and len(index):
            k = int(value) // 1000
            if k < 0:
                return 0
            if k >= len(index):
                start, stop = int(index[-1]), n
            else:
                start, stop = int(index[k]), (int(index[k + 1]) if k + 1 < len(index) else n)
            return start + int(np.searchsorted(t[start:stop], value, "left"))
        return int(np.searchsorted(t[()], value, "left"))

    lo = 0 if t0_us is None else first_at_or_after(t0_us)
    return lo, max(lo, first_at_or_after(t1_us))


def read_prophesee_hdf5(path: str | os.PathLike):
    """(x, y, t us, p, width, height) of a Prophesee HDF5 file, when its ECF filter is available."""
    path = Path(path)
    with h5py.File(path, "r") as f:
        dataset = f["CD/events"]
        try:
            events = dataset[()]
        except OSError as exc:
            plist = dataset.id.get_create_plist()
            filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
            raise DataFileError(
                path,
                f"is compressed with Prophesee's ECF filter (HDF5 filter id {ECF_FILTER_ID}), which no "
                "Python package provides: build OpenEB's hdf5_ecf plugin and point HDF5_PLUGIN_PATH at "
                f"it, or export the recording to RAW or DAT ({exc}; filter ids {filters})",
            ) from None
        width = sensor_extent(events["x"], f.attrs.get("width"))
        height = sensor_extent(events["y"], f.attrs.get("height"))
    return (
        events["x"].astype(np.uint16),
        events["y"].astype(np.uint16),
        events["t"].astype(np.int64),
        (events["p"] > 0).astype(np.int8),
        width,
        height,
    )
