"""The units of work of a grid run and what a worker does with each.

A `DetectTask` runs one detector on one sequence and stores its cluster table; a `TrackTask` runs
one tracker on a stored detection (then the chain's filters, if it has any), scores the tracks
against the ground truth and stores the cell;
a `PipelineTask` runs one pipeline on one sequence, scores its tracks and stores the cell (it
needs no detection). All are plain data (picklable, executor-independent): the local process pool
and a Dask cluster run the same `execute`. A plugin's exception, a schema failure of its output or (set by the
executor) a timeout becomes the result's status; nothing a plugin does stops the grid.
"""

from __future__ import annotations

import inspect
import os
import resource
import time
import traceback
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench._machine import machine
from stella_bench._memory import release_free_memory
from stella_bench._version import __version__
from stella_bench.data._npz import save_npz
from stella_bench.data.dataset import open_dataset
from stella_bench.data.schema import SCORED_GROUND_TRUTH_COLUMNS, validate_clusters, validate_tracks
from stella_bench.data.sequence import flat_params
from stella_bench.data.track_parts import track_starts, whole_track_parts
from stella_bench.errors import DataFileError, InvalidOutputError
from stella_bench.grid.method import Method
from stella_bench.grid.plugin_spec import PluginSpec
from stella_bench.grid.plugins import Detector, Filter, Pipeline, SequenceInput, Tracker, checked_output
from stella_bench.grid.results import (
    commit_folder,
    file_digests,
    read_json,
    read_table_npz,
    write_json,
    write_table_npz,
)
from stella_bench.grid.shared import Ledger, sharing
from stella_bench.grid.warmup import warm_detector, warm_tracker

__all__ = [
    "DATA_STAGE",
    "PIPELINE",
    "CellTask",
    "DetectTask",
    "PipelineTask",
    "SequenceTask",
    "TrackTask",
    "execute",
    "input_label",
    "record_timeout",
    "write_cell_files",
]

DETECTION_FILE = "detection.json"
CELL_FILE = "cell.json"
#: A cell's tracks (left out under ``run --keep scores``), a detection's clusters, a cell's scores.
TRACKS_FILE = "tracks.npz"
CLUSTERS_FILE = "clusters.npz"
SCORES_FILE = "scores.npz"
#: The stage of an error raised while reading the data set (not a plugin's fault): `run` reports
#: such a failure and exits non-zero, naming the file.
DATA_STAGE = "data"
#: The stage name of a pipeline's work in a cell's timing and error records.
PIPELINE = "pipeline"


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


def _peak_rss_reset() -> bool:
    """Reset the kernel's peak-RSS mark for this process (Linux), so each stage reports its own."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _status_mb(field: str) -> float | None:
    """A memory figure of this process from /proc/self/status (Linux), in MiB; None elsewhere."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _peak_rss_mb() -> float:
    peak = _status_mb("VmHWM")
    if peak is not None:
        return peak
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # since the process started


class _Stage:
    """Wall and CPU seconds and peak RSS of one stage, which starts by handing the heap's free
    pages back (`release_free_memory`)."""

    def __enter__(self) -> _Stage:
        release_free_memory()
        self.rss_is_stage = _peak_rss_reset()
        self.start_rss_mb = _status_mb("VmRSS")  # what the worker held as the stage began
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()
        self.shared: dict[str, float] = {}
        return self

    def __exit__(self, *exc) -> None:
        self.wall_s = time.perf_counter() - self.wall0
        self.cpu_s = time.process_time() - self.cpu0
        self.peak_rss_mb = _peak_rss_mb()

    def charge(self, ledger: Ledger) -> None:
        """Make the stage's times what it costs alone: the shared tables it read count with the
        time their computation took, not the time spent waiting for and reading them."""
        if ledger.n_read or ledger.n_computed:
            self.shared = {"measured_wall_s": self.wall_s, "shared_wall_s": ledger.read_wall_s}
            self.wall_s += ledger.wall_adjust_s
            self.cpu_s += ledger.cpu_adjust_s

    def summary(self, n_in: int, what: str = "events") -> dict[str, Any]:
        """Timings, with the stage's input counted in ``what`` (``events``, ``track_rows``)."""
        return {
            **self.shared,  # a stage that read shared tables: what it took, and what it was charged
            "wall_s": self.wall_s,
            "cpu_s": self.cpu_s,
            f"{what}_in": int(n_in),
            f"{what}_per_s": n_in / self.wall_s if self.wall_s > 0 else None,
            "peak_rss_mb": self.peak_rss_mb,
            "peak_rss_scope": "stage" if self.rss_is_stage else "process",
            "start_rss_mb": self.start_rss_mb,
            "machine": machine(),  # the timings, and a learned detector's last bits, depend on it
        }


