"""What a study searches for a registered pair: the declared ranges less the --set ones, and the
tracker's output interval tied to the detector's window."""

import pytest

from stella_bench.tuning.study import _trial_specs, chain_stages, plan_space


def test_the_declared_ranges_less_the_set_parameters_are_searched():
    space, follows = plan_space("dbscan", "kalman", {("tracker", "kalman"): {"q_velocity": 500.0}})
    assert {"eps_px", "min_samples", "dt_s"} <= set(space["detector"])
    assert "on_only" not in space["detector"]  # declared without a range: held fixed
    assert "q_velocity" not in space["tracker"] and "q_acceleration" in space["tracker"]
    assert "dt_s" not in space["tracker"] and follows


@pytest.mark.parametrize(
    ("sets", "expected_dt_s"),
    [
        ({}, 1.5e-3),  # the detector's tuned window
        ({("detector", "dbscan"): {"dt_s": 1e-3}}, 1e-3),  # or its set one
    ],
)
def test_the_tracker_interval_follows_the_detector_window(sets, expected_dt_s):
    _, follows = plan_space("dbscan", "kalman", sets)
    tuned = {"detector.eps_px": 3.0, "detector.min_samples": 5}
    if not sets:
        tuned["detector.dt_s"] = 1.5e-3
    det, trk = _trial_specs(tuned, chain_stages("dbscan", "kalman"), sets, follows)
    assert trk["dt_s"] == det["dt_s"] == expected_dt_s


def test_a_set_tracker_interval_is_kept():
    sets = {("tracker", "kalman"): {"dt_s": 4e-3}}
    _, follows = plan_space("dbscan", "kalman", sets)
    det, trk = _trial_specs({"detector.dt_s": 1e-3}, chain_stages("dbscan", "kalman"), sets, follows)
    assert not follows and trk["dt_s"] == 4e-3 and det["dt_s"] == 1e-3


def test_nothing_to_tune_is_refused(tmp_path):
    space = tmp_path / "space.json"
    import json

    from stella_bench.grid.registry import DETECTORS, TRACKERS
    from stella_bench.grid.search_space import declared_space

    held = {
        "detector": {k: None for k in declared_space(DETECTORS.get("dbscan").Params)},
        "tracker": {k: None for k in declared_space(TRACKERS.get("kalman").Params)},
    }
    space.write_text(json.dumps(held))
    with pytest.raises(ValueError, match="nothing to tune: dbscan and kalman declare no parameter ranges"):
        plan_space("dbscan", "kalman", {}, space)
