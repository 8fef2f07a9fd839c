"""Event representations for detectors: pseudo-frames and event tensors, for any time window.

Images are indexed [y, x] (row, column), pixel (i, j) at x = i, y = j.
"""

from __future__ import annotations

import numpy as np

from stella_bench.data.events import EventStream

__all__ = ["event_tensor", "pseudo_frame"]


def pseudo_frame(events: EventStream, t0_us: int | None = None, t1_us: int | None = None) -> np.ndarray:
    """The paper's pseudo-frame of the events in [t0_us, t1_us): uint8 [height, width], 255 where at
    least one event fell, 1 elsewhere."""
    window = events.window(t0_us, t1_us)
    frame = np.ones((events.height, events.width), np.uint8)
    frame[window.y, window.x] = 255
    return frame


def event_tensor(
    events: EventStream, t0_us: int, n_bins: int, bin_us: int, *, polarity: bool = False
) -> np.ndarray:
    """Event counts per pixel in ``n_bins`` consecutive bins of ``bin_us`` from ``t0_us``.

    Returns
    -------
    ndarray of uint32
        [n_bins, height, width], or [n_bins, 2, height, width] with ``polarity`` (index 0 OFF, 1 ON).
    """
    if n_bins < 1 or bin_us < 1:
        raise ValueError(f"n_bins and bin_us must be >= 1; got n_bins={n_bins}, bin_us={bin_us}")
    window = events.window(t0_us, t0_us + n_bins * bin_us)
    b = (window.t - t0_us) // bin_us
    planes = 2 if polarity else 1
    channel = window.p.astype(np.int64) if polarity else 0
    flat = ((b * planes + channel) * events.height + window.y) * events.width + window.x
    size = n_bins * planes * events.height * events.width
    counts = np.bincount(flat, minlength=size).astype(np.uint32)
    shape = (n_bins, 2, events.height, events.width) if polarity else (n_bins, events.height, events.width)
    return counts.reshape(shape)
