"""The public conformance kit (`stella_bench.grid.conformance`) passes the built-ins and catches a
detector that breaks the contract (one that leaves linking to the tracker)."""

import numpy as np
import pytest
from stella_bench.baselines.dbscan import DbscanDetector

from stella_bench.grid.conformance import check_detector, check_pipeline, check_tracker
from stella_bench.grid.registry import TRACKERS


def test_the_kit_passes_a_built_in_pair():
    check_detector(DbscanDetector)
    check_tracker(TRACKERS.get("kalman"), DbscanDetector(), correction=True)


class Unlinked(DbscanDetector):
    """Gives every window's cluster a new id: it leaves linking to the tracker."""

    name = "unlinked"
    description = "dbscan without linking"

    def _detect(self, events):
        clusters = super()._detect(events)
        window = np.floor(clusters["t"].to_numpy() / self.params.dt_s).astype(np.int64)
        return clusters.assign(cluster_id=clusters["cluster_id"].to_numpy() * 100_000 + window)


def test_the_kit_names_a_detector_that_does_not_link():
    with pytest.raises(
        AssertionError, match="a detector links its windows' clusters into one id per particle"
    ):
        check_detector(Unlinked)


@pytest.mark.slow
def test_the_kit_passes_the_trackpy_pipeline_and_names_one_that_fragments():
    from stella_bench.baselines.trackpy_ptv import TrackpyPipeline

    check_pipeline(TrackpyPipeline)

    class Fragmenting(TrackpyPipeline):
        """Starts a new track every 10 frames: it does not link."""

        name = "fragmenting"

        def _track(self, sequence):
            tracks = super()._track(sequence)
            frame = np.rint(tracks["t"].to_numpy() * sequence.camera_attrs["rate_hz"]).astype(np.int64)
            return tracks.assign(track_id=tracks["track_id"].to_numpy() * 1000 + frame // 10)

    with pytest.raises(AssertionError, match=r"one spot crossing for 160 ms gave [0-9]+ tracks"):
        check_pipeline(Fragmenting)


def _with_eps_range(search):
    from dataclasses import dataclass

    from stella_bench.baselines.dbscan import DbscanParams

    from stella_bench.grid.plugins import param

    @dataclass(frozen=True)
    class Params(DbscanParams):
        eps_px: float = param(4.0, "px", "DBSCAN neighbourhood radius", search=search)

    return type("Ranged", (DbscanDetector,), {"name": "ranged", "Params": Params})


@pytest.mark.parametrize(
    ("low", "high", "says"),
    [
        (5.0, 8.0, r"default 4.0 of 'eps_px' lies outside its range 5.0..8.0"),
        (-1.0, 8.0, r"eps_px=-1.0, an end of its tuning range, is refused: eps_px must be > 0"),
    ],
)
def test_the_kit_names_a_tuning_range_that_misses_the_default_or_breaks_the_plugin(low, high, says):
    from stella_bench.grid.plugins import Range

    with pytest.raises(AssertionError, match=says):
        check_detector(_with_eps_range(Range(low, high)))


def test_the_kit_names_a_tracker_whose_shared_table_does_not_read_back_as_computed():
    from stella_bench.baselines.kalman import KalmanTracker

    from stella_bench.grid.shared import shared_table

    class IndexedShare(KalmanTracker):
        """Shares its tracks with an index of its own, which a stored table does not keep."""

        name = "indexed-share"

        def _track(self, clusters, events):
            def compute():
                tracks = super(IndexedShare, self)._track(clusters, events)
                return tracks.set_axis(tracks.index + 10)

            return shared_table("indexed", {}, clusters, compute)

    with pytest.raises(AssertionError, match="a grid cell that reads its shared tables differ"):
        check_tracker(IndexedShare, DbscanDetector(), correction=True)
