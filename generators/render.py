"""Irradiance of the scene on the sensor: sums of pixel-integrated Gaussian spots over a background.

Only pixels within 4 sigma of a spot centre receive light (each spot's box is ceil(4 sigma) px
around its nearest pixel); overlapping spots add. `SparseCanvas` keeps an irradiance image up to
date only where spots were or are; `render_frame` gives a dense 8-bit frame (saturating at 255).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .optics import spot_profile

__all__ = ["SparseCanvas", "quantise", "render_frame"]

_SUPPORT_SIGMAS = 4.0


def _spot_boxes(x, y, sigma, peak):
    """Each spot's box of pixels and its separable profile.

    x, y: (N,) spot centres in px; sigma: (N,) Gaussian std in px; peak: (N,) peak irradiance in
    DN. Returns the box centres cx, cy (N,) int64, the half width ``radius`` px (one for all),
    the profiles px, py (N, 2 radius + 1) along x and y, and amp (N,) = peak 2 pi sigma^2: pixel
    (cx + i - radius, cy + j - radius) receives amp py[j] px[i] DN."""
    radius = int(np.ceil(_SUPPORT_SIGMAS * float(sigma.max())))
    offsets = np.arange(-radius, radius + 1)
    cx, cy = np.rint(x).astype(np.int64), np.rint(y).astype(np.int64)
    px = spot_profile(cx[:, None] + offsets - x[:, None], sigma[:, None])
    py = spot_profile(cy[:, None] + offsets - y[:, None], sigma[:, None])
    return cx, cy, radius, px, py, peak * 2 * np.pi * sigma**2


@njit(cache=True)
def _paint(irradiance, lit, background, cx, cy, radius, px, py, amp, width, height):  # pragma: no cover
    """Reset pixels ``lit`` to ``background``, add every spot's box (`_spot_boxes`) inside the
    sensor, and return the pixels lit now (row-major index, once per spot and pixel).

    Numba because a frame of ~350 spots adds ~100 000 values: numpy's outer products, masks and
    ``add.at`` cost 2 ms a frame. Spots are added in order, each row by row, as ``np.add.at``
    over the flattened (spot, row, column) array would: overlapping spots sum in the same order,
    so the irradiance is the same to the bit."""
    for j in range(len(lit)):
        irradiance[lit[j]] = background
    n_side = 2 * radius + 1
    out = np.empty(len(cx) * n_side * n_side, np.int64)
    n = 0
    for s in range(len(cx)):
        for a in range(n_side):
            iy = cy[s] + a - radius
            if iy < 0 or iy >= height:
                continue
            row = amp[s] * py[s, a]
            for b in range(n_side):
                ix = cx[s] + b - radius
                if ix < 0 or ix >= width:
                    continue
                flat = iy * width + ix
                irradiance[flat] += row * px[s, b]
                out[n] = flat
                n += 1
    return out[:n].copy()


class SparseCanvas:
    """A dense irradiance image that is updated only where spots were or are (the scene is sparse).

    `paint` replaces the spots of the previous call by new ones and returns the pixels touched by
    either (with repeats), whose irradiance changed or may have.
    """

    def __init__(self, width: int, height: int, background: float) -> None:
        self.width, self.height, self.background = width, height, float(background)
        self.irradiance = np.full(width * height, self.background)
        self._lit = np.empty(0, np.int64)

    def paint(self, x, y, sigma, peak) -> np.ndarray:
        """Replace the spots (x, y, sigma in px, peak in DN; (N,) each) and return the touched
        pixels (row-major indices, with repeats)."""
        previous = self._lit
        if len(x) == 0:
            self.irradiance[previous] = self.background
            self._lit = np.empty(0, np.int64)
            return previous
        cx, cy, radius, px, py, amp = _spot_boxes(
            *(np.asarray(a, np.float64) for a in np.broadcast_arrays(x, y, sigma, peak))
        )
        self._lit = _paint(
            self.irradiance, previous, self.background, cx, cy, radius, px, py, amp, self.width, self.height
        )
        return np.concatenate([previous, self._lit])


def render_frame(x, y, sigma, peak, width: int, height: int, background: float) -> np.ndarray:
    """An 8-bit frame [height, width]: background plus the spots, rounded and clipped to 0 .. 255."""
    canvas = SparseCanvas(width, height, background)
    canvas.paint(x, y, sigma, peak)
    return quantise(canvas.irradiance).reshape(height, width)


def quantise(irradiance: np.ndarray) -> np.ndarray:
    """8-bit pixel values of irradiances (DN): rounded half to even, clipped to 0 .. 255."""
    return np.clip(np.rint(irradiance), 0, 255).astype(np.uint8)
