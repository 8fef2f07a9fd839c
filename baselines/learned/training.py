"""``stella-bench train``: fit a learned detector's network to a data set's ground truth.

Targets are the visible ground-truth positions at each window's centre time, as a CenterNet
heatmap (penalty-reduced focal loss, Law & Deng 2018 / Zhou et al. 2019) and L1 on the sub-pixel
offsets. Adam, its learning rate decaying along a cosine over the epochs. Samples are random
crops of clips drawn from the train split (`training_data`); the validation loss, on a fixed set
of val-split samples, decides early stopping and which epoch's weights are kept.

Deterministic for a seed and a thread count: the weights start from ``torch.manual_seed(seed)``,
epoch e draws its samples from ``default_rng([seed, e])``, and each epoch ends in a checkpoint
(weights, Adam's moments, the history) beside the output, so an interrupted run resumes where it
stopped and ends with the same weights as one that was never interrupted.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stella_bench._version import __version__
from stella_bench.data._atomic import atomic_path
from stella_bench.data._npz import save_npz
from stella_bench.data.dataset import open_dataset, sha256_file
from stella_bench.grid.plugins import _coerce, check_fields, describe_params, param

from ._torch import require, torch_threads
from .model_file import read_model, write_model
from .training_data import build_pool, make_batch

__all__ = ["RECIPES", "HeatmapRecipe", "RecurrentRecipe", "TrainResult", "recipe_for", "train"]


@dataclass(frozen=True)
class Recipe:
    """What ``stella-bench train`` takes with ``--set`` (and stores with the weights)."""

    dt_s: float = param(2e-3, "s", "window length (the detector's dt_s)")
    n_bins: int = param(2, "bins", "input planes per window (bin width dt_s / n_bins)")
    on_only: bool = param(True, "", "ON events only, as the baselines")
    channels: int = param(16, "channels", "width of the network's convolutions")
    epochs: int = param(40, "epochs", "most epochs (early stopping may end sooner)")
    steps_per_epoch: int = param(150, "steps", "optimiser steps per epoch")
    batch: int = param(16, "clips", "clips per step")
    crop_px: int = param(64, "px", "side of the square crops trained on")
    lr: float = param(2e-3, "", "Adam learning rate at the start (cosine decay to 0 over the epochs)")
    patience: int = param(8, "epochs", "stop after this many epochs without a lower val loss (0: never)")
    clips_per_sequence: int = param(150, "clips", "clips drawn from each train sequence")
    val_clips: int = param(128, "clips", "fixed validation samples")
    max_sequences: int = param(0, "sequences", "use at most this many train sequences (0: all)")
    sigma_cells: float = param(0.75, "cells", "std of the target's Gaussian bump")
    offset_weight: float = param(1.0, "", "weight of the offsets' L1 loss")
    seed: int = param(0, "", "seed of the weights and of the samples")
    threads: int = param(1, "threads", "torch threads (the weights depend on the count)")
    stride: int = param(2, "px", "side of the pixel blocks folded into one output cell")
    stem: int = param(3, "px", "kernel side of the first convolution on the folded grid (1 or 3)")

    #: The network this recipe trains, and the input it reads.
    kind = "heatmap"
    representation = "pseudo_frames"
    clip_windows = 1  # windows per sample
    warmup_windows = 0  # of which the first ones are not scored (the state warms up)

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("dt_s", "lr", "sigma_cells"),
            non_negative=("patience", "max_sequences", "offset_weight"),
            at_least_one=("n_bins", "channels", "epochs", "steps_per_epoch", "batch", "clips_per_sequence"),
        )
        check_fields(self, at_least_one=("val_clips", "threads", "stride"))
        if self.stem not in (1, 3):
            raise ValueError(f"stem must be 1 or 3; got {self.stem!r}")
        if self.crop_px < 8 or self.crop_px % self.stride:
            raise ValueError(f"crop_px must be >= 8 and a multiple of {self.stride}; got {self.crop_px!r}")
        if round(self.dt_s * 1e6) % self.n_bins:
            raise ValueError(
                f"n_bins must divide the window of {round(self.dt_s * 1e6)} us; got {self.n_bins!r}"
            )

    def architecture(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "n_bins": self.n_bins,
            "channels": self.channels,
            "stride": self.stride,
            "stem": self.stem,
        }

    def input(self) -> dict[str, Any]:
        return {
            "representation": self.representation,
            "n_bins": self.n_bins,
            "dt_s": self.dt_s,
            "on_only": self.on_only,
        }


@dataclass(frozen=True)
class HeatmapRecipe(Recipe):
    """`HeatmapNet` on ``n_bins`` stacked pseudo-frames, one window per sample."""

    depth: int = param(3, "layers", "3 x 3 convolutions after the stem (1-3)")

    def architecture(self) -> dict[str, Any]:
        return {**super().architecture(), "depth": self.depth}


@dataclass(frozen=True)
class RecurrentRecipe(Recipe):
    """`RecurrentNet` on event tensors: clips of ``clip_windows`` windows, the first
    ``warmup_windows`` of them only warming up the state."""

    n_bins: int = param(5, "bins", "event-tensor bins per window (bin width dt_s / n_bins)")
    hidden: int = param(16, "channels", "channels of the ConvGRU state")
    clips_per_sequence: int = param(40, "clips", "clips drawn from each train sequence")
    batch: int = param(4, "clips", "clips per step")
    val_clips: int = param(48, "clips", "fixed validation samples")
    steps_per_epoch: int = param(100, "steps", "optimiser steps per epoch")
    clip_windows: int = param(6, "windows", "windows per training clip (truncated backpropagation)")
    warmup_windows: int = param(2, "windows", "first windows of a clip that are not scored")

    state_pool: int = param(
        1, "cells", "the ConvGRU state's grid: this many output cells a side per state cell"
    )
    head: int = param(3, "cells", "kernel side of the head's first convolution (1 or 3)")

    kind = "recurrent"
    representation = "event_tensor"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self, at_least_one=("hidden", "clip_windows", "state_pool"), non_negative=("warmup_windows",)
        )
        if self.head not in (1, 3):
            raise ValueError(f"head must be 1 or 3; got {self.head!r}")
        if self.warmup_windows >= self.clip_windows:
            raise ValueError(
                f"warmup_windows must be < clip_windows ({self.clip_windows}); got {self.warmup_windows!r}"
            )

    def architecture(self) -> dict[str, Any]:
        return {
            **super().architecture(),
            "hidden": self.hidden,
            "state_pool": self.state_pool,
            "head": self.head,
        }


RECIPES: dict[str, type[Recipe]] = {"heatmap": HeatmapRecipe, "recurrent": RecurrentRecipe}


def recipe_for(detector: str, overrides: dict[str, Any] | None = None) -> Recipe:
    """The recipe for ``detector`` with ``overrides`` (checked: unknown keys and wrong types are named)."""
    if detector not in RECIPES:
        raise ValueError(f"detector {detector!r} cannot be trained; trainable: {', '.join(RECIPES)}")
    cls = RECIPES[detector]
    fields = {f["name"]: f for f in describe_params(cls)}
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise ValueError(f"train {detector!r} has no setting(s) {unknown}; valid: {', '.join(fields)}")
    hints = {f.name: type(f.default) for f in dataclasses.fields(cls)}
    values = {k: _coerce("train", detector, k, v, hints[k]) for k, v in overrides.items()}
    return cls(**values)


@dataclass(frozen=True)
class TrainResult:
    """What `train` made: the model file, the epochs run, the best epoch and its val loss."""

    path: Path
    epochs_run: int
    best_epoch: int
    best_val_loss: float
    history: list[dict[str, float]]
    resumed_from: int  # epochs already done in the checkpoint (0: a fresh start)
    wall_s: float


def _loss(torch, logits, heat, offsets, mask, offset_weight: float):
    """Penalty-reduced focal loss on the score (alpha 2, beta 4) per positive, plus L1 on the
    offsets of the cells near a particle."""
    F = torch.nn.functional
    s = logits[:, 0]
    p = torch.sigmoid(s)
    pos = heat >= 1.0
    focal = -(
        torch.where(pos, (1 - p) ** 2 * F.logsigmoid(s), (1 - heat) ** 4 * p**2 * F.logsigmoid(-s))
    ).sum() / pos.sum().clamp(min=1)
    l1 = ((logits[:, 1:] - offsets).abs().sum(dim=1) * mask).sum() / mask.sum().clamp(min=1)
    return focal + offset_weight * l1


def _clip_loss(torch, net, recipe: Recipe, batch) -> Any:
    """Mean loss over a batch's scored windows."""
    t = {k: torch.from_numpy(getattr(batch, k)) for k in ("inputs", "heat", "offsets", "mask")}
    total, n = 0.0, 0
    if recipe.kind == "recurrent":
        h = torch.zeros(0)
        for w in range(recipe.clip_windows):
            out, h = net.logits(t["inputs"][:, w], h)
            if w >= recipe.warmup_windows:
                total = total + _loss(
                    torch, out, t["heat"][:, w], t["offsets"][:, w], t["mask"][:, w], recipe.offset_weight
                )
                n += 1
    else:
        out = net.logits(t["inputs"][:, 0])
        total, n = (
            _loss(torch, out, t["heat"][:, 0], t["offsets"][:, 0], t["mask"][:, 0], recipe.offset_weight),
            1,
        )
    return total / n


