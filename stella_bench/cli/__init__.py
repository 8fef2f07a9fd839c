"""The command line: the top floor of the core, importing every folder below it.

`app` builds the parser and runs a command (``main``); `grid` holds run, leaderboard, score and
demo; `formats` convert, import and disc-gt; `train` the learned detectors' training; `info` the
summaries that ``info`` prints. Commands import the generators, metrics and baselines inside their
handlers, so the core never depends on them at import time.
"""

from stella_bench.cli.app import build_parser, main

__all__ = ["build_parser", "main"]
