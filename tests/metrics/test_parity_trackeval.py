"""HOTA, CLEAR and IDF1 agree with TrackEval (the reference implementation) on random scenes."""

import numpy as np
import pytest
from builders import as_truth, linear_track, tracks
from scenes import random_scene
from stella_bench.metrics import evaluate
from stella_bench.metrics.sampling import resample

trackeval = pytest.importorskip("trackeval")

GATE = 5.0
DT = 1e-3


def trackeval_data(pred, gt):
    """TrackEval's per-timestep input built from the same grid samples our metrics use."""
    p, g = resample(pred, DT), resample(gt, DT, visible_only=True)
    steps = np.union1d(p.k, g.k)
    data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": []}
    for k in steps:
        ig, ip = np.flatnonzero(g.k == k), np.flatnonzero(p.k == k)
        d = np.hypot(g.x[ig, None] - p.x[None, ip], g.y[ig, None] - p.y[None, ip])
        data["gt_ids"].append(g.track[ig])
        data["tracker_ids"].append(p.track[ip])
        data["similarity_scores"].append(np.maximum(0.0, 1.0 - d / GATE))
    data.update(
        num_timesteps=len(steps),
        num_gt_ids=g.n_tracks,
        num_tracker_ids=p.n_tracks,
        num_gt_dets=len(g),
        num_tracker_dets=len(p),
    )
    every_step_has_both = all(
        len(a) and len(b) for a, b in zip(data["gt_ids"], data["tracker_ids"], strict=True)
    )
    return data, every_step_has_both


@pytest.mark.parametrize("seed", range(12))
def test_hota_matches_trackeval(seed):
    gt, pred = random_scene(np.random.default_rng(seed))
    ours = evaluate(
        pred, gt, peak_velocity_px_s=600.0, gate_px=GATE, eval_dt_s=DT, outlier_factor=None
    ).metrics
    data, _ = trackeval_data(pred, gt)
    ref = trackeval.metrics.HOTA().eval_sequence(data)
    for name, key in (("hota", "HOTA"), ("deta", "DetA"), ("assa", "AssA"), ("loca", "LocA")):
        assert ours[name] == pytest.approx(float(np.mean(ref[key])), abs=1e-6), name


@pytest.mark.parametrize("seed", range(12))
def test_clear_and_identity_match_trackeval(seed):
    gt, pred = random_scene(np.random.default_rng(seed))
    # A far-away particle tracked over the whole scene puts a truth and a track in every step,
    # where TrackEval's CLEAR bookkeeping is complete (it skips steps lacking either).
    anchor = linear_track(999, 40, x0=1000.0, y0=1000.0)
    gt, pred = tracks(gt, as_truth(anchor)), tracks(pred, anchor)
    ours = evaluate(
        pred, gt, peak_velocity_px_s=600.0, gate_px=GATE, eval_dt_s=DT, outlier_factor=None
    ).metrics
    data, every_step_has_both = trackeval_data(pred, gt)
    assert every_step_has_both
    # TrackEval matches at similarity >= THRESHOLD; ours at d < gate, i.e. similarity > 0.
    config = {"THRESHOLD": 1e-12, "PRINT_CONFIG": False}
    identity = trackeval.metrics.Identity(config).eval_sequence(data)
    assert ours["idf1"] == pytest.approx(identity["IDF1"], abs=1e-9)
    clear = trackeval.metrics.CLEAR(config).eval_sequence(data)
    assert ours["mota"] == pytest.approx(clear["MOTA"], abs=1e-9)
    assert ours["idsw"] == clear["IDSW"] and ours["frag"] == clear["Frag"]
