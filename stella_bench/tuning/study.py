"""`stella-bench tune`: an Optuna study over one chain's declared ranges (a detector x tracker
pair, and the filters after it where ``--filters`` names them), scored on the val (or train)
split with the same cell code as `run`.

How it stays honest and resumable:

- **A trial is a run.** Its parameters become plugin specs, `plan_grid` and `run_grid` run them
  on the split's sequences (caching, statuses, timeouts and plugin isolation as in `run`), and the
  pooled metrics are the objectives. A trial whose cells fail, time out or score nothing is told
  to Optuna as failed, with the reason in its ``error`` attribute; the study goes on.
- **The test split is never opened.** Only the tuning split's sequences are planned, and
  ``--split test`` (or ``all``) is refused.
- **Defaults first.** A new study's first trial is the plugins' defaults, so the tuned pair is
  never worse than its default row on the tuning split, and the study shows what search bought.
- **Seeded per trial.** Before each ask the sampler is rebuilt with a seed drawn from the study
  seed and the count of trials before it, so one worker's study is the same whether it ran at once
  or was killed and resumed (Optuna's own sampler state lives only in memory).
- **Resumable.** The study lives in Optuna's storage (a SQLite file in ``--out`` by default).
  ``--trials N`` is the study's total: a rerun adds the trials still missing. A process holds a
  slot lock (``.slots/K.lock``) for its life and records it on its trials, so a rerun finds the
  trials of a killed process (slot free, trial still RUNNING), marks them stale and runs their
  parameters again.
- **Shared.** Processes on one storage tune one study. On a local SQLite or journal file they
  take turns (a file lock beside it) to count and ask, so N trials are N in all; each process runs
  its cells in its own results folder (``results-K``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import shutil
import socket
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stella_bench._progress import progress_bar
from stella_bench._validation import check_choice, check_count
from stella_bench.data.dataset import open_dataset, sha256_file
from stella_bench.grid.plugin_spec import resolve_plugin
from stella_bench.grid.registry import PLUGIN_REGISTRIES
from stella_bench.grid.results import read_json
from stella_bench.grid.runner import data_faults, plan_grid, run_grid, split_entries
from stella_bench.grid.search_space import Range, field_types, load_space_file, space_of
from stella_bench.grid.tasks import CELL_FILE, load_scores
from stella_bench.tuning.objectives import Objective, objective_values, parse_objectives
from stella_bench.tuning.params_file import TunedPair, json_scalar, write_params_file

__all__ = ["TUNE_SPLITS", "TuneResult", "chain_stages", "plan_space", "storage_url", "tune"]

#: The splits a study may read: never the test split, which the leaderboard reports.
TUNE_SPLITS = ("val", "train")
#: Scores kept on every trial (and in the params file), beside the objectives.
REPORTED_METRICS = ("medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota")
_STALE_KEY = "stella_bench_stale_trials"
_SETUP_KEY = "stella_bench_setup"
_SEED_STRIDE = 1_000_003


@dataclass
class TuneResult:
    """What a `tune` call leaves: the study, its trial counts, the best trials and the files."""

    study_name: str
    storage: str
    objectives: list[Objective]
    n_complete: int
    n_failed: int
    best: list[dict[str, Any]]
    files: list[Path]


def storage_url(out: Path, storage: str | None) -> str:
    """The storage: ``--storage`` as given (an SQLAlchemy URL, or a journal file path ending in
    .log or .journal), else a SQLite file ``study.db`` in ``out``."""
    return storage if storage else f"sqlite:///{(out / 'study.db').resolve()}"


def _local_file(url: str) -> Path | None:
    """The file behind a local storage (SQLite or journal), for the ask lock; None for a server."""
    if url.startswith("sqlite:///"):
        return Path(url[len("sqlite:///") :])
    if "://" not in url:
        return Path(url)
    return None


def _open_storage(url: str):
    import optuna

    local = _local_file(url)
    if local is not None:
        local.parent.mkdir(parents=True, exist_ok=True)
    if "://" not in url:  # a journal file: Optuna's advice for many processes on one machine
        if not url.endswith((".log", ".journal")):
            raise ValueError(
                f"--storage {url!r}: expected a database URL (sqlite:///FILE) or a .log/.journal file"
            )
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        return JournalStorage(JournalFileBackend(url))
    if local is not None:
        # Several processes on one SQLite file wait for each other's writes rather than fail.
        return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 120}})
    return optuna.storages.RDBStorage(url)


@contextlib.contextmanager
def _storage_errors(url: str) -> Iterator[None]:
    """A storage that cannot be opened or read (an unknown URL scheme, a file that is not a
    database or a journal) as one line naming ``--storage``, not SQLAlchemy's traceback."""
    from sqlalchemy.exc import SQLAlchemyError

    try:
        yield
    except (SQLAlchemyError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"--storage {url!r}: cannot open it: {reason}") from None


