"""What a leaderboard row is: a method's kind, label and stage columns, and the older records and
boards (a pipeline stored as tracker 'pipeline', a submission as tracker 'external') read alike."""

from __future__ import annotations

import pandas as pd
import pytest

from stella_bench.grid.method import METHOD_COLUMNS, Method, upgrade_board
from stella_bench.reports.compare import parse_method, parse_pair


def test_a_chain_is_named_by_its_stages_and_the_other_kinds_by_themselves():
    chain = Method.chain("pixelwise", "kalman-rts", ["quality", "uod"])
    assert chain.label == "pixelwise+kalman-rts+quality+uod" and chain.stages == (
        "pixelwise",
        "kalman-rts",
        "quality",
        "uod",
    )
    assert chain.columns() == {
        "method": "pixelwise+kalman-rts+quality+uod",
        "kind": "chain",
        "detector": "pixelwise",
        "tracker": "kalman-rts",
        "filters": "quality+uod",
    }
    assert Method.chain("dbscan", "kalman").columns()["filters"] == ""
    # No stand-in in a stage column: a pipeline or a submission has none of them.
    for method, kind in ((Method.pipeline("trackpy"), "pipeline"), (Method.submission("mine"), "submission")):
        assert method.columns() == {
            "method": method.label,
            "kind": kind,
            "detector": "",
            "tracker": "",
            "filters": "",
        }
        assert method.stages == (method.label,)


def test_a_method_refuses_what_is_not_one():
    with pytest.raises(ValueError, match="kind must be one of chain, pipeline, submission; got 'pair'"):
        Method("pair", "a+b")
    with pytest.raises(ValueError, match="non-empty labels"):
        Method.chain("dbscan", "")
    with pytest.raises(ValueError, match="a pipeline method has no detector"):
        Method("pipeline", "trackpy", detector="dbscan")


@pytest.mark.parametrize(
    ("record", "expected"),
    [
        (
            {"kind": "cell", "detector_label": "dbscan", "tracker_label": "kalman"},
            Method.chain("dbscan", "kalman"),
        ),
        (
            {"kind": "pipeline", "detector_label": "trackpy", "tracker_label": "pipeline"},
            Method.pipeline("trackpy"),
        ),
        (
            {"kind": "external", "detector_label": "mine", "tracker_label": "external"},
            Method.submission("mine"),
        ),
    ],
    ids=["chain", "pipeline", "submission"],
)
def test_a_record_of_either_form_names_the_same_method(record, expected):
    assert Method.from_record(record) == expected
    assert Method.from_record({"method": expected.record()}) == expected


def test_a_record_without_a_method_is_refused():
    with pytest.raises(ValueError, match="names no method"):
        Method.from_record({"kind": "cell", "detector_label": "dbscan"})


def test_an_older_board_reads_in_todays_columns():
    old = pd.DataFrame(
        {
            "dataset": ["abc-ci"] * 3,
            "split": ["all"] * 3,
            "detector": ["dbscan", "trackpy", "mine"],
            "tracker": ["kalman", "pipeline", "external"],
            "input": ["events", "frames 700 Hz, 79.6 us", "tracks file"],
            "hota": [0.8, 0.7, 1.0],
        }
    )
    new = upgrade_board(old)
    assert list(new.columns) == ["dataset", "split", *METHOD_COLUMNS, "input", "hota"]
    assert new["method"].tolist() == ["dbscan+kalman", "trackpy", "mine"]
    assert new["kind"].tolist() == ["chain", "pipeline", "submission"]
    assert new["tracker"].tolist() == ["kalman", "", ""] and new["detector"].tolist() == ["dbscan", "", ""]
    assert new["hota"].tolist() == [0.8, 0.7, 1.0]
    assert upgrade_board(new) is new  # today's board: unchanged


def test_a_method_on_the_command_line():
    assert parse_method("pixelwise+kalman-rts") == Method.chain("pixelwise", "kalman-rts")
    assert parse_method("pixelwise+kalman+quality") == Method.chain("pixelwise", "kalman", ["quality"])
    assert parse_method("trackpy") == Method.pipeline("trackpy")  # a registered pipeline
    assert parse_method("mine") == Method.submission("mine")
    # The older forms.
    assert parse_method("dbscan/kalman") == Method.chain("dbscan", "kalman")
    assert parse_method("trackpy/pipeline") == Method.pipeline("trackpy")
    assert parse_method("mine/external") == Method.submission("mine")
    assert parse_pair("dbscan+kalman") == ("dbscan", "kalman")
    for bad in ("dbscan+", "+kalman", "", "a/"):
        with pytest.raises(ValueError, match="--baseline must be DETECTOR\\+TRACKER"):
            parse_method(bad)
    with pytest.raises(ValueError, match="--pair must be DETECTOR\\+TRACKER; got 'trackpy'"):
        parse_pair("trackpy", "--pair")
