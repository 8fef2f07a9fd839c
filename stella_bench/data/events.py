"""The event stream: columnar arrays of DVS events with cheap time, polarity and region views.

Conventions (docs/guide/conventions.md): pixel (column i, row j) has its centre at (x, y) = (i, j),
0-based, x to the right, y down; ``t`` is int64 microseconds; ``p`` is 1 for ON (brighter) and 0
for OFF; events are sorted by ``t`` (ties in any order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from stella_bench._validation import first_index

__all__ = ["EventStream", "validate_event_arrays"]

#: Storage dtype of each column (docs/guide/data-format.md).
EVENT_DTYPES: dict[str, np.dtype] = {
    "x": np.dtype(np.uint16),
    "y": np.dtype(np.uint16),
    "t": np.dtype(np.int64),
    "p": np.dtype(np.int8),
}


def _integer_column(name: str, values) -> np.ndarray:
    array = np.asarray(values)
    if array.ndim != 1:
        raise ValueError(f"events.{name} must be 1-D; got shape {array.shape}")
    if array.size == 0:  # np.asarray([]) is float64; an empty column has no values to check
        array = np.empty(0, EVENT_DTYPES[name])
    elif array.dtype == np.bool_:
        array = array.astype(np.int8)
    elif not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"events.{name} must have an integer dtype; got {array.dtype}")
    return array


def _check_range(name: str, array: np.ndarray, low: int, high: int, rule: str) -> None:
    bad = (array < low) | (array >= high)
    if bad.any():
        i = first_index(bad)
        raise ValueError(
            f"events.{name}: {int(bad.sum())} events outside {rule}; first at index {i} ({name}={array[i]})"
        )


def validate_event_arrays(x, y, t, p, width: int, height: int) -> tuple[np.ndarray, ...]:
    """Check event columns against the conventions and return them in their storage dtypes.

    Parameters
    ----------
    x, y : (N,) array_like of int
        Pixel column and row, 0 <= x < width, 0 <= y < height.
    t : (N,) array_like of int
        Timestamps in us, sorted non-decreasing.
    p : (N,) array_like of int or bool
        Polarity, 1 = ON, 0 = OFF.
    width, height : int
        Sensor size in px, each in 1 .. 65535 (x and y are stored as uint16).

    Returns
    -------
    x, y, t, p : ndarray
        uint16, uint16, int64, int8. An input already in its storage dtype is returned as is
        (no copy).

    Raises
    ------
    ValueError
        Naming the column, the rule, how many events break it and the first offending index.
    """
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 1 <= value <= 65535:
            raise ValueError(f"{name} must be an integer in 1..65535 px; got {value!r}")
    columns = {name: _integer_column(name, v) for name, v in zip("xytp", (x, y, t, p), strict=True)}
    lengths = {name: len(a) for name, a in columns.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"events columns must have equal lengths; got {lengths}")
    _check_range("x", columns["x"], 0, int(width), f"0 <= x < width={width}")
    _check_range("y", columns["y"], 0, int(height), f"0 <= y < height={height}")
    _check_range("p", columns["p"], 0, 2, "polarity 0 (OFF) or 1 (ON)")
    t_arr = columns["t"]
    if t_arr.dtype == np.uint64 and len(t_arr) and t_arr.max() > np.iinfo(np.int64).max:
        raise ValueError("events.t: timestamps exceed the int64 range of us")
    t_arr = t_arr.astype(np.int64, copy=False)
    decreasing = np.diff(t_arr) < 0
    if decreasing.any():
        i = first_index(decreasing) + 1
        raise ValueError(
            f"events.t: {int(decreasing.sum())} events are not sorted by t (earlier than the event "
            f"before them); first at index {i} (t={t_arr[i]} us after t={t_arr[i - 1]} us)"
        )
    return tuple(columns[n].astype(EVENT_DTYPES[n], copy=False) for n in "xytp")


def _read_only(array: np.ndarray) -> np.ndarray:
    view = np.asarray(array).view()
    view.flags.writeable = False
    return view


@dataclass(frozen=True, eq=False, repr=False)
class EventStream:
    """DVS events as four aligned columns, sorted by time.

    Parameters
    ----------
    x, y : (N,) array_like of int
        Pixel column and row (pixel centres at integer coordinates, 0-based, y down).
    t : (N,) array_like of int
        Timestamps in us, sorted non-decreasing.
    p : (N,) array_like of int or bool
        Polarity: 1 = ON (brighter), 0 = OFF.
    width, height : int
        Sensor size in px.
    validate : bool, default True
        Check ranges and order (see `validate_event_arrays`). Only code that has just produced the
        arrays from a validated stream should pass False.

    Notes
    -----
    The stream holds read-only views of its columns; `window` returns views (no copy), `on` and
    `roi` copy only the selected events, since numpy cannot view a boolean selection.

    Examples
    --------
    >>> ev = EventStream(x=[1, 2, 3], y=[0, 0, 1], t=[0, 5, 10], p=[1, 0, 1], width=4, height=2)
    >>> len(ev.window(0, 10)), len(ev.on()), ev.duration_us
    (2, 2, 10)
    """

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray
    p: np.ndarray
    width: int
    height: int

    def __init__(self, x, y, t, p, width: int, height: int, *, validate: bool = True) -> None:
        if validate:
            x, y, t, p = validate_event_arrays(x, y, t, p, width, height)
        for name, array in zip("xytp", (x, y, t, p), strict=True):
            object.__setattr__(self, name, _read_only(array))
        object.__setattr__(self, "width", int(width))
        object.__setattr__(self, "height", int(height))

    @classmethod
    def empty(cls, width: int, height: int) -> EventStream:
        """A stream with no events on a ``width`` x ``height`` px sensor."""
        return cls(*(np.empty(0, EVENT_DTYPES[n]) for n in "xytp"), width, height)

    def _subset(self, index) -> EventStream:
        return EventStream(
            self.x[index],
            self.y[index],
            self.t[index],
            self.p[index],
            self.width,
            self.height,
            validate=False,
        )

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        span = f"t={self.t[0]}..{self.t[-1]} us" if len(self) else "empty"
        return f"EventStream({len(self)} events, {self.width}x{self.height} px, {span})"

    @property
    def duration_us(self) -> int:
        """Time spanned by the events, ``t[-1] - t[0]`` in us; 0 for fewer than two events."""
        return int(self.t[-1] - self.t[0]) if len(self) else 0

    @property
    def n_on(self) -> int:
        """Number of ON events."""
        return int(np.count_nonzero(self.p))

    def window(self, t0_us: int | None = None, t1_us: int | None = None) -> EventStream:
        """Events with ``t0_us <= t < t1_us`` (half-open; None leaves that side open), as a view.

        Consecutive windows ``[a, b)``, ``[b, c)`` therefore hold every event exactly once.
        """
        lo = 0 if t0_us is None else int(np.searchsorted(self.t, t0_us, side="left"))
        hi = len(self) if t1_us is None else int(np.searchsorted(self.t, t1_us, side="left"))
        return self._subset(slice(lo, max(lo, hi)))

    def select(self, keep: np.ndarray) -> EventStream:
        """The events where the boolean array ``keep`` (one per event) is True, in order."""
        keep = np.asarray(keep)
        if keep.dtype != np.bool_ or keep.shape != self.t.shape:
            raise ValueError(
                f"keep must be a boolean array of shape {self.t.shape}; got {keep.dtype} {keep.shape}"
            )
        return self._subset(keep)

    def on(self) -> EventStream:
        """ON events only (``p == 1``), the baselines' default input."""
        return self._with_polarity(1)

    def off(self) -> EventStream:
        """OFF events only (``p == 0``)."""
        return self._with_polarity(0)

    def _with_polarity(self, polarity: int) -> EventStream:
        columns = _events_with_polarity(self.x, self.y, self.t, self.p, polarity)
        return EventStream(*columns, self.width, self.height, validate=False)

    def roi(self, x0: int, y0: int, x1: int, y1: int) -> EventStream:
        """Events with ``x0 <= x < x1`` and ``y0 <= y < y1`` (px, half-open).

        Coordinates and sensor size are kept as they are (a mask, not a crop), so positions found
        in the region are positions on the sensor.
        """
        if x1 < x0 or y1 < y0:
            raise ValueError(f"roi needs x0 <= x1 and y0 <= y1; got x0={x0}, y0={y0}, x1={x1}, y1={y1}")
        mask = (self.x >= x0) & (self.x < x1) & (self.y >= y0) & (self.y < y1)
        return self._subset(mask)

    def equals(self, other: EventStream) -> bool:
        """True when both streams have the same sensor size and identical columns."""
        return (
            isinstance(other, EventStream)
            and (self.width, self.height) == (other.width, other.height)
            and all(np.array_equal(getattr(self, n), getattr(other, n)) for n in "xytp")
        )


@numba.njit(cache=True)
def _events_with_polarity(x, y, t, p, polarity):  # pragma: no cover - compiled
    """The columns of the events with ``p == polarity``, in order: one counting pass and one
    copying pass. A mask and four boolean gathers took 0.22 s for a full abc sequence's 9.4 M
    events, this 0.07 s; every detector starts with it."""
    n = 0
    for i in range(len(p)):
        if p[i] == polarity:
            n += 1
    xs, ys, ts, ps = np.empty(n, x.dtype), np.empty(n, y.dtype), np.empty(n, t.dtype), np.empty(n, p.dtype)
    j = 0
    for i in range(len(p)):
        if p[i] == polarity:
            xs[j], ys[j], ts[j], ps[j] = x[i], y[i], t[i], p[i]
            j += 1
    return xs, ys, ts, ps
