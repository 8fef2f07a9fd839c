"""Pipelines (sequence -> tracks, no detection stage) in the grid: they run where the data holds
their inputs, their cells are rows like any pair's with what they read, a named pipeline the data
cannot feed is refused in one line, and a failing or invalid one is recorded, never fatal."""

from __future__ import annotations

import math
from dataclasses import asdict

import pytest
import scenes
from stella_bench.baselines.trackpy_ptv import TrackpyPipeline
from stella_bench.generators.dataset_gen import generate_dataset

from stella_bench.cli import main
from stella_bench.grid.method import Method
from stella_bench.grid.results import iter_cells, read_json
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.reports.leaderboard import build_leaderboard, markdown_table


@pytest.fixture(scope="module")
def camera_dataset(tmp_path_factory):
    """The tiny abc data set (three sequences, one per split) with the paper's 700 Hz camera."""
    out = tmp_path_factory.mktemp("camera") / "abc-tiny-700"
    generate_dataset("abc-ci", out, seed=3, overrides={**scenes.TINY, "camera": "paper-700"}, progress=False)
    return out


@pytest.mark.slow
def test_a_pipeline_is_a_row_beside_the_pairs_saying_what_it_read(camera_dataset, tmp_path):
    sets = {}
    plan = plan_grid(
        camera_dataset,
        tmp_path / "r",
        resolve_names("detector", "dbscan", sets),
        resolve_names("tracker", "kalman", sets),
        pipelines=resolve_names("pipeline", "trackpy,grid_plugins:LastEventPipeline", sets),
        split="all",
    )
    # Per sequence: one pair's cell and two pipelines' cells; one detection (pipelines need none).
    assert len(plan.cell_paths) == 9 and len(plan.detections) == 3 and not plan.unfed
    assert run_grid(plan, workers=2, progress=False) == {"ok": 9}
    cells = {c["method"]["method"]: c["method"]["kind"] for c in iter_cells(tmp_path / "r")}
    assert cells == {
        "dbscan+kalman": "chain",
        "trackpy": "pipeline",
        "grid_plugins:LastEventPipeline": "pipeline",
    }
    table = build_leaderboard(tmp_path / "r", split="all", n_boot=50)
    # A pipeline's row names it in the method column; no stage column holds a stand-in for it.
    rows = table.set_index("method")[["kind", "detector", "tracker", "filters"]].to_dict("index")
    assert rows["trackpy"] == {"kind": "pipeline", "detector": "", "tracker": "", "filters": ""}
    assert rows["dbscan+kalman"] == {
        "kind": "chain",
        "detector": "dbscan",
        "tracker": "kalman",
        "filters": "",
    }
    table = table.set_index("method")
    assert table.at["trackpy", "input"] == "frames 700 Hz, 79.6 us"
    assert table.at["grid_plugins:LastEventPipeline", "input"] == "events"
    assert table.at["dbscan+kalman", "input"] == "events"
    # trackpy on the camera frames finds particles, to a fraction of a pixel.
    assert table.at["trackpy", "medae_xy"] < 0.2 and table.at["trackpy", "n_pairs"] > 0
    markdown = markdown_table(table.reset_index())
    assert "| input |" in markdown and "| kind |" in markdown
    # Speed: a pipeline's wall time per second of recording; it has no detection and tracking split.
    for row in ["trackpy", "dbscan+kalman"]:
        assert table.at[row, "s_per_recorded_s"] > 0
    assert math.isnan(table.at["trackpy", "detect_s_per_mevent"])
    assert table.at["dbscan+kalman", "detect_s_per_mevent"] > 0
    record = read_json(next((tmp_path / "r" / "cells").glob("*/trackpy-*/cell.json")))
    # The effective parameters, defaults included, are what the cell's identity is made of.
    assert record["method"] == {
        "method": "trackpy",
        "kind": "pipeline",
        "detector": "",
        "tracker": "",
        "filters": [],
    }
    assert "tracker_label" not in record and "detector_label" not in record
    assert record["kind"] == "cell" and record["pipeline"]["params"] == asdict(TrackpyPipeline().params)
    assert record["timing"]["pipeline"]["frames_in"] == 42  # 60 ms at 700 Hz, 79.6 us exposures


