"""A sequence's rendered frames spooled to an unnamed temporary file as they are made, and read
back one at a time: `generate --frames` without holding the frames in memory (a full abc
sequence has 2001 frames of 1280 x 720 px, 1.8 GB).

The file is `tempfile.TemporaryFile`: on POSIX it has no name from the start, so nothing is left
behind however the process ends, and its pages are the kernel's page cache, not the process's
resident memory.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

__all__ = ["FrameSpool"]


class FrameSpool:
    """Frames [height, width] of uint8, appended in order, read back by index.

    Parameters
    ----------
    width, height : int
        Frame size in px.
    directory : path, optional
        Where the temporary file lies (default: the system's temporary folder); the data set's
        own folder keeps it on the disk that will hold the sequence file.

    Attributes
    ----------
    shape : tuple of int
        (frames appended so far, height, width).
    dtype : numpy.dtype
        uint8.
    ndim : int
        3, as the array the spool stands for.
    """

    dtype = np.dtype(np.uint8)
    ndim = 3

    def __init__(self, width: int, height: int, directory: str | os.PathLike | None = None) -> None:
        self.width, self.height = int(width), int(height)
        self._file = tempfile.TemporaryFile(dir=directory)  # noqa: SIM115 - closed by close()
        self._n = 0

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self._n, self.height, self.width)

    def __len__(self) -> int:
        return self._n

    def append(self, frame: np.ndarray) -> None:
        """Write the next frame (copied out at once: the caller may reuse its array)."""
        frame = np.asarray(frame)
        if frame.dtype != self.dtype or frame.shape != (self.height, self.width):
            raise ValueError(
                f"frame {self._n}: must be uint8 of shape ({self.height}, {self.width}); "
                f"got {frame.dtype} of shape {frame.shape}"
            )
        self._file.seek(self._n * frame.nbytes)
        self._file.write(np.ascontiguousarray(frame).tobytes())
        self._n += 1

    def __getitem__(self, k: int) -> np.ndarray:
        """Frame ``k`` (0 <= k < len), a fresh array."""
        if not 0 <= k < self._n:
            raise IndexError(f"frame {k} of a spool of {self._n}")
        out = np.empty((self.height, self.width), self.dtype)
        self._file.seek(k * out.nbytes)
        if self._file.readinto(memoryview(out).cast("B")) != out.nbytes:
            raise OSError(f"frame {k}: the spool file was cut short")
        return out

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> FrameSpool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
