"""The registered algorithms (installed as ``stella_bench.baselines``): representations, detectors
and trackers of the STELLA paper's Table 1.

May import the core, never ``stella_bench.generators``. Filled by the baselines issue.
"""

__all__: list[str] = []
