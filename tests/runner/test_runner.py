"""The grid runner and its results store: statuses, caching, identity of results, resumption."""

from __future__ import annotations

import json

import pytest

from stella_bench.grid.method import Method
from stella_bench.grid.results import ResultsStore, digest, read_json
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.grid.tasks import load_scores


def specs(kind, names, sets=None):
    return resolve_names(kind, names, sets or {})


def cells_by_tracker(out):
    found = {}
    for path in sorted(out.glob("cells/*/*/cell.json")):
        cell = read_json(path)
        found.setdefault(cell["method"]["tracker"], []).append(cell)
    return found


@pytest.mark.slow
def test_a_failing_hanging_invalid_or_crashing_plugin_never_stops_the_grid(tiny_dataset, tmp_path):
    trackers = specs(
        "tracker",
        [
            "kalman",
            "grid_plugins:FailingTracker",
            "grid_plugins:HangingTracker",
            "grid_plugins:InvalidTracker",
            "grid_plugins:CrashingTracker",
        ],
    )
    plan = plan_grid(tiny_dataset, tmp_path / "r", specs("detector", ["dbscan"]), trackers, split="test")
    statuses = run_grid(plan, workers=2, timeout_s=4.0, progress=False)
    assert statuses == {"ok": 1, "failed": 2, "timeout": 1, "invalid": 1}
    by = cells_by_tracker(tmp_path / "r")
    assert by["kalman"][0]["status"] == "ok"
    failing = by["grid_plugins:FailingTracker"][0]
    assert failing["status"] == "failed" and failing["error"]["type"] == "RuntimeError"
    assert "always fails" in failing["error"]["message"] and "Traceback" in failing["error"]["traceback"]
    assert by["grid_plugins:HangingTracker"][0]["status"] == "timeout"
    assert by["grid_plugins:InvalidTracker"][0]["status"] == "invalid"
    crashed = by["grid_plugins:CrashingTracker"][0]
    assert crashed["status"] == "failed" and "died" in crashed["error"]["message"]


@pytest.mark.slow
def test_a_failed_detection_marks_every_cell_of_it(tiny_dataset, tmp_path):
    plan = plan_grid(
        tiny_dataset,
        tmp_path / "r",
        specs("detector", ["grid_plugins:FailingDetector"]),
        specs("tracker", ["kalman", "spline"]),
        split="test",
    )
    assert run_grid(plan, workers=1, progress=False) == {"failed": 2}
    for cells in cells_by_tracker(tmp_path / "r").values():
        assert cells[0]["error"]["stage"] == "detection" and "always fails" in cells[0]["error"]["message"]


@pytest.mark.slow
def test_stored_results_are_skipped_and_detections_reused_and_force_redoes(tiny_dataset, tmp_path):
    det, out = specs("detector", ["dbscan"]), tmp_path / "r"
    plan = plan_grid(tiny_dataset, out, det, specs("tracker", ["kalman"]), split="all")
    assert (len(plan.detections), len(plan.cells)) == (3, 3)
    run_grid(plan, workers=2, progress=False)
    again = plan_grid(tiny_dataset, out, det, specs("tracker", ["kalman"]), split="all")
    assert (len(again.detections), len(again.cells), again.n_cached_cells) == (0, 0, 3)
    # A new tracker reuses the stored detections.
    more = plan_grid(tiny_dataset, out, det, specs("tracker", ["kalman", "spline"]), split="all")
    assert (len(more.detections), len(more.cells), more.n_cached_detections) == (0, 3, 3)
    forced = plan_grid(tiny_dataset, out, det, specs("tracker", ["kalman"]), split="all", force=True)
    assert (len(forced.detections), len(forced.cells)) == (3, 3)
    before = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/*/cell.json")}
    run_grid(forced, workers=1, progress=False)
    after = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/*/cell.json")}
    assert set(before) == set(after) and sum(before[p] != after[p] for p in before) == 3


def test_a_result_path_follows_from_what_produced_it(tiny_dataset, tmp_path, monkeypatch):
    store = ResultsStore(tmp_path / "r", tiny_dataset)
    dbscan, kalman = specs("detector", ["dbscan"])[0], specs("tracker", ["kalman"])[0]
    scoring = {"gate_px": 5.0}

    def chain_path(sequence, det, trk, scoring):
        identity = store.cell_identity(sequence, det, trk, scoring)
        return store.cell_path(sequence, Method.chain(det.label, trk.label), identity)

    path = chain_path("seq_000", dbscan, kalman, scoring)
    assert path == chain_path("seq_000", specs("detector", ["dbscan"])[0], kalman, scoring)
    assert path.parent.name == "seq_000" and path.name.startswith("dbscan+kalman-")
    changed = specs("detector", ["dbscan"], {("detector", "dbscan"): {"eps_px": 5}})[0]
    assert changed.label == "dbscan[eps_px=5.0]"
    others = {
        chain_path("seq_001", dbscan, kalman, scoring),
        chain_path("seq_000", changed, kalman, scoring),
        chain_path("seq_000", dbscan, specs("tracker", ["spline"])[0], scoring),
        chain_path("seq_000", dbscan, kalman, {"gate_px": 3.0}),
    }
    monkeypatch.setattr("stella_bench.grid.results.__version__", "99.0")
    others.add(chain_path("seq_000", dbscan, kalman, scoring))
    assert path not in others and len(others) == 5
    # A pipeline's cell is named by the pipeline alone, its key from the same identity as before.
    trackpy = specs("pipeline", ["trackpy"])[0]
    identity = store.pipeline_cell_identity("seq_000", trackpy, scoring)
    pipeline_path = store.cell_path("seq_000", Method.pipeline(trackpy.label), identity)
    assert pipeline_path.name == f"trackpy-{digest(identity)}"


