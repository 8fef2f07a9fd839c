"""`truth_on_grid`: the ground truth prepared once scores every prediction as the table does."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from builders import as_truth, linear_track
from stella_bench.metrics import evaluate, truth_on_grid, truth_on_grid_parts
from stella_bench.metrics.evaluate import pair_instants


def test_a_prepared_truth_gives_the_scores_of_the_table(rng_scene):
    gt, pred = rng_scene
    truth = truth_on_grid(gt, 1e-3)
    for shifted in (pred, pred.assign(x=pred["x"] + 0.7), pred.iloc[: len(pred) // 2]):
        a = evaluate(shifted, gt, peak_velocity_px_s=200.0)
        b = evaluate(shifted, truth, peak_velocity_px_s=200.0)
        assert a.metrics.keys() == b.metrics.keys()
        for name, value in a.metrics.items():
            assert value == b.metrics[name] or (np.isnan(value) and np.isnan(b.metrics[name])), name
        for key, errors in a.errors.items():
            np.testing.assert_array_equal(errors, b.errors[key])


def test_a_truth_prepared_for_another_grid_is_refused():
    gt = as_truth(linear_track(0, 20, x0=10, y0=10, u=100))
    pred = gt[["track_id", "t", "x", "y", "u", "v"]]
    truth = truth_on_grid(gt, 2e-3)
    assert pair_instants(pred, truth, gate_px=5.0, eval_dt_s=2e-3, outlier_factor=None).gt.k.max() == 9
    refused = r"prepared on a grid of eval_dt_s=0.002 s; scoring asks for 0.001 s"
    with pytest.raises(ValueError, match=refused):
        evaluate(pred, truth, peak_velocity_px_s=100.0, eval_dt_s=1e-3)
    with pytest.raises(ValueError, match="eval_dt_s"):
        truth_on_grid(gt, 0.0)


def _ten_khz_truth(n_tracks, rng):
    """Tracks sampled at 10 kHz (t = j * 1e-4 s: many instants of the 1 ms grid fall within an ulp
    of a sample, where float round-off decides the bracketing), random visibility and rings."""
    parts = []
    for track in range(n_tracks):
        j0, n = rng.integers(0, 200), rng.integers(1, 400)
        t = (j0 + np.arange(n)) * 1e-4
        parts.append(
            as_truth(
                linear_track(track, n, x0=rng.uniform(0, 1000), u=rng.uniform(-600, 600)).assign(t=t),
                visible=rng.random(n) < 0.8,
            ).assign(ring=np.full(n, track % 3, np.int64))
        )
    return pd.concat(parts, ignore_index=True)


def test_the_truth_of_a_table_read_in_parts_is_that_of_the_whole_table_bit_for_bit():
    """Resampling each track on its own (its own search keys) differs from the whole table in the
    last bits of 158 of these 6229 samples; the parts must not."""
    gt = _ten_khz_truth(400, np.random.default_rng(1))
    whole = truth_on_grid(gt, 1e-3)
    starts = np.flatnonzero(np.r_[True, np.diff(gt["track_id"].to_numpy()) != 0])
    for cuts in (starts[[0]], starts[::37], starts):  # one part, a few, one track each
        bounds = np.r_[cuts, len(gt)]
        parts = (gt.iloc[a:b].reset_index(drop=True) for a, b in itertools.pairwise(bounds))
        split = truth_on_grid_parts(parts, (gt["t"].min(), gt["t"].max()), 1e-3)
        for name in ("track", "k", "x", "y", "u", "v", "track_ids"):
            np.testing.assert_array_equal(getattr(split.samples, name), getattr(whole.samples, name))
        np.testing.assert_array_equal(split.ring, whole.ring)
        assert set(whole.ring) == {0, 1, 2}


def test_a_fault_in_a_part_names_the_row_the_part_starts_at():
    gt = _ten_khz_truth(4, np.random.default_rng(2))
    gt.loc[len(gt) - 1, "x"] = np.nan
    last = int(np.flatnonzero(gt["track_id"].to_numpy() == 3)[0])
    parts = (gt.iloc[:last].reset_index(drop=True), gt.iloc[last:].reset_index(drop=True))
    message = rf"ground_truth.x: 1 of .* NaN or infinite.*part starting at row {last}\)"
    with pytest.raises(ValueError, match=message):
        truth_on_grid_parts(parts, (0.0, 1.0), 1e-3)
