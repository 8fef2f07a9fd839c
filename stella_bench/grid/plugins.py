"""The plugin interface: detectors, trackers, filters and pipelines, configured by a parameter dataclass.

A detector turns an `EventStream` into a cluster table (the whole time-stepping scheme: windows,
local clusters, matching to global clusters); a tracker turns a cluster table into a track
table; a pipeline turns a whole sequence (its events, its camera frames, or both: a
`SequenceInput`, never its ground truth) into a track table, for methods that are not a detector
followed by a tracker (frame-based PTV, end-to-end networks). Subclasses declare ``name``, a
``Params`` dataclass whose fields carry a unit and a one-line meaning (`param`), and implement one
method, ``_detect``, ``_track``, ``_filter`` or ``_run``; the public ``run`` validates what goes in and what
comes out, so a plugin cannot hand the runner a malformed table.

The contract between the two (docs/guide/plugins.md states the same):

- **A detector links.** It windows the events, finds clusters in each window and links them
  across windows (STELLA's global clusters): one ``cluster_id`` per particle for every window in
  which it was seen. Its rows are the cluster's events (``kind`` 'events', each at its own t) or
  one detection per window (``kind`` 'points': centroid t, x, y), in any order.
- **A tracker smooths.** It may assume the table passed `validate_clusters` (columns, dtypes,
  finite values, kinds) and that each ``cluster_id`` is one particle's chain; it estimates
  positions and velocities along each chain and returns tracks (`TRACK_COLUMNS`). The built-in
  trackers never join two clusters, so a detector that gives each window's cluster a new id
  gets one-sample tracks from every one of them: linking belongs in the detector.
- **A filter validates.** It takes a tracker's tracks (and may read the detector's clusters) and
  returns the tracks it keeps: samples or whole tracks it judges unreliable are removed.
- **A pipeline does both.** It declares the ``inputs`` it reads ('events', 'camera') and returns
  tracks (`TRACK_COLUMNS`) with one ``track_id`` per particle; the runner gives it only sequences
  that hold those inputs.

Examples
--------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class MyParams:
...     eps_px: float = param(4.0, "px", "neighbourhood radius")
>>> class MyDetector(Detector):
...     name = "mine"
...     Params = MyParams
...     def _detect(self, events):
...         return empty_table(CLUSTER_COLUMNS)
>>> MyDetector(eps_px=3).params.eps_px
3.0
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar, get_type_hints

import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.data.schema import CLUSTER_COLUMNS, empty_table, validate_clusters, validate_tracks
from stella_bench.errors import InvalidOutputError
from stella_bench.grid.search_space import Range

__all__ = [
    "INPUTS",
    "Detector",
    "Filter",
    "Pipeline",
    "Range",
    "SequenceInput",
    "Tracker",
    "check_fields",
    "checked_output",
    "describe_params",
    "measurements",
    "missing_inputs",
    "param",
]


def param(default: Any, unit: str, description: str, *, search: Range | None = None) -> Any:
    """A dataclass field with its unit ('' for none) and one-line meaning, for a ``Params`` class.

    ``search`` is the range `stella-bench tune` may try (`Range`); without one the parameter is
    held fixed when tuning."""
    metadata = {"unit": unit, "description": description}
    if search is not None:
        if not isinstance(search, Range):
            raise TypeError(f"search must be a Range; got {search!r}")
        metadata["search"] = search
    return dataclasses.field(default=default, metadata=metadata)


def check_fields(
    params: Any,
    *,
    positive: tuple[str, ...] = (),
    non_negative: tuple[str, ...] = (),
    at_least_one: tuple[str, ...] = (),
) -> None:
    """Range checks for a ``Params.__post_init__``; the message names the field and the value."""
    for rule, names, ok in (
        ("> 0", positive, lambda v: v > 0),
        (">= 0", non_negative, lambda v: v >= 0),
        (">= 1", at_least_one, lambda v: v >= 1),
    ):
        for name in names:
            value = getattr(params, name)
            if not ok(value):
                raise ValueError(f"{name} must be {rule}; got {value!r}")


def describe_params(params_cls: type) -> list[dict[str, Any]]:
    """Name, type, default, unit, description and tuning range of every field of a ``Params``
    dataclass (``range``: the `Range` as text, or None for a parameter tuning holds fixed)."""
    hints = get_type_hints(params_cls)
    rows = []
    for f in dataclasses.fields(params_cls):
        type_name = getattr(hints[f.name], "__name__", str(hints[f.name]))
        search = f.metadata.get("search")
        rows.append(
            {
                "name": f.name,
                "type": type_name,
                "default": f.default,
                "unit": f.metadata.get("unit", ""),
                "description": f.metadata.get("description", ""),
                "range": search.text(type_name) if isinstance(search, Range) else None,
            }
        )
    return rows


def _is_non_finite_text(text: str) -> bool:
    try:
        return not math.isfinite(float(text))
    except ValueError:
        return False


def _coerce(kind: str, owner: str, name: str, value: Any, expected: Any) -> Any:
    """Check ``value`` against the field's annotated type (float accepts int); name it on failure."""
    where = f"{kind} {owner!r} parameter {name!r}"
    if expected is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false; got {value!r}")
        return value
    if expected is float:
        if isinstance(value, str) and _is_non_finite_text(value):  # --set's 'inf': a number, not finite
            raise ValueError(f"{where} must be a finite number; got {value!r}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{where} must be a number; got {value!r}")
        if not math.isfinite(value):  # JSON's Infinity and NaN: every cell would fail on them
            raise ValueError(f"{where} must be a finite number; got {value!r}")
        return float(value)
    if expected is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer; got {value!r}")
        return value
    if isinstance(expected, type) and not isinstance(value, expected):
        raise ValueError(f"{where} must be a {expected.__name__}; got {value!r}")
    return value


