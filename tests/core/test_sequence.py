import h5py
import numpy as np
import pandas as pd
import pytest
from builders import ATTRS, DURATION_S, HEIGHT, WIDTH, make_events, make_ground_truth
from hypothesis import given, settings
from hypothesis import strategies as st

from stella_bench import DataFileError, EventStream, open_sequence, write_sequence
from stella_bench.data.sequence import ms_to_idx


def test_round_trip_is_bit_identical(sequence_path, events, ground_truth):
    with open_sequence(sequence_path) as seq:
        assert seq.events().equals(events)
        pd.testing.assert_frame_equal(seq.ground_truth(), ground_truth, check_exact=True)
        frames = seq.frames()
        assert frames.dtype == np.uint8 and frames.shape == (4, HEIGHT, WIDTH)
        expected = np.random.default_rng(1).integers(0, 256, (4, HEIGHT, WIDTH), dtype=np.uint8)
        assert np.array_equal(frames, expected)
        assert np.array_equal(seq.frames(1, 3), expected[1:3])
        assert (seq.width, seq.height, seq.duration_s, seq.n_events) == (
            WIDTH,
            HEIGHT,
            DURATION_S,
            len(events),
        )
        assert seq.attrs["params"] == ATTRS["params"]  # JSON decoded back to the same dict
        assert seq.attrs["seed"] == 7 and isinstance(seq.attrs["seed"], int)
        assert seq.attrs["split"] == "test" and seq.attrs["format_version"] == 1
        assert seq.count_on() == events.n_on


def test_without_ground_truth_and_frames(tmp_path, events):
    path = write_sequence(tmp_path / "rec.h5", events, None, {"duration_s": DURATION_S})
    with open_sequence(path) as seq:
        assert seq.ground_truth() is None and seq.frames() is None and seq.n_frames == 0
        assert seq.events().equals(events)


def test_empty_stream_and_empty_ground_truth(tmp_path, ground_truth):
    path = write_sequence(
        tmp_path / "e.h5", EventStream.empty(8, 4), ground_truth.iloc[:0], {"duration_s": 0.0015}
    )
    with open_sequence(path) as seq:
        assert len(seq.events()) == 0 and len(seq.events(0, 1000)) == 0
        assert len(seq.ground_truth()) == 0
        assert list(seq.ground_truth().columns) == list(ground_truth.columns)


def test_ground_truth_column_subset(sequence_path, ground_truth):
    with open_sequence(sequence_path) as seq:
        sub = seq.ground_truth(columns=["track_id", "visible"])
        assert list(sub.columns) == ["track_id", "visible"] and sub["visible"].dtype == bool
        with pytest.raises(ValueError, match=r"no column\(s\) \['nope'\]"):
            seq.ground_truth(columns=["nope"])


def test_same_content_gives_same_bytes(tmp_path, events, ground_truth):
    a = write_sequence(tmp_path / "a.h5", events, ground_truth, ATTRS)
    b = write_sequence(tmp_path / "b.h5", events, ground_truth, dict(reversed(list(ATTRS.items()))))
    assert a.read_bytes() == b.read_bytes()


def test_layout_is_dsec_compatible(sequence_path, events):
    with h5py.File(sequence_path, "r") as f:
        assert (
            f["events/x"].dtype == np.uint16
            and f["events/t"].dtype == np.int64
            and f["events/p"].dtype == np.int8
        )
        # Zstandard (HDF5 filter 32015) behind the byte shuffle, chunked (stella_bench.data._hdf5).
        assert f["events/t"].chunks is not None and f["events/t"].shuffle
        assert "32015" in f["events/t"]._filters and "32015" in f["ground_truth/x"]._filters
        assert np.array_equal(f["ms_to_idx"][()], f["events/ms_to_idx"][()])  # root copy for DSEC readers
        assert f["t_offset"][()] == 0
        assert f["events/ms_to_idx"].dtype == np.uint64
        assert len(f["events/ms_to_idx"]) == round(DURATION_S * 1000) + 1


def test_files_written_with_gzip_before_0_3_read_the_same(tmp_path, events, ground_truth, monkeypatch):
    import stella_bench.data.sequence as sequence_module
    from stella_bench.data._hdf5 import COMPRESSION

    zstd = write_sequence(tmp_path / "zstd.h5", events, ground_truth, ATTRS)
    monkeypatch.setattr(sequence_module, "SEQUENCE_COMPRESSION", COMPRESSION)
    gzip = write_sequence(tmp_path / "gzip.h5", events, ground_truth, ATTRS)
    with h5py.File(gzip, "r") as f:
        assert f["events/t"].compression == "gzip"
    with open_sequence(zstd) as a, open_sequence(gzip) as b:
        assert a.events().equals(b.events())
        assert a.ground_truth().equals(b.ground_truth())


