"""The generator's stages as registered components: scene, route, sensor, readout and camera.

A sequence is made by one component of each kind, chained:

- **scene** (``stella_bench.scenes``): particle motion and ground truth. ``simulate(params, rng)``
  returns an object with ``spots_at(t_s, params)`` (spot centres x, y in px, std in px, peak in
  DN), ``fastest_px_s()``, ``ground_truth(params, can_fire)`` (the long-form table) and ``draws``
  (a JSON-able dict of what was drawn); optionally ``ground_truth_parts(params, can_fire,
  rows_per_part)``, the same table as DataFrames of whole tracks in rising track_id, which the
  data set generator then makes and writes one part at a time (`GroundTruthParts`);
- **route** (``stella_bench.routes``): how irradiance is sampled over time and fed to the sensor;
- **sensor** (``stella_bench.sensors``): the pixel model turning irradiance into events, and the
  rule saying which spot can fire at all;
- **readout** (``stella_bench.readouts``): what happens to the events between pixel and file;
- **camera** (``stella_bench.cameras``): a frame camera recording the same scene beside the event
  sensor (``none`` by default), the conventional-PTV reference. It is a kind of its own, not a
  sensor, so that both record one scene and one ground truth in one sequence file.

Each component declares its own parameters (`stella_bench.generators.params.Param`) and has a
name; a preset or ``--set`` selects one per kind (``scene=disc``) and sets parameters by their flat
names (``disc_rate_hz=20``), which are one namespace among the components chosen together. A
component may also declare *aliases*: a name that selects it with some parameters set (``sensor=
ideal`` is the DVS with every non-ideality off). Built-ins register through entry points exactly as
a third-party package does (pyproject.toml), so a new scene is one module plus one entry point.
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from stella_bench.grid.registry import Registry

if TYPE_CHECKING:
    from stella_bench.data.events import EventStream

    from .params import Param

__all__ = [
    "CAMERAS",
    "KINDS",
    "READOUTS",
    "ROUTES",
    "SCENES",
    "SENSORS",
    "CameraStage",
    "ReadoutStage",
    "RouteStage",
    "SceneStage",
    "SensorStage",
    "Stage",
    "StageLoadWarning",
    "stage",
    "stages_of",
]


class Stage:
    """A generator component: its kind, name, one-line description and parameters.

    Subclasses set the class attributes; the registry holds the class (or an instance) and
    `stage` returns an instance. Each kind's base (`SceneStage`, `RouteStage`, `SensorStage`,
    `CameraStage`, `ReadoutStage`) declares its methods abstract: a component that leaves one out
    is refused when it is built, naming the method.
    """

    kind: ClassVar[str] = ""
    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    #: The parameters this component reads, with their defaults; nothing else is recorded for it.
    params: ClassVar[tuple[Param, ...]] = ()
    #: Other selector values that choose this component, each with the parameters it sets.
    aliases: ClassVar[Mapping[str, Mapping[str, Any]]] = {}

    def check(self, params: dict[str, Any]) -> None:
        """Refuse parameter combinations this component cannot run (``ValueError``, one line)."""


class SceneStage(Stage, ABC):
    """What moves: particle motion and the ground truth."""

    kind = "scene"
    #: The value of the sequence file's ``generator`` attribute.
    generator: ClassVar[str] = ""
    #: Routes that can follow this scene (None: any).
    routes: ClassVar[tuple[str, ...] | None] = None

    @abstractmethod
    def simulate(self, params: dict[str, Any], rng: np.random.Generator) -> Any:
        """The scene's motion for one sequence: an object with ``spots_at``, ``fastest_px_s``,
        ``ground_truth(params, can_fire)`` and ``draws`` (`stella_bench.generators.scene.Scene`)."""

    @abstractmethod
    def peak_velocity_px_s(self, scene: Any, params: dict[str, Any]) -> float:
        """The data set's |U^| in px/s for this simulated scene."""

    #: The parameters that set `ground_truth_rows`, named when a sequence cannot fit in memory.
    size_params: ClassVar[tuple[str, ...]] = ("duration_s", "gt_rate_hz")

    def ground_truth_rows(self, params: dict[str, Any]) -> int:
        """At least how many (sample, particle) rows this scene's ground truth holds: the generator
        refuses a sequence whose rows cannot fit in memory before it allocates any. The default
        counts one particle per sample."""
        return int(params["duration_s"] * params["gt_rate_hz"]) + 1

    def after_readout(
        self, scene: Any, events: EventStream, params: dict[str, Any]
    ) -> tuple[EventStream, dict[str, int]]:
        """Events the scene removes after the readout (the disc's marker line), with counts."""
        return events, {}

    def check(self, params: dict[str, Any]) -> None:
        if self.routes is not None and params["route"] not in self.routes:
            raise ValueError(
                f"scene={self.name} needs route={' or '.join(self.routes)}; got route={params['route']}"
            )


