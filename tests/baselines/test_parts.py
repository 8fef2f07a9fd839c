"""Representations, the windowing scheme, stitching, the Kalman filter and the position correction,
each on a case worked out by hand."""

import numpy as np
import pandas as pd
import pytest
from builders import install_package
from stella_bench.baselines.correction import correct_positions
from stella_bench.baselines.kalman import KalmanTracker
from stella_bench.baselines.representations import event_tensor, pseudo_frame
from stella_bench.baselines.scheme import match_nearest, stitch_and_prune, windows

from stella_bench.data.events import EventStream
from stella_bench.grid.registry import Registry


def stream():
    # Events at (1, 0) t=0, (2, 1) t=5 OFF, (2, 1) t=10, (3, 2) t=19 (us); 4 x 3 px.
    return EventStream(x=[1, 2, 2, 3], y=[0, 1, 1, 2], t=[0, 5, 10, 19], p=[1, 0, 1, 1], width=4, height=3)


def test_pseudo_frame_marks_pixels_with_an_event():
    frame = pseudo_frame(stream(), 0, 10)  # t = 0 and 5 only
    expected = np.ones((3, 4), np.uint8)
    expected[0, 1] = expected[1, 2] = 255
    assert np.array_equal(frame, expected)


def test_event_tensor_counts_per_bin_and_polarity():
    tensor = event_tensor(stream(), 0, n_bins=2, bin_us=10)  # bins [0, 10), [10, 20)
    assert tensor.shape == (2, 3, 4) and tensor.dtype == np.uint32
    assert tensor[0, 0, 1] == 1 and tensor[0, 1, 2] == 1 and tensor[1, 1, 2] == 1 and tensor[1, 2, 3] == 1
    assert tensor.sum() == 4
    by_polarity = event_tensor(stream(), 0, n_bins=2, bin_us=10, polarity=True)
    assert by_polarity.shape == (2, 2, 3, 4)
    assert by_polarity[0, 0, 1, 2] == 1 and by_polarity[0, 1, 1, 2] == 0  # the OFF event at t = 5
    with pytest.raises(ValueError, match="n_bins and bin_us must be >= 1"):
        event_tensor(stream(), 0, n_bins=0, bin_us=10)


def test_windows_are_half_open_on_a_grid_from_zero():
    ev = EventStream(x=[0] * 4, y=[0] * 4, t=[2500, 3999, 4000, 9000], p=[1] * 4, width=1, height=1)
    got = [(k, t0, t1, w.t.tolist()) for k, t0, t1, w in windows(ev, 2000)]
    assert got == [
        (1, 2000, 4000, [2500, 3999]),
        (2, 4000, 6000, [4000]),
        (3, 6000, 8000, []),
        (4, 8000, 10000, [9000]),
    ]


def test_match_nearest_closest_pair_wins():
    # a0 is 1 px from b0 and 2 px from b1; a1 is 1.5 px from b0 only: a0-b0 first, then a1 has none
    # left within its gate and a0 cannot take b1.
    a, b = np.array([[0.0, 0.0], [2.5, 0.0]]), np.array([[1.0, 0.0], [-2.0, 0.0]])
    ia, ib = match_nearest(a, b, gate_px=2.5)
    assert list(zip(ia.tolist(), ib.tolist(), strict=True)) == [(0, 0)]


def clusters_table(rows):
    df = pd.DataFrame(rows, columns=["cluster_id", "window", "x", "y", "n"])
    df = df.loc[df.index.repeat(df["n"])].reset_index(drop=True)
    return df.assign(t=(df["window"] + 0.5) * 2e-3, weight=1.0, kind="events").drop(columns="n")


@pytest.mark.slow
def test_stitching_joins_an_end_to_the_next_windows_start_and_pruning_drops_small_clusters():
    table = clusters_table(
        [
            (0, 4, 10.0, 10.0, 10),
            (0, 5, 11.0, 10.0, 10),  # A: windows 4-5, ends at (11, 10)
            (1, 6, 13.0, 10.0, 10),
            (1, 7, 14.0, 10.0, 10),  # B: starts 2 px away in window 6: joins A
            (2, 9, 15.0, 10.0, 10),
            (2, 10, 16.0, 10.0, 10),
            (2, 11, 17.0, 10.0, 10),  # C: a gap of one window
            (3, 1, 50.0, 50.0, 5),
            (3, 2, 50.0, 50.0, 5),
            (3, 3, 50.0, 50.0, 5),  # D: 3 windows, only 15 events
        ]
    )
    out = stitch_and_prune(table, stitch_px=5.0, min_windows=3, min_events=20)
    sizes = out.groupby("cluster_id").size().to_dict()
    assert sizes == {0: 40, 1: 30}  # A+B (40 events, 4 windows) and C; D dropped for its 15 events
    assert out.loc[out["cluster_id"] == 0, "window"].tolist() == [4] * 10 + [5] * 10 + [6] * 10 + [7] * 10


