"""The HTML board folds a ``-corr`` row into its plain twin where every shown value is equal."""

import math

import pandas as pd

from stella_bench.grid.method import Method
from stella_bench.reports.html import fold_corr_twins


def _table(rows):
    """Chains (detector, tracker, values...) as board rows, with their method columns."""
    records = [
        {**Method.chain(d, t).columns(), "medae_xy": x, "hota": h, "status": s} for d, t, x, h, s in rows
    ]
    return pd.DataFrame(records)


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
    assert folded["method"].tolist() == [
        "recurrent+kalman (= kalman-corr)",
        "dbscan+kalman-corr",
        "dbscan+kalman",
        "image+spline (= spline-corr)",
    ]


def test_a_pipeline_is_never_folded():
    table = pd.concat(
        [
            _table([("dbscan", "kalman", 0.3, 0.8, "ok")]),
            pd.DataFrame([Method.pipeline("trackpy-corr").columns()]),
        ]
    )
    assert fold_corr_twins(table, ["medae_xy", "hota"])["method"].tolist() == [
        "dbscan+kalman",
        "trackpy-corr",
    ]


def test_a_corr_row_without_its_plain_twin_stays():
    table = _table([("pixelwise", "kalman-rts-corr", 0.4, 0.8, "ok")])
    assert fold_corr_twins(table, ["medae_xy", "hota"])["method"].tolist() == ["pixelwise+kalman-rts-corr"]
