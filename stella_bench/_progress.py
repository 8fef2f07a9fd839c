"""Progress bars that read well on a terminal and in a log.

On a terminal, a tqdm bar redrawn in place. Off one (a log file, CI, ``nohup``), tqdm's in-place
redraws would pile up as one line of carriage returns, and hiding the bar left a long command
silent; there the bar prints a plain line every `LOG_INTERVAL_S` seconds instead, and nothing
for a command done sooner. tqdm draws only when the count moves, so a step that takes minutes (a
learned detector on one sequence) left the log silent that long: a heartbeat redraws the bar
every interval, its elapsed time showing that the command is alive.
"""

from __future__ import annotations

import sys
import threading
import time
import weakref
from typing import Any

from tqdm.auto import tqdm

__all__ = ["LOG_INTERVAL_S", "progress_bar"]

#: Off a terminal: seconds before the first line and between lines.
LOG_INTERVAL_S = 30.0


class _LogLines:
    """A stream for tqdm that turns each redraw into one line (no carriage returns, no blanks).

    A redraw that says what the last line said is dropped (tqdm redraws its final state once more
    on close), unless ``interval_s`` (> 0) has passed since that line: the heartbeat's."""

    def __init__(self, stream: Any, interval_s: float = 0.0) -> None:
        self.stream = stream
        self.interval_s = interval_s
        self._last = ""
        self._last_t = 0.0

    def write(self, text: str) -> None:
        line = text.replace("\r", "").rstrip()
        # What the bar says (description, percent, n/total), not how wide it is drawn or the timings.
        state = line.split("|", 1)[0] + line.rsplit("|", 1)[-1].split("[", 1)[0]
        now = time.monotonic()
        stale = self.interval_s > 0 and now - self._last_t >= self.interval_s
        if line and (state != self._last or stale):
            self.stream.write(line + "\n")
            self._last, self._last_t = state, now

    def flush(self) -> None:
        self.stream.flush()


class _LogBar(tqdm):
    """tqdm whose forced redraws (``set_postfix_str``, ``refresh``) also wait out the delay, as its
    own updates do: a short command stays silent in a log. A heartbeat thread redraws it every
    ``delay`` seconds (when that is > 0) until it closes."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._beat_stop = threading.Event()
        self._beat = None
        if self.delay > 0 and not self.disable:
            # The thread holds the bar weakly: a bar its caller never closed is still collected
            # (tqdm then closes it), rather than kept alive by its own heartbeat and left in tqdm's
            # list of open bars, which would push every later bar down a line.
            args = (weakref.ref(self), self._beat_stop, self.delay)
            self._beat = threading.Thread(
                target=_heartbeat, args=args, name="progress-heartbeat", daemon=True
            )
            self._beat.start()

    def close(self) -> None:
        stop = getattr(self, "_beat_stop", None)  # tqdm's __del__ may close a bar __init__ left half-made
        if stop is not None:
            stop.set()
            beat = self._beat
            if beat is not None and beat is not threading.current_thread():
                beat.join(timeout=1.0)  # it wakes at once; no line after the bar's last
        super().close()

    def refresh(self, nolock: bool = False, lock_args: Any = None) -> Any:
        started = getattr(self, "start_t", None)  # tqdm's __init__ may draw before it sets start_t
        if started is not None and self._time() - started < self.delay:
            return None
        return super().refresh(nolock=nolock, lock_args=lock_args)


def _heartbeat(bar_ref: weakref.ref, stop: threading.Event, interval_s: float) -> None:
    """Redraw the bar every ``interval_s`` until it is closed or collected."""
    while not stop.wait(interval_s):
        bar = bar_ref()
        if bar is None or bar.disable:
            return
        bar.refresh()
        del bar  # no reference held while waiting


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
        file=_LogLines(stream, LOG_INTERVAL_S),
        mininterval=LOG_INTERVAL_S,
        maxinterval=LOG_INTERVAL_S,
        delay=LOG_INTERVAL_S,
        ascii=True,
        ncols=100,
        **kwargs,
    )