#: The grid's own folder: a failed cell's frames in it are the harness's (executors, tasks, the
#: plugin bases' validation), those after the last of them the plugin's.
_GRID = Path(__file__).resolve().parent


def plugin_traceback(exc: BaseException) -> str:
    """The traceback of ``exc`` from the first frame after the grid's own (the plugin's code and
    what it called), ending with the exception's line; only that line where the grid raised it
    (an invalid output, a fault of the data)."""
    frames = traceback.extract_tb(exc.__traceback__)
    in_grid = [i for i, f in enumerate(frames) if Path(f.filename).resolve().is_relative_to(_GRID)]
    own = frames[in_grid[-1] + 1 :] if in_grid else frames
    head = ["Traceback (the plugin's frames, most recent call last):\n"] if own else []
    lines = [*head, *traceback.format_list(own), *traceback.format_exception_only(type(exc), exc)]
    text = "".join(lines)
    return text if len(text) <= 4000 else "...\n" + text[-4000:]  # the end is where it failed


def _error(exc: BaseException, stage: str) -> dict[str, str]:
    lines = traceback.format_exception(type(exc), exc, exc.__traceback__)
    return {
        "stage": stage,
        "type": type(exc).__name__,
        "message": str(exc)[:2000],
        "traceback": "".join(lines[-12:])[-4000:],  # the end is where the plugin failed
        "plugin_traceback": plugin_traceback(exc),
    }


def _status_of(exc: BaseException) -> str:
    return "invalid" if isinstance(exc, InvalidOutputError) else "failed"


def _sequence_record(task: SequenceTask, kind: str) -> dict[str, Any]:
    """What every stored record names: its kind ('detection' or 'cell'), data set and sequence."""
    return {
        "kind": kind,
        "dataset": task.dataset,
        "sequence": task.sequence,
        "split": task.split,
        "version": __version__,
    }


def _detection_record(task: DetectTask) -> dict[str, Any]:
    """What identifies a detection."""
    return {
        **_sequence_record(task, "detection"),
        "detector": task.detector.to_dict(),
        "detector_label": task.detector.label,
    }


def _cell_record(task: CellTask) -> dict[str, Any]:
    """What a cell's record starts with: its method, the stages' parameters and the scoring."""
    stages = (
        {"pipeline": task.pipeline.to_dict(), "input": input_label(task.pipeline.inputs, {})}
        if isinstance(task, PipelineTask)
        else {
            "detector": task.detector.to_dict(),
            "tracker": task.tracker.to_dict(),
            **({"filters": [f.to_dict() for f in task.filters]} if task.filters else {}),
        }
    )
    return {
        **_sequence_record(task, "cell"),
        "method": task.method.record(),
        **stages,
        "scoring": task.scoring,
    }


