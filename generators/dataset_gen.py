"""Write a whole data set from a preset: sequences in a process pool, resumable, deterministic.

Sequence i is seeded by ``SeedSequence(seed).spawn(...)[i]``, so its bytes depend on the seed and
its index only: not on the number of workers, nor on how many sequences are made. Every file is
written atomically; an interrupted run leaves complete sequence files, which a rerun with the same
parameters keeps. A folder made with other parameters is refused unless ``force``.
"""

from __future__ import annotations

import contextlib
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench._memory import memory_limit_bytes, release_free_memory
from stella_bench._progress import progress_bar
from stella_bench._version import __version__
from stella_bench._workers import children_ignore_interrupts, init_worker, stop_processes
from stella_bench.data._atomic import atomic_write_text
from stella_bench.data.dataset import MANIFEST_NAME, Manifest, read_manifest, sequence_entry, write_manifest
from stella_bench.data.frame_spool import FrameSpool
from stella_bench.data.sequence import flat_params, open_sequence, write_sequence
from stella_bench.grid.executors import check_executor, dask_client
from stella_bench.grid.registry import PRESETS as PRESET_REGISTRY

from .params import resolve_params, restore_params, selected_stages
from .presets import Preset
from .sequence_gen import generate_sequence, generator_name

__all__ = ["generate_dataset", "sequence_seed"]

_PLAN_NAME = ".stella-bench-generate.json"


def sequence_seed(seed: int, index: int) -> np.random.SeedSequence:
    """The seed of sequence ``index`` of a data set seeded with ``seed``."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


def _file_name(index: int) -> str:
    return f"seq_{index:03d}.h5"


def _plan(preset: str, params: dict, seed: int, frames: bool, sequence_overrides=()) -> dict[str, Any]:
    plan = {
        "preset": preset,
        "params": params,
        "seed": seed,
        "frames": frames,
        "generator_version": __version__,
    }
    if sequence_overrides:  # a sweeping preset: what each sequence changes
        plan["sequence_overrides"] = list(sequence_overrides)
    return plan


#: Bytes a ground-truth row takes at least while the scene is simulated: its position (3 float64)
#: and its track id (int64). The table written later, the frames and the events take more.
_ROW_BYTES = 32


def _check_memory(sequence_params: list[dict]) -> None:
    """Refuse, before anything is allocated, a sequence whose ground truth alone cannot fit in
    this process's memory (`memory_limit_bytes`): one line with the estimate, the limit and the
    parameters that set it. A lower bound, so a sequence that would fit is never refused."""
    limit = memory_limit_bytes()
    if limit is None:
        return
    for params in sequence_params:
        scene = selected_stages(params)["scene"]
        need = scene.ground_truth_rows(params) * _ROW_BYTES
        if need > limit:
            named = ", ".join(f"{name}={params[name]:g}" for name in scene.size_params)
            raise ValueError(
                f"a sequence's ground truth alone needs at least {need / 2**30:.3g} GiB, more than "
                f"this machine's {limit / 2**30:.3g} GiB of memory; lower one of {named}"
            )


def _check_folder(out: Path, plan: dict[str, Any], force: bool) -> None:
    """Refuse a folder that holds a data set made with other parameters (unless forced)."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} is a file; --out must name a folder")
    if force or not out.exists():
        return
    previous = None
    if (out / _PLAN_NAME).is_file():
        previous = json.loads((out / _PLAN_NAME).read_text())
    elif (out / MANIFEST_NAME).is_file():
        m = read_manifest(out)
        previous = _plan(
            m.preset,
            m.params.get("params", {}),
            m.seed,
            m.params.get("frames", False),
            m.params.get("sequence_overrides", ()),
        )
    elif any(out.iterdir()):
        raise ValueError(f"{out} is not empty and holds no data set; choose another --out or pass --force")
    if previous is not None and isinstance(previous.get("params"), dict):
        with contextlib.suppress(ValueError):  # what no longer resolves stays as it was, and differs
            previous = {**previous, "params": restore_params(previous["params"])}
    if previous is not None and previous != plan:
        differ = sorted(k for k in plan if previous.get(k) != plan[k])
        if "params" in differ:
            old = previous.get("params", {})
            differ += sorted(f"params.{k}" for k in plan["params"] if old.get(k) != plan["params"][k])
        raise ValueError(
            f"{out} was made with other parameters (differ: {', '.join(differ)}); pass --force to remake it"
        )