def chain_stages(
    detector: str, tracker: str, filters: tuple[str, ...] | list[str] = ()
) -> list[tuple[str, str, str]]:
    """A chain's stages as (key, kind, name): the key names the stage in the search space, a
    trial's parameters (``KEY.PARAM``) and a ``--space`` file: ``detector``, ``tracker`` and
    ``filter.NAME`` for each filter.

    Raises
    ------
    ValueError
        When a filter is named twice: its parameters would have one key.
    """
    twice = sorted({f for f in filters if list(filters).count(f) > 1})
    if twice:
        raise ValueError(f"--filters: {', '.join(twice)} given twice; a tuned chain runs each filter once")
    return [
        ("detector", "detector", detector),
        ("tracker", "tracker", tracker),
        *((f"filter.{name}", "filter", name) for name in filters),
    ]


def check_space_values(
    space: dict[str, dict[str, Range]],
    stages: list[tuple[str, str, str]],
    sets: dict[tuple[str, str], dict[str, Any]],
) -> None:
    """Refuse, before the first trial, a choice or a bound a parameter cannot take (each is
    validated as ``--set`` validates a value), in one line naming it: otherwise every trial that
    draws it fails, with the reason only in the study's storage."""
    for key, kind, plugin in stages:
        fixed = sets.get((kind, plugin), {})
        for name, r in sorted(space[key].items()):
            values = r.choices if r.choices is not None else (r.low, r.high)
            for value in values:
                try:
                    resolve_plugin(kind, plugin, {**fixed, name: value})
                except ValueError as exc:
                    raise ValueError(f"--space: {key}.{name} = {value!r}: {exc}") from None


def plan_space(
    detector: str,
    tracker: str,
    sets: dict[tuple[str, str], dict[str, Any]],
    space_file: str | os.PathLike | None = None,
    filters: tuple[str, ...] | list[str] = (),
) -> tuple[dict[str, dict[str, Range]], bool]:
    """The ranges tuned, by stage (`chain_stages`), and whether the tracker's ``dt_s`` follows
    the detector's.

    A tracker's ``dt_s`` is its output interval, "use the detector's window length": when both
    have one and the tracker's is neither tuned nor set, it takes the detector's (tuned or set).

    Raises
    ------
    ValueError
        For a bad range, an unknown parameter in the ``--space`` file, or nothing to tune.
    """
    overrides = load_space_file(space_file) if space_file else {}
    stages = chain_stages(detector, tracker, filters)
    unknown = sorted(set(overrides) - {key for key, *_ in stages})
    if unknown:
        raise ValueError(f"--space: {', '.join(unknown)} is not a stage of the chain tuned")
    space = {}
    for key, kind, name in stages:
        fixed = tuple(sets.get((kind, name), {}))
        space[key] = space_of(kind, name, _params_cls(kind, name), overrides.get(key), fixed=fixed)
    follows = (
        "dt_s" in _defaults_of("detector", detector)
        and "dt_s" in _defaults_of("tracker", tracker)
        and "dt_s" not in space["tracker"]
        and "dt_s" not in sets.get(("tracker", tracker), {})
    )
    if not any(space.values()):
        names = " and ".join(name for *_, name in stages)
        raise ValueError(
            f"nothing to tune: {names} declare no parameter ranges (or all are fixed); "
            "give ranges with --space FILE"
        )
    return space, follows


