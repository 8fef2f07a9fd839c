"""Training samples for the learned detectors: clips of consecutive windows cut from a data set's
sequences, cropped at random, with their targets (`targets`). Pure numpy.

A *pool* holds, per sequence, the events of a few clips (not the whole recording: an abc sequence
has 15-20 M events) and the visible ground truth at each window's centre. A *sample* is a clip of
the pool in a square crop: input planes [L, n_bins, c, c] and targets for each of its L windows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stella_bench.data.dataset import Dataset

from .inputs import planes
from .targets import heatmap_targets, positions_at

__all__ = ["Batch", "ClipPool", "build_pool", "make_batch"]

#: Particles this far outside a crop still shape the heatmap at its edge, px.
_MARGIN_PX = 4.0


@dataclass
class ClipPool:
    """Clips of L windows of dt_us: their events (t relative to the clip's start) and the visible
    particles at each window's centre."""

    width: int
    height: int
    dt_us: int
    clip_windows: int
    events: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    truth: list[list[np.ndarray]] = field(default_factory=list)
    origin: list[tuple[str, int]] = field(default_factory=list)  # (sequence, first window)

    def __len__(self) -> int:
        return len(self.events)


def build_pool(
    dataset: Dataset,
    names: list[str],
    *,
    dt_us: int,
    clip_windows: int,
    clips_per_sequence: int,
    on_only: bool,
    rng: np.random.Generator,
    progress=None,
) -> ClipPool:
    """Draw ``clips_per_sequence`` clips from each sequence (distinct, in time order) into a pool."""
    pool: ClipPool | None = None
    for name in names:
        with dataset.open(name) as seq:
            events = seq.events()
            truth = seq.ground_truth(["track_id", "t", "x", "y", "visible"])
        if truth is None:
            raise ValueError(f"sequence {name!r} has no ground truth to train on")
        if on_only:
            events = events.on()
        if pool is None:
            pool = ClipPool(events.width, events.height, dt_us, clip_windows)
        elif (events.width, events.height) != (pool.width, pool.height):
            raise ValueError(
                f"sequence {name!r} is {events.width} x {events.height} px; the others "
                f"{pool.width} x {pool.height} px"
            )
        n_windows = int(events.t[-1]) // dt_us if len(events) else 0
        starts = np.arange(1, n_windows - clip_windows)  # skip the first window: the pixels start up
        if len(starts) == 0:
            raise ValueError(f"sequence {name!r} is too short for clips of {clip_windows} windows")
        starts = np.sort(rng.choice(starts, size=min(clips_per_sequence, len(starts)), replace=False))
        centres = (starts[:, None] + np.arange(clip_windows) + 0.5) * dt_us * 1e-6
        at = positions_at(truth, centres.ravel())
        for i, k in enumerate(starts):
            t0 = int(k) * dt_us
            lo, hi = np.searchsorted(events.t, [t0, t0 + clip_windows * dt_us])
            pool.events.append(
                (
                    np.asarray(events.x[lo:hi], np.uint16),
                    np.asarray(events.y[lo:hi], np.uint16),
                    (events.t[lo:hi] - t0).astype(np.int32),
                )
            )
            pool.truth.append(at[i * clip_windows : (i + 1) * clip_windows])
            pool.origin.append((name, int(k)))
        if progress is not None:
            progress(name)
    assert pool is not None
    return pool


@dataclass
class Batch:
    """Inputs float32 [B, L, n_bins, c, c]; heat and mask [B, L, c', c']; offsets [B, L, 2, c', c']."""

    inputs: np.ndarray
    heat: np.ndarray
    offsets: np.ndarray
    mask: np.ndarray


def make_batch(
    pool: ClipPool,
    clips: np.ndarray,
    rng: np.random.Generator,
    *,
    crop_px: int,
    n_bins: int,
    representation: str,
    stride: int,
    sigma_cells: float,
) -> Batch:
    """The samples of ``clips`` (pool indices), each in a crop drawn from ``rng`` (its corner on the
    output grid, so that cells align with the full sensor's)."""
    c, L = crop_px, pool.clip_windows
    cc = -(-c // stride)
    inputs = np.zeros((len(clips), L, n_bins, c, c), np.float32)
    heat = np.zeros((len(clips), L, cc, cc), np.float32)
    offsets = np.zeros((len(clips), L, 2, cc, cc), np.float32)
    mask = np.zeros((len(clips), L, cc, cc), np.float32)
    for b, clip in enumerate(clips):
        x0 = stride * int(rng.integers(0, (pool.width - c) // stride + 1))
        y0 = stride * int(rng.integers(0, (pool.height - c) // stride + 1))
        ex, ey, et = pool.events[clip]
        x, y = ex.astype(np.int64) - x0, ey.astype(np.int64) - y0
        for w in range(L):
            inputs[b, w] = planes(x, y, et, w * pool.dt_us, pool.dt_us, n_bins, c, c, representation)
            p = pool.truth[clip][w] - (x0, y0)
            near = np.all((p > -_MARGIN_PX) & (p < c + _MARGIN_PX), axis=1)
            heat[b, w], offsets[b, w], mask[b, w] = heatmap_targets(p[near], c, c, stride, sigma_cells)
    return Batch(inputs, heat, offsets, mask)
