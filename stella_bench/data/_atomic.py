"""Atomic file creation: write to a temporary name in the target folder, then rename into place.

A reader never sees a half-written file: either the old file (or none) or the complete new one.
The temporary name starts with a dot and ends in ``.part`` so that listings and globs for ``*.h5``
or ``manifest.json`` never pick it up.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from stella_bench.errors import write_failure

__all__ = ["atomic_path", "atomic_write_text"]


def _fsync_path(path: Path, *, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:  # some file systems do not allow opening a folder; durability is best effort
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _on_target(exc: OSError, target: Path) -> OSError:
    """``exc`` (raised on the temporary file) as the same error on ``target``."""
    return type(exc)(exc.errno, exc.strerror or str(exc), os.fspath(target))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``, else delete it.

    The caller writes the complete file to the yielded path (with any library: h5py, json, ...).
    When the ``with`` block raises, the temporary file is removed and ``path`` is left untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # Not tempfile.mkstemp: it creates the file with mode 0600, and a data set should get the
    # permissions the user's umask gives any other file.
    while True:
        tmp = target.parent / f".{target.name}.{secrets.token_hex(4)}.part"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
        except OSError as exc:  # the user named the target, not our temporary file
            raise _on_target(exc, target) from None
    try:
        yield tmp
        _fsync_path(tmp)
        os.replace(tmp, target)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        failure = write_failure(exc, target)
        if failure is not None:  # disk full: one line naming the file, not h5py's paragraphs
            raise failure from exc
        if isinstance(exc, OSError) and exc.filename is not None and Path(os.fsdecode(exc.filename)) == tmp:
            raise _on_target(exc, target) from exc
        raise
    _fsync_path(target.parent, directory=True)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