def _params_cls(kind: str, name: str) -> type | None:
    """The ``Params`` dataclass of a registered or ``module:Class`` plugin (None without one)."""
    params_cls = getattr(PLUGIN_REGISTRIES[kind].get(name), "Params", None)
    return params_cls if dataclasses.is_dataclass(params_cls) else None


def _defaults_of(kind: str, name: str) -> dict[str, Any]:
    """Each parameter's default, by name ({} for a plugin without a ``Params`` dataclass)."""
    params_cls = _params_cls(kind, name)
    return {f.name: f.default for f in dataclasses.fields(params_cls)} if params_cls else {}


def _defaults_in(space: dict[str, dict[str, Range]], stages: list[tuple[str, str, str]]) -> dict[str, Any]:
    """The searched parameters' defaults that lie in their ranges, keyed as the distributions are
    (a default outside a ``--space`` range is left to the sampler)."""
    out = {}
    for key, kind, name in stages:
        fields = _defaults_of(kind, name)
        for param, r in space[key].items():
            value = fields.get(param)
            inside = (
                value in r.choices
                if r.choices is not None
                else isinstance(value, int | float) and r.low <= value <= r.high
            )
            if inside:
                out[f"{key}.{param}"] = value
    return out


def _distributions(space: dict[str, dict[str, Range]], types: dict[str, dict[str, str]]) -> dict[str, Any]:
    """Optuna's distributions, keyed ``STAGE.NAME`` (``detector.eps_px``, ``filter.uod.threshold``):
    an int field steps in integers, a float field is continuous (or on ``step``), choices are
    categorical."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

    out = {}
    for kind, ranges in space.items():
        for name, r in sorted(ranges.items()):
            key = f"{kind}.{name}"
            if r.choices is not None:
                out[key] = CategoricalDistribution(list(r.choices))
            elif types[kind].get(name) == "int":
                out[key] = IntDistribution(int(r.low), int(r.high), log=r.log, step=int(r.step or 1))
            else:
                out[key] = FloatDistribution(float(r.low), float(r.high), log=r.log, step=r.step)
    return out


@contextlib.contextmanager
def _file_lock(path: Path | None) -> Iterator[None]:
    """An exclusive lock on ``path`` (created) for the block; nothing when ``path`` is None."""
    if path is None:
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class _Slot:
    """This process's slot in ``out``: the lowest K whose ``.slots/K.lock`` no live process holds.
    It names the process's results folder and marks its trials, so that a rerun can tell a
    killed process's trials (their slot free) from those of one still running."""

    def __init__(self, out: Path) -> None:
        self.folder = out / ".slots"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.host = socket.gethostname()
        k = 0
        while True:
            handle = open(self.folder / f"{k}.lock", "a+")  # noqa: SIM115 - held for the process's life
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                k += 1
                continue
            self.k, self._handle = k, handle
            break

    def owner(self) -> dict[str, Any]:
        return {"host": self.host, "folder": str(self.folder.resolve()), "slot": self.k}

    def is_dead(self, owner: Any) -> bool:
        """Whether a trial's owner is a process of this folder on this host that is gone."""
        if not isinstance(owner, dict) or owner.get("host") != self.host:
            return False
        if owner.get("folder") != str(self.folder.resolve()):
            return False
        if owner.get("slot") == self.k:
            return True  # our slot: its last holder is gone, or we would not hold it
        try:
            with open(self.folder / f"{owner.get('slot')}.lock", "a+") as handle:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(handle, fcntl.LOCK_UN)
            return True
        except (BlockingIOError, OSError):
            return False

    def close(self) -> None:
        self._handle.close()


