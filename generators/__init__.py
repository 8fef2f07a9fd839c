"""Data set generators (installed as ``stella_bench.generators``): flows, particles, optics, the DVS
pixel model, the readout model, the rotating disc and the presets.

Physics only: may import the core (``stella_bench.events``, ``stella_bench.sequence``, ...), never
``stella_bench.metrics`` or ``stella_bench.baselines``. Filled by the generator issue.
"""

__all__: list[str] = []