@settings(max_examples=50, deadline=None)
@given(t=st.lists(st.integers(0, 12_000), max_size=80).map(sorted), n_ms=st.integers(0, 15))
def test_ms_to_idx_agrees_with_brute_force(t, n_ms):
    t = np.asarray(t, np.int64)
    got = ms_to_idx(t, n_ms)
    expected = [next((i for i, ti in enumerate(t) if ti >= k * 1000), len(t)) for k in range(n_ms + 1)]
    assert got.tolist() == expected
    assert got.dtype == np.uint64


@pytest.fixture(scope="module")
def windowed_file(tmp_path_factory):
    # Bursts and gaps: some milliseconds hold many events, some none, many timestamps repeat.
    rng = np.random.default_rng(3)
    t = np.sort(
        np.concatenate([rng.integers(0, 9000, 3000), np.full(50, 4000), rng.integers(6000, 6100, 500)])
    )
    n = len(t)
    ev = EventStream(rng.integers(0, 16, n), rng.integers(0, 16, n), t, rng.integers(0, 2, n), 16, 16)
    path = write_sequence(tmp_path_factory.mktemp("win") / "w.h5", ev, None, {"duration_s": 0.0095})
    return path, ev


@settings(max_examples=80, deadline=None)
@given(
    t0=st.one_of(st.none(), st.integers(-2000, 11_000)), t1=st.one_of(st.none(), st.integers(-2000, 11_000))
)
def test_windowed_read_agrees_with_brute_force_mask(windowed_file, t0, t1):
    path, ev = windowed_file
    mask = np.ones(len(ev), bool)
    if t0 is not None:
        mask &= ev.t >= t0
    if t1 is not None:
        mask &= ev.t < t1
    with open_sequence(path) as seq:
        got = seq.events(t0, t1)
    for c in "xytp":
        assert np.array_equal(getattr(got, c), getattr(ev, c)[mask])


def test_windowed_read_touches_only_the_enclosing_milliseconds(windowed_file, monkeypatch):
    path, ev = windowed_file
    with open_sequence(path) as seq:
        reads = []
        original = type(seq)._read
        monkeypatch.setattr(
            type(seq),
            "_read",
            lambda self, name, sel=(): reads.append((name, sel)) or original(self, name, sel),
        )
        win = seq.events(4000, 4500)
    assert win.t.tolist() == ev.t[(ev.t >= 4000) & (ev.t < 4500)].tolist()
    t_reads = [sel for name, sel in reads if name == "events/t"]
    lo_bound, hi_bound = np.searchsorted(ev.t, [4000, 5000])  # the events of ms 4 (the enclosing marks)
    assert all(sel.start >= lo_bound and sel.stop <= hi_bound for sel in t_reads)
    assert all(sel.stop - sel.start < len(ev) / 4 for _, sel in reads)


# ---- bad input on writing: ValueError, nothing written ----


def _assert_nothing_written(directory):
    assert list(directory.iterdir()) == []


