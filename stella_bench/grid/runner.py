"""Run the grid: data set x sequences x (detectors x trackers, and pipelines), resumable, into a
results store.

`plan_grid` turns names into tasks, skipping every result already stored (unless ``force``);
`run_grid` runs them on an executor with a progress bar over cells. Detection is the expensive
stage: it runs once per (sequence, detector, parameters) and every tracker reuses it. A pipeline
(`stella_bench.grid.plugins.Pipeline`) makes its cell in one task, on the sequences that hold its
inputs.
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stella_bench._progress import progress_bar
from stella_bench._validation import check_choice, check_count
from stella_bench.data.dataset import open_dataset
from stella_bench.data.schema import SPLITS
from stella_bench.errors import DataFileError
from stella_bench.grid.executors import check_executor, run_dask, run_local
from stella_bench.grid.method import Method
from stella_bench.grid.plugin_spec import PluginSpec, resolve_plugin
from stella_bench.grid.plugins import INPUTS, missing_inputs
from stella_bench.grid.registry import PLUGIN_REGISTRIES, TRACKERS
from stella_bench.grid.results import ResultsStore, read_json, remove_folder, stored_record
from stella_bench.grid.tasks import (
    CELL_FILE,
    DATA_STAGE,
    DETECTION_FILE,
    TRACKS_FILE,
    DetectTask,
    PipelineTask,
    TrackTask,
)

__all__ = [
    "DEFAULT_SCORING",
    "KEEP_CHOICES",
    "GridPlan",
    "StoredResultWarning",
    "available_names",
    "check_run_options",
    "data_faults",
    "failure_reports",
    "left_out",
    "plan_grid",
    "resolve_names",
    "run_grid",
    "split_entries",
]

#: The evaluation parameters every cell is scored with (`stella_bench.metrics.evaluate`'s defaults).
DEFAULT_SCORING: dict[str, Any] = {"gate_px": 5.0, "eval_dt_s": 1e-3, "outlier_factor": 2.5}
SPLIT_CHOICES = (*SPLITS, "all")
#: What a run stores (`plan_grid`'s ``keep``): everything, or only what a leaderboard reads.
KEEP_CHOICES = ("all", "scores")


def resolve_names(kind: str, names: str | list[str], sets: dict[tuple[str, str], dict]) -> list[PluginSpec]:
    """Plugin specs for ``names`` ('all', 'none', a comma-separated string or a list) with their
    ``--set`` overrides. A ``--set`` for a plugin that is not in the run is refused (a typo would
    otherwise silently run the defaults)."""
    registry = PLUGIN_REGISTRIES[kind]
    if isinstance(names, str):
        if names == "all":
            names = available_names(registry)
        elif names == "none":
            names = []
        else:
            names = [n.strip() for n in names.split(",") if n.strip()]
            if not names:
                raise ValueError(f"no {kind}s given; name them, or pass 'all' or 'none'")
    specs = [resolve_plugin(kind, n, sets.get((kind, n), {})) for n in dict.fromkeys(names)]
    for set_kind, set_name in sets:
        if set_kind == kind and set_name not in names:
            raise ValueError(f"--set {kind}.{set_name}...: {set_name!r} is not among the {kind}s of this run")
    return specs


def left_out(kind: str) -> list[tuple[str, str]]:
    """The registered plugins of ``kind`` that 'all' leaves out here, each with why (a one-line
    reason naming the command that installs what it lacks)."""
    registry = PLUGIN_REGISTRIES[kind]
    return [(n, reason) for n in registry.names() if (reason := registry.unavailable(n)) is not None]


def available_names(registry) -> list[str]:
    """The registered names that can run here: 'all' leaves out a plugin whose optional dependency
    is missing (`stella-bench list` says which and how to install it) rather than failing the run."""
    return [n for n in registry.names() if registry.unavailable(n) is None]


@dataclass
class GridPlan:
    """The tasks of a run and what was found already done."""

    store: ResultsStore
    detections: list[DetectTask]
    cells: list[TrackTask | PipelineTask]
    cell_paths: list[Path]  # every cell of the grid, done or to do
    n_cached_cells: int = 0
    n_cached_detections: int = 0
    sequences: list[str] = field(default_factory=list)
    #: (sequence, pipeline label, the inputs it lacks): pipelines left out where the data cannot feed them.
    unfed: list[tuple[str, str, list[str]]] = field(default_factory=list)
    #: `KEEP_CHOICES`: with 'scores', `run_grid` deletes each detection once its cells are stored.
    keep: str = "all"


def split_entries(dataset, split: str) -> list:
    """The sequence entries of ``split`` ('all': every one) of an open data set.

    Raises
    ------
    ValueError
        When the split is empty, naming the splits the data set has and the ``--split`` to pass.
    """
    entries = dataset.sequences(None if split == "all" else split)
    if not entries:
        held = {s: len(dataset.sequences(s)) for s in SPLITS if dataset.sequences(s)}
        there = ", ".join(f"{s} ({n})" for s, n in held.items()) or "no sequences at all"
        hint = "".join(f"--split {s} or " for s in held)
        raise ValueError(
            f"data set {dataset.manifest.name!r} has no sequence in split {split!r}; it has {there}: "
            f"pass {hint}--split all"
        )
    return entries


def plan_grid(
    dataset_dir: str | os.PathLike,
    out: str | os.PathLike,
    detectors: list[PluginSpec],
    trackers: list[PluginSpec],
    *,
    pipelines: list[PluginSpec] = (),
    pairs: list[tuple[PluginSpec, PluginSpec]] = (),
    filter_chains: list[tuple[PluginSpec, ...]] = ((),),
    require_inputs: bool = False,
    split: str = "test",
    n_sequences: int | None = None,
    force: bool = False,
    scoring: dict[str, Any] | None = None,
    keep_failed: bool = False,
    verify: bool = False,
    progress: bool = False,
    settings: dict[str, Any] | None = None,
    keep: str = "all",
) -> GridPlan:
    """The tasks that make the grid's missing results (all of them with ``force``).

    Parameters
    ----------
    dataset_dir, out : path
        The data set and the results folder.
    detectors, trackers : list of PluginSpec
        From `resolve_names`: every detector runs with every tracker.
    pipelines : list of PluginSpec
        From `resolve_names`: each runs alone, on the sequences that hold its inputs.
    pairs : list of (detector, tracker) or (detector, tracker, filters) PluginSpec
        Chains run beside the grid (a tuned configuration: its detector's parameters were tuned
        with that tracker alone). A pair, or a triple without filters, runs with each of
        ``filter_chains``; a triple with filters with its own only (they were tuned with it).
    filter_chains : list of tuples of PluginSpec
        The filters each of the grid's pairs runs with after its tracker, one method per tuple
        (each from `resolve_names`, applied in order); the default, one empty tuple, runs each
        pair unfiltered. ``run --filters A,B`` gives ``[(), (A, B)]``: the pair alone and filtered.
    require_inputs : bool
        Refuse (rather than leave out, listed in ``GridPlan.unfed``) a pipeline on a sequence that
        lacks its inputs: for pipelines the user named.
    split : str
        'train', 'val', 'test' or 'all'.
    n_sequences : int, optional
        Only the first n sequences of the split (in manifest order).
    force : bool
        Redo every result, and take over a results folder of another data set.
    keep_failed : bool
        Reuse stored results that failed, timed out or were invalid (by default they run again:
        the fault may have been fixed). A damaged stored result always runs again, with a
        `StoredResultWarning`.
    verify : bool
        Hash every sequence file against the manifest, and every stored result's files against
        their record, not only those whose size or modification time changed
        (`ResultsStore.check_sequences`, `stored_record`).

    settings : dict, optional
        A settings table (`stella_bench.grid.settings`) used instead of the preset's: a sweep that
        chooses them runs candidates this way. ``{}`` runs the plugins' defaults.
    keep : {'all', 'scores'}
        'all': every cell stores its tracks (for ``show``) and every detection its clusters (for
        more trackers later). 'scores': a cell stores only its scores and metrics, all that a
        leaderboard reads, and `run_grid` deletes each detection once every cell of the run that
        reads it is stored. A full abc cell then takes 4-6 MB instead of 17-19, and no 263 MB
        detection cache stays: the 28-sequence test split's 2016 cells took 8.5 GB, not an
        estimated 66.
        A stored cell without tracks is reused under 'scores' and run again under 'all'.

    Where the data set's preset recommends settings, each sequence's detector and tracker specs
    get them under their own values.
    """
    check_choice("split", split, SPLIT_CHOICES)
    check_choice("keep", keep, KEEP_CHOICES)
    if n_sequences is not None:
        check_count("sequences", n_sequences)
    scoring = {**DEFAULT_SCORING, **(scoring or {})}
    dataset = open_dataset(dataset_dir)
    entries = split_entries(dataset, split)[:n_sequences]
    _check_ground_truth(dataset, entries)
    chains = [tuple(chain) for chain in filter_chains]
    if not chains:
        raise ValueError("filter_chains must hold at least one chain of filters (an empty one: none)")
    combos = _detector_trackers(detectors, trackers, pairs, chains)
    if not combos and not pipelines:
        raise ValueError("nothing to run: give detectors and trackers, or pipelines")
    fed, unfed = _feed_pipelines(dataset, entries, pipelines, require_inputs)
    if not combos and not any(fed.values()):
        needs = "; ".join(sorted({INPUTS[m] for *_, missing in unfed for m in missing}))
        raise ValueError(
            f"nothing to run: no sequence of split {split!r} holds what the pipelines need ({needs})"
        )
    # The settings table once for every sequence: the given one (checked here, at the boundary) or
    # the preset's (`stella_bench.grid.settings`, imported here, where tests may replace it).
    from .settings import check_settings, preset_settings

    if settings is not None:
        check_settings(settings, "settings")
    table = preset_settings(dataset.manifest.preset) if settings is None else settings
    store = ResultsStore(out, dataset_dir, force=force)
    store.check_sequences(dataset, entries, verify=verify, progress=progress)
    ds = {"name": store.dataset_name, "manifest_sha256": store.manifest_sha256}
    plan = GridPlan(store, [], [], [], sequences=[e.name for e in entries], unfed=unfed, keep=keep)
    keep_tracks = keep == "all"
    for entry in entries:
        where = {
            "dataset_dir": str(dataset.path.resolve()),
            "dataset": ds,
            "sequence": entry.name,
            "split": entry.split,
        }
        cell_options = {"scoring": scoring, "keep_tracks": keep_tracks}
        for spec in fed[entry.name]:
            identity = store.pipeline_cell_identity(entry.name, spec, scoring)
            cell_path = store.cell_path(entry.name, Method.pipeline(spec.label), identity)
            plan.cell_paths.append(cell_path)
            if not force and _reusable(cell_path, CELL_FILE, keep_failed, verify, keep_tracks):
                plan.n_cached_cells += 1
                continue
            replace = force or cell_path.exists()
            plan.cells.append(
                PipelineTask(**where, path=str(cell_path), replace=replace, pipeline=spec, **cell_options)
            )
        for det, det_trackers in _with_dataset_settings(dataset, entry, combos, table, settings is not None):
            det_path = store.detection_path(entry.name, det)
            pending = []
            for trk, trk_chains in _sharing_order(det_trackers):
                for chain in trk_chains:
                    identity = store.cell_identity(entry.name, det, trk, scoring, chain)
                    method = Method.chain(det.label, trk.label, [f.label for f in chain])
                    cell_path = store.cell_path(entry.name, method, identity)
                    plan.cell_paths.append(cell_path)
                    if not force and _reusable(cell_path, CELL_FILE, keep_failed, verify, keep_tracks):
                        plan.n_cached_cells += 1
                        continue
                    pending.append((trk, chain, cell_path))
            # A table only one of the cells to run asks for is not worth storing (a tuning trial's).
            shares = _share_tables([t for t, *_ in pending])
            shared_path = str(store.shared_path(det_path)) if shares else None
            for trk, chain, cell_path in pending:
                plan.cells.append(
                    TrackTask(
                        **where,
                        path=str(cell_path),
                        replace=force or cell_path.exists(),  # a failed or damaged result goes
                        detector=det,
                        tracker=trk,
                        detection_path=str(det_path),
                        filters=chain,
                        shared_path=shared_path,
                        **cell_options,
                    )
                )
            if not pending:
                continue
            if not force and _reusable(det_path, DETECTION_FILE, keep_failed, verify):
                plan.n_cached_detections += 1
            else:
                replace = force or det_path.exists()
                plan.detections.append(DetectTask(**where, path=str(det_path), replace=replace, detector=det))
    return plan


def _shared_tables(spec: PluginSpec) -> set[str]:
    return set(getattr(TRACKERS.get(spec.name), "shared_tables", ()))


def _share_tables(trackers: list[PluginSpec]) -> bool:
    """Whether two of ``trackers`` declare a table in common (`Tracker.shared_tables`)."""
    asked = Counter(table for spec in trackers for table in _shared_tables(spec))
    return any(n > 1 for n in asked.values())


def _sharing_order(trackers: list[tuple[PluginSpec, list]]) -> list[tuple[PluginSpec, list]]:
    """A detection's trackers (each with its filter chains) in the order its cells run: for each
    table some of them share (`Tracker.shared_tables`, `stella_bench.grid.shared`), the first that
    asks for it, then those that share none, then the others. The tables' first askers thus start
    together on different workers, and the others find them stored rather than wait for them
    (stable otherwise: the order changes no result)."""
    claimed: set[str] = set()
    first, alone, rest = [], [], []
    for item in trackers:
        spec = item[0]
        tables = _shared_tables(spec)
        if not tables:
            alone.append(item)
        elif tables - claimed:
            claimed |= tables
            first.append(item)
        else:
            rest.append(item)
    return first + alone + rest


def _with_dataset_settings(dataset, entry, combos, table, given):
    """``combos`` with the settings ``table`` for this sequence under each spec
    (`stella_bench.grid.settings`); ``combos`` itself where there are none. ``given``: the table
    came from the caller, not from the data set's preset (the origin says which)."""
    from .settings import sequence_values, settings_text, with_settings

    if not table:
        return combos
    with dataset.open(entry.name) as seq:
        attrs, params = dict(seq.attrs), dict(seq.params)

    def apply(spec):
        try:
            values = sequence_values(table, spec.kind, spec.name, attrs, params)
        except ValueError as exc:
            raise ValueError(f"{entry.name}: {exc}") from None
        # The origin is part of the spec's identity: a given table names only this plugin's own
        # entries, so that a candidate differing elsewhere (another plugin) reuses its results.
        if not given:
            origin = f"preset {dataset.manifest.preset}"
        else:
            origin = f"given: {spec.kind} {spec.name}: {settings_text(table, spec.kind, spec.name)}"
        return with_settings(spec, values, origin)

    return [(apply(det), [(apply(t), c) for t, c in trackers]) for det, trackers in combos]


