"""HOTA, CLEAR, IDF1 and ISBI on hand-built cases; each expectation is worked out in the comments."""

import math

import pytest
from builders import as_truth, linear_track, tracks
from stella_bench.metrics import evaluate

PEAK = 600.0
GATE = 5.0


def score(pred, gt):
    return evaluate(pred, gt, peak_velocity_px_s=PEAK, gate_px=GATE).metrics


def test_constant_offset_hota_loca_and_isbi():
    gt = as_truth(tracks(linear_track(0, 101, u=100), linear_track(1, 101, y0=60, u=100)))
    pred = gt[["track_id", "t", "x", "y", "u", "v"]].assign(x=gt["x"] + 0.3)
    m = score(pred, gt)
    # Similarity 1 - 0.3 / 5 = 0.94: matched at alpha 0.05 .. 0.90 (18 alphas, HOTA_a = 1), not at
    # 0.95 (HOTA_a = 0, and LocA_a = 1 by TrackEval's convention for no true positive).
    assert m["hota"] == pytest.approx(18 / 19)
    assert m["deta"] == pytest.approx(18 / 19) and m["assa"] == pytest.approx(18 / 19)
    assert m["loca"] == pytest.approx((18 * 0.94 + 1) / 19)
    # ISBI: every point contributes min(0.3, 5) instead of 5: alpha = 1 - 0.3 / 5 = beta.
    assert m["isbi_alpha"] == pytest.approx(0.94) and m["isbi_beta"] == pytest.approx(0.94)
    assert m["isbi_jsc"] == 1.0 and m["isbi_jsc_theta"] == 1.0
    assert m["isbi_rmse"] == pytest.approx(0.3)
    assert m["mota"] == 1.0 and m["idf1"] == 1.0 and m["idsw"] == 0


def test_a_true_track_predicted_as_two_halves():
    gt = as_truth(linear_track(0, 101, u=100))  # 101 instants
    pred = tracks(linear_track(5, 51, u=100), linear_track(6, 50, x0=10 + 100 * 0.051, u=100, k0=51))
    m = score(pred, gt)
    assert m["idsw"] == 1  # the true track's partner changes from 5 to 6 once
    assert m["frag"] == 0  # matched at every instant: never interrupted
    assert m["mota"] == pytest.approx(1 - 1 / 101)  # FN = FP = 0, IDSW = 1
    assert m["idf1"] == pytest.approx(2 * 51 / (101 + 101))  # the true track keeps the longer half
    # ISBI: pairing with track 5 saves 5 px at 51 instants; track 6 is spurious.
    # d(X, dummy) = 5 * 101 = 505; d(X, Y) = 505 - 255 = 250; d(Y-bar, dummy) = 5 * 50 = 250.
    assert m["isbi_alpha"] == pytest.approx(1 - 250 / 505)
    assert m["isbi_beta"] == pytest.approx((505 - 250) / (505 + 250))
    assert m["isbi_jsc"] == pytest.approx(51 / (101 + 101 - 51))
    assert m["isbi_jsc_theta"] == pytest.approx(1 / (1 + 2 - 1))
    # HOTA: both halves match at every alpha (d = 0); A = 51 / (101 + 51 - 51) and 50 / (101 + 50 - 50).
    ass_a = (51 * 51 / 101 + 50 * 50 / 101) / 101
    assert m["assa"] == pytest.approx(ass_a) and m["deta"] == 1.0
    assert m["hota"] == pytest.approx(math.sqrt(ass_a))


def test_interrupted_track_counts_one_fragmentation():
    # The prediction strays 20 px off at instants 10 .. 19 (gaps in a track would be interpolated
    # over, so an interruption must be a real departure), then comes back.
    gt = as_truth(linear_track(0, 30, u=100))
    pred = linear_track(4, 30, u=100)
    away = (pred["t"] > 0.0095) & (pred["t"] < 0.0195)
    pred.loc[away, "y"] += 20.0
    m = score(pred, gt)
    assert m["frag"] == 1 and m["idsw"] == 0
    assert m["mota"] == pytest.approx(1 - (10 + 10) / 30)  # 10 misses and 10 false positives