def _run_detection(task: DetectTask) -> dict[str, Any]:
    _forget_truth()
    record = _detection_record(task)
    clusters = None
    n_events = 0
    stage = DATA_STAGE
    try:
        events = _kept_sequence(task, {}).events
        n_events = len(events)
        stage = "loading"
        detector = task.detector.instantiate()
        warmup_s = warm_detector(task.detector)  # compiling and first loads: not the stage's work
        stage = "detection"
        with _Stage() as timing:
            clusters = detector.run(events)
            if not isinstance(detector, Detector):  # our base class's run() validated already
                clusters = checked_output("detector", task.detector.label, validate_clusters, clusters)
        record.update(
            status="ok", timing=timing.summary(n_events), n_clusters=int(clusters["cluster_id"].nunique())
        )
        if warmup_s is not None:
            record["timing"]["warmup_s"] = warmup_s
    except Exception as exc:
        record.update(status=_status_of(exc), error=_error(exc, stage))
        clusters = None
    record["events_in"] = n_events

    def write(folder: Path) -> None:
        if clusters is not None:
            write_table_npz(folder / CLUSTERS_FILE, clusters)
        record["files"] = file_digests(folder)
        write_json(folder / DETECTION_FILE, record)

    commit_folder(Path(task.path), write, replace=task.replace)
    return {"status": record["status"]}


def _rotation_rate_hz(attrs: dict[str, Any]) -> float | None:
    """A disc sequence's rotation rate in Hz (generated, or fitted by disc-gt); None for others."""
    params = flat_params(attrs.get("params") or {})
    if params.get("scene") == "disc":
        return float(params["disc_rate_hz"])
    fitted = params.get("disc_gt")
    return float(fitted["rate_hz"]) if isinstance(fitted, dict) else None


def _sequence_extras(seq) -> dict[str, Any]:
    """What a cell's record notes of its open sequence: the rotation rate (a disc) and duration (s)."""
    return {"disc_rate_hz": _rotation_rate_hz(seq.attrs), "duration_s": seq.duration_s}


def _truth(seq, record: dict[str, Any]) -> tuple[Any, Any]:
    """What scoring a cell needs from its open sequence, the ground truth and |U^| (px/s); the
    sequence's extras (`_sequence_extras`) go into the cell's record."""
    record.update(_sequence_extras(seq))
    return seq.ground_truth(), seq.attrs.get("peak_velocity_px_s")


@dataclass
class _KeptSequence:
    """What the cells of one sequence share: its events, |U^| (px/s), the record's extras (rate,
    duration) and, once the first cell has scored, its ground truth on the evaluation grid."""

    key: tuple
    events: Any
    peak: Any
    extras: dict[str, Any]
    truth: Any = None  # a TruthOnGrid


#: The sequence of the cells this process ran last (one at most).
_kept: list[_KeptSequence] = []


def _kept_sequence(task: SequenceTask, record: dict[str, Any]) -> _KeptSequence:
    """The task's sequence: read, or kept from the worker's previous task; ``record`` (a cell's)
    gets the extras.

    A grid runs a detection's cells one after another, each on the same sequence (twelve trackers
    each, for a full abc sequence of 10 M events and 7 M ground-truth rows: 0.4-2.4 s to read and
    1.2 s to resample). The worker keeps the last sequence's events, and its ground truth as
    scoring needs it (a tenth of the table's 560 MB), for the next cell; a detection reads its
    events here too, so that the cells after it on its worker, and the sequence's next detection,
    need not read them again. They are keyed by the file's path, size and modification time, so
    a rewritten file is read again. The events are read-only views, and scoring does not change
    the truth. A worker holds one sequence at a time: another sequence's are dropped before it is
    read, and a detection drops the kept ground truth (`_forget_truth`), which it does not need."""
    dataset = open_dataset(task.dataset_dir)
    with dataset.open(task.sequence) as seq:  # opening checks the file (a fault of the data is named)
        stat = os.stat(seq.path)
        key = (os.path.realpath(seq.path), stat.st_size, stat.st_mtime_ns)
        if not _kept or _kept[0].key != key:
            _forget_inputs()
            peak = seq.attrs.get("peak_velocity_px_s")
            _kept.append(_KeptSequence(key, seq.events(), peak, _sequence_extras(seq)))
    record.update(_kept[0].extras)
    return _kept[0]


