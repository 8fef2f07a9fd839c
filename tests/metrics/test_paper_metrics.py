"""The paper's metrics on hand-built cases; each expectation is worked out in the comments."""

import numpy as np
import pytest
from builders import as_truth, linear_track, tracks
from stella_bench.metrics import evaluate, pool

from stella_bench.data.schema import TRACK_COLUMNS, empty_table

PEAK = 600.0


def score(pred, gt, **kwargs):
    return evaluate(pred, gt, peak_velocity_px_s=PEAK, **kwargs).metrics


def three_particles(n=101):
    # Three tracks far apart (> 2 gates), 100 ms at 1 kHz: 101 instants each.
    return tracks(
        linear_track(0, n, x0=10, y0=10, u=100),
        linear_track(1, n, x0=10, y0=50, u=150, v=20),
        linear_track(2, n, x0=10, y0=90, u=120),
    )


def test_constant_offset_gives_that_error_exactly():
    gt = as_truth(three_particles())
    pred = gt[[c.name for c in TRACK_COLUMNS]].assign(x=gt["x"] + 0.3)
    m = score(pred, gt)
    assert m["medae_xy"] == pytest.approx(0.3, abs=1e-12)
    assert m["medae_xy_p25"] == pytest.approx(0.3, abs=1e-12) and m["medae_xy_p75"] == pytest.approx(
        0.3, abs=1e-12
    )
    assert m["medae_u"] == 0.0 and m["t_covered"] == 1.0 and m["n_tracks_over_n_gt"] == 1.0
    assert m["n_pairs"] == 3 * 101


def test_velocity_error_of_a_known_vector():
    gt = as_truth(three_particles())
    pred = gt[[c.name for c in TRACK_COLUMNS]].assign(u=gt["u"] + 3.0, v=gt["v"] - 4.0)
    m = score(pred, gt)
    assert m["medae_u"] == pytest.approx(5.0)  # |(3, -4)| = 5 px/s
    assert m["medae_u_rel"] == pytest.approx(5.0 / PEAK)
    assert m["medae_xy"] == 0.0


def test_a_true_track_predicted_as_two_halves():
    gt = as_truth(linear_track(0, 101, u=100))
    pred = tracks(linear_track(5, 51, u=100), linear_track(6, 50, x0=10 + 100 * 0.051, u=100, k0=51))
    m = score(pred, gt)
    assert m["n_tracks_over_n_gt"] == 2.0  # 2 kept tracks / 1 true track
    assert m["t_covered"] == 1.0  # 51 + 50 = all 101 instants paired
    assert m["medae_xy"] == pytest.approx(0.0, abs=1e-12)


def test_half_the_duration_predicted():
    gt = as_truth(linear_track(0, 100, u=100))  # instants 0 .. 99
    pred = linear_track(3, 50, u=100)  # instants 0 .. 49
    assert score(pred, gt)["t_covered"] == 0.5  # 50 / 100


def test_only_visible_truth_counts():
    visible = np.arange(100) < 80  # the last 20 instants invisible
    gt = as_truth(linear_track(0, 100, u=100), visible=visible)
    m = score(linear_track(3, 100, u=100), gt)
    assert m["t_covered"] == 1.0  # 80 paired / 80 visible
    assert m["n_pairs"] == 80 and m["det_precision"] == 0.8  # 20 predicted instants have no partner


def test_a_track_faster_than_the_outlier_limit_is_dropped_and_counted():
    gt = as_truth(three_particles())
    slow = tracks(
        linear_track(0, 101, x0=10, y0=10, u=100),
        linear_track(1, 101, x0=10, y0=50, u=100),
        linear_track(2, 101, x0=10, y0=90, u=100),
    )
    # Median sample speed 100 px/s; limit 2.5 x 100 = 250 px/s; 251 is dropped, 250 is kept.
    fast = linear_track(7, 101, x0=400, y0=10, u=251)
    limit = linear_track(8, 101, x0=400, y0=200, u=250)
    m = score(tracks(slow, slow.assign(track_id=slow["track_id"] + 10, y=slow["y"] + 300), fast, limit), gt)
    assert m["n_dropped_outliers"] == 1
    assert m["n_pred_tracks"] == 7  # 8 - 1
    assert score(tracks(slow, fast), gt, outlier_factor=None)["n_dropped_outliers"] == 0


@pytest.mark.parametrize(("offset", "paired"), [(4.999, True), (5.0, False), (5.001, False)])
def test_offsets_just_inside_and_just_outside_the_gate(offset, paired):
    gt = as_truth(linear_track(0, 11, u=100))
    pred = linear_track(1, 11, u=100, y0=10 + offset)
    m = score(pred, gt)
    assert m["t_covered"] == (1.0 if paired else 0.0)
    if paired:
        assert m["medae_xy"] == pytest.approx(offset)
    else:
        assert np.isnan(m["medae_xy"])


def test_pairing_takes_the_most_pairs_before_the_smallest_distance():
    # One instant: truths at x = 0 and 8; predictions at 4.5 (4.5 from the first, 3.5 from the second)
    # and 12 (4 from the second only). Nearest first would pair 4.5 with 8 and leave two unpaired;
    # the optimal pairing is (0, 4.5) and (8, 12): two pairs, errors 4.5 and 4.
    gt = as_truth(tracks(linear_track(0, 1, x0=0), linear_track(1, 1, x0=8)))
    pred = tracks(linear_track(0, 1, x0=4.5), linear_track(1, 1, x0=12))
    m = score(pred, gt)
    assert m["n_pairs"] == 2
    assert m["medae_xy"] == pytest.approx(4.25)  # median of 4 and 4.5