def checked_output(kind: str, name: str, validate: Callable[[Any], Any], table: Any) -> Any:
    """``validate(table)``, its ``ValueError`` raised as `InvalidOutputError` naming the plugin."""
    try:
        return validate(table)
    except ValueError as exc:
        raise InvalidOutputError(f"{kind} {name!r} returned an invalid table: {exc}") from None


class _Configured(ABC):
    kind: ClassVar[str] = "plugin"
    name: ClassVar[str]
    description: ClassVar[str] = ""  # one line for listings
    Params: ClassVar[type]
    #: How far (relative) the metrics of this plugin's results may move from one CPU to another
    #: when nothing else changed; ``leaderboard --check`` allows that much on its rows. 0: none (the
    #: check's own 1e-9). A network's float32 convolutions run kernels chosen for the CPU's
    #: instruction set (oneDNN, MKL), which round differently, so the learned detectors set one.
    cross_cpu_rtol: ClassVar[float] = 0.0

    def __init__(self, **params: Any) -> None:
        hints = get_type_hints(self.Params)
        names = [f.name for f in dataclasses.fields(self.Params)]
        unknown = sorted(set(params) - set(names))
        if unknown:
            valid = ", ".join(names) or "none"
            raise ValueError(f"{self.kind} {self.name!r} has no parameter(s) {unknown}; valid: {valid}")
        values = {k: _coerce(self.kind, self.name, k, v, hints[k]) for k, v in params.items()}
        self.params = self.Params(**values)  # the dataclass's __post_init__ checks ranges

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params})"

    @classmethod
    def describe(cls) -> list[dict[str, Any]]:
        """The parameters with defaults and units (what ``stella-bench list`` prints)."""
        return describe_params(cls.Params)

    # Optional hooks: a plugin overrides what applies to it.

    @classmethod
    def unavailable_reason(cls) -> str | None:
        """Why the plugin cannot run on this machine (a missing optional dependency: one line
        with the command that installs it), or None. ``list`` shows it, ``--detectors all`` and
        ``demo`` leave such a plugin out and say why."""
        return None

    def fingerprint(self) -> str | None:
        """What identifies this instance beyond its parameters, part of its results' key (a
        learned detector: its weights' sha256, so retraining makes new results), or None."""
        return None


