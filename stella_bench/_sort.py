"""Stable argsorts of small non-negative integer keys by counting sort, in numba: the generator's
track ids and grid cells, the baselines' cluster ids and a window's (region, cluster) pairs.

numpy's stable sort of int64 keys is a timsort (radix sort only up to 16-bit types): about a
second on the generator's millions of track ids or grid cells with no long runs, where one
counting pass over a small key range takes tens of milliseconds. A stable sort of given keys is
one permutation, so each result equals ``np.argsort(..., kind="stable")`` element for element.
(Keys from a wide range, such as the events' final (t, pixel) order, stay with numpy: they are
nearly sorted, which timsort exploits.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["counting_argsort", "counting_order", "pair_order", "stable_argsort_pair"]


def counting_argsort(keys: np.ndarray, n_keys: int, *, return_starts: bool = False):
    """``np.argsort(keys, kind="stable")`` for integer keys in [0, n_keys) by one counting sort:
    O(N + n_keys), for small key ranges (track ids, grid cells).

    With ``return_starts``, also where each key's run begins in the sorted order: (n_keys + 1,)
    int64, ``np.searchsorted(keys[order], np.arange(n_keys + 1))``."""
    order, starts = counting_order(_checked(keys, n_keys), int(n_keys))
    return (order, starts) if return_starts else order


def stable_argsort_pair(primary: np.ndarray, secondary: np.ndarray, n_primary: int) -> np.ndarray:
    """``np.argsort(primary * S + secondary, kind="stable")`` for any S > max(secondary), without
    forming the product: a counting sort by ``primary`` (integers in [0, n_primary)), then an
    insertion sort by ``secondary`` (integers) inside each bucket.

    Fast when each primary value holds few entries and the input is nearly in primary order, as
    events by microsecond are (the counting pass then writes almost sequentially)."""
    primary = _checked(primary, n_primary)
    return pair_order(primary, np.ascontiguousarray(secondary, np.int64), int(n_primary))


def _checked(keys, n_keys):
    keys = np.ascontiguousarray(keys, np.int64)
    if len(keys) and (keys.min() < 0 or keys.max() >= n_keys):
        raise ValueError(f"keys must lie in [0, {n_keys}); got {keys.min()}..{keys.max()}")
    return keys


@njit(cache=True)
def counting_order(keys, n_keys):  # pragma: no cover - numba
    """`counting_argsort` compiled, for compiled callers (int64 ``keys`` in [0, n_keys), not
    checked): the order and each key's start in it (n_keys + 1,)."""
    n = len(keys)
    start = np.zeros(n_keys + 1, np.int64)
    for i in range(n):
        start[keys[i] + 1] += 1
    for d in range(1, n_keys + 1):
        start[d] += start[d - 1]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        d = keys[i]
        order[fill[d]] = i
        fill[d] += 1
    return order, start


@njit(cache=True)
def pair_order(primary, secondary, n_primary):  # pragma: no cover - numba
    """`stable_argsort_pair` compiled, for compiled callers (int64 arrays, ``primary`` in [0,
    n_primary), not checked)."""
    order, start = counting_order(primary, n_primary)
    for d in range(n_primary):  # stable insertion sort of each bucket by the secondary key
        for j in range(start[d] + 1, start[d + 1]):
            item = order[j]
            key = secondary[item]
            m = j - 1
            while m >= start[d] and secondary[order[m]] > key:
                order[m + 1] = order[m]
                m -= 1
            order[m + 1] = item
    return order
