"""Conventional PTV on a high-speed camera's frames: trackpy's locate and link, as a pipeline.

The STELLA paper's reference is a frame camera with conventional PTV. This pipeline reads a
sequence's camera frames (`/camera/frames`, generated with ``--set camera=highspeed``), finds the
particles of each frame with trackpy's Crocker-Grier locator (bandpass, local maxima, integrated
brightness ``mass`` above ``minmass``, sub-pixel centroid), links them frame to frame within a
search range and keeps trajectories of at least ``min_frames`` frames. Each sample is stamped with
its frame's mid-exposure time; velocities are finite differences of the positions along each
trajectory (`finite_difference_velocity`: central inside, one-sided at the ends), since trackpy
gives none.

The search range is given as a speed, ``max_speed_px_s``, and turned into pixels per frame with
the camera's frame rate, so one setting serves 129 Hz and 700 Hz alike.

The defaults were chosen on the val split of ``abc-camera`` at both paper settings (2 sequences
each, ``benchmarks/choose_trackpy.py``: the best mean HOTA of a three-stage search over diameter,
minmass, memory, stub length and speed); no test split was looked at. Val HOTA at them: 0.831 at
700 Hz / 79.6 us, 0.825 at 129 Hz / 325 us. The speed matters most: at 1000 px/s the gate cut
the fastest abc particles (up to 1,370 px/s) into stubs (val HOTA 0.728 and 0.772). On another
data set (other speeds, seeding, optics or camera) choose them again.
"""

from __future__ import annotations

import contextlib
import importlib.util
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from stella_bench.data.schema import TRACK_COLUMNS, empty_table
from stella_bench.data.track_files import finite_difference_velocity
from stella_bench.plugins import Pipeline, SequenceInput, check_fields, param

__all__ = ["TrackpyParams", "TrackpyPipeline", "frame_rate_hz", "quiet_trackpy"]

INSTALL_PTV = "pip install 'stella-bench[ptv]'"
#: Frames handed to trackpy at a time: a full 2 s recording at 700 Hz is 2.6 GB of uint16, so the
#: pipeline never holds more than this many frames (about 120 MB at 1280 x 720).
BLOCK_FRAMES = 64


@dataclass(frozen=True)
class TrackpyParams:
    diameter_px: int = param(7, "px", "feature diameter trackpy looks for (odd)")
    minmass: float = param(100.0, "DN", "least integrated brightness of a feature after the bandpass")
    max_speed_px_s: float = param(2000.0, "px/s", "fastest particle linked: search range = this / frame rate")
    memory_frames: int = param(1, "frames", "frames a particle may go undetected and keep its trajectory")
    min_frames: int = param(5, "frames", "shortest trajectory kept (shorter ones are dropped as stubs)")

    def __post_init__(self) -> None:
        check_fields(self, positive=("max_speed_px_s",), non_negative=("minmass", "memory_frames"))
        check_fields(self, at_least_one=("min_frames",))
        if self.diameter_px < 3 or self.diameter_px % 2 == 0:
            raise ValueError(f"diameter_px must be an odd integer >= 3; got {self.diameter_px!r}")


class TrackpyPipeline(Pipeline):
    """trackpy (locate, link) on the camera frames: the conventional-PTV reference."""

    name = "trackpy"
    description = "frame-based PTV: trackpy locate + link on the camera frames (extra [ptv])"
    Params = TrackpyParams
    inputs: ClassVar[tuple[str, ...]] = ("camera",)

    @classmethod
    def unavailable_reason(cls) -> str | None:
        if importlib.util.find_spec("trackpy") is None:
            return f"needs trackpy (the 'ptv' extra), not installed; install it with: {INSTALL_PTV}"
        return None

    def features(self, sequence: SequenceInput) -> pd.DataFrame:
        """trackpy's features of every camera frame: x, y (px), mass (DN), frame (index).

        trackpy keeps a feature when its mass exceeds ``minmass`` after every other step, so the
        features at a higher minmass are exactly these with ``mass > minmass`` (what a sweep over
        minmass uses: ``benchmarks/choose_trackpy.py``)."""
        import trackpy

        p = self.params
        found = [pd.DataFrame({"x": [], "y": [], "mass": [], "frame": np.empty(0, np.int64)})]
        n = sequence.n_camera_frames
        for start in range(0, n, BLOCK_FRAMES):
            block = sequence.camera_frames(start, min(n, start + BLOCK_FRAMES)).astype(np.float64)
            for k, frame in enumerate(block):
                spots = trackpy.locate(frame, p.diameter_px, minmass=p.minmass)
                if len(spots):
                    found.append(spots[["x", "y", "mass"]].assign(frame=start + k))
        return pd.concat(found, ignore_index=True)

    def link(self, features: pd.DataFrame, t_us: np.ndarray, rate_hz: float) -> pd.DataFrame:
        """Tracks (`TRACK_COLUMNS`) from ``features`` (`features`' columns) of frames stamped
        ``t_us`` (mid-exposure, us) at ``rate_hz``."""
        import trackpy

        p = self.params
        features = features[features["mass"] > p.minmass]
        if features.empty:
            return empty_table(TRACK_COLUMNS)
        linked = trackpy.link(
            features.reset_index(drop=True), p.max_speed_px_s / rate_hz, memory=p.memory_frames
        )
        linked = trackpy.filter_stubs(linked, p.min_frames).reset_index(drop=True)
        if linked.empty:
            return empty_table(TRACK_COLUMNS)
        tracks = pd.DataFrame(
            {
                "track_id": linked["particle"].to_numpy(np.int64),
                "t": t_us[linked["frame"].to_numpy()] * 1e-6,
                "x": linked["x"].to_numpy(np.float64),
                "y": linked["y"].to_numpy(np.float64),
            }
        )
        return finite_difference_velocity(tracks)

    def _run(self, sequence: SequenceInput) -> pd.DataFrame:
        from stella_bench.errors import MissingExtraError

        reason = self.unavailable_reason()
        if reason:
            raise MissingExtraError(f"pipeline 'trackpy' {reason}")
        with quiet_trackpy():
            return self._track(sequence)

    def _track(self, sequence: SequenceInput) -> pd.DataFrame:
        return self.link(self.features(sequence), sequence.camera_t_us(), frame_rate_hz(sequence))


def frame_rate_hz(sequence: SequenceInput) -> float:
    """The camera's frame rate: as recorded, else from the median frame period."""
    rate_hz = float(sequence.camera_attrs.get("rate_hz") or 0.0)
    t_us = sequence.camera_t_us()
    if rate_hz <= 0:
        rate_hz = 1e6 / float(np.median(np.diff(t_us))) if len(t_us) > 1 else 1.0
    return rate_hz


@contextlib.contextmanager
def quiet_trackpy() -> Iterator[None]:
    """trackpy without its log lines and warnings: what it says is not the user's to act on ("no
    maxima survived" on a frame without particles, deprecations of the pandas API it calls)."""
    import trackpy

    trackpy.quiet()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module=r"trackpy(\.|$)")
        warnings.filterwarnings("ignore", "No maxima survived", UserWarning)
        yield
