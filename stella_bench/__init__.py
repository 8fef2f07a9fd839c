"""stella-bench: the benchmark for event-based Lagrangian particle tracking.

The core is in floors, each importing only those below it: `data` (the event stream, the table
schemas, sequence and data set files), `formats` (event files in and out), `grid` (plugins,
registries, runner, results), `reports` (leaderboards) and `cli`. Physics lives in
`stella_bench.generators`, scoring in `stella_bench.metrics`, algorithms in `stella_bench.baselines`.
The names below are the public API; a plugin imports from `stella_bench.plugins` and tests itself
with `stella_bench.testing`.

They load on first use (PEP 562, as scikit-image loads its submodules), so that ``import
stella_bench`` and the command line's first line run before numpy, pandas and h5py are imported:
a Ctrl-C in the command's first second then ends in one line, not an import's traceback.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from stella_bench._version import __version__

#: Each public name and the module that defines it.
_SOURCES = {
    "Dataset": "stella_bench.data.dataset",
    "Manifest": "stella_bench.data.dataset",
    "SequenceEntry": "stella_bench.data.dataset",
    "open_dataset": "stella_bench.data.dataset",
    "sequence_entry": "stella_bench.data.dataset",
    "verify_dataset": "stella_bench.data.dataset",
    "write_manifest": "stella_bench.data.dataset",
    "EventStream": "stella_bench.data.events",
    "CLUSTER_COLUMNS": "stella_bench.data.schema",
    "GROUND_TRUTH_COLUMNS": "stella_bench.data.schema",
    "SPLITS": "stella_bench.data.schema",
    "TRACK_COLUMNS": "stella_bench.data.schema",
    "validate_clusters": "stella_bench.data.schema",
    "validate_ground_truth": "stella_bench.data.schema",
    "validate_tracks": "stella_bench.data.schema",
    "SequenceFile": "stella_bench.data.sequence",
    "open_sequence": "stella_bench.data.sequence",
    "write_sequence": "stella_bench.data.sequence",
    "DataFileError": "stella_bench.errors",
    "Detector": "stella_bench.grid.plugins",
    "Pipeline": "stella_bench.grid.plugins",
    "SequenceInput": "stella_bench.grid.plugins",
    "Tracker": "stella_bench.grid.plugins",
    "param": "stella_bench.grid.plugins",
}

if TYPE_CHECKING:  # what static tools and editors see
    from stella_bench.data.dataset import (
        Dataset,
        Manifest,
        SequenceEntry,
        open_dataset,
        sequence_entry,
        verify_dataset,
        write_manifest,
    )
    from stella_bench.data.events import EventStream
    from stella_bench.data.schema import (
        CLUSTER_COLUMNS,
        GROUND_TRUTH_COLUMNS,
        SPLITS,
        TRACK_COLUMNS,
        validate_clusters,
        validate_ground_truth,
        validate_tracks,
    )
    from stella_bench.data.sequence import SequenceFile, open_sequence, write_sequence
    from stella_bench.errors import DataFileError
    from stella_bench.grid.plugins import Detector, Pipeline, SequenceInput, Tracker, param


def __getattr__(name: str) -> Any:
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module 'stella_bench' has no attribute {name!r}")
    value = getattr(importlib.import_module(source), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_SOURCES})


__all__ = [
    "CLUSTER_COLUMNS",
    "GROUND_TRUTH_COLUMNS",
    "SPLITS",
    "TRACK_COLUMNS",
    "DataFileError",
    "Dataset",
    "Detector",
    "EventStream",
    "Manifest",
    "Pipeline",
    "SequenceEntry",
    "SequenceFile",
    "SequenceInput",
    "Tracker",
    "__version__",
    "open_dataset",
    "open_sequence",
    "param",
    "sequence_entry",
    "validate_clusters",
    "validate_ground_truth",
    "validate_tracks",
    "verify_dataset",
    "write_manifest",
    "write_sequence",
]
