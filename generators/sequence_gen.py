"""One sequence end to end: scene, ground truth, events by the chosen route, file attributes."""

from __future__ import annotations

import numpy as np
import pandas as pd

from stella_bench._version import __version__
from stella_bench.data.diagnostics import row_timestamp_ratio
from stella_bench.data.events import EventStream

from .disc import simulate_disc
from .dvs import SensorConfig
from .readout import arbiter_readout
from .routes import analytic_events, frames_to_events, n_rendered_frames, rendered_frames
from .scene import simulate_scene
from .visibility import visible_by_events

__all__ = ["GENERATOR_NAME", "generate_sequence"]

GENERATOR_NAME = "stella-bench.abc"


def generate_sequence(
    params: dict, seed: np.random.SeedSequence, *, frames: bool = False, progress: bool = False
) -> tuple[EventStream, pd.DataFrame, dict, np.ndarray | None]:
    """Simulate one sequence.

    Parameters
    ----------
    params : dict
        Full parameters (`resolve_params`).
    seed : numpy.random.SeedSequence
        The sequence's own seed (spawned from the data set seed); the only source of randomness.
    frames : bool
        Also return the rendered frames (rendered route only; held in memory).

    Returns
    -------
    events, ground_truth, attrs, frames
        ``attrs`` are the sequence-file attributes (without split); ``frames`` is None unless asked.
    """
    rng = np.random.default_rng(seed)
    if params["scene"] == "disc":
        if params["route"] != "analytic":
            raise ValueError("scene=disc needs route=analytic (1 kHz frames cannot follow a fast disc)")
        scene = simulate_disc(params, rng)
        peak_velocity = params["disc_r_max_px"] * scene.omega  # r_max omega: the data set's |U^|
    else:
        scene = simulate_scene(params, rng)
        peak_velocity = params["peak_velocity_px_s"]
    gt = scene.ground_truth(params)
    config = SensorConfig.from_params(params, params["width_px"], params["height_px"])
    kept_frames = None
    if params["route"] == "rendered":
        source = rendered_frames(scene, params)
        if frames:
            kept_frames = np.stack(list(source))
            source = iter(kept_frames)
        events = frames_to_events(
            source,
            params["frame_rate_hz"],
            config,
            rng,
            n_frames=n_rendered_frames(params),
            progress=progress,
        )
    else:
        events = analytic_events(scene, params, config, rng, progress=progress)
    counts = {}  # what the readout and the marker mask removed
    if params["readout"]:
        events, lost = arbiter_readout(events, params["readout_rate_eps"], params["readout_queue_events"])
        late = events.t >= round(params["duration_s"] * 1e6)  # served after the recording ends
        if late.any():
            events = events.window(None, round(params["duration_s"] * 1e6))
        counts = {"readout_lost_events": lost, "readout_late_events": int(late.sum())}
    marker = getattr(scene, "marker", None)
    if marker is not None and not params["disc_keep_marker"]:
        # After the readout: the camera reads the line's events out; the paper masks them afterwards.
        on_line = marker.mask(events.x, events.y, events.t)
        events = events.select(~on_line) if on_line.any() else events
        counts["marker_masked_events"] = int(on_line.sum())
    # The scene's flag says where a spot could fire; the ground truth counts only what the sensor
    # then recorded (generators/visibility.py), so both columns are kept.
    gt = gt.rename(columns={"visible": "can_fire"})
    gt.insert(gt.columns.get_loc("can_fire"), "visible", visible_by_events(gt, events, params))
    attrs = {
        "duration_s": params["duration_s"],
        "peak_velocity_px_s": peak_velocity,
        "gt_rate_hz": params["gt_rate_hz"],
        "generator": GENERATOR_NAME if params["scene"] == "abc" else "stella-bench.disc",
        "generator_version": __version__,
        "params": {**params, "draws": scene.draws},
        "row_timestamp_ratio": row_timestamp_ratio(events),
        **counts,
    }
    return events, gt, attrs, kept_frames
