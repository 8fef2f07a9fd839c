"""Timings measure the work: a plugin's first call in a process (numba compiling, a library's
first load) is run before its stage's clock and recorded apart as ``warmup_s``."""

import json

import pytest

from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.grid.warmup import spot_stream


@pytest.mark.slow
def test_a_first_call_s_cost_is_recorded_apart_from_the_stage(tiny_dataset, tmp_path):
    detectors = resolve_names("detector", "dbscan", {})
    trackers = resolve_names("tracker", "grid_plugins:SlowFirstCallTracker", {})
    plan = plan_grid(tiny_dataset, tmp_path / "r", detectors, trackers, split="all")
    run_grid(plan, workers=1, progress=False)
    timings = [json.loads((p / "cell.json").read_text())["timing"]["tracking"] for p in plan.cell_paths]
    assert len(timings) == 3
    # The one worker slept its 1 s in the warm-up of its first cell, in no stage's time.
    assert [t.get("warmup_s", 0.0) >= 1.0 for t in timings].count(True) == 1
    assert all(t["wall_s"] < 0.9 for t in timings), timings


@pytest.mark.parametrize("name", ["dbscan", "kdtree", "pixelwise", "image"])
def test_the_warm_up_spot_gives_every_direct_detector_a_cluster(name):
    (spec,) = resolve_names("detector", name, {})
    clusters = spec.instantiate().run(spot_stream())
    assert clusters["cluster_id"].nunique() >= 1  # so its trackers warm up on real work
