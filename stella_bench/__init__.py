"""stella-bench: the benchmark for event-based Lagrangian particle tracking.

The core holds the data model (`EventStream`, the track-table schemas), the file formats
(sequence files, data set manifests), the plugin registries and the command line. Physics lives in
`stella_bench.generators`, scoring in `stella_bench.metrics`, algorithms in `stella_bench.baselines`.
"""

from ._version import __version__
from .dataset import (
    Dataset,
    Manifest,
    SequenceEntry,
    open_dataset,
    sequence_entry,
    verify_dataset,
    write_manifest,
)
from .errors import DataFileError
from .events import EventStream
from .schema import (
    CLUSTER_COLUMNS,
    GROUND_TRUTH_COLUMNS,
    SPLITS,
    TRACK_COLUMNS,
    validate_clusters,
    validate_ground_truth,
    validate_tracks,
)
from .sequence import SequenceFile, open_sequence, write_sequence

__all__ = [
    "CLUSTER_COLUMNS",
    "GROUND_TRUTH_COLUMNS",
    "SPLITS",
    "TRACK_COLUMNS",
    "DataFileError",
    "Dataset",
    "EventStream",
    "Manifest",
    "SequenceEntry",
    "SequenceFile",
    "__version__",
    "open_dataset",
    "open_sequence",
    "sequence_entry",
    "validate_clusters",
    "validate_ground_truth",
    "validate_tracks",
    "verify_dataset",
    "write_manifest",
    "write_sequence",
]
