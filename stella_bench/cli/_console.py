"""The ``stella-bench`` console script: the command line's imports inside a Ctrl-C guard.

The installed script imports this module before anything else (``stella_bench`` and
``stella_bench.cli`` load their names on first use, so nothing heavy comes with it); the command
line itself (numpy, pandas, h5py, numba: about a second) is imported here, so that a Ctrl-C while
it loads ends as one during the command does, in one line and exit status 130, not in an import's
traceback.

A process interrupted this way may still end by the signal itself after that line (status -2;
the shell's status is 130 either way): observed with CPython 3.11 on some Ctrl-Cs that the
command caught, where the interpreter re-raises SIGINT at exit.
"""

from __future__ import annotations

import sys

from stella_bench.errors import INTERRUPTED


def main() -> int:
    """Run the command line (`stella_bench.cli.app.main`); a Ctrl-C outside a command's own
    handling (while importing, while the parser and the registries load) is one line, 130."""
    try:
        from stella_bench.cli.app import main as run

        return run()
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130