class Detector(_Configured):
    """Events in, cluster table out (`stella_bench.data.schema.CLUSTER_COLUMNS`)."""

    kind = "detector"
    #: Whether its positions already sit on the particle rather than ahead of it with the ON
    #: events (a detector trained on the ground truth); the conformance kit then runs the
    #: trackers without the position correction.
    corrects_lead: ClassVar[bool] = False
    #: A detector that learns overrides this with a classmethod ``train(dataset_dir, out, *,
    #: recipe=None, progress=True, restart=False)`` and gives ``recipe(settings)`` and
    #: ``training_settings()`` beside it: ``stella-bench train`` calls them. None: it does not learn.
    train: ClassVar[Callable[..., Any] | None] = None

    def run(self, events: EventStream) -> pd.DataFrame:
        """Detect clusters in ``events``; the result is validated before it is returned."""
        if not isinstance(events, EventStream):
            raise ValueError(f"detector {self.name!r} needs an EventStream; got {type(events).__name__}")
        if len(events) == 0:
            return empty_table(CLUSTER_COLUMNS)
        return checked_output("detector", self.name, validate_clusters, self._detect(events))

    @abstractmethod
    def _detect(self, events: EventStream) -> pd.DataFrame:
        """The detector's own work, on a non-empty stream."""


def measurements(clusters: pd.DataFrame) -> pd.DataFrame:
    """The rows a tracker measures: a cluster's detections (kind 'points') where it has any, else its
    events. A point detector may keep the events under its detections (kind 'events') in the same
    cluster, for the position correction; they are not measurements then."""
    is_point = (clusters["kind"] == "points").to_numpy()
    if not is_point.any():
        return clusters
    has_points = clusters["cluster_id"].isin(clusters.loc[is_point, "cluster_id"]).to_numpy()
    return clusters[is_point | ~has_points]


class Tracker(_Configured):
    """Cluster table in, track table out (`stella_bench.data.schema.TRACK_COLUMNS`)."""

    kind = "tracker"
    #: The tables it may share with the detection's other trackers in a grid run
    #: (`stella_bench.grid.shared`): the runner starts each table's first asker before the others.
    shared_tables: tuple[str, ...] = ()

    def run(self, clusters: pd.DataFrame, events: EventStream | None = None) -> pd.DataFrame:
        """Turn each cluster into track samples; the result is validated before it is returned."""
        validate_clusters(clusters)
        return checked_output("tracker", self.name, validate_tracks, self._track(clusters, events))

    @abstractmethod
    def _track(self, clusters: pd.DataFrame, events: EventStream | None) -> pd.DataFrame:
        """The tracker's own work (``clusters`` may be empty)."""


class Filter(_Configured):
    """Track table in, track table out: a validation step after a chain's tracker.

    A filter removes what it judges unreliable, samples or whole tracks, as STELLA's validation
    step does; it may read the chain's detections (``clusters``, the detector's table) and returns
    tracks (`TRACK_COLUMNS`). It runs only where a method names it (``run --filters``), so a
    chain without filters is the tracker's output unchanged.
    """

    kind = "filter"

    def run(self, tracks: pd.DataFrame, clusters: pd.DataFrame | None = None) -> pd.DataFrame:
        """Filter ``tracks``; the result is validated before it is returned."""
        validate_tracks(tracks)
        if len(tracks) == 0:
            return tracks
        return checked_output("filter", self.name, validate_tracks, self._filter(tracks, clusters))

    @abstractmethod
    def _filter(self, tracks: pd.DataFrame, clusters: pd.DataFrame | None) -> pd.DataFrame:
        """The filter's own work, on a non-empty track table."""


#: What a pipeline may read from a sequence, and how a sequence gets it.
INPUTS: dict[str, str] = {
    "events": "the event stream",
    "camera": "camera frames (generate the data set with --set camera=highspeed)",
}


