"""What a worker does with each task (`execute`): run its plugin, time the stage, score the
tracks and store the result. A plugin's exception, a schema failure of its output or (set by the
executor) a timeout becomes the result's status (`record_timeout`); nothing a plugin does stops
the grid."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

from stella_bench._version import __version__
from stella_bench.data.dataset import open_dataset
from stella_bench.data.schema import validate_clusters, validate_tracks
from stella_bench.errors import DataFileError
from stella_bench.grid.plugins import Detector, Filter, Pipeline, SequenceInput, Tracker, checked_output
from stella_bench.grid.results import (
    commit_folder,
    file_digests,
    read_json,
    read_table_npz,
    write_json,
    write_table_npz,
)
from stella_bench.grid.shared import sharing
from stella_bench.grid.warmup import warm_detector, warm_tracker

from .cache import CACHE, sequence_extras, truth_on_grid_of
from .cells import CELL_FILE, CLUSTERS_FILE, DETECTION_FILE, write_cell
from .definitions import CellTask, DetectTask, PipelineTask, SequenceTask, TrackTask, input_label
from .stages import DATA_STAGE, PIPELINE, Stage, error_record, status_of

__all__ = ["execute", "record_timeout"]


#: Each plugin kind's base class and the schema of what its ``run`` returns.
_OUTPUTS = {
    "detector": (Detector, validate_clusters),
    "tracker": (Tracker, validate_tracks),
    "filter": (Filter, validate_tracks),
    "pipeline": (Pipeline, validate_tracks),
}


def _checked(spec, plugin, table):
    """``table`` as ``plugin`` (configured by ``spec``) returned it, checked against its kind's
    schema (`checked_output`) unless the plugin's base class's ``run`` did that already."""
    base, validate = _OUTPUTS[spec.kind]
    return table if isinstance(plugin, base) else checked_output(spec.kind, spec.label, validate, table)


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
    CACHE.forget_truth()
    record = _detection_record(task)
    clusters = None
    n_events = 0
    stage = DATA_STAGE
    try:
        events = CACHE.sequence(task, {}).events
        n_events = len(events)
        stage = "loading"
        detector = task.detector.instantiate()
        warmup_s = warm_detector(task.detector)  # compiling and first loads: not the stage's work
        stage = "detection"
        with Stage() as timing:
            clusters = _checked(task.detector, detector, detector.run(events))
        record.update(
            status="ok", timing=timing.summary(n_events), n_clusters=int(clusters["cluster_id"].nunique())
        )
        if warmup_s is not None:
            record["timing"]["warmup_s"] = warmup_s
    except Exception as exc:
        record.update(status=status_of(exc), error=error_record(exc, stage))
        clusters = None
    record["events_in"] = n_events

    def write(folder: Path) -> None:
        if clusters is not None:
            write_table_npz(folder / CLUSTERS_FILE, clusters)
        record["files"] = file_digests(folder)
        write_json(folder / DETECTION_FILE, record)

    commit_folder(Path(task.path), write, replace=task.replace)
    return {"status": record["status"]}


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
            kept = CACHE.sequence(task, record)
            events = kept.events
            stage = "loading"
            tracker = task.tracker.instantiate()
            warmup_s = warm_tracker(task.tracker, task.detector)  # not the stage's work
            stage = "tracking"
            with Stage() as timing, sharing(task.shared_path) as ledger:
                tracks = _checked(task.tracker, tracker, tracker.run(clusters, events))
            timing.charge(ledger)
            record["timing"]["tracking"] = timing.summary(len(events))
            if warmup_s is not None:
                record["timing"]["tracking"]["warmup_s"] = warmup_s
            record["n_cluster_rows"] = len(clusters)
            if task.filters:
                stage = "filtering"
                filters = [spec.instantiate() for spec in task.filters]
                n_in = len(tracks)
                with Stage() as timing:
                    for spec, flt in zip(task.filters, filters, strict=True):
                        tracks = _checked(spec, flt, flt.run(tracks, clusters))
                record["timing"]["filtering"] = timing.summary(n_in, "track_rows")
            del clusters  # not needed to score: out of the scoring stage's memory
            stage = DATA_STAGE
            dt = _eval_dt_s(task)
            stage = "scoring"
            with Stage() as timing:
                if kept.truth is None or kept.truth.eval_dt_s != dt:  # the sequence's first cell
                    kept.truth = truth_on_grid_of(task, dt)
                scores = _score(task, tracks, kept.truth, kept.peak)
            record["timing"]["scoring"] = timing.summary(len(tracks), "track_rows")
            record.update(status="ok", metrics=scores.metrics, n_track_rows=len(tracks))
        except Exception as exc:
            stage = DATA_STAGE if isinstance(exc, DataFileError) else stage  # the ground truth's read
            record.update(status=status_of(exc), error=error_record(exc, stage))
            scores = None
    write_cell(task, record, tracks, scores)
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
    CACHE.forget()
    record = _cell_record(task)  # its input: the camera's settings once it is read
    record["timing"] = {}
    record["events_in"] = 0
    tracks = scores = None
    stage = DATA_STAGE
    try:
        dataset = open_dataset(task.dataset_dir)
        with dataset.open(task.sequence) as seq:
            record.update(sequence_extras(seq))
            gt, peak = seq.ground_truth(), seq.attrs.get("peak_velocity_px_s")
            sequence = SequenceInput.from_file(task.sequence, seq)
            stage = "loading"
            pipeline = task.pipeline.instantiate()
            inputs = task.pipeline.inputs
            record["input"] = input_label(inputs, sequence.camera_attrs)
            stage = PIPELINE
            with Stage() as timing:
                tracks = _checked(task.pipeline, pipeline, pipeline.run(sequence))
        n_in = seq.n_events if "events" in inputs else sequence.n_camera_frames
        record["events_in"] = seq.n_events if "events" in inputs else 0
        record["timing"][PIPELINE] = timing.summary(n_in, "events" if "events" in inputs else "frames")
        stage = "scoring"
        with Stage() as timing:
            scores = _score(task, tracks, gt, peak)
        record["timing"]["scoring"] = timing.summary(len(tracks), "track_rows")
        record.update(status="ok", metrics=scores.metrics, n_track_rows=len(tracks))
    except Exception as exc:
        # The sequence file failing while the pipeline reads it is a fault of the data, not of the
        # pipeline: `run` reports it and exits non-zero.
        stage = DATA_STAGE if isinstance(exc, DataFileError) else stage
        record.update(status=status_of(exc), error=error_record(exc, stage))
        scores = None
    write_cell(task, record, tracks, scores)
    return {"status": record["status"]}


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