def test_unsorted_events_are_refused_and_nothing_written(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    ev = EventStream([0, 1, 2, 3], [0, 0, 0, 0], [0, 9, 4, 2], [1, 1, 1, 1], 4, 4, validate=False)
    with pytest.raises(ValueError, match=r"events\.t: 2 events are not sorted by t .* first at index 2"):
        write_sequence(out / "s.h5", ev, None, {"duration_s": 1.0})
    _assert_nothing_written(out)


@pytest.mark.parametrize(
    ("columns", "message"),
    [
        ({"x": [0, 4, 5, 1]}, r"events\.x: 2 events outside 0 <= x < width=4; first at index 1 \(x=4\)"),
        ({"y": [0, 0, 0, 9]}, r"events\.y: 1 events outside 0 <= y < height=4; first at index 3 \(y=9\)"),
        (
            {"p": [1, 3, 0, 1]},
            r"events\.p: 1 events outside polarity 0 \(OFF\) or 1 \(ON\); first at index 1",
        ),
    ],
)
def test_events_outside_the_sensor_or_bad_polarity_are_refused(tmp_path, columns, message):
    base = {"x": np.array([0, 1, 2, 3]), "y": np.zeros(4, int), "p": np.ones(4, int)}
    base.update({k: np.array(v) for k, v in columns.items()})
    ev = EventStream(base["x"], base["y"], [0, 1, 2, 3], base["p"], 4, 4, validate=False)
    with pytest.raises(ValueError, match=message):
        write_sequence(tmp_path / "s.h5", ev, None, {"duration_s": 1.0})
    _assert_nothing_written(tmp_path)


def test_events_after_the_duration_are_refused(tmp_path, events):
    with pytest.raises(
        ValueError, match=r"events outside 0 <= t < duration_s \* 1e6 = 10000 us; first at index"
    ):
        write_sequence(tmp_path / "s.h5", events, None, {"duration_s": 0.01})
    _assert_nothing_written(tmp_path)


@pytest.mark.parametrize(
    ("attrs", "message"),
    [
        ({}, r"attrs must give duration_s"),
        ({"duration_s": -1}, r"attrs\['duration_s'\] must be > 0; got -1"),
        (
            {"duration_s": 1, "split": "dev"},
            r"attrs\['split'\] must be one of 'train', 'val', 'test'; got 'dev'",
        ),
        ({"duration_s": 1, "width": 99}, r"attrs\['width'\] = 99 differs from the events' width 64"),
        ({"duration_s": 1, "params": {"f": object()}}, r"attrs\['params'\] must be JSON-serialisable"),
        ({"duration_s": 1, "seed": 1.5}, r"attrs\['seed'\] must be an integer; got 1\.5"),
        ({"duration_s": 1, "format": "x"}, r"attrs\['format'\] is set by write_sequence itself"),
        ({"duration_s": 1, "blob": [1, 2]}, r"attrs\['blob'\] must be a number, bool or string; got list"),
    ],
)
def test_invalid_attrs_are_refused(tmp_path, events, attrs, message):
    with pytest.raises(ValueError, match=message):
        write_sequence(tmp_path / "s.h5", events, None, attrs)
    _assert_nothing_written(tmp_path)


def test_invalid_ground_truth_and_frames_are_refused(tmp_path, events, ground_truth):
    with pytest.raises(ValueError, match=r"ground_truth is missing column\(s\) \['visible'\]"):
        write_sequence(tmp_path / "s.h5", events, ground_truth.drop(columns="visible"), ATTRS)
    with pytest.raises(
        ValueError,
        match=r"frames must be uint8 of shape \(n, height=48, width=64\); got uint8 of shape \(2, 64, 48\)",
    ):
        write_sequence(tmp_path / "s.h5", events, ground_truth, ATTRS, frames=np.zeros((2, 64, 48), np.uint8))
    with pytest.raises(ValueError, match=r"ground_truth\.label must be numeric or bool"):
        write_sequence(tmp_path / "s.h5", events, ground_truth.assign(label="a"), ATTRS)
    _assert_nothing_written(tmp_path)


def test_failure_during_the_write_keeps_the_old_file(tmp_path, events, ground_truth, monkeypatch):
    path = write_sequence(tmp_path / "s.h5", events, ground_truth, ATTRS)
    before = path.read_bytes()
    import stella_bench.data.sequence as sequence_module

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(sequence_module, "ms_to_idx", explode)
    with pytest.raises(OSError, match="disk full"):
        write_sequence(path, make_events(seed=9), make_ground_truth(), ATTRS)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]  # no temporary file left behind


# ---- bad files on reading ----


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.h5: no such file or folder"):
        open_sequence(tmp_path / "nope.h5")


def test_not_hdf5(tmp_path):
    path = tmp_path / "text.h5"
    path.write_text("hello")
    with pytest.raises(DataFileError, match=r"text\.h5: not an HDF5 file"):
        open_sequence(path)


def test_truncated_hdf5(sequence_path):
    data = sequence_path.read_bytes()
    sequence_path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFileError, match=r"seq\.h5: truncated HDF5 file"):
        open_sequence(sequence_path)


def test_hdf5_without_events_group(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(DataFileError, match=r"other\.h5: not a stella-bench sequence file: no /events group"):
        open_sequence(path)


def test_hdf5_with_incomplete_events_group(sequence_path):
    with h5py.File(sequence_path, "a") as f:
        del f["events/p"]
    with pytest.raises(DataFileError, match=r"/events lacks dataset\(s\) \['p'\]"):
        open_sequence(sequence_path)


def test_folder_instead_of_file(tmp_path):
    with pytest.raises(DataFileError, match="is a folder, not a sequence file"):
        open_sequence(tmp_path)