def test_empty_prediction_has_defined_scores():
    gt = as_truth(three_particles())
    m = score(empty_table(TRACK_COLUMNS), gt)
    assert m["t_covered"] == 0.0 and m["n_tracks_over_n_gt"] == 0.0 and m["n_pairs"] == 0
    assert np.isnan(m["medae_xy"]) and np.isnan(m["medae_u"]) and np.isnan(m["skew_xy"])
    assert m["hota"] == 0.0 and m["det_recall"] == 0.0 and m["idf1"] == 0.0
    assert m["isbi_alpha"] == 0.0 and m["isbi_jsc"] == 0.0


def test_percentiles_and_skewness_of_a_known_error_distribution():
    # Five tracks, each offset by a constant: errors 0.1, 0.2, 0.3, 0.4, 2.0 px, 11 instants each.
    offsets = [0.1, 0.2, 0.3, 0.4, 2.0]
    gt = as_truth(tracks(*(linear_track(i, 11, y0=20.0 * i + 10, u=100) for i in range(5))))
    pred = tracks(*(linear_track(i, 11, y0=20.0 * i + 10 + off, u=100) for i, off in enumerate(offsets)))
    m = score(pred, gt)
    errors = np.repeat(offsets, 11)
    assert m["medae_xy"] == pytest.approx(0.3)
    assert m["medae_xy_p25"] == pytest.approx(0.2) and m["medae_xy_p75"] == pytest.approx(0.4)
    mean, std = errors.mean(), errors.std()  # mean 0.6, population std over the 55 errors
    assert m["skew_xy"] == pytest.approx(3 * (mean - 0.3) / std)
    assert m["skew_xy"] > 0  # one large error: right-skewed, as the paper's distributions are


def test_pooling_gives_the_pooled_median_not_the_median_of_medians():
    # Sequence A: 30 pairs with error 0.1. Sequence B: 10 at 0.5 and 10 at 0.9 (its median 0.7).
    # Pooled: 50 errors, 30 of them 0.1 -> median 0.1; the median of medians would be 0.4.
    gt_a = as_truth(linear_track(0, 30, u=100))
    a = evaluate(linear_track(0, 30, u=100, y0=10.1), gt_a, peak_velocity_px_s=PEAK)
    gt_b = as_truth(tracks(linear_track(0, 10, u=100), linear_track(1, 10, y0=50, u=100)))
    b = evaluate(
        tracks(linear_track(0, 10, u=100, y0=10.5), linear_track(1, 10, y0=50.9, u=100)),
        gt_b,
        peak_velocity_px_s=PEAK,
    )
    assert b.metrics["medae_xy"] == pytest.approx(0.7)
    pooled = pool([a, b])
    assert pooled["medae_xy"] == pytest.approx(0.1, rel=1e-6)
    assert pooled["n_pairs"] == 50 and pooled["t_covered"] == 1.0
    assert pooled["n_tracks_over_n_gt"] == 1.0  # (1 + 2) / (1 + 2)


def test_pooling_one_sequence_reproduces_it(rng_scene):
    gt, pred = rng_scene
    s = evaluate(pred, gt, peak_velocity_px_s=PEAK)
    pooled = pool([s])
    for name, value in s.metrics.items():
        assert pooled[name] == pytest.approx(value, rel=1e-6, nan_ok=True), name


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gate_px": 0}, r"gate_px must be > 0; got 0"),
        ({"gate_px": -1}, r"gate_px must be > 0; got -1"),
        ({"eval_dt_s": 0.0}, r"eval_dt_s must be > 0; got 0\.0"),
        ({"peak_velocity_px_s": -600}, r"peak_velocity_px_s must be > 0; got -600"),
        ({"outlier_factor": 0}, r"outlier_factor must be > 0; got 0"),
    ],
)
def test_invalid_parameters(kwargs, message):
    gt = as_truth(linear_track(0, 3))
    with pytest.raises(ValueError, match=message):
        evaluate(linear_track(0, 3), gt, **{"peak_velocity_px_s": PEAK, **kwargs})


def test_missing_columns_and_duplicates_are_refused():
    gt = as_truth(linear_track(0, 3))
    with pytest.raises(ValueError, match=r"tracks is missing column\(s\) \['u', 'v'\]"):
        evaluate(linear_track(0, 3).drop(columns=["u", "v"]), gt, peak_velocity_px_s=PEAK)
    with pytest.raises(ValueError, match=r"repeat an earlier \(track_id, t\) pair"):
        evaluate(tracks(linear_track(0, 3), linear_track(0, 3)), gt, peak_velocity_px_s=PEAK)


def test_empty_ground_truth_has_defined_scores():
    gt = as_truth(linear_track(0, 10), visible=False)  # nothing visible: nothing to find
    m = score(linear_track(1, 10), gt)
    assert m["n_gt_tracks"] == 0 and m["n_pairs"] == 0
    assert np.isnan(m["t_covered"]) and np.isnan(m["n_tracks_over_n_gt"])  # 0 / 0 is undefined
    assert m["det_precision"] == 0.0 and m["hota"] == 0.0
