"""Track matching and scores (installed as ``stella_bench.metrics``): the STELLA paper's metrics made
exact, HOTA, CLEAR MOT and IDF1, the ISBI 2012 measures, and detection-only scores.

Scoring only: imports the core, never ``stella_bench.baselines``.
"""

from .evaluate import SequenceScores, evaluate, pool
from .specs import METRIC_SPECS, METRICS, MetricSpec
from .truth import TruthOnGrid, truth_on_grid, truth_on_grid_parts

__all__ = [
    "METRICS",
    "METRIC_SPECS",
    "MetricSpec",
    "SequenceScores",
    "TruthOnGrid",
    "evaluate",
    "pool",
    "truth_on_grid",
    "truth_on_grid_parts",
]
