"""The results store: one folder per grid cell, its path derived from what produced it.

Layout of a results folder::

    store.json                                        the data set the results belong to
    detections/<sequence>/<detector>-<key>/           clusters.npz, detection.json
    cells/<sequence>/<method>-<key>/                  tracks.npz, scores.npz, metrics.json, cell.json
    .shared/<sequence>/<detector>-<key>/              while a run lasts: tables its trackers share

A cell's folder is named by its method (`stella_bench.grid.method`): ``<detector>+<tracker>`` for
a chain (``+<filter>...`` after), the pipeline's label, or the submission's name.

Under ``run --keep scores`` a cell has no ``tracks.npz`` and a detection's folder is deleted once
every cell that reads it is stored: a leaderboard reads only the scores.

A key is the first 16 hex digits of the sha256 of the canonical JSON of everything that produced
the result: the data set's manifest sha256, the sequence, the detector's name and effective
parameters (and, for a plugin from outside stella-bench, its source file's sha256), the tracker's
likewise, the scoring parameters and the stella-bench version. Equal inputs, equal path: a result
that exists is reused; anything that changes makes a new one.

Every folder is written under a temporary name (``.<name>.<random>.part``) and renamed into place
when complete, so a reader (or a run killed with SIGKILL and started again) sees whole results or
none. Files hold no pickles: ``.npz`` read with ``allow_pickle=False`` and JSON.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import math
import os
import re
import secrets
import shutil
import warnings
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench._version import __version__
from stella_bench.data._atomic import _fsync_path, atomic_write_text
from stella_bench.data._npz import read_table_npz, write_table_npz
from stella_bench.data.dataset import MANIFEST_NAME, sha256_file
from stella_bench.errors import DataFileError, write_failure
from stella_bench.grid.method import LEGACY_TRACKERS, Method

__all__ = [
    "STATUSES",
    "ResultsStore",
    "StoreRebuiltWarning",
    "commit_folder",
    "digest",
    "file_digests",
    "iter_cells",
    "json_safe",
    "read_json",
    "read_store",
    "read_table_npz",
    "remove_folder",
    "stored_record",
    "write_json",
    "write_table_npz",
]

STORE_FORMAT = 1
STORE_FILE = "store.json"
#: A run's tables shared by a detection's trackers (`stella_bench.grid.shared`), deleted with the run.
SHARED_FOLDER = ".shared"
#: Size, modification time and sha256 of each sequence file when this folder last hashed it.
VERIFIED_FILE = "verified.json"
#: A cell's outcome: scored, the plugin raised, it ran past the timeout, or its output failed the schema.
STATUSES = ("ok", "failed", "timeout", "invalid")
_LABEL_CHARS = re.compile(r"[^A-Za-z0-9._=,\[\]-]+")
#: What a pipeline's and a submission's cell folder names ended in before methods were recorded.
_LEGACY_SUFFIXES = {kind: tracker for tracker, kind in LEGACY_TRACKERS.items()}


def digest(identity: dict[str, Any]) -> str:
    """16 hex digits of the sha256 of ``identity`` as canonical JSON."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _safe(label: str) -> str:
    """A plugin label as a folder-name part (``module:Class`` has a colon)."""
    return _LABEL_CHARS.sub("_", label)[:80]