def _is_complete(path: Path, params: dict, seed: int, index: int) -> bool:
    """A sequence file from an earlier run that can be kept."""
    try:
        with open_sequence(path) as seq:
            attrs = seq.attrs
            stored = restore_params(flat_params(attrs.get("params", {})))  # either layout
            return (
                stored == params
                and attrs.get("seed") == seed
                and attrs.get("sequence_index") == index
                and attrs.get("generator_version") == __version__
            )
    except (OSError, ValueError):  # missing, truncated or foreign: make it again
        return False


#: Ground-truth rows made and written at a time (whole tracks): ~45 MB of a full abc sequence's
#: 7 M-row, ~550 MB table, which is never held whole. A full sequence then peaks at ~930 MB
#: instead of ~1.4 GB; parts of 2**20 rows peaked at ~1000 (benchmarks/results/2026-12-24-history.md).
TRUTH_ROWS_PER_PART = 1 << 19


def _make_sequence(
    out: str, index: int, params: dict, seed: int, split: str, frames: bool, progress: bool
) -> int:
    # The frames, when stored, are spooled to disk as they are rendered (1.8 GB for a full abc
    # sequence) and copied into the sequence file one at a time.
    release_free_memory()  # what the worker's last sequence left in the heap
    with contextlib.ExitStack() as stack:
        spool = False
        if frames:
            spool = stack.enter_context(FrameSpool(params["width_px"], params["height_px"], out))
        events, gt, attrs, rendered, camera = generate_sequence(
            params,
            sequence_seed(seed, index),
            frames=spool,
            progress=progress,
            truth_rows_per_part=TRUTH_ROWS_PER_PART,
        )
        attrs = {**attrs, "seed": seed, "sequence_index": index, "split": split}
        write_sequence(Path(out) / _file_name(index), events, gt, attrs, frames=rendered, camera=camera)
    return len(events)


def _forget_plan_if_nothing_made(out: Path, n: int, created: bool) -> None:
    """After a failure: a plan with no sequence beside it resumes nothing, so it goes (and the
    folder, when this call made it and it is empty); with sequences it stays, so a rerun resumes."""
    if any((out / _file_name(i)).exists() for i in range(n)):
        return
    (out / _PLAN_NAME).unlink(missing_ok=True)
    if created:
        with contextlib.suppress(OSError):  # something else was put there meanwhile: leave it
            out.rmdir()