def test_identity_swap_of_far_apart_tracks():
    # Truth 0 along y = 10, truth 1 along y = 200 (far apart). Prediction A follows truth 0 for
    # instants 0 .. 50 and truth 1 for 51 .. 100; B the other way round.
    n, half = 101, 51
    t0, t1 = linear_track(0, n, u=100), linear_track(1, n, y0=200, u=100)
    a = tracks(t0.iloc[:half], t1.iloc[half:]).assign(track_id=7)
    b = tracks(t1.iloc[:half], t0.iloc[half:]).assign(track_id=8)
    gt = as_truth(tracks(t0, t1))
    m = score(tracks(a, b), gt)
    # Paper metrics see a perfect prediction.
    assert m["medae_xy"] == 0.0 and m["medae_u"] == 0.0 and m["t_covered"] == 1.0
    assert m["n_tracks_over_n_gt"] == 1.0
    # CLEAR counts one switch per true track: 0 goes 7 -> 8, 1 goes 8 -> 7.
    assert m["idsw"] == 2 and m["mota"] == pytest.approx(1 - 2 / 202)
    # IDF1: best pairing (0, 7), (1, 8) with 51 + 51 shared instants: 2 * 102 / 404.
    assert m["idf1"] == pytest.approx(204 / 404)
    # AssA: pairs (0,7), (1,8) share 51 instants, (0,8), (1,7) share 50; each track has 101.
    ass_a = (2 * 51 * 51 / (202 - 51) + 2 * 50 * 50 / (202 - 50)) / 202
    assert m["assa"] == pytest.approx(ass_a) and m["hota"] == pytest.approx(math.sqrt(ass_a))


def test_two_particles_crossing_with_swapped_identities():
    # Truth 0 moves right from x = 0, truth 1 left from x = 10, both on y = 10; they meet at 50 ms.
    # The swapped prediction turns back at the meeting point, each half on the other's path.
    n = 101
    right, left = linear_track(0, n, x0=0.0, u=100), linear_track(1, n, x0=10.0, u=-100)
    gt = as_truth(tracks(right, left))
    correct = tracks(right.assign(track_id=5), left.assign(track_id=6))
    swapped = tracks(
        tracks(right.iloc[:51], left.iloc[51:]).assign(track_id=5),
        tracks(left.iloc[:51], right.iloc[51:]).assign(track_id=6),
    )
    good, bad = score(correct, gt), score(swapped, gt)
    for name in ("medae_xy", "medae_u", "t_covered", "n_tracks_over_n_gt"):
        assert bad[name] == good[name], name  # the paper's metrics cannot see identities
    assert bad["idsw"] == 2 and good["idsw"] == 0  # one switch for each of the two true tracks
    assert bad["idf1"] < good["idf1"] == 1.0
    assert bad["assa"] < good["assa"] == 1.0


def test_spurious_track_lowers_beta_and_jsc_but_not_alpha():
    gt = as_truth(linear_track(0, 101, u=100))
    pred = tracks(linear_track(0, 101, u=100), linear_track(9, 20, y0=300))
    m = score(pred, gt)
    assert m["isbi_alpha"] == 1.0
    assert m["isbi_beta"] == pytest.approx(505 / (505 + 5 * 20))
    assert m["isbi_jsc"] == pytest.approx(101 / (101 + 121 - 101))
    assert m["isbi_jsc_theta"] == pytest.approx(1 / 2)
    assert m["det_precision"] == pytest.approx(101 / 121) and m["det_recall"] == 1.0


def test_isbi_pairs_a_track_only_when_it_beats_the_dummy():
    # Truth: instants 0 .. 99. The prediction is 1 px off at instants 0, 1 and 20 px off at 2 .. 99.
    # Against the dummy (5 px per true instant) pairing saves 2 * (5 - 1) = 8 and costs nothing
    # elsewhere (min(20, 5) = 5 either way): paired, alpha = 8 / 500.
    gt = as_truth(linear_track(0, 100, u=100))
    near = linear_track(3, 2, u=100, y0=11)
    far = linear_track(3, 98, u=100, y0=30, k0=2)
    m = score(tracks(near, far), gt)
    assert m["isbi_jsc_theta"] == 1.0
    assert m["isbi_alpha"] == pytest.approx(8 / 500)
    # The same track running on for 300 instants after the truth ends: pairing would add 5 px for
    # each of them (300 * 5 > 8), so the truth takes its dummy and the track is spurious.
    beyond = linear_track(3, 300, u=100, y0=30, k0=100)
    m = score(tracks(near, far, beyond), gt)
    assert m["isbi_jsc_theta"] == 0.0 and m["isbi_alpha"] == 0.0