#: Rows of a ground truth read at a time to put it on the evaluation grid (`_truth_on_grid_of`).
GROUND_TRUTH_PART_ROWS = 1_000_000


def _truth_on_grid_of(task: TrackTask, eval_dt_s: float):
    """The cell's sequence's ground truth on the evaluation grid (None where the file has none).

    Only the scored columns are read (a full abc table's 12 columns are 580-750 MB, these 370-470
    MB), and a table sorted by track id is read `GROUND_TRUTH_PART_ROWS` rows at a time, whole
    tracks to a part (`metrics.truth_on_grid_parts`, the same bit for bit): the first cell of a
    sequence then peaks at the worker's base plus about 130 MB for the table's (track_id, t)
    keys, instead of plus the whole table and its resampling's temporaries (600 MB on a 13 M-event
    sequence), with the cell's events and tracks already held."""
    from stella_bench.metrics import truth_on_grid, truth_on_grid_parts

    with open_dataset(task.dataset_dir).open(task.sequence) as seq:
        if not seq.has_ground_truth:
            return None
        columns = [c for c in seq.ground_truth_columns if c in SCORED_GROUND_TRUTH_COLUMNS]
        keys = seq.ground_truth(["track_id", "t"])
        track_id, t = keys["track_id"].to_numpy(), keys["t"].to_numpy()
        del keys
        if not _parts_apply(track_id, t):  # small, unsorted or invalid: as one table (errors named)
            del track_id, t
            return truth_on_grid(seq.ground_truth(columns), eval_dt_s)
        bounds = whole_track_parts(track_starts(track_id), GROUND_TRUTH_PART_ROWS)
        t_range_s = (t.min(), t.max())
        del track_id, t
        parts = (seq.ground_truth(columns, slice(a, b)) for a, b in bounds)
        return truth_on_grid_parts(parts, t_range_s, eval_dt_s)


def _parts_apply(track_id: np.ndarray, t: np.ndarray) -> bool:
    """Whether a ground truth can be read in parts of whole tracks: larger than one part, track
    ids of an integer dtype and non-decreasing, times finite."""
    return (
        len(track_id) > GROUND_TRUTH_PART_ROWS
        and track_id.dtype.kind in "iu"
        and t.dtype.kind == "f"
        and bool(np.all(track_id[1:] >= track_id[:-1]))
        and bool(np.isfinite(t).all())
    )


def _forget_inputs() -> None:
    _kept.clear()


def _forget_truth() -> None:
    """Drop the kept sequence's ground truth (a detection's stage holds only the events)."""
    if _kept:
        _kept[0].truth = None


def _eval_dt_s(task: TrackTask) -> float:
    from stella_bench.metrics.evaluate import evaluate

    return task.scoring.get("eval_dt_s", inspect.signature(evaluate).parameters["eval_dt_s"].default)


