"""Declared properties of every registered metric, checked generically (MetricSpec is the table)."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scenes import random_scene
from stella_bench.metrics import METRIC_SPECS, METRICS, evaluate

from stella_bench.data.schema import TRACK_COLUMNS
from stella_bench.grid.registry import METRICS as METRIC_REGISTRY

PEAK = 600.0


def metrics_of(pred, gt):
    return evaluate(pred, gt, peak_velocity_px_s=PEAK).metrics


def assert_same(a, b, rel=1e-9):
    assert a.keys() == b.keys()
    for name in a:
        assert a[name] == pytest.approx(b[name], rel=rel, abs=1e-9, nan_ok=True), name


def test_every_metric_is_declared_once_and_registered():
    assert len(METRICS) == len(METRIC_SPECS)
    assert METRIC_REGISTRY.names() == sorted(METRICS)
    for spec in METRIC_SPECS:
        assert spec.description and spec.format and spec.higher_is_better in (True, False, None)
        assert METRIC_REGISTRY.get(spec.name) is spec
        format(1 if spec.format == "d" else 1.0, spec.format)  # a valid format spec


def test_evaluate_returns_exactly_the_declared_metrics(rng_scene):
    gt, pred = rng_scene
    assert list(metrics_of(pred, gt)) == [spec.name for spec in METRIC_SPECS]


@pytest.mark.parametrize("seed", range(3))
def test_a_perfect_prediction_scores_each_metric_at_its_declared_perfect_value(seed):
    gt, _ = random_scene(np.random.default_rng(seed))
    gt = gt.assign(visible=True, ring=gt["track_id"] % 3 + 1)  # rings: the disc scores are defined
    m = metrics_of(gt[[c.name for c in TRACK_COLUMNS]], gt)
    for spec in METRIC_SPECS:
        if spec.perfect is not None:
            assert m[spec.name] == pytest.approx(spec.perfect, abs=1e-12), spec.name


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    shift=st.tuples(st.floats(-500, 500), st.floats(-500, 500)),
    id_offset=st.integers(-1000, 1000),
)
def test_invariant_to_row_order_id_relabelling_and_translation(seed, shift, id_offset):
    gt, pred = random_scene(np.random.default_rng(seed))
    base = metrics_of(pred, gt)
    rng = np.random.default_rng(seed + 1)
    shuffled = metrics_of(pred.sample(frac=1.0, random_state=1), gt.sample(frac=1.0, random_state=2))
    assert_same(base, shuffled)
    ids = pred["track_id"].unique()
    relabel = pd.Series(rng.permutation(len(ids)) * 3 + id_offset, index=ids)
    relabelled = pred.assign(track_id=relabel[pred["track_id"]].to_numpy())
    gt_relabelled = gt.assign(track_id=gt["track_id"] * 7 + 5)
    assert_same(base, metrics_of(relabelled, gt_relabelled))
    dx, dy = shift
    moved = metrics_of(
        pred.assign(x=pred["x"] + dx, y=pred["y"] + dy), gt.assign(x=gt["x"] + dx, y=gt["y"] + dy)
    )
    assert_same(base, moved, rel=1e-6)
