import numpy as np
import pandas as pd
import pytest
from builders import as_truth, linear_track
from stella_bench.metrics.sampling import resample


def table(t, x, track_id=0):
    n = len(t)
    return pd.DataFrame(
        {
            "track_id": np.full(n, track_id, np.int64),
            "t": np.asarray(t, float),
            "x": np.asarray(x, float),
            "y": np.zeros(n),
            "u": np.asarray(x, float) * 10,
            "v": np.zeros(n),
        }
    )


def test_linear_interpolation_between_samples():
    s = resample(table([0.0, 0.002], [1.0, 5.0]), 1e-3)
    assert s.k.tolist() == [0, 1, 2]
    assert s.x.tolist() == [1.0, 3.0, 5.0]  # the midpoint at 1 ms
    assert s.u.tolist() == [10.0, 30.0, 50.0]


def test_no_extrapolation_outside_the_track_span():
    s = resample(table([0.0005, 0.0025], [0.0, 2.0]), 1e-3)
    assert s.k.tolist() == [1, 2]  # 0 ms and 3 ms lie outside [0.5, 2.5] ms
    assert s.x == pytest.approx([0.5, 1.5])


def test_samples_on_the_grid_are_kept_despite_round_off():
    t = np.arange(7) * 1e-3  # 0.003 etc. are not exactly k * 1e-3 in binary
    s = resample(table(t * 1.0000000000001, np.arange(7.0)), 1e-3)
    assert s.k.tolist() == list(range(7))
    assert s.x == pytest.approx(np.arange(7.0))


def test_many_tracks_unsorted_rows():
    df = pd.concat(
        [table([0.0, 0.004], [0.0, 4.0], track_id=7), table([0.001, 0.003], [10.0, 30.0], track_id=2)]
    )
    s = resample(df.sample(frac=1.0, random_state=1), 1e-3)
    assert s.track_ids.tolist() == [2, 7]
    assert s.track.tolist() == [0, 0, 0, 1, 1, 1, 1, 1]
    assert s.x.tolist() == [10.0, 20.0, 30.0, 0.0, 1.0, 2.0, 3.0, 4.0]


def test_single_sample_track_counts_only_on_a_grid_instant():
    s = resample(pd.concat([table([0.002], [1.0], 0), table([0.0025], [1.0], 1)]), 1e-3)
    assert s.k.tolist() == [2] and s.n_tracks == 2
    assert s.samples_per_track().tolist() == [1, 0]


def test_visibility_is_that_of_the_nearest_sample():
    gt = as_truth(linear_track(0, 5, u=100.0, dt=2e-3), visible=[True, False, True, True, False])
    s = resample(gt, 1e-3, visible_only=True)
    # grid 0..8 ms; samples at 0, 2, 4, 6, 8 ms; 1 ms ties -> earlier (visible), 3 ms -> 2 ms sample
    # (hidden) on the tie, 5 ms -> 4 ms (visible), 7 ms -> 6 ms (visible), 8 ms hidden
    assert s.k.tolist() == [0, 1, 4, 5, 6, 7]


def test_empty_table():
    s = resample(table([], []), 1e-3)
    assert len(s) == 0 and s.n_tracks == 0
