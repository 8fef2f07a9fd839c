"""Tuned configurations as data: the params file `stella-bench tune` writes and `run`/`score`
read with ``--params``.

One file holds one chain, a detector x tracker pair and the filters after it (none by default): each
plugin's name and the values the study chose (and any it held fixed with ``--set``), where they came
from (study, trial, trial count, split, the data set's manifest sha256) and the trial's scores on
that split. It is JSON, so a paper's supplement can carry it and a reader can see what was tuned::

    {"format": "stella-bench tuned parameters", "format_version": 1,
     "detector": {"name": "pixelwise", "params": {"overlap": 0.31, "min_pixels": 4}},
     "tracker": {"name": "kalman", "params": {"q_velocity": 2300.0}},
     "tuning": {"split": "val", "n_trials": 40, "study": "...", "trial": 17, ...},
     "dataset": {"name": "abc", "manifest_sha256": "..."},
     "val_scores": {"hota": 0.71, ...}}

A chain with filters adds ``"filters": [{"name": "uod", "params": {"threshold": 2.4}}, ...]`` in
the order they run, and says ``"format_version": 2``, so that a stella-bench that reads only
version 1 (and would run the pair without its filters) refuses the file instead. A pair's file stays
version 1, byte for byte what it was.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stella_bench._version import __version__
from stella_bench.data._atomic import atomic_write_text
from stella_bench.errors import DataFileError
from stella_bench.grid.plugin_spec import PluginSpec, resolve_plugin, tuning_text

__all__ = [
    "FORMAT",
    "TunedPair",
    "json_scalar",
    "read_params_file",
    "tuned_pairs",
    "tuned_specs",
    "write_params_file",
]

FORMAT = "stella-bench tuned parameters"
#: The version a pair's file is written in; a chain with filters is written in `FILTERS_VERSION`.
FORMAT_VERSION = 1
FILTERS_VERSION = 2


@dataclass(frozen=True)
class TunedPair:
    """A detector x tracker pair, and the filters after it, with tuned parameters.

    Attributes
    ----------
    detector, tracker : str
        Registered names or ``module:Class``.
    detector_params, tracker_params : dict
        The values the study chose (and those it held fixed), by parameter name.
    tuning : dict
        The origin: ``split``, ``n_trials``, ``study``, ``trial``, ``objectives``, ``seed``.
    dataset : dict
        The data set tuned on: ``name`` and ``manifest_sha256``.
    scores : dict
        The trial's pooled metrics on the tuning split.
    filters : tuple of (str, dict)
        The filters run after the tracker, in order: each one's name and values (none: a pair).
    """

    detector: str
    tracker: str
    detector_params: dict[str, Any]
    tracker_params: dict[str, Any]
    tuning: dict[str, Any]
    dataset: dict[str, Any] = field(default_factory=dict)
    scores: dict[str, Any] = field(default_factory=dict)
    filters: tuple[tuple[str, dict[str, Any]], ...] = ()

    @property
    def origin(self) -> str:
        """'tuned (val, 40 trials)': what the leaderboard's tuning column says."""
        return tuning_text(self.tuning)

    def to_dict(self) -> dict[str, Any]:
        data = {
            "format": FORMAT,
            "format_version": FILTERS_VERSION if self.filters else FORMAT_VERSION,
            "stella_bench_version": __version__,
            "detector": {"name": self.detector, "params": self.detector_params},
            "tracker": {"name": self.tracker, "params": self.tracker_params},
        }
        if self.filters:
            data["filters"] = [{"name": name, "params": params} for name, params in self.filters]
        return {**data, "tuning": self.tuning, "dataset": self.dataset, "val_scores": self.scores}


def json_scalar(value: Any) -> Any:
    """A score for JSON: numpy scalars as Python numbers, NaN and infinities as None."""
    value = value.item() if hasattr(value, "item") else value
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_params_file(path: str | os.PathLike, pair: TunedPair) -> Path:
    """Write ``pair`` to ``path`` atomically (a reader never sees half a file); returns the path."""
    data = pair.to_dict()
    data["val_scores"] = {k: json_scalar(v) for k, v in pair.scores.items()}
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")
    return Path(path)


def _table(path: Path, data: dict, key: str) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise DataFileError(path, f"is not a tuned params file: {key!r} must be a table; got {value!r}")
    return value


