"""Training targets: where the visible particles are at a window's centre, as a CenterNet-style
heatmap and sub-pixel offsets on the network's output grid.

The output grid has a stride s: cell (i, j) covers pixels s i .. s i + s - 1 in x (and likewise
in y), so its centre lies at x = s i + (s - 1) / 2 (pixel centres at integers, docs/guide/conventions.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

__all__ = ["cell_centres", "heatmap_targets", "positions_at"]

#: Cells within this distance (in cells) of a particle learn its offset, so that a peak one cell
#: off still lands on the particle.
OFFSET_RADIUS_CELLS = 1.5


def cell_centres(n: int, stride: int) -> np.ndarray:
    """Pixel coordinate of the centre of cells 0 .. n-1 along one axis, px."""
    return stride * np.arange(n) + (stride - 1) / 2


def positions_at(truth: pd.DataFrame, t_s: np.ndarray) -> list[np.ndarray]:
    """The visible particles' (x, y) at each time, by linear interpolation of their tracks.

    Parameters
    ----------
    truth : DataFrame
        Ground truth with ``track_id``, ``t`` (s), ``x``, ``y`` (px) and ``visible``.
    t_s : (K,) ndarray
        Times, s.

    Returns
    -------
    list of K (N_k, 2) ndarrays, px
        A particle counts at time t where its track spans t and its samples on both sides of t
        are visible.
    """
    t_s = np.asarray(t_s, float)
    xs = [[] for _ in t_s]
    truth = truth.sort_values(["track_id", "t"], kind="stable")
    for _, track in truth.groupby("track_id", sort=False):
        tt = track["t"].to_numpy(float)
        inside = (t_s >= tt[0]) & (t_s <= tt[-1])
        if not inside.any():
            continue
        at = t_s[inside]
        hi = np.clip(np.searchsorted(tt, at), 0, len(tt) - 1)
        lo = np.clip(hi - 1, 0, len(tt) - 1)
        vis = track["visible"].to_numpy(bool)
        ok = vis[lo] & vis[hi]
        x = np.interp(at, tt, track["x"].to_numpy(float))
        y = np.interp(at, tt, track["y"].to_numpy(float))
        for k, xi, yi in zip(np.flatnonzero(inside)[ok], x[ok], y[ok], strict=True):
            xs[k].append((xi, yi))
    return [np.asarray(p, float).reshape(-1, 2) for p in xs]


def heatmap_targets(
    points: np.ndarray, height: int, width: int, stride: int, sigma_cells: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heatmap, offsets and offset mask for particles at ``points`` on an image of height x width px.

    Parameters
    ----------
    points : (N, 2) ndarray
        Particle (x, y) in px, in the image's own coordinates (points just outside still shape
        the heatmap's edge).
    stride : int
        Pixels per output cell.
    sigma_cells : float
        Standard deviation of the Gaussian bump around each particle, in cells.

    Returns
    -------
    heat : float32 [H', W']
        exp(-d^2 / 2 sigma^2) of the distance d (cells) to the nearest particle; exactly 1 at the
        cell holding a particle, the positives of the focal loss.
    offsets : float32 [2, H', W']
        Particle position minus cell centre (dx, dy), px, where ``mask`` is set.
    mask : float32 [H', W']
        1 for cells within `OFFSET_RADIUS_CELLS` of their nearest particle.
    """
    hc, wc = -(-height // stride), -(-width // stride)
    heat = np.zeros((hc, wc), np.float32)
    offsets = np.zeros((2, hc, wc), np.float32)
    mask = np.zeros((hc, wc), np.float32)
    points = np.asarray(points, float).reshape(-1, 2)
    if len(points) == 0:
        return heat, offsets, mask
    cx, cy = np.meshgrid(cell_centres(wc, stride), cell_centres(hc, stride))
    d, nearest = cKDTree(points / stride).query(np.column_stack([cx.ravel(), cy.ravel()]) / stride)
    d, nearest = d.reshape(hc, wc), nearest.reshape(hc, wc)
    heat[:] = np.exp(-0.5 * (d / sigma_cells) ** 2)
    i = np.floor((points[:, 0] + 0.5) / stride).astype(np.int64)
    j = np.floor((points[:, 1] + 0.5) / stride).astype(np.int64)
    inside = (i >= 0) & (i < wc) & (j >= 0) & (j < hc)
    heat[j[inside], i[inside]] = 1.0
    near = d <= OFFSET_RADIUS_CELLS
    mask[near] = 1.0
    offsets[0][near] = (points[nearest, 0] - cx)[near]
    offsets[1][near] = (points[nearest, 1] - cy)[near]
    return heat, offsets, mask