def _detector_trackers(detectors, trackers, pairs, chains):
    """Each detector with the trackers it runs with, each tracker with its filter chains: the
    grid's (every detector x every tracker, each with every chain of ``chains``) and then the extra
    pairs' (a triple's own filters, a pair's ``chains``); one detection shared by all of a
    detector's (equal identities), one cell per distinct chain.

    Returns
    -------
    list of (detector spec, list of (tracker spec, list of filter-spec tuples))"""
    combos: dict[str, tuple[PluginSpec, list]] = {}
    grid = [(d, t, chains) for d in detectors for t in trackers]
    extra = [(p[0], p[1], [tuple(p[2])] if len(p) > 2 and p[2] else chains) for p in pairs]
    for det, trk, trk_chains in grid + extra:
        key = json.dumps(det.identity(), sort_keys=True)
        _, held = combos.setdefault(key, (det, []))
        found = next((c for t, c in held if t.identity() == trk.identity()), None)
        if found is None:
            found = []
            held.append((trk, found))
        for chain in trk_chains:
            if all(_chain_identity(c) != _chain_identity(chain) for c in found):
                found.append(chain)
    return list(combos.values())


def _chain_identity(chain: tuple[PluginSpec, ...]) -> list:
    return [f.identity() for f in chain]


def _inputs_held(dataset, entry) -> frozenset[str]:
    """The pipeline inputs (`INPUTS`) a sequence file holds."""
    with dataset.open(entry) as seq:
        held = {"events"} if seq.n_events > 0 else set()
        if seq.n_camera_frames > 0:
            held.add("camera")
    return frozenset(held)


