"""Misbehaving plugins for the runner's tests, loaded by ``grid_plugins:Class`` in worker processes
(tests/ is on sys.path, and spawned workers inherit it)."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench.grid.plugins import Detector, Pipeline, Tracker, param


@dataclass(frozen=True)
class NoParams:
    pass


@dataclass(frozen=True)
class SleepParams:
    seconds: float = param(60.0, "s", "how long to hang")


class FailingTracker(Tracker):
    name = "failing"
    Params = NoParams

    def _track(self, clusters, events):
        raise RuntimeError("this tracker always fails")


class FlakyTracker(Tracker):
    """Fails while the file named by $STELLA_TEST_FLAKY exists (a fault that gets fixed), else
    returns no tracks."""

    name = "flaky"
    Params = NoParams

    def _track(self, clusters, events):
        flag = os.environ.get("STELLA_TEST_FLAKY", "")
        if flag and os.path.exists(flag):
            raise RuntimeError("flaky: the fault is still there")
        return pd.DataFrame({c: np.empty(0) for c in ("track_id", "t", "x", "y", "u", "v")}).astype(
            {"track_id": np.int64}
        )


class HangingTracker(Tracker):
    name = "hanging"
    Params = SleepParams

    def _track(self, clusters, events):
        time.sleep(self.params.seconds)
        raise AssertionError("should have been stopped")


class InvalidTracker(Tracker):
    name = "invalid"
    Params = NoParams

    def _track(self, clusters, events):
        return pd.DataFrame({"track_id": [0], "t": [np.nan], "x": [1.0], "y": [1.0], "u": [0.0], "v": [0.0]})


class CrashingTracker(Tracker):
    name = "crashing"
    Params = NoParams

    def _track(self, clusters, events):
        os._exit(3)  # the worker process dies without a word


class FailingDetector(Detector):
    name = "failing-detector"
    Params = NoParams

    def _detect(self, events):
        raise ValueError("this detector always fails")


class NoRun:
    """Not a plugin: no run method."""


class LastEventPipeline(Pipeline):
    """An events-only pipeline from outside stella-bench: one track through the events' mean
    position, sampled at each ms (a plumbing check, not a tracker)."""

    name = "last-event"
    description = "one track through the events' mean position"
    Params = NoParams

    def _run(self, sequence):
        events = sequence.events()
        t = np.arange(0.0, sequence.duration_s, 1e-3)
        return pd.DataFrame(
            {
                "track_id": np.zeros(len(t), np.int64),
                "t": t,
                "x": np.full(len(t), float(events.x.mean())),
                "y": np.full(len(t), float(events.y.mean())),
                "u": np.zeros(len(t)),
                "v": np.zeros(len(t)),
            }
        )


class FailingPipeline(Pipeline):
    name = "failing-pipeline"
    description = "always fails"
    Params = NoParams

    def _run(self, sequence):
        raise RuntimeError("this pipeline always fails")


class InvalidPipeline(Pipeline):
    name = "invalid-pipeline"
    description = "returns a track with a NaN time"
    Params = NoParams
    inputs = ("camera",)

    def _run(self, sequence):
        sequence.camera_frames(0, 1)
        return pd.DataFrame({"track_id": [0], "t": [np.nan], "x": [1.0], "y": [1.0], "u": [0.0], "v": [0.0]})


#: Whether this process has called SlowFirstCallTracker yet (each worker process its own).
_SLOW_FIRST_CALLED = []


class SlowFirstCallTracker(Tracker):
    """Spends 1 s on its first call in a process, as a numba loop compiling would."""

    name = "slow-first-call"
    Params = NoParams

    def _track(self, clusters, events):
        if not _SLOW_FIRST_CALLED:
            _SLOW_FIRST_CALLED.append(True)
            time.sleep(1.0)
        from stella_bench.baselines.kalman import KalmanTracker

        return KalmanTracker().run(clusters, events)