def test_a_pipeline_cell_stored_under_its_older_name_is_moved_and_reused(tiny_dataset, tmp_path):
    store = ResultsStore(tmp_path / "r", tiny_dataset)
    trackpy = specs("pipeline", ["trackpy"])[0]
    identity = store.pipeline_cell_identity("seq_000", trackpy, {})
    older = tmp_path / "r" / "cells" / "seq_000" / f"trackpy+pipeline-{digest(identity)}"
    older.mkdir(parents=True)
    (older / "cell.json").write_text("{}")
    path = store.cell_path("seq_000", Method.pipeline("trackpy"), identity)
    assert path.name == f"trackpy-{digest(identity)}" and (path / "cell.json").read_text() == "{}"
    assert not older.exists()


def test_a_results_folder_of_another_data_set_is_refused_unless_forced(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    ResultsStore(out, tiny_dataset)
    other = tmp_path / "other"
    other.mkdir()
    manifest = json.loads((tiny_dataset / "manifest.json").read_text())
    manifest["name"] = "another"
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"holds results of data set 'abc-ci'.*pass --force"):
        ResultsStore(out, other)
    ResultsStore(out, other, force=True)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty and is not a results folder"):
        ResultsStore(tmp_path / "junk", tiny_dataset)


@pytest.mark.slow
def test_a_cell_stores_tracks_scores_metrics_and_timings(tiny_dataset, tmp_path):
    plan = plan_grid(
        tiny_dataset, tmp_path / "r", specs("detector", ["dbscan"]), specs("tracker", ["kalman"])
    )
    run_grid(plan, workers=1, progress=False)
    (folder,) = [p.parent for p in (tmp_path / "r").glob("cells/*/*/cell.json")]
    assert {p.name for p in folder.iterdir()} == {"cell.json", "metrics.json", "scores.npz", "tracks.npz"}
    cell = read_json(folder / "cell.json")
    for stage in ("detection", "tracking", "scoring"):
        timing = cell["timing"][stage]
        assert timing["wall_s"] > 0 and timing["cpu_s"] >= 0 and timing["peak_rss_mb"] > 0
    assert cell["timing"]["detection"]["events_in"] == cell["events_in"] > 0
    # Scoring reads the track rows, not events, and says so.
    assert "events_in" not in cell["timing"]["scoring"] and cell["timing"]["scoring"]["track_rows_in"] > 0
    scores = load_scores(folder)
    assert scores.metrics["medae_xy"] == pytest.approx(cell["metrics"]["medae_xy"])
    assert len(scores.errors["xy"]) == cell["metrics"]["n_pairs"]


def test_bad_plugin_names_and_parameters_fail_before_any_work(tiny_dataset):
    with pytest.raises(ValueError, match="unknown detector 'nope'; valid: dbscan"):
        specs("detector", ["nope"])
    with pytest.raises(ValueError, match="cannot import module 'no_such_module'"):
        specs("tracker", ["no_such_module:Thing"])
    with pytest.raises(ValueError, match="has no run method"):
        specs("tracker", ["grid_plugins:NoRun"])
    with pytest.raises(ValueError, match="parameter 'eps_px' must be a number"):
        specs("detector", ["dbscan"], {("detector", "dbscan"): {"eps_px": "wide"}})
    with pytest.raises(ValueError, match="'kdtree' is not among the detectors of this run"):
        specs("detector", ["dbscan"], {("detector", "kdtree"): {"eps_px": 3}})


@pytest.mark.slow
def test_an_edited_plugin_is_rerun_and_only_its_latest_results_are_read(tiny_dataset, tmp_path, monkeypatch):
    from stella_bench.reports.leaderboard import build_leaderboard

    source = tmp_path / "my_tracker.py"
    code = (
        "from stella_bench.baselines.kalman import KalmanTracker\n"
        "class MyTracker(KalmanTracker):\n"
        "    name = 'mine'\n"
        "    # {}\n"
    )
    source.write_text(code.format("first version"))
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers inherit sys.path
    out, det = tmp_path / "r", specs("detector", ["dbscan"])
    plan = plan_grid(tiny_dataset, out, det, specs("tracker", ["my_tracker:MyTracker"]), split="all")
    run_grid(plan, workers=2, progress=False)
    source.write_text(code.format("second version"))
    again = plan_grid(tiny_dataset, out, det, specs("tracker", ["my_tracker:MyTracker"]), split="all")
    assert len(again.cells) == 3 and again.n_cached_cells == 0  # a new source, new results
    run_grid(again, workers=2, progress=False)
    assert len(list(out.glob("cells/*/*/cell.json"))) == 6
    (row,) = build_leaderboard(out, split="all", n_boot=10).itertuples()
    assert row.n_sequences == 3 and row.status == "ok"


