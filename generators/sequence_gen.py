"""One sequence end to end: scene, ground truth, events by route, sensor and readout, file attributes."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from stella_bench._version import __version__
from stella_bench.data.diagnostics import row_timestamp_ratio
from stella_bench.data.events import EventStream

from .params import nested_params, selected_stages
from .visibility import visibility_rule

__all__ = ["GeneratedSequence", "GroundTruthParts", "generate_sequence", "generator_name"]

#: The camera's random stream: a child of the sequence's seed that the events never draw from.
_CAMERA_STREAM = 0x63616D


class GeneratedSequence(NamedTuple):
    """One simulated sequence: what `write_sequence` stores."""

    events: EventStream
    ground_truth: pd.DataFrame | GroundTruthParts
    attrs: dict
    frames: np.ndarray | None  # the rendered route's frames, when asked
    camera: Any = None  # the camera stage's `CameraRecording`, or None


def generator_name(params: dict) -> str:
    """The ``generator`` a sequence of these resolved parameters records: its scene's name
    (``stella-bench.abc``, ``stella-bench.disc``; a third-party scene's own or
    ``stella-bench.<scene>``)."""
    return selected_stages(params)["scene"].generator or f"stella-bench.{params['scene']}"


class GroundTruthParts:
    """A sequence's ground truth made part by part as it is iterated: DataFrames of whole tracks in
    rising track_id, each with every column of the table (``visible`` by event evidence included)
    and a RangeIndex from 0. `write_sequence` takes it in place of one table, so a full abc
    sequence's ~550 MB table is never held whole. Each iteration computes the parts afresh (the
    same bytes every time); `to_frame` joins them.

    Holds the simulated scene and the events until it is dropped."""

    def __init__(
        self, scene: Any, params: dict, can_fire: Callable, events: EventStream, rows_per_part: int
    ) -> None:
        if isinstance(rows_per_part, bool) or not (
            isinstance(rows_per_part, int | np.integer) and rows_per_part >= 1
        ):
            raise ValueError(f"truth_rows_per_part must be an int >= 1; got {rows_per_part!r}")
        rows_per_part = int(rows_per_part)
        self._scene, self._params, self._can_fire = scene, params, can_fire
        self._events, self.rows_per_part = events, rows_per_part

    def __iter__(self) -> Iterator[pd.DataFrame]:
        visible = visibility_rule(self._events, self._params)
        make_parts = getattr(self._scene, "ground_truth_parts", None)
        if make_parts is None:  # a scene that makes its table whole (the disc; third-party scenes)
            tables = iter([self._scene.ground_truth(self._params, self._can_fire)])
        else:
            tables = make_parts(self._params, self._can_fire, self.rows_per_part)
        for gt in tables:
            yield _with_visible(gt, visible)

    def to_frame(self) -> pd.DataFrame:
        """The whole table (as `generate_sequence` returns it without ``truth_rows_per_part``)."""
        return pd.concat(list(self), ignore_index=True)


def _with_visible(gt: pd.DataFrame, visible: Callable[[pd.DataFrame], np.ndarray]) -> pd.DataFrame:
    # The scene's flag says where a spot could fire; the ground truth counts only what the sensor
    # then recorded (generators/visibility.py), so both columns are kept.
    gt = gt.rename(columns={"visible": "can_fire"})
    gt.insert(gt.columns.get_loc("can_fire"), "visible", visible(gt))
    return gt


def generate_sequence(
    params: dict,
    seed: np.random.SeedSequence,
    *,
    frames: Any = False,
    progress: bool = False,
    truth_rows_per_part: int | None = None,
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
    truth_rows_per_part : int, optional
        Return the ground truth as `GroundTruthParts` of about this many rows, made only as they
        are iterated (by `write_sequence`), instead of as one DataFrame. The data set generator
        uses 2**20: a full abc sequence then peaks below 1 GB instead of ~1.4 GB.

    Returns
    -------
    GeneratedSequence
        events, ground_truth (a DataFrame, or `GroundTruthParts`), attrs (the sequence-file
        attributes, without split), frames (None unless asked) and camera (the camera stage's
        recording; None without a camera).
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
    peak_velocity = stage["scene"].peak_velocity_px_s(scene, params)
    draws = scene.draws
    # The ground truth last: it is the largest table (~0.5 GB for a full abc sequence), and the
    # pixel model's state is gone by now. It draws nothing from ``rng``.
    can_fire = stage["sensor"].can_fire(params)
    if truth_rows_per_part is None:
        gt = scene.ground_truth(params, can_fire)
        del scene  # before the visibility search: the trajectories are ~0.2 GB
        gt = _with_visible(gt, visibility_rule(events, params))
    else:
        gt = GroundTruthParts(scene, params, can_fire, events, truth_rows_per_part)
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
