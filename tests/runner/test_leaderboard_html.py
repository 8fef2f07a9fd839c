"""The HTML board folds a ``-corr`` row into its plain twin where every shown value is equal."""

import math

import pandas as pd

from stella_bench.reports.html import fold_corr_twins


def _table(rows):
    return pd.DataFrame(rows, columns=["detector", "tracker", "medae_xy", "hota", "status"])


def test_an_identical_corr_twin_is_folded_and_a_different_one_kept():
    table = _table(
        [
            ("recurrent", "kalman", 0.2, 0.9, "ok"),
            ("recurrent", "kalman-corr", 0.2, 0.9, "ok"),  # a point detector: nothing to correct
            ("dbscan", "kalman-corr", 0.3, 0.8, "ok"),
            ("dbscan", "kalman", 1.4, 0.7, "ok"),  # the ON-event lead: the correction moved it
            ("image", "spline-corr", math.nan, 0.5, "ok"),
            ("image", "spline", math.nan, 0.5, "ok"),  # NaN equals NaN here
        ]
    )
    folded = fold_corr_twins(table, ["medae_xy", "hota", "status"])
    assert folded["tracker"].tolist() == [
        "kalman (= kalman-corr)",
        "kalman-corr",
        "kalman",
        "spline (= spline-corr)",
    ]
    assert folded["detector"].tolist() == ["recurrent", "dbscan", "dbscan", "image"]


def test_a_corr_row_without_its_plain_twin_stays():
    table = _table([("pixelwise", "kalman-rts-corr", 0.4, 0.8, "ok")])
    assert fold_corr_twins(table, ["medae_xy", "hota"])["tracker"].tolist() == ["kalman-rts-corr"]
