"""Data sets: a folder of sequence files described by ``manifest.json``.

The manifest records what produced the data (name, preset, generator and its version, the full
parameters, the seed) and, per sequence, its name, file, split and the sha256 of the file, so that
`verify_dataset` can prove a copy is the data set that was published. It holds no timestamps or
host names: the same seed gives the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from stella_bench._validation import check_choice
from stella_bench.data._atomic import atomic_write_text
from stella_bench.data.schema import SPLITS
from stella_bench.data.sequence import SequenceFile, open_sequence
from stella_bench.errors import DataFileError

__all__ = [
    "MANIFEST_NAME",
    "Dataset",
    "Manifest",
    "SequenceEntry",
    "open_dataset",
    "read_manifest",
    "sequence_entry",
    "sha256_file",
    "verify_dataset",
    "write_manifest",
]

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT_VERSION = 1
_HASH_BLOCK = 1 << 20


def sha256_file(path: str | os.PathLike, progress: Callable[[int], Any] | None = None) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks; ``progress(n_bytes)`` is called per block."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(_HASH_BLOCK):
            digest.update(block)
            if progress is not None:
                progress(len(block))
    return digest.hexdigest()


def _check_relative_file(name: str) -> str:
    """Refuse a manifest file name that could point outside the data set folder."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"sequence file must be a non-empty string; got {name!r}")
    posix = PurePosixPath(name)
    if posix.is_absolute() or "\\" in name or ":" in name or ".." in posix.parts:
        raise ValueError(f"sequence file must be a relative path inside the data set folder; got {name!r}")
    return name


@dataclass(frozen=True)
class SequenceEntry:
    """One sequence of a data set: its name, file (relative to the folder), split and sha256."""

    name: str
    file: str
    split: str
    sha256: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"sequence name must be a non-empty string; got {self.name!r}")
        _check_relative_file(self.file)
        check_choice(f"split of sequence {self.name!r}", self.split, SPLITS)
        if not (isinstance(self.sha256, str) and len(self.sha256) == 64):
            raise ValueError(f"sha256 of sequence {self.name!r} must be 64 hex digits; got {self.sha256!r}")


@dataclass(frozen=True)
class Manifest:
    """What a data set holds and what produced it (the content of ``manifest.json``)."""

    name: str
    generator: str
    generator_version: str
    sequences: tuple[SequenceEntry, ...]
    preset: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sequences", tuple(self.sequences))
        names = [s.name for s in self.sequences]
        files = [s.file for s in self.sequences]
        for label, values in (("name", names), ("file", files)):
            repeated = sorted({v for v in values if values.count(v) > 1})
            if repeated:
                raise ValueError(f"manifest lists sequence {label}(s) {repeated} more than once")

    def to_json(self) -> str:
        """The manifest as JSON text with sorted keys (deterministic bytes)."""
        data = {"format_version": MANIFEST_FORMAT_VERSION, **asdict(self)}
        return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Manifest:
        """Build a manifest from parsed JSON; raise ``ValueError`` naming what is missing or wrong."""
        if not isinstance(data, dict):
            raise ValueError(f"manifest must be a JSON object; got {type(data).__name__}")
        version = data.get("format_version")
        if version != MANIFEST_FORMAT_VERSION:
            raise ValueError(f"manifest format_version must be {MANIFEST_FORMAT_VERSION}; got {version!r}")
        missing = [k for k in ("name", "generator", "generator_version", "sequences") if k not in data]
        if missing:
            raise ValueError(f"manifest lacks key(s) {missing}")
        if not isinstance(data["sequences"], list):
            raise ValueError("manifest 'sequences' must be a list")
        entries = []
        for i, entry in enumerate(data["sequences"]):
            if not isinstance(entry, dict) or set(entry) != {"name", "file", "split", "sha256"}:
                raise ValueError(
                    f"manifest sequence {i} must have exactly name, file, split, sha256; got {entry!r}"
                )
            entries.append(SequenceEntry(**entry))
        known = {"name", "generator", "generator_version", "preset", "params", "seed"}
        return cls(sequences=tuple(entries), **{k: v for k, v in data.items() if k in known})


def sequence_entry(
    directory: str | os.PathLike, file: str, split: str, name: str | None = None
) -> SequenceEntry:
    """Describe a sequence file already written inside ``directory`` (computes its sha256)."""
    _check_relative_file(file)
    return SequenceEntry(
        name=name or PurePosixPath(file).stem,
        file=file,
        split=split,
        sha256=sha256_file(Path(directory) / file),
    )


def write_manifest(directory: str | os.PathLike, manifest: Manifest) -> Path:
    """Write ``manifest.json`` into ``directory`` atomically and return its path."""
    path = Path(directory) / MANIFEST_NAME
    atomic_write_text(path, manifest.to_json())
    return path


