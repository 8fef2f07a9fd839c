"""Is a decoded RAW stream a recording, or noise with a valid header? The rule, and its message.

A RAW decoder accepts any word: random bytes after a valid ``% evt 3.0`` header decode to events
scattered over hours (a time word of random value is a jump of hours) and to thousands of triggers.
Real streams are regular in three ways that noise is not, so the decoders count, from the first
TIME_HIGH on:

- words of a type the format reserves (EVT 3.0: 0x9, 0xB-0xD; EVT 2.x: all but 0x0, 0x1, 0x8, 0xA,
  0xE, 0xF): a quarter of random EVT 3.0 words, five eighths of EVT 2.x words, none in a recording;
- coordinates beyond the header's geometry (a y word, an x word, a vector base): most random ones;
- TIME_HIGH jumps: a camera emits a TIME_HIGH every few us, so the time base steps by one unit or
  repeats; noise jumps by hours (EVT 3.0: more than about 1 s forward or 65 ms back, modulo its
  2^24 us loop; EVT 2.x: more than 1 s forward or 1 ms back).

The rule: when these anomalies make up more than `MAX_ANOMALY_SHARE` of the words read (and number
at least `MIN_ANOMALIES`, so that a hand-made stream of five words is judged by the warning only),
the file is refused in one line that gives the counts and what was decoded so far; it is checked
after every chunk, so a long file of noise fails at its first 16 MiB. A stream with fewer anomalies
is read (the bad words are skipped as before) with one `RawAnomalyWarning` counting them.
"""

from __future__ import annotations

import os
import warnings

from stella_bench.errors import DataFileError

__all__ = ["MAX_ANOMALY_SHARE", "MIN_ANOMALIES", "RawAnomalyWarning", "check_stream", "warn_anomalies"]

#: Share of anomalous words beyond which a stream is refused (noise: 25-60 %; recordings: 0).
MAX_ANOMALY_SHARE = 0.01
#: Fewer anomalies than this never refuse a stream, only warn.
MIN_ANOMALIES = 10


class RawAnomalyWarning(UserWarning):
    """A RAW stream held a few words a recording should not (counted; the stream was still read)."""


def _counts(reserved: int, outside: int, jumps: int, width: int, height: int) -> str:
    return (
        f"{reserved:,} words of a reserved type, {outside:,} coordinates outside the header's "
        f"{width} x {height} px, {jumps:,} jumps of the time base"
    )


def check_stream(
    path: str | os.PathLike,
    evt: str,
    anomalies: tuple[int, int, int],
    n_words: int,
    n_events: int,
    t_last_us: int | None,
    width: int,
    height: int,
) -> None:
    """Raise `DataFileError` when the ``anomalies`` (reserved words, coordinates outside, time
    jumps) among the first ``n_words`` words say the stream is not a recording (the module's rule)."""
    total = sum(anomalies)
    if total < MIN_ANOMALIES or total <= MAX_ANOMALY_SHARE * n_words:
        return
    so_far = f"{n_events:,} events decoded" + ("" if t_last_us is None else f" up to t = {t_last_us:,} us")
    raise DataFileError(
        path,
        f"is not a plausible EVT {evt} stream: in its first {n_words:,} words, "
        f"{_counts(*anomalies, width, height)} ({so_far}); is it damaged, or another format "
        "(name it with --from; format= in Python)?",
    )


def warn_anomalies(
    path: str | os.PathLike, evt: str, anomalies: tuple[int, int, int], n_words: int, width: int, height: int
) -> None:
    """One `RawAnomalyWarning` counting the anomalies of a stream that was accepted (none: silent)."""
    if sum(anomalies):
        warnings.warn(
            f"{path}: read as EVT {evt} with {_counts(*anomalies, width, height)} in "
            f"{n_words:,} words (reserved words and outside coordinates skipped, jumps taken literally)",
            RawAnomalyWarning,
            stacklevel=3,
        )
