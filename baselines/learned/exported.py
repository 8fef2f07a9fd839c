"""``torchscript:PATH`` and ``onnx:PATH``: a model trained elsewhere (the original RVT or MvHeatDET,
say), scored in the benchmark's scheme (`detectors.PointsDetector`).

The contract, per window of ``dt_s`` (docs/guide/learned.md):

- **In**: float32 [1, n_bins, H, W], the whole sensor (H x W px, rows y, columns x): with
  ``representation='pseudo_frames'`` each plane is 1 where at least one event fell in its bin of
  dt_s / n_bins and 0 elsewhere; with ``'event_tensor'`` it is the event count.
- **Out**, either
  - a heatmap [1, 3, H', W'] of stride s = W / W' (an integer): channel 0 the particle-centre
    score in 0..1, channels 1 and 2 the particle's (dx, dy) from the cell centre
    (s i + (s - 1) / 2, s j + (s - 1) / 2), px. Peaks are the 3 x 3 local maxima scoring at least
    ``threshold``;
  - or detections [N, 3]: x, y (px, pixel centres at integers) and a score; those scoring at
    least ``threshold`` are kept.
- **State** (TorchScript only): a module whose ``forward`` takes two tensors is called as
  ``out, state = model(x, state)``, with ``torch.zeros(0)`` as the first window's state; every
  window, empty or not, then passes through it.

The shipped `heatmap` and `recurrent` networks follow the same contract, so
``torch.jit.script(net).save(PATH)`` (or ``torch.onnx.export`` for `heatmap`) gives a model these
detectors run with the same detections.
"""

from __future__ import annotations

import contextlib
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from stella_bench.plugins import check_fields, param

from .decode import decode_heatmap
from .detectors import LearnedParams, PointsDetector
from .inputs import REPRESENTATIONS

__all__ = ["ExportedParams", "OnnxDetector", "TorchscriptDetector"]


@dataclass(frozen=True)
class ExportedParams(LearnedParams):
    model: str = param("", "", "the exported model file (given in the name: torchscript:PATH)")
    representation: str = param("pseudo_frames", "", "input planes: 'pseudo_frames' or 'event_tensor'")
    n_bins: int = param(2, "bins", "input planes per window (bin width dt_s / n_bins)")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, at_least_one=("n_bins",))
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {REPRESENTATIONS}; got {self.representation!r}")
        if round(self.dt_s * 1e6) % self.n_bins:
            raise ValueError(
                f"n_bins must divide the window of {round(self.dt_s * 1e6)} us; got {self.n_bins!r}"
            )


class _Exported(PointsDetector):
    Params = ExportedParams
    scheme: ClassVar[str]
    path: ClassVar[str] = ""

    @classmethod
    def bound(cls, path: str) -> type[_Exported]:
        """This detector with its model file fixed: the class ``scheme:PATH`` names."""
        if not path:
            raise ValueError(f"{cls.scheme}: give the model file, as {cls.scheme}:PATH")
        return type(
            cls.__name__, (cls,), {"name": f"{cls.scheme}:{path}", "path": path, "__module__": cls.__module__}
        )

    def __init__(self, **params: Any) -> None:
        if self.path:
            params.setdefault("model", self.path)
        super().__init__(**params)

    def _file(self) -> Path:
        path = Path(self.params.model)
        if not path.is_file():
            raise FileNotFoundError(f"detector {self.name!r}: model file {path} does not exist")
        return path

    def _input(self) -> dict[str, Any]:
        p = self.params
        return {"representation": p.representation, "n_bins": p.n_bins, "dt_s": p.dt_s, "on_only": p.on_only}

    def fingerprint(self) -> str:
        return hashlib.sha256(self._file().read_bytes()).hexdigest()

    def _detections(self, out: np.ndarray, width: int, height: int) -> np.ndarray:
        """Detections (N, 3) from either output form of the contract."""
        out = np.asarray(out, np.float32)
        if out.ndim == 2 and out.shape[1] == 3:
            keep = out[:, 2] >= self.params.threshold
            inside = (
                (out[:, 0] >= -0.5)
                & (out[:, 0] < width - 0.5)
                & (out[:, 1] >= -0.5)
                & (out[:, 1] < height - 0.5)
            )
            return out[keep & inside].astype(float)
        if out.ndim == 4 and out.shape[:2] == (1, 3):
            stride = width / out.shape[3]
            s = round(stride)
            if s < 1 or -(-width // s) != out.shape[3] or -(-height // s) != out.shape[2]:
                raise ValueError(
                    f"detector {self.name!r}: a heatmap of {out.shape[2]} x {out.shape[3]} cells does not "
                    f"tile a {height} x {width} px sensor with an integer stride"
                )
            return decode_heatmap(out[0, 0], out[0, 1:], s, self.params.threshold, width, height)
        raise ValueError(
            f"detector {self.name!r}: the model returned shape {tuple(out.shape)}; the contract is "
            "[1, 3, H', W'] (score, dx, dy) or [N, 3] (x, y, score)"
        )


class TorchscriptDetector(_Exported):
    """A TorchScript model (``torch.jit.save``), stateless or carrying a state."""

    name = "torchscript"
    scheme = "torchscript"
    description = "a user's TorchScript model (torchscript:PATH) under the learned-detector contract"

    def _load(self) -> None:
        import warnings

        import torch

        with warnings.catch_warnings():
            # torch >= 2.10 deprecates TorchScript for torch.export, but still loads and runs it;
            # models made for RVT and MvHeatDET are TorchScript, so the warning is only noise here.
            warnings.simplefilter("ignore", DeprecationWarning)
            self._module = torch.jit.load(str(self._file()), map_location="cpu").eval()
        # Each file decides for itself: forward(x) is stateless, forward(x, state) carries a state.
        self.stateful = len(self._module.forward.schema.arguments) - 1 == 2  # less self

    def _start(self):
        import torch

        return torch.zeros(0) if self.stateful else None

    def _step(self, x, state, width, height):
        import torch

        with torch.inference_mode():
            if self.stateful:
                out, state = self._module(torch.from_numpy(x)[None], state)
            else:
                out = self._module(torch.from_numpy(x)[None])
        return self._detections(out.numpy(), width, height), state


class OnnxDetector(_Exported):
    """An ONNX model run by onnxruntime on the CPU (stateless: one input, one output)."""

    name = "onnx"
    scheme = "onnx"
    description = "a user's ONNX model (onnx:PATH, run by onnxruntime) under the learned-detector contract"
    requires = ("onnxruntime",)  # not torch: the input planes and the decoding are numpy

    def _threads(self):
        return contextlib.nullcontext()  # the session's intra_op_num_threads is set in _load

    def _load(self) -> None:
        from ._onnx import session

        self._session = session(self._file(), self.params.threads)
        if len(self._session.get_inputs()) != 1:
            raise ValueError(
                f"detector {self.name!r}: an ONNX model takes one input (stateless); this one takes "
                f"{len(self._session.get_inputs())}"
            )
        self._input_name = self._session.get_inputs()[0].name

    def _step(self, x, state, width, height):
        (out, *_) = self._session.run(None, {self._input_name: x[None]})
        return self._detections(out, width, height), state
