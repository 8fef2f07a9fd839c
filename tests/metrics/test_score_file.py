import json

import numpy as np
import pytest
from builders import ATTRS, as_truth, linear_track, make_events, tracks
from stella_bench.metrics import METRICS
from stella_bench.metrics.score_file import score_tracks_file

from stella_bench import Manifest, sequence_entry, write_manifest, write_sequence
from stella_bench.cli import main
from stella_bench.data.track_files import TrackExtentWarning, write_tracks


@pytest.fixture
def scored_dataset(tmp_path):
    """Two sequences whose ground truth is two particles at 100 px/s for 50 ms."""
    directory = tmp_path / "ds"
    gt = as_truth(tracks(linear_track(0, 50, x0=10, y0=10, u=100), linear_track(1, 50, x0=10, y0=30, u=100)))
    entries = []
    for name in ("seq_a", "seq_b"):
        write_sequence(directory / f"{name}.h5", make_events(), gt, {**ATTRS, "split": "test"})
        entries.append(sequence_entry(directory, f"{name}.h5", "test"))
    write_manifest(
        directory, Manifest(name="two", generator="hand", generator_version="0", sequences=entries)
    )
    return directory, gt


def test_score_tracks_json_keys_are_the_metric_names(scored_dataset, tmp_path, capsys):
    directory, gt = scored_dataset
    pred = write_tracks(
        tmp_path / "seq_b_tracks.csv", gt[["track_id", "t", "x", "y", "u", "v"]].assign(x=gt["x"] + 0.3)
    )
    status = main(["score-tracks", "--dataset", str(directory), "--tracks", str(pred), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    assert set(METRICS) <= set(out)
    assert out["sequence"] == "seq_b"  # found from the file name
    assert (
        out["medae_xy"] == pytest.approx(0.3) and out["t_covered"] == 1.0 and out["n_dropped_outliers"] == 0
    )
    assert out["skew_xy"] is None  # NaN is written as null: the output stays valid JSON


def test_score_tracks_table(scored_dataset, tmp_path, capsys):
    directory, gt = scored_dataset
    pred = write_tracks(tmp_path / "p.h5", gt[["track_id", "t", "x", "y", "u", "v"]])
    status = main(["score-tracks", "--dataset", str(directory), "--tracks", str(pred), "--sequence", "seq_a"])
    out = capsys.readouterr().out
    assert status == 0 and "hota" in out and "isbi_alpha" in out and "medae_xy" in out


def test_ambiguous_sequence_is_a_one_line_error(scored_dataset, tmp_path, capsys):
    directory, gt = scored_dataset
    pred = write_tracks(tmp_path / "p.csv", gt[["track_id", "t", "x", "y", "u", "v"]])
    status = main(["score-tracks", "--dataset", str(directory), "--tracks", str(pred)])
    err = capsys.readouterr().err
    assert status == 2 and "choose one with --sequence (seq_a, seq_b)" in err and err.count("\n") == 1


def test_missing_tracks_file_exits_2(scored_dataset, tmp_path, capsys):
    directory, _ = scored_dataset
    assert main(["score-tracks", "--dataset", str(directory), "--tracks", str(tmp_path / "nope.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_tracks_for_another_sensor_warn(scored_dataset, tmp_path, capsys):
    directory, gt = scored_dataset
    far = gt[["track_id", "t", "x", "y", "u", "v"]].assign(x=gt["x"] + 1000)
    path = write_tracks(tmp_path / "seq_a_far.csv", far)
    with pytest.warns(TrackExtentWarning, match="another sensor size"):
        result = score_tracks_file(directory, path)
    assert result["t_covered"] == 0.0
    assert main(["score-tracks", "--dataset", str(directory), "--tracks", str(path)]) == 0
    assert "stella-bench: warning: tracks reach x" in capsys.readouterr().err


def test_nan_rows_are_dropped_and_counted(scored_dataset, tmp_path):
    directory, gt = scored_dataset
    pred = gt[["track_id", "t", "x", "y", "u", "v"]].copy()
    pred.loc[[3, 7], "x"] = np.nan
    path = tmp_path / "seq_a_nan.csv"
    pred.to_csv(path, index=False)
    result = score_tracks_file(directory, path)
    assert result["n_dropped_nan_rows"] == 2
    assert result["t_covered"] == 1.0  # the two holes are interpolated over


def test_invalid_gate_on_the_command_line_exits_2(scored_dataset, tmp_path, capsys):
    directory, gt = scored_dataset
    pred = write_tracks(tmp_path / "seq_a_t.csv", gt[["track_id", "t", "x", "y", "u", "v"]])
    assert main(["score-tracks", "--dataset", str(directory), "--tracks", str(pred), "--gate-px", "-1"]) == 2
    assert "gate_px must be > 0; got -1.0" in capsys.readouterr().err


@pytest.mark.parametrize(("scale", "unit"), [(1e6, "microseconds"), (1e3, "milliseconds")])
def test_tracks_timed_in_another_unit_are_refused_naming_it(scored_dataset, tmp_path, capsys, scale, unit):
    # The truth's 50 ms in microseconds span 0 .. 49000: resampled at 1 ms that is 49 M instants
    # per track. It is refused before any resampling, naming the likely unit, in one line.
    directory, gt = scored_dataset
    pred = gt[["track_id", "t", "x", "y", "u", "v"]].assign(t=gt["t"] * scale)
    path = write_tracks(tmp_path / "seq_a_us.csv", pred)
    with pytest.raises(ValueError, match=f"seq_a_us.csv: .*{unit}"):
        score_tracks_file(directory, path)
    assert main(["score-tracks", "--dataset", str(directory), "--tracks", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and unit in err and "seconds" in err
