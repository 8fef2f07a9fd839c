"""The units of work of a grid run, as plain data: every task names a data set, a sequence and
where its result goes (`SequenceTask`); a `DetectTask` runs a detector, a `CellTask` makes one
method's cell (`TrackTask`: a chain on a stored detection; `PipelineTask`: a pipeline). They are
picklable and executor-independent: the local process pool and a Dask cluster run the same
`stella_bench.grid.tasks.worker.execute`."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from stella_bench.grid.method import Method
from stella_bench.grid.plugin_spec import PluginSpec

__all__ = ["CellTask", "DetectTask", "PipelineTask", "SequenceTask", "TrackTask", "input_label"]


@dataclass(frozen=True, kw_only=True)
class SequenceTask:
    """What every task names: the data set, one of its sequences, and where its result is stored."""

    dataset_dir: str
    dataset: dict[str, str]  # name, manifest_sha256
    sequence: str
    split: str
    path: str
    #: Replace a result stored at ``path`` (a failed or damaged one, or under ``run --force``).
    replace: bool = False


@dataclass(frozen=True, kw_only=True)
class DetectTask(SequenceTask):
    """Run ``detector`` on ``sequence`` of the data set; store the clusters at ``path``."""

    detector: PluginSpec

    @property
    def label(self) -> str:
        return f"{self.sequence}: detect {self.detector.label}"


@dataclass(frozen=True, kw_only=True)
class CellTask(SequenceTask, ABC):
    """A task that makes a cell: one method's tracks on one sequence, scored and stored at ``path``."""

    scoring: dict[str, Any] = field(default_factory=dict)
    #: Store the tracks (``run --keep all``); scores and metrics are always stored.
    keep_tracks: bool = True

    @property
    @abstractmethod
    def method(self) -> Method:
        """The method whose cell this task makes."""

    @property
    def label(self) -> str:
        return f"{self.sequence}: {self.method.label}"


@dataclass(frozen=True, kw_only=True)
class TrackTask(CellTask):
    """Run ``tracker`` on the detection stored at ``detection_path``, then its ``filters`` in
    order, score the tracks, store the cell."""

    detector: PluginSpec
    tracker: PluginSpec
    detection_path: str
    #: The chain's filters after its tracker (`stella_bench.grid.plugins.Filter`), in order.
    filters: tuple[PluginSpec, ...] = ()
    #: The folder of the run's tables shared by this detection's trackers (`stella_bench.grid.shared`);
    #: None: each cell computes its own.
    shared_path: str | None = None

    @property
    def method(self) -> Method:
        return Method.chain(self.detector.label, self.tracker.label, [f.label for f in self.filters])


@dataclass(frozen=True, kw_only=True)
class PipelineTask(CellTask):
    """Run ``pipeline`` on ``sequence`` of the data set, score its tracks, store the cell."""

    pipeline: PluginSpec

    @property
    def method(self) -> Method:
        return Method.pipeline(self.pipeline.label)


def input_label(inputs, camera_attrs: dict[str, Any]) -> str:
    """What a cell's method read, for its leaderboard row: 'events', or the camera's settings
    ('frames 700 Hz, 79.6 us')."""
    parts = []
    if "camera" in inputs:
        rate, exposure = camera_attrs.get("rate_hz"), camera_attrs.get("exposure_us")
        parts.append(f"frames {rate:g} Hz, {exposure:g} us" if rate and exposure else "frames")
    if "events" in inputs:
        parts.append("events")
    return " + ".join(parts)