def test_pruning_reads_positions_given_in_two_parts_and_stitches_ids_it_is_given_in_place():
    # Cluster 0 (a point at x = 10, windows 0-1, then 2 events at x = 12 in window 1) ends 2 px
    # from where cluster 1 starts (events at x = 14 in window 2, then points at 14, 15): stitched
    # within 3 px. The events' x come as the (head, tail) column a detector hands on (float64
    # points, uint16 events); the ids, prune's own, are overwritten with the stitched ids.
    from types import SimpleNamespace

    from stella_bench.baselines.scheme import prune

    ids = np.array([0, 0, 1, 1, 0, 0, 1], np.int64)  # points first, then events
    window = np.array([0, 1, 2, 3, 1, 1, 2], np.int64)
    x_points, x_events = np.array([10.0, 10.0, 14.0, 15.0]), np.array([12, 12, 14], np.uint16)
    t = np.array([0.5, 1.5, 2.5, 3.5, 1.2, 1.4, 2.1]) * 2000
    kinds = np.array([1, 1, 1, 1, 0, 0, 0], np.int8)  # CLUSTER_KINDS: events 0, points 1
    params = SimpleNamespace(stitch_px=3.0, min_windows=4, min_events=7)
    table = prune([ids, t, (x_points, x_events), np.full(7, 5.0), np.ones(7), window], kinds, params)
    assert ids.tolist() == [0, 0, 0, 0, 0, 0, 0]  # the given ids, stitched in place
    assert table["cluster_id"].tolist() == [0] * 7
    # rows by cluster in their order: the points and events as they came
    assert table["x"].tolist() == [10.0, 10.0, 14.0, 15.0, 12.0, 12.0, 14.0]
    assert table["x"].dtype == np.float64 and table["window"].tolist() == window.tolist()
    fixed = np.array([0, 0, 1, 1, 0, 0, 1], np.int64)
    fixed.flags.writeable = False  # ids it may not write: stitched beside them
    table = prune([fixed, t, (x_points, x_events), np.full(7, 5.0), np.ones(7), window], kinds, params)
    assert table["cluster_id"].tolist() == [0] * 7 and fixed.tolist() == [0, 0, 1, 1, 0, 0, 1]
    # Cluster 1 moved 2 px on: it starts 4 px from cluster 0's end; neither alone has 4 windows.
    ids = np.array([0, 0, 1, 1, 0, 0, 1], np.int64)
    x_apart = (x_points + np.array([0, 0, 2, 2]), x_events + np.array([0, 0, 2], np.uint16))
    assert prune([ids, t, x_apart, np.full(7, 5.0), np.ones(7), window], kinds, params).empty


def points(n=50, dt=2e-3, x0=5.0, u=300.0, v=-40.0):
    t = (np.arange(n) + 0.5) * dt
    return pd.DataFrame(
        {
            "cluster_id": np.zeros(n, np.int64),
            "t": t,
            "x": x0 + u * t,
            "y": 20.0 + v * t,
            "weight": 1.0,
            "kind": "points",
        }
    )


def test_the_measurement_variance_is_each_kinds_noise_squared():
    from stella_bench.baselines.correction import TrackerParams

    from stella_bench.data.schema import CLUSTER_KINDS

    p = TrackerParams(noise_events_px=1.5, noise_points_px=0.25)

    def rows(*kinds):
        return pd.DataFrame({"kind": pd.Categorical(list(kinds), categories=CLUSTER_KINDS)})

    assert p.noise_variance(rows("events", "points", "events")).tolist() == [2.25, 0.0625, 2.25]
    events, points = p.noise_variance(rows(*["events"] * 4)), p.noise_variance(rows("points", "points"))
    assert events.tolist() == [2.25] * 4 and points.tolist() == [0.0625] * 2
    assert events.strides == (0,) and points.strides == (0,)  # one kind: one value, not a row each
    assert len(p.noise_variance(rows())) == 0


def test_kalman_on_exact_points_at_constant_velocity_recovers_them():
    tracks = KalmanTracker().run(points(), None)
    assert tracks["t"].tolist() == pytest.approx(points()["t"].tolist())  # one sample per window centre
    late = tracks.iloc[10:]
    assert np.abs(late["x"] - (5 + 300 * late["t"])).max() < 0.05
    assert np.abs(late["u"] - 300).max() < 3 and np.abs(late["v"] + 40).max() < 3


def test_the_detectors_hand_clusters_in_cluster_time_order_and_kalman_takes_any_order(two_spots):
    from stella_bench.baselines.kalman import KalmanRtsTracker, _in_cluster_time_order

    from stella_bench.grid.registry import DETECTORS

    clusters = DETECTORS.get("pixelwise")(min_windows=1).run(two_spots)
    assert clusters["cluster_id"].nunique() >= 2
    assert _in_cluster_time_order(clusters["cluster_id"].to_numpy(), clusters["t"].to_numpy())
    shuffled = clusters.iloc[np.random.default_rng(0).permutation(len(clusters))]
    assert not _in_cluster_time_order(shuffled["cluster_id"].to_numpy(), shuffled["t"].to_numpy())
    for tracker in (KalmanTracker(), KalmanRtsTracker()):
        pd.testing.assert_frame_equal(tracker.run(shuffled, two_spots), tracker.run(clusters, two_spots))


def test_correction_moves_against_the_motion_by_beta_sigma_perp():
    # Events spread 1 px (std) across a motion along +x: x* = x - 0.8 * 1 px.
    t = np.full(4, 0.001)
    rows = pd.DataFrame(
        {
            "cluster_id": np.zeros(4, np.int64),
            "t": t,
            "x": [10.0] * 4,
            "y": [9.0, 11.0, 9.0, 11.0],
            "weight": 1.0,
            "kind": "events",
        }
    )
    track = pd.DataFrame({"track_id": [0], "t": [0.001], "x": [10.0], "y": [10.0], "u": [200.0], "v": [0.0]})
    out = correct_positions(track, rows, 2e-3, 0.8)
    assert out["x"].iloc[0] == pytest.approx(10.0 - 0.8 * 1.0) and out["y"].iloc[0] == 10.0