class RouteStage(Stage, ABC):
    """How irradiance reaches the sensor: rendered frames, analytic sub-steps."""

    kind = "route"
    #: Whether ``events`` can also return the frames it rendered (``--frames``).
    keeps_frames: ClassVar[bool] = False

    @abstractmethod
    def events(
        self,
        scene: Any,
        params: dict[str, Any],
        sensor: Any,
        rng: np.random.Generator,
        *,
        frames: bool = False,
        progress: bool = False,
    ) -> tuple[EventStream, np.ndarray | None]:
        """The events of ``scene`` through ``sensor`` (a `SensorStage.build` result), and the
        rendered frames when ``frames`` is asked and the route keeps them (else None)."""


class SensorStage(Stage, ABC):
    """The pixel model."""

    kind = "sensor"

    @abstractmethod
    def build(self, params: dict[str, Any]) -> Any:
        """The configured sensor: ``start(irradiance0, rng)`` returns pixels that a route feeds
        (``feed(t0_us, t1_us, idx, irradiance)``, ``pending``) and then ``finish(duration_us, rng)``."""

    @abstractmethod
    def can_fire(self, params: dict[str, Any]) -> Callable[[np.ndarray], np.ndarray]:
        """The rule a scene's ground truth uses: from a spot's brightest-pixel irradiance above the
        background (DN), whether it can trigger an event at all (bool per spot)."""


class CameraStage(Stage, ABC):
    """A frame camera watching the same scene beside the event sensor (the conventional-PTV
    reference): frames integrated over each exposure, with their mid-exposure times."""

    kind = "camera"

    @abstractmethod
    def record(self, scene: Any, params: dict[str, Any], rng: np.random.Generator) -> Any:
        """The camera's recording of ``scene`` (a `stella_bench.generators.camera.CameraRecording`),
        or None for no camera. ``rng`` is the camera's own stream: the events do not depend on it."""


class ReadoutStage(Stage, ABC):
    """Between pixel and file."""

    kind = "readout"

    @abstractmethod
    def read(self, events: EventStream, params: dict[str, Any]) -> tuple[EventStream, dict[str, int]]:
        """The events as read out, with counts of what was lost or moved (file attributes)."""


SCENES = Registry("scene", "stella_bench.scenes")
ROUTES = Registry("route", "stella_bench.routes")
SENSORS = Registry("sensor", "stella_bench.sensors")
READOUTS = Registry("readout", "stella_bench.readouts")
CAMERAS = Registry("camera", "stella_bench.cameras")

#: kind -> (registry, base class), in the order the stages run.
KINDS: dict[str, tuple[Registry, type[Stage]]] = {
    "scene": (SCENES, SceneStage),
    "route": (ROUTES, RouteStage),
    "sensor": (SENSORS, SensorStage),
    "readout": (READOUTS, ReadoutStage),
    "camera": (CAMERAS, CameraStage),
}


def stage(kind: str, name: str) -> Stage:
    """The component ``name`` of ``kind`` ('scene', 'route', 'sensor', 'readout'), as an instance.

    Raises
    ------
    ValueError
        For an unknown name (listing the registered ones), or an object that is not a stage of
        that kind.
    """
    registry, base = KINDS[kind]
    try:
        obj = registry.get(name)
        instance = obj() if isinstance(obj, type) else obj
    except ValueError:
        raise
    except Exception as exc:  # a package's broken entry point: one line naming it, not a traceback
        raise ValueError(f"{kind} {name!r} cannot be loaded: {type(exc).__name__}: {exc}") from None
    if not isinstance(instance, base):
        raise ValueError(f"{kind} {name!r} is a {type(instance).__name__}, not a {base.__name__}")
    return instance


def stages_of(kind: str) -> list[Stage]:
    """Every registered component of ``kind`` that loads, in registration order; one that does not
    is left out with a `StageLoadWarning` (it fails only where it is chosen)."""
    loaded = []
    for entry in KINDS[kind][0].entries():
        try:
            loaded.append(stage(kind, entry.name))
        except ValueError as exc:
            warnings.warn(f"{kind}: {exc}", StageLoadWarning, stacklevel=2)
    return loaded


class StageLoadWarning(UserWarning):
    """A registered generator component could not be loaded."""