def _setup(dataset, entries, split, objectives, space, follows, sets, stages, seed) -> dict:
    """What a study is: a stored study with another setup is refused rather than mixed with.
    (A pair's study has no ``filters`` key, so a study made before filters could be tuned reads.)"""
    (_, _, detector), (_, _, tracker), *filters = stages
    setup = {
        "dataset": {
            "name": dataset.manifest.name,
            "manifest_sha256": sha256_file(dataset.path / "manifest.json"),
        },
        "split": split,
        "sequences": [e.name for e in entries],
        "detector": detector,
        "tracker": tracker,
        "objectives": [o.to_dict() for o in objectives],
        "space": {k: {n: r.to_dict() for n, r in sorted(v.items())} for k, v in space.items()},
        "tracker_dt_follows_detector": follows,
        "fixed": {f"{k}.{n}": v for (k, n), v in sorted(sets.items())},
        "seed": seed,
    }
    if filters:
        setup["filters"] = [name for *_, name in filters]
    return setup


def _load_study(storage, name: str, objectives: list[Objective], setup: dict, defaults: dict[str, Any]):
    """The study ``name`` in ``storage``, made (its first trial: ``defaults``) where it is new."""
    import optuna

    study = optuna.create_study(
        storage=storage, study_name=name, directions=[o.direction for o in objectives], load_if_exists=True
    )
    setup = json.loads(json.dumps(setup))  # as the storage holds it: tuples as lists
    held = study.user_attrs.get(_SETUP_KEY)
    if held is None:
        study.set_user_attr(_SETUP_KEY, setup)
        # The plugins' own defaults first: a tuned pair is then never worse than its default row on
        # the tuning split, and the study shows what the search bought.
        study.enqueue_trial(defaults, user_attrs={"defaults": True})
    elif held != setup:
        differ = sorted(k for k in setup if held.get(k) != setup[k])
        raise ValueError(
            f"study {name!r} in the storage was set up with another {', '.join(differ)}; pass --study NAME "
            "for a new study, or --out another folder"
        )
    return study


def _counted(study) -> list:
    """The trials that count towards ``--trials``: all but the stale ones and the waiting."""
    from optuna.trial import TrialState

    stale = set(study.user_attrs.get(_STALE_KEY, []))
    live = (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED, TrialState.RUNNING)
    return [t for t in study.get_trials(deepcopy=False) if t.state in live and t.number not in stale]


def _retire_dead_trials(study, slot: _Slot, *, locked: bool, n_params: int) -> int:
    """Mark the RUNNING trials of killed processes stale (failed, not counted) and enqueue their
    parameters, so they run again; returns how many.

    ``locked``: the caller holds the ask lock, inside which every process asks for a trial and
    records its owner; a RUNNING trial without an owner then comes from a process killed between
    the two, and is dead too. Such a trial may hold only some of its ``n_params`` parameters
    (``ask`` writes them one by one): it is not enqueued, since the rest drawn anew would differ
    from the study that was not killed; the next ask, at the same count and so with the same
    seed, draws it again whole."""
    from optuna.trial import TrialState

    stale = list(study.user_attrs.get(_STALE_KEY, []))
    n = 0
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        owner = t.user_attrs.get("owner")
        if not (slot.is_dead(owner) or (locked and owner is None)):
            continue
        stale.append(t.number)
        study.set_user_attr(_STALE_KEY, stale)
        study.tell(t.number, state=TrialState.FAIL, skip_if_finished=True)
        if len(t.params) == n_params:
            study.enqueue_trial(t.params, user_attrs={"retry_of": t.number})
        n += 1
    return n


def _sampler(seed: int, index: int):
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(
            seed=(seed * _SEED_STRIDE + index) % 2**32,
            multivariate=True,
            constant_liar=True,
        )