def test_sigma_perp_reads_only_event_rows_of_a_mixed_table_and_only_its_own_window():
    """An image-style table: each cluster's events and its detection (kind 'points'). The point,
    the other window's events and the other cluster's must not enter a sample's spread."""
    from stella_bench.baselines.correction import perpendicular_spread

    rows = pd.DataFrame(
        {
            "cluster_id": np.array([0, 0, 0, 0, 0, 0, 0, 1, 1], np.int64),
            # window [0, 2) ms: four events and the point; [2, 4) ms: two events 6 px apart
            "t": [0.0005, 0.0006, 0.0007, 0.0008, 0.001, 0.0025, 0.0026, 0.0005, 0.0006],
            "x": [10.0, 10.5, 11.0, 11.5, 10.0, 12.0, 12.0, 3.0, 3.0],
            "y": [9.0, 11.0, 9.0, 11.0, 50.0, 7.0, 13.0, 0.0, 40.0],
            "weight": 1.0,
            "kind": ["events"] * 4 + ["points"] + ["events"] * 4,
        }
    )
    tracks = pd.DataFrame(
        {
            "track_id": np.array([0, 0, 1, 2], np.int64),
            "t": [0.001, 0.003, 0.001, 0.001],
            "u": [200.0, 200.0, 0.0, 100.0],
            "v": [0.0, 0.0, 0.0, 0.0],
        }
    )
    spread = perpendicular_spread(tracks, rows, 2e-3)
    # Along y (the normal of +x motion): +-1 px, then +-3 px; track 1 never moves (NaN); track 2
    # has no events at all (NaN).
    assert spread[0] == pytest.approx(1.0) and spread[1] == pytest.approx(3.0)
    assert np.isnan(spread[2]) and np.isnan(spread[3])
    points_only = rows.assign(kind="points")
    assert np.isnan(perpendicular_spread(tracks, points_only, 2e-3)).all()


def test_correction_reduces_the_error_on_the_moving_spot(one_spot):
    from stella_bench.baselines.dbscan import DbscanDetector

    events, speed = one_spot
    clusters = DbscanDetector().run(events)
    errors = {}
    for on in (False, True):
        tracks = KalmanTracker(correction=on).run(clusters, events)
        dx = tracks["x"] - (10.0 + speed * tracks["t"])
        inside = (tracks["x"] > 20) & (tracks["x"] < 80)
        errors[on] = dx[inside].median()
    assert errors[False] > 1.0  # uncorrected, event positions lead the spot
    assert 0 <= errors[True] < errors[False] - 0.5  # the correction moves them back, not past


def test_a_plugin_from_a_throwaway_package_is_registered(tmp_path, monkeypatch):
    source = """
        from dataclasses import dataclass
        from stella_bench.grid.plugins import Detector, param
        from stella_bench.data.schema import CLUSTER_COLUMNS, empty_table

        @dataclass(frozen=True)
        class Params:
            dt_s: float = param(1e-3, "s", "window")

        class Nothing(Detector):
            name = "nothing"
            description = "finds nothing"
            Params = Params
            def _detect(self, events):
                return empty_table(CLUSTER_COLUMNS)
    """
    entry_points = "[stella_bench.detectors]\nnothing = throwaway_det:Nothing\n"
    install_package(tmp_path, monkeypatch, "throwaway_det", source, entry_points)
    registry = Registry("detector", "stella_bench.detectors")  # a fresh scan of the installed entry points
    assert {"nothing", "dbscan", "kdtree"} <= set(registry.names())
    detector = registry.get("nothing")(dt_s=0.002)
    assert detector.params.dt_s == 0.002 and detector.run(stream()).empty


def test_spline_recovers_a_parabolic_path_and_its_velocity_exactly():
    from stella_bench.baselines.spline import SplineTracker

    t = (np.arange(60) + 0.5) * 2e-3
    df = pd.DataFrame(
        {
            "cluster_id": np.zeros(60, np.int64),
            "t": t,
            "x": 5 + 300 * t + 2000 * t**2,
            "y": 20 - 50 * t,
            "weight": 1.0,
            "kind": "points",
        }
    )
    tracks = SplineTracker().run(df, None)
    # A cubic fits a parabola with no residual: the smoothest fit within the noise is the parabola.
    assert np.abs(tracks["x"] - (5 + 300 * tracks["t"] + 2000 * tracks["t"] ** 2)).max() < 1e-6
    assert np.abs(tracks["u"] - (300 + 4000 * tracks["t"])).max() < 1e-4
    assert np.abs(tracks["v"] + 50).max() < 1e-6


@pytest.mark.slow
def test_spline_collapses_repeated_timestamps_to_their_median():
    from stella_bench.baselines.spline import fit_axis

    t = np.repeat(np.arange(10) * 1e-3, 3)  # three samples per time: 0, 1 and 5 px above the line
    z = 2.0 + 100 * t + np.tile([0.0, 1.0, 5.0], 10)
    fit = fit_axis(t, z, 1.0)
    assert fit(0.005) == pytest.approx(2.0 + 0.5 + 1.0, abs=1e-6)  # the medians lie 1 px above the line