def _run_cell(task: TrackTask) -> dict[str, Any]:
    record = _cell_record(task)
    detection = read_json(Path(task.detection_path) / DETECTION_FILE)
    record["timing"] = {"detection": detection.get("timing")}
    record["events_in"] = detection.get("events_in", 0)
    tracks = scores = None
    if detection["status"] != "ok":
        error = dict(detection.get("error") or {"message": f"detection {detection['status']}"})
        if error.get("stage") != DATA_STAGE:  # a fault of the data stays one: run exits non-zero
            error["stage"] = "detection"
        record.update(status=detection["status"], error=error)
    else:
        stage = "loading"
        try:
            clusters = read_table_npz(Path(task.detection_path) / CLUSTERS_FILE)
            stage = DATA_STAGE
            kept = _kept_sequence(task, record)
            events = kept.events
            stage = "loading"
            tracker = task.tracker.instantiate()
            warmup_s = warm_tracker(task.tracker, task.detector)  # not the stage's work
            stage = "tracking"
            with _Stage() as timing, sharing(task.shared_path) as ledger:
                tracks = tracker.run(clusters, events)
                if not isinstance(tracker, Tracker):  # our base class's run() validated already
                    tracks = checked_output("tracker", task.tracker.label, validate_tracks, tracks)
            timing.charge(ledger)
            record["timing"]["tracking"] = timing.summary(len(events))
            if warmup_s is not None:
                record["timing"]["tracking"]["warmup_s"] = warmup_s
            record["n_cluster_rows"] = len(clusters)
            if task.filters:
                stage = "filtering"
                filters = [spec.instantiate() for spec in task.filters]
                n_in = len(tracks)
                with _Stage() as timing:
                    for spec, flt in zip(task.filters, filters, strict=True):
                        tracks = flt.run(tracks, clusters)
                        if not isinstance(flt, Filter):  # our base class's run() validated already
                            tracks = checked_output("filter", spec.label, validate_tracks, tracks)
                record["timing"]["filtering"] = timing.summary(n_in, "track_rows")
            del clusters  # not needed to score: out of the scoring stage's memory
            stage = DATA_STAGE
            dt = _eval_dt_s(task)
            stage = "scoring"
            with _Stage() as timing:
                if kept.truth is None or kept.truth.eval_dt_s != dt:  # the sequence's first cell
                    kept.truth = _truth_on_grid_of(task, dt)
                scores = _score(task, tracks, kept.truth, kept.peak)
            record["timing"]["scoring"] = timing.summary(len(tracks), "track_rows")
            record.update(status="ok", metrics=scores.metrics, n_track_rows=len(tracks))
        except Exception as exc:
            stage = DATA_STAGE if isinstance(exc, DataFileError) else stage  # the ground truth's read
            record.update(status=_status_of(exc), error=_error(exc, stage))
            scores = None
    _write_cell(task, record, tracks, scores)
    return {"status": record["status"]}


def _score(task, tracks, gt, peak):
    """The sequence's scores of ``tracks`` (ValueError where it cannot be scored)."""
    from stella_bench.metrics import evaluate  # scoring is a subpackage: imported where it is used

    if gt is None:
        raise ValueError(f"sequence {task.sequence!r} has no ground truth to score against")
    if peak is None:
        raise ValueError(f"sequence {task.sequence!r} records no peak_velocity_px_s")
    return evaluate(tracks, gt, peak_velocity_px_s=float(peak), **task.scoring)


def _run_pipeline(task: PipelineTask) -> dict[str, Any]:
    _forget_inputs()
    record = _cell_record(task)  # its input: the camera's settings once it is read
    record["timing"] = {}
    record["events_in"] = 0
    tracks = scores = None
    stage = DATA_STAGE
    try:
        dataset = open_dataset(task.dataset_dir)
        with dataset.open(task.sequence) as seq:
            gt, peak = _truth(seq, record)
            sequence = SequenceInput.from_file(task.sequence, seq)
            stage = "loading"
            pipeline = task.pipeline.instantiate()
            inputs = task.pipeline.inputs
            record["input"] = input_label(inputs, sequence.camera_attrs)
            stage = PIPELINE
            with _Stage() as timing:
                tracks = pipeline.run(sequence)
                if not isinstance(pipeline, Pipeline):  # our base class's run() validated already
                    tracks = checked_output("pipeline", task.pipeline.label, validate_tracks, tracks)
        n_in = seq.n_events if "events" in inputs else sequence.n_camera_frames
        record["events_in"] = seq.n_events if "events" in inputs else 0
        record["timing"][PIPELINE] = timing.summary(n_in, "events" if "events" in inputs else "frames")
        stage = "scoring"
        with _Stage() as timing:
            scores = _score(task, tracks, gt, peak)
        record["timing"]["scoring"] = timing.summary(len(tracks), "track_rows")
        record.update(status="ok", metrics=scores.metrics, n_track_rows=len(tracks))
    except Exception as exc:
        # The sequence file failing while the pipeline reads it is a fault of the data, not of the
        # pipeline: `run` reports it and exits non-zero.
        stage = DATA_STAGE if isinstance(exc, DataFileError) else stage
        record.update(status=_status_of(exc), error=_error(exc, stage))
        scores = None
    _write_cell(task, record, tracks, scores)
    return {"status": record["status"]}