def _trial_specs(params: dict[str, Any], stages: list[tuple[str, str, str]], sets, follows: bool):
    """A trial's parameters (``STAGE.NAME``; Optuna hands an int range's values as int) as each
    stage's overrides, on top of the fixed ``--set`` ones, in the stages' order (detector,
    tracker, then each filter)."""
    overrides: dict[str, dict[str, Any]] = {key: {} for key, *_ in stages}
    for key, value in params.items():
        stage, _, name = key.rpartition(".")
        overrides[stage][name] = value
    out = [{**sets.get((kind, plugin), {}), **overrides[key]} for key, kind, plugin in stages]
    det, trk = out[0], out[1]
    if follows and "dt_s" in det:  # tuned or set; else both keep their default
        trk["dt_s"] = det["dt_s"]
    return out


def _evaluate(dataset_dir, results_dir, stages, overrides, split, n_sequences, run_options, keep):
    """Run one parameter set (``overrides``: each stage's, `_trial_specs`); (pooled metrics, None)
    or (None, the reason it failed).

    ``keep``: 'all' keeps the trial's results, 'detections' only its detections (reused by the
    next trial where the detector's parameters are not searched), 'none' neither: a full-size
    abc trial stores about 150 MB of clusters and 9 MB of tracks a sequence, so a study's
    results would fill a disk, and a trial's scores are in the study."""
    from stella_bench.metrics import pool

    try:
        det, trk, *filters = [
            resolve_plugin(kind, name, over) for (_, kind, name), over in zip(stages, overrides, strict=True)
        ]
    except ValueError as exc:  # a combination the plugin refuses: this trial fails, the study goes on
        return None, f"refused: {exc}"
    plan = plan_grid(
        dataset_dir,
        results_dir,
        [det],
        [trk],
        filter_chains=[tuple(filters)],
        split=split,
        n_sequences=n_sequences,
    )
    run_grid(plan, progress=False, **run_options)
    faults = data_faults(plan)
    if faults:  # the data, not the trial: no trial on it would mean anything
        raise ValueError("; ".join(faults))
    try:
        for path in plan.cell_paths:
            record = read_json(path / CELL_FILE)
            if record["status"] != "ok":
                error = (record.get("error") or {}).get("message", "")
                return None, f"{record['sequence']}: {record['status']}: {error}"[:500]
        return pool(load_scores(p) for p in plan.cell_paths), None
    finally:
        if keep != "all":
            _remove_trial_results(plan, det, keep_detections=keep == "detections")


def _remove_trial_results(plan, det, *, keep_detections: bool) -> None:
    """Delete a scored trial's cells (and detections) from its results folder."""
    folders = list(plan.cell_paths)
    if not keep_detections:
        folders += [plan.store.detection_path(seq, det) for seq in plan.sequences]
    for folder in folders:
        shutil.rmtree(folder, ignore_errors=True)


