"""A stable argsort for non-negative integer keys: LSD radix sort, 16 bits per pass.

numpy's stable sort of int64 keys is a timsort (radix sort only up to 16-bit types); on the
generator's 5-10 M event keys with no long runs it took about a second per call, and a sequence
makes several. Radix passes take tens of milliseconds. A stable sort of given keys is one
permutation, so the result equals ``np.argsort(keys, kind="stable")`` element for element.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["counting_argsort", "stable_argsort", "stable_argsort_pair"]

_DIGIT_BITS = 8


def stable_argsort(keys: np.ndarray) -> np.ndarray:
    """Indices that sort ``keys`` (1-D, integers >= 0) stably: ``np.argsort(keys, kind="stable")``.

    Returns (N,) int64."""
    keys = np.ascontiguousarray(keys, np.int64)
    if len(keys) and keys.min() < 0:
        raise ValueError(f"keys must be >= 0; got a minimum of {keys.min()}")
    top = int(keys.max()) if len(keys) else 0
    n_passes = max(1, -(-top.bit_length() // _DIGIT_BITS))
    return _radix_argsort(keys, n_passes)


@njit(cache=True)
def _radix_argsort(keys, n_passes):  # pragma: no cover - numba
    n = len(keys)
    order = np.arange(n)
    current = keys.copy()
    next_order = np.empty(n, np.int64)
    next_keys = np.empty(n, np.int64)
    mask = (1 << _DIGIT_BITS) - 1
    start = np.empty(mask + 2, np.int64)
    for k in range(n_passes):
        shift = k * _DIGIT_BITS
        start[:] = 0
        for i in range(n):
            start[((current[i] >> shift) & mask) + 1] += 1
        for d in range(1, mask + 2):
            start[d] += start[d - 1]
        for i in range(n):  # in order: equal digits keep their order (stable)
            d = (current[i] >> shift) & mask
            j = start[d]
            start[d] = j + 1
            next_order[j] = order[i]
            next_keys[j] = current[i]
        order, next_order = next_order, order
        current, next_keys = next_keys, current
    return order


def counting_argsort(keys: np.ndarray, n_keys: int, *, return_starts: bool = False):
    """``np.argsort(keys, kind="stable")`` for integer keys in [0, n_keys) by one counting sort:
    O(N + n_keys), for small key ranges (track ids, grid cells).

    With ``return_starts``, also where each key's run begins in the sorted order: (n_keys + 1,)
    int64, ``np.searchsorted(keys[order], np.arange(n_keys + 1))``."""
    order, starts = _counting(_checked(keys, n_keys), int(n_keys))
    return (order, starts) if return_starts else order


def stable_argsort_pair(primary: np.ndarray, secondary: np.ndarray, n_primary: int) -> np.ndarray:
    """``np.argsort(primary * S + secondary, kind="stable")`` for any S > max(secondary), without
    forming the product: a counting sort by ``primary`` (integers in [0, n_primary)), then an
    insertion sort by ``secondary`` (integers) inside each bucket.

    Fast when each primary value holds few entries and the input is nearly in primary order, as
    events by microsecond are (the counting pass then writes almost sequentially)."""
    primary = _checked(primary, n_primary)
    return _counting_then_insertion(primary, np.ascontiguousarray(secondary, np.int64), int(n_primary))


def _checked(keys, n_keys):
    keys = np.ascontiguousarray(keys, np.int64)
    if len(keys) and (keys.min() < 0 or keys.max() >= n_keys):
        raise ValueError(f"keys must lie in [0, {n_keys}); got {keys.min()}..{keys.max()}")
    return keys


@njit(cache=True)
def _counting(keys, n_keys):  # pragma: no cover - numba
    """Stable counting sort: the order and each key's start in it (n_keys + 1,)."""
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
def _counting_then_insertion(primary, secondary, n_primary):  # pragma: no cover - numba
    order, start = _counting(primary, n_primary)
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
