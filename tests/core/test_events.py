import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stella_bench import EventStream


def stream(x, y, t, p, width=10, height=8):
    return EventStream(x=x, y=y, t=t, p=p, width=width, height=height)


def test_columns_have_storage_dtypes_and_are_read_only():
    ev = stream([1, 2], [3, 4], [0, 7], [True, False])
    assert (ev.x.dtype, ev.y.dtype, ev.t.dtype, ev.p.dtype) == (np.uint16, np.uint16, np.int64, np.int8)
    assert ev.p.tolist() == [1, 0]
    with pytest.raises(ValueError, match="read-only"):
        ev.x[0] = 5


def test_input_already_in_storage_dtype_is_not_copied():
    t = np.array([0, 1, 2], np.int64)
    ev = stream(np.zeros(3, np.uint16), np.zeros(3, np.uint16), t, np.ones(3, np.int8))
    assert np.shares_memory(ev.t, t)


def test_window_is_half_open():
    ev = stream([0] * 5, [0] * 5, [10, 20, 20, 30, 40], [1] * 5)
    assert ev.window(20, 30).t.tolist() == [20, 20]  # t0 included, t1 excluded
    assert ev.window(19, 31).t.tolist() == [20, 20, 30]
    assert ev.window(21, 30).t.tolist() == []
    assert ev.window(None, 20).t.tolist() == [10]
    assert ev.window(40, None).t.tolist() == [40]
    assert len(ev.window(30, 10)) == 0  # an empty interval, not an error


def test_window_is_a_view(events):
    win = events.window(1000, 20000)
    assert len(win) > 0
    assert all(np.shares_memory(getattr(win, c), getattr(events, c)) for c in "xytp")


def test_consecutive_windows_partition_the_stream(events):
    edges = [0, 1000, 5000, 5001, 30000, 50000]
    counts = [len(events.window(a, b)) for a, b in itertools.pairwise(edges)]
    assert sum(counts) == len(events)


@settings(max_examples=60, deadline=None)
@given(
    t=st.lists(st.integers(0, 200), max_size=60).map(sorted),
    t0=st.integers(-5, 210),
    t1=st.integers(-5, 210),
)
def test_window_agrees_with_brute_force_mask(t, t0, t1):
    n = len(t)
    ev = stream(np.arange(n) % 10, np.zeros(n, int), t, np.arange(n) % 2)
    t = np.asarray(t, np.int64)
    mask = (t >= t0) & (t < t1)
    win = ev.window(t0, t1)
    assert win.t.tolist() == t[mask].tolist()
    assert win.x.tolist() == ev.x[mask].tolist()


def test_on_off_and_roi():
    ev = stream([0, 5, 9, 5], [0, 3, 7, 4], [0, 1, 2, 3], [1, 0, 1, 1])
    assert ev.on().t.tolist() == [0, 2, 3]
    assert ev.off().t.tolist() == [1]
    assert ev.n_on == 3
    roi = ev.roi(5, 3, 10, 5)  # x in [5, 10), y in [3, 5)
    assert roi.t.tolist() == [1, 3]
    assert (roi.width, roi.height) == (10, 8)  # a mask, not a crop
    with pytest.raises(ValueError, match="x0 <= x1"):
        ev.roi(5, 0, 4, 8)


def test_on_and_off_are_the_polarity_masks_of_any_stream():
    # Random streams and a window of one (a view starting mid-array): every column, its dtype
    # and its order are the boolean mask's.
    rng = np.random.default_rng(3)
    t = np.sort(rng.integers(0, 10_000, 5000))
    ev = stream(rng.integers(0, 64, 5000), rng.integers(0, 48, 5000), t, rng.integers(0, 2, 5000), 64, 48)
    for part in (ev, ev.window(1234, 8000)):
        for got, polarity in ((part.on(), 1), (part.off(), 0)):
            mask = part.p == polarity
            for c in "xytp":
                assert getattr(got, c).dtype == getattr(part, c).dtype
                assert np.array_equal(getattr(got, c), getattr(part, c)[mask])
            assert (got.width, got.height) == (part.width, part.height)


def test_len_duration_and_empty():
    assert stream([1, 1], [1, 1], [100, 350], [1, 1]).duration_us == 250
    assert len(stream([], [], [], [])) == 0
    empty = EventStream.empty(4, 3)
    assert len(empty) == 0 and empty.duration_us == 0
    assert len(empty.window(0, 10)) == 0 and len(empty.on()) == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"t": [0, 5, 3, 9, 1]}, r"2 events are not sorted by t .* first at index 2 \(t=3 us after t=5 us\)"),
        (
            {"x": [0, 10, 3, 12, 1]},
            r"events\.x: 2 events outside 0 <= x < width=10; first at index 1 \(x=10\)",
        ),
        (
            {"y": [0, 1, -1, 1, 1]},
            r"events\.y: 1 events outside 0 <= y < height=8; first at index 2 \(y=-1\)",
        ),
        (
            {"p": [1, -1, 0, 2, 1]},
            r"events\.p: 2 events outside polarity 0 \(OFF\) or 1 \(ON\); first at index 1",
        ),
        ({"x": [0.5, 1, 2, 3, 4]}, r"events\.x must have an integer dtype; got float64"),
        ({"p": [1, 1]}, r"equal lengths"),
    ],
)
def test_invalid_events_are_refused_with_count_and_first_index(kwargs, message):
    columns = {"x": [0, 1, 2, 3, 4], "y": [0, 1, 2, 3, 4], "t": [0, 1, 2, 3, 4], "p": [1, 0, 1, 0, 1]}
    columns.update(kwargs)
    with pytest.raises(ValueError, match=message):
        stream(**columns)


@pytest.mark.parametrize("width", [0, -3, 70000, 2.5, True])
def test_invalid_sensor_size(width):
    with pytest.raises(ValueError, match=r"width must be an integer in 1\.\.65535 px"):
        stream([0], [0], [0], [1], width=width)


def test_equals():
    a = stream([1], [2], [3], [1])
    assert a.equals(stream([1], [2], [3], [1]))
    assert not a.equals(stream([1], [2], [4], [1]))
    assert not a.equals(stream([1], [2], [3], [1], width=11))


def test_select_keeps_the_chosen_events_in_order_and_checks_its_mask():
    ev = EventStream([1, 2, 3, 4], [0, 1, 0, 1], [10, 20, 30, 40], [1, 0, 1, 0], 8, 4)
    kept = ev.select(np.array([True, False, True, True]))
    assert kept.t.tolist() == [10, 30, 40] and kept.x.tolist() == [1, 3, 4] and kept.width == 8
    with pytest.raises(ValueError, match=r"keep must be a boolean array of shape \(4,\); got int64 \(4,\)"):
        ev.select(np.array([1, 0, 1, 1]))
    with pytest.raises(ValueError, match=r"shape \(4,\); got bool \(3,\)"):
        ev.select(np.ones(3, bool))
