"""From a network's output to detections: the heatmap's local maxima above a threshold, each
moved by its predicted sub-pixel offset. No cap on the number of detections."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import label, maximum_filter

from .targets import cell_centres

__all__ = ["decode_heatmap"]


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
    peak = (score >= threshold) & (score == maximum_filter(score, size=3, mode="constant", cval=-1.0))
    # A plateau (a saturated sigmoid gives equal neighbours) is one peak: its first cell.
    labels, n = label(peak, structure=np.ones((3, 3), bool))
    flat = np.flatnonzero(labels.ravel())
    _, first = np.unique(labels.ravel()[flat], return_index=True)
    j, i = np.unravel_index(flat[first], score.shape) if n else (np.empty(0, int), np.empty(0, int))
    x = cell_centres(score.shape[1], stride)[i] + offsets[0, j, i]
    y = cell_centres(score.shape[0], stride)[j] + offsets[1, j, i]
    inside = (x >= -0.5) & (x < width - 0.5) & (y >= -0.5) & (y < height - 0.5)
    return np.column_stack([x, y, score[j, i]])[inside].astype(float)
