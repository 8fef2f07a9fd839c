"""Results from outside as leaderboard rows: `stella-bench submit` scores one tracks file per
sequence (our CSV, STELLA's GUI npz, a trackpy CSV) into a results folder, and `leaderboard` and
`score --baseline NAME` treat them like any pair."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from stella_bench.cli import main
from stella_bench.data.dataset import open_dataset
from stella_bench.data.track_files import write_tracks
from stella_bench.grid.results import read_json


def truth_of(dataset, name):
    with dataset.open(name) as seq:
        return seq.ground_truth()


@pytest.fixture
def perfect(tiny_dataset, tmp_path):
    """The ground truth itself as a submission: one CSV per sequence."""
    folder = tmp_path / "perfect"
    folder.mkdir()
    dataset = open_dataset(tiny_dataset)
    for entry in dataset.sequences():
        gt = truth_of(dataset, entry.name)
        write_tracks(folder / f"{entry.name}.csv", gt[["track_id", "t", "x", "y", "u", "v"]])
    return folder


def test_a_submission_is_a_leaderboard_row_that_scores_the_truth_perfectly(
    tiny_dataset, perfect, tmp_path, capsys
):
    results, board = tmp_path / "r", tmp_path / "board"
    submit = ["submit", str(tiny_dataset), "--tracks", str(perfect), "--name", "truth", "--out", str(results)]
    assert main([*submit, "--split", "all"]) == 0
    assert "scored 3 sequences of split all as the submission truth" in capsys.readouterr().out
    assert main(["leaderboard", str(results), "--out", str(board), "--split", "all"]) == 0
    table = pd.read_csv(board / "leaderboard.csv", keep_default_na=False)
    (row,) = table[table["method"] == "truth"].to_dict("records")
    # A submission is a method of its own kind: no stage column holds a stand-in for it.
    assert (row["kind"], row["detector"], row["tracker"], row["filters"]) == ("submission", "", "", "")
    # The ground truth's own positions: zero error, every visible instant covered, one track each.
    assert row["n_ok"] == 3 and row["medae_xy"] == 0.0 and row["medae_u"] == 0.0
    assert row["t_covered"] == 1.0 and row["medae_xy_lo"] == row["medae_xy_hi"] == 0.0
    (cell,) = [read_json(p) for p in results.glob("cells/seq_000/truth-*/cell.json")]
    assert cell["method"]["kind"] == "submission" and cell["submission"]["source"]["file"] == "seq_000.csv"


@pytest.mark.slow
def test_score_takes_a_submission_as_its_baseline(tiny_dataset, perfect, tmp_path, capsys):
    results = tmp_path / "r"
    assert (
        main(
            [
                "submit",
                str(tiny_dataset),
                "--tracks",
                str(perfect),
                "--name",
                "truth",
                "--out",
                str(results),
                "--split",
                "all",
            ]
        )
        == 0
    )
    capsys.readouterr()
    score = ["score", str(tiny_dataset), "--out", str(results), "--split", "all", "--workers", "1"]
    assert main([*score, "--detector", "dbscan", "--tracker", "kalman", "--baseline", "truth", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["baseline"]["method"] == "truth" and report["baseline"]["kind"] == "submission"
    assert report["n_sequences"] == 3
    assert report["baseline"]["metrics"]["medae_xy"]["value"] == 0.0
    assert report["new"]["metrics"]["medae_xy"]["value"] > 0.0  # dbscan/kalman, worse than the truth
    assert "medae_xy" in report["worse"]


def test_stella_npz_and_trackpy_csv_exports_are_read_with_their_units(tiny_dataset, tmp_path, capsys):
    dataset = open_dataset(tiny_dataset)
    (entry,) = dataset.sequences("test")
    gt = truth_of(dataset, entry.name)
    for fmt in ("stella-npz", "trackpy-csv"):
        folder = tmp_path / fmt
        folder.mkdir()
        if fmt == "stella-npz":  # the GUI's export: 1-based pixels, t in us, velocities in px/us
            np.savez(
                folder / f"{entry.name}.npz",
                t=gt["t"].to_numpy() * 1e6,
                x=gt["x"].to_numpy() + 1.0,
                y=gt["y"].to_numpy() + 1.0,
                u=gt["u"].to_numpy() * 1e-6,
                v=gt["v"].to_numpy() * 1e-6,
                trackID=gt["track_id"].to_numpy(),
            )
            extra = []
        else:  # trackpy: frame numbers at the ground-truth rate, particle ids
            rate = 1.0 / np.diff(np.unique(gt["t"]))[0]
            frames = pd.DataFrame(
                {
                    "frame": np.rint(gt["t"] * rate).astype(int),
                    "particle": gt["track_id"],
                    "x": gt["x"],
                    "y": gt["y"],
                }
            )
            frames.to_csv(folder / f"{entry.name}.csv", index=False)
            extra = ["--fps", str(rate)]
        out = tmp_path / f"r-{fmt}"
        argv = ["submit", str(tiny_dataset), "--tracks", str(folder), "--name", fmt, "--out", str(out)]
        assert main([*argv, "--format", fmt, *extra]) == 0
        (cell,) = [read_json(p) for p in out.glob("cells/*/*/cell.json")]
        assert cell["metrics"]["medae_xy"] == pytest.approx(0.0, abs=1e-9), fmt  # units converted
        assert cell["metrics"]["t_covered"] == pytest.approx(1.0), fmt
    capsys.readouterr()


def test_a_missing_or_bad_file_is_one_line_and_writes_nothing(tiny_dataset, perfect, tmp_path, capsys):
    out = tmp_path / "r"
    (perfect / "seq_001.csv").unlink()
    argv = ["submit", str(tiny_dataset), "--tracks", str(perfect), "--name", "truth", "--out", str(out)]
    assert main([*argv, "--split", "all"]) == 2
    err = capsys.readouterr().err
    assert "no tracks file for 1 of 3 sequences (seq_001)" in err and err.count("\n") == 1
    (perfect / "seq_001.csv").write_text("track_id,t,x,y\n0,0.0,zero,1\n")
    assert main([*argv, "--split", "all"]) == 2
    assert "seq_001.csv" in capsys.readouterr().err
    assert not out.exists()  # nothing scored, nothing stored
    assert main([*argv[:-2], "--name", "a/b"]) == 2
    assert "--name must be a non-empty label without '/'" in capsys.readouterr().err


def test_a_sequence_file_changed_since_the_manifest_is_refused(tiny_dataset, perfect, tmp_path, capsys):
    import shutil

    import h5py

    data = tmp_path / "data"
    shutil.copytree(tiny_dataset, data)  # the shared data set stays as it is
    with h5py.File(data / "seq_002.h5", "r+") as f:
        f.attrs["note"] = "edited after the manifest"
    argv = ["submit", str(data), "--tracks", str(perfect), "--name", "truth", "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    assert "seq_002.h5: does not match its sha256 in the manifest" in capsys.readouterr().err
    assert not list((tmp_path / "r").glob("cells/*/*"))


def test_positions_outside_the_sensor_warn_as_score_tracks_does(tiny_dataset, perfect, tmp_path, capsys):
    # Positions in micrometres (x 4.86 um a pixel) reach far beyond the sensor: the submission is
    # scored (a user may mean it) but each such file is named in a warning.
    path = perfect / "seq_001.csv"
    table = pd.read_csv(path)
    table.assign(x=table["x"] * 4.86, y=table["y"] * 4.86).to_csv(path, index=False)
    argv = [
        "submit",
        str(tiny_dataset),
        "--tracks",
        str(perfect),
        "--name",
        "um",
        "--out",
        str(tmp_path / "r"),
    ]
    assert main([*argv, "--split", "all"]) == 0
    err = capsys.readouterr().err
    assert err.count("warning") == 1 and "seq_001.csv: tracks reach x" in err and "another sensor size" in err


def test_times_in_microseconds_are_refused_before_scoring(tiny_dataset, perfect, tmp_path, capsys):
    path = perfect / "seq_002.csv"
    table = pd.read_csv(path)
    table.assign(t=table["t"] * 1e6).to_csv(path, index=False)
    out = tmp_path / "r"
    argv = ["submit", str(tiny_dataset), "--tracks", str(perfect), "--name", "us", "--out", str(out)]
    assert main([*argv, "--split", "all"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "seq_002.csv" in err and "microseconds" in err
    assert not out.exists()


@pytest.mark.slow
def test_a_submission_is_filtered_before_it_is_scored(tiny_dataset, perfect, tmp_path, capsys):
    # The truth, plus a two-sample track: track-quality (3 samples and 5 ms at least) removes it and
    # the truth's own short tracks (particles that cross the view's edge), nothing else.
    stained = tmp_path / "stained"
    stained.mkdir()
    n_rows = {}
    for path in sorted(perfect.glob("*.csv")):
        tracks = pd.read_csv(path)
        # What the filter's rule keeps of the truth: the tracks of 3 samples and 5 ms at least.
        by_track = tracks.groupby("track_id")["t"]
        kept = (by_track.transform("size") >= 3) & (
            by_track.transform("max") - by_track.transform("min") >= 0.005
        )
        n_rows[path.stem] = int(kept.sum())
        stub = tracks.iloc[:2].assign(track_id=tracks["track_id"].max() + 1, x=tracks["x"].iloc[:2] + 7.0)
        write_tracks(stained / path.name, pd.concat([tracks, stub], ignore_index=True))
    results, board = tmp_path / "r", tmp_path / "board"
    submit = [
        "submit",
        str(tiny_dataset),
        "--tracks",
        str(stained),
        "--name",
        "stained",
        "--out",
        str(results),
    ]
    assert main([*submit, "--split", "all", "--filters", "track-quality"]) == 0
    assert "as the submission stained+track-quality into" in capsys.readouterr().out
    cells = {
        p.parent.parent.name: read_json(p) for p in results.glob("cells/*/stained+track-quality-*/cell.json")
    }
    assert {s: c["n_track_rows"] for s, c in cells.items()} == n_rows
    assert cells["seq_000"]["filters"][0]["name"] == "track-quality"
    assert main(["leaderboard", str(results), "--out", str(board), "--split", "all"]) == 0
    table = pd.read_csv(board / "leaderboard.csv", keep_default_na=False)
    (row,) = table[table["method"] == "stained+track-quality"].to_dict("records")
    assert (row["kind"], row["detector"], row["filters"]) == ("submission", "", "track-quality")
    assert row["medae_xy"] == 0.0 and row["medae_u"] == 0.0
    # As a baseline, by its label.
    score = ["score", str(tiny_dataset), "--out", str(results), "--split", "all", "--workers", "1"]
    capsys.readouterr()
    argv = [*score, "--detector", "dbscan", "--tracker", "kalman", "--baseline", "stained+track-quality"]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["baseline"]["kind"] == "submission"
    # A parameter of anything but a filter means nothing to a submission.
    assert main([*submit, "--set", "tracker.kalman.beta=1"]) == 2
    assert "a submission runs only filters" in capsys.readouterr().err
