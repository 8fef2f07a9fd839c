"""A worker keeps the last sequence's events and prepared ground truth for the next cell of the
same sequence, and never hands out a rewritten file's old contents."""

from __future__ import annotations

import os
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from stella_bench.metrics import truth_on_grid

from stella_bench.data.dataset import open_dataset
from stella_bench.data.schema import SCORED_GROUND_TRUTH_COLUMNS
from stella_bench.data.track_parts import track_starts, whole_track_parts
from stella_bench.grid import tasks
from stella_bench.grid.tasks.cache import CACHE


@pytest.fixture
def dataset(tiny_dataset, tmp_path):
    copy = tmp_path / "abc-tiny"
    shutil.copytree(tiny_dataset, copy)
    CACHE.forget()
    yield copy
    CACHE.forget()


def cell(dataset, name):
    return SimpleNamespace(dataset_dir=str(dataset), sequence=name)


def test_the_next_cell_of_a_sequence_reuses_its_inputs_and_another_sequence_reads_its_own(dataset):
    first, second = (e.name for e in open_dataset(dataset).sequences()[:2])
    record_a, record_b = {}, {}
    kept = CACHE.sequence(cell(dataset, first), record_a)
    kept.truth = "prepared"  # what the first cell's scoring leaves
    again = CACHE.sequence(cell(dataset, first), record_b)
    assert again is kept and again.truth == "prepared"
    assert record_a == record_b and "duration_s" in record_a  # the extras reach every record
    other = CACHE.sequence(cell(dataset, second), {})
    assert other.truth is None
    with open_dataset(dataset).open(second) as seq:
        assert len(other.events) == seq.n_events
        assert other.peak == seq.attrs["peak_velocity_px_s"]


def test_a_rewritten_file_is_read_again(dataset):
    first, second = (e.name for e in open_dataset(dataset).sequences()[:2])
    kept = CACHE.sequence(cell(dataset, first), {})
    # The first sequence's file replaced by the second's: its size and time change.
    folder = open_dataset(dataset)
    shutil.copyfile(folder.file_path(second), folder.file_path(first))
    stat = os.stat(folder.file_path(first))
    os.utime(folder.file_path(first), ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    reread = CACHE.sequence(cell(dataset, first), {})
    assert reread is not kept
    with folder.open(second) as seq:
        assert len(reread.events) == seq.n_events != len(kept.events)


def test_a_detection_keeps_its_events_for_the_cells_after_it_and_drops_the_kept_truth(tiny_dataset, tmp_path):
    from stella_bench.grid.runner import plan_grid, resolve_names

    detectors = resolve_names("detector", ["pixelwise"], {})
    trackers = resolve_names("tracker", ["kalman"], {})
    plan = plan_grid(tiny_dataset, tmp_path / "r", detectors, trackers, split="all")
    first, second = plan.detections[:2]
    assert first.sequence != second.sequence
    CACHE.forget()
    try:
        before = CACHE.sequence(cell(tiny_dataset, first.sequence), {})
        before.truth = "prepared"  # a cell of this sequence scored before the detection
        assert tasks.execute(first)["status"] == "ok"
        assert CACHE.held is before and before.truth is None  # events reused, truth dropped
        assert CACHE.sequence(cell(tiny_dataset, first.sequence), {}) is before  # cells read nothing
        assert tasks.execute(second)["status"] == "ok"
        kept = CACHE.held
        with open_dataset(tiny_dataset).open(second.sequence) as seq:
            assert kept is not before and len(kept.events) == seq.n_events  # one sequence at a time
    finally:
        CACHE.forget()


@pytest.mark.slow
def test_cells_scored_from_kept_inputs_give_the_scores_of_the_table(tiny_dataset, tmp_path):
    """Three trackers' cells of each sequence in one worker (all but the first score against the
    kept truth): every cell's metrics are those of its tracks scored against the table itself."""
    from stella_bench.metrics import evaluate

    from stella_bench.grid.results import read_json, read_table_npz
    from stella_bench.grid.runner import plan_grid, resolve_names, run_grid

    trackers = resolve_names("tracker", ["kalman", "spline", "kalman-rts"], {})
    detectors = resolve_names("detector", ["pixelwise"], {})
    plan = plan_grid(tiny_dataset, tmp_path / "r", detectors, trackers, split="all")
    assert len({p.parent for p in plan.cell_paths}) > 1  # several sequences, one after another
    assert run_grid(plan, workers=1, progress=False) == {"ok": len(plan.cell_paths)}
    dataset = open_dataset(tiny_dataset)
    for path in plan.cell_paths:
        record = read_json(path / "cell.json")
        with dataset.open(record["sequence"]) as seq:
            gt, peak = seq.ground_truth(), seq.attrs["peak_velocity_px_s"]
        tracks = read_table_npz(path / "tracks.npz")
        alone = evaluate(tracks, gt, peak_velocity_px_s=peak, **record["scoring"])
        expected = {k: None if v != v else v for k, v in alone.metrics.items()}  # JSON stores NaN as null
        assert record["metrics"] == expected


def test_part_bounds_cut_only_where_a_track_starts():
    track_id = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2, 3])
    # parts of about 3 rows: track 0 (rows 0-2), tracks 1 and 2 (3-8: track 2 is not cut), track 3
    assert whole_track_parts(track_starts(track_id), 3) == [(0, 3), (3, 9), (9, 10)]
    assert whole_track_parts(track_starts(track_id), 100) == [(0, 10)]
    assert whole_track_parts(track_starts(np.zeros(5, np.int64)), 2) == [(0, 5)]  # one track


def test_the_truth_read_in_parts_is_the_truth_of_the_whole_table(dataset, monkeypatch):
    name = open_dataset(dataset).sequences()[0].name
    with open_dataset(dataset).open(name) as seq:
        gt = seq.ground_truth([c for c in seq.ground_truth_columns if c in SCORED_GROUND_TRUTH_COLUMNS])
    whole = truth_on_grid(gt, 1e-3)
    monkeypatch.setattr(tasks.cache, "GROUND_TRUTH_PART_ROWS", len(gt) // 7)  # several parts
    parts = tasks.cache.truth_on_grid_of(cell(dataset, name), 1e-3)
    for name in ("track", "k", "x", "y", "u", "v", "track_ids"):
        np.testing.assert_array_equal(getattr(parts.samples, name), getattr(whole.samples, name))
    np.testing.assert_array_equal(parts.ring, whole.ring)
