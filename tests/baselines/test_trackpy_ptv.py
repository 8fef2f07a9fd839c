"""The trackpy pipeline on camera frames of spots at constant velocity: positions at mid-exposure,
velocities, and a search range that follows the frame rate."""

import numpy as np
import pytest
from stella_bench.baselines.trackpy_ptv import TrackpyPipeline

from stella_bench.grid.conformance import spot_sequence

SPEED = 500.0  # px/s along y = 30 px, from x = 10 px


def along_path(tracks):
    x_true = 10.0 + SPEED * tracks["t"].to_numpy()
    inside = (x_true > 20) & (x_true < 80)
    return tracks[inside], x_true[inside]


@pytest.mark.parametrize(("camera", "frames_per_px"), [("paper-700", 1.4), ("paper-129", 0.26)])
def test_a_spot_is_found_at_its_mid_exposure_position(camera, frames_per_px):
    tracks = TrackpyPipeline().run(spot_sequence(10.0, 30.0, SPEED, 0.16, inputs=("camera",), camera=camera))
    inside, x_true = along_path(tracks)
    # 60 px of path at 500 px/s: 120 ms, about 84 frames at 700 Hz and 15 at 129 Hz.
    assert len(inside) >= int(60 * frames_per_px) - 2
    assert inside["track_id"].nunique() == 1
    # Noisy frames (SNR about 40 at 79.6 us): trackpy's centroid to a few hundredths of a px.
    assert np.median(np.abs(inside["x"].to_numpy() - x_true)) < 0.05
    assert np.median(np.abs(inside["y"].to_numpy() - 30.0)) < 0.05
    # Central differences over 1.4 ms (700 Hz) or 7.8 ms (129 Hz) of a straight path.
    assert np.median(np.abs(inside["u"].to_numpy() / SPEED - 1.0)) < 0.03
    assert np.median(np.abs(inside["v"].to_numpy())) < 0.03 * SPEED


def test_the_search_range_is_a_speed_divided_by_the_frame_rate():
    sequence = spot_sequence(10.0, 30.0, SPEED, 0.16, inputs=("camera",), camera="paper-129")
    # 500 px/s at 129 Hz moves 3.9 px a frame: linked within 1000 px/s (7.8 px), not within 250 px/s
    # (1.9 px), where every detection starts a stub shorter than min_frames and is dropped.
    assert along_path(TrackpyPipeline(max_speed_px_s=1000.0).run(sequence))[0]["track_id"].nunique() == 1
    assert len(TrackpyPipeline(max_speed_px_s=250.0).run(sequence)) == 0
    # At 700 Hz the same 250 px/s is 0.36 px a frame, and 500 px/s moves 0.71 px: not linked either.
    fast = spot_sequence(10.0, 30.0, SPEED, 0.16, inputs=("camera",), camera="paper-700")
    assert len(TrackpyPipeline(max_speed_px_s=250.0).run(fast)) == 0


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="diameter_px must be an odd integer >= 3; got 4"):
        TrackpyPipeline(diameter_px=4)
    with pytest.raises(ValueError, match=r"max_speed_px_s must be > 0; got 0\.0"):
        TrackpyPipeline(max_speed_px_s=0)
