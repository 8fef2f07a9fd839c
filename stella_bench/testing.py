"""The conformance kit, for a plugin's own tests: what every detector, tracker, filter and pipeline
must do.

``check_detector(MyDetector)``, ``check_tracker(MyTracker, MyDetector())``,
``check_filter(MyFilter)`` and ``check_pipeline(MyPipeline)`` raise ``AssertionError`` naming
what failed; the test suite runs the same checks on every registered plugin. The streams they use
are public too: spots moving at constant velocity (`line_scene`) through the generator's ideal
sensor (`ideal_events`, `spot_events`), a whole sequence of them for a pipeline
(`spot_sequence`), scattered events with no particle (`noise_events`), and the tracks of a field
in uniform motion for a filter (`uniform_tracks`). What each check asks is listed in
`stella_bench.grid.conformance`.

The names here are the public line (frozen by ``tests/test_public_api.py``).
"""

from __future__ import annotations

from stella_bench.grid.conformance import (
    check_detector,
    check_filter,
    check_pipeline,
    check_sharing,
    check_tracker,
    ideal_events,
    line_scene,
    noise_events,
    spot_events,
    spot_sequence,
    uniform_tracks,
)

__all__ = [
    "check_detector",
    "check_filter",
    "check_pipeline",
    "check_sharing",
    "check_tracker",
    "ideal_events",
    "line_scene",
    "noise_events",
    "spot_events",
    "spot_sequence",
    "uniform_tracks",
]
