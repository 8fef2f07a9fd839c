"""One kit every registered detector, tracker, filter and pipeline runs (the registry is the list of
cases)."""

import dataclasses

import numpy as np
import pytest

from stella_bench.data.events import EventStream
from stella_bench.data.schema import CLUSTER_COLUMNS, empty_table
from stella_bench.grid.conformance import (
    check_filter,
    check_pipeline,
    check_sharing,
    noise_events,
    spot_sequence,
)
from stella_bench.grid.plugins import INPUTS, Detector, Tracker
from stella_bench.grid.registry import DETECTORS, FILTERS, PIPELINES, TRACKERS
from stella_bench.grid.runner import available_names

from .conftest import HEIGHT, WIDTH

#: Every registered detector that can run here (without torch, the learned ones cannot; their own
#: test says so).
RUNNABLE = available_names(DETECTORS)


@pytest.fixture(scope="module")
def spot_clusters(one_spot):
    events, _ = one_spot
    return {name: DETECTORS.get(name)().run(events) for name in RUNNABLE}


@pytest.mark.parametrize("name", RUNNABLE)
def test_detector_declares_itself(name):
    cls = DETECTORS.get(name)
    assert issubclass(cls, Detector) and cls.name == name and cls.description
    assert dataclasses.is_dataclass(cls.Params)
    for field in cls.describe():
        assert field["description"] and "unit" in field, field


@pytest.mark.parametrize("name", TRACKERS.names())
def test_tracker_declares_itself(name):
    cls = TRACKERS.get(name)
    assert issubclass(cls, Tracker) and cls.name == name and cls.description
    for field in cls.describe():
        assert field["description"] and "unit" in field, field


@pytest.mark.parametrize("name", RUNNABLE)
def test_detector_finds_one_cluster_per_spot(name, spot_clusters, two_spots):
    assert spot_clusters[name]["cluster_id"].nunique() == 1
    assert DETECTORS.get(name)().run(two_spots)["cluster_id"].nunique() == 2


@pytest.mark.parametrize("name", RUNNABLE)
def test_detector_on_empty_and_noise_only_streams(name):
    detector = DETECTORS.get(name)()
    assert len(detector.run(EventStream.empty(WIDTH, HEIGHT))) == 0
    # 3000 events scattered over 100 ms: no particle anywhere (the public kit's stream, 128 x 64 px)
    assert detector.run(noise_events())["cluster_id"].nunique() <= 1


@pytest.mark.parametrize("name", RUNNABLE)
def test_crossing_spots_do_not_merge_into_one_track(name, crossing_spots):
    clusters = DETECTORS.get(name)().run(crossing_spots)
    assert clusters["cluster_id"].nunique() >= 2
    # Once the spots are apart again, no cluster holds events of both at the same time. (Which
    # path a cluster continues after the crossing is the matcher's business: an identity swap is
    # allowed, a merge is not.)
    x, y, t = clusters["x"].to_numpy(), clusters["y"].to_numpy(), clusters["t"].to_numpy()
    apart = np.abs(t - 0.06) > 0.015  # 7.5 px or more from the crossing point
    horizontal = np.abs(y - 32) < 4
    vertical = np.abs(x - 64) < 4
    window = np.floor(t / 2e-3).astype(int)
    for (_, _), rows in clusters[apart].groupby([clusters["cluster_id"][apart], window[apart]]):
        idx = rows.index.to_numpy()
        assert horizontal[idx].all() or vertical[idx].all()


# ON events lead this spot by about 1.3 px. With the default beta (1.2) the correction leaves
# 0.05 px (Kalman, hybrids) to 0.10 px (the smoothers, which estimate the centroid of all of a
# window's events) on the event detectors' clusters; with STELLA's 0.8 the smoothers kept
# 0.51-0.52 px, above this test's 0.5 px.
def _tracker_cases():
    for detector in RUNNABLE:
        for tracker in TRACKERS.names():
            yield pytest.param(tracker, detector, id=f"{detector}-{tracker}")