def test_runs_collapse_at_once_as_each_does_alone():
    # The tracker collapses every cluster in one compiled pass; each run must give what
    # numpy's unique and median give it: runs in time order and not, with repeated
    # times (odd and even counts), single samples and empty runs.
    from stella_bench.baselines.spline import _collapse_runs

    def by_numpy(t, x, y):
        times, group = np.unique(t, return_inverse=True)
        return times, *(np.array([np.median(z[group == g]) for g in range(len(times))]) for z in (x, y))

    rng = np.random.default_rng(8)
    lengths = rng.integers(0, 40, 300)
    bounds = np.r_[0, np.cumsum(lengths)]
    t = np.concatenate([np.sort(rng.integers(0, 15, n)) * 1e-4 for n in lengths])
    t[bounds[1] : bounds[2]] = t[bounds[1] : bounds[2]][::-1]  # one run out of order
    shuffled = rng.random(len(lengths)) < 0.3
    for k in np.flatnonzero(shuffled):
        t[bounds[k] : bounds[k + 1]] = rng.permutation(t[bounds[k] : bounds[k + 1]])
    x, y = rng.normal(0, 3, len(t)), rng.normal(0, 3, len(t))
    ct, cx, cy, cbounds = _collapse_runs(bounds, t, x, y)
    for k in range(len(lengths)):
        s, e, a, b = bounds[k], bounds[k + 1], cbounds[k], cbounds[k + 1]
        if s == e:
            assert a == b
            continue
        for got, want in zip((ct[a:b], cx[a:b], cy[a:b]), by_numpy(t[s:e], x[s:e], y[s:e]), strict=True):
            np.testing.assert_array_equal(got, want)
    assert len(ct) < len(t)  # repeated times were collapsed


@pytest.mark.parametrize("name", ["hybrid-xk-us", "hybrid-xk-uks", "hybrid-xks-uks"])
def test_hybrids_on_exact_points(name):
    from stella_bench.grid.registry import TRACKERS

    tracks = TRACKERS.get(name)().run(points(), None)
    late = tracks.iloc[10:-5]
    assert np.abs(late["x"] - (5 + 300 * late["t"])).max() < 0.05
    assert np.abs(late["u"] - 300).max() < 3


def test_hungarian_matching_per_group_reaches_the_dense_optimum():
    from scipy.optimize import linear_sum_assignment
    from stella_bench.baselines.image import match_hungarian

    rng = np.random.default_rng(5)
    for _ in range(20):
        a, b = rng.uniform(0, 60, (40, 2)), rng.uniform(0, 60, (35, 2))
        ia, ib = match_hungarian(a, b, 7.5)
        assert len(set(ia)) == len(ia) and len(set(ib)) == len(ib)
        d = np.hypot(*(a[ia] - b[ib]).T)
        assert np.all(d < 7.5)
        dense = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
        cost = np.where(dense < 7.5, dense, 1e6)
        r, c = linear_sum_assignment(cost)
        ok = dense[r, c] < 7.5
        assert len(ia) == ok.sum()  # as many pairs as the dense optimum
        assert d.sum() == pytest.approx(dense[r[ok], c[ok]].sum(), rel=1e-12)  # and as short
    assert [len(x) for x in match_hungarian(np.empty((0, 2)), b, 7.5)] == [0, 0]


def test_kalman_process_noise_is_a_density_per_second_or_stellas_per_update():
    from stella_bench.baselines.kalman import _predict

    q = np.array([2.0, 3.0, 5.0])
    # P = I, no motion terms to mix in (a = 0.5 s only scales Q here where P is diagonal and we read
    # the acceleration variance, which F leaves alone): p22 = 1 + q2 a, or 1 + q2 per update.
    per_second = _predict(0, 0, 0, 1, 0, 0, 1, 0, 1, 0.5, q, False)
    per_update = _predict(0, 0, 0, 1, 0, 0, 1, 0, 1, 0.5, q, True)
    assert per_second[8] == pytest.approx(1 + 5.0 * 0.5) and per_update[8] == pytest.approx(1 + 5.0)
    # Position variance: F P F^T gives 1 + a^2 + a^4 / 4 = 1.265625, plus q0 a or q0.
    assert per_second[3] == pytest.approx(1.265625 + 1.0) and per_update[3] == pytest.approx(1.265625 + 2.0)
    # Two half steps add the same noise per second as one whole step (no motion, P = 0).
    half = _predict(0, 0, 0, 0, 0, 0, 0, 0, 0, 0.25, q, False)
    twice = _predict(*half[:3], *half[3:], 0.25, q, False)
    once = _predict(0, 0, 0, 0, 0, 0, 0, 0, 0, 0.5, q, False)
    assert twice[8] == pytest.approx(once[8])


def test_kalman_starts_from_the_least_squares_line_with_its_covariance():
    from stella_bench.baselines.kalman import _initial_state

    # Three measurements z = 1, 3, 5 at t = 0, 1, 2 s, noise variance 1: the line z = 1 + 2 t;
    # var(v) = 1 / sum (t - mean t)^2 = 1 / 2; var(z0) = sum t^2 / (n sum t^2 - (sum t)^2) = 5 / 6;
    # cov = -sum t / (n sum t^2 - (sum t)^2) = -3 / 6.
    group = np.zeros(3, np.int64)
    start = _initial_state(
        group, np.array([0.0, 1.0, 2.0]), np.array([1.0, 3.0, 5.0]), np.ones(3), np.zeros(1), 1, 1e9
    )
    assert start[0] == pytest.approx([1.0, 2.0, 5 / 6, -0.5, 0.5])
    # One time only: the mean position, its variance r / n, velocity 0 of variance p0.
    one = _initial_state(
        np.zeros(2, np.int64), np.zeros(2), np.array([1.0, 3.0]), np.ones(2), np.zeros(1), 1, 7.0
    )
    assert one[0] == pytest.approx([2.0, 0.0, 0.5, 0.0, 7.0])


