"""The track filters on fields whose answer follows by hand: uniform motion loses nothing, a sample
moved, sped up or turned off its course is the one removed, a smooth shear is no outlier, and
short tracks go whole."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from builders import linear_track
from stella_bench.baselines.filters import (
    NeighbourhoodFilter,
    TrackQualityFilter,
    sample_steps,
    uod_residuals,
)


def _tracks(n_x=10, n_y=5, spacing_px=20.0, u=200.0, v=50.0, n_samples=21, shear_per_s=0.0):
    """A grid of particles n_x x n_y (spacing in px) moving at (u + shear y, v) px/s, each sampled
    every ms, positions exact: one track per particle."""
    cells = enumerate(np.ndindex(n_x, n_y))
    return pd.concat(
        [
            linear_track(
                k,
                n_samples,
                x0=50 + i * spacing_px,
                y0=50 + j * spacing_px,
                u=u + shear_per_s * (50 + j * spacing_px),
                v=v,
            )
            for k, (i, j) in cells
        ],
        ignore_index=True,
    )


def _removed(before: pd.DataFrame, after: pd.DataFrame) -> list[int]:
    """The row labels of ``before`` that ``after`` lacks; ``after`` must be rows of ``before``."""
    assert after.index.isin(before.index).all() and (after.index == np.sort(after.index)).all()
    pd.testing.assert_frame_equal(after, before.loc[after.index])  # nothing moved
    return sorted(set(before.index) - set(after.index))


def test_steps_of_constant_motion_are_zero_and_a_jump_or_a_kick_is_measured():
    tracks = _tracks(n_x=1, n_y=1, u=100.0, v=0.0)
    accel, jump = sample_steps(tracks)
    assert np.allclose(accel, 0) and np.allclose(jump, 0)
    moved = tracks.copy()
    moved.loc[5, "x"] += 3.0  # sample 5 sits 3 px off its course
    _, jump = sample_steps(moved)
    assert jump[5] == pytest.approx(3.0) and jump[6] == pytest.approx(3.0)  # off, then back on
    assert np.allclose(np.delete(jump, [5, 6]), 0)
    kicked = tracks.copy()
    kicked.loc[8:, "u"] += 50.0  # its velocity steps by 50 px/s between samples 7 and 8, 1 ms apart
    accel, _ = sample_steps(kicked)
    assert accel[8] == pytest.approx(5e4) and np.allclose(np.delete(accel, 8), 0)


def test_track_quality_removes_short_tracks_whole_and_keeps_the_rest_as_they_are():
    tracks = _tracks(n_x=3, n_y=1)
    short = tracks[(tracks["track_id"] == 1) & (tracks["t"] < 0.0015)]  # 2 samples, 1 ms apart
    table = pd.concat([tracks[tracks["track_id"] != 1], short]).sort_index()
    kept = TrackQualityFilter(min_samples=3, min_duration_s=0.0).run(table)
    assert _removed(table, kept) == sorted(short.index)
    # The same two samples pass a count of 2, and fail a span of 5 ms.
    assert _removed(table, TrackQualityFilter(min_samples=2, min_duration_s=0.0).run(table)) == []
    assert _removed(table, TrackQualityFilter(min_samples=2, min_duration_s=0.005).run(table)) == sorted(
        short.index
    )


def test_track_quality_removes_the_one_sample_out_of_range():
    tracks = _tracks()
    fast = tracks.copy()
    fast.loc[100, ["u", "v"]] = [2000.0, 500.0]  # ten times the others' speed
    assert _removed(fast, TrackQualityFilter(max_speed_factor=3.0).run(fast)) == [100]
    off = tracks.copy()
    off.loc[100, "y"] += 4.0  # 4 px off course: it and the sample after it jump by 4 px
    assert _removed(off, TrackQualityFilter(max_jump_px=2.0, min_duration_s=0.0).run(off)) == [100, 101]
    # Defaults judge no sample (only the tracks' length), so a clean field keeps everything.
    assert _removed(tracks, TrackQualityFilter().run(tracks)) == []


def test_uod_removes_the_one_sample_that_departs_from_its_neighbours():
    tracks = _tracks()
    # Sample 10 of track 22 (the grid's middle) 100 px/s faster along x: its neighbours all move
    # at 200 px/s with no spread, so r_0 = 100 / (0 + 10) = 10 > 2; no other sample's median moves.
    odd = tracks.copy()
    row = odd.index[(odd["track_id"] == 22) & np.isclose(odd["t"], 0.010)][0]
    odd.loc[row, "u"] += 100.0
    residual, count = uod_residuals(odd, radius_px=64.0, window_s=0.002, eps_px_s=10.0)
    assert residual[row] == pytest.approx(10.0) and count[row] >= 8
    assert np.allclose(np.delete(residual, row), 0)
    assert _removed(odd, NeighbourhoodFilter().run(odd)) == [row]
    assert _removed(tracks, NeighbourhoodFilter().run(tracks)) == []


def test_uod_keeps_a_smooth_shear_and_a_sample_it_cannot_judge():
    # u grows by 40 px/s a row; at the grid's edge every neighbour is faster (or slower), yet the
    # neighbours' own spread is as large as the step, so r_0 stays near 1, below 2.
    shear = _tracks(u=0.0, shear_per_s=2.0)
    residual, _ = uod_residuals(shear, radius_px=64.0, window_s=0.002, eps_px_s=10.0)
    assert np.nanmax(residual) < 2.0
    assert _removed(shear, NeighbourhoodFilter().run(shear)) == []
    # A track alone (no neighbour within 64 px) keeps even a wild sample.
    lone = _tracks(n_x=1, n_y=1)
    lone.loc[3, "u"] = 5000.0
    assert _removed(lone, NeighbourhoodFilter().run(lone)) == []


def test_filters_refuse_bad_parameters_naming_them():
    with pytest.raises(ValueError, match="min_samples must be >= 1; got 0"):
        TrackQualityFilter(min_samples=0)
    with pytest.raises(ValueError, match=r"radius_px must be > 0; got -1\.0"):
        NeighbourhoodFilter(radius_px=-1.0)


def test_uod_judges_in_chunks_as_it_would_at_once(monkeypatch):
    from stella_bench.baselines import filters

    odd = _tracks()
    odd.loc[[17, 500, 901], "u"] += [80.0, -120.0, 300.0]
    whole = uod_residuals(odd, radius_px=64.0, window_s=0.002, eps_px_s=10.0)
    monkeypatch.setattr(filters, "UOD_CHUNK_SAMPLES", 97)  # several chunks, cut mid-track
    chunked = uod_residuals(odd, radius_px=64.0, window_s=0.002, eps_px_s=10.0)
    np.testing.assert_array_equal(chunked[0], whole[0])
    np.testing.assert_array_equal(chunked[1], whole[1])


def _rotation_snapshot(n=400, size_px=400.0, omega_rad_s=20.0, seed=3):
    """Particles scattered at random (seeded) in a square, one sample each at t = 0, moving with
    a rigid rotation about the square's centre plus a drift: u = 50 - w (y - c), v = w (x - c).
    The field is linear in x and y, so a plane through any sample's neighbours passes through it."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, size_px, n), rng.uniform(0, size_px, n)
    c = size_px / 2
    return pd.DataFrame(
        {
            "track_id": np.arange(n, dtype=np.int64),
            "t": np.zeros(n),
            "x": x,
            "y": y,
            "u": 50.0 - omega_rad_s * (y - c),
            "v": omega_rad_s * (x - c),
        }
    )


