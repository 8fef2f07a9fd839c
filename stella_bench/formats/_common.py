"""Small rules every reader shares: the time span selected, and a sensor size when a file says none."""

from __future__ import annotations

import numpy as np

__all__ = ["sensor_extent", "span_mask"]


def span_mask(t: np.ndarray, t0_us: int | None, t1_us: int | None) -> np.ndarray:
    """Mask of t0_us <= t < t1_us (None: that side open)."""
    keep = np.ones(len(t), bool)
    if t0_us is not None:
        keep &= t >= t0_us
    if t1_us is not None:
        keep &= t < t1_us
    return keep


def sensor_extent(coords: np.ndarray, *declared) -> int:
    """The first declared size that is given and positive, else the largest coordinate + 1 (px;
    1 for no events)."""
    for size in declared:
        if size is not None and int(size) > 0:
            return int(size)
    return int(np.max(coords)) + 1 if len(coords) else 1