@pytest.mark.slow
def test_a_board_of_event_pairs_only_reads_as_before(tiny_dataset, tmp_path):
    sets = {}
    plan = plan_grid(
        tiny_dataset,
        tmp_path / "r",
        resolve_names("detector", "dbscan", sets),
        resolve_names("tracker", "kalman", sets),
    )
    run_grid(plan, workers=1, progress=False)
    table = build_leaderboard(tmp_path / "r", n_boot=10)
    assert list(table["input"]) == ["events"] and "input" not in markdown_table(table)


def test_a_named_pipeline_the_data_cannot_feed_is_refused_and_all_leaves_it_out(
    tiny_dataset, tmp_path, capsys
):
    code = main(
        ["run", str(tiny_dataset), "--out", str(tmp_path / "r"), "--pipelines", "trackpy", "--split", "all"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert (
        "pipeline 'trackpy' needs camera frames (generate the data set with --set camera=highspeed)" in err[0]
    )
    every = resolve_names("pipeline", "all", {})
    with pytest.raises(ValueError, match="nothing to run: no sequence of split 'all' holds"):
        plan_grid(tiny_dataset, tmp_path / "r2", [], [], pipelines=every, split="all")
    pair = resolve_names("detector", "dbscan", {}), resolve_names("tracker", "kalman", {})
    plan = plan_grid(tiny_dataset, tmp_path / "r2", *pair, pipelines=every, split="all")
    assert len(plan.cells) == 3 and [u[1:] for u in plan.unfed] == [("trackpy", ["camera"])] * 3


@pytest.mark.slow
def test_run_with_pipelines_only_and_the_note_of_those_left_out(tiny_dataset, tmp_path, capsys):
    args = ["run", str(tiny_dataset), "--out", str(tmp_path / "r"), "--split", "all", "--detectors", "none"]
    assert main([*args, "--pipelines", "grid_plugins:LastEventPipeline", "--workers", "1"]) == 0
    assert "cells: 3 ok" in capsys.readouterr().out
    # No detectors, and no sequence that holds what the pipelines need: one line, exit 2, no folder.
    assert main([*args, "--pipelines", "all", "--out", str(tmp_path / "r3")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and "nothing to run: no sequence of split 'all' holds what the pipelines need" in err[0]
    )
    assert "camera frames" in err[0] and not (tmp_path / "r3").exists()
    # Beside a pair, the pipelines left out are named.
    pair = ["--detectors", "dbscan", "--trackers", "kalman", "--pipelines", "all", "--workers", "1"]
    assert main([*args[:6], *pair]) == 0
    assert "pipeline trackpy left out of 3 sequences: it needs camera frames" in capsys.readouterr().err


@pytest.mark.slow
def test_a_failing_or_invalid_pipeline_is_recorded(camera_dataset, tmp_path):
    pipelines = resolve_names("pipeline", "grid_plugins:FailingPipeline,grid_plugins:InvalidPipeline", {})
    plan = plan_grid(camera_dataset, tmp_path / "r", [], [], pipelines=pipelines, split="all")
    assert run_grid(plan, workers=2, progress=False) == {"failed": 3, "invalid": 3}
    errors = {c["method"]["method"]: c["error"] for c in iter_cells(tmp_path / "r")}
    assert errors["grid_plugins:FailingPipeline"]["stage"] == "pipeline"
    assert "this pipeline always fails" in errors["grid_plugins:FailingPipeline"]["message"]
    assert "returned an invalid table" in errors["grid_plugins:InvalidPipeline"]["message"]


def test_set_reaches_a_pipeline_and_makes_its_own_cell(camera_dataset, tmp_path):
    sets = {("pipeline", "trackpy"): {"minmass": 200.0}}
    spec = resolve_names("pipeline", "trackpy", sets)[0]
    assert spec.label == "trackpy[minmass=200.0]" and spec.params["minmass"] == 200.0
    with pytest.raises(ValueError, match="'no-such' is not among the pipelines of this run"):
        resolve_names("pipeline", "trackpy", {("pipeline", "no-such"): {"a": 1}})


@pytest.mark.slow
def test_score_takes_a_pipeline_as_its_baseline(camera_dataset, tmp_path):
    from stella_bench.reports.compare import compare_pairs

    results = tmp_path / "r"
    comparison = compare_pairs(
        camera_dataset,
        results,
        "dbscan",
        "kalman",
        baseline="trackpy",
        split="all",
        n_boot=20,
        progress=False,
    )
    assert comparison.baseline_method == Method.pipeline("trackpy") and comparison.n_sequences == 3
    row = build_leaderboard(results, split="all", n_boot=20).set_index("method")
    assert comparison.baseline["medae_xy"] == row.at["trackpy", "medae_xy"]