class SequenceInput:
    """What a pipeline sees of one sequence: its events and camera frames, never its ground truth.

    Each source may be given as data or as a function that reads it on demand (the runner passes
    an open sequence file's readers, so a pipeline that reads the frames in blocks never holds
    them all).

    Parameters
    ----------
    name : str
        The sequence's name.
    width, height : int
        Sensor size in px (the camera sees the same pixel grid).
    duration_s : float
        Sequence length in s.
    events : EventStream or callable returning one, optional
    camera_frames : (n, height, width) uint16 ndarray, or callable (start, stop) -> such a block
        The camera's digital numbers.
    camera_t_us : (n,) float64 ndarray, optional
        Each camera frame's mid-exposure time, us (required with ``camera_frames``).
    camera_attrs : dict, optional
        The camera's settings (rate_hz, exposure_us, bits).
    """

    def __init__(
        self,
        name: str,
        width: int,
        height: int,
        duration_s: float,
        *,
        events: EventStream | Callable[[], EventStream] | None = None,
        camera_frames: np.ndarray | Callable[[int | None, int | None], np.ndarray] | None = None,
        camera_t_us: np.ndarray | None = None,
        camera_attrs: dict[str, Any] | None = None,
    ) -> None:
        if camera_frames is not None and camera_t_us is None:
            raise ValueError("camera_t_us must give each camera frame's mid-exposure time (us)")
        self.name, self.width, self.height, self.duration_s = name, int(width), int(height), float(duration_s)
        self._events = events
        self._frames = camera_frames
        self._t_us = None if camera_t_us is None else np.asarray(camera_t_us, np.float64)
        self.camera_attrs: dict[str, Any] = dict(camera_attrs or {})

    def __repr__(self) -> str:
        return f"SequenceInput({self.name!r}, inputs {sorted(self.inputs)})"

    @classmethod
    def from_file(cls, name: str, seq: Any) -> SequenceInput:
        """The inputs of an open `stella_bench.data.sequence.SequenceFile` (read while it is open)."""
        has_camera = seq.n_camera_frames > 0
        return cls(
            name,
            seq.width,
            seq.height,
            seq.duration_s,
            events=seq.events if seq.n_events > 0 else None,
            camera_frames=seq.camera_frames if has_camera else None,
            camera_t_us=seq.camera_t_us() if has_camera else None,
            camera_attrs=seq.camera_attrs if has_camera else None,
        )

    @property
    def inputs(self) -> frozenset[str]:
        """The names (of `INPUTS`) this sequence holds."""
        return frozenset(
            name for name, held in (("events", self._events), ("camera", self._frames)) if held is not None
        )

    def events(self) -> EventStream:
        """The event stream."""
        if self._events is None:
            raise ValueError(f"sequence {self.name!r} holds no events")
        return self._events() if callable(self._events) else self._events

    @property
    def n_camera_frames(self) -> int:
        return 0 if self._t_us is None else len(self._t_us)

    def camera_frames(self, start: int | None = None, stop: int | None = None) -> np.ndarray:
        """Camera frames ``start:stop``, uint16 (n, height, width), digital numbers."""
        if self._frames is None:
            raise ValueError(f"sequence {self.name!r} holds no camera frames; {INPUTS['camera']}")
        if callable(self._frames):
            return self._frames(start, stop)
        return self._frames[start:stop]

    def camera_t_us(self) -> np.ndarray:
        """Each camera frame's mid-exposure time, us (float64)."""
        if self._t_us is None:
            raise ValueError(f"sequence {self.name!r} holds no camera frames; {INPUTS['camera']}")
        return self._t_us


def missing_inputs(pipeline: Any, held: frozenset[str] | set[str]) -> list[str]:
    """The inputs ``pipeline`` (class or instance) declares that a sequence holding ``held`` lacks."""
    return [name for name in getattr(pipeline, "inputs", ("events",)) if name not in held]


class Pipeline(_Configured):
    """A whole sequence (`SequenceInput`) in, track table out (`TRACK_COLUMNS`).

    ``inputs`` names what it reads (keys of `INPUTS`); the runner runs it only on sequences that
    hold them, and its leaderboard row says which (a frame-based pipeline: the camera's settings).
    """

    kind = "pipeline"
    inputs: ClassVar[tuple[str, ...]] = ("events",)

    def run(self, sequence: SequenceInput) -> pd.DataFrame:
        """Track the particles of ``sequence``; the result is validated before it is returned."""
        if not isinstance(sequence, SequenceInput):
            raise ValueError(f"pipeline {self.name!r} needs a SequenceInput; got {type(sequence).__name__}")
        missing = missing_inputs(self, sequence.inputs)
        if missing:
            needs = "; ".join(INPUTS[m] for m in missing)
            raise ValueError(f"pipeline {self.name!r} needs {needs}: sequence {sequence.name!r} lacks it")
        return checked_output("pipeline", self.name, validate_tracks, self._run(sequence))

    @abstractmethod
    def _run(self, sequence: SequenceInput) -> pd.DataFrame:
        """The pipeline's own work, on a sequence that holds its inputs."""
