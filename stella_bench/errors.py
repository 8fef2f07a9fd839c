"""Exceptions that report a problem with the user's input rather than a bug in stella-bench.

The command line turns exactly these into a one-line message and exit status 2; anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations

import os

__all__ = ["USER_INPUT_ERRORS", "DataFileError", "InvalidOutputError", "MissingExtraError"]


class DataFileError(ValueError):
    """A file or folder exists but is not what it should be (wrong format, truncated, incomplete).

    Parameters
    ----------
    path : str or os.PathLike
        The file or folder at fault; it starts the message.
    problem : str
        What is wrong with it, phrased for the user.
    """

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class InvalidOutputError(ValueError):
    """A plugin returned a table that fails its schema (a missing column, a wrong dtype, NaN).

    The runner records such a cell as ``invalid`` rather than ``failed``: the plugin ran, but what
    it produced cannot be scored."""


class MissingExtraError(ValueError):
    """A plugin needs an optional dependency that is not installed; the message names the plugin
    and the command that installs it (``pip install 'stella-bench[ai]'``)."""


#: What the CLI reports in one line with exit status 2. ``ValueError`` covers the validation of
#: parameters and data (``DataFileError`` is one); ``FileNotFoundError`` a path that does not exist.
USER_INPUT_ERRORS: tuple[type[Exception], ...] = (ValueError, FileNotFoundError, IsADirectoryError)