def _feed_pipelines(dataset, entries, pipelines, require: bool):
    """The pipelines each sequence can feed ({name: [spec, ...]}), and (sequence, label, missing
    inputs) for those it cannot; with ``require``, a ValueError naming the first such pair."""
    fed: dict[str, list[PluginSpec]] = {e.name: [] for e in entries}
    unfed: list[tuple[str, str, list[str]]] = []
    for entry in entries if pipelines else ():
        held = _inputs_held(dataset, entry)
        for spec in pipelines:
            missing = missing_inputs(spec, held)
            if missing and require:
                raise ValueError(
                    f"pipeline {spec.label!r} needs {'; '.join(INPUTS[m] for m in missing)}: sequence "
                    f"{entry.name!r} of {dataset.path} lacks it"
                )
            if missing:
                unfed.append((entry.name, spec.label, missing))
            else:
                fed[entry.name].append(spec)
    return fed, unfed


class StoredResultWarning(UserWarning):
    """A stored result was damaged (a file changed or unreadable) and is made again."""


def _reusable(
    folder: Path, record_name: str, keep_failed: bool, verify: bool, need_tracks: bool = False
) -> bool:
    """Whether the result stored in ``folder`` stands: intact, and ok (or any status with
    ``keep_failed``), with its tracks where ``need_tracks`` (a cell of ``--keep scores`` has
    none). A damaged one is reported with a `StoredResultWarning`."""
    if not (folder / record_name).is_file():
        return False
    record, problem = stored_record(folder, record_name, verify=verify)
    if problem is not None:
        warnings.warn(f"{folder}: {problem}; running it again", StoredResultWarning, stacklevel=3)
        return False
    if record["status"] == "ok" and need_tracks and not (folder / TRACKS_FILE).is_file():
        return False
    return keep_failed or record["status"] == "ok"


