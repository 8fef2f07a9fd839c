"""The ``train`` command: fit a trainable detector (one with a ``train`` classmethod, such as the
learned `heatmap` and `recurrent`) to a data set, found through the registry like any plugin."""

from __future__ import annotations

import argparse
from pathlib import Path

from stella_bench.cli.help_format import DefaultsHelpFormatter
from stella_bench.grid.plugin_spec import parse_value
from stella_bench.grid.registry import DETECTORS

__all__ = ["add_train_command"]


def _settings(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(
                f"--set {item!r}: expected KEY=VALUE (see `stella-bench train DETECTOR --help-settings`)"
            )
        out[key] = parse_value(value)
    return out


def _trainable(name: str):
    cls = DETECTORS.get(name)
    if not callable(getattr(cls, "train", None)):
        trainable = [n for n in DETECTORS.names() if callable(getattr(DETECTORS.get(n), "train", None))]
        raise ValueError(f"detector {name!r} cannot be trained; trainable: {', '.join(trainable) or 'none'}")
    return cls


def _cmd_train(args: argparse.Namespace) -> int:
    cls = _trainable(args.detector)
    if args.help_settings:
        for s in cls.training_settings():
            default = f"{s['default']} {s['unit']}".strip()
            print(f"  {s['name']} = {default}: {s['description']}")
        return 0
    if not args.dataset:
        raise ValueError("--dataset is required")
    settings = _settings(args.set)
    if args.epochs is not None:
        settings["epochs"] = args.epochs
    recipe = cls.recipe(settings)  # a bad setting fails before anything else
    dataset = Path(args.dataset)
    out = Path(args.out) if args.out else Path(f"{args.detector}-{dataset.resolve().name}.npz")
    if out.exists() and not args.force:
        raise ValueError(f"{out} exists; pass --force to train again (or choose another --out)")
    result = cls.train(dataset, out, recipe=recipe, progress=True, restart=args.force)
    resumed = f", resumed after epoch {result.resumed_from}" if result.resumed_from else ""
    print(
        f"wrote {result.path}: the weights of epoch {result.best_epoch} of {result.epochs_run} "
        f"(val loss {result.best_val_loss:.4f}{resumed}; {result.wall_s:.0f} s)"
    )
    export = result.path.with_suffix(".onnx")
    if export.is_file():
        print(f"wrote {export}: its ONNX export (the detector runs it without importing torch)")
    print(
        f"use it with: stella-bench run DATASET --detectors {args.detector} "
        f"--set detector.{args.detector}.model={out}"
    )
    return 0


def add_train_command(sub) -> None:
    """Add ``train`` to the CLI's subparsers."""
    p = sub.add_parser(
        "train",
        help="train a learned detector on a data set's train split (early stopping on val; resumable)",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("detector", help="a trainable detector (heatmap, recurrent)")
    p.add_argument("--dataset", help="data set folder with train and val sequences")
    p.add_argument("--epochs", type=int, help="most epochs (default: the recipe's)")
    p.add_argument("--out", help="model file to write (default: DETECTOR-DATASET.npz here)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a recipe setting (repeatable)"
    )
    p.add_argument("--force", action="store_true", help="train again from scratch, replacing --out")
    p.add_argument("--help-settings", action="store_true", help="list the recipe's settings and exit")
    p.set_defaults(func=_cmd_train)
