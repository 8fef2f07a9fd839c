"""Nothing stale is reused: failed cells run again, damaged stored results run again, a sequence
file that no longer matches its manifest is refused, a fault of the data makes `run` exit non-zero
naming the file, and a full disk stops the run with the path."""

from __future__ import annotations

import contextlib
import os
import shutil
import warnings

import h5py
import pytest
from faults import run_cli_with_file_limit

from stella_bench import open_dataset, sequence_entry
from stella_bench.cli import main
from stella_bench.data.dataset import Manifest, read_manifest, write_manifest
from stella_bench.errors import DataFileError
from stella_bench.grid.results import StoreRebuiltWarning, read_json
from stella_bench.grid.runner import StoredResultWarning, plan_grid, resolve_names, run_grid


def specs(kind, names):
    return resolve_names(kind, names, {})


def plan(dataset, out, tracker="kalman", **kw):
    return plan_grid(
        dataset, out, specs("detector", ["dbscan"]), specs("tracker", [tracker]), split="test", **kw
    )


@pytest.mark.slow
def test_a_failed_cell_runs_again_unless_kept(tiny_dataset, tmp_path, monkeypatch):
    flag = tmp_path / "fault"
    flag.write_text("")
    monkeypatch.setenv("STELLA_TEST_FLAKY", str(flag))
    out = tmp_path / "r"
    assert run_grid(plan(tiny_dataset, out, "grid_plugins:FlakyTracker"), workers=1, progress=False) == {
        "failed": 1
    }
    kept = plan(tiny_dataset, out, "grid_plugins:FlakyTracker", keep_failed=True)
    assert (len(kept.cells), kept.n_cached_cells) == (0, 1)
    flag.unlink()  # the fault is fixed
    again = plan(tiny_dataset, out, "grid_plugins:FlakyTracker")
    assert (len(again.cells), again.n_cached_cells, len(again.detections)) == (1, 0, 0)
    assert run_grid(again, workers=1, progress=False) == {"ok": 1}


