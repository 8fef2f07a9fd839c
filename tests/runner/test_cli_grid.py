"""The grid commands end to end: run, leaderboard, score, bad input, a run killed with SIGKILL, and
the Dask executor against the local pool."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stella_bench._version import __version__
from stella_bench.cli import main
from stella_bench.grid.results import read_json
from stella_bench.reports.leaderboard import compare_deterministic

pytestmark = pytest.mark.slow
GRID = ["--detectors", "dbscan,pixelwise", "--trackers", "kalman,kalman-corr", "--split", "all"]
TESTS = Path(__file__).resolve().parents[1]


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(TESTS)}
    return subprocess.run(
        [sys.executable, "-m", "stella_bench", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def metrics_by_cell(out: Path) -> dict[str, dict]:
    return {str(p.parent.relative_to(out)): read_json(p) for p in sorted(out.glob("cells/*/*/metrics.json"))}


def test_run_then_leaderboard_then_check(tiny_dataset, tmp_path, capsys):
    out, board = tmp_path / "r", tmp_path / "lb"
    assert main(["run", str(tiny_dataset), "--out", str(out), "--workers", "2", *GRID]) == 0
    assert "cells: 12 ok" in capsys.readouterr().out
    assert main(["leaderboard", str(out), "--out", str(board), "--split", "all", "--n-boot", "50"]) == 0
    printed = capsys.readouterr().out
    # The title names the data set and the generator (and version) that made it.
    title = f"# stella-bench leaderboard: abc-ci (stella-bench.abc {__version__}), split all"
    assert printed.startswith(title) and "html:" in printed
    committed = tmp_path / "committed.csv"
    committed.write_text((board / "leaderboard.csv").read_text())
    args = ["leaderboard", str(out), "--out", str(board), "--split", "all", "--n-boot", "50", "--check"]
    assert main([*args, str(committed)]) == 0
    assert "timings were measured on" not in capsys.readouterr().err  # no committed.json
    # A committed board made on another machine: the check says so beside its verdict.
    elsewhere = {"cpu": "Elsewhere", "vector_isa": "avx512", "cores": 64}
    other = {"machines": [{"machine": elsewhere, "cells": 12}]}
    committed.with_suffix(".json").write_text(json.dumps(other))
    assert main([*args, str(committed)]) == 0
    err = capsys.readouterr().err
    assert "the committed leaderboard's timings were measured on Elsewhere, avx512, 64 cores, these on" in err
    table = pd.read_csv(committed)
    table.loc[0, "medae_xy"] *= 1.01
    table.to_csv(committed, index=False)
    assert main([*args, str(committed)]) == 1
    assert "medae_xy" in capsys.readouterr().err


def test_score_prints_both_pairs_and_fails_only_when_worse_beyond_the_intervals(
    tiny_dataset, tmp_path, capsys
):
    base = ["score", str(tiny_dataset), "--out", str(tmp_path / "r"), "--split", "all", "--workers", "2"]
    corrected = ["--detector", "dbscan", "--tracker", "kalman-corr", "--baseline", "dbscan+kalman"]
    assert main([*base, *corrected, "--fail-if-worse", "medae_xy"]) == 0
    printed = capsys.readouterr().out
    assert "new: dbscan+kalman-corr; baseline: dbscan+kalman (given)" in printed
    assert "medae_xy" in printed and "apart" in printed
    # The corrected position is better beyond the intervals, and says so; each metric its direction.
    (row,) = [line for line in printed.splitlines() if line.startswith("medae_xy ")]
    assert row.split()[1] == "lower" and row.endswith("apart  BETTER")
    # The disc's ring scores are undefined on abc data: shown only with --verbose.
    assert "disc_speed_ratio" not in printed and "--verbose shows them" in printed
    assert main([*base, *corrected, "--verbose"]) == 0
    assert "disc_speed_ratio" in capsys.readouterr().out
    # The uncorrected Kalman leads the spot by its ON-event lead: worse beyond the intervals.
    # The older DETECTOR/TRACKER form still names a pair.
    plain = ["--detector", "dbscan", "--tracker", "kalman", "--baseline", "dbscan/kalman-corr"]
    assert main([*base, *plain, "--fail-if-worse", "medae_xy"]) == 1
    assert "worse than the baseline beyond the intervals: medae_xy" in capsys.readouterr().err
    # Without --baseline, the best registered pair stored is the baseline.
    assert main([*base, "--detector", "dbscan", "--tracker", "kalman"]) == 0
    assert "the best registered pair by hota" in capsys.readouterr().out
    # --json for CI: both pairs, every metric with its interval, and the verdict.
    assert main([*base, *plain, "--fail-if-worse", "medae_xy", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["failed"] == ["medae_xy"] and report["n_sequences"] == 3
    assert report["baseline"]["method"] == "dbscan+kalman-corr" and report["baseline"]["kind"] == "chain"
    assert report["baseline"]["reason"] == "given" and report["new"]["method"] == "dbscan+kalman"
    lo, hi = report["new"]["metrics"]["medae_xy"]["interval"]
    assert lo <= report["new"]["metrics"]["medae_xy"]["value"] <= hi


def test_score_on_too_few_sequences_says_so_and_will_not_judge(tiny_dataset, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("stella_bench.reports.compare.COMMITTED_BOARDS", tmp_path / "no-boards")
    out = tmp_path / "r"
    one = ["score", str(tiny_dataset), "--out", str(out), "--split", "test", "--detector", "dbscan"]
    # One test sequence: every interval is a point, so --fail-if-worse refuses before any work.
    assert main([*one, "--tracker", "kalman-corr", "--fail-if-worse", "medae_xy"]) == 2
    err = capsys.readouterr().err
    assert "--fail-if-worse cannot judge: split 'test' of" in err and "holds 1 sequence," in err
    assert "pass --split all or generate more sequences" in err and err.count("\n") == 1
    assert not out.exists()
    # Without it the comparison runs, with a note; the fallback baseline names the folder searched.
    assert main([*one, "--tracker", "kalman-corr"]) == 0
    captured = capsys.readouterr()
    assert "note: split 'test' of" in captured.err and "compare on --split all" in captured.err
    assert f"baseline: dbscan+kalman (STELLA's default pipeline: {out} holds no results" in captured.out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--detectors", "nope"], "unknown detector 'nope'; valid: dbscan"),
        (["--trackers", "no_such_module:Thing"], "cannot import module 'no_such_module'"),
        (["--trackers", "grid_plugins:NoRun"], "has no run method"),
        (["--set", "detector.dbscan.eps=3"], "has no parameter(s) ['eps']"),
        (["--set", "tracker.kalman"], "expected detector.NAME.param=value"),
        (["--workers", "0"], "workers must be an integer >= 1"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tiny_dataset, tmp_path, args, message):
    result = cli("run", str(tiny_dataset), "--out", str(tmp_path / "r"), *args)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_a_run_killed_with_sigkill_resumes_to_the_same_leaderboard(tiny_dataset, tmp_path):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert cli("run", str(tiny_dataset), "--out", str(whole), "--workers", "2", *GRID).returncode == 0
    env = {**os.environ, "PYTHONPATH": str(TESTS)}
    command = [
        sys.executable,
        "-m",
        "stella_bench",
        "run",
        str(tiny_dataset),
        "--out",
        str(killed),
        "--workers",
        "2",
    ]
    process = subprocess.Popen(
        [*command, *GRID],
        start_new_session=True,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while len(list(killed.glob("cells/*/*/cell.json"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGKILL)  # the run and its workers, mid-grid
    process.wait()
    done = list(killed.glob("cells/*/*/cell.json"))
    assert 3 <= len(done) < 12
    for folder in killed.glob("cells/*/*"):  # no half-written cell under a final name
        assert folder.name.startswith(".") or (folder / "cell.json").is_file()
    result = cli("run", str(tiny_dataset), "--out", str(killed), "--workers", "2", *GRID)
    assert result.returncode == 0 and "cells: 12 ok" in result.stdout
    assert not list(killed.glob("*/*/.*.part"))
    boards = []
    for out in (whole, killed):
        assert cli("leaderboard", str(out), "--out", str(out / "lb"), "--split", "all").returncode == 0
        boards.append(pd.read_csv(out / "lb" / "leaderboard.csv"))
    assert compare_deterministic(boards[1], boards[0]) == []
    assert metrics_by_cell(whole) == metrics_by_cell(killed)


def test_the_dask_executor_gives_the_local_pools_results(tiny_dataset, tmp_path):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert cli("run", str(tiny_dataset), "--out", str(local), "--workers", "2", *GRID).returncode == 0
    # With --keep scores: the same metrics, and the client deletes each detection after its cells.
    result = cli(
        "run", str(tiny_dataset), "--out", str(dask), "--executor", "dask", "--workers", "2",
        "--keep", "scores", *GRID,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "cells: 12 ok" in result.stdout
    assert metrics_by_cell(local) == metrics_by_cell(dask) and len(metrics_by_cell(local)) == 12
    assert list(dask.glob("detections/*/*")) == [] and list(dask.glob("cells/*/*/tracks.npz")) == []
    assert len(list(local.glob("cells/*/*/tracks.npz"))) == 12


def test_a_scheduler_that_does_not_answer_is_named_within_the_timeout(tiny_dataset, tmp_path):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    start = time.monotonic()
    result = cli(
        "run", str(tiny_dataset), "--out", str(tmp_path / "r"), "--executor", "dask",
        "--scheduler", "tcp://127.0.0.1:9", "--timeout", "3", *GRID,
    )  # fmt: skip
    assert result.returncode == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9 within 3 s" in result.stderr
    assert time.monotonic() - start < 60


def test_generate_on_dask_writes_the_same_bytes_as_locally(tmp_path):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    tiny = [
        "--set",
        "width_px=64",
        "--set",
        "height_px=48",
        "--set",
        "n_particles=4",
        "--set",
        "n_particles_spread=0",
    ]
    tiny += ["--set", "duration_s=0.02"]
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert cli("generate", "abc-ci", "--out", str(local), *tiny).returncode == 0
    result = cli("generate", "abc-ci", "--out", str(dask), "--executor", "dask", "--workers", "2", *tiny)
    assert result.returncode == 0, result.stderr[-2000:]
    assert (local / "manifest.json").read_text() == (dask / "manifest.json").read_text()


def test_show_draws_a_results_folders_tracks_and_names_the_pairs_it_holds(tiny_dataset, tmp_path, capsys):
    results = tmp_path / "r"
    run = ["run", str(tiny_dataset), "--out", str(results), "--detectors", "dbscan", "--trackers", "kalman"]
    assert main([*run, "--workers", "1"]) == 0
    sequence = str(tiny_dataset / "seq_002.h5")  # the test split's one sequence
    out = tmp_path / "s.png"
    assert (
        main(["show", sequence, "--results", str(results), "--method", "dbscan+kalman", "--out", str(out)])
        == 0
    )
    assert out.is_file()
    capsys.readouterr()
    assert (
        main(["show", sequence, "--results", str(results), "--pair", "kdtree/kalman", "--out", str(out)]) == 2
    )
    assert "holds no kdtree+kalman for sequence 'seq_002'; it holds dbscan+kalman" in capsys.readouterr().err
    lean = tmp_path / "lean"
    assert main([*run[:2], "--out", str(lean), *run[4:], "--workers", "1", "--keep", "scores"]) == 0
    capsys.readouterr()
    assert main(["show", sequence, "--results", str(lean), "--pair", "dbscan/kalman", "--out", str(out)]) == 2
    assert "was run with --keep scores, so its tracks were not kept" in capsys.readouterr().err
    show = ["show", sequence, "--results", str(results), "--out", str(out)]
    assert main([*show, "--method", "dbscan+"]) == 2
    assert "--method must be DETECTOR+TRACKER; got 'dbscan+'" in capsys.readouterr().err
    (tracks,) = results.glob("cells/seq_002/dbscan+kalman-*/tracks.npz")
    np.savez(tracks, columns=np.array(["x"]), x=np.array([object()], dtype=object))  # a pickle inside
    assert main([*show, "--pair", "dbscan/kalman"]) == 2
    err = capsys.readouterr().err
    assert str(tracks) in err and err.count("\n") == 1


def test_run_on_data_without_ground_truth_is_refused_before_any_work(tmp_path, capsys):
    # An imported recording has events and no truth: every cell would fail in scoring, so run
    # says so at once (exit 2) and makes no results folder.
    from builders import ATTRS, make_events

    from stella_bench import Manifest, sequence_entry, write_manifest, write_sequence

    data = tmp_path / "rec"
    write_sequence(data / "rec_000.h5", make_events(), None, {**ATTRS, "split": "test"})
    write_manifest(data, Manifest("rec", "import", "0", (sequence_entry(data, "rec_000.h5", "test"),)))
    out = tmp_path / "r"
    argv = ["run", str(data), "--out", str(out), "--detectors", "dbscan", "--trackers", "kalman"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rec_000.h5" in err and "no ground truth" in err
    assert not out.exists()


def test_a_run_with_failed_cells_says_why_in_one_line_per_kind(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", str(tiny_dataset), "--out", str(out), "--split", "all", "--workers", "1"]
    assert main([*argv, "--detectors", "dbscan", "--trackers", "kalman,grid_plugins:FailingTracker"]) == 0
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if "failed" in line]
    assert "cells: 3 failed, 3 ok" in captured.out
    # One line for the kind (the pair and its reason), not one per cell; it names a cell to read.
    assert len(lines) == 1, captured.err
    assert "dbscan+grid_plugins:FailingTracker failed on 3 of 3 sequences" in lines[0]
    assert "RuntimeError: this tracker always fails" in lines[0] and "cell.json" in lines[0]


def test_a_failed_plugin_shows_its_own_traceback_once_and_info_shows_it_again(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", str(tiny_dataset), "--out", str(out), "--split", "all", "--workers", "1"]
    assert main([*argv, "--detectors", "dbscan", "--trackers", "grid_plugins:FailingTracker"]) == 0
    err = capsys.readouterr().err
    # Once for the kind (three cells failed alike), with the plugin's frame and none of the grid's.
    assert err.count("Traceback (the plugin's frames") == 1, err
    assert 'grid_plugins.py", line' in err and "in _track" in err
    assert "executors.py" not in err and "tasks.py" not in err
    assert "    RuntimeError: this tracker always fails" in err
    cell = next(out.glob("cells/*/dbscan+*/cell.json")).parent
    assert main(["info", str(cell)]) == 0
    shown = capsys.readouterr().out
    assert "status            failed" in shown and "RuntimeError: this tracker always fails" in shown
    assert "in _track" in shown and "executors.py" not in shown


def test_score_without_a_split_pools_every_sequence_of_a_data_set_this_small(tiny_dataset, tmp_path, capsys):
    args = ["score", str(tiny_dataset), "--out", str(tmp_path / "r"), "--detector", "dbscan"]
    assert main([*args, "--tracker", "kalman-corr", "--baseline", "dbscan+kalman"]) == 0
    captured = capsys.readouterr()
    assert "test split holds 1 sequence, too few for intervals: scoring on --split all" in captured.err
    assert "split all, 3 sequences" in captured.out
    (row,) = [line for line in captured.out.splitlines() if line.startswith("medae_xy ")]
    lo, hi = (float(v) for v in row.split("[")[1].split("]")[0].split(","))
    assert lo < hi  # an interval over three sequences, not a point


def test_the_default_baseline_is_the_best_registered_pair_of_a_committed_board_of_that_data(
    tiny_dataset, tmp_path, monkeypatch
):
    from stella_bench.data.dataset import open_dataset
    from stella_bench.grid.registry import DETECTORS
    from stella_bench.reports.compare import committed_best_pair

    manifest = open_dataset(tiny_dataset).manifest
    board = tmp_path / "boards" / "tiny" / "leaderboard.json"
    board.parent.mkdir(parents=True)
    rows = [
        {"detector": "mine:Thing", "tracker": "kalman", "status": "ok"},  # not registered
        {"detector": "nope", "tracker": "kalman", "status": "ok"},  # registered, cannot run here
        {"detector": "pixelwise", "tracker": "kalman-rts", "status": "failed"},
        {"detector": "kdtree", "tracker": "kalman-rts", "status": "ok", "tuning": "tuned (val, 20 trials)"},
        {"detector": "kdtree", "tracker": "spline", "status": "ok"},
    ]
    meta = {"dataset": manifest.name, "generator": f"{manifest.generator} {manifest.generator_version}"}
    board.write_text(json.dumps({**meta, "rows": rows}))
    monkeypatch.setattr(DETECTORS, "unavailable", lambda name: "no" if name == "nope" else None)
    monkeypatch.setattr(DETECTORS, "names", lambda: ["nope", "pixelwise", "kdtree"])
    assert committed_best_pair(tiny_dataset, tmp_path / "boards") == (("kdtree", "spline"), board)
    board.write_text(json.dumps({**meta, "generator": "stella-bench.abc 0.0.1", "rows": rows}))
    assert committed_best_pair(tiny_dataset, tmp_path / "boards") is None  # other data