def _write_cell(task, record: dict[str, Any], tracks, scores) -> None:
    """Store a cell: its tracks (where kept) and scores where it has them, and its record."""
    tracks = tracks if task.keep_tracks else None
    commit_folder(
        Path(task.path), lambda folder: write_cell_files(folder, record, tracks, scores), replace=task.replace
    )


def write_cell_files(folder: Path, record: dict[str, Any], tracks, scores) -> None:
    """A cell's files in ``folder`` (being committed, `commit_folder`): its tracks and its scores
    and metrics where it has them (None: not stored), then its record, listing their digests. The
    grid's cells and submitted results (`stella_bench.grid.external`) are stored alike."""
    if tracks is not None:
        write_table_npz(folder / TRACKS_FILE, tracks)
    if scores is not None:
        save_scores(folder / SCORES_FILE, scores)
        write_json(folder / "metrics.json", scores.metrics)
    record["files"] = file_digests(folder)
    write_json(folder / CELL_FILE, record)


def save_scores(path: Path, scores) -> None:
    """A `SequenceScores`' statistics and per-pair errors as ``.npz`` (what exact pooling needs)."""
    arrays = {f"stats/{k}": np.asarray(v, np.float64) for k, v in scores.stats.items()}
    arrays.update({f"errors/{k}": np.asarray(v, np.float32) for k, v in scores.errors.items()})
    with open(path, "wb") as f:
        save_npz(f, arrays)


def load_scores(folder: str | os.PathLike):
    """The `SequenceScores` of a stored ``ok`` cell."""
    from stella_bench.metrics import SequenceScores

    folder = Path(folder)
    stats, errors = {}, {}
    with np.load(folder / SCORES_FILE, allow_pickle=False) as data:
        for key in data.files:  # each member read once: a leaderboard reads 2016 of these files
            if key.startswith("stats/"):
                value = data[key]
                stats[key[6:]] = value if value.ndim else float(value)
            elif key.startswith("errors/"):
                errors[key[7:]] = data[key]
    metrics = read_json(folder / "metrics.json")
    metrics = {k: (float("nan") if v is None else v) for k, v in metrics.items()}
    return SequenceScores(metrics=metrics, stats=stats, errors=errors)


def execute(task: SequenceTask) -> dict[str, Any]:
    """Run one task and store its result; returns ``{"status": ...}``."""
    if isinstance(task, DetectTask):
        return _run_detection(task)
    if isinstance(task, PipelineTask):
        return _run_pipeline(task)
    return _run_cell(task)


def record_timeout(task: SequenceTask, timeout_s: float, note: str = "") -> None:
    """Store ``timeout`` (or, with ``note``, ``failed``) as the task's result when the executor had
    to stop it: past its time limit, or its worker died."""
    status = "failed" if note else "timeout"
    message = note or f"ran longer than the timeout of {timeout_s:g} s and was stopped"
    stage = {DetectTask: "detection", TrackTask: "tracking", PipelineTask: PIPELINE}[type(task)]
    error = {"stage": stage, "type": status, "message": message}
    if isinstance(task, DetectTask):
        record = {**_detection_record(task), "status": status, "error": error, "events_in": 0}
        name = DETECTION_FILE
    else:
        record = {**_cell_record(task), "status": status, "error": error, "timing": {}}
        name = CELL_FILE
    commit_folder(Path(task.path), lambda f: write_json(f / name, record), replace=True)
