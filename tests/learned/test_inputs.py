"""The learned detectors' input: `FoldedPlanes` is `planes` folded into cells, as the networks'
PixelUnshuffle would fold them, and it forgets each window when the next one is filled."""

from __future__ import annotations

import numpy as np
import pytest
from stella_bench.baselines.learned.inputs import FoldedPlanes, planes


def test_an_event_lands_in_its_bin_and_sub_pixel_channel_of_its_cell():
    # x = 5, y = 6 on a 4 x 4 fold: cell (row 1, col 1), sub-pixel (i = 6 % 4, j = 5 % 4) = (2, 1);
    # t0 + 1500 us of a 2000 us window in 2 bins: bin 1. Channel (1 * 4 + 2) * 4 + 1 = 25.
    folded = FoldedPlanes(2000, 2, 16, 12, 4, "event_tensor")
    out = folded.fill(np.array([5, 5]), np.array([6, 6]), np.array([101_500, 101_900]), 100_000)
    assert out.shape == (2 * 16, 3, 4)
    assert out[25, 1, 1] == 2.0 and np.count_nonzero(out) == 1


def test_pseudo_frames_are_one_and_log_input_takes_log1p_of_the_count():
    args = (np.array([5, 5, 0]), np.array([6, 6, 0]), np.array([0, 10, 0]), 0)
    assert FoldedPlanes(2000, 2, 16, 12, 4, "pseudo_frames").fill(*args)[8 + 1, 1, 1] == 1.0
    logged = FoldedPlanes(2000, 2, 16, 12, 4, "event_tensor", log_input=True).fill(*args)
    assert logged[9, 1, 1] == np.float32(np.log1p(2.0)) and logged[0, 0, 0] == np.float32(np.log1p(1.0))


def test_events_outside_the_window_or_the_sensor_are_dropped_and_a_new_window_forgets_the_last():
    folded = FoldedPlanes(2000, 1, 16, 12, 4, "event_tensor")
    first = folded.fill(np.array([1, 16, 3, 2]), np.array([1, 1, 12, 2]), np.array([0, 0, 0, 2000]), 0)
    assert first.sum() == 1.0 and first[1 * 4 + 1, 0, 0] == 1.0  # only (1, 1) at t = 0
    second = folded.fill(np.array([15]), np.array([11]), np.array([2500]), 2000)
    assert second.sum() == 1.0 and second[3 * 4 + 3, 2, 3] == 1.0


@pytest.mark.parametrize("stride", [2, 4])
@pytest.mark.parametrize("representation, log_input", [("pseudo_frames", False), ("event_tensor", True)])
def test_the_folded_planes_are_the_networks_own_fold_of_the_full_planes(stride, representation, log_input):
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(3)
    width, height, n = 50, 37, 4000  # neither a multiple of the stride: the fold pads
    x, y = rng.integers(-2, width + 2, n), rng.integers(-2, height + 2, n)
    t = rng.integers(-100, 2100, n)
    full = torch.from_numpy(planes(x, y, t, 0, 2000, 5, width, height, representation))[None]
    full = torch.log1p(full) if log_input else full
    padded = torch.nn.functional.pad(full, (0, -width % stride, 0, -height % stride))
    expected = torch.nn.functional.pixel_unshuffle(padded, stride)[0].numpy()
    folded = FoldedPlanes(2000, 5, width, height, stride, representation, log_input)
    folded.fill(x[::3], y[::3], t[::3] + 2000, 2000)  # an earlier window, to be forgotten
    assert np.array_equal(folded.fill(x, y, t, 0), expected)