def test_the_affine_reference_is_exact_in_a_linear_field_of_scattered_tracks():
    field = _rotation_snapshot()
    residual, count = uod_residuals(field, radius_px=64.0, window_s=0.002, eps_px_s=10.0, reference="affine")
    judged = count >= 6
    assert judged.mean() > 0.9
    assert np.nanmax(residual) < 1e-6 and np.isnan(residual[~judged]).all()
    assert _removed(field, NeighbourhoodFilter(reference="affine").run(field)) == []
    # The median is not exact here: neighbours scattered unevenly about a sample bias it by the
    # rotation times their mean offset (this field: 22 of the 400 exact samples fail it).
    assert len(_removed(field, NeighbourhoodFilter().run(field))) > 0
    # A sample 100 px/s off the field: its neighbours' plane is exact, r_0 = 100 / (0 + 10) = 10.
    odd = field.copy()
    row = int(np.argmin(np.hypot(field["x"] - 200, field["y"] - 200)))
    odd.loc[row, "v"] += 100.0
    residual, _ = uod_residuals(odd, radius_px=64.0, window_s=0.002, eps_px_s=10.0, reference="affine")
    assert residual[row] == pytest.approx(10.0)
    assert _removed(odd, NeighbourhoodFilter(reference="affine").run(odd)) == [row]


def test_the_affine_reference_leaves_a_sample_whose_neighbours_lie_on_a_line_unjudged():
    # Seven tracks in a row: any plane through their velocities is underdetermined across the row.
    row = _tracks(n_x=7, n_y=1, spacing_px=5.0)
    residual, count = uod_residuals(row, radius_px=64.0, window_s=0.002, eps_px_s=10.0, reference="affine")
    assert (count >= 6).all() and np.isnan(residual).all()
    with pytest.raises(ValueError, match="reference must be one of median, affine; got 'mean'"):
        NeighbourhoodFilter(reference="mean")
