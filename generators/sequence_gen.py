"""One sequence end to end: scene, ground truth, events by route, sensor and readout, file attributes."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from stella_bench._version import __version__
from stella_bench.data.diagnostics import row_timestamp_ratio
from stella_bench.data.events import EventStream

from .params import nested_params, selected_stages
from .visibility import visible_by_events

__all__ = ["GeneratedSequence", "generate_sequence", "generator_name"]

#: The camera's random stream: a child of the sequence's seed that the events never draw from.
_CAMERA_STREAM = 0x63616D


class GeneratedSequence(NamedTuple):
    """One simulated sequence: what `write_sequence` stores."""

    events: EventStream
    ground_truth: pd.DataFrame
    attrs: dict
    frames: np.ndarray | None  # the rendered route's frames, when asked
    camera: Any = None  # the camera stage's `CameraRecording`, or None


def generator_name(params: dict) -> str:
    """The ``generator`` a sequence of these resolved parameters records: its scene's name
    (``stella-bench.abc``, ``stella-bench.disc``; a third-party scene's own or
    ``stella-bench.<scene>``)."""
    return selected_stages(params)["scene"].generator or f"stella-bench.{params['scene']}"


def generate_sequence(
    params: dict, seed: np.random.SeedSequence, *, frames: Any = False, progress: bool = False
) -> GeneratedSequence:
    """Simulate one sequence: the scene, then its events by the route through the sensor, then the
    readout (each the component ``params`` selects; `stella_bench.generators.stages`).

    Parameters
    ----------
    params : dict
        Resolved parameters (`resolve_params`).
    seed : numpy.random.SeedSequence
        The sequence's own seed (spawned from the data set seed); the only source of randomness.
    frames : bool or sink
        Also return the rendered frames (routes that keep them): True holds them in memory; a
        sink (``append(frame)``, such as `stella_bench.data.frame_spool.FrameSpool`) receives
        each frame as it is rendered and is returned in their place.

    Returns
    -------
    GeneratedSequence
        events, ground_truth, attrs (the sequence-file attributes, without split), frames (None
        unless asked) and camera (the camera stage's recording; None without a camera).
    """
    rng = np.random.default_rng(seed)
    stage = selected_stages(params)
    scene = stage["scene"].simulate(params, rng)
    sensor = stage["sensor"].build(params)
    events, kept_frames = stage["route"].events(scene, params, sensor, rng, frames=frames, progress=progress)
    events, counts = stage["readout"].read(events, params)  # what the readout lost or moved
    events, removed = stage["scene"].after_readout(scene, events, params)
    camera_rng = np.random.default_rng(
        np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, _CAMERA_STREAM))
    )
    recording = stage["camera"].record(scene, params, camera_rng)
    # The ground truth last: it is the largest table (~0.5 GB for a full abc sequence), and the
    # pixel model's state is gone by now. It draws nothing from ``rng``.
    gt = scene.ground_truth(params, stage["sensor"].can_fire(params))
    peak_velocity = stage["scene"].peak_velocity_px_s(scene, params)
    draws = scene.draws
    del scene
    # The scene's flag says where a spot could fire; the ground truth counts only what the sensor
    # then recorded (generators/visibility.py), so both columns are kept.
    gt = gt.rename(columns={"visible": "can_fire"})
    gt.insert(gt.columns.get_loc("can_fire"), "visible", visible_by_events(gt, events, params))
    attrs = {
        "duration_s": params["duration_s"],
        "peak_velocity_px_s": peak_velocity,
        "gt_rate_hz": params["gt_rate_hz"],
        "generator": generator_name(params),
        "generator_version": __version__,
        "params": nested_params(params, draws=draws),
        "row_timestamp_ratio": row_timestamp_ratio(events),
        **counts,
        **removed,
    }
    return GeneratedSequence(events, gt, attrs, kept_frames, recording)
