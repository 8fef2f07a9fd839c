"""The learned detectors: `HeatmapDetector` ('heatmap', the MvHeatDET role) and
`RecurrentDetector` ('recurrent', the RVT role), and the scheme they share with the exported
models of `exported`.

Per window of dt: the input planes of the whole sensor (`inputs.planes`; for the shipped networks
already folded into the network's cells, `inputs.FoldedPlanes`), one pass of the network, the
score map's peaks (`decode.decode_heatmap`, no cap on their number), then the image detector's
gated Hungarian matching to the live clusters (`scheme.DetectionBook`). The events within
``support_px`` of a detection count for the scheme's ``min_events`` pruning. The networks are
trained on the ground truth, so their positions already sit on the particle, not ahead of it
with the ON events: those events are not handed to the trackers, so the paper's position
correction (the ``-corr`` trackers) has nothing to measure and leaves the positions as they are.

Inference runs on one thread (``threads``): the runner's workers are the parallelism, and a fixed
thread count keeps the results bit for bit the same. The shipped networks run on onnxruntime
(``engine``: the ONNX export stored beside the model file, or one made in memory with torch where
there is none; `_onnx` says why), or on eager torch with ``engine=torch``. Both networks'
default engine is ``sparse``: `heatmap`'s network computed only near the window's events (`sparse`,
4 x faster at 1280 x 720 px), `recurrent`'s encoder computed so and its recurrence densely
(`sparse_recurrent`, 1.5 x); on the abc preset the same detections.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from stella_bench.data.events import EventStream
from stella_bench.plugins import Detector, Range, check_fields, param

from ..dbscan import SchemeParams
from ..scheme import DetectionBook, scheme_windows
from ._onnx import NAMES
from ._torch import require, torch_threads, unavailable_reason
from .decode import decode_heatmap
from .inputs import FoldedPlanes, planes

__all__ = [
    "ENGINES",
    "HeatmapDetector",
    "HeatmapParams",
    "LearnedParams",
    "PointsDetector",
    "RecurrentDetector",
    "ShippedParams",
    "support_of",
]

#: The shipped networks' inference engines: ``sparse`` computes near each window's events what
#: depends on the window alone (`sparse`, `sparse_recurrent`); ``near-events`` (recurrent only)
#: also updates the state only near recent events, an approximation (`near_state`); the others
#: run the dense network.
ENGINES = ("sparse", "near-events", "onnxruntime", "torch")


@dataclass(frozen=True)
class LearnedParams(SchemeParams):
    model: str = param("", "", "model file (.npz from `stella-bench train`); '' = the shipped abc weights")
    threshold: float = param(
        0.5, "", "a heatmap peak must score at least this (0..1)", search=Range(0.2, 0.9)
    )
    support_px: float = param(
        3.0, "px", "events this close to a detection count for min_events", search=Range(1.0, 6.0)
    )
    threads: int = param(1, "threads", "torch threads for inference")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("support_px",), at_least_one=("threads",))
        if not 0 < self.threshold < 1:
            raise ValueError(f"threshold must lie in (0, 1); got {self.threshold!r}")


@dataclass(frozen=True)
class ShippedParams(LearnedParams):
    engine: str = param(
        "sparse",
        "",
        "inference: 'sparse' (computed near the window's events: heatmap's whole network, "
        "recurrent's encoder, its state densely; a recurrent model of another architecture runs "
        "on onnxruntime), 'near-events' (recurrent only: as 'sparse', and the state updated only "
        "near the last two windows' events, an approximation), 'onnxruntime' (the dense network "
        "exported on load) or 'torch'",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}; got {self.engine!r}")


@dataclass(frozen=True)
class HeatmapParams(ShippedParams):
    reach_cells: int = param(
        1,
        "cells",
        "engine 'sparse': the score is computed within this many cells (stride px each) of a cell "
        "with an event; farther cells keep an empty window's score",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, non_negative=("reach_cells",))


def support_of(window: EventStream, detections: np.ndarray, radius_px: float) -> np.ndarray:
    """For each event of the window, the nearest detection within ``radius_px`` (its index), or -1."""
    if len(detections) == 0 or len(window) == 0:
        return np.full(len(window), -1, np.int64)
    d, nearest = cKDTree(detections[:, :2]).query(
        np.column_stack([window.x, window.y]).astype(float), distance_upper_bound=radius_px
    )
    return np.where(np.isfinite(d), nearest, -1).astype(np.int64)


class PointsDetector(Detector):
    """A network that maps each window's input planes to detections, in the paper's scheme.

    Subclasses set the input (``representation``, ``n_bins``, ``dt_s``, ``on_only`` through
    `_input`) and implement `_start` (a fresh state) and `_step` (planes [n_bins, H, W] and the
    state -> (N, 3) detections x, y, score and the new state)."""

    Params = LearnedParams
    requires: ClassVar[tuple[str, ...]] = ("torch",)
    #: Whether the network keeps a state from window to window (then every window, empty or not,
    #: passes through it).
    stateful: ClassVar[bool] = False
    #: The positions are trained on the ground truth: they already sit on the particle rather than
    #: ahead of it with the ON events, so the paper's position correction would move them twice.
    corrects_lead: ClassVar[bool] = True
    #: torch and onnxruntime pick their convolution kernels for the CPU (per instruction set): the
    #: detections' last bits differ between machines. The CI leaderboard's learned rows moved by
    #: at most 8e-6 (relative; HOTA's matching flipping for a few detections) between this
    #: project's AVX-512 machine and the same one limited to AVX2; 1e-3 leaves room for other
    #: CPUs while a retrained model or a changed decoder still moves them by far more.
    cross_cpu_rtol: ClassVar[float] = 1e-3

    @classmethod
    def unavailable_reason(cls) -> str | None:
        """Why this detector cannot run here (a missing optional dependency), or None."""
        return unavailable_reason(*cls.requires)

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        require(f"detector {self.name!r}", *self.requires)
        self._load()
        spec = self._input()
        for name in ("dt_s", "on_only"):
            given, trained = getattr(self.params, name), spec[name]
            if given != trained:
                raise ValueError(
                    f"detector {self.name!r}: the model works on {name}={trained!r}; got {name}={given!r} "
                    f"(train one for it: stella-bench train {self.name} --set {name}=...)"
                )

    def _load(self) -> None:
        """Load the model (in ``__init__``, so that a bad file fails before a grid starts)."""

    def _input(self) -> dict[str, Any]:
        raise NotImplementedError

    def fingerprint(self) -> str:
        """Identifies the model's weights in a result's path (retraining makes new results)."""
        raise NotImplementedError

    def _threads(self) -> contextlib.AbstractContextManager:
        """Fix the inference thread count for the run (torch's; `OnnxDetector` sets its own)."""
        return torch_threads(self.params.threads)

    def _start(self) -> Any:
        return None

    def _input_maker(self, spec: dict[str, Any], dt_us: int, width: int, height: int):
        """A function (window, t0_us) -> the network's input for that window: `inputs.planes`."""

        def make(window: EventStream, t0_us: int) -> np.ndarray:
            n_bins, representation = spec["n_bins"], spec["representation"]
            return planes(window.x, window.y, window.t, t0_us, dt_us, n_bins, width, height, representation)

        return make

    def _step(self, x: np.ndarray, state: Any, width: int, height: int) -> tuple[np.ndarray, Any]:
        raise NotImplementedError

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p, spec = self.params, self._input()
        stream, steps = scheme_windows(events, p)
        dt_us = round(p.dt_s * 1e6)
        book = DetectionBook(p.match_px, len(stream), keep_events=not self.corrects_lead)
        with self._threads():
            state = self._start()
            make_input = self._input_maker(spec, dt_us, stream.width, stream.height)
            for k, t0, t1, window in steps:
                if len(window) == 0 and not self.stateful:
                    continue
                found, state = self._step(make_input(window, t0), state, stream.width, stream.height)
                if len(found):
                    book.add(k, (t0 + t1) / 2, found[:, :2], support_of(window, found, p.support_px), window)
        stream = steps = window = state = None  # the ON events' copy and the last state: not pruned
        return book.table(p)


class _ShippedNetwork(PointsDetector):
    """A network of `networks` with weights from a model file (`model_file`), run by the
    ``engine`` the parameters name: the torch module itself, or an onnxruntime session of it
    (the export stored beside the model file where it is this model's, else one made in memory;
    `_onnx`). Either runs the network on input folded into cells (`networks.FoldedNet`, fed by
    `inputs.FoldedPlanes`)."""

    Params = ShippedParams

    @property
    def onnx_inputs(self) -> tuple[str, ...]:
        return NAMES[self.name][0]

    def _load(self) -> None:
        from .model_file import read_model, shipped_model

        model = read_model(self.params.model or shipped_model(self.name))
        if model.architecture.get("kind") != self.name:
            raise ValueError(
                f"detector {self.name!r}: {model.path} holds a {model.architecture.get('kind')!r} network"
            )
        self._model = model
        self._session = self._folded = self._sparse = None
        if self.params.engine == "near-events" and not self.stateful:
            raise ValueError(
                f"detector {self.name!r}: engine 'near-events' updates a recurrent state; this "
                f"network has none (its 'sparse' engine already computes near the events)"
            )
        self._uses_sparse = self.params.engine in ("sparse", "near-events") and self._splits(model)
        if self._uses_sparse:
            return  # `_sparse_engine` builds it for the sensor, at the first sequence
        if self.params.engine != "torch":  # onnxruntime, or a sparse engine this model cannot use
            from ._onnx import export_model, session, stored_session

            self._session = stored_session(model, self.params.threads)
            if self._session is None:
                self._session = session(export_model(model), self.params.threads)
        else:
            from .networks import FoldedNet, load_network

            self._folded = FoldedNet(load_network(model)).eval()

    def _threads(self) -> contextlib.AbstractContextManager:
        """torch's thread count for the torch engine; onnxruntime's sessions have their own."""
        return super()._threads() if self.params.engine == "torch" else contextlib.nullcontext()

    def _forward(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """One pass of the network on numpy inputs (each with its batch axis): its outputs."""
        if self._session is not None:
            return self._session.run(None, dict(zip(self.onnx_inputs, inputs, strict=True)))
        import torch

        with torch.inference_mode():
            out = self._folded(*(torch.from_numpy(x) for x in inputs))
        return [o.numpy() for o in (out if isinstance(out, tuple) else (out,))]

    def _input(self) -> dict[str, Any]:
        return self._model.input

    @classmethod
    def recipe(cls, settings: dict[str, Any] | None = None):
        """The training recipe with ``settings`` (checked: an unknown or mistyped one is named)."""
        from .training import recipe_for

        return recipe_for(cls.name, settings)

    @classmethod
    def train(cls, dataset_dir, out, *, recipe=None, progress: bool = True, restart: bool = False):
        """Train this detector's network (`training.train`) with ``recipe`` (default: `recipe`())."""
        from .training import train

        return train(
            cls.name, dataset_dir, out, recipe=recipe or cls.recipe(), progress=progress, restart=restart
        )

    @classmethod
    def training_settings(cls) -> list[dict[str, Any]]:
        """The recipe's settings with their defaults, units and meanings."""
        from stella_bench.grid.plugins import describe_params

        from .training import RECIPES

        return describe_params(RECIPES[cls.name])

    @classmethod
    def _splits(cls, model) -> bool:
        """Whether the ``sparse`` engine runs this model (else it runs on onnxruntime)."""
        return False

    def _make_sparse(self, rows: int, cols: int):
        """The sparse engine for a grid of ``rows`` x ``cols`` cells."""
        raise NotImplementedError

    def _sparse_engine(self, rows: int, cols: int):
        """The sparse engine of this sensor's cell grid, kept for the next sequence of the same
        size (an empty window's response, which it computes first, takes 0.2-1.3 s)."""
        engine = self._sparse
        if engine is None or (engine.rows, engine.cols) != (rows, cols):
            engine = self._sparse = self._make_sparse(rows, cols)
        return engine

    def _input_maker(self, spec: dict[str, Any], dt_us: int, width: int, height: int):
        """The folded input (`inputs.FoldedPlanes`), or for the sparse engine its non-zero entries."""
        m = self._model
        folded = FoldedPlanes(
            dt_us, spec["n_bins"], width, height, m.stride, spec["representation"], m.log_input
        )
        if self._uses_sparse:
            self._sparse_engine(*folded.cells)
            return lambda window, t0_us: folded.entries(window.x, window.y, window.t, t0_us)
        return lambda window, t0_us: folded.fill(window.x, window.y, window.t, t0_us)

    def fingerprint(self) -> str:
        return self._model.sha256

    def _decode(self, out: np.ndarray, width: int, height: int) -> np.ndarray:
        out = out[0]
        return decode_heatmap(out[0], out[1:], self._model.stride, self.params.threshold, width, height)


class HeatmapDetector(_ShippedNetwork):
    name = "heatmap"
    description = (
        "learned (MvHeatDET role): CNN on stacked pseudo-frames, centre heatmap + offsets, Hungarian matching"
    )
    Params = HeatmapParams

    @classmethod
    def _splits(cls, model) -> bool:
        return True  # every heatmap architecture

    def _make_sparse(self, rows: int, cols: int):
        from .sparse import SparseHeatmap, heatmap_layers

        layers = heatmap_layers(self._model)
        return SparseHeatmap(layers, rows, cols, self.params.reach_cells, self.params.threads)

    def _step(self, x, state, width, height):
        if self._uses_sparse:
            return self._decode(self._sparse.maps(*x)[None], width, height), state
        (out,) = self._forward(x[None])
        return self._decode(out, width, height), state


class RecurrentDetector(_ShippedNetwork):
    name = "recurrent"
    description = (
        "learned (RVT role): ConvGRU on event tensors, state carried across windows, heatmap + offsets"
    )
    stateful = True

    @classmethod
    def _splits(cls, model) -> bool:
        from .sparse_recurrent import splits

        return splits(model)

    def _make_sparse(self, rows: int, cols: int):
        if self.params.engine == "near-events":
            from .near_state import MEMORY_WINDOWS, NearEventsRecurrent

            return NearEventsRecurrent(self._model, rows, cols, MEMORY_WINDOWS, self.params.threads)
        from .sparse_recurrent import SplitRecurrent

        return SplitRecurrent(self._model, rows, cols, self.params.threads)

    def _step(self, x, state, width, height):
        if self._uses_sparse:
            if state is None:
                state = self._sparse.start()
            out, state = self._sparse.step(*x, state)
            return self._decode(out, width, height), state
        if state is None:  # a sequence starts from a zero state (what RecurrentNet makes of an empty one)
            state = np.zeros((1, self._model.hidden, *self._model.state_cells(*x.shape[1:])), np.float32)
        out, state = self._forward(x[None], state)
        return self._decode(out, width, height), state
