"""stella-bench: the benchmark for event-based Lagrangian particle tracking.

The core is in floors, each importing only those below it: `data` (the event stream, the table
schemas, sequence and data set files), `formats` (event files in and out), `grid` (plugins,
registries, runner, results), `reports` (leaderboards) and `cli`. Physics lives in
`stella_bench.generators`, scoring in `stella_bench.metrics`, algorithms in `stella_bench.baselines`.
The names below are the public API; a plugin needs only `Detector` or `Tracker` and `param`.
"""

from stella_bench._version import __version__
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