def json_safe(value: Any) -> Any:
    """NaN and infinities as null (strict JSON), numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data: Any) -> None:
    """Strict JSON (NaN written as null), sorted keys, atomically."""
    atomic_write_text(path, json.dumps(json_safe(data), indent=2, sort_keys=True, allow_nan=False) + "\n")


def read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFileError(path, f"cannot be read as JSON ({exc})") from None


class StoreRebuiltWarning(UserWarning):
    """A results folder's ``store.json`` was damaged and was rebuilt from its cells' records."""


def _read_json_or_none(path: Path) -> Any:
    try:
        return read_json(path)
    except DataFileError:
        return None


def read_store(root: str | os.PathLike) -> dict[str, Any]:
    """A results folder's ``store.json``; where it is damaged (not JSON, not a store), what it
    said rebuilt from the cells, each of which records its data set (`StoreRebuiltWarning`).

    Raises
    ------
    DataFileError
        When it is damaged and its cells do not name exactly one data set.
    """
    info = Path(root) / STORE_FILE
    try:
        held = read_json(info)
        problem = "" if isinstance(held, dict) and isinstance(held.get("dataset"), dict) else "is not a store"
    except DataFileError as exc:
        held, problem = None, str(exc).removeprefix(f"{info}: ")
    if not problem:
        return held
    named = set()
    for cell in sorted(Path(root).glob("cells/*/*/cell.json")):
        record = _read_json_or_none(cell)
        dataset = record.get("dataset") if isinstance(record, dict) else None
        if isinstance(dataset, dict) and isinstance(dataset.get("manifest_sha256"), str):
            named.add((str(dataset.get("name")), dataset["manifest_sha256"]))
    if len(named) != 1:
        found = "no cell names its data set" if not named else f"its cells name {len(named)} data sets"
        raise DataFileError(info, f"{problem}, and {found}: remove {root} or choose another --out")
    name, sha256 = named.pop()
    warnings.warn(
        f"{info} {problem}; rebuilt from its cells (data set {name!r})", StoreRebuiltWarning, stacklevel=2
    )
    return {"format": STORE_FORMAT, "dataset": {"name": name, "manifest_sha256": sha256}}


def _stamp(path: Path) -> dict[str, int]:
    stat = path.stat()
    return {"bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def file_digests(folder: Path) -> dict[str, dict[str, Any]]:
    """sha256, size and modification time of every file in a result folder being written (its
    record lists them, so a stored result that was damaged later is found and made again)."""
    return {
        p.name: {"sha256": sha256_file(p), **_stamp(p)} for p in sorted(Path(folder).iterdir()) if p.is_file()
    }


def stored_record(
    folder: Path, record_name: str, *, verify: bool = False
) -> tuple[dict[str, Any] | None, str | None]:
    """The record of the result stored in ``folder`` and why it cannot be reused (None: it can).

    Its record (``cell.json`` or ``detection.json``) must parse, name a known status and list its
    other files, each present. A file whose size or modification time differs from the record's is
    hashed and must match its sha256; with ``verify`` every file is hashed (a results folder of the
    full abc leaderboard holds 18 GB: hashing it all takes about 40 s, a stat of each file none).
    A record written before checksums were kept is checked by reading its files instead."""
    try:
        record = read_json(folder / record_name)
    except DataFileError as exc:
        return None, f"{record_name} {exc.problem}"
    if not isinstance(record, dict) or record.get("status") not in STATUSES:
        return None, f"{record_name} names no known status"
    files = record.get("files")
    if isinstance(files, dict):
        for name, expected in files.items():
            path = folder / name
            if not path.is_file():
                return record, f"{name} is missing"
            unchanged = isinstance(expected, dict) and _stamp(path) == {
                k: expected.get(k) for k in ("bytes", "mtime_ns")
            }
            if (verify or not unchanged) and sha256_file(path) != (expected or {}).get("sha256"):
                return record, f"{name} does not match its sha256 in {record_name}"
        return record, None
    try:  # no checksums: every file must at least be readable
        for path in folder.iterdir():
            if path.suffix == ".json":
                read_json(path)
            elif path.suffix == ".npz":
                with np.load(path, allow_pickle=False) as data:
                    for key in data.files:
                        data[key]
    except (DataFileError, OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        return (
            record,
            f"{path.name} cannot be read ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
        )
    return record, None


def commit_folder(final: Path, write: Callable[[Path], None], *, replace: bool = False) -> bool:
    """Write a folder under a temporary name with ``write(tmp)``, then rename it to ``final``.

    Returns False (and discards the new folder) when ``final`` already exists and ``replace`` is
    false: another worker finished the same result first."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.{secrets.token_hex(4)}.part"
    tmp.mkdir()
    try:
        write(tmp)
        for child in tmp.iterdir():
            _fsync_path(child)
        if replace and final.exists():
            old = final.parent / f".{final.name}.{secrets.token_hex(4)}.old.part"
            os.rename(final, old)
            os.rename(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            try:
                os.rename(tmp, final)
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                shutil.rmtree(tmp, ignore_errors=True)
                return False
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        failure = write_failure(exc, final)
        if failure is not None:  # disk full: one line naming the folder
            raise failure from exc
        raise
    _fsync_path(final.parent, directory=True)
    return True


def remove_folder(folder: Path) -> None:
    """Delete a stored result: renamed to a temporary name first, so that a run killed while
    deleting leaves a ``.part`` folder (`ResultsStore.remove_partial` clears it), never a
    half-deleted result that looks whole. A folder already gone is no error."""
    folder = Path(folder)
    doomed = folder.parent / f".{folder.name}.{secrets.token_hex(4)}.part"
    try:
        os.rename(folder, doomed)
    except FileNotFoundError:
        return
    shutil.rmtree(doomed, ignore_errors=True)


class ResultsStore:
    """A results folder tied to one data set (see the module docstring for its layout).

    Parameters
    ----------
    root : path
        The results folder (created when missing).
    dataset_dir : path
        The data set the results belong to.
    force : bool
        Take over a folder that holds results of another data set (they stay, but are not read).
    """

    def __init__(
        self, root: str | os.PathLike, dataset_dir: str | os.PathLike, *, force: bool = False
    ) -> None:
        self.root = Path(root)
        self.dataset_dir = Path(dataset_dir)
        manifest = self.dataset_dir / MANIFEST_NAME
        if not manifest.is_file():
            raise DataFileError(self.dataset_dir, f"is not a data set folder (no {MANIFEST_NAME})")
        self.manifest_sha256 = sha256_file(manifest)
        held_manifest = read_json(manifest)
        self.dataset_name = held_manifest.get("name", self.dataset_dir.name)
        if self.root.exists() and not self.root.is_dir():
            raise ValueError(f"{self.root} is a file; --out must name a folder")
        info = self.root / STORE_FILE
        mine = {
            "format": STORE_FORMAT,
            "dataset": {
                "name": self.dataset_name,
                "manifest_sha256": self.manifest_sha256,
                # Which generator made the data (a leaderboard names it: abc before and after a
                # recalibration are different benchmarks).
                **{k: held_manifest[k] for k in ("generator", "generator_version") if k in held_manifest},
            },
        }
        stored = read_store(self.root) if info.is_file() else None
        if stored is not None:
            held = stored.get("dataset", {})
            if held.get("manifest_sha256") != self.manifest_sha256 and not force:
                raise ValueError(
                    f"{self.root} holds results of data set {held.get('name')!r} "
                    f"(manifest {str(held.get('manifest_sha256'))[:12]}), not of {self.dataset_dir}; "
                    "choose another --out or pass --force"
                )
        elif self.root.is_dir() and any(p for p in self.root.iterdir() if not p.name.startswith(".")):
            raise ValueError(f"{self.root} is not empty and is not a results folder; choose another --out")
        self.root.mkdir(parents=True, exist_ok=True)
        if stored != mine:  # new, rebuilt from the cells, or of another generator version
            write_json(info, mine)

    @staticmethod
    def open_existing(root: str | os.PathLike) -> dict[str, Any]:
        """The ``store.json`` of an existing results folder (for reading results without the data)."""
        info = Path(root) / STORE_FILE
        if not info.is_file():
            raise DataFileError(root, f"is not a results folder (no {STORE_FILE})")
        return read_store(root)

    # --- identities and paths -------------------------------------------------------------------

    def detection_identity(self, sequence: str, detector) -> dict[str, Any]:
        return {
            "dataset": self.manifest_sha256,
            "sequence": sequence,
            "detector": detector.identity(),
            "version": __version__,
        }

    def detection_path(self, sequence: str, detector) -> Path:
        key = digest(self.detection_identity(sequence, detector))
        return self.root / "detections" / _safe(sequence) / f"{_safe(detector.label)}-{key}"

    def shared_path(self, detection_path: Path) -> Path:
        """Where a run keeps the tables its detection's trackers share (`stella_bench.grid.shared`)."""
        return self.root / SHARED_FOLDER / detection_path.parent.name / detection_path.name

    def remove_shared(self) -> None:
        """Delete every shared table (a run's, or what a killed run left: the next run clears it
        when it starts, so a half-deleted folder is no risk)."""
        shutil.rmtree(self.root / SHARED_FOLDER, ignore_errors=True)

    def cell_identity(
        self, sequence: str, detector, tracker, scoring: dict[str, Any], filters=()
    ) -> dict[str, Any]:
        """What produced a chain's cell: its detection's identity, its tracker, its filters (only
        where it has any: a chain without keeps the key it always had) and the scoring."""
        identity = {
            **self.detection_identity(sequence, detector),
            "tracker": tracker.identity(),
            "scoring": scoring,
        }
        if filters:
            identity["filters"] = [f.identity() for f in filters]
        return identity

    def pipeline_cell_identity(self, sequence: str, pipeline, scoring: dict[str, Any]) -> dict[str, Any]:
        """What produced a pipeline's cell (`stella_bench.grid.tasks.PipelineTask`)."""
        return {
            "dataset": self.manifest_sha256,
            "sequence": sequence,
            "pipeline": pipeline.identity(),
            "scoring": scoring,
            "version": __version__,
        }

    def cell_path(self, sequence: str, method: Method, identity: dict[str, Any]) -> Path:
        """Where the cell of ``method`` on ``sequence`` is stored: ``cells/<sequence>/<stages>-<key>``,
        the method's stage labels joined by '+' and the key of its ``identity`` (what produced it).

        A pipeline's or submission's cell stored before methods were recorded
        (``<label>+pipeline-<key>``, ``<name>+external-<key>``) is moved to this name here, so a
        run reuses it (its key is the same: the identity did not change)."""
        stages, key = "+".join(_safe(s) for s in method.stages), digest(identity)
        path = self.root / "cells" / _safe(sequence) / f"{stages}-{key}"
        if method.kind in _LEGACY_SUFFIXES and not path.exists():
            legacy = path.parent / f"{stages}+{_LEGACY_SUFFIXES[method.kind]}-{key}"
            with contextlib.suppress(FileNotFoundError):  # none stored: nothing to move
                os.rename(legacy, path)
        return path

    # --- the data it reads ----------------------------------------------------------------------

    def check_sequences(self, dataset, entries, *, verify: bool = False, progress: bool = False) -> int:
        """Refuse to run on a sequence file that is not the one the manifest lists.

        A file is hashed and compared with the manifest's sha256 the first time this results folder
        sees it, and again whenever its size or modification time differs from what was recorded
        then (in ``verified.json``), or always with ``verify``. Returns how many files were hashed.

        Raises
        ------
        DataFileError
            Naming a file that is missing or whose sha256 differs from the manifest's.
        """
        from stella_bench._progress import progress_bar

        record_path = self.root / VERIFIED_FILE
        known = read_json(record_path) if record_path.is_file() else {}
        todo = []
        for entry in entries:
            path = dataset.file_path(entry)
            if not path.is_file():
                raise DataFileError(path, "is missing (the manifest lists it); regenerate or restore it")
            stamp = {**_stamp(path), "sha256": entry.sha256}
            if verify or known.get(entry.file) != stamp:
                todo.append((entry, path, stamp))
        total = sum(stamp["bytes"] for *_, stamp in todo)
        with progress_bar(
            total=total, unit="B", unit_scale=True, desc="check sequences", progress=progress
        ) as bar:
            for entry, path, stamp in todo:
                if sha256_file(path, progress=bar.update) != entry.sha256:
                    raise DataFileError(
                        path,
                        "does not match its sha256 in the manifest: it changed after the data set was "
                        "made (`stella-bench verify` lists every such file); regenerate or restore it",
                    )
                known[entry.file] = stamp
        if todo:
            write_json(record_path, known)
        return len(todo)

    # --- housekeeping ---------------------------------------------------------------------------

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the folder for one run at a time (released by the kernel if the run is killed)."""
        with open(self.root / ".lock", "a+") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise ValueError(f"{self.root} is in use by another stella-bench run") from None
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def remove_partial(self) -> int:
        """Delete the temporary folders an interrupted run left behind; returns how many."""
        n = 0
        for top in ("detections", "cells"):
            for part in (self.root / top).glob("*/.*.part"):
                shutil.rmtree(part, ignore_errors=True)
                n += 1
        return n


def iter_cells(root: str | os.PathLike) -> Iterator[dict[str, Any]]:
    """The ``cell.json`` of every current cell under ``root``, with ``path`` added and its
    ``method`` in today's form (`Method.from_record`), in a stable order.

    Current: of the folder's data set and of this stella-bench version (older versions' results
    are not comparable and are skipped), and, where several cells share a sequence, method
    and scoring (a plugin's source was edited, so its key changed), the one written last."""
    info = ResultsStore.open_existing(root)
    sha = info["dataset"]["manifest_sha256"]
    latest: dict[tuple, tuple[int, str, dict]] = {}
    for path in sorted(Path(root).glob("cells/*/*/cell.json")):
        cell = read_json(path)
        if cell.get("dataset", {}).get("manifest_sha256") != sha or cell.get("version") != __version__:
            continue
        cell["path"] = str(path.parent)
        cell["method"] = Method.from_record(cell).record()  # a record of either form, read alike
        slot = (cell["sequence"], cell["method"]["method"], json.dumps(cell.get("scoring"), sort_keys=True))
        stamp = (path.stat().st_mtime_ns, str(path))
        if slot not in latest or stamp > latest[slot][:2]:
            latest[slot] = (*stamp, cell)
    for _, _, cell in sorted(latest.values(), key=lambda item: item[2]["path"]):
        yield cell
