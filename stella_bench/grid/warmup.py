"""Warming a plugin up before its stage's clock starts, so that timings measure the work.

A plugin's first call in a process pays for what it does once: numba compiles the loops it calls
(on a fresh install dbscan's first detection took 72 s against 0.07-0.17 s for the next), and
libraries load what they load on first use. Each worker runs every plugin once on a small
synthetic spot (`warm_up`) before it times that plugin for the first time, and records the
seconds apart (``warmup_s`` in the stage's timing); `run_grid` does it in the parent first, so
that numba's on-disk cache is filled before the workers start and the first ETA is not a
compile-time guess.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from stella_bench.data.events import EventStream

__all__ = ["spot_stream", "warm_detector", "warm_plan", "warm_tracker", "warm_up"]

#: Seconds already spent warming each plugin up in this process, by its key (first time only).
_WARMED: dict[str, float] = {}
#: Each warmed detector's clusters of the spot, which its trackers warm up on.
_SPOT_CLUSTERS: dict[str, Any] = {}


@lru_cache(maxsize=1)
def spot_stream(duration_s: float = 0.02, speed_px_s: float = 500.0) -> EventStream:
    """A small stream of one spot moving along x at ``speed_px_s``: ON events in the pixels it
    enters, OFF events in those it leaves, every 50 us, on a 64 x 48 px sensor. Enough for each
    built-in detector to find a cluster in every 2 ms window (so its trackers have work)."""
    rows = []
    for t_us in range(0, round(duration_s * 1e6), 50):
        cx = 10.0 + speed_px_s * t_us * 1e-6
        for dx in range(-3, 4):
            for dy in range(-2, 3):
                x, y = round(cx) + dx, 24 + dy
                d = np.hypot(x - cx, y - 24)
                if d <= 1.5:
                    rows.append((x, y, t_us, 1 if x >= cx else 0))
    x, y, t, p = (np.array(c, dtype=np.int64) for c in zip(*rows, strict=True))
    order = np.lexsort((x, t))
    return EventStream(x=x[order], y=y[order], t=t[order], p=p[order], width=64, height=48)


def warm_up(key: str, call: Callable[[], Any]) -> float | None:
    """Run ``call`` once (a plugin on `spot_stream`) the first time this process meets ``key``;
    return the seconds it took, or None when the key was warm already. A plugin that fails on the
    small spot is left to fail, or not, on the real data: its error is not this one's."""
    if key in _WARMED:
        return None
    start = time.perf_counter()
    with contextlib.suppress(Exception):  # the stage's own run reports what is wrong
        call()
    _WARMED[key] = time.perf_counter() - start
    return _WARMED[key]


def _key(kind: str, spec: Any) -> str:
    return f"{kind} {json.dumps(spec.to_dict(), sort_keys=True, default=str)}"


def warm_detector(spec: Any) -> float | None:
    """Warm up the detector of ``spec`` (a `PluginSpec`) in this process: seconds, or None."""
    key = _key("detector", spec)

    def call() -> None:
        _SPOT_CLUSTERS[key] = spec.instantiate().run(spot_stream())

    return warm_up(key, call)


def warm_tracker(spec: Any, detector: Any) -> float | None:
    """Warm up the tracker of ``spec`` on the spot's clusters by ``detector`` (its cell's, warmed
    here too if it was not): seconds, or None when the tracker was warm."""

    def call() -> None:
        warm_detector(detector)
        clusters = _SPOT_CLUSTERS.get(_key("detector", detector))
        if clusters is not None:
            spec.instantiate().run(clusters, spot_stream())

    return warm_up(_key("tracker", spec), call)


def _ours(spec: Any) -> bool:
    """Whether the plugin is one of this project's (which the parent may run unguarded: a
    user's plugin could hang, and only the workers' tasks have a timeout)."""
    from stella_bench.grid.registry import DETECTORS, TRACKERS

    try:
        cls = {"detector": DETECTORS, "tracker": TRACKERS}[spec.kind].get(spec.name)
    except Exception:  # a plugin that cannot even be loaded is the workers' to report
        return False
    return str(getattr(cls, "__module__", "")).startswith("stella_bench.")


def warm_plan(detections: list[Any], cells: list[Any]) -> float:
    """Warm up, in this process, this project's detectors and trackers among the plan's tasks
    (each detection's detector, each cell's tracker on its detector): numba's on-disk cache is
    then filled before any worker times a stage. Returns the seconds it took."""
    start = time.perf_counter()
    detectors = {
        _key("detector", t.detector): t.detector for t in [*detections, *cells] if hasattr(t, "detector")
    }
    for spec in detectors.values():
        if _ours(spec):
            warm_detector(spec)
    trackers = {}
    for task in cells:
        if hasattr(task, "tracker"):
            trackers.setdefault(_key("tracker", task.tracker), (task.tracker, task.detector))
    for spec, detector in trackers.values():
        if _ours(spec) and _ours(detector):
            warm_tracker(spec, detector)
    return time.perf_counter() - start