def _check_ground_truth(dataset, entries) -> None:
    """Refuse, before any work, sequences without ground truth (an imported recording): every
    cell is scored against it, so each would fail in scoring. One line naming the first file."""
    missing = []
    for entry in entries:
        with dataset.open(entry) as seq:
            if not seq.has_ground_truth:
                missing.append(entry)
    if missing:
        more = (
            f" (nor have {len(missing) - 1} more of the {len(entries)} sequences)" if len(missing) > 1 else ""
        )
        raise DataFileError(
            dataset.file_path(missing[0]),
            f"has no ground truth{more}: run scores every cell against it, so it cannot run on "
            "this data set; `stella-bench show` draws its events",
        )


def _failed_records(plan: GridPlan) -> Iterator[tuple[Path, dict[str, Any], dict[str, Any]]]:
    """(cell.json path, record, error) of each of the plan's stored cells that did not end ok."""
    for path in plan.cell_paths:
        cell = path / CELL_FILE
        if not cell.is_file():
            continue
        record = read_json(cell)
        if record.get("status") != "ok":
            yield cell, record, record.get("error") or {}


def failure_reports(plan: GridPlan) -> list[tuple[str, str]]:
    """One line per kind of failure among the plan's cells (the method and its reason,
    as its cell.json records it), with how many sequences it failed on and one cell to read, each
    with the plugin's own traceback in that cell (its ``plugin_traceback``; '' for a cell that
    recorded none, such as a timeout). Faults of the data set itself are `data_faults`'."""
    kinds: dict[tuple[str, str], list[Path]] = {}
    tracebacks: dict[tuple[str, str], str] = {}
    for cell, record, error in _failed_records(plan):
        if error.get("stage") == DATA_STAGE:
            continue
        label = _method_label(record)
        message = str(error.get("message") or "").strip().splitlines()
        reason = ": ".join(str(p) for p in (error.get("type"), message[-1] if message else None) if p)
        reason = f"{error.get('stage', 'the cell')}, {reason or record.get('status')}"
        kinds.setdefault((label, reason), []).append(cell)
        tracebacks.setdefault((label, reason), str(error.get("plugin_traceback") or ""))
    n = len(plan.sequences)
    return [
        (
            f"{label} failed on {len(cells)} of {n} sequences: {reason} (see {cells[0]})",
            tracebacks[label, reason],
        )
        for (label, reason), cells in kinds.items()
    ]


