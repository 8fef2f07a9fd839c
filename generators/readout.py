"""The arbiter readout: the sensor's row-serial event readout of limited throughput.

A pixel's event waits in its row's queue until the arbiter serves the row. The arbiter serves rows
in the order they first asked (the oldest waiting row first); a service reads every event waiting
in that row at once, gives them all the service time as their timestamp, and keeps the arbiter
busy for (number read) / ``rate_eps`` seconds. An event that arrives while ``queue_events`` events
are already waiting is lost. At low load every event is served the moment it arrives (its time is
kept); as the load nears the arbiter's rate, events of a row share timestamps and then are lost.
This is what limits real recordings of fast discs (STELLA paper, section 3.2).

Events are never reordered within a row; the output is sorted by the new times (stable).
"""

from __future__ import annotations

from typing import ClassVar

import numba
import numpy as np

from stella_bench.data.events import EventStream

from .params import Param
from .stages import ReadoutStage

__all__ = ["ArbiterReadout", "DirectReadout", "arbiter_readout"]


@numba.njit(cache=True)
def _serve(t, y, height, rate_eps, queue_events, out_t):  # pragma: no cover - compiled
    """New times (us, int64) of events sorted by t; -1 for a lost event."""
    n = len(t)
    head = np.full(height, -1, np.int64)  # per row: its waiting events as a linked list
    tail = np.full(height, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    waiting_in = np.zeros(height, np.int64)
    rows = np.empty(height, np.int64)  # ring buffer of rows waiting to be served, oldest first
    first, count = 0, 0
    waiting = 0
    busy_until = -1.0  # us
    us_per_event = 1e6 / rate_eps
    i = 0
    while i < n or waiting > 0:
        if waiting > 0:
            row = rows[first]
            service = max(busy_until, float(t[head[row]]))
        else:
            service = np.inf
        if i < n and t[i] <= service:  # an arrival comes first
            if waiting >= queue_events:
                out_t[i] = -1
            else:
                r = y[i]
                if head[r] < 0:
                    head[r] = i
                    rows[(first + count) % height] = r
                    count += 1
                else:
                    nxt[tail[r]] = i
                tail[r] = i
                waiting_in[r] += 1
                waiting += 1
            i += 1
            continue
        # Serve the oldest waiting row: all its events, at one timestamp.
        row = rows[first]
        first = (first + 1) % height
        count -= 1
        stamp = np.int64(np.ceil(service))
        e = head[row]
        while e >= 0:
            out_t[e] = stamp
            e = nxt[e]
        busy_until = service + waiting_in[row] * us_per_event
        waiting -= waiting_in[row]
        waiting_in[row] = 0
        head[row] = -1
        tail[row] = -1
    return out_t


def arbiter_readout(events: EventStream, rate_eps: float, queue_events: int) -> tuple[EventStream, int]:
    """The events as the arbiter reads them out, and how many were lost.

    Parameters
    ----------
    events : EventStream
        The pixel model's events (sorted by t).
    rate_eps : float
        Arbiter throughput, events per second.
    queue_events : int
        Events that can wait at once; one arriving beyond that is lost.
    """
    if not rate_eps > 0:
        raise ValueError(f"readout rate must be > 0 events/s; got {rate_eps!r}")
    if queue_events < 1:
        raise ValueError(f"readout queue must hold >= 1 event; got {queue_events!r}")
    if len(events) == 0:
        return events, 0
    out_t = np.empty(len(events), np.int64)
    _serve(events.t, events.y.astype(np.int64), events.height, float(rate_eps), int(queue_events), out_t)
    kept = out_t >= 0
    order = np.argsort(out_t[kept], kind="stable")  # stable: a row's events keep their order
    x, y, p = (getattr(events, c)[kept][order] for c in "xyp")
    served = EventStream(x, y, out_t[kept][order], p, events.width, events.height, validate=False)
    return served, int(np.count_nonzero(~kept))


class DirectReadout(ReadoutStage):
    """Every event reaches the file at the time its pixel fired."""

    name = "none"
    description = "no readout model: events keep their pixel times (abc)"
    aliases: ClassVar[dict[str, dict]] = {"off": {}, "false": {}}

    def read(self, events: EventStream, params: dict) -> tuple[EventStream, dict[str, int]]:
        return events, {}


class ArbiterReadout(ReadoutStage):
    """The row-serial arbiter of `arbiter_readout`."""

    name = "arbiter"
    description = "row-serial arbiter of limited throughput (a real sensor's readout; the disc)"
    params = (
        # The EVK4's row-wise loss sets in at about 400 events/us (reported for event-based PIV;
        # the IMX636's readout is designed for 1.066 G events/s, Finateu et al., ISSCC 2020).
        # 20 M events/s, used before, saturated the disc at 10 Hz, whose pixels fire 21 M
        # events/s, unlike the paper's recordings (docs/results/paper.md, "The disc at 10 Hz").
        Param("readout_rate_eps", float, 400e6, "events/s", "arbiter throughput", ">0"),
        Param("readout_queue_events", int, 4096, "events", "events that can wait; more are lost", ">0"),
    )
    aliases: ClassVar[dict[str, dict]] = {"on": {}, "true": {}}

    def read(self, events: EventStream, params: dict) -> tuple[EventStream, dict[str, int]]:
        events, lost = arbiter_readout(events, params["readout_rate_eps"], params["readout_queue_events"])
        end_us = round(params["duration_s"] * 1e6)
        late = events.t >= end_us  # served after the recording ends
        if late.any():
            events = events.window(None, end_us)
        return events, {"readout_lost_events": lost, "readout_late_events": int(late.sum())}
