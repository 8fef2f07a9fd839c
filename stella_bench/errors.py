"""Exceptions that report a problem with the user's input rather than a bug in stella-bench.

The command line turns exactly these into a one-line message and exit status 2; anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations

import errno as errno_codes
import os

#: What a command prints on stderr when Ctrl-C stops it (exit status 130).
INTERRUPTED = "stella-bench: interrupted"

__all__ = [
    "INTERRUPTED",
    "USER_INPUT_ERRORS",
    "DataFileError",
    "InvalidOutputError",
    "MissingExtraError",
    "os_error_line",
    "write_failure",
]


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


#: The errors of a write that failed for want of room or permission, not for a bug: they become
#: one line naming the file being written.
_WRITE_ERRNOS = frozenset(
    {errno_codes.ENOSPC, errno_codes.EFBIG, errno_codes.EDQUOT, errno_codes.EROFS, errno_codes.EIO}
)


def os_error_line(exc: OSError) -> str:
    """``exc`` in one line: ``path: reason`` where it names a path, else its first line."""
    reason = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    reason = reason.splitlines()[0] if reason else type(exc).__name__
    if exc.filename is not None:
        return f"{os.fsdecode(exc.filename)}: {reason}"
    return reason


def write_failure(exc: BaseException, path: str | os.PathLike) -> OSError | None:
    """An ``OSError(errno, reason, path)`` when ``exc``, or an exception it arose from, is a failed
    write (disk full, file too large, read-only file system); else None.

    Libraries word these badly: h5py raises an OSError whose text runs to several lines, and then a
    RuntimeError while closing the file. The chain is walked so the first cause counts."""
    seen = 0
    while exc is not None and seen < 8:
        code = getattr(exc, "errno", None)
        if isinstance(exc, OSError) and code in _WRITE_ERRNOS:
            return OSError(code, f"cannot write: {os.strerror(code)}", os.fspath(path))
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return None
