"""The units of work of a grid run and what a worker does with each, one module per role:

- `definitions`: the tasks, plain data (a `DetectTask` runs one detector on one sequence and
  stores its cluster table; a `TrackTask` runs one tracker on a stored detection, then the
  chain's filters, scores the tracks against the ground truth and stores the cell; a
  `PipelineTask` does the same for a pipeline, which needs no detection);
- `worker`: `execute` and `record_timeout`, what a worker does with a task;
- `stages`: the measurements of a stage (time, memory) and a failure's record;
- `cache`: what a worker keeps between the tasks of one sequence (`SequenceCache`);
- `cells`: a stored cell's files.

The local process pool and a Dask cluster run the same `execute`; nothing a plugin does stops the
grid (its exception, invalid output or timeout becomes the cell's status).
"""

from __future__ import annotations

from .cells import (
    CELL_FILE,
    CLUSTERS_FILE,
    DETECTION_FILE,
    SCORES_FILE,
    TRACKS_FILE,
    load_scores,
    save_scores,
    write_cell_files,
)
from .definitions import CellTask, DetectTask, PipelineTask, SequenceTask, TrackTask, input_label
from .stages import DATA_STAGE, PIPELINE, plugin_traceback
from .worker import execute, record_timeout

__all__ = [
    "CELL_FILE",
    "CLUSTERS_FILE",
    "DATA_STAGE",
    "DETECTION_FILE",
    "PIPELINE",
    "SCORES_FILE",
    "TRACKS_FILE",
    "CellTask",
    "DetectTask",
    "PipelineTask",
    "SequenceTask",
    "TrackTask",
    "execute",
    "input_label",
    "load_scores",
    "plugin_traceback",
    "record_timeout",
    "save_scores",
    "write_cell_files",
]