def _make_all(jobs: list[tuple], *, total: int, desc: str, executor, scheduler, workers, progress) -> None:
    """Make each sequence of ``jobs`` (argument tuples of `_make_sequence` before ``progress``),
    locally or on Dask, with a progress bar over the ``total`` sequences of the data set."""
    bar = progress_bar(total=total, initial=total - len(jobs), desc=desc, unit="seq", progress=progress)
    if executor == "dask" and jobs:
        with dask_client(scheduler, workers) as client:
            from distributed import as_completed as dask_completed

            # The folder as an absolute path: a Dask worker may run in another working directory.
            futures = [
                client.submit(_make_sequence, str(Path(out).resolve()), *rest, False, pure=False)
                for out, *rest in jobs
            ]
            for future in dask_completed(futures):
                future.result()
                bar.update()
    elif workers == 1 or len(jobs) <= 1:
        for job in jobs:
            _make_sequence(*job, progress)
            bar.update()
    else:
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=get_context("spawn"),
            initializer=init_worker,
            initargs=(os.getpid(),),
        )
        try:
            with children_ignore_interrupts():  # the pool starts its processes as jobs are submitted
                futures = [pool.submit(_make_sequence, *job, False) for job in jobs]
            for future in as_completed(futures):
                future.result()
                bar.update()
        except BaseException:
            # Ctrl-C or a failed sequence: stop the others now rather than after their sequences.
            # The executor has no public handle on its processes, hence _processes.
            processes = list((pool._processes or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            stop_processes(processes)
            raise
        pool.shutdown()
    bar.close()


def generate_dataset(
    preset: str,
    out: str | os.PathLike,
    *,
    seed: int = 0,
    n_sequences: int | None = None,
    workers: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    overrides: dict[str, Any] | None = None,
    frames: bool = False,
    force: bool = False,
    progress: bool = True,
) -> Path:
    """Generate (or resume) a data set and write its manifest.

    Parameters
    ----------
    preset : str
        A registered preset name (`stella-bench list`; the built-ins are `PRESETS`).
    out : str or os.PathLike
        The data set folder.
    seed : int
        Data set seed (>= 0).
    n_sequences : int, optional
        Make only the first n sequences of the preset (they equal those of the full set).
    workers : int
        Processes making sequences in parallel (local), or LocalCluster workers (dask).
    executor : {'local', 'dask'}
        Where the sequences are made: a local process pool, or a Dask cluster (`scheduler`, or a
        LocalCluster when None). The folder must be on a file system the Dask workers share.
    scheduler : str, optional
        A ``distributed`` scheduler address (executor 'dask').
    overrides : dict, optional
        Parameter values on top of the preset (``--set``).
    frames : bool
        Store the rendered frames in each sequence file.
    force : bool
        Remake every sequence, even in a folder made with other parameters.

    Returns
    -------
    pathlib.Path
        The manifest's path.
    """
    # Through the registry, so that a package's presets (entry points) generate like the built-ins.
    if preset not in PRESET_REGISTRY:
        names = [entry.name for entry in PRESET_REGISTRY.entries()]
        raise ValueError(f"unknown preset {preset!r}; valid: {', '.join(names)}")
    recipe = PRESET_REGISTRY.get(preset)
    if not isinstance(recipe, Preset):
        raise ValueError(f"preset {preset!r} is a {type(recipe).__name__}, not a Preset")
    params = resolve_params(recipe.overrides, overrides or {})
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        # HDF5 stores the seed as an attribute: at most uint64.
        raise ValueError(f"seed must be an integer in 0 .. 2**64 - 1; got {seed!r}")
    n = recipe.n_sequences if n_sequences is None else n_sequences
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"sequences must be an integer >= 1; got {n!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
    check_executor(executor, scheduler)
    if frames and not selected_stages(params)["route"].keeps_frames:
        raise ValueError(
            f"--frames needs a route that renders frames (route=rendered); route {params['route']} has none"
        )
    # Sequence i: the preset, its i-th sweep entry, then the user's --set (the user wins).
    sequence_overrides = [recipe.sequence_params(i) for i in range(n)] if recipe.sequence_overrides else []
    per_sequence = [resolve_params(recipe.overrides, o, overrides or {}) for o in sequence_overrides]

    _check_memory(per_sequence or [params])
    out = Path(out)
    plan = _plan(preset, params, seed, frames, sequence_overrides)

    def params_of(i: int) -> dict:
        return per_sequence[i] if per_sequence else params

    _check_folder(out, plan, force)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        atomic_write_text(out / _PLAN_NAME, json.dumps(plan, indent=2, sort_keys=True))
        splits = recipe.splits(n)
        todo = [i for i in range(n) if force or not _is_complete(out / _file_name(i), params_of(i), seed, i)]
        jobs = [(str(out), i, params_of(i), seed, splits[i], frames) for i in todo]
        _make_all(
            jobs,
            total=n,
            desc=f"generate {preset}",
            executor=executor,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
        )
    except BaseException:
        _forget_plan_if_nothing_made(out, n, created)
        raise

    entries = [sequence_entry(out, _file_name(i), splits[i]) for i in range(n)]
    manifest = Manifest(
        name=preset,  # not the folder name: the same seed gives the same bytes wherever it is written
        # The scene's name, as each sequence records it (a sweep over scenes lists each once).
        generator="+".join(sorted({generator_name(params_of(i)) for i in range(n)})),
        generator_version=__version__,
        sequences=entries,
        preset=preset,
        params={
            "params": params,
            "frames": frames,
            "n_sequences": n,
            **({"sequence_overrides": sequence_overrides} if sequence_overrides else {}),
        },
        seed=seed,
    )
    path = write_manifest(out, manifest)
    (out / _PLAN_NAME).unlink(missing_ok=True)
    return path
