import numpy as np
import pandas as pd
import pytest

from stella_bench.data.schema import (
    CLUSTER_COLUMNS,
    GROUND_TRUTH_COLUMNS,
    TRACK_COLUMNS,
    empty_table,
    validate_clusters,
    validate_ground_truth,
    validate_tracks,
)


def tracks(**overrides):
    df = pd.DataFrame(
        {
            "track_id": np.array([0, 0, 1], np.int64),
            "t": [0.0, 0.001, 0.0],
            "x": [1.0, 1.1, 5.0],
            "y": [2.0, 2.0, 3.0],
            "u": [100.0, 100.0, 0.0],
            "v": [0.0, 0.0, 0.0],
        }
    )
    for name, values in overrides.items():
        df[name] = values
    return df


def clusters(kind=("events", "events", "points")):
    return pd.DataFrame(
        {
            "cluster_id": np.array([0, 0, 1], np.int64),
            "t": [0.0, 0.0, 0.001],
            "x": [1.0, 2.0, 3.0],
            "y": [1.0, 1.0, 1.0],
            "weight": [1.0, 1.0, 2.0],
            "kind": list(kind),
        }
    )


def test_every_column_declares_dtype_and_unit_of_the_conventions():
    units = {c.name: c.unit for c in GROUND_TRUTH_COLUMNS}
    assert units["t"] == "s" and units["x"] == "px" and units["u"] == "px/s" and units["sigma_px"] == "px"
    assert [c.name for c in GROUND_TRUTH_COLUMNS[: len(TRACK_COLUMNS)]] == [c.name for c in TRACK_COLUMNS]
    assert all(c.description for c in (*GROUND_TRUTH_COLUMNS, *CLUSTER_COLUMNS))


def test_valid_tables_pass_and_come_back_unchanged(ground_truth):
    df = tracks()
    assert validate_tracks(df) is df
    assert validate_ground_truth(ground_truth) is ground_truth
    assert validate_clusters(clusters()) is not None


def test_empty_tables_are_valid_and_typed():
    for columns, validate in (
        (TRACK_COLUMNS, validate_tracks),
        (GROUND_TRUTH_COLUMNS, validate_ground_truth),
        (CLUSTER_COLUMNS, validate_clusters),
    ):
        df = empty_table(columns)
        assert len(df) == 0
        validate(df)
    assert empty_table(TRACK_COLUMNS)["track_id"].dtype == np.int64


def test_extra_columns_are_allowed():
    validate_tracks(tracks(score=[1, 2, 3]))


def test_missing_column_is_named():
    with pytest.raises(ValueError, match=r"tracks is missing column\(s\) \['u', 'v'\]"):
        validate_tracks(tracks().drop(columns=["u", "v"]))


def test_wrong_dtype_is_named():
    with pytest.raises(ValueError, match=r"tracks\.track_id must have dtype int64 \(no unit\); got float64"):
        validate_tracks(tracks(track_id=[0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match=r"tracks\.x must have dtype float64 \(px\); got float32"):
        validate_tracks(tracks(x=np.array([1, 2, 3], np.float32)))


def test_non_finite_rows_are_counted():
    with pytest.raises(ValueError, match=r"tracks\.y: 2 of 3 rows are NaN or infinite; first at row 1"):
        validate_tracks(tracks(y=[0.0, np.nan, np.inf]))


def test_duplicate_track_and_time_is_refused():
    with pytest.raises(
        ValueError, match=r"tracks: 1 of 3 rows repeat an earlier \(track_id, t\) pair; first at row 1"
    ):
        validate_tracks(tracks(t=[0.0, 0.0, 0.0]))


@pytest.mark.parametrize(
    ("track_id", "t", "first"),
    [
        ([0, 0, 1], [0.0, 0.0, 0.0], 1),  # sorted by (id, t), a time repeated within track 0
        ([1, 0, 1], [0.5, 0.0, 0.5], 2),  # not sorted: the repeat comes later
        ([0, 1, 0], [0.0, 0.0, 0.0], 2),
    ],
)
def test_a_repeated_pair_is_found_whether_or_not_rows_are_sorted(track_id, t, first):
    with pytest.raises(
        ValueError, match=rf"1 of 3 rows repeat an earlier \(track_id, t\) pair; first at row {first}"
    ):
        validate_tracks(tracks(track_id=np.array(track_id, np.int64), t=t))


def test_sorted_rows_without_repeats_pass():
    validate_tracks(tracks(track_id=np.array([0, 0, 2], np.int64), t=[0.0, 0.001, 0.0]))


def test_ground_truth_needs_its_own_columns():
    with pytest.raises(
        ValueError, match=r"ground_truth is missing column\(s\) \['z', 'w', 'sigma_px', 'peak', 'visible'\]"
    ):
        validate_ground_truth(tracks())


def test_a_ground_truth_read_for_scoring_is_checked_on_its_scored_columns():
    from stella_bench.data.schema import SCORED_GROUND_TRUTH_COLUMNS

    scored = SCORED_GROUND_TRUTH_COLUMNS
    validate_ground_truth(tracks().assign(visible=True), scored)  # no z, w, sigma_px, peak: fine
    with pytest.raises(ValueError, match=r"ground_truth is missing column\(s\) \['visible'\]"):
        validate_ground_truth(tracks(), scored)


def test_ground_truth_visible_must_be_bool(ground_truth):
    ground_truth["visible"] = ground_truth["visible"].astype(np.int64)
    with pytest.raises(ValueError, match=r"ground_truth\.visible must have dtype bool"):
        validate_ground_truth(ground_truth)


def test_cluster_kind_is_checked_and_event_clusters_may_repeat_times():
    validate_clusters(clusters())  # cluster 0 has two events at the same t: allowed
    with pytest.raises(
        ValueError,
        match=r"clusters\.kind: 1 of 3 rows are not one of \['events', 'points'\]; "
        r"first at row 2 \(kind='blob'\)",
    ):
        validate_clusters(clusters(kind=("events", "points", "blob")))


@pytest.mark.parametrize(
    ("kinds", "categories", "first", "shown"),
    [
        (("events", "blob", "blob"), ("events", "points", "blob"), 1, "'blob'"),  # a category not allowed
        (("points", "events", None), ("events", "points"), 2, "nan"),  # a missing value (code -1)
        (("blob", "events", "points"), ("blob", "events", "points", "unused"), 0, "'blob'"),
    ],
)
def test_a_categorical_kind_is_checked_row_by_row(kinds, categories, first, shown):
    # The detectors hand a categorical kind column; its rows are checked through the codes.
    table = clusters().assign(kind=pd.Categorical(list(kinds), categories=list(categories)))
    bad = sum(k not in ("events", "points") for k in kinds)
    with pytest.raises(ValueError, match=rf"{bad} of 3 rows .* first at row {first} \(kind={shown}\)"):
        validate_clusters(table)
    allowed = pd.Categorical(["events", "events", "points"], categories=["points", "events", "x"])
    validate_clusters(clusters().assign(kind=allowed))


def test_not_a_dataframe():
    with pytest.raises(ValueError, match="tracks must be a pandas DataFrame; got dict"):
        validate_tracks({"track_id": [1]})
