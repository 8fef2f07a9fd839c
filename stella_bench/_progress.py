"""Progress bars that read well on a terminal and in a log.

On a terminal, a tqdm bar redrawn in place. Off one (a log file, CI, ``nohup``), tqdm's in-place
redraws would pile up as one line of carriage returns, and hiding the bar left a long command
silent; there the bar prints a plain line every `LOG_INTERVAL_S` seconds instead, and nothing
for a command done sooner.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm.auto import tqdm

__all__ = ["LOG_INTERVAL_S", "progress_bar"]

#: Off a terminal: seconds before the first line and between lines.
LOG_INTERVAL_S = 30.0


class _LogLines:
    """A stream for tqdm that turns each redraw into one line (no carriage returns, no blanks)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self._last = ""

    def write(self, text: str) -> None:
        line = text.replace("\r", "").rstrip()
        # What the bar says (description, percent, n/total), not how wide it is drawn or the timings.
        state = line.split("|", 1)[0] + line.rsplit("|", 1)[-1].split("[", 1)[0]
        if line and state != self._last:  # tqdm redraws its final state once more on close
            self.stream.write(line + "\n")
            self._last = state

    def flush(self) -> None:
        self.stream.flush()


class _LogBar(tqdm):
    """tqdm whose forced redraws (``set_postfix_str``, ``refresh``) also wait out the delay, as its
    own updates do: a short command stays silent in a log."""

    def refresh(self, nolock: bool = False, lock_args: Any = None) -> Any:
        started = getattr(self, "start_t", None)  # tqdm's __init__ may draw before it sets start_t
        if started is not None and self._time() - started < self.delay:
            return None
        return super().refresh(nolock=nolock, lock_args=lock_args)


def progress_bar(iterable: Any = None, *, progress: bool = True, **kwargs: Any) -> tqdm:
    """A tqdm bar (same arguments), hidden unless ``progress``; off a terminal, log lines."""
    if not progress:
        return tqdm(iterable, disable=True, **kwargs)
    stream = sys.stderr
    if getattr(stream, "isatty", lambda: False)():
        return tqdm(iterable, file=stream, **kwargs)
    kwargs.pop("leave", None)  # a log keeps every line it printed
    return _LogBar(
        iterable,
        file=_LogLines(stream),
        mininterval=LOG_INTERVAL_S,
        maxinterval=LOG_INTERVAL_S,
        delay=LOG_INTERVAL_S,
        ascii=True,
        ncols=100,
        **kwargs,
    )