def _manifest_path(directory: Path) -> Path:
    if not directory.exists():
        raise FileNotFoundError(f"{directory}: no such file or folder")
    if not directory.is_dir():
        raise DataFileError(directory, "is a file, not a data set folder")
    path = directory / MANIFEST_NAME
    if not path.is_file():
        raise DataFileError(directory, f"not a data set: no {MANIFEST_NAME}")
    return path


def read_manifest(directory: str | os.PathLike) -> Manifest:
    """Read and check ``manifest.json`` of a data set folder.

    Raises
    ------
    FileNotFoundError
        When the folder does not exist.
    DataFileError
        When it has no manifest, the manifest is not valid JSON or not a valid manifest, or it
        names a file outside the folder (``../x.h5``, an absolute path, a link that leads out).
    """
    directory = Path(directory)
    path = _manifest_path(directory)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFileError(path, f"not valid JSON ({exc})") from None
    try:
        manifest = Manifest.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise DataFileError(path, str(exc)) from None
    root = directory.resolve()
    for entry in manifest.sequences:
        if not (directory / entry.file).resolve().is_relative_to(root):
            raise DataFileError(path, f"sequence file {entry.file!r} leads outside the data set folder")
    return manifest


class Dataset:
    """A data set folder: its manifest and its sequences. Use `open_dataset` to make one."""

    def __init__(self, directory: Path, manifest: Manifest) -> None:
        self.path = directory
        self.manifest = manifest

    def __repr__(self) -> str:
        return f"Dataset({str(self.path)!r}, {self.manifest.name!r}, {len(self)} sequences)"

    def __len__(self) -> int:
        return len(self.manifest.sequences)

    def __iter__(self) -> Iterator[SequenceEntry]:
        return iter(self.manifest.sequences)

    def sequences(self, split: str | None = None) -> list[SequenceEntry]:
        """The sequence entries, in manifest order, of one split (or of all for None or 'all')."""
        if split in (None, "all"):
            return list(self.manifest.sequences)
        check_choice("split", split, (*SPLITS, "all"))
        return [s for s in self.manifest.sequences if s.split == split]

    def entry(self, name: str) -> SequenceEntry:
        """The entry of the sequence called ``name``."""
        for entry in self.manifest.sequences:
            if entry.name == name:
                return entry
        raise ValueError(
            f"data set {self.manifest.name!r} has no sequence {name!r}; it has {[s.name for s in self]}"
        )

    def file_path(self, entry: SequenceEntry | str) -> Path:
        """Path of a sequence file, by entry or name."""
        entry = self.entry(entry) if isinstance(entry, str) else entry
        return self.path / entry.file

    def open(self, entry: SequenceEntry | str) -> SequenceFile:
        """Open one sequence, by entry or name."""
        return open_sequence(self.file_path(entry))


def open_dataset(directory: str | os.PathLike) -> Dataset:
    """Open a data set folder (reads and checks the manifest; sequence files are opened on demand)."""
    directory = Path(directory)
    return Dataset(directory, read_manifest(directory))


@dataclass(frozen=True)
class VerifyProblem:
    """A sequence file that is missing, whose sha256 differs from the manifest's, or whose events
    `run` would refuse."""

    file: str
    problem: str  # "missing", "changed" or "invalid"
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.problem}: {self.file}" + (f" ({self.detail})" if self.detail else "")


def verify_dataset(directory: str | os.PathLike, *, progress: bool = False) -> list[VerifyProblem]:
    """Recompute the sha256 of every listed sequence file and compare it with the manifest, and
    check every event of each unchanged file as `run` reads them (inside the sensor, polarity
    0/1, sorted by t).

    Parameters
    ----------
    directory : str or os.PathLike
        The data set folder.
    progress : bool, default False
        Show a tqdm bar over the bytes read (on stderr).

    Returns
    -------
    list of VerifyProblem
        Empty when every file is present, unchanged and valid ('missing', 'changed', 'invalid').
    """
    from stella_bench._progress import progress_bar

    dataset = open_dataset(directory)
    paths = [(entry, dataset.file_path(entry)) for entry in dataset]
    total = sum(p.stat().st_size for _, p in paths if p.is_file())
    problems = []
    with progress_bar(total=total, unit="B", unit_scale=True, desc="verify", progress=progress) as bar:
        for entry, path in paths:
            if not path.is_file():
                problems.append(VerifyProblem(entry.file, "missing"))
                continue
            digest = sha256_file(path, progress=bar.update)
            if digest != entry.sha256:
                problems.append(
                    VerifyProblem(entry.file, "changed", f"sha256 {digest}, manifest {entry.sha256}")
                )
                continue
            try:  # the file the manifest lists may itself be one that `run` refuses
                with dataset.open(entry) as seq:
                    seq.check_events()
            except DataFileError as exc:
                problems.append(VerifyProblem(entry.file, "invalid", str(exc).removeprefix(f"{path}: ")))
    return problems
