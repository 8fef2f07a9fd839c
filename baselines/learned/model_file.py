"""Model files: a network's weights and the recipe that made them, in one ``.npz``.

Members: ``recipe`` (a JSON string: the network's architecture, its input, the training recipe,
the data set and the validation history) and one float32 array per weight, named as in the
network's ``state_dict``. No pickle (docs/guide/conventions.md): ``torch.save`` would pickle,
so it is not used.
The same weights give the same bytes (`stella_bench.data._npz.save_npz`).

Beside ``MODEL.npz`` may lie ``MODEL.onnx`` (`export_path`): the network exported for
onnxruntime, naming the sha256 of the weights it was exported from (`_onnx.stored_session`), so
that the detectors run it without importing torch (`stella-bench train` writes it).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench.data._atomic import atomic_path
from stella_bench.data._npz import save_npz
from stella_bench.errors import DataFileError

__all__ = [
    "HEATMAP_DILATIONS",
    "ModelFile",
    "export_path",
    "pooled_cells",
    "read_model",
    "shipped_model",
    "write_model",
]

_WEIGHTS = Path(__file__).with_name("weights")

#: The heatmap network's 3 x 3 layers after the stem: their dilations, by the architecture's
#: ``depth`` (`networks.HeatmapNet`; here so that inference without torch knows them too).
HEATMAP_DILATIONS: dict[int, tuple[int, ...]] = {1: (2,), 2: (1, 2), 3: (1, 2, 1)}


def shipped_model(detector: str) -> Path:
    """The weights stella-bench ships for ``detector`` (trained on the abc preset)."""
    return _WEIGHTS / f"{detector}-abc.npz"


def pooled_cells(rows: int, cols: int, pool: int) -> tuple[int, int]:
    """The grid of ``pool`` x ``pool`` blocks of a ``rows`` x ``cols`` grid (partial blocks count):
    the recurrent state's, for the network (`networks.RecurrentNet`) and for inference alike."""
    return -(-rows // pool), -(-cols // pool)


def export_path(model_path: str | os.PathLike) -> Path:
    """Where a model file's ONNX export lies: beside it, ``.onnx`` for ``.npz``."""
    return Path(model_path).with_suffix(".onnx")


@dataclass(frozen=True)
class ModelFile:
    """A model file's contents: ``recipe`` (dict) and ``weights`` (name -> float32 array)."""

    path: Path
    recipe: dict[str, Any]
    weights: dict[str, np.ndarray]
    sha256: str

    @property
    def architecture(self) -> dict[str, Any]:
        return self.recipe["architecture"]

    @property
    def input(self) -> dict[str, Any]:
        """``representation``, ``n_bins``, ``dt_s`` and ``on_only``: what the network was trained on."""
        return self.recipe["input"]

    # What inference needs to know of the network, from its architecture record alone (no torch);
    # the defaults are those of `networks`' constructors.
    @property
    def stride(self) -> int:
        """Pixels per output cell, a side."""
        return int(self.architecture.get("stride", 2))

    @property
    def log_input(self) -> bool:
        """Whether the network takes log(1 + n) of its input (the recurrent one always does)."""
        return self.architecture["kind"] == "recurrent" or bool(self.architecture.get("log_input", False))

    @property
    def folded_channels(self) -> int:
        """Channels of the input folded into cells (`inputs.FoldedPlanes`)."""
        return int(self.input["n_bins"]) * self.stride**2

    @property
    def hidden(self) -> int:
        """Channels of the recurrent state."""
        return int(self.architecture.get("hidden", 16))

    def state_cells(self, rows: int, cols: int) -> tuple[int, int]:
        """The recurrent state's grid for an output grid of ``rows`` x ``cols`` cells."""
        return pooled_cells(rows, cols, int(self.architecture.get("state_pool", 1)))


def write_model(path: str | os.PathLike, recipe: dict[str, Any], weights: dict[str, np.ndarray]) -> Path:
    """Write a model file atomically (``.npz``); returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"recipe": np.array(json.dumps(recipe, sort_keys=True))}
    arrays.update({f"w.{k}": np.asarray(v, np.float32) for k, v in weights.items()})
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        save_npz(f, arrays, compress=True)
    return path


def read_model(path: str | os.PathLike) -> ModelFile:
    """Read a model file written by `write_model` (``stella-bench train``).

    Raises
    ------
    FileNotFoundError
        When there is no such file.
    DataFileError
        When the file is not a stella-bench model file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    data = path.read_bytes()
    try:
        with np.load(path, allow_pickle=False) as npz:
            recipe = json.loads(str(npz["recipe"]))
            weights = {k[2:]: npz[k] for k in npz.files if k.startswith("w.")}
        missing = [k for k in ("architecture", "input") if k not in recipe]
        if missing:
            raise KeyError(f"the recipe lacks {missing}")
    except (OSError, ValueError, KeyError) as exc:
        raise DataFileError(
            path, f"not a stella-bench model file (.npz from `stella-bench train`): {exc}"
        ) from None
    return ModelFile(path, recipe, weights, hashlib.sha256(data).hexdigest())
