"""Options several commands share, declared once."""

from __future__ import annotations

import argparse

__all__ = ["add_track_format_options"]


def add_track_format_options(p: argparse.ArgumentParser, *, what: str = "tracks file") -> None:
    """``--format`` and ``--fps``: how a tracks file is read (`stella_bench.data.track_files`)."""
    from stella_bench.data.track_files import TRACK_FORMATS

    p.add_argument("--format", default="auto", choices=("auto", *TRACK_FORMATS), help=f"{what} format")
    p.add_argument("--fps", type=float, help="frame rate in Hz (trackpy csv only)")