def tune(
    dataset_dir: str | os.PathLike,
    out: str | os.PathLike,
    detector: str,
    tracker: str,
    *,
    trials: int = 50,
    objectives: str | list[str] = "hota",
    split: str = "val",
    seed: int = 0,
    storage: str | None = None,
    study_name: str | None = None,
    space_file: str | os.PathLike | None = None,
    sets: dict[tuple[str, str], dict[str, Any]] | None = None,
    n_sequences: int | None = None,
    run_options: dict[str, Any] | None = None,
    keep_results: bool = False,
    progress: bool = True,
    filters: tuple[str, ...] | list[str] = (),
) -> TuneResult:
    """Tune ``detector`` x ``tracker`` (and ``filters`` after it) on ``split`` of a data set;
    write the best parameters.

    Parameters
    ----------
    dataset_dir, out : path
        The data set, and the folder of the study (``study.db``), the trials' results
        (``results-K``) and the tuned params (``params.json``, or ``pareto/`` for several
        objectives).
    trials : int
        The study's total trial count (a rerun adds what is missing).
    objectives : str or list of str
        Registered metrics (`stella_bench.tuning.objectives.parse_objectives`).
    split : {'val', 'train'}
    seed : int
        The sampler's seed (one worker: the same study whether run at once or resumed).
    storage : str, optional
        An Optuna storage URL or journal file (default: ``sqlite:///<out>/study.db``).
    study_name : str, optional
        Default ``DETECTOR+TRACKER`` (``+FILTER`` for each filter).
    space_file : path, optional
        A ``--space`` file (`stella_bench.grid.search_space.load_space_file`).
    sets : dict
        ``--set`` values, by (kind, name): held fixed.
    n_sequences : int, optional
        Only the first n sequences of the split.
    run_options : dict
        `run_grid`'s executor, workers, scheduler and timeout_s, for each trial.
    keep_results : bool
        Keep every trial's cells and detections in ``results-K`` (by default a scored trial's
        are deleted, but for the detections of a detector whose parameters are all fixed: every
        trial reuses them).
    filters : list of str
        Registered filters (or ``module:Class``) run after the tracker, in order, their declared
        ranges tuned with the pair's (a ``--space`` file's ``filter.NAME`` table replaces them).
    """
    import optuna

    check_choice("split", split, TUNE_SPLITS)
    check_count("trials", trials)
    check_count("seed", seed, minimum=0)
    if n_sequences is not None:
        check_count("sequences", n_sequences)
    parsed = parse_objectives(objectives)
    sets = dict(sets or {})
    filters = tuple(filters)
    stages = chain_stages(detector, tracker, filters)
    for kind, name in sets:
        if (kind, name) not in [(k, n) for _, k, n in stages]:
            raise ValueError(f"--set {kind}.{name}...: {name!r} is not the {kind} being tuned")
    for _, kind, name in stages:  # bad names and sets fail here
        resolve_plugin(kind, name, sets.get((kind, name), {}))
    space, follows = plan_space(detector, tracker, sets, space_file, filters)
    check_space_values(space, stages, sets)
    dataset = open_dataset(dataset_dir)
    entries = split_entries(dataset, split)[:n_sequences]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    url = storage_url(out, storage)
    name = study_name or "+".join((detector, tracker, *filters))
    setup = _setup(dataset, entries, split, parsed, space, follows, sets, stages, seed)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    types = {}
    for key, kind, plugin in stages:
        params_cls = _params_cls(kind, plugin)
        types[key] = field_types(params_cls) if params_cls else {}
    distributions = _distributions(space, types)
    local = _local_file(url)
    ask_lock = local.with_name(local.name + ".lock") if local is not None else None
    run_options = dict(run_options or {})
    keep = "all" if keep_results else ("none" if space["detector"] else "detections")
    slot = _Slot(out)
    try:
        with _file_lock(ask_lock), _storage_errors(url):
            study = _load_study(_open_storage(url), name, parsed, setup, _defaults_in(space, stages))
            _retire_dead_trials(study, slot, locked=ask_lock is not None, n_params=len(distributions))
            done = len(_counted(study))
        results_dir = out / f"results-{slot.k}"
        bar = progress_bar(
            total=trials, initial=min(done, trials), desc=f"tune {name}", unit="trial", progress=progress
        )
        try:
            while True:
                with _file_lock(ask_lock):
                    counted = _counted(study)
                    if len(counted) >= trials:
                        break
                    study.sampler = _sampler(seed, len(counted))
                    trial = study.ask(distributions)
                    trial.set_user_attr("owner", slot.owner())
                overrides = _trial_specs(trial.params, stages, sets, follows)
                metrics, error = _evaluate(
                    dataset_dir, results_dir, stages, overrides, split, n_sequences, run_options, keep
                )
                values = None if metrics is None else objective_values(parsed, metrics)
                if metrics is not None:
                    trial.set_user_attr("scores", {m: json_scalar(metrics.get(m)) for m in _reported(parsed)})
                if values is None:
                    trial.set_user_attr(
                        "error", error or "an objective is undefined (NaN): nothing was scored"
                    )
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                else:
                    study.tell(trial, values)
                bar.update()
                bar.set_postfix_str(_best_text(study, parsed))
        finally:
            bar.close()
        best = _best_trials(study, parsed)
        files = _write_best(out, study, best, parsed, stages, sets, follows, setup, trials)
        return _result(study, name, url, parsed, best, files)
    finally:
        slot.close()


