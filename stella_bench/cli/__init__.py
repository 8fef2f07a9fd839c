"""The command line: the top floor of the core, importing every folder below it.

`app` builds the parser and runs a command (``main``); `grid` holds run, leaderboard, score and
demo; `formats` convert, import and disc-gt; `train` the learned detectors' training; `info` the
summaries that ``info`` prints. Commands import the generators, metrics and baselines inside their
handlers, so the core never depends on them at import time.
"""

from __future__ import annotations

from typing import Any

__all__ = ["build_parser", "main"]


def __getattr__(name: str) -> Any:
    # On first use, so that the console script (`_console`) loads before the command line does.
    if name in __all__:
        from stella_bench.cli import app

        return getattr(app, name)
    raise AttributeError(f"module 'stella_bench.cli' has no attribute {name!r}")
