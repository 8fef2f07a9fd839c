"""Data set generators (installed as ``stella_bench.generators``): the ABC-like vortex flow, particle
optics, rendering, the DVS pixel model fed by rendered frames or exact sub-steps, and the presets.

A sequence is made by registered stages, one of each kind: scene, route, sensor, readout and camera
(`stella_bench.generators.stages`); each declares its own parameters.

Physics only: imports the core, never ``stella_bench.metrics`` or ``stella_bench.baselines``.
"""

from .dataset_gen import generate_dataset, sequence_seed
from .dvs import PixelArray, SensorConfig
from .params import COMMON_PARAMS, catalogue, resolve_params
from .presets import PRESETS, Preset
from .routes import frames_to_events
from .sequence_gen import GroundTruthParts, generate_sequence
from .stages import CameraStage, ReadoutStage, RouteStage, SceneStage, SensorStage, stage

__all__ = [
    "COMMON_PARAMS",
    "PRESETS",
    "CameraStage",
    "GroundTruthParts",
    "PixelArray",
    "Preset",
    "ReadoutStage",
    "RouteStage",
    "SceneStage",
    "SensorConfig",
    "SensorStage",
    "catalogue",
    "frames_to_events",
    "generate_dataset",
    "generate_sequence",
    "resolve_params",
    "sequence_seed",
    "stage",
]