def _checkpoint_path(out: Path) -> Path:
    return out.with_name(out.name + ".checkpoint.npz")


def _state_arrays(torch, net, opt) -> dict[str, np.ndarray]:
    arrays = {f"w.{k}": v.detach().numpy().copy() for k, v in net.state_dict().items()}
    for i, st in opt.state_dict()["state"].items():
        for key, value in st.items():
            arrays[f"opt.{i}.{key}"] = torch.as_tensor(value).numpy().copy()
    return arrays


def _save_checkpoint(
    path: Path, meta: dict, arrays: dict[str, np.ndarray], best: dict[str, np.ndarray]
) -> None:
    out = {"meta": np.array(json.dumps(meta, sort_keys=True)), **arrays}
    out.update({f"best.{k}": v for k, v in best.items()})
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        save_npz(f, out)


def _load_checkpoint(torch, path: Path, net, opt) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"]))
        arrays = {k: npz[k] for k in npz.files if k != "meta"}
    net.load_state_dict({k[2:]: torch.from_numpy(v) for k, v in arrays.items() if k.startswith("w.")})
    state = opt.state_dict()
    for key, value in arrays.items():
        if key.startswith("opt."):
            _, i, name = key.split(".", 2)
            state["state"].setdefault(int(i), {})[name] = torch.from_numpy(value)
    opt.load_state_dict(state)
    best = {k[5:]: v for k, v in arrays.items() if k.startswith("best.")}
    return meta, best


