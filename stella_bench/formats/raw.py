"""Prophesee RAW files (EVT 2.0, 2.1, 3.0): read in chunks with the decoder state carried across
them, and write EVT 3.0 or EVT 2.0.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stella_bench.data._atomic import atomic_path
from stella_bench.errors import DataFileError
from stella_bench.formats import evt2, evt3
from stella_bench.formats.plausibility import check_stream, warn_anomalies
from stella_bench.formats.raw_header import RawHeader, raw_header_text, read_raw_header

__all__ = ["CHUNK_BYTES", "RawChunk", "iter_raw", "write_raw"]

CHUNK_BYTES = 1 << 24  # 16 MiB of words per chunk: a multiple of every word size
_WORD_BYTES = {"3.0": 2, "2.0": 4, "2.1": 8}


@dataclass
class RawChunk:
    """Events and triggers decoded from one chunk of words."""

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray
    p: np.ndarray
    triggers: np.ndarray  # (M, 3) int64: t (us), channel, edge


def _decoder(evt: str, header: RawHeader, numpy_only: bool):
    """(decode(bytes) -> (columns, triggers), anomalies() -> counts so far) for ``evt``."""
    if evt == "3.0":
        state = evt3.Evt3State.new()
        decode = evt3.decode_numpy if numpy_only else evt3.decode
        return (
            lambda raw: decode(np.frombuffer(raw, "<u2"), state, header.width, header.height),
            state.anomalies,
        )
    state = evt2.new_state()

    def anomalies() -> tuple[int, int, int]:
        return int(state[evt2.RESERVED]), int(state[evt2.OUTSIDE]), int(state[evt2.JUMPS])

    if evt == "2.0":
        return (
            lambda raw: evt2.decode_evt2(np.frombuffer(raw, "<u4"), state, header.width, header.height),
            anomalies,
        )
    return (
        lambda raw: evt2.decode_evt21(
            evt2.evt21_words(np.frombuffer(raw, "<u4"), header.endianness), state, header.width, header.height
        ),
        anomalies,
    )


def iter_raw(
    path: str | os.PathLike,
    *,
    width: int | None = None,
    height: int | None = None,
    evt: str | None = None,
    numpy_only: bool = False,
    chunk_bytes: int = CHUNK_BYTES,
) -> tuple[RawHeader, Iterator[RawChunk]]:
    """The header and an iterator over decoded chunks of a RAW file.

    Raises
    ------
    DataFileError
        For an unknown ``evt`` version (before any decoding), and, from the iterator, for a file
        that ends inside a word (truncated), saying how many events were decoded before.
    """
    path = Path(path)
    header = read_raw_header(path, width, height)
    evt = evt or header.evt
    if evt is None:  # no '% evt' line: an empty or text file, or a RAW file without a header
        size = "is empty" if path.stat().st_size == 0 else "has no EVT version in its header"
        raise DataFileError(
            path,
            f"{size}; stella-bench reads EVT 2.0, 2.1 and 3.0 RAW files "
            "(to read one without a header, name its version: --from evt3, evt2 or evt21; format= in Python)",
        )
    if evt not in _WORD_BYTES:
        raise DataFileError(
            path,
            f"has evt version {evt!r}; stella-bench reads EVT 2.0, 2.1 and 3.0 "
            "(--from evt3, evt2 or evt21 to choose; format= in Python)",
        )
    word = _WORD_BYTES[evt]
    chunk_bytes = max(word, chunk_bytes // word * word)
    decode, anomalies = _decoder(evt, header, numpy_only)

    def chunks() -> Iterator[RawChunk]:
        n_events = n_words = 0
        t_last = None
        with open(path, "rb") as f:
            f.seek(header.data_offset)
            while block := f.read(chunk_bytes):
                whole = len(block) // word * word
                if whole:
                    (x, y, t, p), triggers = decode(block[:whole])
                    n_words += whole // word
                    n_events += len(t)
                    t_last = int(t.max()) if len(t) else t_last
                    # Noise with a valid header is refused here, before its events are yielded.
                    check_stream(
                        path, evt, anomalies(), n_words, n_events, t_last, header.width, header.height
                    )
                    yield RawChunk(x, y, t, p, triggers)
                if whole < len(block):
                    raise DataFileError(
                        path,
                        f"is truncated: {len(block) - whole} byte(s) after the last whole "
                        f"{8 * word}-bit word "
                        f"({n_events:,} events decoded before the damage)",
                    )
        warn_anomalies(path, evt, anomalies(), n_words, header.width, header.height)

    return header, chunks()


def write_raw(path: str | os.PathLike, x, y, t, p, width: int, height: int, *, evt: str = "3.0") -> Path:
    """Write events as a RAW file (EVT 3.0 or 2.0) with a header naming its version, format and
    geometry; atomically. Times must be >= 0 us."""
    path = Path(path)
    t = np.asarray(t, np.int64)
    if len(t) and t.min() < 0:
        raise ValueError(f"RAW files hold times >= 0 us; got {int(t.min())}")
    if evt == "3.0":
        words = evt3.encode(x, y, t, p, width).astype("<u2")
    elif evt == "2.0":
        order = np.argsort(t, kind="stable")
        words = evt2.encode_evt2(np.asarray(x)[order], np.asarray(y)[order], t[order], np.asarray(p)[order])
        words = words.astype("<u4")
    else:
        raise ValueError(f"write_raw writes evt '3.0' or '2.0'; got {evt!r}")
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(raw_header_text(evt, width, height))
        f.write(words.tobytes())
    return path
