"""DAT, DSEC-style and Prophesee HDF5, CSV/NPZ variants: layouts built by hand, read back."""

from __future__ import annotations

import h5py
import numpy as np
import pandas as pd
import pytest

from stella_bench.data.events import EventStream
from stella_bench.errors import DataFileError
from stella_bench.formats import read_events, read_recording, write_events
from stella_bench.formats.dat import read_dat_bbox


def test_dat_bit_packing_by_hand(tmp_path):
    path = tmp_path / "rec_td.dat"
    records = np.array(
        [(5, 3 | (7 << 14) | (1 << 28)), (9, 1000 | (700 << 14))], [("t", "<u4"), ("d", "<u4")]
    )
    path.write_bytes(b"% Version 2\n% Width 1280\n% Height 720\n" + bytes([12, 8]) + records.tobytes())
    e = read_events(path)
    assert (e.width, e.height) == (1280, 720)
    assert list(zip(e.x, e.y, e.t, e.p, strict=True)) == [(3, 7, 5, 1), (1000, 700, 9, 0)]
    with open(path, "ab") as f:
        f.write(b"\x00\x01\x02")
    with pytest.raises(DataFileError, match=r"truncated: 3 byte\(s\) after the last whole record \(2 events"):
        read_events(path)


def test_dat_round_trip_and_bbox_labels(tmp_path):
    events = EventStream([1, 2, 3], [4, 5, 6], [10, 10, 30], [1, 0, 1], 16, 8)
    back = read_events(write_events(tmp_path / "a.dat", events))
    assert back.equals(events)
    dtype = [("t", "<i8"), ("x", "<f4"), ("y", "<f4"), ("w", "<f4"), ("h", "<f4"), ("class_id", "<u4"),
             ("track_id", "<u4"), ("class_confidence", "<f4")]  # fmt: skip
    np.save(tmp_path / "a_bbox.npy", np.array([(100, 1.5, 2.5, 10, 20, 1, 7, 0.9)], dtype))
    boxes = read_dat_bbox(tmp_path / "a_bbox.npy")
    assert boxes.loc[0, "t"] == 100 and boxes.loc[0, "track_id"] == 7 and boxes.columns[0] == "t"


def test_a_dsec_file_reads_by_window_and_reports_its_time_offset(tmp_path):
    path = tmp_path / "events.h5"
    t = np.array([0, 500, 1200, 2500, 2999, 3001], np.int64)
    with h5py.File(path, "w") as f:
        for name, values in (("x", [1, 2, 3, 4, 5, 6]), ("y", [0, 1, 0, 1, 0, 1]), ("p", [1, 0, 1, 0, 1, 1])):
            f.create_dataset(f"events/{name}", data=np.array(values, np.uint16 if name != "p" else np.uint8))
        f.create_dataset("events/t", data=t)
        f.create_dataset("ms_to_idx", data=np.array([0, 2, 3, 5], np.uint64))  # first row with t >= k ms
        f.create_dataset("t_offset", data=np.int64(123456))
    rec = read_recording(path, t0_us=1000, t1_us=3000)
    assert rec.format == "dsec-h5" and rec.metadata["t_offset_us"] == 123456
    assert rec.events.t.tolist() == [1200, 2500, 2999] and rec.events.x.tolist() == [3, 4, 5]
    assert read_events(path).t.tolist() == t.tolist()


def test_a_prophesee_hdf5_file_reads_when_its_filter_is_available(tmp_path):
    path = tmp_path / "rec.hdf5"
    events = np.array(
        [(3, 4, 1, 10), (5, 6, 0, 20)], [("x", "<u2"), ("y", "<u2"), ("p", "<i2"), ("t", "<i8")]
    )
    with h5py.File(path, "w") as f:
        f.create_dataset("CD/events", data=events)
        f.attrs["width"], f.attrs["height"] = 1280, 720
    rec = read_recording(path)
    assert rec.format == "prophesee-h5" and (rec.events.width, rec.events.height) == (1280, 720)
    assert rec.events.x.tolist() == [3, 5] and rec.events.p.tolist() == [1, 0]


def test_stella_gui_npz_keys_and_other_polarity_conventions(tmp_path):
    np.savez(tmp_path / "gui.npz", X=[1, 2], Y=[3, 4], T=[5, 6], P=[-1, 1])
    e = read_events(tmp_path / "gui.npz", width=10, height=10)
    assert e.p.tolist() == [0, 1] and e.t.tolist() == [5, 6]
    pd.DataFrame({"T": [7, 8], "X": [0, 1], "Y": [2, 2], "P": [True, False]}).to_csv(
        tmp_path / "e.csv", index=False
    )
    e = read_events(tmp_path / "e.csv")
    assert e.p.tolist() == [1, 0] and (e.width, e.height) == (2, 3)
    pd.DataFrame({"x": [1]}).to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(DataFileError, match="has no column 'y'"):
        read_events(tmp_path / "bad.csv")


