"""Objectives are metrics with the direction their spec declares; N_tracks/N_GT is its distance from 1."""

import math

import pytest

from stella_bench.tuning.objectives import nondominated, objective_values, parse_objectives


def test_each_metric_is_optimised_in_its_own_direction():
    hota, xy, n = parse_objectives("hota, medae_xy,n_tracks_over_n_gt")
    assert (hota.direction, xy.direction, n.direction) == ("maximize", "minimize", "minimize")
    assert n.value({"n_tracks_over_n_gt": 1.3}) == pytest.approx(0.3)
    assert n.value({"n_tracks_over_n_gt": 0.8}) == pytest.approx(0.2)  # too few tracks is as bad
    assert n.text == "minimize |n_tracks_over_n_gt - 1|"


def test_an_undefined_objective_fails_the_trial_rather_than_rank_it():
    objectives = parse_objectives("hota,medae_xy")
    assert objective_values(objectives, {"hota": 0.5, "medae_xy": math.nan}) is None
    assert objective_values(objectives, {"hota": 0.5, "medae_xy": 0.2}) == [0.5, 0.2]


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("hotta", "'hotta' is not a registered metric"),
        ("n_pairs", "'n_pairs' has no direction"),
        ("hota,hota", "named twice"),
        (" , ", "at least one metric"),
    ],
)
def test_a_bad_objective_is_refused_in_one_line(text, says):
    with pytest.raises(ValueError, match=says) as info:
        parse_objectives(text)
    assert "\n" not in str(info.value)


def test_the_pareto_front_keeps_exactly_the_rows_no_other_row_beats_everywhere():
    objectives = parse_objectives("t_covered,medae_xy,n_tracks_over_n_gt")
    rows = [
        {"t_covered": 0.90, "medae_xy": 0.10, "n_tracks_over_n_gt": 1.3},  # front: best position
        {"t_covered": 0.95, "medae_xy": 0.40, "n_tracks_over_n_gt": 1.3},  # front: best coverage
        {"t_covered": 0.89, "medae_xy": 0.20, "n_tracks_over_n_gt": 1.4},  # beaten by row 0 everywhere
        {"t_covered": 0.80, "medae_xy": 0.50, "n_tracks_over_n_gt": 0.95},  # front: |N - 1| smallest
        {"t_covered": 0.80, "medae_xy": 0.50, "n_tracks_over_n_gt": 1.05},  # ties row 3 (|N - 1| = 0.05)
        {"t_covered": math.nan, "medae_xy": 0.05, "n_tracks_over_n_gt": 1.0},  # scored nothing: never on it
    ]
    assert nondominated(objectives, rows) == [True, True, False, True, True, False]


def test_an_empty_table_has_an_empty_front():
    assert nondominated(parse_objectives("hota"), []) == []