def test_forward_kalman_on_events_starts_at_the_true_velocity(one_spot):
    # The spot's events (dbscan's cluster): STELLA's P0 = 1e9 let the first events, microseconds
    # apart, set the velocity (thousands of px/s); the least-squares start keeps the first sample
    # within a few percent of the spot's 500 px/s.
    from stella_bench.grid.registry import DETECTORS

    events, speed = one_spot
    tracks = KalmanTracker().run(DETECTORS.get("dbscan")().run(events), events)
    first = tracks.sort_values("t").iloc[0]
    assert abs(first["u"] - speed) < 0.05 * speed and abs(first["v"]) < 0.05 * speed


def test_spline_smooths_to_the_stated_noise():
    from stella_bench.baselines.spline import fit_axis

    # 200 points on a parabola with Gaussian noise of 0.3 px: fitted for that noise, the residual
    # is the noise (RMS 0.3 within 15 %) and the curve lies closer to the truth than the points.
    rng = np.random.default_rng(2)
    t = np.arange(200) * 2e-3
    truth = 5 + 300 * t - 800 * t**2
    z = truth + rng.normal(0, 0.3, len(t))
    fit = fit_axis(t, z, 0.3)
    assert np.sqrt(np.mean((fit(t) - z) ** 2)) == pytest.approx(0.3, rel=0.15)
    assert np.sqrt(np.mean((fit(t) - truth) ** 2)) < 0.1
    # On a path no cubic follows (two periods of a sine), the noise decides the smoothing: told
    # 3 px, the fit leaves residuals of up to 3 px RMS (and more than at 0.3 px).
    wave = 20 * np.sin(2 * np.pi * t / 0.2) + rng.normal(0, 0.3, len(t))
    fine, coarse = (np.sqrt(np.mean((fit_axis(t, wave, s)(t) - wave) ** 2)) for s in (0.3, 3.0))
    assert fine == pytest.approx(0.3, rel=0.15) and 2 * fine < coarse <= 3.0


def test_pixelwise_follows_a_one_event_per_pixel_diagonal_trail_only_through_corners():
    # A spot faster than the refractory period leaves one ON event per pixel: here pixel (i, i) at
    # t = 10 i us, for 200 us. Windows of 50 us extended back by 40 % hold 7 pixels of the
    # diagonal, touching only at their corners: 4-connected, each is a region of 1 px (below
    # min_pixels 5, nothing found); 8-connected, one region per window, continued by the pixels the
    # extension shares with the window before: one cluster over the whole trail.
    from stella_bench.grid.registry import DETECTORS

    n = 20
    trail = EventStream(
        x=np.arange(n), y=np.arange(n), t=10 * np.arange(n), p=np.ones(n, int), width=32, height=32
    )
    pixelwise = DETECTORS.get("pixelwise")
    common = {"dt_s": 50e-6, "min_windows": 1, "min_events": 1}
    assert len(pixelwise(**common).run(trail)) == 0
    clusters = pixelwise(**common, connectivity=8).run(trail)
    assert clusters["cluster_id"].nunique() == 1
    assert sorted(clusters["x"].astype(int)) == list(range(n))  # every event, each once
    with pytest.raises(ValueError, match="connectivity must be 4 or 8; got 6"):
        pixelwise(connectivity=6)


def _pixel_rows(*windows_of_pixels, dt_us=100, y=2):
    """One ON event per listed pixel column (row ``y``), window w's pixels at times in
    [w dt, (w + 1) dt), in the order given: an EventStream of 32 x 8 px."""
    x, t = [], []
    for w, columns in enumerate(windows_of_pixels):
        x += list(columns)
        t += [w * dt_us + i for i in range(len(columns))]
    n = len(x)
    return EventStream(x=np.array(x), y=np.full(n, y), t=np.array(t), p=np.ones(n, int), width=32, height=8)


def _pixelwise_clusters(stream):
    from stella_bench.grid.registry import DETECTORS

    common = {"dt_s": 100e-6, "overlap": 0.0, "min_windows": 1, "min_events": 1}
    return DETECTORS.get("pixelwise")(**common).run(stream)


def test_pixelwise_splits_a_region_that_overlaps_two_clusters_by_the_nearest_previous_centre():
    # Window 0: A on x 0..4 (centre 2), B on x 11..15 (centre 13). Window 1: one region x 0..15
    # overlapping both: x <= 7 is nearer A's centre, x >= 8 nearer B's.
    clusters = _pixelwise_clusters(_pixel_rows([*range(5), *range(11, 16)], range(16)))
    assert clusters["cluster_id"].nunique() == 2
    id_of = {(w, int(x)): c for w, x, c in clusters[["window", "x", "cluster_id"]].itertuples(index=False)}
    a, b = id_of[(0, 0)], id_of[(0, 11)]
    assert a != b
    assert [id_of[(1, x)] for x in range(16)] == [a] * 8 + [b] * 8


def test_pixelwise_continues_a_cluster_that_splits_in_its_largest_part():
    # Window 0: one region x 0..14. Window 1: x 0..5 (6 px of overlap) and x 8..14 (7 px): the
    # larger part continues the cluster, the other starts a new one.
    clusters = _pixelwise_clusters(_pixel_rows(range(15), [*range(6), *range(8, 15)]))
    id_of = {(w, int(x)): c for w, x, c in clusters[["window", "x", "cluster_id"]].itertuples(index=False)}
    first = id_of[(0, 0)]
    assert {id_of[(1, x)] for x in range(8, 15)} == {first}
    assert len({id_of[(1, x)] for x in range(6)} - {first}) == 1