def _reported(objectives: list[Objective]) -> list[str]:
    return list(dict.fromkeys([*REPORTED_METRICS, *(o.metric for o in objectives)]))


def _best_text(study, objectives: list[Objective]) -> str:
    from optuna.trial import TrialState

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        return "no trial scored yet"
    if len(objectives) == 1:
        return f"best {objectives[0].metric} {study.best_value:.4g} (trial {study.best_trial.number})"
    return f"Pareto front {len(study.best_trials)} trials"


def _tuning_record(setup: dict, study, trial, trials: int) -> dict[str, Any]:
    return {
        "study": study.study_name,
        "trial": trial.number,
        "n_trials": trials,
        "split": setup["split"],
        "sequences": setup["sequences"],
        "objectives": setup["objectives"],
        "objective_values": list(trial.values),
        "sampler": "optuna TPESampler (multivariate, constant liar), seeded per trial",
        "seed": setup["seed"],
        "space": setup["space"],
    }


def _best_trials(study, objectives: list[Objective]) -> list:
    """The best trial (one objective) or the Pareto front in trial order (several).

    Raises
    ------
    ValueError
        When no trial scored."""
    from optuna.trial import TrialState

    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        raise ValueError(
            f"no trial of study {study.study_name!r} scored: every one failed (see each trial's 'error' "
            f"attribute in the storage)"
        )
    return [study.best_trial] if len(objectives) == 1 else sorted(study.best_trials, key=lambda t: t.number)


def _write_best(out, study, best, objectives, stages, sets, follows, setup, trials) -> list[Path]:
    """params.json (one objective) or pareto/params-<trial>.json and pareto/front.json (several)."""
    files = []
    for trial in best:
        det, trk, *filters = _trial_specs(trial.params, stages, sets, follows)
        (_, _, detector), (_, _, tracker), *filter_stages = stages
        pair = TunedPair(
            detector,
            tracker,
            det,
            trk,
            _tuning_record(setup, study, trial, trials),
            setup["dataset"],
            trial.user_attrs.get("scores", {}),
            tuple((name, over) for (_, _, name), over in zip(filter_stages, filters, strict=True)),
        )
        path = out / "params.json" if len(objectives) == 1 else out / "pareto" / f"params-{trial.number}.json"
        files.append(write_params_file(path, pair))
    if len(objectives) > 1:
        front = [
            {"trial": t.number, "file": f.name, "values": list(t.values)}
            for t, f in zip(best, files, strict=True)
        ]
        from stella_bench.data._atomic import atomic_write_text

        atomic_write_text(
            out / "pareto" / "front.json",
            json.dumps({"objectives": setup["objectives"], "front": front}, indent=2) + "\n",
        )
    return files


def _result(
    study, name: str, url: str, objectives: list[Objective], best: list, files: list[Path]
) -> TuneResult:
    from optuna.trial import TrialState

    stale = set(study.user_attrs.get(_STALE_KEY, []))
    trials = [t for t in study.get_trials(deepcopy=False) if t.number not in stale]
    return TuneResult(
        name,
        url,
        objectives,
        sum(t.state == TrialState.COMPLETE for t in trials),
        sum(t.state == TrialState.FAIL for t in trials),
        [{"trial": t.number, "values": list(t.values), "params": dict(t.params)} for t in best],
        files,
    )
