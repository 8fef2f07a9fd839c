"""Irradiance of the scene on the sensor: sums of pixel-integrated Gaussian spots over a background.

Only pixels within 4 sigma of a spot centre receive light (each spot's box is ceil(4 sigma) px
around its nearest pixel); overlapping spots add. `SparseCanvas` keeps an irradiance image up to
date only where spots were or are; `render_frame` gives a dense 8-bit frame (saturating at 255).
"""

from __future__ import annotations

import numpy as np

from .optics import spot_profile

__all__ = ["SparseCanvas", "render_frame"]

_SUPPORT_SIGMAS = 4.0


def _spot_values(x, y, sigma, peak, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Row-major pixel index (y * width + x) and added irradiance (DN) of every (spot, pixel) pair
    inside the sensor; a pixel lit by several spots appears once per spot.

    x, y: (N,) spot centres in px; sigma: (N,) Gaussian std in px; peak: (N,) peak irradiance in DN.
    """
    if len(x) == 0:
        return np.empty(0, np.int64), np.empty(0)
    radius = int(np.ceil(_SUPPORT_SIGMAS * float(sigma.max())))
    offsets = np.arange(-radius, radius + 1)
    cx, cy = np.rint(x).astype(np.int64), np.rint(y).astype(np.int64)
    ix, iy = cx[:, None] + offsets, cy[:, None] + offsets  # (N, K)
    px = spot_profile(ix - x[:, None], sigma[:, None])
    py = spot_profile(iy - y[:, None], sigma[:, None])
    amp = peak * 2 * np.pi * sigma**2
    values = amp[:, None, None] * py[:, :, None] * px[:, None, :]  # (N, Ky, Kx)
    inside = ((iy >= 0) & (iy < height))[:, :, None] & ((ix >= 0) & (ix < width))[:, None, :]
    flat = (iy[:, :, None] * width + ix[:, None, :])[inside]
    return flat, values[inside]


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
        self.irradiance[self._lit] = self.background
        flat, values = _spot_values(x, y, sigma, peak, self.width, self.height)
        np.add.at(self.irradiance, flat, values)  # overlapping spots add
        touched = np.concatenate([self._lit, flat])
        self._lit = flat
        return touched


def render_frame(x, y, sigma, peak, width: int, height: int, background: float) -> np.ndarray:
    """An 8-bit frame [height, width]: background plus the spots, rounded and clipped to 0 .. 255."""
    canvas = SparseCanvas(width, height, background)
    canvas.paint(x, y, sigma, peak)
    frame = canvas.irradiance
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8).reshape(height, width)