@pytest.mark.parametrize("seed", range(4))
def test_a_windows_clusters_are_numpys_unique_keys_and_their_positions(seed):
    # Per pixel, a continued cluster id (>= 0) or -1 (new: keyed -1 - region); the window's
    # clusters must be np.unique's of those keys, in its order, and each pixel's its position.
    from stella_bench.baselines.pixelwise import _window_clusters

    rng = np.random.default_rng(seed)
    n_pixels, n_labels, n_ids = [(0, 1, 1), (1, 1, 1), (40, 5, 30), (3000, 300, 5000)][seed]
    region = rng.integers(0, n_labels, n_pixels)
    continued = rng.integers(0, n_ids, n_labels)  # a region continues one cluster, or none (-1)
    continued[rng.random(n_labels) < 0.3] = -1
    cluster = continued[region]
    split = rng.random(n_pixels) < 0.05  # a region split among several clusters, pixel by pixel
    cluster[split] = rng.integers(0, n_ids, int(split.sum()))
    keys = np.where(cluster >= 0, cluster, -1 - region)
    slots = np.full(n_ids, -1, np.int64)
    unique, local = _window_clusters(cluster, region, n_labels, slots)
    np.testing.assert_array_equal(unique, np.unique(keys))
    np.testing.assert_array_equal(local, np.searchsorted(np.unique(keys), keys))
    assert (slots == -1).all()  # the scratch is left clear for the next window


def test_pruning_counts_a_clusters_distinct_windows_whatever_the_row_order():
    # min_windows 3. Window by window: cluster 0 in windows 0, 1 (twice), 2 is kept, cluster 1 in
    # 1 and 2 dropped. Points first, then events (a DetectionBook's order, windows repeating):
    # cluster 0 in windows 0, 1 and again 0, 1 has two distinct windows and is dropped, cluster
    # 1 in 0, 1, 2 kept.
    from stella_bench.baselines.scheme import surviving_clusters

    cases = (
        (np.array([0, 0, 1, 0, 0, 1]), np.array([0, 1, 1, 1, 2, 2]), 0),
        (np.array([0, 0, 1, 1, 1, 0, 0]), np.array([0, 1, 0, 1, 2, 0, 1]), 1),
    )
    for cluster, window, kept in cases:
        x = 10.0 * cluster  # far apart: nothing to stitch
        keep, ids = surviving_clusters(
            cluster, window, x, x.copy(), stitch_px=1.0, min_windows=3, min_events=1
        )
        assert keep.tolist() == (cluster == kept).tolist() and ids.tolist() == [0] * int(keep.sum())


def test_a_row_store_gives_the_same_rows_within_past_or_without_its_capacity():
    from stella_bench.baselines.scheme import RowStore

    windows = [(np.arange(n, dtype=np.int64), np.arange(n) * 0.5) for n in (3, 0, 4, 2)]
    expected = (np.r_[0, 1, 2, 0, 1, 2, 3, 0, 1], np.r_[0, 0.5, 1, 0, 0.5, 1, 1.5, 0, 0.5])
    for capacity in (None, 20, 9, 5):  # without, ample, exact, overrun in the third window
        store = RowStore((np.int64, np.float64), capacity)
        for a, b in windows:
            store.append(a, b)
        for got in (store.columns(), store.take()):
            assert [c.tolist() for c in got] == [c.tolist() for c in expected]
            assert [c.dtype for c in got] == [np.dtype(np.int64), np.dtype(np.float64)]
        assert [len(c) for c in store.columns()] == [0, 0]  # taken: the store is empty


@pytest.mark.slow
def test_the_compiled_nearest_matching_pairs_as_the_numpy_one_does_ties_included():
    from stella_bench.baselines.scheme import match_nearest, match_nearest_compiled

    rng = np.random.default_rng(3)
    for _ in range(20):
        # Half-pixel positions: many equal distances, which go to the lower index of a, then b.
        a = rng.integers(0, 40, (30, 2)) / 2.0
        b = rng.integers(0, 40, (25, 2)) / 2.0
        want = sorted(zip(*match_nearest(a, b, 3.0), strict=True))
        got = sorted(zip(*match_nearest_compiled(a[:, 0], a[:, 1], b[:, 0], b[:, 1], 3.0), strict=True))
        assert got == want and len(want) > 5
    empty = match_nearest_compiled(np.empty(0), np.empty(0), b[:, 0], b[:, 1], 3.0)
    assert [len(i) for i in empty] == [0, 0]


@pytest.mark.slow
def test_the_compiled_group_median_is_numpys_median_per_group():
    from stella_bench.baselines.scheme import median_by_group

    group = np.array([0, 2, 0, 0, -1, 2, 0, 2, 2])  # group 1 empty, the -1 row left out
    values = np.array([4, 7, 1, 9, 100, 3, 6, 5, 8], np.uint16)
    out = median_by_group(group, values, 3)
    assert out[0] == np.median([4, 1, 9, 6]) == 5.0 and out[2] == np.median([7, 3, 5, 8]) == 6.0
    assert np.isnan(out[1])


def test_rows_by_cluster_is_the_stable_order_of_the_kept_rows():
    from stella_bench.baselines.scheme.pruning import _rows_by_cluster

    rng = np.random.default_rng(4)
    keep = rng.random(500) < 0.6
    new_ids = rng.integers(0, 40, int(keep.sum()))
    for select in (np.ones(0, bool), rng.random(500) < 0.5):
        kept_rows = np.flatnonzero(keep)
        ids = new_ids
        if len(select):
            wanted = select[kept_rows]
            kept_rows, ids = kept_rows[wanted], ids[wanted]
        order = np.argsort(ids, kind="stable")
        rows, counts = _rows_by_cluster(keep, new_ids, select, 40)
        assert rows.tolist() == kept_rows[order].tolist()
        assert counts.tolist() == np.bincount(ids, minlength=40).tolist()


