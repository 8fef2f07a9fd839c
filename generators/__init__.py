"""Data set generators (installed as ``stella_bench.generators``): the ABC-like vortex flow, particle
optics, rendering, the DVS pixel model fed by rendered frames or exact sub-steps, and the presets.

Physics only: imports the core, never ``stella_bench.metrics`` or ``stella_bench.baselines``.
"""

from .dataset_gen import generate_dataset, sequence_seed
from .dvs import PixelArray, SensorConfig
from .params import PARAMS, SENSOR_PRESETS, resolve_params
from .presets import PRESETS, Preset
from .routes import frames_to_events
from .sequence_gen import generate_sequence

__all__ = [
    "PARAMS",
    "PRESETS",
    "SENSOR_PRESETS",
    "PixelArray",
    "Preset",
    "SensorConfig",
    "frames_to_events",
    "generate_dataset",
    "generate_sequence",
    "resolve_params",
    "sequence_seed",
]