@pytest.mark.slow
def test_convert_import_and_info_on_the_command_line(tmp_path, capsys):
    from stella_bench.cli import main

    events = EventStream([1, 2, 3, 4], [0, 1, 2, 3], [10, 2000, 4000, 9000], [1, 1, 0, 1], 8, 4)
    source = write_events(tmp_path / "a.h5", events)
    assert main(["convert", str(source), str(tmp_path / "a.raw"), "--t0", "1000", "--t1", "9000"]) == 0
    assert main(["info", str(tmp_path / "a.raw")]) == 0
    printed = capsys.readouterr().out
    assert "raw (EVT 3.0)" in printed and "8 x 4 px" in printed and "2 (ON 1, OFF 1)" in printed
    assert main(["convert", str(tmp_path / "a.raw"), str(tmp_path / "b.dat")]) == 0
    assert read_events(tmp_path / "b.dat").t.tolist() == [2000, 4000]
    assert main(["import", str(tmp_path / "a.raw"), "--out", str(tmp_path / "ds")]) == 0
    assert main(["info", str(tmp_path / "ds")]) == 0
    assert "test 1" in capsys.readouterr().out
    assert main(["verify", str(tmp_path / "ds")]) == 0


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"% evt 3.0\n% end\n\x00\x80\x01", "truncated: 1 byte(s)"),
        (b"% evt 9.9\n% end\n\x00\x80", "has evt version '9.9'"),
    ],
)
def test_damaged_files_on_the_command_line_exit_2_with_one_line(tmp_path, capsys, content, message):
    from stella_bench.cli import main

    path = tmp_path / "bad.raw"
    path.write_bytes(content)
    assert main(["convert", str(path), str(tmp_path / "out.csv")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.csv").exists()


def test_aedat4_written_by_dv_processing_reads_back_through_both_libraries(tmp_path):
    dv = pytest.importorskip("dv_processing", reason="dv-processing is not installed (it writes the file)")
    from stella_bench.formats.aedat4 import read_aedat4

    path = tmp_path / "rec.aedat4"
    writer = dv.io.MonoCameraWriter(str(path), dv.io.MonoCameraWriter.EventOnlyConfig("cam", (64, 32)))
    store = dv.EventStore()
    for t, x, y, p in [(100, 1, 2, True), (150, 3, 4, False), (150, 5, 6, True), (2_000_000, 63, 31, True)]:
        store.push_back(t, x, y, p)
    writer.writeEvents(store)
    del writer  # closes the file
    e = read_events(path)
    assert (e.width, e.height) == (64, 32)
    assert list(zip(e.x, e.y, e.t, e.p, strict=True)) == [
        (1, 2, 100, 1),
        (3, 4, 150, 0),
        (5, 6, 150, 1),
        (63, 31, 2_000_000, 1),
    ]
    for library in ("aedat", "dv-processing"):
        pytest.importorskip(library.replace("-", "_"))
        x, y, t, p, w, h = read_aedat4(path, library=library)
        assert t.tolist() == e.t.tolist() and x.tolist() == e.x.tolist() and p.tolist() == e.p.tolist()
        assert y.tolist() == e.y.tolist() and (w, h) == (64, 32)


def test_a_prophesee_hdf5_file_without_the_ecf_plugin_names_the_filter(tmp_path):
    # h5py cannot write with a filter it lacks: write with Fletcher32 (filter id 3) and patch the
    # id in the filter pipeline message (version 1: version, count, 6 reserved bytes, then the id).
    path = tmp_path / "rec.hdf5"
    events = np.array(
        [(3, 4, 1, 10), (5, 6, 0, 20)], [("x", "<u2"), ("y", "<u2"), ("p", "<i2"), ("t", "<i8")]
    )
    with h5py.File(path, "w") as f:
        f.create_dataset("CD/events", data=events, chunks=(2,), fletcher32=True)
    data = bytearray(path.read_bytes())
    pipeline = b"\x01\x01\x00\x00\x00\x00\x00\x00\x03\x00"
    assert data.count(pipeline) == 1
    at = data.find(pipeline) + 8
    data[at : at + 2] = (36559).to_bytes(2, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(DataFileError, match=r"ECF filter \(HDF5 filter id 36559\).*hdf5_ecf"):
        read_events(path)


def test_the_streamed_readout_ratio_equals_the_whole_streams():
    from stella_bench.data.diagnostics import RowTimestampCounter, row_timestamp_ratio

    rng = np.random.default_rng(2)
    t = np.sort(rng.integers(0, 300, 2000))  # many repeated times per row
    events = EventStream(rng.integers(0, 16, 2000), rng.integers(0, 8, 2000), t, np.ones(2000, int), 16, 8)
    for cuts in ([1000], [1, 500, 1999], list(range(0, 2000, 97))):
        rows = RowTimestampCounter(8)
        for part in np.split(np.arange(2000), cuts):
            rows.add(events.y[part], events.t[part])
        assert rows.ratio() == pytest.approx(row_timestamp_ratio(events))
