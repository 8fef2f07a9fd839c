"""Medians by group without a Python loop per group: the positions of a window's clusters, of a
cluster's rows at its first and last windows (`stella_bench.baselines.scheme`)."""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["group_median", "median_by_group"]


def group_median(group: np.ndarray, values: np.ndarray, n_groups: int) -> np.ndarray:
    """Median of ``values`` within each group 0 .. n_groups-1 (numpy's median: the mean of the two
    middle values for an even count; NaN for an empty group), without a Python loop per group."""
    group = np.asarray(group, np.int64)
    values = np.asarray(values)
    if values.dtype.kind in "iu" and (len(values) == 0 or (values.min() >= 0 and values.max() < 2**31)):
        # Pixel coordinates: one sort of (group, value) packed in an int64, several times faster
        # than lexsort.
        key = np.sort((group << 32) | values.astype(np.int64))
        g, v = key >> 32, (key & 0xFFFFFFFF).astype(float)
    else:
        order = np.lexsort((values, group))
        g, v = group[order], values[order].astype(float)
    start = np.searchsorted(g, np.arange(n_groups))
    count = np.bincount(g, minlength=n_groups)
    out = np.full(n_groups, np.nan)
    has = count > 0
    lo = start[has] + (count[has] - 1) // 2
    hi = start[has] + count[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


@numba.njit(cache=True)
def median_by_group(group, values, n):
    """`group_median` compiled, for non-negative integer ``values`` (pixel coordinates) and rows
    of ``group`` -1 left out: the median of each group 0 .. n-1 (NaN for an empty one)."""
    keys = np.empty(len(group), np.int64)
    m = 0
    for i in range(len(group)):
        if group[i] >= 0:
            keys[m] = (np.int64(group[i]) << 32) | np.int64(values[i])
            m += 1
    keys = np.sort(keys[:m])
    out = np.full(n, np.nan)
    start = 0
    while start < m:
        g = keys[start] >> 32
        stop = start
        while stop < m and keys[stop] >> 32 == g:
            stop += 1
        lo, hi = start + (stop - start - 1) // 2, start + (stop - start) // 2
        out[g] = 0.5 * (float(keys[lo] & 0xFFFFFFFF) + float(keys[hi] & 0xFFFFFFFF))
        start = stop
    return out
