"""Track matching and scores (installed as ``stella_bench.metrics``): the paper's metrics, HOTA,
ISBI 2012, detection scores.

Scoring only: may import the core, never ``stella_bench.baselines``. Filled by the metrics issue.
"""

__all__: list[str] = []