def test_an_empty_split_names_the_splits_there_are(tmp_path):
    from scenes import TINY
    from stella_bench.generators.dataset_gen import generate_dataset

    generate_dataset("abc-ci", tmp_path / "one", seed=3, n_sequences=1, overrides=TINY, progress=False)
    pattern = r"has no sequence in split 'train'; it has test \(1\): pass --split test or --split all"
    with pytest.raises(ValueError, match=pattern):
        plan_grid(tmp_path / "one", tmp_path / "r", specs("detector", ["dbscan"]), [], split="train")


def _cell_files(out):
    """{(sequence, tracker): (file names, metrics, scores' bytes)} of a results folder."""
    found = {}
    for path in sorted(out.glob("cells/*/*/cell.json")):
        cell = read_json(path)
        found[cell["sequence"], cell["method"]["tracker"]] = (
            {p.name for p in path.parent.iterdir()},
            read_json(path.parent / "metrics.json"),
            (path.parent / "scores.npz").read_bytes(),
        )
    return found


@pytest.mark.slow
def test_keep_scores_stores_no_tracks_and_deletes_each_detection_with_the_same_scores(tiny_dataset, tmp_path):
    from stella_bench.cli.show import stored_tracks

    det, trk = specs("detector", ["dbscan"]), specs("tracker", ["kalman", "spline"])
    everything, scores_only = tmp_path / "all", tmp_path / "scores"
    run_grid(plan_grid(tiny_dataset, everything, det, trk, split="all"), workers=2, progress=False)
    plan = plan_grid(tiny_dataset, scores_only, det, trk, split="all", keep="scores")
    assert run_grid(plan, workers=2, progress=False) == {"ok": 6}
    kept, lean = _cell_files(everything), _cell_files(scores_only)
    assert set(kept) == set(lean) and len(lean) == 6
    for slot, (names, metrics, score_bytes) in lean.items():
        assert names == {"cell.json", "metrics.json", "scores.npz"}
        assert kept[slot][0] == names | {"tracks.npz"}
        assert (metrics, score_bytes) == kept[slot][1:]  # the same scores, byte for byte
    assert len(list(everything.glob("detections/*/*/clusters.npz"))) == 3
    assert list(scores_only.glob("detections/*/*")) == []  # deleted, no .part left either
    # Reused as they are under --keep scores; under --keep all they run again for their tracks.
    again = plan_grid(tiny_dataset, scores_only, det, trk, split="all", keep="scores")
    assert (len(again.cells), len(again.detections), again.n_cached_cells) == (0, 0, 6)
    full = plan_grid(tiny_dataset, scores_only, det, trk, split="all")
    assert (len(full.cells), len(full.detections), full.n_cached_cells) == (6, 3, 0)
    with pytest.raises(ValueError, match=r"--keep scores, so its tracks were not kept"):
        stored_tracks(str(scores_only), "seq_000", "dbscan+kalman")
    with pytest.raises(ValueError, match=r"keep.*'everything'"):
        plan_grid(tiny_dataset, tmp_path / "x", det, trk, keep="everything")


def _task(kind, name, detection=None):
    from stella_bench.grid.tasks import DetectTask, TrackTask

    where = {"dataset_dir": "d", "dataset": {}, "sequence": "s", "split": "test", "path": name}
    if kind == "detect":
        return DetectTask(**where, detector=None)
    return TrackTask(**where, detector=None, tracker=None, detection_path=detection)


def test_a_detections_cells_run_before_the_next_detection():
    """So that only a few detection caches wait at a time (30 GB for a full abc board otherwise)."""
    from stella_bench.grid.executors import _Schedule

    d1, d2, d3 = (_task("detect", f"det{i}") for i in (1, 2, 3))
    cells = [_task("cell", f"c{d}{t}", f"det{d}") for d in (1, 2, 3) for t in "ab"]
    schedule = _Schedule([d1, d2, d3], cells)
    order = [schedule.next(), schedule.next()]  # two workers start the first two detections
    schedule.finished(order[0])
    order.append(schedule.next())  # det1's first cell, not det3
    schedule.finished(order[1])
    while schedule:
        order.append(task := schedule.next())
        schedule.finished(task)
    assert [t.path for t in order] == ["det1", "det2", "c1a", "c1b", "c2a", "c2b", "det3", "c3a", "c3b"]
