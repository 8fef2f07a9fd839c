"""Options several commands share, declared once."""

from __future__ import annotations

import argparse

__all__ = ["add_execution_options", "add_track_format_options", "execution_options"]


def add_track_format_options(p: argparse.ArgumentParser, *, what: str = "tracks file") -> None:
    """``--format`` and ``--fps``: how a tracks file is read (`stella_bench.data.track_files`)."""
    from stella_bench.data.track_files import TRACK_FORMATS

    p.add_argument("--format", default="auto", choices=("auto", *TRACK_FORMATS), help=f"{what} format")
    p.add_argument("--fps", type=float, help="frame rate in Hz (trackpy csv only)")


def add_execution_options(p: argparse.ArgumentParser, *, timeout_help: str) -> None:
    """Where and how long cells run, and plugin parameters: ``--workers``, ``--executor``,
    ``--scheduler``, ``--timeout`` and ``--set`` (`run`, `score` and `tune`)."""
    from stella_bench.grid.executors import EXECUTORS

    p.add_argument("--workers", type=int, help="worker processes (default: the CPU count)")
    p.add_argument("--executor", default="local", choices=EXECUTORS, help="where the cells run")
    p.add_argument("--scheduler", help="Dask scheduler address (executor dask; default: a LocalCluster)")
    p.add_argument("--timeout", type=float, default=1800.0, help=timeout_help)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KIND.NAME.PARAM=VALUE",
        help="a plugin parameter: detector.NAME.param=value, tracker.NAME.param=value or "
        "pipeline.NAME.param=value (repeatable)",
    )


def execution_options(args: argparse.Namespace) -> dict:
    """`run_grid`'s keyword arguments from `add_execution_options`' options (timeout 0: none)."""
    return {
        "executor": args.executor,
        "workers": args.workers,
        "scheduler": args.scheduler,
        "timeout_s": None if args.timeout == 0 else args.timeout,
    }
