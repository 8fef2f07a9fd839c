"""Every reader error names the file (and, in a text file, the line), and nothing a reader cannot
vouch for is accepted quietly: the one-line, exit-2 cases of `info`, `convert` and `score-tracks`."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from stella_bench.cli import main


def one_line_error(capsys, *argv) -> str:
    status = main(list(argv))
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


CSV_CASES = {
    "t beyond int64": ("1,2,99999999999999999999999,1", "t = 99999999999999999999999 at line 3"),
    "t a word": ("1,2,notanumber,1", "t = 'notanumber' at line 3"),
    "t empty": ("1,2,,1", "t = NaN (or an empty cell) at line 3"),
    "x negative": ("-1,2,7,1", "x = -1 at line 3 is not an integer in 0 .. 65535"),
    "x fractional": ("1.5,2,7,1", "x = 1.5 at line 3"),
    "p empty": ("1,2,7,", "p = NaN (or an empty cell) at line 3"),
}


@pytest.mark.parametrize("case", CSV_CASES)
def test_a_bad_csv_cell_names_the_file_and_line(tmp_path, capsys, case):
    row, message = CSV_CASES[case]
    path = tmp_path / "events.csv"
    path.write_text(f"x,y,t,p\n1,2,5,1\n{row}\n")
    err = one_line_error(capsys, "info", str(path))
    assert f"{path}: {message}" in err


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_npz_nan_or_inf_in_x_names_the_file_and_index(tmp_path, capsys, bad):
    path = tmp_path / "events.npz"
    np.savez(path, x=np.array([1.0, bad]), y=np.array([1, 2]), t=np.array([1, 2]), p=np.array([1, 0]))
    err = one_line_error(capsys, "info", str(path))
    assert str(path) in err and "x = " in err and "at index 1" in err


def test_an_event_beyond_the_declared_width_names_the_file(tmp_path):
    from stella_bench.errors import DataFileError
    from stella_bench.formats import read_events

    path = tmp_path / "events.csv"
    path.write_text("x,y,t,p\n70,2,5,1\n")
    with pytest.raises(DataFileError, match=r"events\.csv: events\.x: 1 events outside 0 <= x < width=64"):
        read_events(path, width=64, height=48)


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("w.raw", b"% evt 3.0\n% format EVT3;height=720;width=abc\n% end\n", "format width = 'abc'"),
        ("g.raw", b"% evt 3.0\n% geometry 1280xabc\n% end\n", "geometry height = 'abc'"),
        ("w.dat", b"% Width abc\n% Height 720\n\x0c\x08", "Width = 'abc' is not a sensor size"),
    ],
)
def test_a_header_size_that_is_not_a_number_names_the_field(tmp_path, capsys, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    err = one_line_error(capsys, "info", str(path))
    assert str(path) in err and message in err


def _damaged_copy(tmp_path, sequence_path, name, column, change):
    path = tmp_path / name
    shutil.copy(sequence_path, path)
    with h5py.File(path, "r+") as f:
        f[f"events/{column}"][...] = change(f[f"events/{column}"][...])
    return path


def test_info_refuses_a_sequence_that_run_would_refuse(tmp_path, capsys, sequence_path):
    unsorted = _damaged_copy(tmp_path, sequence_path, "unsorted.h5", "t", lambda t: t[::-1])
    err = one_line_error(capsys, "info", str(unsorted))
    assert str(unsorted) in err and "not sorted by t" in err
    wide = _damaged_copy(tmp_path, sequence_path, "wide.h5", "x", lambda x: x + 1000)
    err = one_line_error(capsys, "info", str(wide))
    assert str(wide) in err and "outside 0 <= x < width=64" in err


def test_convert_refuses_an_existing_output_and_an_empty_span(tmp_path, capsys, sequence_path):
    target = tmp_path / "out.csv"
    target.write_text("keep me")
    err = one_line_error(capsys, "convert", str(sequence_path), str(target))
    assert f"{target} exists" in err and "--force" in err and target.read_text() == "keep me"
    assert main(["convert", str(sequence_path), str(target), "--force"]) == 0
    assert target.read_text().startswith("x,y,t,p")
    err = one_line_error(
        capsys, "convert", str(sequence_path), str(tmp_path / "o.csv"), "--t0", "5000", "--t1", "100"
    )
    assert "t0_us = 5000 must be < t1_us = 100" in err and not (tmp_path / "o.csv").exists()


def test_convert_to_an_unwritable_folder_is_one_line(tmp_path, capsys, sequence_path):
    from faults import unwritable_folder

    out = unwritable_folder(tmp_path)
    err = one_line_error(capsys, "convert", str(sequence_path), str(out / "o.csv"))
    assert str(out) in err


def _tracks_error(capsys, tmp_path, dataset_dir, text: str) -> str:
    path = tmp_path / "seq_002_tracks.csv"
    path.write_text(text)
    return one_line_error(
        capsys, "score-tracks", "--dataset", str(dataset_dir), "--tracks", str(path), "--sequence", "seq_002"
    )


def test_an_empty_track_file_names_the_file(tmp_path, capsys, dataset_dir):
    err = _tracks_error(capsys, tmp_path, dataset_dir, "")
    assert "seq_002_tracks.csv: cannot be read as CSV tracks (the file is empty" in err


def test_a_word_in_a_numeric_track_column_is_refused_not_dropped(tmp_path, capsys, dataset_dir):
    text = "track_id,t,x,y,u,v\n0,0.001,5,5,1,1\n0,0.002,hello,5,1,1\n"
    err = _tracks_error(capsys, tmp_path, dataset_dir, text)
    assert "seq_002_tracks.csv: x = 'hello' at line 3 is not a number" in err


def test_a_missing_value_in_a_track_still_drops_its_row(tmp_path):
    from stella_bench.data.track_files import read_tracks

    path = tmp_path / "t.csv"
    path.write_text("track_id,t,x,y,u,v\n0,0.001,5,5,1,1\n0,0.002,,5,1,1\n0,0.003,NaN,5,1,1\n")
    assert read_tracks(path).n_dropped_nan == 2


def test_a_track_within_the_matching_gate_of_the_edge_is_no_alarm():
    # A tracker reports a sample per window centre, extrapolated from its last measurement: on
    # abc-ci (seed 0) pixelwise + kalman put a particle leaving at 520 px/s at x = -2.1 px. A sample
    # within the matching gate (5 px) of the sensor's edge can still match a particle on the
    # sensor, so it is part of the score; only one beyond it points to another sensor size.
    import pandas as pd

    from stella_bench.data.track_files import track_extent_problems

    def tracks(x):
        return pd.DataFrame(
            {"track_id": [0, 0], "t": [0.0, 0.001], "x": x, "y": [5.0, 5.0], "u": 0.0, "v": 0.0}
        )

    assert track_extent_problems(tracks([-2.1, 10.0]), 64, 48, 1.0) == []  # what pixelwise + kalman gives
    assert track_extent_problems(tracks([-5.4, 10.0]), 64, 48, 1.0) == []  # edge -0.5, gate 5
    assert track_extent_problems(tracks([10.0, 68.4]), 64, 48, 1.0) == []
    assert "outside the 64 x 48 px sensor" in track_extent_problems(tracks([-5.6, 10.0]), 64, 48, 1.0)[0]
    assert "outside the 64 x 48 px sensor" in track_extent_problems(tracks([10.0, 68.6]), 64, 48, 1.0)[0]
    assert track_extent_problems(tracks([10.0, 64.6]), 64, 48, 1.0, margin_px=1.0) != []  # a tighter gate


@pytest.mark.parametrize(
    ("content", "says"), [(b"", "is empty"), (b"hello\n", "has no EVT version in its header")]
)
def test_an_empty_or_text_raw_file_says_what_it_lacks_and_the_option(tmp_path, capsys, content, says):
    path = tmp_path / "x.raw"
    path.write_bytes(content)
    err = one_line_error(capsys, "info", str(path))
    assert says in err and "--from evt3" in err and "None" not in err


def test_an_output_format_that_cannot_be_told_names_the_option(tmp_path, capsys, sequence_path):
    err = one_line_error(capsys, "convert", str(sequence_path), str(tmp_path / "out.xyz"))
    assert "name it with --to" in err


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs Linux's /dev/full")
def test_a_full_standard_output_is_named(tmp_path):
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-m", "stella_bench", "list"], stdout=full, stderr=subprocess.PIPE, text=True
        )
    assert proc.returncode == 2
    assert proc.stderr == "stella-bench: error: cannot write to standard output: No space left on device\n"
