"""What a learned detector sees of one window: stacked pseudo-frames or an event tensor.

Both are ``n_bins`` planes over the window [t0, t0 + dt), each plane one bin of dt / n_bins:
- ``pseudo_frames``: the paper's pseudo-frame per bin, as 1 where at least one event fell and 0
  elsewhere (its 255 / 1 rescaled to 1 / 0);
- ``event_tensor``: RVT's representation, the event count per pixel and bin.

Pure numpy (no torch): the same arrays feed the shipped networks, a TorchScript or an ONNX model.
`FoldedPlanes` builds the shipped networks' own input, the same planes already folded into cells
(`networks.FoldedNet`), touching only the entries a window's events fill.
"""

from __future__ import annotations

import numpy as np

__all__ = ["REPRESENTATIONS", "FoldedPlanes", "bin_us", "planes"]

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
    _check_representation(representation)
    width_us = bin_us(dt_us, n_bins)
    t = np.asarray(t_us, np.int64) - t0_us
    x, y = np.asarray(x, np.int64), np.asarray(y, np.int64)
    inside = (t >= 0) & (t < dt_us) & (x >= 0) & (x < width) & (y >= 0) & (y < height)
    flat = ((t[inside] // width_us) * height + y[inside]) * width + x[inside]
    counts = np.bincount(flat, minlength=n_bins * height * width).reshape(n_bins, height, width)
    if representation == "pseudo_frames":
        return (counts > 0).astype(np.float32)
    return counts.astype(np.float32)


class FoldedPlanes:
    """`planes` folded into cells, as a network's ``PixelUnshuffle(stride)`` of them (zero-padded
    on the bottom and right to whole cells) would give, and with ``log_input`` log(1 + value).

    The array is [n_bins * stride**2, ceil(height / stride), ceil(width / stride)], float32;
    channel ``(b * stride + i) * stride + j`` of cell (r, c) is pixel (x = stride c + j,
    y = stride r + i) of bin b. One array serves every window: `fill` clears the entries the
    previous window set and writes only those its events fill, instead of building (and, at
    1280 x 720 px with 5 bins, transposing and taking the logarithm of) 4.6 M mostly empty values
    per window.
    """

    def __init__(
        self,
        dt_us: int,
        n_bins: int,
        width: int,
        height: int,
        stride: int,
        representation: str,
        log_input: bool = False,
    ) -> None:
        _check_representation(representation)
        if stride < 1:
            raise ValueError(f"stride must be >= 1; got {stride!r}")
        self.dt_us, self.bin_us, self.n_bins = dt_us, bin_us(dt_us, n_bins), n_bins
        self.width, self.height, self.stride = width, height, stride
        self.counts = representation == "event_tensor"
        self.log_input = log_input
        self.channels = n_bins * stride * stride
        self.cells = (-(-height // stride), -(-width // stride))
        self._array: np.ndarray | None = None  # made by the first `fill` (`entries` needs none)
        self._filled = np.empty(0, np.int64)

    @property
    def array(self) -> np.ndarray:
        """The folded planes, float32 [channels, rows, columns] (zero until `fill`)."""
        if self._array is None:
            self._array = np.zeros((self.channels, *self.cells), np.float32)
        return self._array

    def entries(
        self, x: np.ndarray, y: np.ndarray, t_us: np.ndarray, t0_us: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """The window [t0_us, t0_us + dt_us)'s entries that are not zero: their flat indices into
        `array` (ascending, int64) and their values (float32). Arguments as `planes`'."""
        s = self.stride
        t = np.asarray(t_us, np.int64) - t0_us
        x, y = np.asarray(x, np.int64), np.asarray(y, np.int64)
        inside = (t >= 0) & (t < self.dt_us) & (x >= 0) & (x < self.width) & (y >= 0) & (y < self.height)
        x, y, t = x[inside], y[inside], t[inside]
        channel = ((t // self.bin_us) * s + y % s) * s + x % s
        rows, cols = self.cells
        flat, n = np.unique((channel * rows + y // s) * cols + x // s, return_counts=True)
        value = n.astype(np.float32) if self.counts else np.ones(len(flat), np.float32)
        return flat, np.log1p(value) if self.log_input else value

    def fill(self, x: np.ndarray, y: np.ndarray, t_us: np.ndarray, t0_us: int) -> np.ndarray:
        """The window [t0_us, t0_us + dt_us)'s folded planes (the shared array, overwritten by the
        next call). Arguments as `planes`'."""
        flat = self.array.reshape(-1)
        flat[self._filled] = 0.0
        cells, value = self.entries(x, y, t_us, t0_us)
        flat[cells] = value
        self._filled = cells
        return self.array


def _check_representation(representation: str) -> None:
    if representation not in REPRESENTATIONS:
        raise ValueError(f"representation must be one of {REPRESENTATIONS}; got {representation!r}")