def read_params_file(path: str | os.PathLike) -> TunedPair:
    """The tuned pair in ``path``.

    Raises
    ------
    FileNotFoundError
        When there is no such file.
    DataFileError
        One line naming the file: not JSON, not a params file, or a key missing.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--params {path}: no such file")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataFileError(path, f"is not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DataFileError(path, f'is not a tuned params file (no "format": "{FORMAT}")')
    if data.get("format_version") not in (FORMAT_VERSION, FILTERS_VERSION):
        raise DataFileError(
            path,
            f"has format_version {data.get('format_version')!r}; this stella-bench reads "
            f"{FORMAT_VERSION} and {FILTERS_VERSION}",
        )
    plugins = {kind: _plugin(path, kind, _table(path, data, kind)) for kind in ("detector", "tracker")}
    filters = data.get("filters", [])
    if not isinstance(filters, list):
        raise DataFileError(path, f"filters must be a list of tables; got {filters!r}")
    chain = tuple(_plugin(path, f"filters[{i}]", table) for i, table in enumerate(filters))
    tuning = _table(path, data, "tuning")
    return TunedPair(
        plugins["detector"][0],
        plugins["tracker"][0],
        plugins["detector"][1],
        plugins["tracker"][1],
        {**tuning, "file": path.name},
        data.get("dataset") or {},
        data.get("val_scores") or {},
        chain,
    )


def _plugin(path: Path, where: str, table: Any) -> tuple[str, dict[str, Any]]:
    """A plugin table's (name, params), refused in one line naming the file where it is not one."""
    name = table.get("name") if isinstance(table, dict) else None
    params = table.get("params", {}) if isinstance(table, dict) else None
    if not isinstance(name, str) or not name or not isinstance(params, dict):
        raise DataFileError(path, f"{where} needs a name and a params table; got {table!r}")
    return name, params


def tuned_specs(
    pair: TunedPair, sets: dict[tuple[str, str], dict[str, Any]] | None = None
) -> tuple[PluginSpec, PluginSpec, tuple[PluginSpec, ...]]:
    """The chain's detector, tracker and filter specs: the tuned values, then any ``--set`` on top.

    Raises
    ------
    ValueError
        When a plugin refuses a tuned value (it changed since the file was written), naming the file.
    """
    sets = sets or {}
    specs = []
    for kind, name, params in (
        ("detector", pair.detector, pair.detector_params),
        ("tracker", pair.tracker, pair.tracker_params),
        *(("filter", name, params) for name, params in pair.filters),
    ):
        origin = {k: pair.tuning.get(k) for k in ("file", "study", "trial", "n_trials", "split")}
        origin["dataset_sha256"] = pair.dataset.get("manifest_sha256")
        origin["params"] = sorted(params)
        if len(pair.tuning.get("objectives") or ()) > 1:  # a Pareto front's member: labelled by trial
            origin["pareto_trial"] = pair.tuning.get("trial")
        # A plugin the study left at its defaults is the default plugin (a learned detector tuned
        # only in its tracker shares the default row's detection).
        tuning = origin if params else None
        try:
            spec = resolve_plugin(kind, name, {**params, **sets.get((kind, name), {})}, tuning=tuning)
        except ValueError as exc:
            raise ValueError(f"--params {pair.tuning.get('file')}: {exc}") from None
        specs.append(spec)
    return specs[0], specs[1], tuple(specs[2:])


def tuned_pairs(
    files: list[str | os.PathLike], sets: dict[tuple[str, str], dict[str, Any]] | None = None
) -> list[tuple[PluginSpec, PluginSpec, tuple[PluginSpec, ...]]]:
    """The (detector, tracker, filters) specs of each params file (`tuned_specs`), each chain once.

    Raises
    ------
    ValueError
        When two files' chains differ but would share a leaderboard row's labels (rows and cells
        are keyed by them): one line naming both files.
    """
    out: dict[tuple[str, ...], tuple[str, list, tuple]] = {}  # labels -> (file, identities, chain)
    for f in files:
        chain = tuned_specs(read_params_file(f), sets)
        det, trk, filters = chain
        stages = (det, trk, *filters)
        key = tuple(s.label for s in stages)
        identities = [s.identity() for s in stages]
        if key in out and out[key][1] != identities:
            raise ValueError(
                f"--params {f}: its row {'+'.join(key)} is that of {out[key][0]}, with other "
                "values; score them in separate results folders"
            )
        out.setdefault(key, (str(f), identities, chain))
    return [chain for *_, chain in out.values()]
