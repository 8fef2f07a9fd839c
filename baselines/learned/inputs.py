"""What a learned detector sees of one window: stacked pseudo-frames or an event tensor.

Both are ``n_bins`` planes over the window [t0, t0 + dt), each plane one bin of dt / n_bins:
- ``pseudo_frames``: the paper's pseudo-frame per bin, as 1 where at least one event fell and 0
  elsewhere (its 255 / 1 rescaled to 1 / 0);
- ``event_tensor``: RVT's representation, the event count per pixel and bin.

Pure numpy (no torch): the same arrays feed the shipped networks, a TorchScript or an ONNX model.
"""

from __future__ import annotations

import numpy as np

__all__ = ["REPRESENTATIONS", "bin_us", "planes"]

REPRESENTATIONS = ("pseudo_frames", "event_tensor")


def bin_us(dt_us: int, n_bins: int) -> int:
    """Bin width in us; ``dt_us`` must split into ``n_bins`` whole microseconds."""
    if n_bins < 1 or dt_us % n_bins:
        raise ValueError(f"n_bins must be >= 1 and divide the window of {dt_us} us; got n_bins={n_bins}")
    return dt_us // n_bins


def planes(
    x: np.ndarray,
    y: np.ndarray,
    t_us: np.ndarray,
    t0_us: int,
    dt_us: int,
    n_bins: int,
    width: int,
    height: int,
    representation: str,
) -> np.ndarray:
    """The window's input planes, float32 [n_bins, height, width].

    Parameters
    ----------
    x, y : (N,) ndarray of int
        Pixel of each event, 0 <= x < width, 0 <= y < height (events outside are dropped).
    t_us : (N,) ndarray of int
        Event times in us; only those in [t0_us, t0_us + dt_us) count.
    representation : {'pseudo_frames', 'event_tensor'}
    """
    if representation not in REPRESENTATIONS:
        raise ValueError(f"representation must be one of {REPRESENTATIONS}; got {representation!r}")
    width_us = bin_us(dt_us, n_bins)
    t = np.asarray(t_us, np.int64) - t0_us
    x, y = np.asarray(x, np.int64), np.asarray(y, np.int64)
    inside = (t >= 0) & (t < dt_us) & (x >= 0) & (x < width) & (y >= 0) & (y < height)
    flat = ((t[inside] // width_us) * height + y[inside]) * width + x[inside]
    counts = np.bincount(flat, minlength=n_bins * height * width).reshape(n_bins, height, width)
    if representation == "pseudo_frames":
        return (counts > 0).astype(np.float32)
    return counts.astype(np.float32)
