"""The two irradiance sources of the pixel model, the ``route`` stage.

``rendered`` (the paper's route): 8-bit frames at ``frame_rate_hz``; between two frames the log
intensity of every pixel moves linearly (as ESIM does). `frames_to_events` runs the same path on
any frame sequence. ``analytic`` (the exact route for fast motion): the irradiance in floating
point at sub-steps short enough that no spot moves more than ``max_substep_px``, evaluated only on
pixels lit by a spot at the sub-step or the one before (the scene is sparse).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numba import njit

from stella_bench._progress import progress_bar
from stella_bench.data.events import EventStream

from .dvs import SensorConfig
from .params import Param
from .render import SparseCanvas, quantise
from .scene import Scene
from .stages import RouteStage

__all__ = [
    "AnalyticRoute",
    "RenderedRoute",
    "analytic_events",
    "frames_to_events",
    "n_rendered_frames",
    "rendered_frames",
]


def frames_to_events(
    frames: Iterable[np.ndarray],
    fps: float,
    config: SensorConfig,
    rng: np.random.Generator,
    *,
    n_frames: int | None = None,
    progress: bool = False,
) -> EventStream:
    """Events of a sequence of 8-bit frames [height, width] taken at ``fps`` Hz (frame k at k / fps s).

    Pixel values are irradiances in DN; between frames, log irradiance is interpolated linearly.
    The stream covers [0, (n - 1) / fps) s. Only pixels that change (or have not settled) are
    processed. ``config`` is the sensor (`SensorConfig`, or any sensor a `SensorStage` builds of
    that size: ``width``, ``height`` and ``start(irradiance0, rng)``).
    """
    frame_us = 1e6 / fps
    iterator = iter(frames)
    first = np.asarray(next(iterator))
    if first.dtype != np.uint8 or first.shape != (config.height, config.width):
        raise ValueError(
            f"frames must be uint8 of shape ({config.height}, {config.width}); "
            f"got {first.dtype} of shape {first.shape}"
        )
    pixels = config.start(first.ravel().astype(np.float64), rng)
    previous = first.ravel()
    count = 0
    bar = progress_bar(
        total=None if n_frames is None else n_frames - 1,
        desc="frames",
        unit="frame",
        progress=progress,
        leave=False,
    )
    for count, frame in enumerate(iterator, start=1):
        current = np.asarray(frame).ravel()
        idx = np.flatnonzero((current != previous) | pixels.pending)
        _feed_levels(pixels, (count - 1) * frame_us, count * frame_us, idx, current[idx])
        previous = current
        bar.update()
    bar.close()
    return pixels.finish(count * frame_us, rng)


def rendered_frames(scene: Scene, params: dict):
    """The scene's 8-bit frames at ``frame_rate_hz``, from t = 0 to ``duration_s`` (a generator).

    Each frame equals `render_frame` of the scene at its time; only the pixels lit now or in the
    frame before are recomputed (the rest stay at the background level)."""
    width, height = params["width_px"], params["height_px"]
    for frame, _ in _rendered_changes(scene, params):
        yield frame.reshape(height, width).copy()


def _rendered_changes(scene: Scene, params: dict):
    """Frame by frame: the current 8-bit frame (flat, row-major; updated in place, so copy what
    you keep) and the row-major indices of the pixels that differ from the frame before (unique,
    in no particular order; every pixel for frame 0)."""
    width, height = params["width_px"], params["height_px"]
    canvas = SparseCanvas(width, height, params["background"])
    frame = np.full(width * height, quantise(np.array([canvas.background]))[0], np.uint8)
    for k in range(n_rendered_frames(params)):
        touched = canvas.paint(*scene.spots_at(k / params["frame_rate_hz"], params))
        changed = _update_frame(frame, canvas.irradiance, touched)
        yield frame, (np.arange(width * height) if k == 0 else changed)


@njit(cache=True)
def _update_frame(frame, irradiance, touched):  # pragma: no cover - numba
    """Set ``frame`` (uint8) to the quantised ``irradiance`` at the ``touched`` pixels (with
    repeats) and return those whose value changed, each once (a repeat finds its pixel already
    set). Numba because it replaces a comparison of two whole frames per frame (most of a
    1280 x 720 frame never changes); `quantise` per pixel."""
    out = np.empty(len(touched), np.int64)
    n = 0
    for j in range(len(touched)):
        p = touched[j]
        value = min(max(np.rint(irradiance[p]), 0.0), 255.0)
        if value != frame[p]:
            frame[p] = np.uint8(value)
            out[n] = p
            n += 1
    return out[:n].copy()


class _FrameArray:
    """Frames appended into one array allocated for all of them (no list to stack at the end,
    which held them twice)."""

    def __init__(self, n: int, height: int, width: int) -> None:
        self.array = np.empty((n, height, width), np.uint8)
        self._n = 0

    def append(self, frame: np.ndarray) -> None:
        self.array[self._n] = frame
        self._n += 1


def _rendered_events(scene: Scene, params: dict, config, rng, *, frames, progress: bool):
    """The rendered route's events (as `frames_to_events` of `rendered_frames` gives them) and,
    when asked, its frames: with ``frames`` True an array (n, height, width) uint8; given a sink
    (anything with ``append(frame)``, such as `stella_bench.data.frame_spool.FrameSpool`), each
    frame goes to it as it is rendered and the sink comes back in their place; else None.

    Each interval feeds exactly the pixels whose 8-bit value changed plus those still pending,
    found from the painted pixels instead of by comparing whole frames; the pixel model is fed
    per pixel, so the events are those of the dense path (tests/generators/test_fast_paths.py)."""
    width, height, fps = params["width_px"], params["height_px"], params["frame_rate_hz"]
    frame_us = 1e6 / fps
    n_frames = n_rendered_frames(params)
    changes = _rendered_changes(scene, params)
    frame, _ = next(changes)
    sink = frames if hasattr(frames, "append") else (_FrameArray(n_frames, height, width) if frames else None)
    if sink is not None:
        sink.append(frame.reshape(height, width))
    pixels = config.start(frame.astype(np.float64), rng)
    pending = np.empty(0, np.int64)
    marked = np.zeros(width * height, bool)
    bar = progress_bar(total=n_frames - 1, desc="frames", unit="frame", progress=progress, leave=False)
    for k, (frame, changed) in enumerate(changes, start=1):
        idx = _union(changed, pending, marked)
        _feed_levels(pixels, (k - 1) * frame_us, k * frame_us, idx, frame[idx])
        pending = idx[pixels.pending[idx]]
        if sink is not None:
            sink.append(frame.reshape(height, width))  # copied out: ``frame`` is painted in place
        bar.update()
    bar.close()
    stream = pixels.finish((n_frames - 1) * frame_us, rng)
    return stream, (sink.array if isinstance(sink, _FrameArray) else sink)


def _feed_levels(pixels, t0_us: float, t1_us: float, idx: np.ndarray, levels: np.ndarray) -> None:
    """Feed 8-bit frame values: by the sensor's ``feed_levels`` where it has one (the DVS's
    tabulated path, the same events), else as floats through ``feed``."""
    feed_levels = getattr(pixels, "feed_levels", None)
    if feed_levels is not None:
        feed_levels(t0_us, t1_us, idx, levels)
    else:
        pixels.feed(t0_us, t1_us, idx, levels.astype(np.float64))


@njit(cache=True)
def _union(a, b, marked):  # pragma: no cover - numba
    """The pixels in ``a`` or ``b`` (either may repeat), once each, in order of first appearance.
    ``marked`` (bool, one per pixel, all False) is scratch and is left all False. Numba: it
    replaces a dense mask of the whole sensor per frame or sub-step."""
    out = np.empty(len(a) + len(b), np.int64)
    n = 0
    for source in (a, b):
        for j in range(len(source)):
            p = source[j]
            if not marked[p]:
                marked[p] = True
                out[n] = p
                n += 1
    for j in range(n):
        marked[out[j]] = False
    return out[:n].copy()


def n_rendered_frames(params: dict) -> int:
    return int(np.floor(params["duration_s"] * params["frame_rate_hz"] + 1e-9)) + 1


def analytic_events(
    scene: Scene, params: dict, config: SensorConfig, rng: np.random.Generator, *, progress: bool = False
) -> EventStream:
    """Events from the exact irradiance at sub-steps of at most ``max_substep_px`` spot motion.

    ``scene``: anything with ``spots_at(t_s, params)`` and ``fastest_px_s()`` (the ABC scene, the
    rotating disc)."""
    width, height, background = params["width_px"], params["height_px"], params["background"]
    duration_us = params["duration_s"] * 1e6
    n_steps = max(1, int(np.ceil(scene.fastest_px_s() * params["duration_s"] / params["max_substep_px"])))
    times_us = np.linspace(0.0, duration_us, n_steps + 1)

    canvas = SparseCanvas(width, height, background)
    canvas.paint(*scene.spots_at(0.0, params))
    pixels = config.start(canvas.irradiance, rng)
    pending = np.empty(0, np.int64)
    marked = np.zeros(width * height, bool)
    for k in progress_bar(
        range(1, n_steps + 1), desc="sub-steps", unit="step", progress=progress, leave=False
    ):
        touched = canvas.paint(*scene.spots_at(times_us[k] * 1e-6, params))
        idx = _union(touched, pending, marked)  # every lit pixel, and those not yet settled
        pixels.feed(times_us[k - 1], times_us[k], idx, canvas.irradiance[idx])
        pending = idx[pixels.pending[idx]]
    return pixels.finish(duration_us, rng)


class RenderedRoute(RouteStage):
    """The paper's route: 8-bit frames, log irradiance linear between them."""

    name = "rendered"
    description = "8-bit frames at frame_rate_hz, log irradiance interpolated between them (the paper's)"
    params = (Param("frame_rate_hz", float, 1000.0, "Hz", "frame rate of the rendered frames", ">0"),)
    keeps_frames = True

    def events(self, scene, params, sensor, rng, *, frames=False, progress=False):
        return _rendered_events(scene, params, sensor, rng, frames=frames, progress=progress)


class AnalyticRoute(RouteStage):
    """The exact route: floating-point irradiance at sub-steps of bounded spot motion."""

    name = "analytic"
    description = "exact irradiance at sub-steps of at most max_substep_px spot motion (fast scenes)"
    params = (
        Param("max_substep_px", float, 0.5, "px", "largest spot motion between analytic samples", ">0"),
    )

    def events(self, scene, params, sensor, rng, *, frames=False, progress=False):
        return analytic_events(scene, params, sensor, rng, progress=progress), None

    def check(self, params: dict) -> None:
        if params["max_substep_px"] >= 1:
            raise ValueError(
                f"max_substep_px must be < 1 px (a spot must not skip pixels); got {params['max_substep_px']}"
            )
