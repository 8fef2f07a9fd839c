"""`truth_on_grid`: the ground truth prepared once scores every prediction as the table does."""

from __future__ import annotations

import numpy as np
import pytest
from builders import as_truth, linear_track
from stella_bench.metrics import evaluate, truth_on_grid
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