def _write_export(model) -> None:
    """The model's ONNX export beside it (the detectors then run it without importing torch); an
    earlier model's export there goes first, whether or not the onnx package is here to write one."""
    from ._onnx import write_export
    from .model_file import export_path

    export_path(model.path).unlink(missing_ok=True)
    try:
        import onnx  # noqa: F401 - what writes the export's metadata
    except ImportError:
        return
    write_export(model)


def train(
    detector: str,
    dataset_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    recipe: Recipe | None = None,
    progress: bool = True,
    restart: bool = False,
) -> TrainResult:
    """Train ``detector``'s network on the data set's train split; write the best weights to ``out``.

    Parameters
    ----------
    detector : {'heatmap', 'recurrent'}
    dataset_dir : path
        A data set with ground truth and train and val splits.
    out : path
        The model file (``.npz``) to write; ``<out>.checkpoint.npz`` holds the progress meanwhile.
    recipe : Recipe, optional
        `recipe_for(detector)` by default.
    progress : bool
        A tqdm bar over the optimiser steps.
    restart : bool
        Ignore (and replace) a checkpoint left by an earlier run instead of resuming from it.

    Raises
    ------
    ValueError
        A data set without train or val sequences, sequences of different sizes, a recipe that
        does not match an existing checkpoint.
    """
    require(f"detector {detector!r}", "torch")
    import torch

    from stella_bench._progress import progress_bar

    from .networks import build_network

    recipe = recipe or recipe_for(detector)
    if recipe.kind != detector:
        raise ValueError(f"a {recipe.kind!r} recipe cannot train detector {detector!r}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dataset = open_dataset(dataset_dir)
    train_names = [e.name for e in dataset.sequences("train")]
    val_names = [e.name for e in dataset.sequences("val")]
    if not train_names or not val_names:
        raise ValueError(
            f"data set {dataset.manifest.name!r} needs train and val sequences; has "
            f"{len(train_names)} train and {len(val_names)} val"
        )
    if recipe.max_sequences:
        train_names = train_names[: recipe.max_sequences]
    manifest_sha = sha256_file(dataset.path / "manifest.json")
    identity = {
        "detector": detector,
        "recipe": dataclasses.asdict(recipe),
        "dataset": {"name": dataset.manifest.name, "manifest_sha256": manifest_sha},
    }
    started = time.perf_counter()
    dt_us = round(recipe.dt_s * 1e6)
    sample_kw = {
        "crop_px": recipe.crop_px,
        "n_bins": recipe.n_bins,
        "representation": recipe.representation,
        "stride": recipe.stride,
        "sigma_cells": recipe.sigma_cells,
    }
    pool_kw = {"dt_us": dt_us, "clip_windows": recipe.clip_windows, "on_only": recipe.on_only}
    with torch_threads(recipe.threads):
        torch.manual_seed(recipe.seed)
        net = build_network(recipe.architecture())
        opt = torch.optim.Adam(net.parameters(), lr=recipe.lr)
        ckpt = _checkpoint_path(out)
        meta = {**identity, "epoch": 0, "history": [], "best_val": None, "best_epoch": 0, "bad_epochs": 0}
        best: dict[str, np.ndarray] = {}
        if restart:
            ckpt.unlink(missing_ok=True)
        if ckpt.is_file():
            found, best = _load_checkpoint(torch, ckpt, net, opt)
            if {k: found.get(k) for k in identity} != json.loads(json.dumps(identity)):
                raise ValueError(
                    f"{ckpt} is the checkpoint of another training (detector, recipe or data set); "
                    "delete it or choose another --out"
                )
            meta = found
        resumed_from = meta["epoch"]
        pool = build_pool(
            dataset,
            train_names,
            clips_per_sequence=recipe.clips_per_sequence,
            rng=np.random.default_rng([recipe.seed, 1]),
            **pool_kw,
        )
        if recipe.crop_px > min(pool.width, pool.height):
            raise ValueError(f"crop_px={recipe.crop_px} exceeds the sensor ({pool.width} x {pool.height} px)")
        val_pool = build_pool(
            dataset,
            val_names,
            clips_per_sequence=recipe.val_clips,
            rng=np.random.default_rng([recipe.seed, 2]),
            **pool_kw,
        )
        val_rng = np.random.default_rng([recipe.seed, 3])
        val_idx = val_rng.choice(
            len(val_pool), size=recipe.val_clips, replace=len(val_pool) < recipe.val_clips
        )
        val_batches = [
            make_batch(val_pool, val_idx[i : i + recipe.batch], val_rng, **sample_kw)
            for i in range(0, len(val_idx), recipe.batch)
        ]
        bar = progress_bar(
            total=recipe.epochs * recipe.steps_per_epoch,
            initial=resumed_from * recipe.steps_per_epoch,
            desc=f"train {detector}",
            unit="step",
            progress=progress,
        )
        try:
            while meta["epoch"] < recipe.epochs and not (
                recipe.patience and meta["bad_epochs"] >= recipe.patience
            ):
                epoch = meta["epoch"]
                rng = np.random.default_rng([recipe.seed, 100 + epoch])
                for group in opt.param_groups:  # cosine decay over the epochs: fine offsets late on
                    group["lr"] = recipe.lr * 0.5 * (1 + math.cos(math.pi * epoch / recipe.epochs))
                net.train()
                losses = []
                for _ in range(recipe.steps_per_epoch):
                    clips = rng.integers(0, len(pool), recipe.batch)
                    loss = _clip_loss(torch, net, recipe, make_batch(pool, clips, rng, **sample_kw))
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    losses.append(float(loss.detach()))
                    bar.update(1)
                net.eval()
                with torch.no_grad():
                    val = float(np.mean([float(_clip_loss(torch, net, recipe, b)) for b in val_batches]))
                meta["history"].append(
                    {"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": val}
                )
                meta["epoch"] = epoch + 1
                if meta["best_val"] is None or val < meta["best_val"]:
                    meta.update(best_val=val, best_epoch=epoch + 1, bad_epochs=0)
                    best = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
                else:
                    meta["bad_epochs"] += 1
                bar.set_postfix(val=f"{val:.4f}", best=f"{meta['best_val']:.4f}")
                _save_checkpoint(ckpt, meta, _state_arrays(torch, net, opt), best)
        finally:
            bar.close()
    model_recipe = {
        "architecture": recipe.architecture(),
        "input": recipe.input(),
        "training": {
            **dataclasses.asdict(recipe),
            "clip_windows": recipe.clip_windows,
            "warmup_windows": recipe.warmup_windows,
        },
        "dataset": {**identity["dataset"], "train": train_names, "val": val_names},
        "history": meta["history"],
        "best_epoch": meta["best_epoch"],
        "best_val_loss": meta["best_val"],
        "versions": {"stella_bench": __version__, "torch": torch.__version__.split("+")[0]},
    }
    write_model(out, model_recipe, best)
    model = read_model(out)  # what was written reads back
    _write_export(model)
    ckpt.unlink(missing_ok=True)
    return TrainResult(
        out,
        meta["epoch"],
        meta["best_epoch"],
        meta["best_val"],
        meta["history"],
        resumed_from,
        time.perf_counter() - started,
    )