def test_unlisted_rows_count_towards_min_events_and_nothing_else():
    from stella_bench.baselines.scheme import surviving_clusters

    # Two clusters far apart, 3 windows each, one row a window: 3 rows each. Cluster 0 has 2 more
    # rows that are not listed, cluster 1 none: with min_events 5 only cluster 0 stays.
    cluster, window = np.array([0, 0, 0, 1, 1, 1]), np.array([0, 1, 2, 0, 1, 2])
    x = 50.0 * cluster
    args = dict(stitch_px=1.0, min_windows=3, min_events=5)
    keep, ids = surviving_clusters(cluster, window, x, x.copy(), **args)
    assert not keep.any()
    keep, ids = surviving_clusters(cluster, window, x, x.copy(), unlisted_rows=np.array([2, 0]), **args)
    assert keep.tolist() == [True] * 3 + [False] * 3 and ids.tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match=r"unlisted_rows needs cluster ids 0 \.\. n-1"):
        surviving_clusters(cluster - 1, window, x, x.copy(), unlisted_rows=np.array([2, 0]), **args)


def _booked(keep_events, params):
    """A DetectionBook over 12 windows of random detections with events under them."""
    from stella_bench.baselines.scheme import DetectionBook

    rng = np.random.default_rng(5)
    book = DetectionBook(1.0, keep_events=keep_events)  # a small gate: many clusters to stitch
    centres = rng.uniform(10, 90, (6, 2))
    for k in range(12):
        centres = centres + rng.normal(0, 1.5, centres.shape)  # some continue, some jump
        shown = centres[rng.random(len(centres)) < 0.85]
        n = rng.integers(0, 25)
        if len(shown) == 0:
            continue
        under = rng.integers(-1, len(shown), n)
        near = shown[np.maximum(under, 0)] + rng.normal(0, 1, (n, 2))
        xy = np.clip(np.round(near), 0, 99).astype(np.int64)
        t = np.sort(rng.integers(k * 2000, (k + 1) * 2000, n))
        window = EventStream(x=xy[:, 0], y=xy[:, 1], t=t, p=np.ones(n, np.int64), width=100, height=100)
        book.add(k, (k + 0.5) * 2000, shown, under, window)
    return book.table(params)


def test_a_book_of_points_only_gives_the_point_rows_of_the_full_table():
    """keep_events false: the points alone, pruned as if the events were there (the events of the
    middle windows only counted): the points of the table that keeps them, row for row."""
    from types import SimpleNamespace

    for min_events in (1, 10, 14):
        params = SimpleNamespace(stitch_px=4.0, min_windows=3, min_events=min_events)
        full, points = _booked(True, params), _booked(False, params)
        expected = full[full["kind"] == "points"].reset_index(drop=True)
        assert len(expected) > 0 and (full["kind"] == "events").any()
        pd.testing.assert_frame_equal(points, expected)
    assert full["cluster_id"].nunique() < 6 * 12  # stitching and pruning had work to do


def test_a_book_of_points_only_stitches_by_the_events_of_first_and_last_windows_and_counts_the_rest():
    """Cluster A: a point at x = 10 in windows 0-3; cluster B: x = 18 in windows 4-6 (y = 50; too
    far for the 1 px match, so B starts anew). A's last window holds 3 events at x = 12 (median of
    the window's rows 12), B's first 3 at x = 15 (median 15): 3 px apart, stitched within 4 px;
    from the points alone (8 px), or either window's events alone (5 or 6 px), they would not be.
    A's windows 1, 2 and B's window 5 hold one more event each: A + B have 7 points and 9 events,
    16 rows, so min_events 16 keeps them only if the middle windows' events are counted."""
    from types import SimpleNamespace

    from stella_bench.baselines.scheme import DetectionBook

    events_at = {1: [10], 2: [10], 3: [12, 12, 12], 4: [15, 15, 15], 5: [18]}
    for keep_events in (False, True):
        book = DetectionBook(1.0, keep_events=keep_events)
        for k in range(7):
            xs = events_at.get(k, [])
            window = EventStream(
                x=xs,
                y=[50] * len(xs),
                t=k * 2000 + np.arange(len(xs)),
                p=[1] * len(xs),
                width=100,
                height=100,
            )
            centre = np.array([[10.0 if k < 4 else 18.0, 50.0]])
            book.add(k, (k + 0.5) * 2000, centre, np.zeros(len(xs), np.int64), window)
        table = book.table(SimpleNamespace(stitch_px=4.0, min_windows=3, min_events=16))
        points = table[table["kind"] == "points"]
        assert points["cluster_id"].tolist() == [0] * 7
        assert points["x"].tolist() == [10.0] * 4 + [18.0] * 3
        np.testing.assert_allclose(points["t"], (np.arange(7) + 0.5) * 2e-3)
        assert len(table) == (16 if keep_events else 7)
    book = DetectionBook(1.0, keep_events=False)
    for k in range(7):
        book.add(
            k,
            (k + 0.5) * 2000,
            np.array([[10.0 if k < 4 else 18.0, 50.0]]),
            np.zeros(0, np.int64),
            EventStream.empty(100, 100),
        )
    assert (
        len(book.table(SimpleNamespace(stitch_px=4.0, min_windows=3, min_events=1))["cluster_id"].unique())
        == 2
    )


