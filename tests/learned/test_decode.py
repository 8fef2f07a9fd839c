"""Decoding a heatmap: peaks are the cells above the threshold that no 3 x 3 neighbour exceeds,
one per 8-connected plateau at its first cell in raster order, moved by their offsets."""

from __future__ import annotations

import numpy as np
import pytest
from stella_bench.baselines.learned.decode import decode_heatmap, peak_cells, peak_cells_reference


def test_hand_made_peaks_plateaus_and_edges():
    score = np.zeros((5, 6), np.float32)
    score[0, 0] = 0.9  # a corner peak: outside the map counts as below
    score[2, 2] = score[2, 3] = 0.8  # a plateau of two: its first cell
    score[3, 4] = 0.8  # touches the plateau diagonally: the same plateau
    score[4, 0] = 0.6
    score[4, 1] = 0.7  # exceeds its neighbour: only it is a peak
    score[1, 5] = 0.4  # under the threshold
    j, i = peak_cells(score, 0.5)
    assert list(zip(j.tolist(), i.tolist(), strict=True)) == [(0, 0), (2, 2), (4, 1)]


@pytest.mark.parametrize("seed", range(20))
def test_the_fast_peaks_are_scipys_on_maps_with_plateaus(seed):
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(1, 40, 2)
    # Few levels, so that equal neighbours (plateaus, ties with the threshold) are common.
    score = (rng.integers(0, 6, (rows, cols)) / 5).astype(np.float32)
    for threshold in (0.2, 0.5, 1.0):
        fast, reference = peak_cells(score, threshold), peak_cells_reference(score, threshold)
        assert np.array_equal(fast[0], reference[0]) and np.array_equal(fast[1], reference[1])


def test_a_detection_is_its_cell_centre_moved_by_its_offset():
    score = np.zeros((3, 4), np.float32)
    score[1, 2] = 0.9
    offsets = np.zeros((2, 3, 4), np.float32)
    offsets[:, 1, 2] = (0.25, -0.5)
    # stride 2: cell (row 1, col 2) covers pixels 4..5 x 2..3, centre (4.5, 2.5)
    assert decode_heatmap(score, offsets, 2, 0.5, 8, 6).tolist() == [[4.75, 2.0, pytest.approx(0.9)]]