@pytest.mark.slow
def test_a_damaged_stored_cell_runs_again_with_a_warning(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    run_grid(plan(tiny_dataset, out), workers=1, progress=False)
    (cell,) = out.glob("cells/*/*/")
    before = read_json(cell / "metrics.json")
    for damage in ("metrics.json", "scores.npz", "tracks.npz", "cell.json"):
        path = cell / damage
        intact = path.read_bytes()
        path.write_bytes(intact[: len(intact) // 2])
        with pytest.warns(StoredResultWarning, match=f"{damage}"):
            again = plan(tiny_dataset, out)
        assert (len(again.cells), again.n_cached_cells) == (1, 0), damage
        path.write_bytes(intact)  # a new time, the same bytes: hashed, and it stands again
        assert plan(tiny_dataset, out).n_cached_cells == 1, damage
    (cell / "scores.npz").write_bytes(b"garbage")
    with pytest.warns(StoredResultWarning):
        again = plan(tiny_dataset, out)
    assert run_grid(again, workers=1, progress=False) == {"ok": 1}
    assert read_json(cell / "metrics.json") == before
    assert plan(tiny_dataset, out).n_cached_cells == 1  # and the new one stands


def test_same_size_damage_with_the_old_time_is_found_by_verify(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    run_grid(plan(tiny_dataset, out), workers=1, progress=False)
    (scores,) = out.glob("cells/*/*/scores.npz")
    stat = scores.stat()
    data = bytearray(scores.read_bytes())
    data[len(data) // 2] ^= 0xFF
    scores.write_bytes(bytes(data))
    os.utime(scores, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert plan(tiny_dataset, out).n_cached_cells == 1  # size and time unchanged: not hashed
    with pytest.warns(StoredResultWarning, match="scores.npz does not match its sha256"):
        assert plan(tiny_dataset, out, verify=True).n_cached_cells == 0


@pytest.mark.slow
def test_a_damaged_stored_detection_runs_again(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    run_grid(plan(tiny_dataset, out), workers=1, progress=False)
    (clusters,) = out.glob("detections/*/*/clusters.npz")
    clusters.write_bytes(b"garbage")
    shutil.rmtree(next(out.glob("cells/*/*/")))  # the cell must be made, so the detection is looked at
    with pytest.warns(StoredResultWarning, match="clusters.npz does not match its sha256"):
        again = plan(tiny_dataset, out)
    assert len(again.detections) == 1
    assert run_grid(again, workers=1, progress=False) == {"ok": 1}


def _copy(dataset, tmp_path):
    copy = tmp_path / "ds"
    shutil.copytree(dataset, copy)
    return copy


@pytest.mark.slow
def test_a_sequence_that_no_longer_matches_its_manifest_is_refused(tiny_dataset, tmp_path, capsys):
    ds = _copy(tiny_dataset, tmp_path)
    out = tmp_path / "r"
    run_grid(plan(ds, out), workers=1, progress=False)
    seq = ds / open_dataset(ds).sequences("test")[0].file
    data = bytearray(seq.read_bytes())
    stat = seq.stat()
    data[len(data) // 2] ^= 0xFF  # same size
    seq.write_bytes(bytes(data))
    with pytest.raises(DataFileError, match="does not match its sha256 in the manifest"):
        plan(ds, out)
    # The same damage with the old time stamp passes the cheap check, not --verify.
    os.utime(seq, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert plan(ds, out).n_cached_cells == 1
    assert (
        main(["run", str(ds), "--out", str(out), "--detectors", "dbscan", "--trackers", "kalman", "--verify"])
        == 2
    )
    err = capsys.readouterr().err
    assert f"{seq}: does not match its sha256" in err and err.count("\n") == 1


def _invalid_but_listed(dataset, tmp_path):
    """A copy of ``dataset`` whose test sequence holds x beyond the sensor, with a manifest that
    lists the damaged file's sha256 (as if it had been generated so)."""
    ds = _copy(dataset, tmp_path)
    manifest = read_manifest(ds)
    test = next(e for e in manifest.sequences if e.split == "test")
    with h5py.File(ds / test.file, "r+") as f:
        saved = f["events/x"][...]
        f["events/x"][...] = saved + 1000
    entries = [sequence_entry(ds, e.file, e.split) if e is test else e for e in manifest.sequences]
    write_manifest(ds, Manifest(**{**manifest.__dict__, "sequences": entries}))
    return ds, ds / test.file, saved


@pytest.mark.slow
def test_a_fault_of_the_data_makes_run_exit_2_naming_the_file(tiny_dataset, tmp_path, capsys):
    ds, seq, saved = _invalid_but_listed(tiny_dataset, tmp_path)
    out = tmp_path / "r"
    argv = ["run", str(ds), "--out", str(out), "--detectors", "dbscan", "--trackers", "kalman,spline"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "cells: 2 failed" in captured.out
    errors = [line for line in captured.err.splitlines() if line.startswith("stella-bench: error:")]
    assert len(errors) == 1  # one line for the one file, though two cells failed on it
    assert f"{seq}: invalid events: events.x:" in errors[0] and "outside 0 <= x < width=96" in errors[0]
    # `score` runs the same grid, and refuses to compare on it.
    score = ["score", str(ds), "--detector", "dbscan", "--tracker", "kalman", "--out", str(tmp_path / "s")]
    assert main([*score, "--n-boot", "10"]) == 2
    assert f"{seq}: invalid events" in capsys.readouterr().err
    # Repaired (and its manifest with it), the failed cells run again rather than being reused.
    with h5py.File(seq, "r+") as f:
        f["events/x"][...] = saved
    manifest = read_manifest(ds)
    entries = [sequence_entry(ds, e.file, e.split) for e in manifest.sequences]
    write_manifest(ds, Manifest(**{**manifest.__dict__, "sequences": entries}))
    shutil.rmtree(out)  # a new manifest is a new data set: its results go to a new folder
    assert main(argv) == 0
    assert "cells: 2 ok" in capsys.readouterr().out


@pytest.mark.slow
def test_a_full_disk_during_run_stops_it_naming_the_path(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    proc = run_cli_with_file_limit(
        20_000, "run", str(tiny_dataset), "--out", str(out), "--detectors", "dbscan", "--trackers", "kalman"
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert (
        last.startswith("stella-bench: error: ")
        and str(out) in last
        and "cannot write: File too large" in last
    )
    assert not list(out.glob("*/*/.*.part"))


@contextlib.contextmanager
def _shown(category):
    """``category`` shown (as the CLI prints warnings), not raised as the test suite's filter does."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", category)
        yield


@pytest.mark.slow
@pytest.mark.parametrize("damage", [b"{not json", b"", b"\x00\xff" * 40])
def test_a_damaged_store_json_is_rebuilt_from_the_cells(tiny_dataset, tmp_path, capsys, damage):
    # Every cell records the data set it belongs to, so a damaged store.json costs nothing: run
    # and leaderboard rebuild it from them (with a warning) and reuse every cell.
    out = tmp_path / "r"
    argv = ["run", str(tiny_dataset), "--out", str(out), "--detectors", "dbscan", "--trackers", "kalman"]
    assert main([*argv, "--pipelines", "none"]) == 0
    good = (out / "store.json").read_bytes()
    (out / "store.json").write_bytes(damage)
    capsys.readouterr()
    with _shown(StoreRebuiltWarning):  # the CLI prints it as a warning line
        assert main(["leaderboard", str(out), "--out", str(tmp_path / "b"), "--n-boot", "10"]) == 0
        assert "store.json" in capsys.readouterr().err
        assert main([*argv, "--pipelines", "none"]) == 0
    captured = capsys.readouterr()
    assert "0 to run" in captured.err and "; rebuilt from its cells" in captured.err
    assert (out / "store.json").read_bytes() == good


@pytest.mark.slow
def test_a_damaged_store_json_of_another_data_set_is_still_refused(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", str(tiny_dataset), "--out", str(out), "--detectors", "dbscan", "--trackers", "kalman"]
    assert main([*argv, "--pipelines", "none"]) == 0
    for cell in out.glob("cells/*/*/cell.json"):  # cells of another data set
        record = read_json(cell)
        record["dataset"]["manifest_sha256"] = "0" * 64
        cell.write_text(__import__("json").dumps(record))
    (out / "store.json").write_text("{oops")
    with _shown(StoreRebuiltWarning):
        assert main([*argv, "--pipelines", "none"]) == 2
    assert "holds results of data set" in capsys.readouterr().err
    for cell in out.glob("cells/*/*/cell.json"):
        cell.write_text("{}")  # and where no cell names one, the message says what to do
    assert main([*argv, "--pipelines", "none"]) == 2
    assert "no cell names its data set: remove" in capsys.readouterr().err
