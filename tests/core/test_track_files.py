import numpy as np
import pandas as pd
import pytest
from builders import linear_track, tracks

from stella_bench import DataFileError
from stella_bench.data.track_files import read_tracks, track_extent_problems, write_tracks


@pytest.fixture
def table():
    return tracks(linear_track(0, 5, u=123.456789, v=-0.1), linear_track(3, 4, x0=1 / 3, y0=2 / 7, u=1e-9))


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".h5"])
def test_own_formats_round_trip_exactly(tmp_path, table, suffix):
    path = write_tracks(tmp_path / f"tracks{suffix}", table)
    loaded = read_tracks(path)
    assert loaded.format == suffix[1:] and loaded.n_dropped_nan == 0
    pd.testing.assert_frame_equal(loaded.tracks, table, check_exact=True)


def test_a_cells_own_tracks_npz_is_read_as_it_was_written(tmp_path, table):
    # A cell's tracks.npz (s, 0-based px, px/s) was read as the STELLA GUI's npz (us, 1-based,
    # px/us): times 1e6 too small, positions 1 px off.
    from stella_bench.data._npz import write_table_npz

    write_table_npz(tmp_path / "tracks.npz", table)
    loaded = read_tracks(tmp_path / "tracks.npz")
    assert loaded.format == "npz"
    pd.testing.assert_frame_equal(loaded.tracks, table, check_exact=True)


def test_extra_columns_are_kept_after_the_declared_ones(tmp_path, table):
    path = write_tracks(tmp_path / "t.csv", table.assign(score=np.arange(len(table), dtype=float)))
    assert list(read_tracks(path).tracks.columns) == ["track_id", "t", "x", "y", "u", "v", "score"]


def test_stella_npz_is_converted_to_our_units(tmp_path):
    path = tmp_path / "rec_tracks.npz"
    np.savez(
        path,
        t=np.array([1000.0, 2000.0, 3000.0]),
        x=np.array([1.0, 2.0, np.nan]),
        y=np.array([11.0, 11.0, 11.0]),
        u=np.array([0.001, 0.001, 0.0]),
        v=np.array([0.0, -0.002, 0.0]),
        trackid=np.array([4, 4, 4]),
    )
    loaded = read_tracks(path)
    assert loaded.format == "stella-npz"
    assert loaded.n_dropped_nan == 1  # the NaN position marks a rejected point
    df = loaded.tracks
    assert df["t"].tolist() == pytest.approx([0.001, 0.002])  # us -> s
    assert df["x"].tolist() == [0.0, 1.0] and df["y"].tolist() == [10.0, 10.0]  # 1-based -> 0-based
    assert df["u"].tolist() == pytest.approx([1000.0, 1000.0]) and df["v"].tolist() == pytest.approx(
        [0.0, -2000.0]
    )
    assert df["track_id"].dtype == np.int64


def test_trackpy_csv_needs_fps_and_gets_finite_difference_velocities(tmp_path):
    frames = np.arange(5)
    raw = pd.DataFrame(
        {
            "frame": np.concatenate([frames, [2]]),
            "x": np.concatenate([2.0 * frames**2, [7.0]]),
            "y": np.concatenate([np.full(5, 3.0), [1.0]]),
            "particle": [1, 1, 1, 1, 1, 9],
        }
    )
    path = tmp_path / "linked.csv"
    raw.to_csv(path)  # with the index column, as DataFrame.to_csv writes by default
    with pytest.raises(ValueError, match=r"need fps"):
        read_tracks(path)
    df = read_tracks(path, fps=100.0).tracks
    one = df[df["track_id"] == 1]
    assert one["t"].tolist() == pytest.approx(frames / 100.0)
    # x = 2 f^2 px at t = f / 100 s: central differences (x[f+1] - x[f-1]) / 0.02 s inside,
    # one-sided at the ends.
    x = 2.0 * frames**2
    expected = [(x[1] - x[0]) / 0.01, *((x[2:] - x[:-2]) / 0.02), (x[4] - x[3]) / 0.01]
    assert one["u"].tolist() == pytest.approx(expected)
    assert df.loc[df["track_id"] == 9, "u"].tolist() == [0.0]  # a single sample has no velocity


def test_missing_columns_and_duplicates_are_named(tmp_path, table):
    path = tmp_path / "t.csv"
    table.drop(columns=["v"]).to_csv(path, index=False)
    with pytest.raises(DataFileError, match=r"csv tracks lack column\(s\) \['v'\]"):
        read_tracks(path)
    tracks(table, table).to_csv(path, index=False)
    with pytest.raises(DataFileError, match=r"repeat an earlier \(track_id, t\) pair"):
        read_tracks(path)


def test_bad_paths_and_formats(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_tracks(tmp_path / "absent.csv")
    (tmp_path / "t.txt").write_text("x")
    with pytest.raises(DataFileError, match="cannot tell the track format"):
        read_tracks(tmp_path / "t.txt")
    with pytest.raises(ValueError, match="format must be one of"):
        read_tracks(tmp_path / "t.txt", format="xml")
    (tmp_path / "bad.h5").write_text("not hdf5")
    with pytest.raises(DataFileError, match=r"cannot be read as h5 tracks"):
        read_tracks(tmp_path / "bad.h5")


def test_extent_problems():
    df = linear_track(0, 3, x0=10, y0=10)
    assert track_extent_problems(df, 64, 48, 1.0) == []
    assert "64 x 48 px sensor" in track_extent_problems(df.assign(x=[10.0, 70.0, 10.0]), 64, 48, 1.0)[0]
    assert "outside the sequence's 0 .. 0.001 s" in track_extent_problems(df, 64, 48, 0.001)[0]
