"""Pictures of a sequence: its events, ground truth and predicted tracks over a time span.

What a researcher looks at before trusting a number: does the detector sit on the particles, do
the tracks follow them? `event_image` is the pseudo-frame (ON events red, OFF blue, brighter
where a pixel fired more often); `draw_span` puts the ground truth (white) and the predicted
tracks (green) over it as one figure; `write_picture` saves that as PNG and `write_movie` a
window-by-window MP4 (OpenCV) in which each particle's recent path trails it. Positions are pixel
centres (x right, y down, as the sensor's rows), so a track drawn at (x, y) lies on the pixel
that its events fired.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
import pandas as pd

from stella_bench.data._atomic import atomic_path
from stella_bench.data.events import EventStream

__all__ = ["GT_COLOUR", "TRACK_COLOUR", "draw_span", "event_image", "write_movie", "write_picture"]

#: RGB in 0..1: ground truth white, predicted tracks green, ON events red, OFF events blue.
GT_COLOUR = (1.0, 1.0, 1.0)
TRACK_COLOUR = (0.2, 1.0, 0.2)
ON_COLOUR = np.array([1.0, 0.25, 0.2])
OFF_COLOUR = np.array([0.25, 0.5, 1.0])


def event_image(events: EventStream, width: int, height: int) -> np.ndarray:
    """The pseudo-frame of ``events``: (height, width, 3) float RGB in 0..1.

    A pixel's colour mixes ON red and OFF blue by its counts; its brightness grows with its
    count, saturating at the 99th percentile of the pixels that fired (so one busy pixel does not
    darken the rest). Pixels without events are black.
    """
    on = np.zeros(height * width)
    off = np.zeros(height * width)
    pix = events.y.astype(np.int64) * width + events.x
    np.add.at(on, pix[events.p == 1], 1.0)
    np.add.at(off, pix[events.p == 0], 1.0)
    total = on + off
    fired = total > 0
    image = np.zeros((height * width, 3))
    if fired.any():
        level = np.clip(total / max(np.percentile(total[fired], 99), 1.0), 0.0, 1.0)
        share = np.where(fired, on / np.maximum(total, 1.0), 0.0)
        mix = share[:, None] * ON_COLOUR + (1 - share[:, None]) * OFF_COLOUR
        image = np.where(fired[:, None], mix * (0.35 + 0.65 * level[:, None]), 0.0)
    return image.reshape(height, width, 3)


def _in_span(tracks: pd.DataFrame | None, t0_s: float, t1_s: float) -> pd.DataFrame:
    if tracks is None or tracks.empty:
        return pd.DataFrame(columns=["track_id", "t", "x", "y"])
    keep = (tracks["t"] >= t0_s) & (tracks["t"] < t1_s)
    if "visible" in tracks:  # ground truth: only the instants that count
        keep &= tracks["visible"].astype(bool)
    return tracks.loc[keep].sort_values(["track_id", "t"], kind="stable")


def draw_span(
    events: EventStream,
    ground_truth: pd.DataFrame | None,
    tracks: pd.DataFrame | None,
    *,
    t0_s: float,
    t1_s: float,
    title: str = "",
    tracks_label: str = "predicted",
):
    """One figure of the span [t0_s, t1_s): the events' pseudo-frame, every ground-truth track
    (visible samples, white) and every predicted track (green), each ending in a marker.

    ``events`` are those of the span. Returns the matplotlib Figure (Agg; the caller saves it).
    """
    from matplotlib.figure import Figure

    width, height = events.width, events.height
    scale = max(1.0, 960.0 / width)  # small sensors are drawn larger
    fig = Figure(figsize=(width * scale / 100 + 0.4, height * scale / 100 + 0.8), dpi=100)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.96 * height * scale / (height * scale + 60)))
    ax.imshow(event_image(events, width, height), interpolation="nearest", origin="upper")
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])
    for table, colour, label, marker in (
        (_in_span(ground_truth, t0_s, t1_s), GT_COLOUR, "ground truth", "o"),
        (_in_span(tracks, t0_s, t1_s), TRACK_COLOUR, tracks_label, "x"),
    ):
        first = True
        for _, track in table.groupby("track_id", sort=False):
            ax.plot(track["x"], track["y"], color=colour, lw=1.5, label=label if first else None)
            ax.plot(track["x"].iloc[-1], track["y"].iloc[-1], marker=marker, color=colour, ms=4)
            first = False
    if ax.get_legend_handles_labels()[0]:
        legend = ax.legend(loc="upper right", fontsize=8, facecolor="black", edgecolor="grey")
        for text in legend.get_texts():
            text.set_color("white")
    fig.suptitle(title, fontsize=9, y=0.995, va="top")
    return fig


def write_picture(path: str | os.PathLike, figure) -> Path:
    """Save ``figure`` as a PNG at ``path``, atomically."""
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", facecolor="white")
    return Path(path)


def _positions_at(tracks: pd.DataFrame | None, t_s: float, trail_s: float) -> list[np.ndarray]:
    """Each track's (x, y) samples within ``trail_s`` before ``t_s``, oldest first."""
    if tracks is None or tracks.empty:
        return []
    near = tracks[(tracks["t"] <= t_s) & (tracks["t"] > t_s - trail_s)]
    if "visible" in near:
        near = near[near["visible"].astype(bool)]
    return [g[["x", "y"]].to_numpy() for _, g in near.sort_values("t").groupby("track_id", sort=False)]


