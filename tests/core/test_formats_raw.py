"""RAW files: word sequences from the format specifications with their events worked out by hand,
the header rules, chunking, the numpy path, and round trips through the writers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stella_bench.data.events import EventStream
from stella_bench.errors import DataFileError
from stella_bench.formats import (
    detect_format,
    evt3,
    iter_event_windows,
    read_events,
    read_recording,
    write_events,
)
from stella_bench.formats.plausibility import RawAnomalyWarning
from stella_bench.formats.raw import iter_raw
from stella_bench.formats.raw_header import read_raw_header

W, H = 64, 32


# EVT 3.0 words (type << 12 | content).
def th(v):
    return 0x8000 | v


def tl(v):
    return 0x6000 | v


def addr_y(y):
    return 0x0000 | y


def addr_x(x, p=1):
    return 0x2000 | (p << 11) | x


def base_x(x, p=1):
    return 0x3000 | (p << 11) | x


def vect12(mask):
    return 0x4000 | mask


def vect8(mask):
    return 0x5000 | mask


def raw_file(
    tmp_path, words, header="% evt 3.0\n% format EVT3;height=32;width=64\n% end\n", dtype="<u2", name="a.raw"
):
    path = tmp_path / name
    path.write_bytes(header.encode() + np.asarray(words, dtype).tobytes())
    return path


def decoded(tmp_path, words, **kw):
    rec = read_recording(raw_file(tmp_path, words), **kw)
    e = rec.events
    return list(
        zip(e.x.tolist(), e.y.tolist(), e.t.tolist(), e.p.tolist(), strict=True)
    ), rec.triggers.tolist()


def test_single_events_take_the_current_row_and_time(tmp_path):
    events, _ = decoded(tmp_path, [th(1), tl(5), addr_y(3), addr_x(7, 1), addr_x(9, 0)])
    assert events == [(7, 3, 4096 + 5, 1), (9, 3, 4096 + 5, 0)]


def test_words_before_the_first_time_high_are_skipped_whatever_their_type(tmp_path):
    # The ADDR_Y before the first TIME_HIGH is skipped too: no row is set until the next one.
    events, _ = decoded(tmp_path, [addr_y(2), addr_x(4), th(0), addr_x(5), addr_y(2), addr_x(6)])
    assert events == [(6, 2, 0, 1)]


def test_vectors_decode_each_word_on_its_own_and_advance_the_base(tmp_path):
    words = [th(0), tl(1), addr_y(4), base_x(10, 0), vect12(0b101), vect8(0b1), base_x(40, 1), vect8(0b11)]
    events, _ = decoded(tmp_path, words)
    # VECT_12 bits 0 and 2 -> x 10, 12; base 22: VECT_8 bit 0 -> 22; a lone VECT_8 at 40 -> 40, 41.
    assert events == [(10, 4, 1, 0), (12, 4, 1, 0), (22, 4, 1, 0), (40, 4, 1, 1), (41, 4, 1, 1)]


def test_time_high_changes_reset_time_low_and_repeats_do_not(tmp_path):
    words = [th(1), tl(100), addr_y(0), addr_x(1), th(3), addr_x(2), tl(7), addr_x(3), th(3), addr_x(4)]
    events, _ = decoded(tmp_path, words)
    assert [e[2] for e in events] == [4096 + 100, 3 * 4096, 3 * 4096 + 7, 3 * 4096 + 7]


def test_a_loop_past_2_24_us_is_counted_by_the_half_range_rule(tmp_path):
    words = [th(4095), addr_y(0), addr_x(1), th(0), addr_x(2), th(2047), addr_x(3), th(0), addr_x(4)]
    with pytest.warns(RawAnomalyWarning, match="2 jumps of the time base in 9 words"):  # 0->2047->0
        events, _ = decoded(tmp_path, words)
    # 4095 -> 0 is a loop (4095 >= 2048 + 0); 2047 -> 0 is a small backward step, taken literally
    # (events come out sorted by time).
    expected = [4095 * 4096, 1 << 24, (1 << 24) + 2047 * 4096, 1 << 24]
    assert [e[2] for e in events] == sorted(expected)


def test_a_small_backward_time_high_step_is_taken_literally(tmp_path):
    events, _ = decoded(tmp_path, [th(100), tl(5), addr_y(0), addr_x(1), th(99), addr_x(2)])
    assert [e[2] for e in events] == [99 * 4096, 100 * 4096 + 5]  # sorted by time on output


def test_triggers_are_separate_and_out_of_sensor_or_em_events_dropped(tmp_path):
    words = [th(2), tl(9), 0xA000 | (3 << 8) | 1, addr_y(5), addr_x(70), addr_x(8), 0x1000 | 5, addr_x(9)]
    with pytest.warns(RawAnomalyWarning, match="1 coordinates outside the header's 64 x 32 px"):
        events, triggers = decoded(tmp_path, words)
    assert events == [(8, 5, 2 * 4096 + 9, 1)]  # x = 70 is off the 64 px sensor; after the EM row, none
    assert triggers == [[2 * 4096 + 9, 3, 1]]


def test_chunks_carry_the_decoder_state(tmp_path):
    rng = np.random.default_rng(0)
    events = EventStream(
        rng.integers(0, W, 3000), rng.integers(0, H, 3000), np.sort(rng.integers(0, 40_000_000, 3000)),
        rng.integers(0, 2, 3000), W, H,
    )  # fmt: skip
    path = write_events(tmp_path / "a.raw", events)
    whole = read_events(path)
    for chunk_bytes in (2, 6, 100, 4096):
        _, chunks = iter_raw(path, chunk_bytes=chunk_bytes)
        t = np.concatenate([c.t for c in chunks])
        assert np.array_equal(np.sort(t), whole.t)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=400))
def test_the_numpy_path_equals_the_numba_kernel_on_any_words(words):
    words = np.array([th(7), *words], np.uint16)
    for cut in (len(words), len(words) // 2):  # also across a chunk boundary
        out, states = [], []
        for decode in (evt3.decode, evt3.decode_numpy):
            state = evt3.Evt3State.new()
            first, trig_a = decode(words[:cut], state, W, H)
            second, trig_b = decode(words[cut:], state, W, H)
            states.append(state.anomalies())
            out.append(
                [np.concatenate([a, b]) for a, b in zip(first, second, strict=True)] + [trig_a, trig_b]
            )
        for a, b in zip(*out, strict=True):
            assert np.array_equal(a, b)
        assert states[0] == states[1]  # the anomaly counts too


def test_the_writer_emits_aligned_triplets_single_addr_x_and_every_time_high(tmp_path):
    x = np.array([5, 6, 20, 40, 62, 63, 3])
    events = EventStream(x, [1] * 6 + [2], [10] * 6 + [9000], [1] * 7, W, H)
    words = evt3.encode(events.x, events.y, events.t, events.p, W)
    types = words >> 12
    for i in np.flatnonzero(types == 3):  # every vector is a 12-12-8 triplet within the sensor
        assert list(types[i + 1 : i + 4]) == [4, 4, 5] and (words[i] & 0x7FF) + 32 <= W
    assert list(words[types == 8] & 0xFFF) == [0, 1, 2]  # t = 10 and 9000: every 4096 us step
    assert np.count_nonzero(types == 2) == 1  # the lone pixel (3, 2) at t = 9000


@pytest.mark.parametrize("duration_us", [1_000_000, 40_000_000])  # the second spans two 2^24 us loops
def test_round_trips_through_every_writer_as_multisets(tmp_path, duration_us):
    rng = np.random.default_rng(duration_us)
    n = 5000
    x, y = rng.integers(0, W, n), rng.integers(0, H, n)
    x[:200], y[:200] = 7, 3  # repeated pixels and times: duplicates survive too
    t = np.sort(rng.integers(0, duration_us, n))
    events = EventStream(x, y, t, rng.integers(0, 2, n), W, H)
    key = np.lexsort((events.x, events.p, events.y, events.t))
    for name, fmt in (
        ("a.raw", "evt3"),
        ("b.raw", "evt2"),
        ("c.csv", "csv"),
        ("d.npz", "npz"),
        ("e.h5", "h5"),
    ):
        back = read_events(write_events(tmp_path / name, events, fmt), width=W, height=H)
        order = np.lexsort((back.x, back.p, back.y, back.t))
        for column in "xytp":
            assert np.array_equal(getattr(back, column)[order], getattr(events, column)[key]), (fmt, column)


def test_windows_of_a_large_file_cover_every_event_once(tmp_path):
    rng = np.random.default_rng(1)
    t = np.sort(rng.integers(0, 100_000, 4000))
    events = EventStream(rng.integers(0, W, 4000), rng.integers(0, H, 4000), t, np.ones(4000, int), W, H)
    path = write_events(tmp_path / "a.raw", events)
    windows = list(iter_event_windows(path, 10_000))
    assert [w[0] for w in windows] == list(range(0, 100_000, 10_000))
    assert sum(len(w[1]) for w in windows) == 4000
    assert all(((w[1].t >= w[0]) & (w[1].t < w[0] + 10_000)).all() for w in windows)


def test_evt2_words_by_hand(tmp_path):
    words = [
        (1 << 28) | (3 << 22) | (10 << 11) | 20,  # before any TIME_HIGH: dropped
        (8 << 28) | 5,
        (1 << 28) | (3 << 22) | (10 << 11) | 20,
        (0 << 28) | (63 << 22) | (11 << 11) | 21,
        (0xA << 28) | (4 << 22) | (2 << 8) | 1,
    ]
    path = raw_file(tmp_path, words, "% evt 2.0\n% geometry 64x32\n", "<u4")
    rec = read_recording(path)
    e = rec.events
    assert list(zip(e.x, e.y, e.t, e.p, strict=True)) == [
        (10, 20, (5 << 6) | 3, 1),
        (11, 21, (5 << 6) | 63, 0),
    ]
    assert rec.triggers.tolist() == [[(5 << 6) | 4, 2, 1]]


@pytest.mark.parametrize("endianness", ["legacy", "little"])
def test_evt21_words_by_hand_in_both_byte_orders(tmp_path, endianness):
    upper = [(8 << 28) | 5, (1 << 28) | (2 << 22) | (40 << 11) | 7]
    mask = [0, 0b1001]
    halves = [(u, m) if endianness == "legacy" else (m, u) for u, m in zip(upper, mask, strict=True)]
    words = np.array(halves, np.uint32).ravel()
    header = f"% evt 2.1\n% format EVT21;endianness={endianness};height=32;width=64\n% end\n"
    e = read_events(raw_file(tmp_path, words, header, "<u4"))
    assert list(zip(e.x, e.y, e.t, e.p, strict=True)) == [(40, 7, (5 << 6) | 2, 1), (43, 7, (5 << 6) | 2, 1)]


def test_header_rules(tmp_path):
    # No '% end': data starts at the first line not starting '% '; a data byte 0x25 ('%') not
    # followed by a space is data (here the first word, 0x8025, a TIME_HIGH of 37).
    path = raw_file(tmp_path, [0x8025, addr_y(1), addr_x(2)], "% evt 3.0\n% geometry 100x50\n")
    header = read_raw_header(path)
    assert (header.evt, header.width, header.height) == ("3.0", 100, 50)
    assert header.data_offset == len(b"% evt 3.0\n% geometry 100x50\n")
    assert read_events(path).t.tolist() == [37 * 4096]
    # No format and no geometry: an EVK4's 1280 x 720; the caller can override.
    plain = raw_file(tmp_path, [th(0)], "% evt 3.0\n% end\n", name="b.raw")
    assert (read_raw_header(plain).width, read_raw_header(plain).height) == (1280, 720)
    assert read_raw_header(plain, width=640, height=480).width == 640
    # format options win over geometry.
    both = raw_file(
        tmp_path, [th(0)], "% format EVT3;height=10;width=20\n% geometry 640x480\n% end\n", name="c.raw"
    )
    assert (read_raw_header(both).width, read_raw_header(both).evt) == (20, "3.0")


def test_damaged_files_give_one_clear_error(tmp_path):
    truncated = tmp_path / "t.raw"
    truncated.write_bytes(
        b"% evt 3.0\n% end\n" + np.array([th(0), addr_y(0), addr_x(1)], "<u2").tobytes() + b"\x01"
    )
    with pytest.raises(
        DataFileError, match=r"truncated: 1 byte\(s\) after the last whole 16-bit word \(1 events"
    ):
        read_events(truncated)
    unknown = raw_file(tmp_path, [th(0)], "% evt 4.0\n% end\n", name="u.raw")
    with pytest.raises(DataFileError, match=r"has evt version '4\.0'"):
        read_events(unknown)
    noise = tmp_path / "noise.bin"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 1000, dtype=np.uint8).tobytes())
    with pytest.raises(DataFileError, match="is not an event file"):
        detect_format(noise)
    headerless = tmp_path / "noise.raw"
    headerless.write_bytes(noise.read_bytes())
    with pytest.raises(DataFileError, match=r"has no EVT version in its header; .*--from evt3"):
        read_events(headerless)


def test_our_evt3_files_decode_the_same_with_the_evt3_package(tmp_path):
    evt3_package = pytest.importorskip("evt3", reason="the optional evt3 package is not installed")
    rng = np.random.default_rng(4)
    n = 20_000
    events = EventStream(
        rng.integers(0, 640, n), rng.integers(0, 480, n), np.sort(rng.integers(0, 3_000_000, n)),
        rng.integers(0, 2, n), 640, 480,
    )  # fmt: skip
    events = EventStream(
        np.concatenate([events.x, np.arange(100, 140)]),
        np.concatenate([events.y, np.full(40, 9)]),
        np.concatenate([events.t, np.full(40, 3_000_001)]),
        np.concatenate([events.p, np.ones(40, int)]),
        640,
        480,
    )  # fmt: skip  (the last 40 are one row at one time: vectors)
    path = write_events(tmp_path / "a.raw", events)
    ours = read_events(path)
    theirs = evt3_package.decode_file(str(path))
    a = np.lexsort((ours.x, ours.p, ours.y, ours.t))
    b = np.lexsort((theirs.x, theirs.p, theirs.y, theirs.t))
    assert len(theirs.x) == len(ours) == n + 40
    for ours_column, theirs_column in (
        (ours.t, theirs.t),
        (ours.x, theirs.x),
        (ours.y, theirs.y),
        (ours.p, theirs.p),
    ):
        assert np.array_equal(
            np.asarray(ours_column)[a], np.asarray(theirs_column)[b].astype(ours_column.dtype)
        )


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 80),
    st.integers(1, 20),
    st.lists(
        st.tuples(st.integers(0, 79), st.integers(0, 19), st.integers(0, 60_000), st.integers(0, 1)),
        max_size=300,
    ),
)
def test_the_evt3_writer_round_trips_any_events(width, height, rows):
    rows = [(x % width, y % height, t, p) for x, y, t, p in rows]
    x, y, t, p = (np.array([r[i] for r in rows], np.int64) for i in range(4))
    words = evt3.encode(x, y, t, p, width)
    types = words >> 12
    for i in np.flatnonzero(types == 3):  # only whole triplets inside the sensor
        assert list(types[i + 1 : i + 4]) == [4, 4, 5] and (words[i] & 0x7FF) + 32 <= width
    highs = (words[types == 8] & 0xFFF).astype(np.int64)
    assert np.all(np.diff(highs) == 1)  # a TIME_HIGH at every 4096 us step, none skipped
    state = evt3.Evt3State.new()
    (dx, dy, dt, dp), _ = evt3.decode(words, state, width, height)
    key = np.lexsort((x, p, y, t))
    back = np.lexsort((dx, dp, dy, dt))
    for a, b in ((x, dx), (y, dy), (t, dt), (p, dp)):
        assert np.array_equal(a[key], np.asarray(b, np.int64)[back])