def test_edge_rows_keep_each_clusters_first_and_last_windows_and_count_the_middle():
    """Cluster 0 in windows 0-3 (rows at x = 0, 1, 2, 3 px, two in window 1), cluster 1 in window 1
    alone, cluster 2 in windows 1-2, then a gap: window 5 continues nothing, so cluster 3 starts
    there. Kept: 0's windows 0 and 3, 1's window 1, 2's windows 1 and 2, 3's window 5; counted:
    0's windows 1 (2 rows) and 2 (1 row)."""
    from stella_bench.baselines.scheme import EdgeRows

    store = EdgeRows(capacity=20)
    windows = [  # (window, ids, starts, continued)
        (0, [0], [True], []),
        (1, [0, 0, 1, 2], [False, False, True, True], [0]),
        (2, [0, 2], [False, False], [0, 2]),
        (3, [0], [False], [0]),
        (5, [3], [True], []),
    ]
    for w, ids, starts, continued in windows:
        ids = np.array(ids, np.int64)
        x = np.full(len(ids), w, np.uint16)
        store.append(w, ids, x, x + 10, np.array(starts), np.array(continued, np.int64))
    ids, x, y, win, counted = store.take(5)
    kept = sorted(zip(ids.tolist(), win.tolist(), strict=True))
    assert kept == [(0, 0), (0, 3), (1, 1), (2, 1), (2, 2), (3, 5)]
    assert (x == win).all() and (y == win + 10).all() and win.dtype == np.int32
    assert counted.tolist() == [2 + 1, 0, 0, 0, 0]  # per cluster id 0 .. 4
    assert [len(c) for c in store.take(0)] == [0, 0, 0, 0, 0]  # taken: the store is empty


@pytest.mark.parametrize("seed", range(3))
def test_medians_from_pixels_are_numpys_medians_of_the_events(seed):
    # Events on a 40 x 30 grid, several per pixel, in clusters by pixel (some pixels noise, one
    # cluster empty): the pixel-count medians equal numpy's median of each cluster's events.
    from stella_bench.baselines.dbscan import distinct_pixels, pixel_medians

    rng = np.random.default_rng(seed)
    width, height = 40, 30
    keys = rng.integers(0, width * height, 600) // 3 * 3  # repeated pixels
    index = np.full(width * height, -1, np.int32)
    pixels, events_at, pixel_of = distinct_pixels(keys, index)
    assert np.array_equal(pixels, np.unique(keys)) and np.all(index == -1)
    assert np.array_equal(pixels[pixel_of], keys) and events_at.sum() == len(keys)
    n = 6
    labels = rng.integers(-1, n - 1, len(pixels))  # cluster n - 1 gets no pixel
    mx, my = pixel_medians(pixels, events_at, labels, n, width)
    event_label = labels[pixel_of]
    for g in range(n - 1):
        mine = event_label == g
        assert mx[g] == np.median(keys[mine] % width) and my[g] == np.median(keys[mine] // width)
    assert np.isnan(mx[n - 1]) and np.isnan(my[n - 1])


def test_dbscan_beside_the_edges_never_wraps_to_the_other_side():
    # Blobs of pixels against the left and right edges at the same rows, against the top and the
    # bottom, and one inside: scikit-learn's DBSCAN on the events finds the same clusters and
    # noise. A neighbour search that wrapped a row (x - 2 at x = 0 read as the row above's right
    # end) or the image (y - 2 at y = 0) would join blobs that lie far apart.
    from sklearn.cluster import DBSCAN
    from stella_bench.baselines.pixel_grid import PixelGrid

    width, height = 30, 22
    rng = np.random.default_rng(7)
    blob = []
    for x0, y0 in ((0, 5), (width - 4, 6), (13, 0), (13, height - 4), (13, 9)):
        blob.append(np.c_[x0 + rng.integers(0, 4, 14), y0 + rng.integers(0, 4, 14)])
    xy = np.unique(np.concatenate(blob), axis=0)
    keys = xy[:, 1] * width + xy[:, 0]
    order = np.argsort(keys)
    keys, xy = keys[order], xy[order]
    weight = rng.integers(1, 3, len(keys))
    labels, n = PixelGrid(width, height).dbscan(keys, weight.astype(float), 2.5, 6)
    reference = DBSCAN(eps=2.5, min_samples=6).fit(np.repeat(xy, weight, axis=0)).labels_
    ours = np.repeat(labels, weight)
    assert n == len(set(reference) - {-1}) >= 4
    assert np.array_equal(ours < 0, reference < 0)
    # The same partition (numbered alike up to a relabelling).
    pairs = set(zip(ours[ours >= 0].tolist(), reference[reference >= 0].tolist(), strict=True))
    assert len(pairs) == n


def test_spline_tracks_are_the_same_collapsed_in_chunks(monkeypatch):
    # The clusters are collapsed a bounded number of rows at a time; chunks of a few rows (a
    # cluster longer than a chunk alone) must give the tracks of one chunk for all.
    import stella_bench.baselines.spline as spline

    rng = np.random.default_rng(9)
    n = rng.integers(1, 30, 40)
    cid = np.repeat(np.arange(40), n)
    t = np.concatenate([np.sort(rng.integers(0, 20, k)) * 1e-3 for k in n])
    table = pd.DataFrame(
        {"cluster_id": cid, "t": t, "x": rng.normal(50, 2, len(t)), "y": rng.normal(9, 2, len(t))}
    )
    whole = spline.spline_tracks(table, spline.SplineParams())
    monkeypatch.setattr(spline, "_COLLAPSE_ROWS", 7)
    pd.testing.assert_frame_equal(spline.spline_tracks(table, spline.SplineParams()), whole)
    assert whole["track_id"].nunique() == 40