@pytest.mark.parametrize(("tracker", "detector"), list(_tracker_cases()))
def test_tracker_follows_the_spot(tracker, detector, spot_clusters, one_spot):
    events, speed = one_spot
    clusters = spot_clusters[detector]
    # ON events lead the spot, and so do positions taken from them (the image detector's regions
    # too): the correction is on, using the events every detector keeps with its clusters. A
    # detector trained on the ground truth (`corrects_lead`) has learnt that lead already.
    options = {"correction": not DETECTORS.get(detector).corrects_lead}
    tracks = TRACKERS.get(tracker)(**options).run(clusters, events)
    x_true = 10.0 + speed * tracks["t"]
    inside = (x_true > 20) & (x_true < 80)  # away from where the spot enters and leaves
    error = np.hypot(tracks["x"][inside] - x_true[inside], tracks["y"][inside] - 30.0)
    assert inside.sum() > 20
    assert np.median(error) < 0.5
    assert np.median(np.abs(tracks["u"][inside] - speed)) < 0.02 * speed
    assert np.median(np.abs(tracks["v"][inside])) < 0.02 * speed


@pytest.mark.parametrize("name", TRACKERS.names())
def test_tracker_gives_the_same_tracks_in_a_grid_cell_that_shares_its_tables(name, spot_clusters, one_spot):
    events, _ = one_spot
    tracker = TRACKERS.get(name)()
    clusters = spot_clusters["dbscan"]
    check_sharing(tracker, clusters, events, tracker.run(clusters, events))


@pytest.mark.parametrize("name", TRACKERS.names())
def test_tracker_on_no_clusters(name):
    assert len(TRACKERS.get(name)().run(empty_table(CLUSTER_COLUMNS), None)) == 0


@pytest.mark.parametrize("name", [*RUNNABLE, *TRACKERS.names()])
def test_a_wrong_parameter_name_or_type_is_named(name):
    cls = DETECTORS.get(name) if name in DETECTORS else TRACKERS.get(name)
    with pytest.raises(
        ValueError, match=rf"{cls.kind} '{name}' has no parameter\(s\) \['dtt_s'\]; valid: dt_s"
    ):
        cls(dtt_s=1.0)
    with pytest.raises(
        ValueError, match=rf"{cls.kind} '{name}' parameter 'dt_s' must be a number; got 'fast'"
    ):
        cls(dt_s="fast")
    with pytest.raises(ValueError, match=r"dt_s must be > 0; got -1\.0"):
        cls(dt_s=-1)


@pytest.mark.slow
@pytest.mark.parametrize("name", available_names(PIPELINES))
def test_pipeline_passes_the_public_kit(name):
    """Declaration, nothing where no particle is, one spot followed in one track (0.5 px, 5 %),
    two spots kept apart: on the inputs it declares."""
    check_pipeline(PIPELINES.get(name))


@pytest.mark.parametrize("name", available_names(PIPELINES))
def test_pipeline_names_a_wrong_parameter_and_a_missing_input(name):
    cls = PIPELINES.get(name)
    with pytest.raises(ValueError, match=rf"pipeline '{name}' has no parameter\(s\) \['no_such'\]"):
        cls(no_such=1.0)
    lacking = [i for i in INPUTS if i not in cls.inputs] or []
    if cls.inputs != tuple(INPUTS):  # a sequence holding only what it does not read
        sequence = spot_sequence(10.0, 30.0, 500.0, 0.02, inputs=lacking)
        with pytest.raises(ValueError, match=rf"pipeline '{name}' needs .* sequence 'spots' lacks it"):
            cls().run(sequence)


def test_filters_are_registered():
    assert {"track-quality", "uod"} <= set(FILTERS.names())


@pytest.mark.parametrize("name", FILTERS.names())
def test_filter_passes_the_public_kit(name):
    """Declaration, no rows from no tracks, a field in uniform motion kept whole, rows of its input
    only and unchanged."""
    check_filter(FILTERS.get(name))