def _method_label(record: dict[str, Any]) -> str:
    """A stored cell's method label, '?' for a record too damaged to name one."""
    try:
        return Method.from_record(record).label
    except ValueError:
        return "?"


def data_faults(plan: GridPlan) -> list[str]:
    """The distinct errors of the plan's cells that came from reading the data set, not from a
    plugin (a file unreadable, unsorted, out of range): each names the file."""
    faults = []
    for _, _, error in _failed_records(plan):
        if error.get("stage") == DATA_STAGE:
            message = error.get("message") or error.get("type") or "unreadable"
            if message not in faults:
                faults.append(message)
    return faults


def check_run_options(
    *, executor: str = "local", workers: int | None = None, scheduler: str | None = None, timeout_s=None
) -> int:
    """Validate `run_grid`'s options (before any folder is made); returns the worker count."""
    check_executor(executor, scheduler)
    if workers is None:
        workers = os.cpu_count() or 1
    check_count("workers", workers)
    if timeout_s is not None and not timeout_s > 0:
        raise ValueError(f"timeout must be > 0 s; got {timeout_s!r}")
    return workers


def run_grid(
    plan: GridPlan,
    *,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    timeout_s: float | None = 1800.0,
    progress: bool = True,
) -> Counter:
    """Run the plan's tasks; returns the count of cell statuses over the whole grid (cached included).

    Parameters
    ----------
    executor : {'local', 'dask'}
    workers : int, optional
        Local processes (default: the CPU count), or LocalCluster workers for 'dask' without a
        scheduler address.
    scheduler : str, optional
        A ``distributed`` scheduler address (executor 'dask' only).
    timeout_s : float or None
        A task running longer is stopped and recorded as ``timeout``; None waits forever.
    """
    workers = check_run_options(executor=executor, workers=workers, scheduler=scheduler, timeout_s=timeout_s)
    if plan.cells or plan.detections:
        # Compiling the loops (a fresh install's first dbscan detection: 72 s) before the workers
        # start: neither the stage timings nor the first ETA then hold it.
        from stella_bench.grid.warmup import warm_plan

        warm_s = warm_plan(plan.detections, plan.cells)
        if progress and warm_s > 5.0:
            print(f"plugins warmed up in {warm_s:.0f} s (compiling: in no timing)", file=sys.stderr)
    statuses: Counter = Counter()
    n_cells = len(plan.cell_paths)
    bar = progress_bar(
        total=n_cells,
        initial=n_cells - len(plan.cells),
        desc=f"run {plan.store.dataset_name}",
        unit="cell",
        progress=progress,
    )
    detections_left = [len(plan.detections)]
    # The cells of this run still to read each detection: under --keep scores the detection is
    # deleted when the last of them is stored (whatever its status: a failed cell runs again
    # next time, and detects again).
    readers = Counter(getattr(c, "detection_path", None) for c in plan.cells) if plan.keep == "scores" else {}
    readers.pop(None, None)

    def on_done(task, status: str) -> None:
        if isinstance(task, DetectTask):
            detections_left[0] -= 1
            bar.set_postfix_str(f"detections left {detections_left[0]}")
            return
        bar.update()
        path = getattr(task, "detection_path", None)
        if path in readers:
            readers[path] -= 1
            if readers[path] == 0:
                remove_folder(Path(path))
                remove_folder(plan.store.shared_path(Path(path)))

    with plan.store.lock():
        plan.store.remove_partial()
        plan.store.remove_shared()  # a killed run's: made by code or data that may have changed since
        try:
            if executor == "local":
                run_local(plan.detections, plan.cells, workers=workers, timeout_s=timeout_s, on_done=on_done)
            else:
                run_dask(
                    plan.detections,
                    plan.cells,
                    scheduler=scheduler,
                    workers=workers,
                    timeout_s=timeout_s,
                    on_done=on_done,
                    connect_timeout_s=min(10.0, timeout_s or 10.0),
                )
        finally:
            bar.close()
            plan.store.remove_shared()
    for path in plan.cell_paths:
        cell = path / CELL_FILE
        statuses[read_json(cell)["status"] if cell.is_file() else "missing"] += 1
    return statuses