def write_movie(
    path: str | os.PathLike,
    events: EventStream,
    ground_truth: pd.DataFrame | None,
    tracks: pd.DataFrame | None,
    *,
    t0_s: float,
    t1_s: float,
    frame_s: float = 2e-3,
    trail_s: float = 10e-3,
    fps: float = 25.0,
) -> int:
    """An MP4 of the span: one frame per ``frame_s`` window of events, with the ground truth (white
    dots) and predicted tracks (green) at the window's end, each trailing its last ``trail_s``.

    Written with OpenCV's ``mp4v`` codec, atomically. Returns the number of frames.
    """
    import cv2

    width, height = events.width, events.height
    scale = max(1, round(640 / width))
    size = (width * scale // 2 * 2, height * scale // 2 * 2)  # the codec wants even sides
    n_frames = max(1, int(np.ceil((t1_s - t0_s) / frame_s - 1e-9)))
    with atomic_path(path) as tmp:
        movie = tmp.parent / f"{tmp.name}.mp4"  # OpenCV picks the container by the extension
        try:
            writer = cv2.VideoWriter(str(movie), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
            if not writer.isOpened():
                raise OSError(f"{path}: OpenCV cannot write an mp4v video here")
            for k in range(n_frames):
                a, b = t0_s + k * frame_s, min(t0_s + (k + 1) * frame_s, t1_s)
                window = events.window(round(a * 1e6), round(b * 1e6))
                rgb = event_image(window, width, height)
                frame = cv2.resize(
                    (rgb[..., ::-1] * 255).astype(np.uint8),
                    (size[0], size[1]),
                    interpolation=cv2.INTER_NEAREST,
                )
                for table, colour in ((ground_truth, GT_COLOUR), (tracks, TRACK_COLOUR)):
                    bgr = tuple(int(255 * c) for c in colour[::-1])
                    for xy in _positions_at(table, b, trail_s):
                        points = np.rint((xy + 0.5) * scale - 0.5).astype(np.int32)
                        cv2.polylines(frame, [points], False, bgr, 1, cv2.LINE_AA)
                        cv2.circle(frame, tuple(int(v) for v in points[-1]), max(2, scale // 2), bgr, -1)
                writer.write(frame)
            writer.release()
            os.replace(movie, tmp)
        finally:
            with contextlib.suppress(FileNotFoundError):
                movie.unlink()
    return n_frames
