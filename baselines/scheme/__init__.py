"""The paper's time-stepping scheme shared by the detectors: half-open windows of dt, local
clusters per window matched to the live global clusters, then stitching and pruning.

One module per step, in the order a detection runs them:

- `windows`: the windows [k dt, (k + 1) dt) of a stream, as streams or as index ranges for a
  compiled window loop, and the detection of such a loop into its cluster table;
- `matching`: a window's points matched to the live clusters of the window before (closest first,
  or the optimal assignment);
- `rows`: the books the rows are kept in, window by window (`ClusterBook` and its row stores);
- `point_book`: point detections and the events under them (`DetectionBook`: image, learned);
- `pruning`: stitching, the ``min_windows`` / ``min_events`` rules and the final cluster table;
- `medians`: medians by group, the clusters' positions.

The names below are the scheme's public face, imported from here by the detectors.
"""

from .matching import match_hungarian, match_nearest, match_nearest_compiled, pairs_within
from .medians import group_median, median_by_group
from .point_book import DetectionBook
from .pruning import prune, stitch_and_prune, surviving_clusters
from .rows import ClusterBook, EdgeRows, RowStore
from .windows import (
    compiled_detection,
    emit_rows,
    event_rows,
    pixel_keys,
    row_buffers,
    scheme_stream,
    scheme_windows,
    window_bounds,
    windows,
)

__all__ = [
    "ClusterBook",
    "DetectionBook",
    "EdgeRows",
    "RowStore",
    "compiled_detection",
    "emit_rows",
    "event_rows",
    "group_median",
    "match_hungarian",
    "match_nearest",
    "match_nearest_compiled",
    "median_by_group",
    "pairs_within",
    "pixel_keys",
    "prune",
    "row_buffers",
    "scheme_stream",
    "scheme_windows",
    "stitch_and_prune",
    "surviving_clusters",
    "window_bounds",
    "windows",
]
