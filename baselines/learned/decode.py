"""From a network's output to detections: the heatmap's local maxima above a threshold, each
moved by its predicted sub-pixel offset. No cap on the number of detections.

The peaks are those of scipy's ``maximum_filter`` (3 x 3) and ``label`` (8-connected plateaus, the
first cell of each in raster order; `peak_cells_reference`), found by a compiled pass over the
cells above the threshold only (`peak_cells`): at 1280 x 720 px the two whole-map filters took
4 ms of a window for the few hundred cells that pass (tests hold the two to the same cells).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.ndimage import label, maximum_filter

from .targets import cell_centres

__all__ = ["decode_heatmap", "peak_cells", "peak_cells_reference"]


def peak_cells_reference(score: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) of each peak: a cell of at least ``threshold`` that no 3 x 3 neighbour
    exceeds, one per 8-connected plateau of such cells (its first in raster order), in raster
    order. With scipy's whole-map filters; `peak_cells` is the fast path."""
    peak = (score >= threshold) & (score == maximum_filter(score, size=3, mode="constant", cval=-1.0))
    labels, n = label(peak, structure=np.ones((3, 3), bool))
    flat = np.flatnonzero(labels.ravel())
    _, first = np.unique(labels.ravel()[flat], return_index=True)
    if not n:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    j, i = np.unravel_index(flat[first], score.shape)
    return j.astype(np.int64), i.astype(np.int64)


def peak_cells(score: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """`peak_cells_reference`'s cells, visiting only the cells of at least ``threshold``."""
    score = np.ascontiguousarray(score, np.float32)
    return _peak_cells(score, np.float32(threshold))


@numba.njit(cache=True)
def _find(parent, a):  # pragma: no cover - numba
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@numba.njit(cache=True)
def _peak_cells(score, threshold):  # pragma: no cover - numba
    rows, cols = score.shape
    # The cells no neighbour exceeds, in raster order (outside the map counts as -1, below any
    # score that passes a positive threshold: maximum_filter's cval).
    n_above = 0
    for j in range(rows):
        for i in range(cols):
            if score[j, i] >= threshold:
                n_above += 1
    pj = np.empty(n_above, np.int64)
    pi = np.empty(n_above, np.int64)
    n = 0
    for j in range(rows):
        for i in range(cols):
            s = score[j, i]
            if s < threshold:
                continue
            top = True
            for dj in range(-1, 2):
                for di in range(-1, 2):
                    y, x = j + dj, i + di
                    if 0 <= y < rows and 0 <= x < cols and score[y, x] > s:
                        top = False
            if top:
                pj[n], pi[n] = j, i
                n += 1
    # Plateaus: peaks that touch (8-connected) are one, kept at their first cell in raster order.
    parent = np.arange(n)
    for a in range(n):
        for b in range(a + 1, n):
            if pj[b] > pj[a] + 1:
                break  # raster order: no later peak touches a
            if abs(pi[b] - pi[a]) <= 1:
                ra, rb = _find(parent, a), _find(parent, b)
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
    keep = np.empty(n, np.bool_)
    for a in range(n):
        keep[a] = _find(parent, a) == a
    return pj[:n][keep], pi[:n][keep]


def decode_heatmap(
    score: np.ndarray, offsets: np.ndarray, stride: int, threshold: float, width: int, height: int
) -> np.ndarray:
    """Detections (x, y, score) from a score map and its offsets.

    Parameters
    ----------
    score : [H', W'] ndarray
        Particle-centre score per cell, 0..1.
    offsets : [2, H', W'] ndarray
        (dx, dy) from each cell's centre to the particle, px.
    stride : int
        Pixels per cell.
    threshold : float
        A peak must score at least this.
    width, height : int
        The sensor, px: detections outside [-0.5, width - 0.5) x [-0.5, height - 0.5) are dropped.

    Returns
    -------
    (N, 3) ndarray of float
        x, y in px and the score, in row-major order of the peak cells.
    """
    score = np.asarray(score, np.float32)
    # A plateau (a saturated sigmoid gives equal neighbours) is one peak: its first cell.
    j, i = peak_cells(score, threshold)
    x = cell_centres(score.shape[1], stride)[i] + offsets[0, j, i]
    y = cell_centres(score.shape[0], stride)[j] + offsets[1, j, i]
    inside = (x >= -0.5) & (x < width - 0.5) & (y >= -0.5) & (y < height - 0.5)
    return np.column_stack([x, y, score[j, i]])[inside].astype(float)
